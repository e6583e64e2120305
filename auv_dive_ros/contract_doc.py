"""
The contract as markdown: the tables of doc/design.md are generated from contract.py.

``python -m auv_dive_ros.contract_doc doc/design.md`` rewrites every block between
``<!-- contract:NAME -->`` and ``<!-- /contract:NAME -->`` (NAME: ``topics``, ``qos``,
``nodes``, ``frames``) with :func:`render`; ``--check`` only reports a stale block
(exit 1). The test suite does the same check and also parses every other topic table
in doc/ and README.md against the contract.
"""
from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path
from typing import Callable

from auv_dive_ros import contract

__all__ = ['render', 'BLOCKS', 'update_text', 'main', 'type_short']

_BLOCK = re.compile(r'(<!-- contract:(\w+) -->\n)(.*?)(<!-- /contract:\2 -->)', re.S)


def type_short(msgtype: str) -> str:
    """``'nav_msgs/msg/Odometry'`` -> ``'nav_msgs/Odometry'`` (the docs' form)."""
    pkg, _, name = msgtype.partition('/msg/')
    return f'{pkg}/{name}' if name else msgtype


def _who(names: tuple[str, ...]) -> str:
    return ', '.join(f'`{n}`' if not n.startswith('(') else n[1:-1] for n in names) or '-'


def _topics() -> str:
    rows = ['| topic | type | QoS | frame / units | published by | subscribed by | recorded |',
            '|---|---|---|---|---|---|---|']
    for t in contract.TOPICS:
        rows.append(f'| `{t.name}` | {type_short(t.type)} | {t.qos_spec.text} | {t.frame} | '
                    f'{_who(t.publishers)} | {_who(t.subscribers)} | '
                    f'{"yes" if t.recorded else "no"} |')
    return '\n'.join(rows)


def _qos() -> str:
    rows = ['| profile | constant | reliability | history | why |', '|---|---|---|---|---|']
    for q in contract.QOS.values():
        rows.append(f'| `{q.key}` | `QOS_{q.key.upper()}` | {q.reliability.replace("_", " ")}'
                    f' | keep last {q.depth} | {q.why} |')
    return '\n'.join(rows)


def _nodes() -> str:
    rows = ['| node | `ros2 run auv_dive ...` | `python -m ...` | role |', '|---|---|---|---|']
    for n in contract.NODES:
        rows.append(f'| `{n.name}` | `{n.executable}` | `{n.module}` | {n.role} |')
    return '\n'.join(rows)


def _frames() -> str:
    rows = ['| frame id | meaning |', '|---|---|']
    rows += [f'| `{f.name}` | {f.meaning} |' for f in contract.FRAMES]
    return '\n'.join(rows)


BLOCKS: dict[str, Callable[[], str]] = {'topics': _topics, 'qos': _qos, 'nodes': _nodes,
                                        'frames': _frames}


def render(name: str) -> str:
    """Return the markdown of one generated block."""
    return BLOCKS[name]()


def update_text(text: str) -> str:
    """``text`` with every contract block regenerated (unknown block names kept)."""
    def sub(m: re.Match[str]) -> str:
        if m.group(2) not in BLOCKS:
            return m.group(0)
        return f'{m.group(1)}{render(m.group(2))}\n{m.group(4)}'
    return _BLOCK.sub(sub, text)


def main(argv: list[str] | None = None) -> int:
    """Rewrite (or ``--check``) the contract blocks of markdown files."""
    ap = argparse.ArgumentParser(prog='python -m auv_dive_ros.contract_doc',
                                 description=(__doc__ or '').strip().split('\n\n')[0])
    ap.add_argument('files', nargs='+', type=Path)
    ap.add_argument('--check', action='store_true', help='report stale blocks, change nothing')
    args = ap.parse_args(argv)
    stale = []
    for path in args.files:
        text = path.read_text()
        new = update_text(text)
        if new != text:
            stale.append(str(path))
            if not args.check:
                path.write_text(new)
    if args.check and stale:
        print(f'stale contract tables in: {", ".join(stale)} (run python -m '
              'auv_dive_ros.contract_doc on them)', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())

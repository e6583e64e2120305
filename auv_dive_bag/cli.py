"""``bag`` command: info, recover, replay-controller and report on rosbag2 MCAP bags.

Examples::

    bag info out/run1 [--check]          # --check: every CRC, damaged byte ranges
    bag recover out/run1                 # after a SIGKILL: rebuild metadata.yaml + MCAP
    bag replay-controller out/run1       # offline controller vs recorded commands
    bag report out/run1 [out/run2 ...] --out out/report
"""
from __future__ import annotations

import argparse
import os
import sys
import warnings
import zlib

from .errors import BagError
from .reader import MAGIC, ScanResult, iter_records, open_bag
from .recover import recover
from .replay import replay_controller
from .report import report


def _info(args: argparse.Namespace) -> int:

    with warnings.catch_warnings():
        warnings.simplefilter('ignore')
        bag = open_bag(args.bag)
    span = (bag.end_time - bag.start_time) * 1e-9
    state = 'finished' if bag.finished and not bag.truncated else f'UNFINISHED: {bag.problem}'
    print(f'bag:        {bag.path}\nstorage:    {bag.mcap_path.name} ({state})\n'
          f'messages:   {bag.message_count}\nduration:   {span:.3f} s\n'
          f'start:      {bag.start_time} ns')
    width = max([len(t) for t in bag.topics] + [5])
    for name, info in sorted(bag.topics.items()):
        rel = ','.join(sorted({q.get('reliability', '?') for q in info.qos})) or '-'
        print(f'  {name:<{width}}  {info.msgtype:<36} {info.count:>8}  {rel}')
    config = bag.run_config
    if config:
        keys = ', '.join(k for k in sorted(config) if not k.endswith('.path'))
        print(f'run config: {keys}')
        for key in ('package_version', 'git_describe', 'scenario'):
            if config.get(key):
                print(f'  {key}: {config[key]}')
    if args.check:
        return _check(bag)
    return 0


def _check(bag: object) -> int:
    """Read every record, verify chunk and summary CRCs; 0 intact, 1 damaged."""
    path = bag.mcap_path      # type: ignore[attr-defined]
    res = ScanResult(offsets=list(bag.scan.offsets))    # type: ignore[attr-defined]
    n = sum(1 for rec in iter_records(path, res) if type(rec).__name__ == 'Message')
    problems = [f'bytes {a}-{b}: {why}' for a, b, why in res.damaged]
    if res.data_end and not problems:
        size = path.stat().st_size
        with open(path, 'rb') as f:
            f.seek(size - 8 - 29)
            tail = f.read(29 + 8)
            if len(tail) == 37 and tail[-8:] == MAGIC and tail[0] == 0x02:
                start = int.from_bytes(tail[9:17], 'little')
                crc = int.from_bytes(tail[25:29], 'little')
                if start and crc:
                    f.seek(start)
                    body = f.read(size - 8 - 29 - start) + tail[:25]
                    if zlib.crc32(body) != crc:
                        problems.append(f'bytes {start}-{size}: summary CRC mismatch')
    if not res.data_end and not problems:
        problems.append(f'{res.problem}')
    if problems:
        print(f'check:      DAMAGED, {n} messages readable')
        for p in problems:
            print(f'  {p}')
        return 1
    print(f'check:      OK, {n} messages, every chunk CRC and the summary CRC verified')
    return 0


def _recover(args: argparse.Namespace) -> int:

    res = recover(args.bag, args.output, compression=args.compression)
    print(res.summary())
    return 0


def _replay(args: argparse.Namespace) -> int:

    res = replay_controller(args.bag, params_file=args.params, reference=args.reference)
    print(res.summary())
    if args.tolerance is not None and not res.max_abs_diff <= args.tolerance:
        print(f'FAIL: difference above tolerance {args.tolerance:g} N m', file=sys.stderr)
        return 1
    return 0


def _report(args: argparse.Namespace) -> int:

    table, plots = report(args.bags, args.out, transient=args.transient)
    print(table)
    for p in plots:
        print(f'wrote {p}')
    return 0


def parser() -> argparse.ArgumentParser:
    """Return the argument parser of the ``bag`` command."""
    ap = argparse.ArgumentParser(prog='bag', description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest='command', required=True)
    p = sub.add_parser('info', help='topics, counts, QoS, run config of a bag')
    p.add_argument('bag')
    p.add_argument('--check', action='store_true',
                   help='read every record, verify CRCs, list damaged byte ranges '
                        '(exit 1 when damaged)')
    p.set_defaults(func=_info)
    p = sub.add_parser('recover', help='rebuild an unfinished bag (after SIGKILL)')
    p.add_argument('bag')
    p.add_argument('--output', '-o', default=None,
                   help='write the recovered bag here (default: in place, original kept '
                        'as <name>.mcap.unfinished)')
    p.add_argument('--compression', default='zstd', choices=('zstd', 'lz4', 'none'))
    p.set_defaults(func=_recover)
    p = sub.add_parser('replay-controller',
                       help='step the controller on the recorded odom, compare commands')
    p.add_argument('bag')
    p.add_argument('--params', default=None, help='controller params YAML (default: embedded)')
    p.add_argument('--reference', default='auto', choices=('auto', 'scenario', 'topic'))
    p.add_argument('--tolerance', type=float, default=None,
                   help='exit 1 when the largest difference exceeds this, N m')
    p.set_defaults(func=_replay)
    p = sub.add_parser('report', help='metrics table and paper plots from bags')
    p.add_argument('bags', nargs='+')
    p.add_argument('--out', default=None, help='directory for the plots (PNG)')
    p.add_argument('--transient', type=float, default=None,
                   help='metrics ignore t < transient, s (default: scenario value)')
    p.set_defaults(func=_report)
    return ap


def main(argv: list[str] | None = None) -> int:
    """Run the ``bag`` command; exit status 2 on a bag error (message on stderr)."""
    args = parser().parse_args(argv)
    try:
        return int(args.func(args))
    except BagError as exc:
        print(f'bag {args.command}: error: {exc}', file=sys.stderr)
        return 2
    except BrokenPipeError:
        # `bag info | head`: the reader left; no traceback, and none at exit either
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141


if __name__ == '__main__':
    sys.exit(main())

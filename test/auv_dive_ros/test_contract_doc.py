"""The doc tables agree with auv_dive_ros.contract: generated blocks are current, and every
hand-written topic table in doc/ and README.md names contract topics with their type, QoS
and direction."""
from __future__ import annotations

import re
from pathlib import Path

import pytest

from auv_dive_ros import contract
from auv_dive_ros import contract_doc

REPO = Path(__file__).resolve().parents[2]
DOCS = sorted((REPO / 'doc').glob('*.md')) + [REPO / 'README.md']
_QOS = re.compile(r'(reliable|best[ _]effort)\s*,\s*(?:keep last |depth )?(\d+)')


def _tables(path: Path) -> list[tuple[int, str, list[str], list[list[str]]]]:
    """(line number, nearest heading, header cells, rows) of every markdown table."""
    out = []
    heading = ''
    lines = path.read_text().splitlines()
    i = 0
    while i < len(lines):
        line = lines[i]
        if line.startswith('#'):
            heading = line
        separator = i + 1 < len(lines) and re.match(r'^\|[-| :]+\|$', lines[i + 1])
        if line.startswith('|') and separator:
            header = [c.strip().lower() for c in line.strip('|').split('|')]
            rows = []
            j = i + 2
            while j < len(lines) and lines[j].startswith('|'):
                rows.append([c.strip() for c in lines[j].strip().strip('|').split('|')])
                j += 1
            out.append((i + 1, heading, header, rows))
            i = j
            continue
        i += 1
    return out


def _topic_tables(paths: list[Path]):
    for path in paths:
        for line, heading, header, rows in _tables(path):
            if header and header[0] == 'topic':
                yield path, line, heading, header, rows


def test_generated_blocks_are_current() -> None:
    text = (REPO / 'doc' / 'design.md').read_text()
    for name in contract_doc.BLOCKS:
        assert f'<!-- contract:{name} -->' in text, f'doc/design.md lacks the {name} block'
    assert contract_doc.update_text(text) == text, (
        'doc/design.md contract tables are stale: run '
        'python -m auv_dive_ros.contract_doc doc/design.md')


def test_there_are_topic_tables_to_check() -> None:
    found = {p.name for p, *_ in _topic_tables(DOCS)}
    assert {'design.md', 'nodes.md'} <= found


def _node_of(heading: str) -> str | None:
    for spec in contract.NODES:
        if spec.name in heading:
            return spec.name
    for word, name in (('simulator', contract.SIMULATOR_NODE),
                       ('controller', contract.CONTROLLER_NODE)):
        if word in heading.lower():
            return name
    return None


def check_doc(path: Path) -> list[str]:
    """Every disagreement of a file's topic tables with the contract, one line each."""
    problems = []
    for _, line, heading, header, rows in _topic_tables([path]):
        node = _node_of(heading)
        col = {name: k for k, name in enumerate(header)}
        for row in rows:
            where = f'{path.name}:{line}'
            name = row[0].strip('` ')
            spec = next((t for t in contract.TOPICS if t.name == name), None)
            if spec is None:
                near = contract.topic_spec(name)
                hint = f' (the contract names it {near.name!r})' if near else ''
                problems.append(f'{where}: {name!r} is not a contract topic{hint}')
                continue
            if 'type' in col:
                cell = row[col['type']].strip('` ')
                if cell not in (spec.type, contract_doc.type_short(spec.type)):
                    problems.append(f'{where}: {name} type {cell!r}, contract {spec.type!r}')
            if 'qos' in col:
                m = _QOS.search(row[col['qos']])
                want = (spec.qos_spec.reliability.replace('_', ' '), spec.qos_spec.depth)
                got = (m.group(1).replace('_', ' '), int(m.group(2))) if m else None
                if got != want:
                    problems.append(f'{where}: {name} QoS {row[col["qos"]]!r}, contract '
                                    f'{spec.qos_spec.text!r}')
            if 'dir' in col and node is not None:
                direction = row[col['dir']].strip('` ')
                side = spec.publishers if direction == 'pub' else spec.subscribers
                if direction not in ('pub', 'sub') or node not in side:
                    problems.append(f'{where}: {name} {direction!r} by {node}, contract: '
                                    f'published by {spec.publishers}, subscribed by '
                                    f'{spec.subscribers}')
    return problems


@pytest.mark.parametrize('path', DOCS, ids=lambda p: p.name)
def test_topic_tables_agree_with_the_contract(path: Path) -> None:
    problems = check_doc(path)
    assert not problems, '\n'.join(problems)


def test_the_checker_catches_wrong_rows(tmp_path: Path) -> None:
    doc = tmp_path / 'x.md'
    doc.write_text('### Simulator node `auv_dive_simulator`\n\n| topic | dir | type | QoS |\n'
                   '|---|---|---|---|\n| `clock` | pub | rosgraph_msgs/Clock | reliable, 1000 |\n'
                   '| `odom` | sub | nav_msgs/Odometry | reliable, 10 |\n'
                   '| `fins` | pub | std_msgs/Float64 | reliable, 1000 |\n')
    text = '\n'.join(check_doc(doc))
    assert "'clock' is not a contract topic (the contract names it '/clock')" in text
    assert "odom QoS 'reliable, 10'" in text and "odom 'sub' by auv_dive_simulator" in text
    assert "fins type 'std_msgs/Float64'" in text
    assert len(check_doc(doc)) == 4

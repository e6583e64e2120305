"""README.md's figures come from commands, and each is pinned here within 5 %.

Every table of figures in the README sits between two markers naming the command that
prints it::

    <!-- figures: campaign -->
    | ... the table as the command printed it ... |
    <!-- end figures -->

The test runs the command again and compares the README's table cell by cell: text cells
(names, 'inf', '-') equal, numbers within 5 % (a figure printed as 0 stands for anything
below 5e-3 in size). The benchmark table is not pinned (machine-dependent timings; it says
so and where it comes from).
"""
from __future__ import annotations

import math
import re
import subprocess
import sys
from pathlib import Path

import pytest

from auv_dive_campaign import report as campaign_report
from auv_dive_campaign import storage

REPO = Path(__file__).resolve().parents[1]
README = REPO / 'README.md'
REL = 0.05
ABS = 5e-3
_BLOCK = re.compile(r'<!-- figures: (?P<name>[\w-]+) -->\n(?P<body>.*?)<!-- end figures -->',
                    re.S)
_NUMBER = re.compile(r'^[-+]?\d[\d,]*(\.\d+)?(e[-+]?\d+)?( ?%)?$')


def readme_blocks(text: str | None = None) -> dict[str, str]:
    """Figure blocks of the README by name."""
    text = README.read_text() if text is None else text
    return {m['name']: m['body'] for m in _BLOCK.finditer(text)}


def table_rows(markdown: str) -> list[list[str]]:
    """Cells of the Markdown table rows in ``markdown`` (the separator row left out)."""
    rows = []
    for line in markdown.splitlines():
        line = line.strip()
        if not line.startswith('|') or set(line) <= set('|-: '):
            continue
        rows.append([c.strip().strip('*') for c in line.strip('|').split('|')])
    return rows


def _value(cell: str) -> float | None:
    c = cell.replace(',', '').replace('%', '').strip()
    if _NUMBER.match(cell.replace(' ', '')) or _NUMBER.match(c):
        try:
            return float(c)
        except ValueError:
            return None
    return None


def mismatches(readme: str, produced: str, rel: float = REL, abs_: float = ABS) -> list[str]:
    """Cells where the README's table differs from the produced one (empty: they agree)."""
    a, b = table_rows(readme), table_rows(produced)
    if len(a) != len(b):
        return [f'{len(a)} rows in the README, {len(b)} produced']
    out = []
    for i, (ra, rb) in enumerate(zip(a, b)):
        if len(ra) != len(rb):
            out.append(f'row {i}: {len(ra)} cells in the README, {len(rb)} produced')
            continue
        for j, (ca, cb) in enumerate(zip(ra, rb)):
            va, vb = _value(ca), _value(cb)
            if va is None or vb is None:
                if ca != cb:
                    out.append(f'row {i} ({ra[0]}), cell {j}: README {ca!r}, produced {cb!r}')
            elif not (abs(vb) <= abs_ if va == 0.0 else math.isclose(va, vb, rel_tol=rel)):
                out.append(f'row {i} ({ra[0]}), cell {j}: README {ca}, produced {cb}')
    return out


def test_table_comparison_can_fail() -> None:
    readme = '| law | RMS |\n|---|---|\n| robust | 0.068 |\n| pid | inf |\n'
    assert mismatches(readme, readme) == []
    assert mismatches(readme, readme.replace('0.068', '0.0700')) == []       # within 5 %
    assert mismatches(readme, readme.replace('0.068', '0.0720')) != []       # 5.9 % off
    assert mismatches(readme, readme.replace('inf', '1.2')) != []
    assert mismatches(readme, readme.replace('pid', 'PID')) != []
    assert mismatches(readme, readme + '| paper | 1 |\n') != []


def test_readme_starts_with_the_two_fresh_machine_commands() -> None:
    lines = README.read_text().splitlines()
    fence = lines.index('```bash')
    assert lines[fence + 1].startswith('make dive') and lines[fence + 2].startswith('make test')


@pytest.fixture(scope='module')
def campaign_table(tmp_path_factory: pytest.TempPathFactory) -> str:
    """The example campaign's table, by the command the README names."""
    out = tmp_path_factory.mktemp('campaign') / 'example'
    res = subprocess.run([sys.executable, '-m', 'auv_dive_campaign.cli', 'run',
                          str(REPO / 'config' / 'campaign_example.yaml'), '--out', str(out),
                          '--workers', '2', '--no-progress', '--no-report'],
                         capture_output=True, text=True, timeout=1200)
    assert res.returncode == 0, res.stderr[-2000:]
    rep = campaign_report.build_report(storage.read_results(out),
                                       storage.read_manifest(out).get('controllers'))
    return campaign_report.table_markdown(rep)


def test_readme_campaign_table_is_the_example_campaign(campaign_table: str) -> None:
    block = readme_blocks().get('campaign')
    assert block is not None, 'README has no <!-- figures: campaign --> block'
    problems = mismatches(block, campaign_table)
    assert not problems, '\n'.join(problems) + '\nproduced:\n' + campaign_table

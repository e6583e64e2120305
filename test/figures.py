"""Figures in docs that come from commands: find their blocks, compare their tables.

A table of figures in README.md or doc/ sits between two markers naming what prints it::

    <!-- figures: NAME -->
    | ... the table as the command printed it ... |
    <!-- end figures -->

:func:`mismatches` compares such a table with a freshly produced one cell by cell: text
cells (names, 'inf', '-', 'diverged') equal, numbers within 5 % (a figure printed as 0
stands for anything below 5e-3 in size).
"""
from __future__ import annotations

import math
import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
README = REPO / 'README.md'
REL = 0.05
ABS = 5e-3
_BLOCK = re.compile(r'<!-- figures: (?P<name>[\w-]+) -->\n(?P<body>.*?)<!-- end figures -->',
                    re.S)
_NUMBER = re.compile(r'^[-+]?\d[\d,]*(\.\d+)?(e[-+]?\d+)?( ?%)?$')


def readme_blocks(path: Path = README) -> dict[str, str]:
    """Figure blocks of a Markdown file (default README.md) by name."""
    text = path.read_text()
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
            sa, sb = ca.split(' / '), cb.split(' / ')      # 'RMS / max' cells
            if len(sa) != len(sb):
                out.append(f'row {i} ({ra[0]}), cell {j}: README {ca!r}, produced {cb!r}')
                continue
            for pa, pb in zip(sa, sb):
                va, vb = _value(pa), _value(pb)
                if va is None or vb is None:
                    ok = pa == pb
                else:
                    ok = abs(vb) <= abs_ if va == 0.0 else math.isclose(va, vb, rel_tol=rel)
                if not ok:
                    out.append(f'row {i} ({ra[0]}), cell {j}: README {ca!r}, '
                               f'produced {cb!r}')
                    break
    return out

"""tools/mutation_check.py stays applicable: every fault's text is in its file, once."""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / 'tools'))

import mutation_check  # noqa: E402


@pytest.mark.parametrize('fault', mutation_check.FAULTS, ids=lambda f: f.name)
def test_each_fault_applies_to_exactly_one_place(fault: mutation_check.Fault) -> None:
    text = (REPO / fault.path).read_text(encoding='utf-8')
    assert text.count(fault.old) == 1, f'{fault.name}: {fault.old!r} in {fault.path}'
    assert fault.new != fault.old


def test_fault_names_are_unique() -> None:
    names = [f.name for f in mutation_check.FAULTS]
    assert len(names) == len(set(names)) >= 30

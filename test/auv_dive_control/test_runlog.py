"""Run log: columns, builder, npz round trip."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from auv_dive_control.runlog import COLUMNS, RunLog, RunLogBuilder


def test_builder_and_npz_round_trip(tmp_path: Path) -> None:
    b = RunLogBuilder(('a', 'b'), {'law': 'pid'})
    b.append(np.array([1.0, 2.0]), t=0.0, z=10.0)
    b.append(None, t=0.02, z=10.1, tau_cmd=0.5)
    log = b.finish()
    assert len(log) == 2 and np.isnan(log['tau_cmd'][0]) and log['tau_cmd'][1] == 0.5
    assert np.isnan(log.internals[1]).all() and log.internal('b')[0] == 2.0
    assert log.internal('nope') is None
    f = tmp_path / 'log.npz'
    log.save_npz(f)
    back = RunLog.load_npz(f)
    for c in COLUMNS:
        np.testing.assert_array_equal(back[c], log[c])
    np.testing.assert_array_equal(back.internals, log.internals)
    assert back.internal_names == ('a', 'b') and back.meta['law'] == "'pid'"
    with pytest.raises(KeyError, match='unknown run-log columns'):
        b.append(None, speed=1.0)


def test_bad_shapes_are_rejected() -> None:
    cols = {c: np.zeros(3) for c in COLUMNS}
    with pytest.raises(ValueError, match='do not match'):
        RunLog(cols, np.zeros((2, 1)), ('a',))
    del cols['z']
    with pytest.raises(ValueError, match="lacks columns \\['z'\\]"):
        RunLog(cols, np.zeros((3, 1)), ('a',))

"""The planar regressor: its entries follow their names; regressor_at equals regressor."""
from __future__ import annotations

import math

import numpy as np
import pytest

from auv_dive_control.laws.learning import regressor, regressor_at, regressor_names
from auv_dive_core.backend import SCALAR, batch


def _by_name(name: str, roll: float, theta: float, u: float, w: float, q: float) -> float:
    """The value a regressor entry's name says, e.g. 'stheta*cphi' = sin(theta) cos(roll)."""
    atom = {'u': u, 'w': w, 'q': q, 'stheta': math.sin(theta), 'ctheta': math.cos(theta),
            'cphi': math.cos(roll), 'q|q|': q * abs(q), 'w|w|': w * abs(w)}
    return math.prod(atom[a] for a in name.split('*'))


@pytest.mark.parametrize('extra', [False, True])
def test_entries_follow_their_names(extra: bool) -> None:
    args = (0.2, -0.3, 1.4, -0.07, 0.05)
    got = regressor(SCALAR, *args, extra)
    names = regressor_names(extra)
    assert len(got) == len(names) == (20 if extra else 18)
    for name, value in zip(names, got):
        assert value == pytest.approx(_by_name(name, *args), rel=1e-15, abs=1e-300), name


@pytest.mark.parametrize('extra', [False, True])
def test_regressor_at_another_pitch_and_rate_is_the_regressor_there(extra: bool) -> None:
    roll, theta, u, w, q = 0.1, 0.25, 1.6, 0.04, -0.03
    raw = regressor(SCALAR, roll, theta, u, w, q, extra)
    assert regressor_at(SCALAR, raw, -0.4, 0.08, extra) == regressor(
        SCALAR, roll, -0.4, u, w, 0.08, extra)
    xp = batch(3)
    a = [np.array([0.1, -0.2, 0.0]), np.array([0.25, 0.0, -0.1]),
         np.array([1.6, 1.2, 2.3]), np.array([0.04, -0.01, 0.0]),
         np.array([-0.03, 0.02, 0.1])]
    raw_b = regressor(xp, *a, extra)
    th2, q2 = np.array([-0.4, 0.3, 0.0]), np.array([0.08, 0.0, -0.05])
    for x, y in zip(regressor_at(xp, raw_b, th2, q2, extra),
                    regressor(xp, a[0], th2, a[2], a[3], q2, extra)):
        np.testing.assert_array_equal(x, y)

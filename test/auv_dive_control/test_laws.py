"""Factory and input checks shared by every law."""
from __future__ import annotations

import numpy as np
import pytest

from auv_dive_control.laws import make_controller
from auv_dive_control.params import LAWS
from auv_dive_control.reference import Reference
from auv_dive_control.state import VehicleState


def _state(**over) -> VehicleState:
    base = dict(t=0.0, eta=np.array([0, 0, 10.2, 0, 0.05, 0.0]),
                nu=np.array([1.54, 0, 0.01, 0, 0.01, 0.0]), z_dot=0.1)
    base.update(over)
    return VehicleState(**base)


@pytest.mark.parametrize('law', LAWS)
def test_non_finite_input_is_rejected_without_touching_the_state(law: str) -> None:
    c = make_controller({'law': law})
    ref = Reference(10.0, 0.1, 0.0)
    c.step(_state(), ref, 0.02)
    before = c.get_state()
    nu = np.array([1.54, np.nan, 0, 0, 0, 0])
    with pytest.raises(ValueError, match='controller input nu is not finite'):
        c.step(_state(nu=nu), ref, 0.02)
    with pytest.raises(ValueError, match='controller input z_d is not finite'):
        c.step(_state(), Reference(float('inf'), 0.0, 0.0), 0.02)
    with pytest.raises(ValueError, match='dt must be > 0'):
        c.step(_state(), ref, 0.0)
    after = c.get_state()
    assert before.keys() == after.keys()
    for k in before:
        np.testing.assert_array_equal(np.asarray(before[k], dtype=object),
                                      np.asarray(after[k], dtype=object))


@pytest.mark.parametrize('law', LAWS)
def test_every_law_is_deterministic_and_names_its_internals(law: str) -> None:
    outs = []
    for _ in range(2):
        c = make_controller({'law': law})
        ref = Reference(10.0, 0.1, 0.0)
        outs.append([c.step(_state(t=0.02 * k, z_dot=0.01 * k), ref, 0.02) for k in range(50)])
        assert len(c.internals()) == len(c.internal_names)
        for name in ('e_z', 'e_theta', 'e_q', 'theta_d', 'q_d', 'tau_raw', 'tau_cmd',
                     'saturated'):
            assert name in c.internal_names
    assert outs[0] == outs[1]

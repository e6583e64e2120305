"""State supervisor and writer tracking: each case classified as documented."""
from __future__ import annotations

import math

import numpy as np
import pytest

from auv_dive_control.errors import ParameterError
from auv_dive_control.state import VehicleState
from auv_dive_control.supervisor import (ACCEPTED_KINDS, HOLD_KINDS, KIND_TEXT,
                                         NEW_EPISODE_KINDS, SAFE_KINDS, SequenceTracker,
                                         StateSupervisor, SupervisorConfig)

P = 20_000_000


def st(t: float, z: float = 10.0, theta: float = 0.0) -> VehicleState:
    return VehicleState(t, np.array([0.0, 0.0, z, 0.0, theta, 0.0]),
                        np.array([1.5, 0.0, 0.0, 0.0, 0.0, 0.0]), 0.0)


def test_every_kind_has_one_stable_text_and_one_behaviour() -> None:
    kinds = ACCEPTED_KINDS | SAFE_KINDS | HOLD_KINDS
    assert set(KIND_TEXT) == kinds
    assert not (ACCEPTED_KINDS & SAFE_KINDS) and not (SAFE_KINDS & HOLD_KINDS)
    assert NEW_EPISODE_KINDS <= ACCEPTED_KINDS


def test_config_is_validated_with_the_name() -> None:
    with pytest.raises(ParameterError, match='speed_max'):
        SupervisorConfig(speed_max=0.0)
    with pytest.raises(ParameterError, match='confirm_states'):
        SupervisorConfig(confirm_states=0)
    with pytest.raises(ParameterError, match='jump_depth'):
        SupervisorConfig(jump_depth=math.nan)


def test_bounds_apply_live_and_name_the_value() -> None:
    sup = StateSupervisor()
    assert sup.check(P, st(0.02, z=50.0), 0.0).kind == 'first'
    sup.config = sup.config.replace(depth_max=40.0)
    v = sup.check(2 * P, st(0.04, z=50.0), 0.02)
    assert v.kind == 'implausible' and '50' in v.detail and '40' in v.detail
    bad = st(0.06)._replace(nu=np.array([1.5, 0.0, 0.0, 0.0, 0.0, math.inf]))
    assert sup.check(3 * P, bad, 0.04).kind == 'implausible'


def test_without_ids_but_two_publishers_foreign_stamps_never_restart() -> None:
    sup = StateSupervisor()
    sup.publishers = 2
    for k in range(1, 10):
        assert sup.check(1000 * P + k * P, st(20.0 + 0.02 * k), 0.02 * k).accepted
        v = sup.check(k * P, st(0.02 * k, z=30.0), 0.02 * k + 0.001)   # 20 s behind
        assert v.kind == 'second_publisher'
        v = sup.check(5000 * P + k * P, st(100.0 + 0.02 * k), 0.02 * k + 0.002)
        assert v.kind == 'second_publisher'
    # the current publisher silent for longer than source_timeout: a restart again
    assert sup.check(P, st(0.02), 5.0).kind == 'restart'


def test_sequence_tracker_tells_writers_apart_and_sees_a_restarted_one() -> None:
    tr = SequenceTracker()
    a = tr.track(100, 0.0)
    b = tr.track(1, 0.001)
    assert a != b
    for k in range(1, 50):
        assert tr.track(100 + k, 0.02 * k) == a
        assert tr.track(1 + k, 0.02 * k + 0.001) == b
    assert tr.track(160, 1.1) == a                  # samples lost: still the same writer
    assert tr.track(1, 1.2) not in (a, b)           # a restarted writer counts from 1
    assert tr.track(None, 1.3) is None
    # a newcomer far ahead cannot hijack a writer's track within a short time
    c = tr.track(10_000_000, 1.21)
    assert c not in (a, b) and tr.track(161, 1.22) == a


def test_fast_bounds_check_agrees_with_the_detailed_one() -> None:
    # The one-expression check of the common case must accept exactly what the detailed
    # checks accept: states around every bound, NaN and Inf in every component.
    sup = StateSupervisor(SupervisorConfig(depth_min=-1.0, depth_max=50.0))
    rng = np.random.default_rng(3)
    base_eta = np.array([10.0, -20.0, 5.0, 0.1, -0.2, 1.0])
    base_nu = np.array([1.5, 0.1, -0.1, 0.01, 0.02, -0.03])
    scale = np.array([2e7, 2e7, 60.0, 1.5, 1.5, 10.0, 12.0, 12.0, 12.0, 4.0, 4.0, 4.0])
    specials = [math.nan, math.inf, -math.inf, 1e300]
    n_bad = 0
    for k in range(3000):
        vals = np.concatenate([base_eta, base_nu])
        i = k % 13
        if i < 12:
            vals[i] = rng.uniform(-1.0, 1.0) * scale[i] if k % 5 else specials[k % 4]
        z_dot = rng.uniform(-12.0, 12.0) if i == 12 else 0.2
        state = VehicleState(0.0, vals[:6].copy(), vals[6:].copy(), z_dot)
        fast = sup._implausible(state)
        assert fast == sup._why_implausible(state)
        n_bad += bool(fast)
    assert 300 < n_bad < 2700              # both outcomes well represented

"""Reference sinusoid (4.2) and the set-point prefilter."""
from __future__ import annotations

import math

import numpy as np
import pytest

from auv_dive_control.errors import ParameterError
from auv_dive_control.reference import ReferencePrefilter, SinusoidReference


def test_sinusoid_is_the_papers_and_derivatives_are_consistent() -> None:
    ref = SinusoidReference()
    r = ref(0.0)
    np.testing.assert_allclose(r, (10.0, 0.6, 0.0), rtol=1e-15, atol=1e-15)     # (4.2)
    h = 1e-5
    for t in (1.0, 7.3, 100.0):
        np.testing.assert_allclose((ref(t + h).z_d - ref(t - h).z_d) / (2 * h),
                                   ref(t).z_d_dot, atol=1e-8)
        np.testing.assert_allclose((ref(t + h).z_d_dot - ref(t - h).z_d_dot) / (2 * h),
                                   ref(t).z_d_ddot, atol=1e-8)


def test_prefilter_step_response_is_the_analytic_one() -> None:
    w = 0.5
    f = ReferencePrefilter(omega=w, z0=2.0)
    dt = 0.05
    for k in range(1, 401):
        r = f.step(7.0, dt)
        t = k * dt
        wt = w * t
        # omega^3/(s+omega)^3 step: 1 - e^-wt (1 + wt + wt^2/2); derivative w wt^2/2 e^-wt
        y = 1.0 - math.exp(-wt) * (1.0 + wt + 0.5 * wt * wt)
        dy = w * 0.5 * wt * wt * math.exp(-wt)
        ddy = w * w * math.exp(-wt) * (wt - 0.5 * wt * wt)
        np.testing.assert_allclose([r.z_d, r.z_d_dot, r.z_d_ddot],
                                   [2.0 + 5.0 * y, 5.0 * dy, 5.0 * ddy], atol=1e-9)


def test_prefilter_state_round_trip_and_bad_input() -> None:
    f = ReferencePrefilter(omega=0.2, z0=0.0)
    f.step(5.0, 0.1)
    s = f.get_state()
    a = [f.step(5.0, 0.1) for _ in range(5)]
    f.set_state(s)
    assert [f.step(5.0, 0.1) for _ in range(5)] == a
    with pytest.raises(ParameterError, match='omega'):
        ReferencePrefilter(omega=-1.0)
    with pytest.raises(ValueError, match='finite'):
        f.step(float('nan'), 0.1)


def test_reference_source_switches_bumplessly_and_keeps_the_setpoint() -> None:
    from auv_dive_control.reference import ReferenceSource
    src = ReferenceSource('topic', prefilter_omega=0.5)
    assert src.at(0.02, 10.0, 0.02) == pytest.approx((10.0, 0.0, 0.0), abs=1e-12)
    src.set_setpoint(14.0)
    for k in range(200):
        r = src.at(0.02 * k, 10.0, 0.02)
    assert r.z_d > 11.0
    src.set_mode('sinusoid')
    assert src.at(5.0, 10.0, 0.02) == SinusoidReference()(5.0)
    src.set_mode('topic')                      # back: from the current depth, not 12+ m
    r = src.at(5.02, 11.0, 0.02)
    assert r.z_d == pytest.approx(11.0, abs=1e-4) and src.setpoint == 14.0
    src.set_prefilter_omega(0.2)               # keeps the filter state
    assert src.at(5.04, 11.0, 0.02).z_d == pytest.approx(r.z_d, abs=1e-4)
    with pytest.raises(ValueError, match='finite'):
        src.set_setpoint(math.nan)
    with pytest.raises(ParameterError, match='reference.mode'):
        src.set_mode('wave')

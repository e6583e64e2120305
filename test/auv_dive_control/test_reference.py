"""Reference sinusoid (4.2), the set-point prefilter, the source and the reference stage."""
from __future__ import annotations

import math

import numpy as np
import pytest

from auv_dive_control.errors import ParameterError
from auv_dive_control.reference import (Reference, ReferencePrefilter, ReferenceSource,
                                        ReferenceStage, SinusoidReference, StageConfig,
                                        StepScheduleReference)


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


# -- the reference stage: envelope and governor (issue 11) ----------------------------

def _stage(**kw: object) -> ReferenceStage:
    return ReferenceStage(StageConfig(**kw))           # type: ignore[arg-type]


def test_governor_passes_a_feasible_reference_unchanged() -> None:
    """The sinusoid (4.2) needs 0.6 m/s and 0.12 m/s^2: within 0.7 u sin(0.6) = 0.61 m/s
    and 0.5 u 0.2 = 0.154 m/s^2 at 1.54 m/s, so it passes (started on it)."""
    st, ref = _stage(bumpless=False), SinusoidReference()
    dev = 0.0
    for k in range(30000):
        r = ref(0.02 * k)
        out = st.step(r, r.z_d, r.z_d_dot, 1.54, 0.02)
        dev = max(dev, abs(out.z_d - r.z_d), abs(out.z_d_dot - r.z_d_dot))
        assert out.z_d_shift == pytest.approx(r.z_d - out.z_d, abs=1e-15)
    assert dev < 1e-5
    assert (out.z_min, out.z_max) == (0.5, 100.0)


def test_governor_step_by_hand_from_rest() -> None:
    """At rest at 10 m, a raw set-point of 25 m (T = 0.1 s, u = 2 m/s): the unsaturated
    acceleration 0.25^2 15 = 0.94 m/s^2 exceeds a_max = 0.5 u q_max = 0.2 m/s^2, so the
    governor accelerates at a_max: x = 10 + a T^2/2, x' = a T, x'' = a."""
    st = _stage()
    st.step(Reference(10.0, 0.0, 0.0), 10.0, 0.0, 2.0, 0.1)    # bumpless start at (10, 0)
    out = st.step(Reference(25.0, 0.0, 0.0), 10.0, 0.0, 2.0, 0.1)
    a = 0.5 * 2.0 * 0.2
    assert (out.z_d, out.z_d_dot, out.z_d_ddot) == pytest.approx(
        (10.0 + 0.5 * a * 0.01, a * 0.1, a), rel=1e-12)
    assert out.z_d_shift == pytest.approx(25.0 - out.z_d, rel=1e-12)
    for _ in range(2000):                                    # cruise at v_max, then settle
        out = st.step(Reference(25.0, 0.0, 0.0), 10.0, 0.0, 2.0, 0.1)
        assert abs(out.z_d_dot) <= 0.7 * 2.0 * math.sin(0.6) + 1e-12
        assert abs(out.z_d_ddot) <= a + 1e-12
    assert out.z_d == pytest.approx(25.0, abs=1e-3) and out.z_d <= 25.0 + 1e-3


def test_governor_linear_step_by_hand() -> None:
    """A small offset: e = x - u follows the critically damped e'' = -w^2 e - 2 w e'."""
    st = _stage(omega=0.5)
    st.step(Reference(10.0, 0.0, 0.0), 10.1, 0.0, 1.54, 0.1)    # starts at the vehicle
    out = st.step(Reference(10.0, 0.0, 0.0), 10.1, 0.0, 1.54, 0.1)
    e = math.exp(-0.05)                                          # w T = 0.05
    assert out.z_d == pytest.approx(10.0 + 0.1 * e * 1.05, rel=1e-13)
    assert out.z_d_dot == pytest.approx(0.1 * (-0.25 * 0.1 * e), rel=1e-12)


def test_bumpless_start_clips_the_depth_rate() -> None:
    out = _stage().step(Reference(10.0, 0.0, 0.0), 12.0, -2.0, 1.54, 0.02)
    assert (out.z_d, out.z_d_dot) == pytest.approx((12.0, -0.7 * 1.54 * math.sin(0.6)))


def test_envelope_clips_the_reference_and_zeroes_its_rates() -> None:
    st = _stage(governor=False, z_min=0.5, z_max=30.0, margin=0.25)
    out = st.step(Reference(0.0, -0.5, 0.1), 1.0, 0.0, 1.5, 0.02)
    got = (out.z_d, out.z_d_dot, out.z_d_ddot, out.z_min, out.z_max)
    assert got == (0.75, 0.0, 0.0, 0.5, 30.0)
    out = st.step(Reference(40.0, 0.5, 0.1), 1.0, 0.0, 1.5, 0.02)
    assert (out.z_d, out.z_d_dot, out.z_d_ddot) == (29.75, 0.0, 0.0)
    out = st.step(Reference(10.0, 0.5, 0.1), 1.0, 0.0, 1.5, 0.02)
    assert (out.z_d, out.z_d_dot, out.z_d_ddot, out.z_d_shift) == (10.0, 0.5, 0.1, 0.0)
    off = _stage(envelope=False, governor=False).step(Reference(-3.0, 0.0, 0.0), 1.0, 0.0,
                                                      1.5, 0.02)
    assert (off.z_d, off.z_min, off.z_max) == (-3.0, -math.inf, math.inf)


def test_stage_rejects_an_empty_envelope() -> None:
    with pytest.raises(ParameterError, match='envelope.z_min'):
        StageConfig(z_min=10.0, z_max=10.4, margin=0.25)


def test_stage_batch_equals_scalar() -> None:
    """One step function over both backends (the batch path for campaigns)."""
    from auv_dive_control.reference import stage_initial, stage_step
    from auv_dive_core.backend import SCALAR, batch
    cfg = StageConfig()
    n = 5
    xp = batch(n)
    bst = stage_initial(xp)
    sts = [stage_initial(SCALAR) for _ in range(n)]
    z = np.linspace(0.2, 20.0, n)
    for k in range(400):
        zd = np.where(np.arange(n) % 2 == 0, 25.0, 0.0) if k > 10 else z.copy()
        u = 1.0 + 0.2 * np.arange(n)
        bst, bout = stage_step(cfg, bst, zd, np.zeros(n), np.zeros(n), z, np.zeros(n), u,
                               0.05, xp)
        for i in range(n):
            sts[i], out = stage_step(cfg, sts[i], float(zd[i]), 0.0, 0.0, float(z[i]), 0.0,
                                     float(u[i]), 0.05, SCALAR)
            np.testing.assert_allclose([bout.z_d[i], bout.z_d_dot[i], bout.z_d_ddot[i],
                                        bout.z_d_shift[i]],
                                       [out.z_d, out.z_d_dot, out.z_d_ddot, out.z_d_shift],
                                       rtol=1e-13, atol=1e-13)


def test_source_restart_restarts_the_stage_bumplessly() -> None:
    src = ReferenceSource('topic', prefilter_omega=0.5)
    src.shape(src.at(0.0, 10.0, 0.02), 10.0, 0.0, 1.54, 0.02)
    src.restart()
    out = src.shape(src.at(0.02, 20.0, 0.02), 20.0, 0.3, 1.54, 0.02)
    assert (out.z_d, out.z_d_dot) == pytest.approx((20.0, 0.3))


def test_step_schedule_raw_and_prefiltered() -> None:
    raw = StepScheduleReference([[0.0, 10.0], [20.0, 25.0]])
    assert raw(19.99) == (10.0, 0.0, 0.0) and raw(20.0) == (25.0, 0.0, 0.0)
    pf = StepScheduleReference([[0.0, 10.0], [20.0, 25.0]], prefilter_omega=0.5)
    out = [pf(0.05 * k) for k in range(2000)]
    assert out[0].z_d == 10.0 and out[399].z_d == pytest.approx(10.0)
    assert out[-1].z_d == pytest.approx(25.0, abs=1e-3) and max(r.z_d for r in out) <= 25.0
    with pytest.raises(ParameterError, match='step schedule'):
        StepScheduleReference([])

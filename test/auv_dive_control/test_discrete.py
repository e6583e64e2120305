"""
Exact discretisations (auv_dive_control.discrete) against closed forms, ODE solves and the
simulator's own fin model: the type-2 ramp-invariant command filter, the exact first-order
steps and the closed-form fin prediction.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from auv_dive_control.discrete import (exp_step, fin_predict, first_order_gain, ramp_step,
                                       second_order)
from auv_dive_core.backend import SCALAR, batch
from auv_dive_sim.actuators import fin_step


def test_critically_damped_transition_closed_form() -> None:
    """omega = 10 rad/s, T = 0.02 s: a = 0.2, E = exp(-0.2); Phi = [[1.2E, 0.02E], [-2E, 0.8E]]."""
    e = math.exp(-0.2)
    np.testing.assert_allclose(second_order(10.0, 1.0, 0.02),
                               (1.2 * e, 0.02 * e, -2.0 * e, 0.8 * e), rtol=1e-14)


@pytest.mark.parametrize('zeta', [1.0, 0.6, 1.5])
@pytest.mark.parametrize('omega_t', [0.2, 4.0, 20.0])
def test_type2_filter_step_matches_an_ode_solve_with_a_ramp_input(zeta: float,
                                                                  omega_t: float) -> None:
    """x'' = w^2 (u - x) + 2 zeta w (u' - x') with u(t) = u_k - v (T - t) over the period."""
    dt, w = 0.1, omega_t / 0.1
    x0, xd0, u_k, v = 0.3, -0.4, 1.1, 0.7

    def rhs(t: float, y: list[float]) -> list[float]:
        u = u_k - v * (dt - t)
        return [y[1], w * w * (u - y[0]) + 2.0 * zeta * w * (v - y[1])]

    sol = solve_ivp(rhs, (0.0, dt), [x0, xd0], method='LSODA', rtol=1e-12, atol=1e-13)
    got = ramp_step(second_order(w, zeta, dt), dt, x0, xd0, u_k, v)
    np.testing.assert_allclose(got, sol.y[:, -1], rtol=1e-7, atol=1e-9)
    # v = 0: the zero-order hold of the plain filter x'' = w^2 (u - x) - 2 zeta w x'
    sol0 = solve_ivp(lambda t, y: [y[1], w * w * (u_k - y[0]) - 2.0 * zeta * w * y[1]],
                     (0.0, dt), [x0, xd0], method='LSODA', rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(ramp_step(second_order(w, zeta, dt), dt, x0, xd0, u_k, 0.0),
                               sol0.y[:, -1], rtol=1e-7, atol=1e-9)


@pytest.mark.parametrize('omega_t', [0.2, 1.0, 4.0, 20.0])
def test_a_ramp_passes_the_filter_without_lag_at_any_rate(omega_t: float) -> None:
    """From (x, x') = (u, v) on the ramp, a step lands on the ramp: (u + v T, v) exactly."""
    dt = 0.1
    p = second_order(omega_t / dt, 1.0, dt)
    x, v = 2.0, 0.3
    np.testing.assert_allclose(ramp_step(p, dt, x, v, x + v * dt, v), (x + v * dt, v),
                               rtol=0.0, atol=1e-14)
    eig = np.linalg.eigvals(np.array([[p.p00, p.p01], [p.p10, p.p11]]))
    np.testing.assert_allclose(np.abs(eig), math.exp(-omega_t), rtol=1e-6)   # |z| < 1


def test_exact_first_order_steps() -> None:
    e, g = exp_step(2.4, 0.02)
    assert e == pytest.approx(math.exp(-0.048), rel=1e-15)
    assert g == pytest.approx((1.0 - math.exp(-0.048)) / 2.4, rel=1e-13)
    assert exp_step(0.0, 0.02) == (1.0, 0.02)
    assert first_order_gain(0.02, 0.1) == pytest.approx(1.0 - math.exp(-0.2), rel=1e-15)
    assert first_order_gain(0.02, 0.0) == 1.0


def _simulated(angle: float, command: float, dt: float, limit: float, rate: float,
               tc: float, n: int = 20000) -> tuple[float, float]:
    """The simulator's fin (auv_dive_sim.actuators.fin_step) at dt/n: end and mean angle."""
    h = dt / n
    a, area = angle, 0.0
    for _ in range(n):
        nxt = fin_step(a, command, h, limit, rate, tc)
        area += 0.5 * (a + nxt) * h
        a = nxt
    return a, area / dt


@pytest.mark.parametrize('case', [
    (0.0, 0.2, 0.2, 0.1),        # slews the whole period (beyond the knee rate tc)
    (0.0, 0.01, 0.2, 0.1),       # within the knee: the lag alone
    (0.0, 0.05, 0.2, 0.1),       # slews, reaches the knee, then the lag
    (0.1, -0.3, 0.5, 0.1),       # to the angle limit, downward
    (0.02, 0.1, 0.02, 0.0),      # no lag: slews at the rate limit
    (0.02, 0.025, 0.1, 0.0),     # no lag: slews, then holds at the target
])
def test_fin_prediction_matches_the_simulators_fin(case: tuple[float, ...]) -> None:
    angle, command, dt, tc = case
    limit, rate = 0.2618, math.radians(10.0)
    end, mean = _simulated(angle, command, dt, limit, rate, tc)
    got = fin_predict(SCALAR, angle, command, dt, limit, rate, tc)
    np.testing.assert_allclose([got.end, got.mean], [end, mean], atol=2e-6)
    knee = rate * tc
    assert got.rate_limited == (abs(min(max(command, -limit), limit) - angle) > knee)
    assert got.angle_limited == (abs(command) > limit)


def test_fin_prediction_by_hand() -> None:
    """10 deg/s, tc = 0.1 s, T = 0.2 s (the issue-11 research oracles)."""
    rate = math.radians(10.0)
    got = fin_predict(SCALAR, 0.0, 0.2, 0.2, 0.2618, rate, 0.1)
    assert (got.end, got.mean) == pytest.approx((rate * 0.2, rate * 0.1), rel=1e-12)
    assert got.rate_limited and not got.angle_limited
    got = fin_predict(SCALAR, 0.0, 0.01, 0.2, 0.2618, rate, 0.1)
    assert got.end == pytest.approx(0.01 * (1.0 - math.exp(-2.0)), rel=1e-12)
    assert got.mean == pytest.approx(0.01 - 0.005 * (1.0 - math.exp(-2.0)), rel=1e-12)
    assert not got.rate_limited
    assert fin_predict(SCALAR, 0.26, 0.5, 0.02, 0.2618, rate, 0.1).angle_limited


def test_fin_prediction_batch_equals_scalar() -> None:
    rng = np.random.default_rng(1)
    angle, command = rng.uniform(-0.3, 0.3, 50), rng.uniform(-0.5, 0.5, 50)
    out = fin_predict(batch(50), angle, command, 0.05, 0.2618, 0.3, 0.1)
    for i in range(50):
        one = fin_predict(SCALAR, float(angle[i]), float(command[i]), 0.05, 0.2618, 0.3, 0.1)
        np.testing.assert_allclose([out.end[i], out.mean[i]], [one.end, one.mean],
                                   rtol=1e-13, atol=1e-15)
        assert bool(out.rate_limited[i]) == one.rate_limited
        assert bool(out.angle_limited[i]) == one.angle_limited

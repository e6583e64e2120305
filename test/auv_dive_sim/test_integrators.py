"""Tests of the RK4 integrators against exact solutions and scipy's solve_ivp."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from auv_dive_core.backend import batch
from auv_dive_sim.integrators import rk4_integrate, rk4_step, rk4_step_list, rk4_step_rows
from auv_dive_sim.remus100 import (REMUS100, Remus100Batch, derivatives, derivatives_batch,
                                   load_params, rhs_list, zero_input)


@pytest.fixture(scope='module')
def params():
    return load_params()


X0 = np.array([0.0, 0.0, 10.0, 0.05, 0.1, 0.2, 1.5, 0.02, 0.05, 0.1, -0.05, 0.08])
U = zero_input(stern_plane=0.1, rudder=-0.08, thrust=3.9, prop_torque=-0.543,
               pitch_torque=0.5, current_e=0.1, heave_gain=0.01)


def test_rk4_linear_system_fourth_order():
    a = np.array([[0.0, 1.0], [-4.0, -0.3]])
    x0 = np.array([1.0, 0.0])
    exact = expm(a * 5.0) @ x0
    errors = []
    for dt in (0.1, 0.05, 0.025):
        x = rk4_integrate(lambda t, x, u, p: a @ x, 0.0, x0, None, None, dt,
                          int(round(5.0 / dt)))
        errors.append(np.linalg.norm(x - exact))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    np.testing.assert_allclose(orders, 4.0, atol=0.15)


def test_remus_rk4_against_solve_ivp(params):
    t_end = 5.0
    ref = solve_ivp(lambda t, x: derivatives(t, x, U, params), (0.0, t_end), X0,
                    method='DOP853', rtol=1e-12, atol=1e-12).y[:, -1]
    ref45 = solve_ivp(lambda t, x: derivatives(t, x, U, params), (0.0, t_end), X0,
                      method='RK45', rtol=1e-10, atol=1e-10).y[:, -1]
    np.testing.assert_allclose(ref45, ref, atol=1e-7)  # the two references agree
    errors = []
    for dt in (0.04, 0.02, 0.01):
        x = rk4_integrate(derivatives, 0.0, X0, U, params, dt, int(round(t_end / dt)))
        errors.append(np.max(np.abs(x - ref)))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    # observed 3.69 and 4.08: the signed quadratic drag (v|v|, p|p| ...) has a kink at
    # zero, and v, w, p change sign here, which costs a little of the nominal order 4
    np.testing.assert_allclose(orders, 4.0, atol=0.4)
    x = rk4_integrate(derivatives, 0.0, X0, U, params, 0.01, int(round(t_end / 0.01)))
    np.testing.assert_allclose(x, ref, atol=3e-7)  # measured 1.1e-7 (roll rate)


def test_fused_list_step_equals_array_step(params):
    a = rk4_step(derivatives, 0.0, X0, U, params, 0.01)
    b = rk4_step_list(rhs_list, X0.tolist(), U.tolist(), params, 0.01)
    np.testing.assert_allclose(b, a, rtol=1e-14, atol=1e-15)


def test_rk4_step_on_batch(params):
    batch = Remus100Batch([params] * 3)
    xs = np.tile(X0[:, None], (1, 3))
    out = rk4_step(derivatives_batch, 0.0, xs, U, batch, 0.01)
    one = rk4_step(derivatives, 0.0, X0, U, params, 0.01)
    np.testing.assert_allclose(out, np.tile(one[:, None], (1, 3)), rtol=1e-13, atol=1e-15)


def test_rk4_integrate_trajectory_and_bad_count(params):
    traj = rk4_integrate(derivatives, 0.0, X0, U, params, 0.01, 10, trajectory=True)
    assert traj.shape == (11, 12)
    np.testing.assert_array_equal(traj[0], X0)
    np.testing.assert_allclose(traj[-1], rk4_integrate(derivatives, 0.0, X0, U, params,
                                                       0.01, 10), rtol=0, atol=0)
    with pytest.raises(ValueError, match='n_steps must be >= 0'):
        rk4_integrate(derivatives, 0.0, X0, U, params, 0.01, -1)


def test_row_step_of_a_batch_equals_the_list_step(params):
    """The batch RK4 (rows of (12, n)) against the one-vehicle float-list RK4."""
    f, c = REMUS100.rhs(Remus100Batch([params] * 4), batch(4))
    xs = np.tile(X0[:, None], (1, 4)) + 0.01 * np.arange(4)
    copy = xs.copy()
    out = rk4_step_rows(f, xs, [np.full(4, v) for v in U], c, 0.01)
    np.testing.assert_array_equal(xs, copy)
    for i in range(4):
        one = rk4_step_list(rhs_list, xs[:, i].tolist(), U.tolist(), params, 0.01)
        np.testing.assert_allclose(out[:, i], one, rtol=1e-14, atol=1e-15)

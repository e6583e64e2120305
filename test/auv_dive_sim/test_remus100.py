"""Tests of the REMUS 100 model: loading, symmetry, batch variant, linearisation, f_q/b."""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from auv_dive_core.errors import ConfigError
from auv_dive_sim.integrators import rk4_integrate
from auv_dive_core.paths import config_path
from auv_dive_sim.remus100 import (INPUT_NAMES, Remus100Batch, derivatives, derivatives_batch,
                                   load_params, pitch_terms, zero_input)

U0 = 1.54


@pytest.fixture(scope='module')
def params():
    return load_params()


def _level(u0: float = U0) -> np.ndarray:
    return np.array([0.0, 0.0, 10.0, 0.0, 0.0, 0.0, u0, 0.0, 0.0, 0.0, 0.0, 0.0])


def _write(tmp_path: Path, data) -> Path:
    path = tmp_path / 'vehicle.yaml'
    path.write_text(yaml.safe_dump(data) if not isinstance(data, str) else data)
    return path


def _file_dict() -> dict:
    return yaml.safe_load(config_path('remus100.yaml').read_text())


def test_loads_the_published_values(params):
    # spot checks against shared/spec/remus100.md (Prestero 2001)
    assert params.W == 299.0 and params.B == params.W  # buoyancy_equals_weight: true
    assert params.zg == 0.0196 and params.Iyy == 3.45
    assert params.Mqq == -188.0 and params.Nrr == -94.0 and params.Kprop == -0.543
    np.testing.assert_allclose(params.m, 299.0 / 9.81, rtol=1e-15)
    # Xprop balances the axial drag at about 1.54 m/s
    np.testing.assert_allclose(-params.Xuu * U0 ** 2, params.Xprop, rtol=0.01)


def test_buoyancy_from_file_when_flag_false(tmp_path):
    data = _file_dict()
    data['buoyancy_equals_weight'] = False
    assert load_params(_write(tmp_path, data)).B == 308.0


@pytest.mark.parametrize('edit, match', [
    (lambda d: d.update(Xfoo=1.0), "unknown key 'Xfoo'"),
    (lambda d: d.pop('Muw'), "missing key 'Muw'"),
    (lambda d: d.update(Zuw=float('nan')), 'Zuw must be finite'),
    (lambda d: d.update(Iyy='big'), 'Iyy must be a number'),
    (lambda d: d.update(W=True), 'W must be a number'),
    (lambda d: d.update(W=-1.0), 'W must be > 0'),
    (lambda d: d.update(buoyancy_equals_weight='yes'), 'buoyancy_equals_weight must be'),
    (lambda d: d.update(Mq_dot=20.0), 'not positive definite'),
])
def test_bad_vehicle_file_names_key_and_file(tmp_path, edit, match):
    data = _file_dict()
    edit(data)
    path = _write(tmp_path, data)
    with pytest.raises(ConfigError, match=match) as info:
        load_params(path)
    assert str(path) in str(info.value)


def test_invalid_yaml_and_non_mapping(tmp_path):
    with pytest.raises(ConfigError, match='invalid YAML'):
        load_params(_write(tmp_path, 'W: [1, 2\n'))
    with pytest.raises(ConfigError, match='must hold a mapping'):
        load_params(_write(tmp_path, '- 1\n- 2\n'))
    with pytest.raises(ConfigError, match='cannot read'):
        load_params(tmp_path / 'missing.yaml')


def test_yaml_nan_is_rejected(tmp_path):
    text = config_path('remus100.yaml').read_text().replace('Zww: -131.0', 'Zww: .nan')
    with pytest.raises(ConfigError, match='Zww must be finite'):
        load_params(_write(tmp_path, text))


def test_at_rest_nothing_moves(params):
    x0 = _level(0.0)
    x0[5] = 0.7  # any heading
    u = zero_input()
    np.testing.assert_allclose(derivatives(0.0, x0, u, params), 0.0, atol=1e-15)
    x = rk4_integrate(derivatives, 0.0, x0, u, params, 0.05, 400)
    np.testing.assert_allclose(x, x0, atol=1e-14)


def test_excess_buoyancy_accelerates_up(params):
    p = dataclasses.replace(params, B=308.0)
    xd = derivatives(0.0, _level(0.0), zero_input(), p)
    # M^-1 row w times the net force (W - B), independent of the formula in _rhs
    np.testing.assert_allclose(xd[6:], p.mass_matrix_inv[:, 2] * (p.W - p.B), rtol=1e-12)
    assert xd[8] < 0.0


def test_roll_restoring_moment(params):
    x = _level(0.0)
    x[3] = 0.2
    xd = derivatives(0.0, x, zero_input(), params)
    forces = np.zeros(6)
    forces[3] = -params.zg * params.W * math.cos(0.0) * math.sin(0.2)
    np.testing.assert_allclose(xd[6:], params.mass_matrix_inv @ forces, rtol=1e-12,
                               atol=1e-15)


def test_does_not_mutate_inputs(params):
    x = _level()
    u = zero_input(stern_plane=0.1, thrust=3.0)
    x_copy, u_copy = x.copy(), u.copy()
    out = derivatives(0.0, x, u, params)
    assert out is not x
    np.testing.assert_array_equal(x, x_copy)
    np.testing.assert_array_equal(u, u_copy)


def test_mirrored_rudder_mirrors_yaw(params):
    p = dataclasses.replace(params, Kprop=0.0)  # the propeller torque breaks the symmetry
    thrust = -p.Xuu * U0 ** 2
    runs = [rk4_integrate(derivatives, 0.0, _level(), zero_input(rudder=s * 0.1, thrust=thrust),
                          p, 0.01, 1000) for s in (1.0, -1.0)]
    mirror = np.array([1, -1, 1, -1, 1, -1, 1, -1, 1, -1, 1, -1], dtype=float)
    np.testing.assert_allclose(runs[1], mirror * runs[0], atol=1e-12)
    # the rudder really turned it: Nuu_dr < 0, so +dr gives a turn to port (psi < 0)
    assert runs[0][5] < -0.05


def test_batch_matches_single(params):
    rng = np.random.default_rng(1)
    n = 7
    vehicles = [dataclasses.replace(params, zg=params.zg * (1 + 0.3 * rng.standard_normal()),
                                    xg=0.01 * rng.standard_normal(),
                                    yg=0.005 * rng.standard_normal(),
                                    B=params.W + 5.0 * rng.standard_normal(),
                                    Muw=params.Muw * (1 + 0.2 * rng.standard_normal()))
                for _ in range(n)]
    x = np.array([0.0, 0.0, 10.0, 0.1, 0.05, 0.3, 1.5, 0.05, 0.02, 0.1, 0.05, 0.08])[:, None]
    x = x + 0.1 * rng.standard_normal((12, n))
    u = np.array([0.1, -0.05, 3.9, -0.5, 2.0, 0.1, -0.2, 0.05, 0.01])[:, None]
    u = u + 0.05 * rng.standard_normal((len(INPUT_NAMES), n))
    batch = derivatives_batch(0.0, x, u, Remus100Batch(vehicles))
    single = np.stack([derivatives(0.0, x[:, i], u[:, i], vehicles[i]) for i in range(n)],
                      axis=1)
    assert batch.shape == (12, n)
    np.testing.assert_allclose(batch, single, rtol=1e-12, atol=1e-12)
    # shared input (9,) broadcasts to all vehicles
    shared = derivatives_batch(0.0, x, u[:, 0], Remus100Batch(vehicles))
    np.testing.assert_allclose(shared[:, 0], single[:, 0], rtol=1e-12, atol=1e-12)


def _jacobian(f, x0, h=1e-8):
    # central differences; the signed quadratic terms (Mqq q|q| ...) add an O(h) error
    cols = [(f(x0 + h * e) - f(x0 - h * e)) / (2 * h) for e in np.eye(len(x0))]
    return np.stack(cols, axis=1)


def test_pitch_linearisation_matches_small_angle_model(params):
    p = dataclasses.replace(params, Kprop=0.0)
    thrust = -p.Xuu * U0 ** 2
    m = p.m
    # analytic small-angle longitudinal model about level flight at U0, states
    # (u, w, q, theta, z); mass matrix rows X, Z, M from Prestero's equations
    mass = np.array([[m - p.Xu_dot, 0.0, m * p.zg],
                     [0.0, m - p.Zw_dot, -p.Zq_dot],
                     [m * p.zg, -p.Mw_dot, p.Iyy - p.Mq_dot]])
    forces = np.array([  # d(X, Z, M)/d(u, w, q, theta)
        [2 * p.Xuu * U0, 0.0, 0.0, 0.0],
        [0.0, p.Zuw * U0, (p.Zuq + m) * U0, 0.0],
        [0.0, p.Muw * U0, p.Muq * U0, -p.zg * p.W]])
    acc = np.linalg.solve(mass, forces)
    a_ref = np.zeros((5, 5))
    a_ref[:3, :4] = acc
    a_ref[3, 2] = 1.0                      # theta' = q
    a_ref[4, 1], a_ref[4, 3] = 1.0, -U0    # z' = w - U0 theta
    b_ref = np.zeros(5)
    b_ref[:3] = np.linalg.solve(mass, [0.0, p.Zuu_ds * U0 ** 2, p.Muu_ds * U0 ** 2])

    idx = [6, 8, 10, 4, 2]
    x0 = _level()
    u0 = zero_input(thrust=thrust)

    def f_x(xs):
        x = x0.copy()
        x[idx] = xs
        return derivatives(0.0, x, u0, p)[idx]

    def f_u(ds):
        return derivatives(0.0, x0, zero_input(thrust=thrust, stern_plane=ds), p)[idx]

    np.testing.assert_allclose(_jacobian(f_x, x0[idx]), a_ref, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose((f_u(1e-6) - f_u(-1e-6)) / 2e-6, b_ref, rtol=1e-6, atol=1e-8)
    # the paper's b: exact M^-1 entry, about 1/(Iyy - Mq_dot)
    np.testing.assert_allclose(p.pitch_gain, np.linalg.inv(mass)[2, 2], rtol=1e-3)
    np.testing.assert_allclose(p.pitch_gain, 1.0 / (p.Iyy - p.Mq_dot), rtol=0.02)


def test_pitch_terms_split(params):
    x = np.array([0.0, 0.0, 10.0, -0.08, 0.1, 0.3, 1.5, 0.03, 0.04, 0.02, 0.05, 0.1])
    u = zero_input(stern_plane=0.05, thrust=3.9, prop_torque=-0.54, pitch_torque=1.5,
                   current_n=0.2)
    f_q, b, tau = pitch_terms(0.0, x, u, params)
    q_dot = derivatives(0.0, x, u, params)[10]
    np.testing.assert_allclose(f_q + b * tau, q_dot, rtol=1e-12)
    # b is the sensitivity of q' to the ideal pitch torque (finite difference, linear)
    u2 = u.copy()
    u2[4] += 1.0
    np.testing.assert_allclose(derivatives(0.0, x, u2, params)[10] - q_dot, b, rtol=1e-9)
    # f_q does not depend on the ideal torque
    np.testing.assert_allclose(pitch_terms(0.0, x, u2, params)[0], f_q, rtol=1e-9)


def _skew(a):
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def _matrix_form(x, u, p):
    """Independent Fossen matrix form: M nu_r' + C_RB(nu_r) nu_r = tau_hydro + g + tau_act.

    C_RB in the linear-velocity-independent form (Fossen 2011, eq. 3.56); the hydrodynamic
    terms are Prestero's coefficient list (shared/spec/remus100.md) without the rigid body.
    """
    phi, theta, psi = x[3:6]
    ds, dr, thrust, k_prop, tau, *current, c_z = u
    rot = rotation_from_euler(phi, theta, psi)
    v_c = rot.T @ np.array(current)
    nu_r = x[6:] - np.concatenate([v_c, np.zeros(3)])
    ur, vr, wr, pr, qr, rr = nu_r
    omega = x[9:]
    m, rg = p.m, np.array([p.xg, p.yg, p.zg])
    inertia = np.diag([p.Ixx, p.Iyy, p.Izz])
    c_rb = np.block([[m * _skew(omega), -m * _skew(omega) @ _skew(rg)],
                     [m * _skew(rg) @ _skew(omega), -_skew(inertia @ omega)]])
    hydro = np.array([
        p.Xuu * ur * abs(ur) + p.Xwq * wr * qr + p.Xqq * qr ** 2 + p.Xvr * vr * rr
        + p.Xrr * rr ** 2 + thrust,
        p.Yvv * vr * abs(vr) + p.Yrr * rr * abs(rr) + p.Yuv * ur * vr + p.Ywp * wr * pr
        + p.Yur * ur * rr + p.Ypq * pr * qr + p.Yuu_dr * ur ** 2 * dr,
        p.Zww * wr * abs(wr) + p.Zqq * qr * abs(qr) + p.Zuw * ur * wr + p.Zuq * ur * qr
        + p.Zvp * vr * pr + p.Zrp * rr * pr + p.Zuu_ds * ur ** 2 * ds,
        p.Kpp * pr * abs(pr) + k_prop,
        p.Mww * wr * abs(wr) + p.Mqq * qr * abs(qr) + p.Muw * ur * wr + p.Muq * ur * qr
        + p.Mvp * vr * pr + p.Mrp * rr * pr + p.Muu_ds * ur ** 2 * ds + tau,
        p.Nvv * vr * abs(vr) + p.Nrr * rr * abs(rr) + p.Nuv * ur * vr + p.Nur * ur * rr
        + p.Nwp * wr * pr + p.Npq * pr * qr + p.Nuu_dr * ur ** 2 * dr])
    f_g = rot.T @ np.array([0.0, 0.0, p.W])      # weight at the CG
    f_b = rot.T @ np.array([0.0, 0.0, -p.B])     # buoyancy at the origin (CB)
    restoring = np.concatenate([f_g + f_b, np.cross(rg, f_g)])
    nu_r_dot = np.linalg.solve(p.mass_matrix, hydro + restoring - c_rb @ nu_r)
    nu_dot = nu_r_dot - np.concatenate([np.cross(omega, v_c), np.zeros(3)])
    t_rate = np.array([[1.0, np.sin(phi) * np.tan(theta), np.cos(phi) * np.tan(theta)],
                       [0.0, np.cos(phi), -np.sin(phi)],
                       [0.0, np.sin(phi) / np.cos(theta), np.cos(phi) / np.cos(theta)]])
    pos_dot = rot @ x[6:9] + np.array([0.0, 0.0, c_z * x[2]])
    return np.concatenate([pos_dot, t_rate @ omega, nu_dot])


def rotation_from_euler(phi, theta, psi):
    """R = Rz(psi) Ry(theta) Rx(phi), built from elementary rotations."""
    cx, sx, cy, sy, cz, sz = (np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta),
                              np.cos(psi), np.sin(psi))
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return rz @ ry @ rx


def test_matches_independent_matrix_form(params):
    rng = np.random.default_rng(3)
    p = dataclasses.replace(params, xg=0.012, yg=-0.007, B=305.0)
    for _ in range(5):
        x = np.concatenate([rng.normal(0, 5, 3), rng.normal(0, 0.4, 3),
                            [1.4 + 0.2 * rng.standard_normal()], rng.normal(0, 0.1, 5)])
        u = np.concatenate([rng.normal(0, 0.1, 2), [3.9, -0.5, 1.2], rng.normal(0, 0.2, 3),
                            [0.01]])
        np.testing.assert_allclose(derivatives(0.0, x, u, p), _matrix_form(x, u, p),
                                   rtol=1e-10, atol=1e-12)

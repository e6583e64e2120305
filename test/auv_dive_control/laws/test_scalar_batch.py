"""
Scalar == batch, per vehicle: both faces run the law's one step function over different
backends (floats against (n,) arrays), so they must agree to rounding (math against
numpy elementary functions) on every branch. This guards the backends and the facades;
the laws' arithmetic has its own hand-derived oracles (test_adaptive, test_kinematics,
test_nominal, test_pid), which tools/mutation_check.py runs without this file.
"""
from __future__ import annotations

import numpy as np
import pytest

from auv_dive_control.laws import make_batch_controller, make_controller
from auv_dive_control.params import defaults, validate
from auv_dive_control.reference import Reference, SinusoidReference
from auv_dive_control.state import VehicleState

N = 6
STEPS = 400
DT = 0.02

# (law, changes): the shipped variants plus every branch of the adaptive law's options.
CONFIGS = [
    ('robust', {}),
    ('paper', {}),
    ('robust', {'derivatives': 'nominal'}),
    ('robust', {'saturation_adaptation': 'compensate'}),
    ('robust', {'saturation_adaptation': 'none', 'w.init': 0.01}),
    ('robust', {'gain_term': 'L4', 'w.max_norm': 0.05, 'adapt.L_max': 0.02,
                'w.gamma': 2.0}),
    ('robust', {'compensated': False, 'accel_tau': 0.0}),
    ('paper', {'derivatives': 'filter', 'tau_max': 3.5, 'adapt.leakage_sign': 1}),
    ('paper', {'theta_max': 0.1, 'q_max': 0.05}),
    ('robust', {'compensated': False, 'bias.gamma': 0.5, 'theta_max': 0.1, 'bias.max': 0.05,
                'bias.init': 0.01}),
    ('robust', {'z_filter.enabled': False, 'bias.gamma': 0.0}),
    ('paper', {'bias.gamma': 0.2, 'z_filter.enabled': True, 'z_filter.omega': 2.0}),
    ('robust', {'projection': False, 'w.init': -0.02, 'saturation_adaptation': 'compensate',
                'derivatives': 'nominal', 'q_max': 0.1}),
    ('paper', {'gain_term': 'rho', 'projection': True, 'w.max_norm': 0.01, 'w.init': 0.003,
               'adapt.L0': [0.1, 0.2, 0.3, 0.4, 0.5], 'adapt.L_max': 0.35}),
    ('backstepping', {}),
    ('backstepping', {'derivatives': 'nominal', 'q_max': 0.05}),
    ('backstepping', {'compensated': False}),
    ('pid', {}),
    ('pid', {'feedforward': False, 'theta_max': 0.05, 'tau_max': 0.5}),
    ('pid', {'ki_z': 0.0, 'ki_theta': 0.0}),
    ('pid', {'z_filter.enabled': True, 'z_filter.omega': 2.0, 'theta_max': 0.1}),
]


Arrays = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def _states(seed: int, n: int, steps: int) -> Arrays:
    """Random but smooth trajectories (random walks) wide enough to hit every clip."""
    rng = np.random.default_rng(seed)
    eta = np.zeros((steps, 6, n))
    nu = np.zeros((steps, 6, n))
    eta[0] = rng.normal(0.0, 1.0, (6, n)) * np.array([[5, 5, 3, 0.2, 0.3, 1]]).T
    eta[0, 2] += 10.0
    nu[0] = rng.normal(0.0, 1.0, (6, n)) * np.array([[0.2, 0.1, 0.1, 0.05, 0.1, 0.05]]).T
    nu[0, 0] += 1.54
    step_eta = np.array([[0.03, 0.03, 0.05, 0.005, 0.01, 0.01]]).T
    step_nu = np.array([[0.01, 0.01, 0.01, 0.005, 0.01, 0.005]]).T
    for k in range(1, steps):
        eta[k] = eta[k - 1] + step_eta * rng.standard_normal((6, n))
        nu[k] = nu[k - 1] + step_nu * rng.standard_normal((6, n))
    z_dot = -1.54 * eta[:, 4] + 0.3 * rng.standard_normal((steps, n))
    tau_ach = rng.normal(0.0, 2.0, (steps, n))
    return eta, nu, z_dot, tau_ach


def _compare(law: str, changes: dict, seed: int, refs_per_plant: bool = False,
             freeze_at: int | None = None) -> None:
    """Step a batch and N scalar laws on the same inputs; compare torques and internals."""
    params = validate({**defaults(law), **changes})
    scalars = [make_controller(params) for _ in range(N)]
    batch = make_batch_controller(params, N)
    assert batch.internal_names == scalars[0].internal_names
    eta, nu, z_dot, tau_ach = _states(seed, N, STEPS)
    ref_fn = SinusoidReference()
    offsets = np.linspace(0.0, 5.0, N) if refs_per_plant else np.zeros(N)
    for k in range(STEPS):
        if freeze_at is not None and k == freeze_at:
            batch.freeze(True)
            for c in scalars:
                c.freeze(True)
        t = k * DT
        refs = [ref_fn(t + o) for o in offsets]
        if refs_per_plant:
            ref = Reference(*(np.array([r[j] for r in refs]) for j in range(3)))
        else:
            ref = refs[0]
        tau_b = batch.step(eta[k], nu[k], z_dot[k], ref, DT, tau_ach[k])
        ints_b = batch.internals()
        for i, c in enumerate(scalars):
            st = VehicleState(t, eta[k, :, i].copy(), nu[k, :, i].copy(), float(z_dot[k, i]),
                              float(tau_ach[k, i]))
            tau_s = c.step(st, refs[i], DT)
            np.testing.assert_allclose(tau_b[i], tau_s, rtol=1e-10, atol=1e-13,
                                       err_msg=f'{law} {changes} step {k} plant {i}')
            np.testing.assert_allclose(ints_b[:, i], c.internals(), rtol=1e-10, atol=1e-13,
                                       err_msg=f'{law} {changes} step {k} plant {i}')
    for i, c in enumerate(scalars):
        _same_state(c.state, batch.state, i)


def _same_state(one: object, many: object, i: int) -> None:
    """The scalar state equals column i of the batch state (nested tuples of values)."""
    if isinstance(one, tuple):
        for x, y in zip(one, many):                          # type: ignore[call-overload]
            _same_state(x, y, i)
    elif isinstance(one, bool):
        assert one == many
    else:
        col = np.asarray(many)[..., i] if np.ndim(many) else many
        np.testing.assert_allclose(col, one, rtol=1e-10, atol=1e-13)


@pytest.mark.parametrize('case', range(len(CONFIGS)))
def test_batch_step_equals_scalar_step(case: int) -> None:
    law, changes = CONFIGS[case]
    _compare(law, changes, seed=100 + case)


def test_batch_exercises_the_branches() -> None:
    """The random states really hit saturation, projection and the pitch/rate clips."""
    params = validate({**defaults('robust'), 'gain_term': 'L4', 'w.max_norm': 0.05,
                       'adapt.L_max': 0.02, 'w.gamma': 2.0})
    batch = make_batch_controller(params, N)
    eta, nu, z_dot, tau_ach = _states(3, N, STEPS)
    ref_fn = SinusoidReference()
    seen = {'saturated': 0, 'not_saturated': 0, 'w_at_bound': 0, 'qd_clipped': 0}
    for k in range(STEPS):
        batch.step(eta[k], nu[k], z_dot[k], ref_fn(k * DT), DT, tau_ach[k])
        sat = batch.internal('saturated')
        seen['saturated'] += int(np.sum(sat > 0.5))
        seen['not_saturated'] += int(np.sum(sat < 0.5))
        seen['w_at_bound'] += int(np.sum(np.isclose(batch.internal('W_norm'), 0.05)))
        seen['qd_clipped'] += int(np.sum(np.isclose(np.abs(batch.internal('q_d')), 0.2)))
    assert all(v > 0 for v in seen.values()), seen


def test_per_plant_references_and_freeze() -> None:
    _compare('robust', {}, seed=5, refs_per_plant=True, freeze_at=150)
    _compare('pid', {}, seed=6, refs_per_plant=True, freeze_at=150)
    _compare('backstepping', {'derivatives': 'nominal'}, seed=7, refs_per_plant=True)


@pytest.mark.parametrize('law', ['robust', 'paper', 'backstepping', 'pid'])
def test_result_of_a_plant_does_not_depend_on_its_batch(law: str) -> None:
    """Bit for bit: plant i gives the same torques alone, in a pair, or among six."""
    params = validate(defaults(law))
    eta, nu, z_dot, tau_ach = _states(9, N, 200)
    ref_fn = SinusoidReference()
    runs = {}
    for sub in ((0,), (0, 1), tuple(range(N))):
        batch = make_batch_controller(params, len(sub))
        idx = list(sub)
        runs[sub] = np.array([batch.step(eta[k][:, idx], nu[k][:, idx], z_dot[k, idx],
                                         ref_fn(k * DT), DT, tau_ach[k, idx])[0]
                              for k in range(200)])
    full = runs[tuple(range(N))]
    np.testing.assert_array_equal(runs[(0,)], full)
    np.testing.assert_array_equal(runs[(0, 1)], full)

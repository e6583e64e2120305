"""The scalar and batch faces of every law: lifecycle, snapshots, input checks."""
from __future__ import annotations

import numpy as np
import pytest

from auv_dive_control.errors import ParameterError
from auv_dive_control.laws.learning import EXTRA, PLANAR
from auv_dive_control.laws import (ControllerSnapshot, law_names, make_batch_controller,
                                   make_controller, update_params, validate)
from auv_dive_control.reference import Reference, SinusoidReference
from auv_dive_control.state import VehicleState
from auv_dive_core import specialise as specialise_module

LAWS = law_names()


def _state(**over) -> VehicleState:
    base = dict(t=0.0, eta=np.array([0, 0, 10.2, 0, 0.05, 0.0]),
                nu=np.array([1.54, 0, 0.01, 0, 0.01, 0.0]), z_dot=0.1)
    base.update(over)
    return VehicleState(**base)


def _walk(n: int, seed: int = 0) -> list[tuple[VehicleState, Reference]]:
    rng = np.random.default_rng(seed)
    ref = SinusoidReference()
    out = []
    for k in range(n):
        t = 0.02 * k
        out.append((VehicleState(t, np.array([0.0, 0.0, 10.0 + 0.5 * rng.normal(),
                                              0.05 * rng.normal(), 0.3 * rng.normal(), 0.1]),
                                 np.array([1.5, 0.01, 0.05 * rng.normal(), 0.01,
                                           0.1 * rng.normal(), 0.02]),
                                 0.2 * rng.normal(), 0.3 * rng.normal()), ref(t)))
    return out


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
    with pytest.raises(ValueError, match=r'must have shape \(6,\)'):
        c.step(_state(nu=np.zeros(5)), ref, 0.02)
    assert c.get_state() is not before and c.get_state().state is before.state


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
        assert all(isinstance(x, float) for x in outs[-1])
    assert outs[0] == outs[1]


@pytest.mark.parametrize('law', LAWS)
def test_snapshot_round_trip_is_exact_and_reset_restarts(law: str) -> None:
    params = {'law': law}
    if law in ('paper', 'robust'):
        params['saturation_adaptation'] = 'compensate'
    c = make_controller(params)
    walk = _walk(400)
    for s, r in walk[:200]:
        c.step(s, r, 0.02)
    c.freeze(True)
    saved = c.get_state()
    assert isinstance(saved, ControllerSnapshot) and saved.frozen
    out1 = [(c.step(s, r, 0.02), c.internals().tolist()) for s, r in walk[200:]]
    fresh = make_controller(params)
    fresh.set_state(saved)
    assert fresh.frozen
    assert fresh.internals().tolist() == np.array(saved.internals, dtype=float).tolist()
    out2 = [(fresh.step(s, r, 0.02), fresh.internals().tolist()) for s, r in walk[200:]]
    assert out1 == out2
    c.reset()
    assert c.frozen
    _assert_same(c.state, make_controller(params).state)


def _assert_same(a: object, b: object) -> None:
    """Equal state values (nested tuples of floats, bools and arrays)."""
    if isinstance(a, tuple):
        assert type(a) is type(b) and len(a) == len(b)      # type: ignore[arg-type]
        for x, y in zip(a, b):                               # type: ignore[call-overload]
            _assert_same(x, y)
    else:
        np.testing.assert_array_equal(a, b)


def test_set_state_rejects_a_foreign_snapshot() -> None:
    c, p = make_controller({'law': 'robust'}), make_controller({'law': 'pid'})
    with pytest.raises(ValueError, match="snapshot of law 'robust', got 'pid'"):
        c.set_state(p.get_state())
    with pytest.raises(ValueError, match="snapshot of law 'robust', got 'dict'"):
        c.set_state({'W_hat': 0})                                   # type: ignore[arg-type]
    snap = make_controller({'law': 'paper'}).get_state()
    with pytest.raises(ValueError, match="snapshot of law 'robust', got 'paper'"):
        c.set_state(snap)
    with pytest.raises(ValueError, match='state of type PidState'):
        c.set_state(snap._replace(law='robust', state=p.state))
    many = make_batch_controller({'law': 'robust'}, 3)
    with pytest.raises(ValueError, match='snapshot of a batch of 3, this controller runs '
                                         'one vehicle'):
        c.set_state(many.get_state())
    with pytest.raises(ValueError, match='snapshot of one vehicle, this controller runs a '
                                         'batch of 3'):
        many.set_state(c.get_state())


def test_inputs_are_copied_not_kept() -> None:
    """Changing the caller's arrays after a step does not change the law's state."""
    a, b = make_controller({'law': 'robust'}), make_controller({'law': 'robust'})
    walk = _walk(20, seed=3)
    for s, r in walk:
        nu = s.nu.copy()
        a.step(s, r, 0.02)
        s.nu[:] = 99.0                       # the caller reuses its buffer
        b.step(s._replace(nu=nu), r, 0.02)
    assert a.step(*walk[0], 0.02) == b.step(*walk[0], 0.02)


def test_live_update_keeps_estimates_and_retunes() -> None:
    c = make_controller({'law': 'robust'})
    snap = c.get_state()
    c.set_state(snap._replace(state=snap.state._replace(L_hat=(0.1, 0.2, 0.3, 0.0, 0.5),
                                                        d_hat=0.4)))
    new = update_params(c, {'k1': 0.5, 'w.gamma': 0.05})
    assert c.params is new and new['k1'] == 0.5
    assert c.state.L_hat == (0.1, 0.2, 0.3, 0.0, 0.5) and c.state.d_hat == 0.4
    update_params(c, {'bias.max': 0.25})            # the estimate is re-projected
    assert c.state.d_hat == 0.25
    with pytest.raises(ParameterError, match='k2 must be > 0'):
        update_params(c, {'k2': -1.0})
    assert c.params['k2'] == 1.5 and c.params['k1'] == 0.5
    with pytest.raises(ParameterError, match='read-only'):
        update_params(c, {'law': 'pid'})
    with pytest.raises(ValueError, match="cannot switch law 'robust' -> 'pid'"):
        c.set_params(validate({'law': 'pid'}))


N = 4


def _batch_inputs(n: int = N) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    eta = np.zeros((6, n))
    eta[2] = 10.0 + np.linspace(0.0, 1.0, n)
    nu = np.zeros((6, n))
    nu[0] = 1.54
    return eta, nu, np.full(n, 0.1)


def test_batch_rejects_bad_input_naming_it_and_keeps_the_state() -> None:
    batch = make_batch_controller(validate({'law': 'robust'}), N)
    eta, nu, z_dot = _batch_inputs()
    ref = Reference(10.0, 0.1, 0.0)
    batch.step(eta, nu, z_dot, ref, 0.02)
    before, ints = batch.state, batch.internals()
    bad = nu.copy()
    bad[4, 3] = np.nan
    with pytest.raises(ValueError, match=r'nu is not finite \(first at index \(4, 3\)\)'):
        batch.step(eta, bad, z_dot, ref, 0.02)
    with pytest.raises(ValueError, match=r'z_d is not finite \(first at index \(2,\)\)'):
        batch.step(eta, nu, z_dot, Reference(np.array([1.0, 2.0, np.nan, 3.0]), 0.0, 0.0),
                   0.02)
    with pytest.raises(ValueError, match='dt must be > 0'):
        batch.step(eta, nu, z_dot, ref, 0.0)
    with pytest.raises(ValueError, match=r'eta and nu must be \(6, 4\)'):
        batch.step(eta[:, :3], nu, z_dot, ref, 0.02)
    assert batch.state is before
    np.testing.assert_array_equal(batch.internals(), ints)
    with pytest.raises(KeyError, match="no internal 'nope'"):
        batch.internal('nope')
    with pytest.raises(ValueError, match='n >= 1'):
        make_batch_controller(validate({'law': 'pid'}), 0)


@pytest.mark.parametrize('law', LAWS)
def test_batch_internals_layout(law: str) -> None:
    batch = make_batch_controller({'law': law}, N)
    eta, nu, z_dot = _batch_inputs()
    tau = batch.step(eta, nu, z_dot, Reference(10.0, 0.1, 0.0), 0.02, np.zeros(N))
    ints = batch.internals()
    assert tau.shape == (N,) and ints.shape == (len(batch.internal_names), N)
    for i, name in enumerate(batch.internal_names):
        one = batch.internal(name)
        assert one.shape == (N,) and one.dtype == float
        np.testing.assert_array_equal(one, ints[i])
    one[:] = 7.0                                      # copies: the law is not touched
    tau[:] = 7.0
    np.testing.assert_array_equal(batch.internals(), ints)


def test_batch_reset_and_snapshot() -> None:
    batch = make_batch_controller({'law': 'robust', 'w.init': 0.02}, N)
    eta, nu, z_dot = _batch_inputs()
    ref = SinusoidReference()
    first = [batch.step(eta, nu, z_dot + 0.01 * k, ref(0.02 * k), 0.02) for k in range(30)]
    saved = batch.get_state()
    more = [batch.step(eta, nu, z_dot, ref(0.6 + 0.02 * k), 0.02) for k in range(10)]
    batch.set_state(saved)
    np.testing.assert_array_equal(
        more, [batch.step(eta, nu, z_dot, ref(0.6 + 0.02 * k), 0.02) for k in range(10)])
    batch.reset()
    # the planar weights start at W0 = w.init in scaled units: W_hat = w.init / scale
    scales = np.array([sc for _, sc in PLANAR + EXTRA])[:, None]
    np.testing.assert_allclose(batch.state.W_hat * scales, 0.02, rtol=1e-15)
    np.testing.assert_array_equal(
        first, [batch.step(eta, nu, z_dot + 0.01 * k, ref(0.02 * k), 0.02) for k in range(30)])


# the shipped laws and the option branches of the adaptive law
SPECIALISED = [
    ('robust', {}), ('paper', {}), ('backstepping', {}), ('pid', {}),
    ('robust', {'saturation_adaptation': 'compensate', 'derivatives': 'nominal'}),
    ('robust', {'saturation_adaptation': 'freeze', 'discretisation': 'euler',
                'filter.rate_feedforward': False}),
    ('robust', {'gain_term': 'L4', 'projection': False, 'w.init': 0.01,
                'actuator_model': 'ideal', 'u0_source': 'param', 'authority': 'fixed'}),
    ('robust', {'learning.enabled': False, 'learning.feedforward': 'state',
                'bias.depth_gamma': 0.0, 'z_filter.enabled': False}),
    ('paper', {'bias.gamma': 0.2, 'z_filter.enabled': True, 'adapt.leakage_sign': 1}),
    ('pid', {'feedforward': False, 'ki_z': 0.0}),
]


@pytest.mark.parametrize('law, changes', SPECIALISED)
def test_the_specialised_step_is_the_step_bit_for_bit(law: str, changes: dict) -> None:
    """The facade runs the law's step specialised for its settings: the same numbers."""
    fast = make_controller(validate({'law': law, **changes}))
    plain = make_controller(validate({'law': law, **changes}))
    plain._step = plain.spec.step                 # the step as written
    assert fast._step is not fast.spec.step       # (the facade did specialise it)
    walk = _walk(600, seed=4)
    for k, (state, ref) in enumerate(walk):
        if k == 300:
            fast.freeze(True)
            plain.freeze(True)
        if k == 400:
            fast.freeze(False)
            plain.freeze(False)
        a, b = fast.step(state, ref, 0.02), plain.step(state, ref, 0.02)
        assert repr(a) == repr(b), k
        assert fast.internals().tobytes() == plain.internals().tobytes(), k
    # a live gain update re-specialises for the new settings, without compiling anew
    compiled = sum(map(len, specialise_module._CACHE.values()))
    update_params(fast, {'k3' if law != 'pid' else 'kp_z': 3.0})
    assert sum(map(len, specialise_module._CACHE.values())) == compiled
    update_params(plain, {'k3' if law != 'pid' else 'kp_z': 3.0})
    plain._step = plain.spec.step
    for state, ref in walk[:50]:
        assert repr(fast.step(state, ref, 0.02)) == repr(plain.step(state, ref, 0.02))

"""The vehicle-model seam: REMUS 100, the 3-state model and a toy model through one plant."""
from __future__ import annotations

import math

import numpy as np
import pytest

from auv_dive_core.backend import SCALAR, batch
from auv_dive_core.errors import ConfigError
from auv_dive_sim import diving3
from auv_dive_sim.diving3 import DIVING3, Diving3Params
from auv_dive_sim.integrators import rk4_step
from auv_dive_sim.models import MODELS
from auv_dive_sim.plant import ActuatorCommand, Plant, SimConfig
from auv_dive_sim.remus100 import REMUS100, derivatives, load_params, pitch_terms
from auv_dive_sim.vehicle_model import SIGNALS

from .toy_models import TOY, ToyParams, exact_toy

X12 = [0.0, 0.0, 10.0, 0.05, 0.1, 0.2, 1.5, 0.02, 0.05, 0.1, -0.05, 0.08]
U9 = [0.1, -0.08, 3.9, -0.543, 0.5, 0.1, -0.2, 0.05, 0.01]


@pytest.fixture(scope='module')
def remus():
    return load_params()


def test_registry_and_layouts() -> None:
    assert dict(MODELS) == {'remus100': REMUS100, 'diving3': DIVING3}
    for model in (REMUS100, DIVING3, TOY):
        assert set(model.input_names) <= set(SIGNALS)
        assert {'z', 'q'} <= set(model.state_names)
    assert len(REMUS100.state_names) == 12 and REMUS100.input_names == SIGNALS
    assert 'Mqq' in REMUS100.coefficient_names and 'Muu_ds' not in REMUS100.coefficient_names


@pytest.mark.parametrize('model', [REMUS100, DIVING3])
def test_derivative_is_pure_and_rhs_is_the_same_function(model, remus) -> None:
    params = remus if model is REMUS100 else Diving3Params.from_vehicle(remus)
    x = X12 if model is REMUS100 else [11.0, 0.1, -0.05, 3.0]
    u = U9 if model is REMUS100 else [1.2, 0.01]
    x0, u0 = list(x), list(u)
    out = model.derivative(0.0, x, u, params)
    assert out is not x and x == x0 and u == u0          # never mutates its inputs
    f, c = model.rhs(params, SCALAR)
    assert f(x, u, c) == out
    # the batch form: rows of (k, n) arrays, per-vehicle stacked coefficients
    xb = np.tile(np.array(x)[:, None], (1, 3))
    ub = [np.full(3, v) for v in u]
    fb, cb = model.rhs(model.stack([params] * 3), batch(3))
    rows = fb(xb, ub, cb)
    np.testing.assert_allclose(np.array(rows), np.tile(np.array(out)[:, None], (1, 3)),
                               rtol=1e-14, atol=1e-15)
    np.testing.assert_array_equal(xb, np.tile(np.array(x)[:, None], (1, 3)))


def test_remus_pitch_terms_split_and_array_front_end(remus) -> None:
    terms = REMUS100.pitch_terms(X12, U9, remus)
    q_dot = derivatives(0.0, np.array(X12), np.array(U9), remus)[10]
    np.testing.assert_allclose(terms.f_q + terms.b * terms.tau, q_dot, rtol=1e-12)
    assert terms.b == remus.pitch_gain and terms.b_inv_f_q == terms.f_q / terms.b
    np.testing.assert_allclose(pitch_terms(0.0, np.array(X12), np.array(U9), remus),
                               (terms.f_q, terms.b, terms.tau), rtol=1e-15)
    # the achieved torque: ideal torque + Muu_ds u_r^2 ds with u_r through the water
    u_r = REMUS100.surge_through_water(X12, U9[5:8])
    np.testing.assert_allclose(terms.tau, U9[4] + remus.Muu_ds * u_r ** 2 * U9[0],
                               rtol=1e-14)


def test_diving3_model_is_the_papers_three_states(remus) -> None:
    p = Diving3Params.from_vehicle(remus)
    x = [12.0, 0.2, -0.05, 7.0]
    d = DIVING3.derivative(0.0, x, [1.5, p.dfz_gain], p)
    np.testing.assert_allclose(d[:3], diving3.derivatives(0.0, np.array(x[:3]), 1.5, p),
                               rtol=1e-14)
    np.testing.assert_allclose(d[3], p.u0 * math.cos(0.2), rtol=1e-15)
    f_q, b, bif = diving3.pitch_terms(np.array(x[:3]), p)
    assert DIVING3.pitch_terms(x, [1.5, 0.01], p) == (f_q, b, bif, 1.5)


def test_perturb_scales_and_validates(remus) -> None:
    out = REMUS100.perturb(remus, {'Mqq': 1.2, 'Zww': 0.8})
    assert out.Mqq == remus.Mqq * 1.2 and out.Zww == remus.Zww * 0.8
    assert out.Muw == remus.Muw and remus.Mqq == -188.0     # the nominal is not mutated
    with pytest.raises(ConfigError, match=r"unknown REMUS 100 coefficients \['Mfoo'\]"):
        REMUS100.perturb(remus, {'Mfoo': 1.1})
    with pytest.raises(ConfigError, match='not positive definite'):
        REMUS100.perturb(remus, {'Mq_dot': -1.0})
    p3 = DIVING3.perturb(Diving3Params.from_vehicle(remus), {'b': 1.1})
    assert p3.b == pytest.approx(1.1 / (remus.Iyy - remus.Mq_dot), rel=1e-15)
    with pytest.raises(ConfigError, match='unknown 3-state model coefficients'):
        DIVING3.perturb(p3, {'Xuu': 1.0})


def test_diving3_through_the_plant_equals_an_independent_rk4(remus) -> None:
    """The plant's 3-state run = RK4 of diving3.derivatives with the torque held."""
    p = Diving3Params.from_vehicle(remus, 1.54, 0.01)
    plant = Plant(p, SimConfig(dt=0.02, initial_eta=(0.0, 0.0, 10.0, 0.0, 0.05, 0.0)),
                  model=DIVING3)
    x = np.array([10.0, 0.05, 0.0])
    for k in range(200):
        tau = 2.0 * math.sin(0.1 * k)
        plant.step(0.1, ActuatorCommand(pitch_torque=tau))
        for _ in range(5):
            x = rk4_step(diving3.derivatives, 0.0, x, tau, p, 0.02)
    np.testing.assert_allclose(plant.x[:3], x, rtol=1e-12, atol=1e-12)
    meas = plant.measure()
    assert meas.stern_plane == 0.0 and meas.pitch_torque == tau
    np.testing.assert_allclose(meas.eta[[2, 4]], x[:2], rtol=1e-12)
    np.testing.assert_allclose(meas.nu, [1.54, 0, 0, 0, x[2], 0], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(meas.z_dot, -1.54 * x[1] + 0.01 * x[0], rtol=1e-12)
    assert 0.9 * 1.54 * 20.0 < meas.eta[0] <= 1.54 * 20.0     # along-track distance
    truth = plant.truth()
    np.testing.assert_allclose(truth['f_q'] + truth['b'] * truth['tau'], truth['q_dot'],
                               rtol=1e-12)


def test_plant_refuses_models_it_cannot_drive(remus) -> None:
    p = Diving3Params.from_vehicle(remus)
    with pytest.raises(ConfigError, match="no stern planes: actuator_mode must be 'ideal'"):
        Plant(p, SimConfig(actuator_mode='fins'), model=DIVING3)

    class Odd(type(TOY)):  # type: ignore[misc]
        input_names = ('pitch_torque', 'laser')

    with pytest.raises(ConfigError, match=r"inputs \['laser'\] the plant does not make"):
        Plant(ToyParams(), SimConfig(), model=Odd())
    with pytest.raises(ValueError, match=r'x0 must be a finite array of shape \(3,\)'):
        Plant(ToyParams(), SimConfig(), x0=np.zeros(12), model=TOY)


def test_a_third_model_through_the_same_plant_matches_its_exact_solution() -> None:
    """The toy double integrator: RK4 is exact on its cubic solution (c = 0)."""
    p = ToyParams(inertia=8.0, u0=1.5)
    plant = Plant(p, SimConfig(dfz_enabled=False), model=TOY)
    plant.step(4.0, ActuatorCommand(pitch_torque=2.0))
    np.testing.assert_allclose(plant.x, exact_toy(10.0, 2.0, 4.0, p), rtol=1e-12)
    truth = plant.truth()
    assert truth['b'] == 1.0 / 8.0 and truth['tau'] == 2.0 and math.isnan(truth['thrust'])
    # one batch of three toys with different inertias = three toys alone, bit for bit
    ps = [ToyParams(inertia=i) for i in (4.0, 8.0, 16.0)]
    many = Plant.batch(ps, [SimConfig(dfz_enabled=False)] * 3, model=TOY)
    many.step(4.0, ActuatorCommand(pitch_torque=np.array([1.0, 2.0, 3.0])))
    for i, (pi, tau) in enumerate(zip(ps, (1.0, 2.0, 3.0))):
        one = Plant(pi, SimConfig(dfz_enabled=False), model=TOY)
        one.step(4.0, ActuatorCommand(pitch_torque=tau))
        np.testing.assert_allclose(many.x[:, i], one.x, rtol=1e-15)
        np.testing.assert_allclose(many.x[:, i], exact_toy(10.0, tau, 4.0, pi), rtol=1e-12)

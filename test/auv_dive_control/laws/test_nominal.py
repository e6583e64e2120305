"""Non-adaptive backstepping: with the exact model the pitch-rate error obeys the design."""
from __future__ import annotations

import numpy as np

from auv_dive_control.laws import make_controller
from auv_dive_control.reference import Reference, SinusoidReference
from auv_dive_control.state import VehicleState
from auv_dive_sim.diving3 import Diving3Params, derivatives
from auv_dive_sim.remus100 import load_params


def test_exact_model_gives_design_error_dynamics() -> None:
    """rho e_q' = -k3 e_q - e_theta exactly when the nominal model is the plant (nominal
    derivatives, no limits hit): checked with the plant's own q' (independent of the law)."""
    p = Diving3Params.from_vehicle(load_params())
    c = make_controller({'law': 'backstepping', 'derivatives': 'nominal', 'q_max': 10.0,
                         'tau_max': 1000.0, 'theta_max': 1.5,
                         'model.rho': 1.0 / p.b, 'model.m_qq': p.m_qq, 'model.m_uq': p.m_uq,
                         'model.m_uw': 0.0, 'model.m_ww': 0.0, 'model.zg_w': p.zg_w})
    ref = SinusoidReference()
    names = c.internal_names
    rng = np.random.default_rng(0)
    for k in range(20):
        x = np.array([10.0 + rng.normal(), 0.3 * rng.normal(), 0.1 * rng.normal()])
        xd0 = derivatives(0.0, x, 0.0, p)
        state = VehicleState(0.1 * k, np.array([0, 0, x[0], 0, x[1], 0.0]),
                             np.array([p.u0, 0, 0, 0, x[2], 0.0]), xd0[0])
        tau = c.step(state, ref(0.1 * k), 0.1)
        v = dict(zip(names, c.internals()))
        assert v['saturated'] == 0.0
        q_dot = derivatives(0.0, x, tau, p)[2]
        e_q_dot = q_dot - v['q_d_dot']
        np.testing.assert_allclose(e_q_dot / p.b, -20.0 * v['e_q'] - v['e_theta'],
                                   rtol=1e-10, atol=1e-12)


def _ints(c) -> dict[str, float]:
    return dict(zip(c.internal_names, c.internals().tolist()))


def test_model_terms_and_torque_by_hand() -> None:
    """M = Mqq q|q| + Muq u q + Muw u w + Mww w|w| - zgW sin(theta); every term exercised,
    tau = -M + rho q_d' - k3 e_q - (e_theta - xi_theta)."""
    m = {'model.rho': 7.5, 'model.m_qq': -150.0, 'model.m_uq': -3.0, 'model.m_uw': 20.0,
         'model.m_ww': 4.0, 'model.zg_w': 6.0}
    c = make_controller({'law': 'backstepping', 'tau_max': 1000.0, 'q_max': 10.0, **m})
    ref = Reference(10.0, 0.1, 0.0)
    for k, (u, w, q, theta) in enumerate(((1.4, 0.1, -0.05, 0.2), (1.5, -0.08, 0.04, -0.1),
                                          (1.45, 0.05, 0.06, 0.05))):
        state = VehicleState(0.02 * k, np.array([0.0, 0.0, 10.3, 0.0, theta, 0.0]),
                             np.array([u, 0.0, w, 0.0, q, 0.0]), 0.05)
        tau = c.step(state, ref, 0.02)
        v = _ints(c)
        moment = (-150.0 * q * abs(q) - 3.0 * u * q + 20.0 * u * w + 4.0 * w * abs(w)
                  - 6.0 * np.sin(theta))
        np.testing.assert_allclose(v['M_nominal'], moment, rtol=1e-13)
        expect = (-moment + 7.5 * v['q_d_dot'] - 20.0 * v['e_q']
                  - (v['e_theta'] - v['xi_theta']))
        np.testing.assert_allclose(tau, expect, rtol=1e-12)
    assert v['xi_theta'] != 0.0 and v['q_d_dot'] != 0.0

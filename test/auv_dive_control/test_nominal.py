"""Non-adaptive backstepping: with the exact model the pitch-rate error obeys the design."""
from __future__ import annotations

import numpy as np

from auv_dive_control.laws import make_controller
from auv_dive_control.reference import SinusoidReference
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

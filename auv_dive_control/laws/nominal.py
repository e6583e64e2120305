"""
Non-adaptive backstepping on the nominal pitch model (baseline law ``backstepping``).

Same steps 1-2 as the adaptive law (``theta_d``, ``q_d``, command filters,
compensated errors; :mod:`auv_dive_control.laws.kinematics`) with ``L_hat = 0``; step 3
cancels the *assumed* pitch dynamics

``rho q' = M(x) + tau``,  ``M = Mqq q|q| + Muq u q + Muw u w + Mww w|w| - zgW sin(theta)``

with ``tau = -M_nom(x) + rho_nom q_d' - k3 e_q - e_theta`` (all ``model.*`` parameters are
the coefficients the controller assumes; the plant may differ). Shipped with robust's
exact, rate-fed-forward command filters (any control rate) and the envelope barrier.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from auv_dive_control.laws.kinematics import (KINEMATICS_PARAMS, KinSettings, KinState,
                                              compensate, kin_check, kin_initial,
                                              kin_settings, kinematics, period_error)
from auv_dive_control.laws.spec import (ControllerParams, LawInputs, LawSpec, ParamSpec,
                                        float_param, positive, with_defaults)
from auv_dive_core.backend import ArrayNamespace, V

__all__ = ['NOMINAL_INTERNALS', 'NominalSettings', 'LAW_SPECS', 'nominal_moment', 'step']

NOMINAL_INTERNALS: tuple[str, ...] = (
    'e_z', 'e_theta', 'e_q', 'theta_d', 'q_d', 'theta_d_dot', 'q_d_dot', 'M_nominal',
    'tau_raw', 'tau_cmd', 'saturated', 'xi_z', 'xi_theta', 'xi_q')

_MODEL_PARAMS: tuple[ParamSpec, ...] = (
    positive('model.rho', 8.33, 'nominal Iyy - Mq_dot', 'kg m^2'),
    float_param('model.m_qq', -188.0, 'nominal Mqq', 'kg m^2'),
    float_param('model.m_uq', -2.0, 'nominal Muq', 'kg m'),
    float_param('model.m_uw', 24.0, 'nominal Muw', 'kg'),
    float_param('model.m_ww', 3.18, 'nominal Mww', 'kg'),
    float_param('model.zg_w', 5.8604, 'nominal zg W (metacentric restoring moment)', 'N m'),
)


@dataclass(frozen=True, slots=True)
class NominalSettings:
    """Kinematic gains and the assumed pitch model (``model.*``)."""

    kin: KinSettings
    rho: float
    m_qq: float
    m_uq: float
    m_uw: float
    m_ww: float
    zg_w: float


def settings(params: ControllerParams, xp: ArrayNamespace[Any]) -> NominalSettings:
    """Unpack validated parameters once."""
    v = params.values
    return NominalSettings(kin_settings(v, v['model.rho']), v['model.rho'], v['model.m_qq'],
                           v['model.m_uq'], v['model.m_uw'], v['model.m_ww'], v['model.zg_w'])


def max_period(s: NominalSettings) -> float:
    """
    Longest control period, s: ``1.25 model.rho / k3``.

    The sampled pitch-rate loop ``rho e_q+ = rho e_q - k3 T e_q`` (torque held over T)
    has the discrete gain ``k3 T / rho``; the law keeps its accuracy up to about 1.2
    (the filters are exact, so nothing else limits the rate).
    """
    return 1.25 * s.rho / s.kin.k3


def initial(s: NominalSettings, xp: ArrayNamespace[V]) -> KinState[V]:
    """Command filters and compensating signals at zero."""
    return kin_initial(xp)


def nominal_moment(s: NominalSettings, inp: LawInputs[V], xp: ArrayNamespace[V]) -> V:
    """Assumed hydrodynamic + hydrostatic pitch moment M (N m) at the measured state."""
    u, w, q = inp.u, inp.w, inp.q
    out: V = (s.m_qq * q * xp.abs(q) + s.m_uq * u * q + s.m_uw * u * w
              + s.m_ww * w * xp.abs(w) - s.zg_w * xp.sin(inp.theta))
    return out


def step(s: NominalSettings, k: KinState[V], inp: LawInputs[V], dt: float,
         xp: ArrayNamespace[V]) -> tuple[KinState[V], V, tuple[V | float, ...]]:
    """One control step: torque (N m, clipped at tau_max), new state and internals."""
    ks = s.kin
    if dt > max_period(s) * (1.0 + 1e-9):
        raise period_error('backstepping', dt, max_period(s), '1.25 model.rho / k3')
    e_z = inp.z - inp.z_d
    o = kinematics(ks, k, inp, dt, xp, e_z, 0.0, 1.0)
    m_nom = nominal_moment(s, inp, xp)
    tau: V = -m_nom + s.rho * o.q_c_dot - ks.k3 * o.e_q - o.v_theta
    saturated = xp.abs(tau) > ks.tau_max
    tau_cmd = xp.clip(tau, -ks.tau_max, ks.tau_max)
    xi_z, xi_th, xi_q = compensate(ks, k, o, 0.0, s.rho, dt)
    new = KinState(True, o.th_c, o.th_c_dot, o.q_c, o.q_c_dot, xi_z, xi_th, xi_q,
                   inp.z_d_ddot, tau_cmd)
    internals: tuple[V | float, ...] = (
        e_z, o.e_theta, o.e_q, o.th_c, o.q_c, o.th_c_dot, o.q_c_dot, m_nom, tau, tau_cmd,
        saturated, k.xi_z, k.xi_th, k.xi_q)
    return new, tau_cmd, internals


_DEFAULTS: dict[str, Any] = {
    'k1': 0.6, 'k2': 1.5, 'k3': 20.0, 'derivatives': 'filter', 'compensated': True,
    'theta_max': 0.6, 'q_max': 0.2, 'tau_max': 3.5, 'discretisation': 'exact',
    'filter.rate_feedforward': True, 'envelope.rate': 0.3,
}

LAW_SPECS = (
    LawSpec('backstepping', 'non-adaptive backstepping on the nominal Prestero pitch model '
            "(baseline), robust's kinematic gains and filters",
            with_defaults(KINEMATICS_PARAMS + _MODEL_PARAMS, _DEFAULTS), settings, initial,
            step, NOMINAL_INTERNALS, kin_check, max_period=max_period),
)

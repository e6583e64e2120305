"""
Non-adaptive backstepping on the nominal pitch model (baseline law ``backstepping``).

Same steps 1-2 as the adaptive law (``theta_d``, ``q_d``, command filters,
compensated errors) with ``L_hat = 0``; step 3 cancels the *assumed* pitch dynamics

``rho q' = M(x) + tau``,  ``M = Mqq q|q| + Muq u q + Muw u w + Mww w|w| - zgW sin(theta)``

with ``tau = -M_nom(x) + rho_nom q_d' - k3 e_q - e_theta`` (all ``model.*`` parameters are
the coefficients the controller assumes; the plant may differ).
"""
from __future__ import annotations

import math

from auv_dive_control.backstepping import BacksteppingKinematics, _clip, check_finite
from auv_dive_control.params import ControllerParams
from auv_dive_control.reference import Reference
from auv_dive_control.state import VehicleState

__all__ = ['NominalBackstepping', 'NOMINAL_INTERNALS']

NOMINAL_INTERNALS: tuple[str, ...] = (
    'e_z', 'e_theta', 'e_q', 'theta_d', 'q_d', 'theta_d_dot', 'q_d_dot', 'M_nominal',
    'tau_raw', 'tau_cmd', 'saturated', 'xi_z', 'xi_theta', 'xi_q')


class NominalBackstepping(BacksteppingKinematics):
    """Backstepping with a fixed nominal model; ``step`` returns pitch torque, N m."""

    internal_names = NOMINAL_INTERNALS

    def set_params(self, params: ControllerParams) -> None:
        """Apply new gains/model coefficients without resetting filters."""
        super().set_params(params)
        v = params.values
        self._rho_n = v['model.rho']
        self._mqq, self._muq = v['model.m_qq'], v['model.m_uq']
        self._muw, self._mww, self._zgw = v['model.m_uw'], v['model.m_ww'], v['model.zg_w']

    def nominal_moment(self, theta: float, nu) -> float:
        """Assumed hydrodynamic + hydrostatic pitch moment M (N m) at the state."""
        u, w, q = float(nu[0]), float(nu[2]), float(nu[4])
        return (self._mqq * q * abs(q) + self._muq * u * q + self._muw * u * w
                + self._mww * w * abs(w) - self._zgw * math.sin(theta))

    def step(self, state: VehicleState, ref: Reference, dt: float) -> float:
        """Compute the pitch torque (N m) for ``state``."""
        check_finite(state, ref, dt)
        eta, nu = state.eta, state.nu
        z, theta, q = float(eta[2]), float(eta[4]), float(nu[4])
        self._update_accel(nu, dt)
        e_z = z - ref.z_d
        (theta_d0, e_th, v_th, q_d0, e_q, q_c_dot, th_c, th_c_dot,
         q_c) = self._kinematics(z, theta, q, float(state.z_dot), ref, dt, 0.0, 0.0, 0.0,
                                 0.0, e_z, 0.0, 1.0)
        m_nom = self.nominal_moment(theta, nu)
        tau = -m_nom + self._rho_n * q_c_dot - self._k3 * e_q - v_th
        saturated = abs(tau) > self._tau_max
        tau_cmd = _clip(tau, self._tau_max)
        xi = (self._xi_z, self._xi_th, self._xi_q)
        self._compensate(dt, theta_d0, q_d0, 0.0, self._rho_n)
        self._last = (e_z, e_th, e_q, th_c, q_c, th_c_dot, q_c_dot, m_nom, tau, tau_cmd,
                      float(saturated), xi[0], xi[1], xi[2])
        self._finish(ref.z_d_ddot, tau_cmd)
        return tau_cmd

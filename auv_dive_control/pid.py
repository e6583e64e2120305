"""
Successive-loop PID depth autopilot (baseline law ``pid``).

Outer loop: depth error -> pitch command
``theta_d = sat(-z_d'/u0 [feedforward] + kp_z e_z + ki_z I_z + kd_z (z' - z_d'))``;
inner loop: pitch error -> torque
``tau = sat(-(kp_theta e_theta + ki_theta I_theta + kd_theta q))`` (rate damping on the
measured q, so ``q_d = 0``). Anti-windup: conditional integration (an integrator holds
while its loop's output is saturated and the error would push it further) plus clamps
on each integrator's contribution. With ``z_filter.enabled`` the law uses the complementary
depth filter's ``z_f`` (:mod:`auv_dive_control.depth_filter`) instead of the measured depth.
"""
from __future__ import annotations

import numpy as np

from auv_dive_control.backstepping import check_finite
from auv_dive_control.depth_filter import DepthFilter
from auv_dive_control.params import ControllerParams
from auv_dive_control.reference import Reference
from auv_dive_control.state import VehicleState

__all__ = ['PidAutopilot', 'PID_INTERNALS']

PID_INTERNALS: tuple[str, ...] = (
    'e_z', 'e_theta', 'e_q', 'theta_d', 'q_d', 'I_z', 'I_theta', 'tau_raw', 'tau_cmd',
    'saturated', 'theta_saturated')


def _clip(x: float, lim: float) -> float:
    return lim if x > lim else (-lim if x < -lim else x)


class PidAutopilot:
    """Depth -> pitch -> torque PID; ``step`` returns pitch torque, N m (+ nose up)."""

    internal_names = PID_INTERNALS

    def __init__(self, params: ControllerParams) -> None:
        self.params = params
        self.set_params(params)
        self._frozen = False
        self.reset()

    def set_params(self, params: ControllerParams) -> None:
        """Apply new gains without resetting the integrators."""
        if params.law != 'pid':
            msg = f"cannot switch law 'pid' -> {params.law!r} on a live controller"
            raise ValueError(msg)
        self.params = params
        self._v = dict(params.values)
        omega, on = params.values['z_filter.omega'], bool(params.values['z_filter.enabled'])
        if not hasattr(self, '_zf'):
            self._zf = DepthFilter(omega, on)
        self._zf.omega, self._zf.enabled = omega, on

    def reset(self) -> None:
        """Zero the integrators and the depth filter."""
        self._iz = 0.0
        self._zf.reset()
        self._ith = 0.0
        self._last: tuple[float, ...] = (0.0,) * len(PID_INTERNALS)

    def freeze(self, frozen: bool) -> None:
        """Freeze (True) or resume the integrators (the PID's only adaptation)."""
        self._frozen = bool(frozen)

    def get_state(self) -> dict:
        """Return a copy of the integrator and depth-filter states."""
        return {'I_z': self._iz, 'I_theta': self._ith, 'frozen': self._frozen,
                'last': tuple(self._last), **self._zf.get_state()}

    def set_state(self, state: dict) -> None:
        """Restore a state from :meth:`get_state`."""
        self._iz, self._ith = state['I_z'], state['I_theta']
        self._frozen = state['frozen']
        self._last = tuple(state['last'])
        self._zf.set_state(state)

    def internals(self) -> np.ndarray:
        """Return the internals of the last step, ordered as ``internal_names``."""
        return np.array(self._last, dtype=float)

    def step(self, state: VehicleState, ref: Reference, dt: float) -> float:
        """Compute the pitch torque (N m) for ``state``; integrate by explicit Euler."""
        check_finite(state, ref, dt)
        v = self._v
        z, theta, q = float(state.eta[2]), float(state.eta[4]), float(state.nu[4])
        z = self._zf.step(z, float(state.z_dot), dt)     # z_f if z_filter.enabled
        e_z = z - ref.z_d
        ez_dot = float(state.z_dot) - ref.z_d_dot
        ff = -ref.z_d_dot / v['u0'] if v['feedforward'] else 0.0
        ki_z = v['ki_z']
        theta_raw = ff + v['kp_z'] * e_z + ki_z * self._iz + v['kd_z'] * ez_dot
        th_max = v['theta_max']
        theta_d = _clip(theta_raw, th_max)
        th_sat = theta_d != theta_raw
        e_th = theta - theta_d
        tau_raw = -(v['kp_theta'] * e_th + v['ki_theta'] * self._ith + v['kd_theta'] * q)
        tau_max = v['tau_max']
        tau = _clip(tau_raw, tau_max)
        sat = tau != tau_raw
        if not self._frozen:
            # conditional integration: hold when saturated and the error pushes outward
            if not (th_sat and e_z * theta_raw > 0.0) and ki_z > 0.0:
                lim = v['int_z_max'] / ki_z
                self._iz = _clip(self._iz + dt * e_z, lim)
            ki_t = v['ki_theta']
            if not (sat and -e_th * tau_raw > 0.0) and ki_t > 0.0:
                lim = v['int_theta_max'] / ki_t
                self._ith = _clip(self._ith + dt * e_th, lim)
        self._last = (e_z, e_th, q, theta_d, 0.0, self._iz, self._ith, tau_raw, tau,
                      float(sat), float(th_sat))
        return tau

"""
Steps 1-2 shared by the backstepping laws: errors, ``theta_d``, ``q_d`` and their rates.

Derivatives (parameter ``derivatives``):

* ``'nominal'``: ``theta_d'`` analytic from the measured depth rate ``z'`` (it holds the
  unknown dfz), ``theta_d''`` analytic with the nominal ``z'' = -u0 q``; ``z_d'''`` by a
  backward difference of ``z_d''``; the ``L_hat''`` terms are dropped (they are
  ``O(gamma)``).
* ``'filter'``: command-filtered backstepping (Farrell et al., 2009): ``theta_d`` and
  ``q_d`` pass through second-order filters (natural frequency omega, damping zeta,
  semi-implicit Euler at the control step) that supply ``theta_c, theta_c'`` and
  ``q_c, q_c'``; with ``compensated`` the filter (and pitch-limit) deficits feed the
  compensating signals ``xi_z, xi_theta, xi_q`` and adaptation runs on ``v = e - xi``.

Everything here is a pure function of (settings, state, inputs) over the backend ``xp``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Generic, Mapping, NamedTuple

from auv_dive_control.laws.spec import LawInputs, ParamSpec, float_param, nonnegative, positive
from auv_dive_core.backend import ArrayNamespace, V

__all__ = ['KINEMATICS_PARAMS', 'KinSettings', 'KinState', 'KinOut', 'kin_settings',
           'kin_initial', 'kinematics', 'compensate']

# Parameters of steps 1-2 (paper, robust, backstepping); defaults are the paper's.
KINEMATICS_PARAMS: tuple[ParamSpec, ...] = (
    positive('u0', 1.54, 'constant forward speed the law assumes', 'm/s'),
    positive('k1', 2.0, 'depth error gain k1 (3.4)', '1/s'),
    positive('k2', 3.0, 'pitch error gain k2 (3.9)', '1/s'),
    positive('k3', 2.0, 'pitch-rate error gain k3 (3.15)', 'N m s/rad'),
    ParamSpec('derivatives', 'nominal', str,
              "theta_d', q_d': 'nominal' = analytic with measured z' and z'' = -u0 q; "
              "'filter' = second-order command filters", choices=('nominal', 'filter')),
    positive('filter.omega_theta', 10.0, 'command filter natural frequency for theta_d',
             'rad/s'),
    positive('filter.omega_q', 20.0, 'command filter natural frequency for q_d', 'rad/s'),
    positive('filter.zeta', 1.0, 'command filter damping ratio'),
    ParamSpec('compensated', False, bool,
              'use compensated tracking errors (command-filtered backstepping)'),
    float_param('theta_max', 1.5707963267948966, 'pitch limit on theta_d', 'rad', 0.0,
                math.pi / 2, True),
    positive('q_max', 10.0, 'pitch-rate limit on q_d (robust: keeps u0 e_z from demanding '
             'more rate than the fins can make)', 'rad/s'),
    positive('tau_max', 1000.0, "assumed fin authority abs(Muu_ds) u0^2 ds_max; output clip",
             'N m'),
    nonnegative('accel_tau', 0.1,
                "time constant of the first-order filter on the backward-differenced nu "
                "giving eta'' (0 = raw one-step-delayed difference)", 's'),
)


@dataclass(frozen=True, slots=True)
class KinSettings:
    """Gains and options of steps 1-2 (units as in :data:`KINEMATICS_PARAMS`)."""

    u0: float
    k1: float
    k2: float
    k3: float
    filter: bool            # command filters (else analytic 'nominal' derivatives)
    omega_theta: float
    omega_q: float
    zeta: float
    comp: bool              # compensated errors (only with the command filters)
    theta_max: float
    q_max: float
    tau_max: float
    accel_tau: float


def kin_settings(v: Mapping[str, Any]) -> KinSettings:
    """Unpack the validated values of :data:`KINEMATICS_PARAMS`."""
    filt = v['derivatives'] == 'filter'
    return KinSettings(v['u0'], v['k1'], v['k2'], v['k3'], filt, v['filter.omega_theta'],
                       v['filter.omega_q'], v['filter.zeta'], bool(v['compensated']) and filt,
                       v['theta_max'], v['q_max'], v['tau_max'], v['accel_tau'])


class KinState(NamedTuple, Generic[V]):
    """
    State of steps 1-2: command filters, compensating signals, last ``z_d''`` and torque.

    ``init`` is False until the first step (the filters then start at their input).
    """

    init: bool
    th_c: V          # theta_c, rad (nominal derivatives: theta_d)
    th_c_dot: V      # theta_c', rad/s
    q_c: V           # q_c, rad/s (nominal derivatives: q_d)
    q_c_dot: V       # q_c', rad/s^2
    xi_z: V          # compensating signals, m, rad, rad/s
    xi_th: V
    xi_q: V
    zdd_prev: V      # z_d'' of the last step, m/s^2
    tau_prev: V      # torque commanded at the last step, N m


def kin_initial(xp: ArrayNamespace[V]) -> KinState[V]:
    """All filters and compensating signals at zero, before the first step."""
    z = xp.full(0.0)
    return KinState(False, z, z, z, z, z, z, z, z, z)


class KinOut(NamedTuple, Generic[V]):
    """What steps 1-2 hand to the torque step (and the new filter states)."""

    theta_d0: V      # unclipped theta_d of (3.4), rad
    e_theta: V       # theta - theta_c, rad
    v_theta: V       # compensated e_theta - xi_theta, rad
    q_d0: V          # q_d of (3.9) (clipped to q_max in 'nominal'), rad/s
    e_q: V           # q - q_c, rad/s
    th_c: V          # new filter states (see KinState)
    th_c_dot: V
    q_c: V
    q_c_dot: V


def kinematics(s: KinSettings, k: KinState[V], inp: LawInputs[V], dt: float,
               xp: ArrayNamespace[V], e_z: V, s1: V | float, sigma1: float,
               l1: V | float = 0.0, l2: V | float = 0.0, dl1: V | float = 0.0,
               dl2: V | float = 0.0, d_hat: V | float = 0.0, dd: V | float = 0.0,
               g_d: float = 0.0) -> KinOut[V]:
    """
    Run steps 1-2 (errors, theta_d, q_d and their rates).

    ``e_z`` (m) is the depth error the law uses, ``s1 = tanh(e_z/sigma1)``; ``l1, l2``
    the estimates L1, L2 and ``dl1, dl2`` their rates; ``d_hat`` (m/s) the heave-bias
    estimate added to ``u0 theta_d``, ``dd`` its rate and ``g_d`` its gain
    (``d_hat'' = g_d e_z'`` in the analytic derivatives).
    """
    u0, k1, k2 = s.u0, s.k1, s.k2
    zd_dot, zd_ddot = inp.z_d_dot, inp.z_d_ddot
    theta, q = inp.theta, inp.q
    theta_d0: V = (-zd_dot + (k1 + l1) * e_z + l2 * s1 + d_hat) / u0    # (3.4) + bias
    theta_d = xp.clip(theta_d0, -s.theta_max, s.theta_max)
    if not s.filter:
        ez_dot = inp.z_dot - zd_dot
        g = 1.0 - s1 * s1
        s1_dot = g * ez_dot / sigma1
        zd3 = (zd_ddot - k.zdd_prev) / dt if k.init else 0.0
        ez_ddot = -u0 * q - zd_ddot                                        # nominal z''
        s1_ddot = g * (ez_ddot / sigma1 - 2.0 * s1 * ez_dot * ez_dot / (sigma1 * sigma1))
        th_dot: V = (-zd_ddot + dl1 * e_z + (k1 + l1) * ez_dot + dl2 * s1 + l2 * s1_dot
                     + dd) / u0
        th_ddot: V = (-zd3 + 2.0 * dl1 * ez_dot + (k1 + l1) * ez_ddot + 2.0 * dl2 * s1_dot
                      + l2 * s1_ddot + g_d * ez_dot) / u0
        clipped = theta_d != theta_d0              # theta_d at its limit: rates are zero
        if xp.any(clipped):
            zero = xp.full(0.0)
            th_dot, th_ddot = xp.where(clipped, zero, th_dot), xp.where(clipped, zero, th_ddot)
        e_th = theta - theta_d
        q_d0: V = u0 * e_z - k2 * e_th + th_dot                            # (3.9)
        q_c_dot = u0 * ez_dot - k2 * (q - th_dot) + th_ddot
        q_d = xp.clip(q_d0, -s.q_max, s.q_max)
        q_clipped = q_d != q_d0
        if xp.any(q_clipped):
            q_d0 = xp.where(q_clipped, q_d, q_d0)
            q_c_dot = xp.where(q_clipped, xp.full(0.0), q_c_dot)
        return KinOut(theta_d0, e_th, e_th, q_d0, q - q_d0, theta_d, th_dot, q_d0, q_c_dot)
    zeta = s.zeta
    if k.init:                            # semi-implicit Euler of the command filters
        w = s.omega_theta
        th_c_dot: V = k.th_c_dot + dt * (w * w * (theta_d - k.th_c) - 2.0 * zeta * w
                                         * k.th_c_dot)
        th_c: V = k.th_c + dt * th_c_dot
    else:
        th_c, th_c_dot = theta_d, xp.full(0.0)
    e_th = theta - th_c
    v_z = e_z - k.xi_z
    q_d0 = u0 * v_z - k2 * e_th + th_c_dot                                 # (3.9)
    q_d = xp.clip(q_d0, -s.q_max, s.q_max)
    if k.init:
        w = s.omega_q
        q_c_dot = k.q_c_dot + dt * (w * w * (q_d - k.q_c) - 2.0 * zeta * w * k.q_c_dot)
        q_c: V = k.q_c + dt * q_c_dot
    else:
        q_c, q_c_dot = q_d, xp.full(0.0)
    return KinOut(theta_d0, e_th, e_th - k.xi_th, q_d0, q - q_c, th_c, th_c_dot, q_c,
                  q_c_dot)


def compensate(s: KinSettings, k: KinState[V], o: KinOut[V], dtau: V | float, rho0: float,
               dt: float) -> tuple[V, V, V]:
    """
    Euler step of the compensating signals (command-filtered backstepping).

    ``xi_z' = -k1 xi_z - u0 (theta_c - theta_d0) - u0 xi_theta``,
    ``xi_theta' = -k2 xi_theta + (q_c - q_d0) + xi_q``,
    ``rho0 xi_q' = -k3 xi_q + dtau`` (``dtau``: torque deficit, N m). Unchanged when
    ``compensated`` is off.
    """
    xz, xt, xq = k.xi_z, k.xi_th, k.xi_q
    if not s.comp:
        return xz, xt, xq
    u0 = s.u0
    return (xz + dt * (-s.k1 * xz - u0 * (o.th_c - o.theta_d0) - u0 * xt),
            xt + dt * (-s.k2 * xt + (o.q_c - o.q_d0) + xq),
            xq + dt * (-s.k3 * xq + dtau) / rho0)

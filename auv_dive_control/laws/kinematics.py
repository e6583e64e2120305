"""
Steps 1-2 shared by the backstepping laws: errors, ``theta_d``, ``q_d`` and their rates.

Derivatives (parameter ``derivatives``):

* ``'nominal'``: ``theta_d'`` analytic from the measured depth rate ``z'`` (it holds the
  unknown dfz), ``theta_d''`` analytic with the nominal ``z'' = -u0 q``; ``z_d'''`` by a
  backward difference of ``z_d''``; the ``L_hat''`` terms are dropped (they are
  ``O(gamma)``).
* ``'filter'``: command-filtered backstepping (Farrell et al., 2009): ``theta_d`` and
  ``q_d`` pass through second-order filters (natural frequency omega, damping zeta) that
  supply ``theta_c, theta_c'`` and ``q_c, q_c'``; with ``compensated`` the filter (and
  pitch-limit) deficits feed the compensating signals ``xi_z, xi_theta, xi_q`` and
  adaptation runs on ``v = e - xi``.

Discretisation (``discretisation``):

* ``'euler'`` (the paper's): semi-implicit Euler of the filters, explicit Euler of the
  compensating signals; unstable once ``omega T > 0.83`` (below 24 Hz for
  ``omega_q = 20 rad/s``).
* ``'exact'``: the filters stepped exactly (:mod:`auv_dive_control.discrete`) and, with
  ``filter.rate_feedforward``, as **type-2** filters ``x'' = w^2 (u - x) + 2 zeta w (u' - x')``
  fed with the analytic rate of their input and stepped ramp-invariantly, so a ramp passes
  without lag and the law's accuracy does not depend on the rate. The rates come from
  measured quantities: ``theta_d0'`` from the measured ``z'``, ``z_d''`` and the estimates'
  rates; ``q_d0' = u0 (e_z' - xi_z') - k2 (q - theta_c') + theta_c''`` (``theta_c''`` from
  the filter). The compensating signals take sequential exact first-order steps
  (``xi_q``, then ``xi_theta``, then ``xi_z``), stable at every period.

Pitch limits: ``theta_d`` is clipped to ``[theta_lo, theta_up]``, the pitch limit and,
with ``envelope.rate > 0``, the envelope barrier ``theta_up = k_env (z - z_min)/u0``,
``theta_lo = -k_env (z_max - z)/u0`` (ascent/descent rate proportional to the distance to
the envelope the reference stage hands over); the barrier's rate ``k_env z'/u0`` feeds the
filter while it binds.

Everything here is a pure function of (settings, state, inputs) over the backend ``xp``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Generic, Mapping, NamedTuple

from auv_dive_control.discrete import Phi, exp_step, ramp_step, second_order
from auv_dive_control.errors import ParameterError
from auv_dive_control.laws.spec import LawInputs, ParamSpec, float_param, nonnegative, positive
from auv_dive_core.backend import ArrayNamespace, V

__all__ = ['KINEMATICS_PARAMS', 'KinSettings', 'KinConstants', 'KinState', 'KinOut',
           'kin_settings', 'kin_constants', 'kin_initial', 'kinematics', 'compensate',
           'kin_check', 'period_error', 'speed_schedule_params', 'speed_schedule']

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
    ParamSpec('discretisation', 'euler', str,
              "'euler' = semi-implicit Euler filters and explicit Euler compensating "
              "signals and estimates (the paper; unstable for omega T > 0.83); 'exact' = "
              "exact (ramp-invariant) steps of every filter, compensating signal and "
              "leakage: stable and accurate at any control rate", choices=('euler', 'exact')),
    ParamSpec('filter.rate_feedforward', False, bool,
              "type-2 command filters x'' = w^2 (u - x) + 2 zeta w (u' - x') fed with the "
              "analytic rate of their input (no lag for ramps; needs discretisation "
              "'exact')"),
    nonnegative('envelope.rate', 0.0,
                'pitch barrier near the depth envelope: allowed ascent (descent) rate = '
                'envelope.rate x distance to z_min (z_max) of the envelope the reference '
                'stage hands over; 0 = no barrier', '1/s'),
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
    exact: bool             # discretisation 'exact'
    ff: bool                # type-2 command filters with the analytic rate fed forward
    k_env: float            # envelope barrier rate, 1/s (0: none)
    rho0: float             # rough b^-1 of the xi_q filter, kg m^2
    cache: dict[float, KinConstants] = field(default_factory=dict, compare=False)


class KinConstants(NamedTuple):
    """Per-period constants of steps 1-2 (``discretisation: exact``)."""

    phi_theta: Phi                   # homogeneous transitions of the command filters
    phi_q: Phi
    xi_q: tuple[float, float]        # (e, g) exact steps of the compensating signals
    xi_theta: tuple[float, float]
    xi_z: tuple[float, float]


def speed_schedule_params(u0_source: str, authority: str) -> tuple[ParamSpec, ...]:
    """Return the speed-schedule and fin-authority parameters of every scheduled law.

    ``u0_source`` ('measured' | 'param') and ``authority`` ('speed' | 'fixed') are the
    law's defaults (listed first among the choices).
    """
    u0_other = 'param' if u0_source == 'measured' else 'measured'
    auth_other = 'fixed' if authority == 'speed' else 'speed'
    return (
        ParamSpec('u0_source', u0_source, str,
                  "'measured' = the low-passed measured surge speed; 'param' = u0 (the "
                  "paper's constant speed)", choices=(u0_source, u0_other)),
        positive('u_min', 0.5, 'floor of the measured surge speed the law uses', 'm/s'),
        nonnegative('u_filter_tau', 1.0, 'time constant of the surge-speed low-pass', 's'),
        ParamSpec('authority', authority, str,
                  "'speed' = torque limit authority_margin |M_delta| u^2 fin.limit from the "
                  "measured speed, capped at tau_max; 'fixed' = tau_max",
                  choices=(authority, auth_other)),
        positive('authority_margin', 0.92, 'fraction of the fin authority the law may command'),
        positive('fin.moment_coeff', 6.15, 'abs(Muu_ds): fin moment per rad per (m/s)^2',
                 'N m/(rad (m/s)^2)'),
        float_param('fin.limit', math.radians(15.0), 'stern-plane angle limit', 'rad', 0.0,
                    math.pi / 2, True),
    )


def speed_schedule(xp: ArrayNamespace[V], u: V, u_f: V, init: bool, gain: float,
                   u_min: float, fin_coeff: float, margin: float, fin_limit: float,
                   tau_max: float, speed_authority: bool) -> tuple[V, V, V | float]:
    """
    Step 0 of the speed-scheduled laws: ``(u_f, g_u, tau_lim)`` after one period.

    ``u_f`` (m/s) low-passes ``max(u, u_min)`` with ``gain`` = 1 - exp(-T/u_filter_tau)
    (starts at it when not ``init``); ``g_u = fin_coeff u_f^2`` is the fin moment per rad
    (N m/rad); ``tau_lim = min(margin fin_limit g_u, tau_max)`` with ``speed_authority``,
    else ``tau_max`` (N m).
    """
    u_m = xp.maximum(u, u_min)
    u_new: V = u_f + gain * (u_m - u_f) if init else u_m
    g_u: V = fin_coeff * u_new * u_new
    tau_lim: V | float = (xp.minimum(margin * fin_limit * g_u, tau_max) if speed_authority
                          else tau_max)
    return u_new, g_u, tau_lim


def kin_settings(v: Mapping[str, Any], rho0: float) -> KinSettings:
    """Unpack the validated values of :data:`KINEMATICS_PARAMS` (``rho0``: xi_q's b^-1)."""
    filt = v['derivatives'] == 'filter'
    exact = v['discretisation'] == 'exact'
    return KinSettings(v['u0'], v['k1'], v['k2'], v['k3'], filt, v['filter.omega_theta'],
                       v['filter.omega_q'], v['filter.zeta'], bool(v['compensated']) and filt,
                       v['theta_max'], v['q_max'], v['tau_max'], v['accel_tau'], exact,
                       bool(v['filter.rate_feedforward']) and exact, v['envelope.rate'],
                       rho0)


def kin_constants(s: KinSettings, dt: float) -> KinConstants:
    """Per-period constants, computed once per period ``dt`` (s) and cached."""
    c = s.cache.get(dt)
    if c is None:
        c = KinConstants(second_order(s.omega_theta, s.zeta, dt),
                         second_order(s.omega_q, s.zeta, dt), exp_step(s.k3 / s.rho0, dt),
                         exp_step(s.k2, dt), exp_step(s.k1, dt))
        if len(s.cache) >= 16:          # a jittering period (free-running node)
            s.cache.clear()
        s.cache[dt] = c
    return c


def kin_check(v: Mapping[str, Any]) -> None:
    """Cross-parameter checks of steps 1-2 (raise ParameterError)."""
    if v['filter.rate_feedforward'] and v['discretisation'] != 'exact':
        msg = ("filter.rate_feedforward needs discretisation: 'exact' (the type-2 filters are "
               f"stepped ramp-invariantly), got discretisation {v['discretisation']!r}")
        raise ParameterError(msg)


def period_error(law: str, dt: float, max_period: float, why: str) -> ValueError:
    """Return the one-line error for a control period beyond what a law supports."""
    return ValueError(f'control period {dt:g} s is too long for law {law!r}: it needs '
                      f'dt <= {why} = {max_period:.3g} s (control rate >= '
                      f'{1.0 / max_period:.3g} Hz)')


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
    theta_d: V | float = 0.0       # theta_d0 clipped to [theta_lo, theta_up], rad
    clipped: V | bool = False      # theta_d0 was clipped
    theta_up: V | float = 0.0      # upper pitch bound in force, rad
    xz_dot: V | float = 0.0        # xi_z' (exact path), m/s


def _bounds(s: KinSettings, inp: LawInputs[V], z: V, u0: V | float, xp: ArrayNamespace[V]
            ) -> tuple[V | float, V | float]:
    """``(theta_lo, theta_up)``: the pitch limit and, with ``envelope.rate``, the barrier."""
    th = s.theta_max
    if s.k_env <= 0.0:
        return -th, th
    up = xp.minimum(s.k_env * (z - inp.z_min) / u0, th)
    lo = xp.maximum(-s.k_env * (inp.z_max - z) / u0, -th)
    if xp.any(up < lo):                          # the envelope is narrower than a step
        mid = 0.5 * (up + lo)
        up, lo = xp.where(up < lo, mid, up), xp.where(up < lo, mid, lo)
    return lo, up


def kinematics(s: KinSettings, k: KinState[V], inp: LawInputs[V], dt: float,
               xp: ArrayNamespace[V], e_z: V, s1: V | float, sigma1: float,
               l1: V | float = 0.0, l2: V | float = 0.0, dl1: V | float = 0.0,
               dl2: V | float = 0.0, d_hat: V | float = 0.0, dd: V | float = 0.0,
               g_d: float = 0.0, u0: V | float | None = None, z: V | None = None,
               z_rate: V | None = None, kc: KinConstants | None = None) -> KinOut[V]:
    """
    Run steps 1-2 (errors, theta_d, q_d and their rates).

    ``e_z`` (m) is the depth error the law uses, ``s1 = tanh(e_z/sigma1)``; ``l1, l2``
    the estimates L1, L2 and ``dl1, dl2`` their rates; ``d_hat`` (m/s) the heave-bias
    estimate added to ``u0 theta_d``, ``dd`` its rate and ``g_d`` its gain
    (``d_hat'' = g_d e_z'`` in the analytic derivatives); ``u0`` the speed the law uses
    (default the parameter), ``z`` the depth it uses (default measured) and ``z_rate``
    that depth's rate (default the measured ``z'``); ``kc`` the per-period constants
    (default looked up).
    """
    u0 = s.u0 if u0 is None else u0
    zd_dot, zd_ddot = inp.z_d_dot, inp.z_d_ddot
    theta, q = inp.theta, inp.q
    k1 = s.k1
    theta_d0: V = (-zd_dot + (k1 + l1) * e_z + l2 * s1 + d_hat) / u0    # (3.4) + bias
    lo, up = _bounds(s, inp, inp.z if z is None else z, u0, xp)
    theta_d = xp.clip(theta_d0, lo, up)
    clipped = theta_d != theta_d0
    k2 = s.k2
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
        if xp.any(clipped):
            zero = xp.full(0.0)             # theta_d at its limit: rates are zero
            th_dot, th_ddot = xp.where(clipped, zero, th_dot), xp.where(clipped, zero, th_ddot)
        e_th = theta - theta_d
        q_d0: V = u0 * e_z - k2 * e_th + th_dot                            # (3.9)
        q_c_dot = u0 * ez_dot - k2 * (q - th_dot) + th_ddot
        q_d = xp.clip(q_d0, -s.q_max, s.q_max)
        q_clipped = q_d != q_d0
        if xp.any(q_clipped):
            q_d0 = xp.where(q_clipped, q_d, q_d0)
            q_c_dot = xp.where(q_clipped, xp.full(0.0), q_c_dot)
        return KinOut(theta_d0, e_th, e_th, q_d0, q - q_d0, theta_d, th_dot, q_d0, q_c_dot,
                      theta_d, clipped, up)
    zeta = s.zeta
    if not s.exact:
        if k.init:                        # semi-implicit Euler of the command filters
            w = s.omega_theta
            th_c_dot: V = k.th_c_dot + dt * (w * w * (theta_d - k.th_c) - 2.0 * zeta * w
                                             * k.th_c_dot)
            th_c: V = k.th_c + dt * th_c_dot
        else:
            th_c, th_c_dot = theta_d, xp.full(0.0)
        e_th = theta - th_c
        v_z = e_z - k.xi_z
        q_d0 = u0 * v_z - k2 * e_th + th_c_dot                             # (3.9)
        q_d = xp.clip(q_d0, -s.q_max, s.q_max)
        if k.init:
            w = s.omega_q
            q_c_dot = k.q_c_dot + dt * (w * w * (q_d - k.q_c) - 2.0 * zeta * w * k.q_c_dot)
            q_c: V = k.q_c + dt * q_c_dot
        else:
            q_c, q_c_dot = q_d, xp.full(0.0)
        return KinOut(theta_d0, e_th, e_th - k.xi_th, q_d0, q - q_c, th_c, th_c_dot, q_c,
                      q_c_dot, theta_d, clipped, up)
    # exact: type-2 command filters stepped ramp-invariantly (v = 0 without feed-forward)
    c = kin_constants(s, dt) if kc is None else kc
    w_t = s.omega_theta
    if s.ff:
        zr = inp.z_dot if z_rate is None else z_rate
        ez_dot = zr - zd_dot
        s1_dot = (1.0 - s1 * s1) * ez_dot / sigma1
        th_rate: V = (-zd_ddot + (k1 + l1) * ez_dot + dl1 * e_z + dl2 * s1 + l2 * s1_dot
                      + dd) / u0
        if xp.any(clipped):            # at a bound: the bound's rate (envelope) or zero
            on_env = xp.logical_or(xp.logical_and(theta_d == up, up < s.theta_max),
                                   xp.logical_and(theta_d == lo, lo > -s.theta_max))
            env_rate = xp.where(on_env, s.k_env * zr / u0, 0.0)
            th_rate = xp.where(clipped, env_rate, th_rate)
    else:
        ez_dot = th_rate = xp.full(0.0)
    if k.init:
        th_c, th_c_dot = ramp_step(c.phi_theta, dt, k.th_c, k.th_c_dot, theta_d, th_rate)
    else:
        th_c, th_c_dot = theta_d, th_rate
    th_c_ddot = w_t * w_t * (theta_d - th_c) + 2.0 * zeta * w_t * (th_rate - th_c_dot)
    e_th = theta - th_c
    if s.comp:
        xi_z, xi_th = k.xi_z, k.xi_th
        v_z = e_z - xi_z
        xz_dot: V | float = -k1 * xi_z - u0 * (th_c - theta_d0) - u0 * xi_th
    else:
        v_z, xz_dot = e_z, 0.0
    q_d0 = u0 * v_z - k2 * e_th + th_c_dot                                 # (3.9)
    q_d = xp.clip(q_d0, -s.q_max, s.q_max)
    if s.ff:
        q_rate: V = u0 * (ez_dot - xz_dot) - k2 * (q - th_c_dot) + th_c_ddot
        if xp.any(q_d != q_d0):
            q_rate = xp.where(q_d != q_d0, 0.0, q_rate)
    else:
        q_rate = xp.full(0.0)
    if k.init:
        q_c, q_c_dot = ramp_step(c.phi_q, dt, k.q_c, k.q_c_dot, q_d, q_rate)
    else:
        q_c, q_c_dot = q_d, q_rate
    v_th = e_th - k.xi_th if s.comp else e_th
    out: KinOut[V] = tuple.__new__(KinOut, (theta_d0, e_th, v_th, q_d0, q - q_c, th_c, th_c_dot,
                                            q_c, q_c_dot, theta_d, clipped, up, xz_dot))
    return out          # tuple.__new__: the NamedTuple without its Python-level __new__


def compensate(s: KinSettings, k: KinState[V], o: KinOut[V], dtau: V | float, rho0: float,
               dt: float, u0: V | float | None = None, kc: KinConstants | None = None
               ) -> tuple[V, V, V]:
    """
    Step the compensating signals (command-filtered backstepping).

    ``xi_z' = -k1 xi_z - u0 (theta_c - theta_d0) - u0 xi_theta``,
    ``xi_theta' = -k2 xi_theta + (q_c - q_d0) + xi_q``,
    ``rho0 xi_q' = -k3 xi_q + dtau`` (``dtau``: torque deficit, N m). Explicit Euler
    (``discretisation: euler``) or sequential exact first-order steps (``exact``:
    ``xi_q``, then ``xi_theta`` with the new ``xi_q``, then ``xi_z`` with the new
    ``xi_theta``). Unchanged when ``compensated`` is off.
    """
    xz, xt, xq = k.xi_z, k.xi_th, k.xi_q
    if not s.comp:
        return xz, xt, xq
    u0 = s.u0 if u0 is None else u0
    if s.exact:
        c = kin_constants(s, dt) if kc is None else kc
        (eq, gq), (et, gt), (ez, gz) = c.xi_q, c.xi_theta, c.xi_z
        nq = eq * xq + gq * dtau / rho0
        nt = et * xt + gt * ((o.q_c - o.q_d0) + nq)
        nz = ez * xz + gz * (-u0 * (o.th_c - o.theta_d0) - u0 * nt)
        return nz, nt, nq
    return (xz + dt * (-s.k1 * xz - u0 * (o.th_c - o.theta_d0) - u0 * xt),
            xt + dt * (-s.k2 * xt + (o.q_c - o.q_d0) + xq),
            xq + dt * (-s.k3 * xq + dtau) / rho0)

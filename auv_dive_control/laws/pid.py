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

Speed (issue 11): ``u0`` is the low-passed measured surge speed (``u0_source: measured``;
floor ``u_min``), the depth-loop gains scale with ``u_nominal / u0`` (``gain_schedule``: the
depth loop's plant gain is proportional to u), and the torque limit follows the fin
authority ``authority_margin |M_delta| u^2 fin.limit`` (``authority: speed``, capped at
``tau_max``). The pitch command is bounded by the envelope barrier (``envelope.rate``) as
in the backstepping laws. Control period: ``dt <= 1.25 rho_nominal / kd_theta`` (the
sampled rate loop's gain ``kd_theta T / rho``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Generic, NamedTuple

from auv_dive_control.depth_filter import DepthFilterState, depth_filter_step
from auv_dive_control.discrete import first_order_gain
from auv_dive_control.laws.kinematics import (period_error, speed_schedule,
                                              speed_schedule_params)
from auv_dive_control.laws.spec import (ControllerParams, LawInputs, LawSpec, ParamSpec,
                                        float_param, nonnegative, positive)
from auv_dive_core.backend import ArrayNamespace, V

__all__ = ['PID_INTERNALS', 'PID_PARAMS', 'PidSettings', 'PidState', 'LAW_SPECS', 'step',
           'max_period']

PID_INTERNALS: tuple[str, ...] = (
    'e_z', 'e_theta', 'e_q', 'theta_d', 'q_d', 'I_z', 'I_theta', 'tau_raw', 'tau_cmd',
    'saturated', 'theta_saturated', 'u0', 'tau_limit', 'theta_up')

PID_PARAMS: tuple[ParamSpec, ...] = (
    positive('u0', 1.54, 'constant forward speed the law assumes', 'm/s'),
    ParamSpec('feedforward', True, bool, "add theta_ff = -z_d'/u0 to the pitch command"),
    nonnegative('kp_z', 1.0, 'depth P gain', 'rad/m'),
    nonnegative('ki_z', 0.1, 'depth I gain', 'rad/(m s)'),
    nonnegative('kd_z', 1.0, 'depth D gain (on measured depth-rate error)', 'rad s/m'),
    float_param('theta_max', 0.6, 'pitch command limit', 'rad', 0.0, math.pi / 2, True),
    nonnegative('kp_theta', 40.0, 'pitch P gain', 'N m/rad'),
    nonnegative('ki_theta', 5.0, 'pitch I gain', 'N m/(rad s)'),
    nonnegative('kd_theta', 40.0, 'pitch-rate damping gain', 'N m s/rad'),
    positive('tau_max', 1000.0, "torque clip ('fixed' authority) or cap ('speed')", 'N m'),
    nonnegative('int_z_max', 0.3, 'clamp of the depth integrator contribution', 'rad'),
    nonnegative('int_theta_max', 3.0, 'clamp of the pitch integrator contribution', 'N m'),
    ParamSpec('z_filter.enabled', False, bool,
              "complementary depth filter: the PID uses z_f, z_f' = z' + "
              "z_filter.omega (z - z_f) (measured depth rate z'), instead of the raw "
              "measured depth in e_z (false = unfiltered baseline)"),
    positive('z_filter.omega', 0.5,
             'crossover of the complementary depth filter: depth-sensor noise above it is '
             "attenuated, the measured depth rate z' is trusted there", 'rad/s'),
    *speed_schedule_params(u0_source='measured', authority='speed'),
    positive('u_nominal', 1.54, 'speed the depth gains were tuned at', 'm/s'),
    ParamSpec('gain_schedule', True, bool, 'scale the depth-loop gains kp_z, ki_z, kd_z by '
              'u_nominal / u0 (the depth loop gain is proportional to u)'),
    nonnegative('envelope.rate', 0.3, 'pitch barrier near the depth envelope: allowed '
                'ascent (descent) rate = envelope.rate x distance to z_min (z_max); 0 = none',
                '1/s'),
    positive('rho_nominal', 8.33, 'rough Iyy - Mq_dot for the control-period check '
             '(dt <= 1.25 rho_nominal / kd_theta)', 'kg m^2'),
)


@dataclass(frozen=True, slots=True)
class PidSettings:
    """Gains and limits (names as in :data:`PID_PARAMS`)."""

    u0: float
    feedforward: bool
    kp_z: float
    ki_z: float
    kd_z: float
    theta_max: float
    kp_theta: float
    ki_theta: float
    kd_theta: float
    tau_max: float
    int_z_max: float
    int_theta_max: float
    zf_enabled: bool
    zf_omega: float
    u_measured: bool
    u_min: float
    u_tau: float
    u_nominal: float
    schedule: bool
    speed_authority: bool
    margin: float
    fin_coeff: float
    fin_limit: float
    k_env: float
    rho_nominal: float


def settings(params: ControllerParams, xp: ArrayNamespace[Any]) -> PidSettings:
    """Unpack validated parameters once."""
    v = params.values
    return PidSettings(v['u0'], bool(v['feedforward']), v['kp_z'], v['ki_z'], v['kd_z'],
                       v['theta_max'], v['kp_theta'], v['ki_theta'], v['kd_theta'],
                       v['tau_max'], v['int_z_max'], v['int_theta_max'],
                       bool(v['z_filter.enabled']), v['z_filter.omega'],
                       v['u0_source'] == 'measured', v['u_min'], v['u_filter_tau'],
                       v['u_nominal'], bool(v['gain_schedule']), v['authority'] == 'speed',
                       v['authority_margin'], v['fin.moment_coeff'], v['fin.limit'],
                       v['envelope.rate'], v['rho_nominal'])


def max_period(s: PidSettings) -> float:
    """
    Longest control period, s: ``1.25 rho_nominal / kd_theta`` (inf without rate damping).

    The sampled pitch-rate loop ``rho q+ = rho q - kd_theta T q`` (torque held over T)
    has the discrete gain ``kd_theta T / rho``: 4 Hz still tracks (0.084 m on the paper
    scenario), 2 Hz limit-cycles (0.69 m).
    """
    return 1.25 * s.rho_nominal / s.kd_theta if s.kd_theta > 0.0 else math.inf


class PidState(NamedTuple, Generic[V]):
    """Integrators (m s, rad s), the depth filter and the low-passed speed (m/s)."""

    I_z: V
    I_theta: V
    zf: DepthFilterState[V]
    u_f: V
    init: bool


def initial(s: PidSettings, xp: ArrayNamespace[V]) -> PidState[V]:
    """Integrators at zero, empty depth filter."""
    zero = xp.full(0.0)
    return PidState(zero, zero, DepthFilterState(zero, zero, False), zero, False)


def step(s: PidSettings, st: PidState[V], inp: LawInputs[V], dt: float,
         xp: ArrayNamespace[V]) -> tuple[PidState[V], V, tuple[V | float, ...]]:
    """One control step: torque (N m, clipped); integrators by explicit Euler."""
    if dt > max_period(s) * (1.0 + 1e-9):
        raise period_error('pid', dt, max_period(s), '1.25 rho_nominal / kd_theta')
    zf, z = depth_filter_step(st.zf, inp.z, inp.z_dot, s.zf_omega, dt, s.zf_enabled)
    u_f, _, tau_lim = speed_schedule(xp, inp.u, st.u_f, st.init, first_order_gain(dt, s.u_tau),
                                     s.u_min, s.fin_coeff, s.margin, s.fin_limit, s.tau_max,
                                     s.speed_authority)
    u0: V | float = u_f if s.u_measured else s.u0
    sz: V | float = s.u_nominal / u0 if s.schedule else 1.0     # depth loop gain ~ u
    e_z = z - inp.z_d
    ez_dot = inp.z_dot - inp.z_d_dot
    ki_z, ki_t = s.ki_z, s.ki_theta
    i_z, i_th = st.I_z, st.I_theta
    ff: V | float = -inp.z_d_dot / u0 if s.feedforward else 0.0
    theta_raw: V = ff + sz * (s.kp_z * e_z + ki_z * i_z + s.kd_z * ez_dot)
    th = s.theta_max
    up: V | float = th
    lo: V | float = -th
    if s.k_env > 0.0:                            # the envelope barrier (kinematics.py)
        up_v: V = xp.minimum(s.k_env * (z - inp.z_min) / u0, th)
        up, lo = up_v, xp.minimum(xp.maximum(-s.k_env * (inp.z_max - z) / u0, -th), up_v)
    theta_d = xp.minimum(xp.maximum(theta_raw, lo), up)
    th_sat = theta_d != theta_raw
    e_th = inp.theta - theta_d
    tau_raw: V = -(s.kp_theta * e_th + ki_t * i_th + s.kd_theta * inp.q)
    tau = xp.minimum(xp.maximum(tau_raw, -tau_lim), tau_lim)
    sat = tau != tau_raw
    if not inp.frozen:
        # conditional integration: hold when saturated and the error pushes outward
        if ki_z > 0.0:
            hold = xp.logical_and(th_sat, e_z * (theta_raw - theta_d) > 0.0)
            lim = s.int_z_max / ki_z
            i_z = xp.where(hold, i_z, xp.clip(i_z + dt * e_z, -lim, lim))
        if ki_t > 0.0:
            hold = xp.logical_and(sat, -e_th * tau_raw > 0.0)
            lim = s.int_theta_max / ki_t
            i_th = xp.where(hold, i_th, xp.clip(i_th + dt * e_th, -lim, lim))
    internals: tuple[V | float, ...] = (e_z, e_th, inp.q, theta_d, 0.0, i_z, i_th, tau_raw,
                                        tau, sat, th_sat, u0, tau_lim, up)
    return PidState(i_z, i_th, zf, u_f, True), tau, internals


LAW_SPECS = (
    LawSpec('pid', "successive-loop PID depth -> pitch -> torque with the -z_d'/u "
            'feed-forward, speed schedule and conditional-integration anti-windup (baseline)',
            PID_PARAMS, settings, initial, step, PID_INTERNALS, max_period=max_period),
)

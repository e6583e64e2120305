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

import math
from dataclasses import dataclass
from typing import Any, Generic, NamedTuple

from auv_dive_control.depth_filter import DepthFilterState, depth_filter_step
from auv_dive_control.laws.spec import (ControllerParams, LawInputs, LawSpec, ParamSpec,
                                        float_param, nonnegative, positive)
from auv_dive_core.backend import ArrayNamespace, V

__all__ = ['PID_INTERNALS', 'PID_PARAMS', 'PidSettings', 'PidState', 'LAW_SPECS', 'step']

PID_INTERNALS: tuple[str, ...] = (
    'e_z', 'e_theta', 'e_q', 'theta_d', 'q_d', 'I_z', 'I_theta', 'tau_raw', 'tau_cmd',
    'saturated', 'theta_saturated')

PID_PARAMS: tuple[ParamSpec, ...] = (
    positive('u0', 1.54, 'constant forward speed the law assumes', 'm/s'),
    ParamSpec('feedforward', True, bool, "add theta_ff = -z_d'/u0 to the pitch command"),
    nonnegative('kp_z', 1.0, 'depth P gain', 'rad/m'),
    nonnegative('ki_z', 0.05, 'depth I gain', 'rad/(m s)'),
    nonnegative('kd_z', 1.0, 'depth D gain (on measured depth-rate error)', 'rad s/m'),
    float_param('theta_max', 0.6, 'pitch command limit', 'rad', 0.0, math.pi / 2, True),
    nonnegative('kp_theta', 40.0, 'pitch P gain', 'N m/rad'),
    nonnegative('ki_theta', 5.0, 'pitch I gain', 'N m/(rad s)'),
    nonnegative('kd_theta', 25.0, 'pitch-rate damping gain', 'N m s/rad'),
    positive('tau_max', 3.5, 'assumed fin authority; output clip', 'N m'),
    nonnegative('int_z_max', 0.3, 'clamp of the depth integrator contribution', 'rad'),
    nonnegative('int_theta_max', 3.0, 'clamp of the pitch integrator contribution', 'N m'),
    ParamSpec('z_filter.enabled', False, bool,
              "complementary depth filter: the PID uses z_f, z_f' = z' + "
              "z_filter.omega (z - z_f) (measured depth rate z'), instead of the raw "
              "measured depth in e_z (false = unfiltered baseline)"),
    positive('z_filter.omega', 0.5,
             'crossover of the complementary depth filter: depth-sensor noise above it is '
             "attenuated, the measured depth rate z' is trusted there", 'rad/s'),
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


def settings(params: ControllerParams, xp: ArrayNamespace[Any]) -> PidSettings:
    """Unpack validated parameters once."""
    v = params.values
    return PidSettings(v['u0'], bool(v['feedforward']), v['kp_z'], v['ki_z'], v['kd_z'],
                       v['theta_max'], v['kp_theta'], v['ki_theta'], v['kd_theta'],
                       v['tau_max'], v['int_z_max'], v['int_theta_max'],
                       bool(v['z_filter.enabled']), v['z_filter.omega'])


class PidState(NamedTuple, Generic[V]):
    """Integrators (m s, rad s) and the depth filter."""

    I_z: V
    I_theta: V
    zf: DepthFilterState[V]


def initial(s: PidSettings, xp: ArrayNamespace[V]) -> PidState[V]:
    """Integrators at zero, empty depth filter."""
    zero = xp.full(0.0)
    return PidState(zero, zero, DepthFilterState(zero, zero, False))


def step(s: PidSettings, st: PidState[V], inp: LawInputs[V], dt: float,
         xp: ArrayNamespace[V]) -> tuple[PidState[V], V, tuple[V | float, ...]]:
    """One control step: torque (N m, clipped); integrators by explicit Euler."""
    zf, z = depth_filter_step(st.zf, inp.z, inp.z_dot, s.zf_omega, dt, s.zf_enabled)
    e_z = z - inp.z_d
    ez_dot = inp.z_dot - inp.z_d_dot
    ki_z, ki_t = s.ki_z, s.ki_theta
    i_z, i_th = st.I_z, st.I_theta
    ff: V | float = -inp.z_d_dot / s.u0 if s.feedforward else 0.0
    theta_raw: V = ff + s.kp_z * e_z + ki_z * i_z + s.kd_z * ez_dot
    theta_d = xp.clip(theta_raw, -s.theta_max, s.theta_max)
    th_sat = theta_d != theta_raw
    e_th = inp.theta - theta_d
    tau_raw: V = -(s.kp_theta * e_th + ki_t * i_th + s.kd_theta * inp.q)
    tau = xp.clip(tau_raw, -s.tau_max, s.tau_max)
    sat = tau != tau_raw
    if not inp.frozen:
        # conditional integration: hold when saturated and the error pushes outward
        if ki_z > 0.0:
            hold = xp.logical_and(th_sat, e_z * theta_raw > 0.0)
            lim = s.int_z_max / ki_z
            i_z = xp.where(hold, i_z, xp.clip(i_z + dt * e_z, -lim, lim))
        if ki_t > 0.0:
            hold = xp.logical_and(sat, -e_th * tau_raw > 0.0)
            lim = s.int_theta_max / ki_t
            i_th = xp.where(hold, i_th, xp.clip(i_th + dt * e_th, -lim, lim))
    internals: tuple[V | float, ...] = (e_z, e_th, inp.q, theta_d, 0.0, i_z, i_th, tau_raw,
                                        tau, sat, th_sat)
    return PidState(i_z, i_th, zf), tau, internals


LAW_SPECS = (
    LawSpec('pid', "successive-loop PID depth -> pitch -> torque with the -z_d'/u0 "
            'feed-forward and conditional-integration anti-windup (baseline)', PID_PARAMS,
            settings, initial, step, PID_INTERNALS),
)

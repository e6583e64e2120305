"""
Adaptive NN backstepping diving laws: ``paper`` (corrected (3.4)-(3.17)) and ``robust``.

Both variants are one step function, :func:`step`; the variant is a set of parameter
values, so the paper's behaviour is reachable from the robust one by configuration.
Steps 1-2 (errors, ``theta_d``, ``q_d``, command filters, compensating signals) are in
:mod:`auv_dive_control.laws.kinematics`; the planar regressor and its composite learning
in :mod:`auv_dive_control.laws.learning`.

One step at the period ``T`` (the options in brackets; ``paper`` has none of them):

0. speed [``u0_source: measured``]: ``u_f <- u_f + a_u (max(u, u_min) - u_f)``,
   ``a_u = 1 - exp(-T/u_filter_tau)``, ``u0 = u_f``; [``authority: speed``] torque limit
   ``tau_lim = min(tau_max, authority_margin |M_delta| u_f^2 fin.limit)``.
1. depth ``z`` (complementary filter), ``e_z = z - z_d``, heave bias
   ``d = d0_hat + d1_hat z/bias.depth_scale`` (affine in depth, Assumption 1).
2. steps 1-2 (kinematics): ``theta_d`` (pitch limit and envelope barrier), ``q_d``, the
   command filters [``discretisation: exact`` with ``filter.rate_feedforward``].
3. network: ``basis: paper`` = the 68 entries of (4.1) with ``eta''`` from the filtered
   backward difference of ``nu``; ``basis: planar`` = the scaled planar regressor
   (:mod:`~auv_dive_control.laws.learning`). In the torque
   [``learning.feedforward: desired``] the network is evaluated on the commanded
   ``(theta_c, q_c)`` (desired compensation) and weighted by the learning confidence
   ``c = clip((r_hi - r)/(r_hi - r_lo), 0, 1)``, ``r = sqrt(E_p/E_tau)``.
4. torque (3.15) ``tau = -k3 e_q - v_theta - c W^T phi - L3 e_q/2 - L5 tanh(e_q/sigma3)
   + rho_hat q_c'`` (or the paper's L4 term), ``tau_cmd = clip(tau, +-tau_lim)``.
5. fins [``actuator_model: fins``]: the applied torque over the next period from the
   measured achieved moment (or the law's fin model) by the closed-form lag + rate +
   angle model (:func:`auv_dive_control.discrete.fin_predict`); ``limited`` = the torque
   clip, the fin rate or the fin angle limit binds.
6. adaptation: explicit Euler (``discretisation: euler``) or exact leakage
   ``x <- x0 + exp(-gamma alpha T)(x - x0) + T gamma g`` (``exact``). Anti-windup: L1, L2
   hold while ``theta_d`` is clipped [``adapt.hold_on_clip``]; ``d_hat`` holds while
   clipped and its update would push ``theta_d0`` further out (also with compensated
   errors); ``saturation_adaptation``: ``freeze`` holds every estimate while limited,
   ``both`` compensates the deficit and holds the tracking-error terms (L3, L5, rho, W)
   while limited (they leak; the composite learning continues on the achieved torque).
7. composite learning every ``learning.period`` [``learning.enabled``] (ridge to the prior,
   memory with forgetting), plus the tracking term
   ``W_s <- W0 + exp(-G1 G2 T_l)(W_s - W0) + T_l G1 v_q phi_s``; projection.
8. compensating signals (kinematics.compensate) from the deficit ``tau_applied - tau``.
9. infeasibility report: the reference stage moved the reference by more than
   ``infeasible.e_z``, or the loop was limited (duty, time constant ``infeasible.window``)
   more than ``infeasible.duty`` of the time with ``|e_z| > infeasible.e_z``, or
   ``|z_d'| > u0 sin(theta_max)``.

``eta''`` in the paper basis is the one-step backward difference of the measured ``nu``,
optionally first-order filtered (``accel_tau``): it never depends on the torque being
computed, which breaks the algebraic loop ``q' -> phi -> tau -> q'``. With
``adapt.leakage_sign = -1`` (the corrected law, erratum 3)
``L_i' = gamma_i [regressor_i - alpha_i (L_i - L_i0)]`` and
``W' = Gamma1 [v_q phi - Gamma2 (W - W0)]``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Generic, Mapping, NamedTuple

import numpy as np

from auv_dive_control.basis import BASIS_NAMES, BASIS_SIZE, Basis
from auv_dive_control.depth_filter import DepthFilterState, depth_filter_step
from auv_dive_control.discrete import first_order_gain, fin_predict
from auv_dive_control.errors import ParameterError
from auv_dive_control.laws.kinematics import (KINEMATICS_PARAMS, KinConstants, KinSettings,
                                              KinState, compensate, kin_check, kin_constants,
                                              kin_initial, kin_settings, kinematics,
                                              period_error, speed_schedule,
                                              speed_schedule_params)
from auv_dive_control.laws.learning import (EXTRA, PLANAR, RHO_SCALE, LearnConfig,
                                            LearnConstants, LearnState, composite_step,
                                            learn_initial, regressor, regressor_at,
                                            regressor_names)
from auv_dive_control.laws.spec import (ControllerParams, LawInputs, LawSpec, ParamSpec,
                                        float_param, nonnegative, positive, with_defaults)
from auv_dive_core.backend import ArrayNamespace, V

__all__ = ['ADAPTIVE_INTERNALS', 'ADAPTIVE_PARAMS', 'TRACKED_WEIGHTS', 'AdaptiveSettings',
           'AdaptiveState', 'LAW_SPECS', 'settings', 'initial', 'step', 'retune',
           'max_period', 'weight_names']

# Weights reported in the internals (the paper's Fig. 4): those of the basis entries
# that carry the planar pitch dynamics (0 for an entry the basis in use does not have).
TRACKED_WEIGHTS: tuple[str, ...] = ('q_dot', 'w', 'q', 'u*w', 'u*q', 'q*q', 'stheta',
                                    'ctheta')
_TRACKED_IDX = tuple(BASIS_NAMES.index(n) for n in TRACKED_WEIGHTS)

ADAPTIVE_INTERNALS: tuple[str, ...] = (
    'e_z', 'e_theta', 'e_q', 'theta_d', 'q_d', 'theta_d_dot', 'q_d_dot',
    'L1', 'L2', 'L3', 'L4', 'L5', 'rho_hat', 'W_norm', 'W_phi',
    'tau_raw', 'tau_cmd', 'saturated', 'adapting', 'xi_z', 'xi_theta', 'xi_q') + tuple(
    f'W[{n}]' for n in TRACKED_WEIGHTS) + (
    'e_z_f', 'd_hat', 'u0', 'tau_limit', 'tau_applied', 'fin_rate_limited',
    'fin_angle_limited', 'theta_clipped', 'theta_up', 'e_pred', 'trace_Q', 'sat_duty',
    'infeasible', 'confidence', 'W_phi_ff', 'd1_hat')

_INF = math.inf

ADAPTIVE_PARAMS: tuple[ParamSpec, ...] = KINEMATICS_PARAMS + (
    positive('sigma1', 1.0, 'tanh width sigma1 of the L2 term', 'm'),
    positive('sigma2', 1.0, 'tanh width sigma2 of the L4 term', 'rad^2/s^3'),
    positive('sigma3', 1.0, 'tanh width sigma3 of the L5 term', 'rad/s'),
    ParamSpec('adapt.gamma', [0.02] * 5, list, 'adaptation gains gamma1..gamma5 (> 0)',
              0.0, _INF, '', True, length=5),
    ParamSpec('adapt.alpha', [0.005] * 5, list, 'leakage alpha1..alpha5 (>= 0)',
              0.0, _INF, '', length=5),
    ParamSpec('adapt.L0', [0.0] * 5, list,
              'leakage targets and initial estimates L10..L50', 0.0, _INF, '', length=5),
    ParamSpec('adapt.leakage_sign', -1, int,
              "-1 = corrected law (minus leakage); +1 = the paper's printed '+alpha' "
              "(diverges like exp(alpha gamma t); for demonstration only)",
              choices=(-1, 1)),
    ParamSpec('adapt.hold_on_clip', False, bool,
              'anti-windup: hold L1_hat, L2_hat while theta_d is clipped (pitch limit or '
              'envelope barrier); false = the paper (never held)'),
    positive('w.gamma', 0.02, 'NN adaptation gain Gamma1 = w.gamma * I'),
    positive('w.leak', 0.005, 'NN leakage Gamma2 = w.leak * I'),
    float_param('w.init', 0.0, 'every entry of W0 (initial estimate and leakage target; '
                'basis planar: of the scaled weights)'),
    ParamSpec('gain_term', 'L4', str,
              "'L4' = paper's -L4 q_d' tanh(e_q q_d'/sigma2); 'rho' = inverse-gain "
              "estimate +rho_hat q_d'", choices=('L4', 'rho')),
    positive('rho.init', 8.33,
             'rho0: rough b^-1 = Iyy - Mq_dot (initial estimate, leakage target)', 'kg m^2'),
    nonnegative('rho.gamma', 0.5, 'rho_hat adaptation gain', '1/(kg m^2)'),
    nonnegative('rho.alpha', 0.05, 'rho_hat leakage'),
    positive('rho.min', 1.0, 'projection lower bound of rho_hat', 'kg m^2'),
    positive('rho.max', 50.0, 'projection upper bound of rho_hat', 'kg m^2'),
    ParamSpec('saturation_adaptation', 'none', str,
              "'none' = adapt always; 'freeze' = hold every estimate while the loop is "
              "limited (torque clip, or with actuator_model 'fins' the fin rate or angle "
              "limit); 'compensate' = adapt on errors compensated for the torque deficit; "
              "'both' = compensate and hold the tracking-error terms (L3, L5, rho, W: they "
              "only leak) while limited", choices=('none', 'freeze', 'compensate', 'both')),
    ParamSpec('projection', False, bool, 'keep L_hat in [0, adapt.L_max] and '
              '||W_hat - W0|| <= w.max_norm'),
    positive('adapt.L_max', 100.0, 'projection bound of every L_hat'),
    positive('w.max_norm', 100.0, 'projection bound of ||W_hat - W0||'),
    ParamSpec('z_filter.enabled', False, bool,
              "complementary depth filter: the law uses z_f, z_f' = z' + "
              "z_filter.omega (z - z_f) (measured depth rate z'), instead of the raw "
              "measured depth (false = the paper)"),
    positive('z_filter.omega', 0.5,
             'crossover of the complementary depth filter: depth-sensor noise above it is '
             "attenuated, the measured depth rate z' is trusted there", 'rad/s'),
    nonnegative('bias.gamma', 0.0,
                "adaptive heave-bias estimate d_hat in theta_d = [... + d_hat]/u0 (integral "
                "action on W - B, fin lift, dfz): d_hat' = bias.gamma [e_z - bias.alpha "
                "(d_hat - bias.init)]; 0 = off (the paper)", '1/s^2'),
    nonnegative('bias.alpha', 0.01, 'leakage of d_hat towards bias.init', 'm'),
    float_param('bias.init', 0.0, 'initial estimate and leakage target of d_hat', 'm/s'),
    positive('bias.max', 0.5, 'projection bound abs(d_hat) <= bias.max (anti-windup)', 'm/s'),
    nonnegative('bias.depth_gamma', 0.0,
                'gain of the depth-proportional heave bias d1_hat in d = d_hat + d1_hat '
                'z / bias.depth_scale (dfz proportional to depth, Assumption 1); 0 = off',
                '1/s^2'),
    positive('bias.depth_scale', 10.0, 'depth scale of the depth-proportional heave bias',
             'm'),
    *speed_schedule_params(u0_source='param', authority='fixed'),
    positive('fin.rate_limit', math.radians(30.0), 'stern-plane rate limit (fin model)',
             'rad/s'),
    nonnegative('fin.time_constant', 0.1, 'stern-plane first-order lag (fin model)', 's'),
    ParamSpec('actuator_model', 'ideal', str,
              "'ideal' = the torque is applied as commanded; 'fins' = predict the applied "
              "torque with the fin model (lag, rate, angle) and report its limits",
              choices=('ideal', 'fins')),
    ParamSpec('actuator_feedback', 'achieved', str,
              "'achieved' = use the measured achieved moment tau_achieved (the fin model "
              "starts from it; falls back to the model when absent); 'model' = the law's "
              "own fin model only", choices=('achieved', 'model')),
    ParamSpec('basis', 'paper', str,
              "'paper' = the 68 entries of (4.1) with eta''; 'planar' = the entries that "
              "can be nonzero in planar diving, scaled, without eta'' (composite learning)",
              choices=('paper', 'planar')),
    ParamSpec('basis.extra', True, bool, "basis 'planar': add q|q| and w|w| (Prestero's "
              'quadratic drag; not in the span of (4.1))'),
    ParamSpec('learning.enabled', False, bool,
              "composite learning from the filtered pitch-rate prediction error (basis "
              "'planar')"),
    ParamSpec('learning.feedforward', 'state', str,
              "where the torque cancels W^T phi: 'state' = phi on the measured state "
              "((3.15)); 'desired' = phi on the commanded pitch and rate (desired "
              "compensation: the plant's own damping acts on the errors)",
              choices=('state', 'desired')),
    nonnegative('learning.ff_gain', 1.0, 'fraction of W^T phi used in the torque (1 = full)'),
    ParamSpec('learning.confidence', [0.15, 0.4], list,
              'relative prediction errors (r_lo, r_hi): full use of W^T phi in the torque '
              'below r_lo, none above r_hi (learning enabled)', 0.0, 10.0, '', length=2),
    positive('learning.confidence_window', 20.0, 'time constant of the prediction-error '
             'and torque mean squares behind the confidence', 's'),
    ParamSpec('learning.frozen', False, bool, 'hold W_hat and rho_hat (other estimates adapt)'),
    nonnegative('learning.ridge', 0.1, 'ridge (Tikhonov) term of the composite update toward '
                'the prior, in units of the scaled memory Q'),
    ParamSpec('learning.rho', True, bool, 'the composite term also updates rho_hat'),
    nonnegative('learning.gamma', 20.0, 'composite learning gain (normalised)', '1/s'),
    positive('learning.lambda', 0.5, 'time constant of the regression filter '
             'H = 1/(lambda s + 1)', 's'),
    nonnegative('learning.period', 0.0, 'period of the learning and W tracking updates '
                '(rounded to whole control periods; 0 = every control step)', 's'),
    positive('learning.memory', 120.0, 'forgetting time constant of the memory Q, r', 's'),
    positive('infeasible.window', 10.0, 'time constant of the limited-duty monitor', 's'),
    float_param('infeasible.duty', 0.5, 'limited duty above which (with e_z) the reference '
                'is reported infeasible', '', 0.0, 1.0),
    positive('infeasible.e_z', 0.25, 'governor shift (or depth error of a limited loop) '
             'above which the reference is reported infeasible', 'm'),
)


@dataclass(frozen=True, slots=True)
class AdaptiveSettings:
    """Validated parameters of ``paper``/``robust`` (names as in :data:`ADAPTIVE_PARAMS`)."""

    kin: KinSettings
    sigma1: float
    sigma2: float
    sigma3: float
    gamma: tuple[float, float, float, float, float]
    alpha: tuple[float, float, float, float, float]
    l0: tuple[float, float, float, float, float]
    sign: float                 # adapt.leakage_sign: -1 corrected (erratum 3)
    hold_on_clip: bool
    w_gamma: float              # Gamma1 = w_gamma I
    w_leak: float               # Gamma2 = w_leak I
    w_init: float               # every entry of W0
    use_rho: bool               # gain_term 'rho' (else the paper's L4 term)
    rho0: float
    rho_gamma: float
    rho_alpha: float
    rho_min: float
    rho_max: float
    sat_mode: str               # 'none' | 'freeze' | 'compensate' | 'both'
    projection: bool
    l_max: float
    w_max: float
    zf_enabled: bool
    zf_omega: float
    d_gamma: float              # heave-bias estimate (0 = off)
    d_alpha: float
    d0: float
    d_max: float
    d1_gamma: float             # depth-proportional heave bias (0 = off)
    d_scale: float
    u_measured: bool
    u_min: float
    u_tau: float
    speed_authority: bool
    margin: float
    fin_coeff: float
    fin_limit: float
    fin_rate: float
    fin_tc: float
    fins: bool                  # actuator_model 'fins'
    use_achieved: bool          # actuator_feedback 'achieved'
    planar: bool                # basis 'planar'
    extra: bool
    learning: bool
    desired: bool               # learning.feedforward 'desired'
    ff_gain: float
    r_lo: float
    r_hi: float
    learn_frozen: bool
    learn: LearnConfig
    learn_period: float
    inf_window: float
    inf_duty: float
    inf_e_z: float
    n_w: int                    # weights: 68 (paper basis) or the planar regressor size
    inv_scales: np.ndarray      # planar: 1/scale, (k,) or (k, 1) for a batch
    scales: np.ndarray          # planar: scale, (k,) or (k, 1)
    tracked: tuple[int, ...]    # planar: position in tracked_in of each TRACKED_WEIGHTS
    tracked_in: tuple[int, ...]  # planar: regressor entries of the tracked weights
    basis: Basis | None         # scratch buffer for the paper phi (never part of the state)
    inv_d_scale: float          # 1/bias.depth_scale (per-step constant)
    cache: dict[float, _Constants] = field(default_factory=dict, compare=False)


def settings(params: ControllerParams, xp: ArrayNamespace[Any]) -> AdaptiveSettings:
    """Unpack validated parameters once (and the basis buffer for backend ``xp``)."""
    v = params.values
    planar = v['basis'] == 'planar'
    extra = bool(v['basis.extra'])
    if planar:
        entries = PLANAR + (EXTRA if extra else ())
        names = regressor_names(extra)
        scales = np.array([sc for _, sc in entries])
        if xp.n is not None:
            scales = scales[:, None]
        inv = 1.0 / scales
        present = [n for n in TRACKED_WEIGHTS if n in names]
        tracked_in = tuple(names.index(n) for n in present)
        tracked = tuple(present.index(n) if n in present else -1 for n in TRACKED_WEIGHTS)
        n_w = len(names)
    else:
        inv = scales = np.ones(0)
        tracked, tracked_in = _TRACKED_IDX, ()
        n_w = BASIS_SIZE
    lo, hi = v['learning.confidence']
    return AdaptiveSettings(
        kin_settings(v, v['rho.init']), v['sigma1'], v['sigma2'], v['sigma3'],
        tuple(v['adapt.gamma']), tuple(v['adapt.alpha']), tuple(v['adapt.L0']),
        float(v['adapt.leakage_sign']), bool(v['adapt.hold_on_clip']), v['w.gamma'],
        v['w.leak'], v['w.init'], v['gain_term'] == 'rho', v['rho.init'], v['rho.gamma'],
        v['rho.alpha'], v['rho.min'], v['rho.max'], v['saturation_adaptation'],
        bool(v['projection']), v['adapt.L_max'], v['w.max_norm'],
        bool(v['z_filter.enabled']), v['z_filter.omega'], v['bias.gamma'], v['bias.alpha'],
        v['bias.init'], v['bias.max'], v['bias.depth_gamma'], v['bias.depth_scale'],
        v['u0_source'] == 'measured', v['u_min'], v['u_filter_tau'],
        v['authority'] == 'speed', v['authority_margin'], v['fin.moment_coeff'],
        v['fin.limit'], v['fin.rate_limit'], v['fin.time_constant'],
        v['actuator_model'] == 'fins', v['actuator_feedback'] == 'achieved', planar, extra,
        bool(v['learning.enabled']), v['learning.feedforward'] == 'desired',
        v['learning.ff_gain'], lo, hi, bool(v['learning.frozen']),
        LearnConfig(v['learning.gamma'], v['learning.ridge'], bool(v['learning.rho']),
                    v['learning.lambda'], v['learning.memory'],
                    v['learning.confidence_window'], v['rho.init'], v['w.init']),
        v['learning.period'], v['infeasible.window'], v['infeasible.duty'],
        v['infeasible.e_z'], n_w, inv, scales, tracked, tracked_in,
        None if planar else Basis(xp.n), 1.0 / v['bias.depth_scale'])


class _Constants(NamedTuple):
    """Per-period constants (once per (settings, dt))."""

    a_u: float                   # speed low-pass gain
    a_z: float | None            # exact depth-filter gain (None: the implicit one)
    dec_l: tuple[float, ...]     # exp(sign gamma_i alpha_i T)
    dec_rho: float
    dec_d: float
    dec_d1: float
    a_duty: float
    learn: LearnConstants
    dec_w: float                 # exp(sign Gamma1 Gamma2 T_l)
    sin_th: float                # sin(theta_max)
    inv_r: float                 # 1/(r_hi - r_lo) of the confidence
    kin: KinConstants | None     # steps 1-2 (discretisation 'exact'; else None)


def max_period(s: AdaptiveSettings) -> float:
    """
    Longest control period, s: ``1.25 rho.init / k3``.

    The sampled pitch-rate loop ``rho e_q+ = rho e_q - k3 T e_q`` (torque held over T) has
    the discrete gain ``k3 T / rho``; with the fin lag the closed loop keeps its accuracy
    up to about 1.2 (2 Hz with robust's defaults: 0.027 m) and limit-cycles at 2.4 (1 Hz).
    Every filter is exact (``discretisation: exact``), so nothing else limits the rate.
    """
    return 1.25 * s.rho0 / s.kin.k3


def _constants(s: AdaptiveSettings, dt: float) -> _Constants:
    c = s.cache.get(dt)
    if c is not None:
        return c
    if dt > max_period(s) * (1.0 + 1e-9):
        raise period_error('robust/paper', dt, max_period(s), '1.25 rho.init / k3')
    e = math.exp
    sg = s.sign
    every = max(1, int(round(s.learn_period / dt))) if s.learn_period > 0.0 else 1
    tl = every * dt
    lc = LearnConstants(every, tl, first_order_gain(tl, s.learn.lam),
                        e(-tl / s.learn.memory), e(-tl / s.learn.window))
    c = _Constants(first_order_gain(dt, s.u_tau),
                   first_order_gain(dt, 1.0 / s.zf_omega) if s.kin.exact else None,
                   tuple(e(sg * s.gamma[i] * s.alpha[i] * dt) for i in range(5)),
                   e(-s.rho_gamma * s.rho_alpha * dt), e(-s.d_gamma * s.d_alpha * dt),
                   e(-s.d1_gamma * s.d_alpha * dt), first_order_gain(dt, s.inf_window), lc,
                   e(sg * s.w_gamma * s.w_leak * (tl if s.planar else dt)),
                   math.sin(s.kin.theta_max), 1.0 / (s.r_hi - s.r_lo),
                   kin_constants(s.kin, dt) if s.kin.exact else None)
    if len(s.cache) >= 16:               # a jittering period (free-running node)
        s.cache.clear()
    s.cache[dt] = c
    return c


class AdaptiveState(NamedTuple, Generic[V]):
    """Estimates and filter states of ``paper``/``robust`` (an immutable value)."""

    kin: KinState[V]
    zf: DepthFilterState[V]
    nu_prev: np.ndarray          # nu of the last step, (6,) / (6, n) (paper basis)
    nu_dot: np.ndarray           # eta'' estimate, (6,) / (6, n) (paper basis)
    L_hat: tuple[V, V, V, V, V]  # L1..L5
    rho_hat: V                   # inverse control gain estimate, kg m^2
    W_hat: np.ndarray            # NN weights (68,) / (68, n); planar (k,) / (k, n)
    d_hat: V                     # heave-bias estimate, m/s
    d1_hat: V                    # depth-proportional heave bias, m/s
    u_f: V                       # low-passed surge speed, m/s
    fin: V                       # the fin model's angle, rad
    sat_duty: V                  # limited duty (first order, infeasible.window)
    learn: LearnState[V]         # composite learning filters and memory
    steps: int                   # steps since the start (one counter for a batch)
    w_report: tuple[Any, ...]    # planar: (||W_s||, tracked weights) of W_hat (internals)


def initial(s: AdaptiveSettings, xp: ArrayNamespace[V]) -> AdaptiveState[V]:
    """Return the initial estimates L0, rho0, W0, d0 and empty filters."""
    zero = xp.full(0.0)
    l1, l2, l3, l4, l5 = s.l0
    w = xp.full_vector(s.w_init, s.n_w)
    if s.planar:
        w = w * s.inv_scales                  # the physical weights W = W_s / scale
    return AdaptiveState(kin_initial(xp), DepthFilterState(zero, zero, False),
                         xp.full_vector(0.0, 6), xp.full_vector(0.0, 6),
                         (xp.full(l1), xp.full(l2), xp.full(l3), xp.full(l4), xp.full(l5)),
                         xp.full(s.rho0), w, xp.full(s.d0), zero, zero, zero, zero,
                         learn_initial(s.n_w if s.planar else 0, xp), 0,
                         _w_report(s, w, xp))


def scaled_weights(s: AdaptiveSettings, w: np.ndarray) -> np.ndarray:
    """Planar basis: the scaled weights ``W_s = W scale`` of physical weights ``W``."""
    out: np.ndarray = w * s.scales
    return out


def _w_report(s: AdaptiveSettings, w: np.ndarray, xp: ArrayNamespace[V]
              ) -> tuple[V | float, ...]:
    """Planar: ``(||W_s||, W[name] for TRACKED_WEIGHTS)`` of physical weights ``w``."""
    if not s.planar:
        return ()
    ws = scaled_weights(s, w)
    vals: list[V | float] = list(xp.entries(w, s.tracked_in))
    vals.append(0.0)                          # what s.tracked's -1 (not in the basis) picks
    return (xp.sqrt(xp.dot(ws, ws)),) + tuple(map(vals.__getitem__, s.tracked))


def retune(s: AdaptiveSettings, st: AdaptiveState[V], xp: ArrayNamespace[V]
           ) -> AdaptiveState[V]:
    """Keep the estimates on a parameter update; re-project d_hat if bias.max shrank."""
    if st.W_hat.shape[0] != s.n_w:
        msg = (f'basis changed from {st.W_hat.shape[0]} to {s.n_w} entries: the weights do '
               'not carry over (reset the controller to change basis or basis.extra)')
        raise ParameterError(msg)
    return st._replace(d_hat=xp.clip(st.d_hat, -s.d_max, s.d_max),
                       d1_hat=xp.clip(st.d1_hat, -s.d_max, s.d_max),
                       w_report=_w_report(s, st.W_hat, xp))


def weight_names(s: AdaptiveSettings) -> tuple[str, ...]:
    """Names of the entries of ``W_hat`` for these settings (the basis in use)."""
    return regressor_names(s.extra) if s.planar else BASIS_NAMES


def _pick(xp: ArrayNamespace[V], mask: V | bool, a: V, b: V) -> V:
    """``xp.where`` that skips the work when the mask is one plain bool."""
    if mask is True:
        return a
    if mask is False:
        return b
    return xp.where(mask, a, b)


def step(s: AdaptiveSettings, st: AdaptiveState[V], inp: LawInputs[V], dt: float,  # noqa: C901
         xp: ArrayNamespace[V]) -> tuple[AdaptiveState[V], V, tuple[V | float, ...]]:
    """One control step: torque (N m, clipped at the torque limit), new state, internals."""
    c = _constants(s, dt)
    ks, k = s.kin, st.kin
    init = k.init
    exact = ks.exact
    nu = inp.nu
    # 0. speed and authority
    fin_gain: V | float = 1.0                      # fin moment per rad, N m/rad
    tau_lim: V | float = ks.tau_max
    u_f: V = st.u_f
    if s.u_measured or s.speed_authority or s.fins:
        u_f, g_u, tau_lim = speed_schedule(xp, inp.u, u_f, init, c.a_u, s.u_min, s.fin_coeff,
                                           s.margin, s.fin_limit, ks.tau_max,
                                           s.speed_authority)
        if s.fins or s.speed_authority:
            fin_gain = g_u
    u0: V | float = u_f if s.u_measured else ks.u0
    if s.planar or not init:      # eta'' estimate (paper basis): filtered backward difference
        nu_dot = st.nu_dot
    else:
        nu_dot = nu - st.nu_prev              # a fresh array: in-place below is safe
        nu_dot *= 1.0 / dt
        nu_dot -= st.nu_dot
        nu_dot *= dt / (ks.accel_tau + dt)
        nu_dot += st.nu_dot
    l1, l2, l3, l4, l5 = st.L_hat
    g1, g2, g3, g4, g5 = s.gamma
    a1, a2, a3, a4, a5 = s.alpha
    l10, l20, l30, l40, l50 = s.l0
    sg = s.sign                                   # -1: corrected leakage (erratum 3)
    sig1 = s.sigma1
    e_z_meas = inp.z - inp.z_d
    zf, z = depth_filter_step(st.zf, inp.z, inp.z_dot, s.zf_omega, dt, s.zf_enabled,
                              c.a_z)
    z_rate: V = (inp.z_dot + s.zf_omega * (inp.z - z) if s.zf_enabled and zf.initialised
                 else inp.z_dot)
    e_z = z - inp.z_d
    s1 = xp.tanh(e_z / sig1)
    v_z = e_z - k.xi_z                            # compensated depth error
    dl1 = g1 * (v_z * e_z + sg * a1 * (l1 - l10))                          # (3.3)
    dl2 = g2 * (v_z * s1 + sg * a2 * (l2 - l20))
    d_hat, d1 = st.d_hat, st.d1_hat
    dd = s.d_gamma * (v_z - s.d_alpha * (d_hat - s.d0))                   # heave bias
    zeta: V | float = 0.0
    d_tot: V = d_hat
    if s.d1_gamma > 0.0:                          # affine in depth: d = d0 + d1 z/scale
        zeta = z * s.inv_d_scale
        d_tot = d_hat + d1 * zeta
        dd = dd + (s.d1_gamma * (v_z * zeta - s.d_alpha * d1) * zeta
                   + d1 * z_rate * s.inv_d_scale)
    kc = c.kin
    if exact and inp.frozen:     # held estimates: only d1_hat z'/scale moves theta_d0
        o = kinematics(ks, k, inp, dt, xp, e_z, s1, sig1, l1, l2, 0.0, 0.0, d_tot,
                       d1 * z_rate * s.inv_d_scale, s.d_gamma, u0, z, z_rate, kc)
    else:
        o = kinematics(ks, k, inp, dt, xp, e_z, s1, sig1, l1, l2, dl1, dl2, d_tot, dd,
                       s.d_gamma, u0, z, z_rate, kc)
    e_q, q_c_dot = o.e_q, o.q_c_dot
    v_q = e_q - k.xi_q
    # 3. the network
    w: np.ndarray = st.W_hat
    conf: V | float = 1.0
    if s.planar:
        raw = regressor(xp, inp.roll, inp.theta, inp.u, inp.w, inp.q, s.extra)
        w_phys = xp.coeffs(w)                     # the physical weights W = W_s / scale
        w_phi = xp.lincomb(w_phys, raw)           # W^T phi on the measured state
        if s.learning:
            if st.steps >= c.learn.every:         # a prediction error exists
                ls = st.learn
                ratio = xp.sqrt(ls.ep2 / xp.maximum(ls.tf2, 1e-300))
                conf = xp.clip((s.r_hi - ratio) * c.inv_r, 0.0, 1.0)
            else:
                conf = 0.0
        w_ff: V = (xp.lincomb(w_phys, regressor_at(xp, raw, o.th_c, o.q_c, s.extra))
                   if s.desired else w_phi)
        if s.learning or s.ff_gain != 1.0:
            w_ff = w_ff * (s.ff_gain * conf)
    else:
        assert s.basis is not None                # the paper basis has its buffer
        phi = s.basis.evaluate(inp.roll, inp.theta, nu, nu_dot)   # (4.1), scratch buffer
        w_phi = xp.dot(w, phi)
        w_ff = w_phi if s.ff_gain == 1.0 else w_phi * s.ff_gain
    # 4. torque (3.15)
    t3 = xp.tanh(e_q / s.sigma3)
    tau: V = -ks.k3 * e_q - o.v_theta - w_ff - 0.5 * l3 * e_q - l5 * t3
    rho = st.rho_hat
    if s.use_rho:
        tau = tau + rho * q_c_dot
        t2: V | float = 0.0
    else:
        t2 = xp.tanh(e_q * q_c_dot / s.sigma2)
        tau = tau - l4 * q_c_dot * t2
    tau_cmd = xp.clip(tau, -tau_lim, tau_lim)
    clip_sat = tau_cmd != tau
    # 5. fins: applied torque over the next period, limitation
    meas = inp.tau_achieved
    use_meas = s.use_achieved and meas is not None
    rate_lim: V | bool = False
    ang_lim: V | bool = False
    fin = st.fin
    if s.fins:
        if use_meas and meas is not None:
            tau_ach: V = meas
            start = meas / fin_gain
        else:
            start = st.fin
            tau_ach = st.fin * fin_gain
        fp = fin_predict(xp, start, tau_cmd / fin_gain, dt, s.fin_limit, s.fin_rate, s.fin_tc)
        fin, rate_lim, ang_lim = fp.end, fp.rate_limited, fp.angle_limited
        tau_app: V = fp.mean * fin_gain
        limited = xp.logical_or(clip_sat, rate_lim, ang_lim)
    else:
        tau_ach = meas if use_meas and meas is not None else k.tau_prev
        tau_app = tau_cmd
        limited = clip_sat
    # 6. adaptation
    mode = s.sat_mode
    if inp.frozen:
        adapting: V | bool = False
    elif mode == 'freeze':
        adapting = xp.logical_not(limited)
    else:
        adapting = True
    track: V | bool = adapting
    if mode == 'both':            # adapting and not limited (one call while adapting)
        track = xp.logical_not(limited)
        if adapting is not True:
            track = xp.logical_and(adapting, track)
    d_new, d1_new = d_hat, d1
    rho_new = rho
    w_new = w
    l_hat = st.L_hat
    w_norm: V | None = None
    if xp.any(adapting):
        if exact:
            dec = c.dec_l
            n1 = l10 + dec[0] * (l1 - l10) + dt * g1 * v_z * e_z
            n2 = l20 + dec[1] * (l2 - l20) + dt * g2 * v_z * s1
            gt = track * dt               # 0 while the tracking terms are held ('both')
            n3 = l30 + dec[2] * (l3 - l30) + gt * g3 * 0.5 * v_q * e_q
            n4 = l4 if s.use_rho else (l40 + dec[3] * (l4 - l40)
                                       + gt * g4 * v_q * q_c_dot * t2)
            n5 = l50 + dec[4] * (l5 - l50) + gt * g5 * v_q * t3
        else:
            n1 = l1 + dt * dl1
            n2 = l2 + dt * dl2
            n3 = l3 + dt * g3 * (0.5 * v_q * e_q + sg * a3 * (l3 - l30))
            n4 = l4 if s.use_rho else l4 + dt * g4 * (v_q * q_c_dot * t2 + sg * a4 * (l4 - l40))
            n5 = l5 + dt * g5 * (v_q * t3 + sg * a5 * (l5 - l50))
            if mode == 'both':            # tracking terms only leak while limited
                n3 = _pick(xp, track, n3, l3 + dt * g3 * sg * a3 * (l3 - l30))
                n5 = _pick(xp, track, n5, l5 + dt * g5 * sg * a5 * (l5 - l50))
        if s.hold_on_clip and xp.any(o.clipped):        # anti-windup of L1, L2
            n1, n2 = xp.where(o.clipped, l1, n1), xp.where(o.clipped, l2, n2)
        if s.d_gamma > 0.0 or s.d1_gamma > 0.0:
            if exact:
                cand = s.d0 + c.dec_d * (d_hat - s.d0) + dt * s.d_gamma * v_z
                cand1 = c.dec_d1 * d1 + dt * s.d1_gamma * v_z * zeta
            else:
                cand = d_hat + dt * s.d_gamma * (v_z - s.d_alpha * (d_hat - s.d0))
                cand1 = d1 + dt * s.d1_gamma * (v_z * zeta - s.d_alpha * d1)
            # anti-windup: hold while theta_d is clipped and the update pushes it further out
            change = (cand - d_hat) + ((cand1 - d1) * zeta if s.d1_gamma > 0.0 else 0.0)
            upd = xp.logical_or(xp.logical_not(o.clipped), (o.theta_d0 - o.theta_d) * change
                                < 0.0)
            if adapting is not True:
                upd = xp.logical_and(adapting, upd)
            d_new = _pick(xp, upd, xp.clip(cand, -s.d_max, s.d_max), d_hat)
            if s.d1_gamma > 0.0:
                d1_new = _pick(xp, upd, xp.clip(cand1, -s.d_max, s.d_max), d1)
        if s.use_rho and not s.learn_frozen:
            if exact:
                r = s.rho0 + c.dec_rho * (rho - s.rho0) - gt * s.rho_gamma * v_q * q_c_dot
            else:
                r = rho - dt * s.rho_gamma * (v_q * q_c_dot + s.rho_alpha * (rho - s.rho0))
                if mode == 'both':
                    r = _pick(xp, track, r, rho - dt * s.rho_gamma * s.rho_alpha * (rho - s.rho0))
            rho_new = _pick(xp, adapting, xp.clip(r, s.rho_min, s.rho_max), rho)
        if not s.planar:
            # W' = Gamma1 [v_q phi + sg Gamma2 (W - W0)]                      (3.17)
            gw = dt * s.w_gamma
            f = c.dec_w if exact else 1.0 + sg * gw * s.w_leak
            if s.w_init != 0.0:
                wd = w - s.w_init                  # fresh arrays: in-place below is safe
                wd *= f
            else:
                wd = w * f
            wd += phi * (gw * (v_q if mode != 'both' else _pick(xp, track, v_q, xp.full(0.0))))
            if s.projection:
                norm = xp.sqrt(xp.dot(wd, wd))
                over = norm > s.w_max
                if xp.any(over):
                    wd *= xp.where(over, s.w_max / xp.maximum(norm, s.w_max), xp.full(1.0))
                elif s.w_init == 0.0 and adapting is True:
                    w_norm = norm                  # = ||W_hat|| of the new weights, exactly
            if s.w_init != 0.0:
                wd += s.w_init
            w_new = wd if adapting is True else np.where(adapting, wd, w)
        if s.projection:
            lm = s.l_max
            n1, n2, n3 = xp.clip(n1, 0.0, lm), xp.clip(n2, 0.0, lm), xp.clip(n3, 0.0, lm)
            n4, n5 = xp.clip(n4, 0.0, lm), xp.clip(n5, 0.0, lm)
        if adapting is True:
            l_hat = (n1, n2, n3, n4, n5)
        else:
            l_hat = (xp.where(adapting, n1, l1), xp.where(adapting, n2, l2),
                     xp.where(adapting, n3, l3), xp.where(adapting, n4, l4),
                     xp.where(adapting, n5, l5))
    # 7. composite learning and the W tracking term (planar basis), every T_l
    learn = st.learn
    count = st.steps + 1 if init else 0
    w_report = st.w_report
    if s.planar and (not init or count % c.learn.every == 0):
        phi_s = xp.stack(raw) * s.inv_scales
        if not init:                  # the first sample of the regression
            learn = learn._replace(q_l=inp.q, tau_l=tau_ach, phi_prev=phi_s)
        else:
            update = xp.any(adapting) and not s.learn_frozen
            w_s = scaled_weights(s, w)
            w_s_new = w_s
            if s.learning:
                theta = xp.prepend((rho_new * RHO_SCALE,), w_s)
                learn, theta = composite_step(s.learn, c.learn, learn, inp.q, tau_ach, phi_s,
                                              theta, update, xp)
                if update:
                    rho_l = xp.entries(theta, (0,))[0] * (1.0 / RHO_SCALE)
                    rho_new = _pick(xp, adapting, xp.clip(rho_l, s.rho_min, s.rho_max),
                                    rho_new)
                    w_s_new = theta[1:]
            if update:
                if s.w_gamma > 0.0:   # W_s <- W0 + exp(-G1 G2 T_l)(W_s - W0) + T_l G1 v_q phi_s
                    base = w_s_new if s.w_init == 0.0 else w_s_new - s.w_init
                    w_s_new = base * c.dec_w + phi_s * (c.learn.tl * s.w_gamma * (v_q * track))
                    if s.w_init != 0.0:
                        w_s_new = w_s_new + s.w_init
                if s.projection:      # ||W_s - W0|| <= w.max_norm
                    dw = w_s_new - s.w_init if s.w_init != 0.0 else w_s_new   # x - 0 = x
                    norm = xp.sqrt(xp.dot(dw, dw))
                    over = norm > s.w_max
                    if xp.any(over):
                        w_s_new = s.w_init + dw * xp.where(
                            over, s.w_max / xp.maximum(norm, s.w_max), xp.full(1.0))
                if adapting is not True:
                    w_s_new = np.where(adapting, w_s_new, w_s)
                w_new = w_s_new * s.inv_scales
                w_report = _w_report(s, w_new, xp)
    # 8. compensating signals
    if mode in ('compensate', 'both'):
        if s.fins:
            dtau: V | float = tau_app - tau
        elif inp.tau_achieved is not None and k.init:
            dtau = inp.tau_achieved - k.tau_prev
        else:
            dtau = tau_cmd - tau
    else:
        dtau = 0.0
    xi_z, xi_th, xi_q = compensate(ks, k, o, dtau, s.rho0, dt, u0, kc)
    # 9. infeasibility report
    lim_any = xp.logical_or(limited, o.clipped)
    duty: V = st.sat_duty + c.a_duty * (lim_any - st.sat_duty)
    shift = inp.z_d_shift
    infeasible = xp.logical_or(
        xp.logical_or(shift > s.inf_e_z, shift < -s.inf_e_z, xp.abs(inp.z_d_dot) > u0 * c.sin_th),
        xp.logical_and(duty > s.inf_duty, xp.abs(e_z) > s.inf_e_z))
    # tuple.__new__: the same NamedTuple values without their Python-level __new__ (hot path)
    new: AdaptiveState[V] = tuple.__new__(AdaptiveState, (
        tuple.__new__(KinState, (True, o.th_c, o.th_c_dot, o.q_c, o.q_c_dot, xi_z, xi_th,
                                 xi_q, inp.z_d_ddot, tau_cmd)),
        zf, nu, nu_dot, l_hat, rho_new, w_new, d_new, d1_new, u_f, fin, duty, learn, count,
        w_report))
    L1, L2, L3, L4, L5 = l_hat  # noqa: N806  (the internals' names)
    if s.planar:
        w_norm, *tracked = w_report
    else:
        if w_norm is None:
            w_norm = xp.sqrt(xp.dot(w_new, w_new))
        tracked = list(xp.entries(w_new, _TRACKED_IDX))
    d_rep = d_new + d1_new * zeta if s.d1_gamma > 0.0 else d_new
    ls = new.learn
    internals: tuple[V | float, ...] = (
        e_z_meas, o.e_theta, e_q, o.th_c, o.q_c, o.th_c_dot, q_c_dot, L1, L2, L3, L4, L5,
        rho_new, w_norm, w_phi, tau, tau_cmd, limited, track, k.xi_z, k.xi_th, k.xi_q,
        *tracked, e_z, d_rep, u0, tau_lim, tau_app, rate_lim, ang_lim, o.clipped, o.theta_up,
        ls.e_pred, ls.tr_q, duty, infeasible, conf, w_ff, d1_new)
    return new, tau_cmd, internals


def check(v: Mapping[str, Any]) -> None:
    """Cross-parameter checks of ``paper``/``robust``."""
    kin_check(v)
    for i, g in enumerate(v['adapt.gamma']):
        if g <= 0.0:
            msg = f'adapt.gamma[{i}] must be > 0, allowed (0, inf), got {g}'
            raise ParameterError(msg)
    if v['rho.min'] >= v['rho.max']:
        msg = f"rho.min must be < rho.max, got {v['rho.min']} >= {v['rho.max']}"
        raise ParameterError(msg)
    if abs(v['bias.init']) > v['bias.max']:
        msg = (f"bias.init must lie in [-bias.max, bias.max] = [{-v['bias.max']}, "
               f"{v['bias.max']}] m/s, got {v['bias.init']}")
        raise ParameterError(msg)
    if not v['rho.min'] <= v['rho.init'] <= v['rho.max']:
        msg = (f"rho.init must lie in [rho.min, rho.max] = [{v['rho.min']}, "
               f"{v['rho.max']}], got {v['rho.init']}")
        raise ParameterError(msg)
    lo, hi = v['learning.confidence']
    if not lo < hi:
        msg = f'learning.confidence must be (r_lo, r_hi) with r_lo < r_hi, got {[lo, hi]}'
        raise ParameterError(msg)
    if v['basis'] != 'planar':
        for name, bad in (('learning.enabled', v['learning.enabled']),
                          ('learning.feedforward', v['learning.feedforward'] == 'desired')):
            if bad:
                msg = (f"{name} needs basis: 'planar' (the paper basis holds eta'', "
                       f"collinear with rho q'), got basis {v['basis']!r}")
                raise ParameterError(msg)


# Tuned on the REMUS 100 with stern planes (doc/controller.md): issue 11 (any rate, any
# speed, fin-aware, envelope barrier, a network that learns).
ROBUST_DEFAULTS: dict[str, Any] = {
    'k1': 0.45, 'k2': 1.5, 'k3': 20.0, 'derivatives': 'filter', 'compensated': True,
    'theta_max': 0.6, 'q_max': 0.2, 'tau_max': 1000.0, 'sigma1': 0.5, 'sigma3': 1.0,
    'adapt.gamma': [0.05, 0.05, 0.5, 0.02, 0.5], 'adapt.alpha': [0.05] * 5,
    'adapt.hold_on_clip': True, 'w.gamma': 0.02, 'w.leak': 0.05, 'gain_term': 'rho',
    'saturation_adaptation': 'both', 'projection': True, 'adapt.L_max': 20.0,
    'w.max_norm': 100.0, 'z_filter.enabled': True, 'bias.gamma': 0.05,
    'bias.depth_gamma': 0.1, 'discretisation': 'exact', 'filter.rate_feedforward': True,
    'envelope.rate': 0.3, 'u0_source': 'measured', 'authority': 'speed',
    'actuator_model': 'fins', 'basis': 'planar', 'learning.enabled': True,
    'learning.feedforward': 'desired', 'learning.period': 0.1,
}

LAW_SPECS = (
    LawSpec('robust', 'adaptive NN backstepping for the real vehicle: any control rate, '
            'speed-scheduled authority, fin-aware adaptation, envelope barrier, composite '
            'learning (default)',
            with_defaults(ADAPTIVE_PARAMS, ROBUST_DEFAULTS), settings, initial, step,
            ADAPTIVE_INTERNALS, check, retune, max_period=max_period),
    LawSpec('paper', "the paper's adaptive NN backstepping law (3.4)-(3.17), corrected, "
            'with its settings (4.3)', ADAPTIVE_PARAMS, settings, initial, step,
            ADAPTIVE_INTERNALS, check, retune, max_period=max_period),
)

"""
Adaptive NN backstepping diving laws: ``paper`` (corrected (3.4)-(3.17)) and ``robust``.

Both variants are one step function, :func:`step`; the variant is a set of parameter
values, so the paper's behaviour is reachable from the robust one by configuration.
Steps 1-2 (errors, ``theta_d``, ``q_d``, command filters, compensating signals) are in
:mod:`auv_dive_control.laws.kinematics`.

``eta''`` in the basis is the one-step backward difference of the measured ``nu``,
optionally first-order filtered (``accel_tau``): it never depends on the torque being
computed, which breaks the algebraic loop ``q' -> phi -> tau -> q'``.

Every adaptive law is integrated by explicit Euler at the control step, after the
torque is computed from the current estimates; with ``adapt.leakage_sign = -1`` (the
corrected law, erratum 3) ``L_i' = gamma_i [regressor_i - alpha_i (L_i - L_i0)]`` and
``W' = Gamma1 [v_q phi - Gamma2 (W - W0)]``.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Generic, Mapping, NamedTuple

import numpy as np

from auv_dive_control.basis import BASIS_NAMES, BASIS_SIZE, Basis
from auv_dive_control.depth_filter import DepthFilterState, depth_filter_step
from auv_dive_control.errors import ParameterError
from auv_dive_control.laws.kinematics import (KINEMATICS_PARAMS, KinSettings, KinState,
                                              compensate, kin_initial, kin_settings,
                                              kinematics)
from auv_dive_control.laws.spec import (ControllerParams, LawInputs, LawSpec, ParamSpec,
                                        float_param, nonnegative, positive, with_defaults)
from auv_dive_core.backend import ArrayNamespace, V

__all__ = ['ADAPTIVE_INTERNALS', 'ADAPTIVE_PARAMS', 'TRACKED_WEIGHTS', 'AdaptiveSettings',
           'AdaptiveState', 'LAW_SPECS', 'settings', 'initial', 'step', 'retune']

# Weights reported in the internals (the paper's Fig. 4): those of the basis entries
# that carry the planar pitch dynamics.
TRACKED_WEIGHTS: tuple[str, ...] = ('q_dot', 'w', 'q', 'u*w', 'u*q', 'q*q', 'stheta',
                                    'ctheta')
_TRACKED_IDX = tuple(BASIS_NAMES.index(n) for n in TRACKED_WEIGHTS)

ADAPTIVE_INTERNALS: tuple[str, ...] = (
    'e_z', 'e_theta', 'e_q', 'theta_d', 'q_d', 'theta_d_dot', 'q_d_dot',
    'L1', 'L2', 'L3', 'L4', 'L5', 'rho_hat', 'W_norm', 'W_phi',
    'tau_raw', 'tau_cmd', 'saturated', 'adapting', 'xi_z', 'xi_theta', 'xi_q') + tuple(
    f'W[{n}]' for n in TRACKED_WEIGHTS) + ('e_z_f', 'd_hat')

ADAPTIVE_PARAMS: tuple[ParamSpec, ...] = KINEMATICS_PARAMS + (
    positive('sigma1', 1.0, 'tanh width sigma1 of the L2 term', 'm'),
    positive('sigma2', 1.0, 'tanh width sigma2 of the L4 term', 'rad^2/s^3'),
    positive('sigma3', 1.0, 'tanh width sigma3 of the L5 term', 'rad/s'),
    ParamSpec('adapt.gamma', [0.02] * 5, list, 'adaptation gains gamma1..gamma5 (> 0)',
              0.0, float('inf'), '', True, length=5),
    ParamSpec('adapt.alpha', [0.005] * 5, list, 'leakage alpha1..alpha5 (>= 0)',
              0.0, float('inf'), '', length=5),
    ParamSpec('adapt.L0', [0.0] * 5, list,
              'leakage targets and initial estimates L10..L50', 0.0, float('inf'), '',
              length=5),
    ParamSpec('adapt.leakage_sign', -1, int,
              "-1 = corrected law (minus leakage); +1 = the paper's printed '+alpha' "
              "(diverges like exp(alpha gamma t); for demonstration only)",
              choices=(-1, 1)),
    positive('w.gamma', 0.02, 'NN adaptation gain Gamma1 = w.gamma * I'),
    positive('w.leak', 0.005, 'NN leakage Gamma2 = w.leak * I'),
    float_param('w.init', 0.0, 'every entry of W0 (initial estimate and leakage target)'),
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
              "'none' = adapt always; 'freeze' = stop adaptation while |tau| exceeds "
              "tau_max; 'compensate' = adapt on errors compensated for the torque deficit",
              choices=('none', 'freeze', 'compensate')),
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
    w_gamma: float              # Gamma1 = w_gamma I
    w_leak: float               # Gamma2 = w_leak I
    w_init: float               # every entry of W0
    use_rho: bool               # gain_term 'rho' (else the paper's L4 term)
    rho0: float
    rho_gamma: float
    rho_alpha: float
    rho_min: float
    rho_max: float
    sat_mode: str               # 'none' | 'freeze' | 'compensate'
    projection: bool
    l_max: float
    w_max: float
    zf_enabled: bool
    zf_omega: float
    d_gamma: float              # heave-bias estimate (0 = off)
    d_alpha: float
    d0: float
    d_max: float
    basis: Basis                # scratch buffer for phi (never part of the state)


def settings(params: ControllerParams, xp: ArrayNamespace[Any]) -> AdaptiveSettings:
    """Unpack validated parameters once (and the basis buffer for backend ``xp``)."""
    v = params.values
    return AdaptiveSettings(
        kin_settings(v), v['sigma1'], v['sigma2'], v['sigma3'], tuple(v['adapt.gamma']),
        tuple(v['adapt.alpha']), tuple(v['adapt.L0']), float(v['adapt.leakage_sign']),
        v['w.gamma'], v['w.leak'], v['w.init'], v['gain_term'] == 'rho', v['rho.init'],
        v['rho.gamma'], v['rho.alpha'], v['rho.min'], v['rho.max'],
        v['saturation_adaptation'], bool(v['projection']), v['adapt.L_max'],
        v['w.max_norm'], bool(v['z_filter.enabled']), v['z_filter.omega'],
        v['bias.gamma'], v['bias.alpha'], v['bias.init'], v['bias.max'], Basis(xp.n))


class AdaptiveState(NamedTuple, Generic[V]):
    """Estimates and filter states of ``paper``/``robust`` (an immutable value)."""

    kin: KinState[V]
    zf: DepthFilterState[V]
    nu_prev: np.ndarray          # nu of the last step, (6,) / (6, n)
    nu_dot: np.ndarray           # eta'' estimate, (6,) / (6, n)
    L_hat: tuple[V, V, V, V, V]  # L1..L5
    rho_hat: V                   # inverse control gain estimate, kg m^2
    W_hat: np.ndarray            # NN weights, (68,) / (68, n)
    d_hat: V                     # heave-bias estimate, m/s


def initial(s: AdaptiveSettings, xp: ArrayNamespace[V]) -> AdaptiveState[V]:
    """Return the initial estimates L0, rho0, W0, d0 and empty filters."""
    zero = xp.full(0.0)
    l1, l2, l3, l4, l5 = s.l0
    return AdaptiveState(kin_initial(xp), DepthFilterState(zero, zero, False),
                         xp.full_vector(0.0, 6), xp.full_vector(0.0, 6),
                         (xp.full(l1), xp.full(l2), xp.full(l3), xp.full(l4), xp.full(l5)),
                         xp.full(s.rho0), xp.full_vector(s.w_init, BASIS_SIZE), xp.full(s.d0))


def retune(s: AdaptiveSettings, st: AdaptiveState[V], xp: ArrayNamespace[V]
           ) -> AdaptiveState[V]:
    """Keep the estimates on a parameter update; re-project d_hat if bias.max shrank."""
    return st._replace(d_hat=xp.clip(st.d_hat, -s.d_max, s.d_max))


def _pick(xp: ArrayNamespace[V], mask: V | bool, a: V, b: V) -> V:
    """``xp.where`` that skips the work when the mask is one plain bool."""
    if mask is True:
        return a
    if mask is False:
        return b
    return xp.where(mask, a, b)


def step(s: AdaptiveSettings, st: AdaptiveState[V], inp: LawInputs[V], dt: float,
         xp: ArrayNamespace[V]) -> tuple[AdaptiveState[V], V, tuple[V | float, ...]]:
    """One control step: torque (N m, clipped at tau_max), new state and internals."""
    ks, k = s.kin, st.kin
    nu = inp.nu
    if k.init:                    # eta'' estimate: backward difference, first-order filtered
        nu_dot = nu - st.nu_prev              # a fresh array: in-place below is safe
        nu_dot *= 1.0 / dt
        nu_dot -= st.nu_dot
        nu_dot *= dt / (ks.accel_tau + dt)
        nu_dot += st.nu_dot
    else:
        nu_dot = st.nu_dot
    l1, l2, l3, l4, l5 = st.L_hat
    g1, g2, g3, g4, g5 = s.gamma
    a1, a2, a3, a4, a5 = s.alpha
    l10, l20, l30, l40, l50 = s.l0
    sg = s.sign                                   # -1: corrected leakage (erratum 3)
    sig1 = s.sigma1
    e_z_meas = inp.z - inp.z_d
    zf, z = depth_filter_step(st.zf, inp.z, inp.z_dot, s.zf_omega, dt, s.zf_enabled)
    e_z = z - inp.z_d
    s1 = xp.tanh(e_z / sig1)
    v_z = e_z - k.xi_z                            # compensated depth error
    dl1 = g1 * (v_z * e_z + sg * a1 * (l1 - l10))                          # (3.3)
    dl2 = g2 * (v_z * s1 + sg * a2 * (l2 - l20))
    d_hat = st.d_hat
    dd = s.d_gamma * (v_z - s.d_alpha * (d_hat - s.d0))                   # heave bias
    o = kinematics(ks, k, inp, dt, xp, e_z, s1, sig1, l1, l2, dl1, dl2, d_hat, dd,
                   s.d_gamma)
    e_q, q_c_dot = o.e_q, o.q_c_dot
    v_q = e_q - k.xi_q
    phi = s.basis.evaluate(inp.roll, inp.theta, nu, nu_dot)   # (4.1), scratch buffer
    w: np.ndarray = st.W_hat
    w_phi = xp.dot(w, phi)
    t3 = xp.tanh(e_q / s.sigma3)
    tau: V = -ks.k3 * e_q - o.v_theta - w_phi - 0.5 * l3 * e_q - l5 * t3  # (3.15)
    rho = st.rho_hat
    if s.use_rho:
        tau = tau + rho * q_c_dot
        t2: V | float = 0.0
    else:
        t2 = xp.tanh(e_q * q_c_dot / s.sigma2)
        tau = tau - l4 * q_c_dot * t2
    tau_max = ks.tau_max
    saturated = xp.abs(tau) > tau_max
    tau_cmd = xp.clip(tau, -tau_max, tau_max)
    adapting: V | bool
    if inp.frozen:
        adapting = False
    elif s.sat_mode == 'freeze':
        adapting = xp.logical_not(saturated)
    else:
        adapting = True
    d_new = d_hat
    w_norm: V | None = None
    if xp.any(adapting):
        n1 = l1 + dt * dl1
        n2 = l2 + dt * dl2
        n3 = l3 + dt * g3 * (0.5 * v_q * e_q + sg * a3 * (l3 - l30))
        n4 = l4 if s.use_rho else l4 + dt * g4 * (v_q * q_c_dot * t2 + sg * a4 * (l4 - l40))
        n5 = l5 + dt * g5 * (v_q * t3 + sg * a5 * (l5 - l50))
        if s.d_gamma > 0.0:           # anti-windup: hold while theta_d is clipped outward
            upd = adapting if ks.comp else xp.logical_and(adapting, xp.logical_or(
                xp.abs(o.theta_d0) <= ks.theta_max, dd * o.theta_d0 < 0.0))
            d_new = _pick(xp, upd, xp.clip(d_hat + dt * dd, -s.d_max, s.d_max), d_hat)
        if s.use_rho:
            r = rho - dt * s.rho_gamma * (v_q * q_c_dot + s.rho_alpha * (rho - s.rho0))
            rho = _pick(xp, adapting, xp.clip(r, s.rho_min, s.rho_max), rho)
        # W' = Gamma1 [v_q phi + sg Gamma2 (W - W0)]                          (3.17)
        c = dt * s.w_gamma
        f = 1.0 + sg * c * s.w_leak
        if s.w_init != 0.0:
            wd = w - s.w_init                  # fresh arrays: in-place below is safe
            wd *= f
        else:
            wd = w * f
        wd += phi * (c * v_q)
        if s.projection:
            norm = xp.sqrt(xp.dot(wd, wd))
            over = norm > s.w_max
            if xp.any(over):
                wd *= xp.where(over, s.w_max / xp.maximum(norm, s.w_max), xp.full(1.0))
            elif s.w_init == 0.0 and adapting is True:
                w_norm = norm                  # = ||W_hat|| of the new weights, exactly
            lm = s.l_max
            n1, n2, n3 = xp.clip(n1, 0.0, lm), xp.clip(n2, 0.0, lm), xp.clip(n3, 0.0, lm)
            n4, n5 = xp.clip(n4, 0.0, lm), xp.clip(n5, 0.0, lm)
        if s.w_init != 0.0:
            wd += s.w_init
        l_hat: tuple[V, V, V, V, V]
        if adapting is True:
            w, l_hat = wd, (n1, n2, n3, n4, n5)
        else:
            w = np.where(adapting, wd, w)
            l_hat = (xp.where(adapting, n1, l1), xp.where(adapting, n2, l2),
                     xp.where(adapting, n3, l3), xp.where(adapting, n4, l4),
                     xp.where(adapting, n5, l5))
    else:
        l_hat = st.L_hat
    if s.sat_mode == 'compensate':
        if inp.tau_achieved is not None and k.init:
            dtau: V | float = inp.tau_achieved - k.tau_prev
        else:
            dtau = tau_cmd - tau
    else:
        dtau = 0.0
    xi_z, xi_th, xi_q = compensate(ks, k, o, dtau, s.rho0, dt)
    new = AdaptiveState(
        KinState(True, o.th_c, o.th_c_dot, o.q_c, o.q_c_dot, xi_z, xi_th, xi_q,
                 inp.z_d_ddot, tau_cmd),
        zf, nu, nu_dot, l_hat, rho, w, d_new)
    L1, L2, L3, L4, L5 = l_hat  # noqa: N806  (the internals' names)
    internals: tuple[V | float, ...] = (
        e_z_meas, o.e_theta, e_q, o.th_c, o.q_c, o.th_c_dot, q_c_dot, L1, L2, L3, L4, L5, rho,
        xp.sqrt(xp.dot(w, w)) if w_norm is None else w_norm, w_phi, tau, tau_cmd, saturated,
        adapting, k.xi_z, k.xi_th, k.xi_q) + tuple(xp.entries(w, _TRACKED_IDX)) + (e_z, d_new)
    return new, tau_cmd, internals


def check(v: Mapping[str, Any]) -> None:
    """Cross-parameter checks of ``paper``/``robust``."""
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


# Tuned on the REMUS 100 with stern planes (doc/controller.md).
ROBUST_DEFAULTS: dict[str, Any] = {
    'k1': 0.45, 'k2': 1.5, 'k3': 20.0, 'derivatives': 'filter', 'compensated': True,
    'theta_max': 0.6, 'q_max': 0.2, 'tau_max': 3.5, 'sigma1': 0.5, 'sigma3': 1.0,
    'adapt.gamma': [0.05, 0.05, 0.5, 0.02, 0.5], 'adapt.alpha': [0.05] * 5,
    'w.gamma': 0.02, 'w.leak': 0.05, 'gain_term': 'rho',
    'saturation_adaptation': 'freeze', 'projection': True, 'adapt.L_max': 20.0,
    'w.max_norm': 50.0, 'z_filter.enabled': True, 'bias.gamma': 0.05,
}

LAW_SPECS = (
    LawSpec('robust', 'adaptive NN backstepping for the real vehicle: inverse-gain estimate, '
            'limits, command filters, saturation-aware adaptation, projection (default)',
            with_defaults(ADAPTIVE_PARAMS, ROBUST_DEFAULTS), settings, initial, step,
            ADAPTIVE_INTERNALS, check, retune),
    LawSpec('paper', "the paper's adaptive NN backstepping law (3.4)-(3.17), corrected, "
            'with its settings (4.3)', ADAPTIVE_PARAMS, settings, initial, step,
            ADAPTIVE_INTERNALS, check, retune),
)

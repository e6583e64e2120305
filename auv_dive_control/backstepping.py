"""
Adaptive NN backstepping diving laws: ``paper`` (corrected (3.4)-(3.17)) and ``robust``.

Both variants are one class, :class:`AdaptiveBackstepping`; the variant is a set of
parameter values (see ``params.py``), so the paper's behaviour is reachable from the
robust one by configuration.

Derivatives (parameter ``derivatives``):

* ``'nominal'``: ``theta_d'`` analytic from the measured depth rate ``z'`` (it holds the
  unknown dfz), ``theta_d''`` analytic with the nominal ``z'' = -u0 q``; ``z_d'''`` by a
  backward difference of ``z_d''``; the ``L_hat''`` terms are dropped (they are
  ``O(gamma)``).
* ``'filter'``: command-filtered backstepping (Farrell et al., 2009): ``theta_d`` and
  ``q_d`` pass through second-order filters that supply ``theta_c, theta_c'`` and
  ``q_c, q_c'``; with ``compensated`` the filter (and pitch-limit) deficits feed the
  compensating signals ``xi_z, xi_theta`` and adaptation runs on ``v = e - xi``.

``eta''`` in the basis is the one-step backward difference of the measured ``nu``,
optionally first-order filtered (``accel_tau``): it never depends on the torque being
computed, which breaks the algebraic loop ``q' -> phi -> tau -> q'``.

Every adaptive law is integrated by explicit Euler at the control step, after the
torque is computed from the current estimates.
"""
from __future__ import annotations

import math

import numpy as np

from auv_dive_control.basis import BASIS_NAMES, BASIS_SIZE, Basis
from auv_dive_control.depth_filter import DepthFilter
from auv_dive_control.params import ControllerParams
from auv_dive_control.reference import Reference
from auv_dive_control.state import VehicleState

__all__ = ['AdaptiveBackstepping', 'BacksteppingKinematics', 'ADAPTIVE_INTERNALS',
           'TRACKED_WEIGHTS', 'check_finite']

# Weights reported in the internals (the paper's Fig. 4): those of the basis entries
# that carry the planar pitch dynamics.
TRACKED_WEIGHTS: tuple[str, ...] = ('q_dot', 'w', 'q', 'u*w', 'u*q', 'q*q', 'stheta',
                                    'ctheta')
_TRACKED_IDX = np.array([BASIS_NAMES.index(n) for n in TRACKED_WEIGHTS])

ADAPTIVE_INTERNALS: tuple[str, ...] = (
    'e_z', 'e_theta', 'e_q', 'theta_d', 'q_d', 'theta_d_dot', 'q_d_dot',
    'L1', 'L2', 'L3', 'L4', 'L5', 'rho_hat', 'W_norm', 'W_phi',
    'tau_raw', 'tau_cmd', 'saturated', 'adapting', 'xi_z', 'xi_theta', 'xi_q') + tuple(
    f'W[{n}]' for n in TRACKED_WEIGHTS) + ('e_z_f', 'd_hat')


def _clip(x: float, lim: float) -> float:
    return lim if x > lim else (-lim if x < -lim else x)


def check_finite(state: VehicleState, ref: Reference, dt: float) -> None:
    """Raise ValueError naming the first non-finite input (before any state changes)."""
    eta, nu = state.eta, state.nu
    if math.isfinite(sum(eta.tolist()) + sum(nu.tolist()) + state.z_dot + ref.z_d
                     + ref.z_d_dot + ref.z_d_ddot + dt) and dt > 0.0:
        return
    fields = {'eta': eta, 'nu': nu, 'z_dot': state.z_dot, 'z_d': ref.z_d,
              'z_d_dot': ref.z_d_dot, 'z_d_ddot': ref.z_d_ddot, 'dt': dt}
    for name, value in fields.items():
        if not np.all(np.isfinite(value)):
            msg = f'controller input {name} is not finite: {value}'
            raise ValueError(msg)
    msg = f'controller dt must be > 0 s, got {dt}'
    raise ValueError(msg)


class BacksteppingKinematics:
    """
    Steps 1-2 shared by the backstepping laws: errors, ``theta_d``, ``q_d`` and rates.

    Holds the command filters, compensating signals, the ``eta''`` estimate and the
    ``z_d'''`` difference. Subclasses add the torque step (``_torque``).
    """

    internal_names: tuple[str, ...] = ()

    def __init__(self, params: ControllerParams) -> None:
        self.params = params
        self._nu_prev = np.zeros(6)
        self._nu_dot = np.zeros(6)
        self._tmp6 = np.zeros(6)
        self._frozen = False
        self.set_params(params)
        self.reset()

    # -- parameters ---------------------------------------------------------------
    def set_params(self, params: ControllerParams) -> None:
        """Apply new gains/options without touching estimates or filter states."""
        if params.law != self.params.law:
            msg = f'cannot switch law {self.params.law!r} -> {params.law!r} on a live controller'
            raise ValueError(msg)
        self.params = params
        v = params.values
        self._u0 = v['u0']
        self._k1, self._k2, self._k3 = v['k1'], v['k2'], v['k3']
        self._filter = v['derivatives'] == 'filter'
        self._wt, self._wq, self._zeta = (v['filter.omega_theta'], v['filter.omega_q'],
                                          v['filter.zeta'])
        self._comp = bool(v['compensated']) and self._filter
        self._theta_max = v['theta_max']
        self._q_max = v['q_max']
        self._tau_max = v['tau_max']
        self._accel_tau = v['accel_tau']

    # -- lifecycle ----------------------------------------------------------------
    def reset(self) -> None:
        """Forget filter states and restart from the initial estimates."""
        self._init = False
        self._th_c = self._th_c_dot = self._q_c = self._q_c_dot = 0.0
        self._xi_z = self._xi_th = self._xi_q = 0.0
        self._zdd_prev = 0.0
        self._tau_prev = 0.0
        self._nu_prev[:] = 0.0
        self._nu_dot[:] = 0.0
        self._last: tuple[float, ...] = (0.0,) * len(self.internal_names)

    def freeze(self, frozen: bool) -> None:
        """Freeze (True) or resume (False) adaptation; filters keep running."""
        self._frozen = bool(frozen)

    @property
    def frozen(self) -> bool:
        """Whether adaptation is frozen."""
        return self._frozen

    def _scalar_keys(self) -> tuple[str, ...]:
        return ('_init', '_th_c', '_th_c_dot', '_q_c', '_q_c_dot', '_xi_z', '_xi_th',
                '_xi_q', '_zdd_prev', '_tau_prev', '_frozen')

    def get_state(self) -> dict:
        """Return a deep copy of every estimate and filter state."""
        out: dict = {k.lstrip('_'): getattr(self, k) for k in self._scalar_keys()}
        out['nu_prev'] = self._nu_prev.copy()
        out['nu_dot'] = self._nu_dot.copy()
        out['last'] = tuple(self._last)
        return out

    def set_state(self, state: dict) -> None:
        """Restore a state from :meth:`get_state` (exact round trip)."""
        missing = [k.lstrip('_') for k in self._scalar_keys() if k.lstrip('_') not in state]
        if missing:
            msg = f'controller state lacks {missing}'
            raise KeyError(msg)
        for k in self._scalar_keys():
            setattr(self, k, state[k.lstrip('_')])
        self._nu_prev[:] = state['nu_prev']
        self._nu_dot[:] = state['nu_dot']
        self._last = tuple(state['last'])

    def internals(self) -> np.ndarray:
        """Return the internals of the last step, ordered as ``internal_names``."""
        return np.array(self._last, dtype=float)

    # -- shared steps -------------------------------------------------------------
    def _update_accel(self, nu: np.ndarray, dt: float) -> None:
        """``eta''`` estimate: backward difference of nu, first-order filtered."""
        if self._init:
            np.subtract(nu, self._nu_prev, out=self._tmp6)
            self._tmp6 *= 1.0 / dt
            a = dt / (self._accel_tau + dt)
            self._tmp6 -= self._nu_dot
            self._tmp6 *= a
            self._nu_dot += self._tmp6
        self._nu_prev[:] = nu

    def _kinematics(self, z: float, theta: float, q: float, z_dot: float, ref: Reference,
                    dt: float, l1: float, l2: float, dl1: float, dl2: float,
                    e_z: float, s1: float, sigma1: float, d_hat: float = 0.0,
                    dd: float = 0.0, g_d: float = 0.0) -> tuple[float, ...]:
        """
        Run steps 1-2 (errors, theta_d, q_d and their rates).

        ``d_hat`` (m/s) is the heave-bias estimate added to ``u0 theta_d``, ``dd`` its rate
        and ``g_d`` its gain (``d_hat'' = g_d e_z'`` in the analytic derivatives).

        Returns ``(theta_d0, e_theta, v_theta, q_d0, e_q, q_c_dot, theta_c, theta_c_dot,
        q_c)``.
        """
        u0, k1, k2 = self._u0, self._k1, self._k2
        zd_dot, zd_ddot = ref.z_d_dot, ref.z_d_ddot
        theta_d0 = (-zd_dot + (k1 + l1) * e_z + l2 * s1 + d_hat) / u0    # (3.4) + bias
        theta_d = _clip(theta_d0, self._theta_max)
        if not self._filter:
            ez_dot = z_dot - zd_dot
            g = 1.0 - s1 * s1
            s1_dot = g * ez_dot / sigma1
            zd3 = (zd_ddot - self._zdd_prev) / dt if self._init else 0.0
            ez_ddot = -u0 * q - zd_ddot                                   # nominal z''
            s1_ddot = g * (ez_ddot / sigma1 - 2.0 * s1 * ez_dot * ez_dot / (sigma1 * sigma1))
            if theta_d != theta_d0:
                th_dot = th_ddot = 0.0
            else:
                th_dot = (-zd_ddot + dl1 * e_z + (k1 + l1) * ez_dot + dl2 * s1
                          + l2 * s1_dot + dd) / u0
                th_ddot = (-zd3 + 2.0 * dl1 * ez_dot + (k1 + l1) * ez_ddot
                           + 2.0 * dl2 * s1_dot + l2 * s1_ddot + g_d * ez_dot) / u0
            e_th = theta - theta_d
            q_d0 = u0 * e_z - k2 * e_th + th_dot                          # (3.9)
            q_c_dot = u0 * ez_dot - k2 * (q - th_dot) + th_ddot
            q_d = _clip(q_d0, self._q_max)
            if q_d != q_d0:
                q_d0, q_c_dot = q_d, 0.0
            self._th_c, self._th_c_dot, self._q_c, self._q_c_dot = theta_d, th_dot, q_d0, \
                q_c_dot
            return theta_d0, e_th, e_th, q_d0, q - q_d0, q_c_dot, theta_d, th_dot, q_d0
        zeta = self._zeta
        if self._init:                       # semi-implicit Euler of the command filters
            w = self._wt
            self._th_c_dot += dt * (w * w * (theta_d - self._th_c) - 2.0 * zeta * w
                                    * self._th_c_dot)
            self._th_c += dt * self._th_c_dot
        else:
            self._th_c, self._th_c_dot = theta_d, 0.0
        e_th = theta - self._th_c
        v_z = e_z - self._xi_z
        q_d0 = u0 * v_z - k2 * e_th + self._th_c_dot                      # (3.9)
        q_d = _clip(q_d0, self._q_max)
        if self._init:
            w = self._wq
            self._q_c_dot += dt * (w * w * (q_d - self._q_c) - 2.0 * zeta * w
                                   * self._q_c_dot)
            self._q_c += dt * self._q_c_dot
        else:
            self._q_c, self._q_c_dot = q_d, 0.0
        return (theta_d0, e_th, e_th - self._xi_th, q_d0, q - self._q_c, self._q_c_dot,
                self._th_c, self._th_c_dot, self._q_c)

    def _compensate(self, dt: float, theta_d0: float, q_d0: float, dtau: float,
                    rho0: float) -> None:
        """Euler step of the compensating signals xi (command-filtered backstepping)."""
        if not self._comp:
            return
        u0 = self._u0
        xz, xt, xq = self._xi_z, self._xi_th, self._xi_q
        self._xi_z = xz + dt * (-self._k1 * xz - u0 * (self._th_c - theta_d0) - u0 * xt)
        self._xi_th = xt + dt * (-self._k2 * xt + (self._q_c - q_d0) + xq)
        self._xi_q = xq + dt * (-self._k3 * xq + dtau) / rho0

    def _finish(self, zd_ddot: float, tau_cmd: float) -> None:
        self._zdd_prev = zd_ddot
        self._tau_prev = tau_cmd
        self._init = True


class AdaptiveBackstepping(BacksteppingKinematics):
    """
    Adaptive NN backstepping (3.4), (3.9), (3.15) with the corrected update laws.

    See ``doc`` of the module for the derivative schemes; parameters in ``params.py``.
    ``step`` returns the pitch torque (N m, FRD, + nose up), clipped at ``tau_max``.
    """

    internal_names = ADAPTIVE_INTERNALS

    def __init__(self, params: ControllerParams) -> None:
        self.basis = Basis()
        self._w = np.zeros(BASIS_SIZE)
        self._wtmp = np.zeros(BASIS_SIZE)
        super().__init__(params)

    def set_params(self, params: ControllerParams) -> None:
        """Apply new gains/options; estimates are kept (re-projected if bounds shrink)."""
        super().set_params(params)
        v = params.values
        self._sig1, self._sig2, self._sig3 = v['sigma1'], v['sigma2'], v['sigma3']
        self._gam = tuple(v['adapt.gamma'])
        self._alp = tuple(v['adapt.alpha'])
        self._l0 = tuple(v['adapt.L0'])
        self._sgn = float(v['adapt.leakage_sign'])
        self._g1, self._g2, self._w0 = v['w.gamma'], v['w.leak'], v['w.init']
        self._use_rho = v['gain_term'] == 'rho'
        self._rho0, self._rho_g, self._rho_a = v['rho.init'], v['rho.gamma'], v['rho.alpha']
        self._rho_lo, self._rho_hi = v['rho.min'], v['rho.max']
        self._sat_mode = v['saturation_adaptation']
        self._proj = bool(v['projection'])
        self._l_max, self._w_max = v['adapt.L_max'], v['w.max_norm']
        if not hasattr(self, '_zf'):
            self._zf = DepthFilter(v['z_filter.omega'], v['z_filter.enabled'])
        self._zf.omega, self._zf.enabled = v['z_filter.omega'], bool(v['z_filter.enabled'])
        self._d_g, self._d_a = v['bias.gamma'], v['bias.alpha']
        self._d0, self._d_max = v['bias.init'], v['bias.max']
        if hasattr(self, '_d_hat'):
            self._d_hat = _clip(self._d_hat, self._d_max)

    def reset(self) -> None:
        """Restart from the initial estimates L0, rho0, W0 and empty filters."""
        super().reset()
        self._l = list(self._l0)
        self._rho = self._rho0
        self._w[:] = self._w0
        self._d_hat = self._d0
        self._zf.reset()

    def _scalar_keys(self) -> tuple[str, ...]:
        return super()._scalar_keys() + ('_rho', '_d_hat')

    def get_state(self) -> dict:
        """Return a deep copy of every estimate and filter state."""
        out = super().get_state()
        out['L_hat'] = np.array(self._l)
        out['W_hat'] = self._w.copy()
        out.update(self._zf.get_state())
        return out

    def set_state(self, state: dict) -> None:
        """Restore a state from :meth:`get_state` (exact round trip)."""
        super().set_state(state)
        self._l = [float(x) for x in state['L_hat']]
        self._w[:] = state['W_hat']
        self._zf.set_state(state)

    @property
    def W_hat(self) -> np.ndarray:  # noqa: N802  (paper's symbol)
        """Copy of the NN weight estimate, shape (68,)."""
        return self._w.copy()

    def step(self, state: VehicleState, ref: Reference, dt: float) -> float:
        """Compute the pitch torque (N m) for ``state`` and advance the estimates by dt."""
        check_finite(state, ref, dt)
        eta, nu = state.eta, state.nu
        z, roll, theta = float(eta[2]), float(eta[3]), float(eta[4])
        z_dot = float(state.z_dot)
        q = float(nu[4])
        self._update_accel(nu, dt)
        l1, l2, l3, l4, l5 = self._l
        g1, g2, g3, g4, g5 = self._gam
        a1, a2, a3, a4, a5 = self._alp
        l10, l20, l30, l40, l50 = self._l0
        sg = self._sgn                               # -1: corrected leakage (erratum 3)
        sig1 = self._sig1
        e_z_meas = z - ref.z_d
        z = self._zf.step(z, z_dot, dt)  # complementary depth filter (z if disabled)
        e_z = z - ref.z_d
        s1 = math.tanh(e_z / sig1)
        v_z = e_z - self._xi_z
        dl1 = g1 * (v_z * e_z + sg * a1 * (l1 - l10))                      # (3.3)
        dl2 = g2 * (v_z * s1 + sg * a2 * (l2 - l20))
        d_hat = self._d_hat
        dd = self._d_g * (v_z - self._d_a * (d_hat - self._d0))           # heave bias
        (theta_d0, e_th, v_th, q_d0, e_q, q_c_dot, th_c, th_c_dot,
         q_c) = self._kinematics(z, theta, q, z_dot, ref, dt, l1, l2, dl1, dl2,
                                 e_z, s1, sig1, d_hat, dd, self._d_g)
        v_q = e_q - self._xi_q
        phi = self.basis.evaluate(roll, theta, nu, self._nu_dot)
        w_phi = float(self._w @ phi)
        t3 = math.tanh(e_q / self._sig3)
        tau = -self._k3 * e_q - v_th - w_phi - 0.5 * l3 * e_q - l5 * t3    # (3.15)
        if self._use_rho:
            tau += self._rho * q_c_dot
            t2 = 0.0
        else:
            t2 = math.tanh(e_q * q_c_dot / self._sig2)
            tau -= l4 * q_c_dot * t2
        tau_max = self._tau_max
        saturated = abs(tau) > tau_max
        tau_cmd = _clip(tau, tau_max)
        adapting = not self._frozen and not (saturated and self._sat_mode == 'freeze')
        if adapting:
            l1 += dt * dl1
            l2 += dt * dl2
            l3 += dt * g3 * (0.5 * v_q * e_q + sg * a3 * (l3 - l30))
            if not self._use_rho:
                l4 += dt * g4 * (v_q * q_c_dot * t2 + sg * a4 * (l4 - l40))  # erratum 4
            l5 += dt * g5 * (v_q * t3 + sg * a5 * (l5 - l50))
            if self._d_g > 0.0 and (self._comp or abs(theta_d0) <= self._theta_max
                                    or dd * theta_d0 < 0.0):
                self._d_hat = _clip(d_hat + dt * dd, self._d_max)          # anti-windup
            if self._use_rho:
                rho = self._rho - dt * self._rho_g * (v_q * q_c_dot + self._rho_a
                                                      * (self._rho - self._rho0))
                self._rho = min(max(rho, self._rho_lo), self._rho_hi)
            # W' = Gamma1 [v_q phi + sg Gamma2 (W - W0)]                     (3.17)
            c = dt * self._g1
            w = self._w
            if self._w0 != 0.0:
                w -= self._w0
            w *= 1.0 + sg * c * self._g2
            np.multiply(phi, c * v_q, out=self._wtmp)
            w += self._wtmp
            if self._proj:
                n = math.sqrt(float(w @ w))
                if n > self._w_max:
                    w *= self._w_max / n
                    n = self._w_max
                lm = self._l_max
                l1, l2, l3, l4, l5 = (min(max(x, 0.0), lm) for x in (l1, l2, l3, l4, l5))
            if self._w0 != 0.0:
                w += self._w0
            self._l = [l1, l2, l3, l4, l5]
        if self._sat_mode == 'compensate':
            if state.tau_achieved is not None and self._init:
                dtau = float(state.tau_achieved) - self._tau_prev
            else:
                dtau = tau_cmd - tau
        else:
            dtau = 0.0
        xi = (self._xi_z, self._xi_th, self._xi_q)
        self._compensate(dt, theta_d0, q_d0, dtau, self._rho0)
        l_now = self._l
        self._last = (e_z_meas, e_th, e_q, th_c, q_c, th_c_dot, q_c_dot, l_now[0], l_now[1],
                      l_now[2], l_now[3], l_now[4], self._rho,
                      math.sqrt(float(self._w @ self._w)), w_phi, tau, tau_cmd,
                      float(saturated), float(adapting), xi[0], xi[1], xi[2],
                      *self._w.take(_TRACKED_IDX).tolist(), e_z, self._d_hat)
        self._finish(ref.z_d_ddot, tau_cmd)
        return tau_cmd

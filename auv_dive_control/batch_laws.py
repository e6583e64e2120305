"""
Batch (vectorised) versions of the diving laws: ``n`` plants stepped at once.

Every plant of a batch shares one validated :class:`~auv_dive_control.params.ControllerParams`
(the gains); the plants (states, references, estimates) differ. The arithmetic is the
scalar laws' (``backstepping.py``, ``nominal.py``, ``pid.py``) term by term and in the
same order, element-wise over a trailing batch axis of length ``n``; per-plant branches
(clips, saturation, freezing, projection) become masks. Results equal the scalar laws' to
rounding (the only differences: ``np.tanh``/``np.sin`` vs ``math`` and the summation order
of ``W_hat^T phi``, a few ulp).

Shapes: ``eta``, ``nu`` (6, n); ``z_dot``, ``tau_achieved`` (n,); the reference is a
:class:`~auv_dive_control.reference.Reference` of floats (one reference for the batch)
or of (n,) arrays. ``step`` returns the commanded pitch torques (n,) in N m (FRD, +
nose up) as a new array; ``internals()`` returns (len(internal_names), n), ordered as the
scalar law's ``internal_names``.

The basis (4.1) is built for the whole batch into a preallocated (68, n) buffer with
broadcast products (no ``np.kron``); the NN weights are a (68, n) array.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from auv_dive_control.backstepping import ADAPTIVE_INTERNALS, TRACKED_WEIGHTS
from auv_dive_control.basis import BASIS_NAMES, BASIS_SIZE
from auv_dive_control.depth_filter import complementary_step
from auv_dive_control.nominal import NOMINAL_INTERNALS
from auv_dive_control.params import ControllerParams
from auv_dive_control.pid import PID_INTERNALS
from auv_dive_control.reference import Reference

__all__ = ['BatchBasis', 'BatchAdaptiveBackstepping', 'BatchNominalBackstepping',
           'BatchPid', 'make_batch_controller', 'check_finite_batch']

_TRACKED_IDX = np.array([BASIS_NAMES.index(n) for n in TRACKED_WEIGHTS])


def check_finite_batch(eta: np.ndarray, nu: np.ndarray, z_dot: np.ndarray, ref: Reference,
                       dt: float) -> None:
    """Raise ValueError naming the first non-finite input and plant (before any update)."""
    total = (float(eta.sum()) + float(nu.sum()) + float(np.sum(z_dot))
             + float(np.sum(ref.z_d)) + float(np.sum(ref.z_d_dot))
             + float(np.sum(ref.z_d_ddot)) + dt)
    if math.isfinite(total) and dt > 0.0:
        return
    fields = {'eta': eta, 'nu': nu, 'z_dot': z_dot, 'z_d': ref.z_d,
              'z_d_dot': ref.z_d_dot, 'z_d_ddot': ref.z_d_ddot}
    for name, value in fields.items():
        bad = np.argwhere(~np.isfinite(np.atleast_1d(value)))
        if bad.size:
            msg = (f'controller input {name} is not finite (first at index '
                   f'{tuple(int(i) for i in bad[0])})')
            raise ValueError(msg)
    if not (math.isfinite(dt) and dt > 0.0):
        msg = f'controller dt must be > 0 s, got {dt}'
        raise ValueError(msg)


def _check_shapes(n: int, eta: np.ndarray, nu: np.ndarray, z_dot: np.ndarray) -> None:
    if np.shape(eta) != (6, n) or np.shape(nu) != (6, n) or np.shape(z_dot) != (n,):
        msg = (f'batch of {n}: eta and nu must be (6, {n}), z_dot ({n},); got '
               f'{np.shape(eta)}, {np.shape(nu)}, {np.shape(z_dot)}')
        raise ValueError(msg)


def _clip(x: np.ndarray, lim: float) -> np.ndarray:
    """Element-wise ``_clip`` of the scalar laws (NaN passes through)."""
    return np.minimum(np.maximum(x, -lim), lim)


def _column_sums(a: np.ndarray) -> np.ndarray:
    """
    Sum a (m, n) array over axis 0 in a fixed pairwise order, whatever n and the layout.

    numpy's own reduction picks its order from the shape (n = 1, 2 or 40 give different
    roundings), which would make a vehicle's result depend on its batch; this tree of
    element-wise adds does not.
    """
    while a.shape[0] > 1:
        h = a.shape[0] // 2
        s = a[:h] + a[h:2 * h]
        if a.shape[0] % 2:
            s[0] += a[2 * h]
        a = s
    return a[0]


class BatchBasis:
    """(4.1) for ``n`` plants into one reused (68, n) buffer (rows = ``BASIS_NAMES``)."""

    def __init__(self, n: int) -> None:
        self.n = int(n)
        self.phi = np.zeros((BASIS_SIZE, self.n))
        self._acc = self.phi[0:6]
        self._vel = self.phi[6:12]
        self._vv = self.phi[12:48].reshape(6, 6, self.n)
        self._g = self.phi[48:52]
        self._gg = self.phi[52:68].reshape(4, 4, self.n)
        self._vel_c, self._vel_r = self._vel[:, None, :], self._vel[None, :, :]
        self._g_c, self._g_r = self._g[:, None, :], self._g[None, :, :]

    def evaluate(self, roll: np.ndarray, pitch: np.ndarray, nu: np.ndarray,
                 nu_dot: np.ndarray) -> np.ndarray:
        """
        Fill and return phi, shape (68, n) (the internal buffer: copy to keep it).

        ``roll``, ``pitch`` (n,) rad; ``nu`` (6, n) m/s and rad/s; ``nu_dot`` (6, n)
        m/s^2 and rad/s^2.
        """
        self._acc[:] = nu_dot
        self._vel[:] = nu
        np.multiply(self._vel_c, self._vel_r, out=self._vv)
        g = self._g
        np.sin(roll, out=g[0])
        np.sin(pitch, out=g[1])
        np.cos(roll, out=g[2])
        np.cos(pitch, out=g[3])
        np.multiply(self._g_c, self._g_r, out=self._gg)
        return self.phi


class _BatchLaw:
    """Shared lifecycle of the batch laws: internals buffer, freeze, shape checks."""

    internal_names: tuple[str, ...] = ()

    def __init__(self, params: ControllerParams, n: int) -> None:
        if int(n) < 1:
            msg = f'a batch needs n >= 1 plants, got {n}'
            raise ValueError(msg)
        self.n = int(n)
        self.params = params
        self._frozen = False
        self._last = np.zeros((len(self.internal_names), self.n))
        self._idx = {k: i for i, k in enumerate(self.internal_names)}

    def freeze(self, frozen: bool) -> None:
        """Freeze (True) or resume (False) adaptation of every plant; filters keep running."""
        self._frozen = bool(frozen)

    @property
    def frozen(self) -> bool:
        """Whether adaptation is frozen."""
        return self._frozen

    def internals(self) -> np.ndarray:
        """Return a copy of the last step's internals, (len(internal_names), n)."""
        return self._last.copy()

    def internal(self, name: str) -> np.ndarray:
        """Return the last step's internal ``name`` (n,) (a view: copy to keep it)."""
        return self._last[self._idx[name]]

    def _prologue(self, eta: np.ndarray, nu: np.ndarray, z_dot: np.ndarray, ref: Reference,
                  dt: float) -> None:
        _check_shapes(self.n, eta, nu, z_dot)
        check_finite_batch(eta, nu, z_dot, ref, dt)


class _BatchKinematics(_BatchLaw):
    """Steps 1-2 of the backstepping laws (``BacksteppingKinematics``) for n plants."""

    def __init__(self, params: ControllerParams, n: int) -> None:
        super().__init__(params, n)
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
        shape = (self.n,)
        self._th_c, self._th_c_dot = np.zeros(shape), np.zeros(shape)
        self._q_c, self._q_c_dot = np.zeros(shape), np.zeros(shape)
        self._xi_z, self._xi_th, self._xi_q = np.zeros(shape), np.zeros(shape), np.zeros(shape)
        self._tau_prev = np.zeros(shape)
        self._nu_prev = np.zeros((6, self.n))
        self._nu_dot = np.zeros((6, self.n))
        self._tmp6 = np.zeros((6, self.n))
        self.reset()

    def reset(self) -> None:
        """Forget filter states and restart from the initial estimates."""
        self._init = False
        for a in (self._th_c, self._th_c_dot, self._q_c, self._q_c_dot, self._xi_z,
                  self._xi_th, self._xi_q, self._tau_prev, self._nu_prev, self._nu_dot,
                  self._last):
            a[...] = 0.0
        self._zdd_prev: Any = 0.0

    def _update_accel(self, nu: np.ndarray, dt: float) -> None:
        if self._init:
            np.subtract(nu, self._nu_prev, out=self._tmp6)
            self._tmp6 *= 1.0 / dt
            a = dt / (self._accel_tau + dt)
            self._tmp6 -= self._nu_dot
            self._tmp6 *= a
            self._nu_dot += self._tmp6
        self._nu_prev[:] = nu

    def _kinematics(self, theta: np.ndarray, q: np.ndarray, z_dot: np.ndarray, ref: Reference,
                    dt: float, l1: Any, l2: Any, dl1: Any, dl2: Any, e_z: np.ndarray,
                    s1: Any, sigma1: float, d_hat: Any = 0.0, dd: Any = 0.0,
                    g_d: float = 0.0) -> tuple[np.ndarray, ...]:
        """Vectorised ``BacksteppingKinematics._kinematics`` (same arguments and tuple)."""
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
            clipped = theta_d != theta_d0
            th_dot = (-zd_ddot + dl1 * e_z + (k1 + l1) * ez_dot + dl2 * s1
                      + l2 * s1_dot + dd) / u0
            th_ddot = (-zd3 + 2.0 * dl1 * ez_dot + (k1 + l1) * ez_ddot
                       + 2.0 * dl2 * s1_dot + l2 * s1_ddot + g_d * ez_dot) / u0
            th_dot = np.where(clipped, 0.0, th_dot)
            th_ddot = np.where(clipped, 0.0, th_ddot)
            e_th = theta - theta_d
            q_d0 = u0 * e_z - k2 * e_th + th_dot                          # (3.9)
            q_c_dot = u0 * ez_dot - k2 * (q - th_dot) + th_ddot
            q_d = _clip(q_d0, self._q_max)
            q_clipped = q_d != q_d0
            q_d0 = np.where(q_clipped, q_d, q_d0)
            q_c_dot = np.where(q_clipped, 0.0, q_c_dot)
            self._th_c[:] = theta_d
            self._th_c_dot[:] = th_dot
            self._q_c[:] = q_d0
            self._q_c_dot[:] = q_c_dot
            return theta_d0, e_th, e_th, q_d0, q - q_d0, q_c_dot, theta_d, th_dot, q_d0
        zeta = self._zeta
        if self._init:                       # semi-implicit Euler of the command filters
            w = self._wt
            self._th_c_dot += dt * (w * w * (theta_d - self._th_c) - 2.0 * zeta * w
                                    * self._th_c_dot)
            self._th_c += dt * self._th_c_dot
        else:
            self._th_c[:] = theta_d
            self._th_c_dot[:] = 0.0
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
            self._q_c[:] = q_d
            self._q_c_dot[:] = 0.0
        return (theta_d0, e_th, e_th - self._xi_th, q_d0, q - self._q_c, self._q_c_dot.copy(),
                self._th_c.copy(), self._th_c_dot.copy(), self._q_c.copy())

    def _compensate(self, dt: float, theta_d0: np.ndarray, q_d0: np.ndarray, dtau: Any,
                    rho0: float) -> None:
        if not self._comp:
            return
        u0 = self._u0
        xz, xt, xq = self._xi_z.copy(), self._xi_th.copy(), self._xi_q.copy()
        self._xi_z[:] = xz + dt * (-self._k1 * xz - u0 * (self._th_c - theta_d0) - u0 * xt)
        self._xi_th[:] = xt + dt * (-self._k2 * xt + (self._q_c - q_d0) + xq)
        self._xi_q[:] = xq + dt * (-self._k3 * xq + dtau) / rho0

    def _finish(self, zd_ddot: Any, tau_cmd: np.ndarray) -> None:
        self._zdd_prev = zd_ddot
        self._tau_prev[:] = tau_cmd
        self._init = True


class BatchAdaptiveBackstepping(_BatchKinematics):
    """
    ``AdaptiveBackstepping`` (``paper`` / ``robust``) for n plants sharing its params.

    Estimates: ``L_hat`` (5, n), ``rho_hat`` (n,), ``W_hat`` (68, n).
    """

    internal_names = ADAPTIVE_INTERNALS

    def __init__(self, params: ControllerParams, n: int) -> None:
        if params.law not in ('paper', 'robust'):
            msg = f'BatchAdaptiveBackstepping needs law paper or robust, got {params.law!r}'
            raise ValueError(msg)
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
        self._zf_on, self._zf_w = bool(v['z_filter.enabled']), v['z_filter.omega']
        self._d_g, self._d_a = v['bias.gamma'], v['bias.alpha']
        self._d0, self._d_max = v['bias.init'], v['bias.max']
        self._d_hat = np.zeros(int(n))
        self._z_f = np.zeros(int(n))
        self._zdot_prev = np.zeros(int(n))
        names = self.internal_names
        self._l_rows = [names.index(f'L{i}') for i in range(1, 6)]
        self._w_rows = [names.index(f'W[{w}]') for w in TRACKED_WEIGHTS]
        self.basis = BatchBasis(n)
        self._w = np.zeros((BASIS_SIZE, int(n)))
        self._wnew = np.zeros((BASIS_SIZE, int(n)))
        self._wtmp = np.zeros((BASIS_SIZE, int(n)))
        self._l = np.zeros((5, int(n)))
        self._rho = np.zeros(int(n))
        super().__init__(params, n)

    def reset(self) -> None:
        """Restart from the initial estimates L0, rho0, W0 and empty filters."""
        super().reset()
        self._l[:] = np.array(self._l0)[:, None]
        self._rho[:] = self._rho0
        self._w[:] = self._w0
        self._d_hat[:] = self._d0
        self._z_f[:] = 0.0
        self._zdot_prev[:] = 0.0

    @property
    def W_hat(self) -> np.ndarray:  # noqa: N802  (paper's symbol)
        """Copy of the NN weight estimates, shape (68, n)."""
        return self._w.copy()

    @property
    def L_hat(self) -> np.ndarray:  # noqa: N802  (paper's symbol)
        """Copy of the estimates L1..L5, shape (5, n)."""
        return self._l.copy()

    @property
    def rho_hat(self) -> np.ndarray:
        """Copy of the inverse-gain estimates, shape (n,), kg m^2."""
        return self._rho.copy()

    def _weights(self, phi: np.ndarray, v_q: np.ndarray, dt: float, sg: float,
                 adapting: np.ndarray) -> None:
        """W' = Gamma1 [v_q phi + sg Gamma2 (W - W0)] (3.17), projected, where adapting."""
        c = dt * self._g1
        w = self._wnew
        w[:] = self._w
        if self._w0 != 0.0:
            w -= self._w0
        w *= 1.0 + sg * c * self._g2
        np.multiply(phi, c * v_q, out=self._wtmp)
        w += self._wtmp
        if self._proj:
            np.multiply(w, w, out=self._wtmp)
            norm = np.sqrt(_column_sums(self._wtmp))
            w *= np.where(norm > self._w_max, self._w_max / np.maximum(norm, self._w_max), 1.0)
        if self._w0 != 0.0:
            w += self._w0
        np.copyto(self._w, w, where=adapting[None, :])

    def step(self, eta: np.ndarray, nu: np.ndarray, z_dot: np.ndarray, ref: Reference,
             dt: float, tau_achieved: np.ndarray | None = None) -> np.ndarray:
        """Pitch torques (n,) N m for the n states; advance every estimate by dt."""
        self._prologue(eta, nu, z_dot, ref, dt)
        z, roll, theta, q = eta[2], eta[3], eta[4], nu[4]
        self._update_accel(nu, dt)
        l1, l2, l3, l4, l5 = (self._l[i].copy() for i in range(5))
        g1, g2, g3, g4, g5 = self._gam
        a1, a2, a3, a4, a5 = self._alp
        l10, l20, l30, l40, l50 = self._l0
        sg = self._sgn
        sig1 = self._sig1
        e_z_meas = z - ref.z_d
        if self._zf_on:                  # complementary depth filter (trapezoidal z')
            if self._init:
                self._z_f[:] = complementary_step(self._z_f, self._zdot_prev, z, z_dot,
                                                  self._zf_w, dt)
            else:
                self._z_f[:] = z
            z = self._z_f.copy()
        self._zdot_prev[:] = z_dot
        e_z = z - ref.z_d
        s1 = np.tanh(e_z / sig1)
        v_z = e_z - self._xi_z
        dl1 = g1 * (v_z * e_z + sg * a1 * (l1 - l10))                      # (3.3)
        dl2 = g2 * (v_z * s1 + sg * a2 * (l2 - l20))
        d_hat = self._d_hat.copy()
        dd = self._d_g * (v_z - self._d_a * (d_hat - self._d0))           # heave bias
        (theta_d0, e_th, v_th, q_d0, e_q, q_c_dot, th_c, th_c_dot,
         q_c) = self._kinematics(theta, q, z_dot, ref, dt, l1, l2, dl1, dl2, e_z, s1, sig1,
                                 d_hat, dd, self._d_g)
        v_q = e_q - self._xi_q
        phi = self.basis.evaluate(roll, theta, nu, self._nu_dot)
        np.multiply(self._w, phi, out=self._wtmp)
        w_phi = _column_sums(self._wtmp)
        t3 = np.tanh(e_q / self._sig3)
        tau = -self._k3 * e_q - v_th - w_phi - 0.5 * l3 * e_q - l5 * t3    # (3.15)
        if self._use_rho:
            tau += self._rho * q_c_dot
            t2: Any = 0.0
        else:
            t2 = np.tanh(e_q * q_c_dot / self._sig2)
            tau -= l4 * q_c_dot * t2
        tau_max = self._tau_max
        saturated = np.abs(tau) > tau_max
        tau_cmd = _clip(tau, tau_max)
        if self._frozen:
            adapting = np.zeros(self.n, dtype=bool)
        elif self._sat_mode == 'freeze':
            adapting = ~saturated
        else:
            adapting = np.ones(self.n, dtype=bool)
        if adapting.any():
            n1 = l1 + dt * dl1
            n2 = l2 + dt * dl2
            n3 = l3 + dt * g3 * (0.5 * v_q * e_q + sg * a3 * (l3 - l30))
            if self._use_rho:
                n4 = l4
            else:
                n4 = l4 + dt * g4 * (v_q * q_c_dot * t2 + sg * a4 * (l4 - l40))
            n5 = l5 + dt * g5 * (v_q * t3 + sg * a5 * (l5 - l50))
            if self._d_g > 0.0:                                           # anti-windup
                upd = adapting if self._comp else adapting & (
                    (np.abs(theta_d0) <= self._theta_max) | (dd * theta_d0 < 0.0))
                np.copyto(self._d_hat, _clip(d_hat + dt * dd, self._d_max), where=upd)
            if self._use_rho:
                rho = self._rho - dt * self._rho_g * (v_q * q_c_dot + self._rho_a
                                                      * (self._rho - self._rho0))
                rho = np.minimum(np.maximum(rho, self._rho_lo), self._rho_hi)
                np.copyto(self._rho, rho, where=adapting)
            self._weights(phi, v_q, dt, sg, adapting)
            new = np.stack([n1, n2, n3, n4, n5])
            if self._proj:
                new = np.minimum(np.maximum(new, 0.0), self._l_max)
            np.copyto(self._l, new, where=adapting[None, :])
        if self._sat_mode == 'compensate':
            if tau_achieved is not None and self._init:
                dtau: Any = np.asarray(tau_achieved, dtype=float) - self._tau_prev
            else:
                dtau = tau_cmd - tau
        else:
            dtau = 0.0
        last, ix = self._last, self._idx
        last[ix['xi_z']], last[ix['xi_theta']], last[ix['xi_q']] = (
            self._xi_z, self._xi_th, self._xi_q)
        self._compensate(dt, theta_d0, q_d0, dtau, self._rho0)
        np.multiply(self._w, self._w, out=self._wtmp)
        for name, value in (('e_z', e_z_meas), ('e_theta', e_th), ('e_q', e_q),
                            ('theta_d', th_c), ('q_d', q_c), ('theta_d_dot', th_c_dot),
                            ('q_d_dot', q_c_dot), ('rho_hat', self._rho),
                            ('W_norm', np.sqrt(_column_sums(self._wtmp))), ('W_phi', w_phi),
                            ('tau_raw', tau), ('tau_cmd', tau_cmd), ('saturated', saturated),
                            ('adapting', adapting), ('e_z_f', e_z), ('d_hat', self._d_hat)):
            last[ix[name]] = value
        last[self._l_rows] = self._l
        last[self._w_rows] = self._w[_TRACKED_IDX]
        self._finish(ref.z_d_ddot, tau_cmd)
        return tau_cmd


class BatchNominalBackstepping(_BatchKinematics):
    """``NominalBackstepping`` (law ``backstepping``) for n plants sharing its params."""

    internal_names = NOMINAL_INTERNALS

    def __init__(self, params: ControllerParams, n: int) -> None:
        if params.law != 'backstepping':
            msg = f'BatchNominalBackstepping needs law backstepping, got {params.law!r}'
            raise ValueError(msg)
        v = params.values
        self._rho_n = v['model.rho']
        self._mqq, self._muq = v['model.m_qq'], v['model.m_uq']
        self._muw, self._mww, self._zgw = v['model.m_uw'], v['model.m_ww'], v['model.zg_w']
        super().__init__(params, n)

    def nominal_moment(self, theta: np.ndarray, nu: np.ndarray) -> np.ndarray:
        """Assumed pitch moment M (N m) at the n states, (n,)."""
        u, w, q = nu[0], nu[2], nu[4]
        return (self._mqq * q * np.abs(q) + self._muq * u * q + self._muw * u * w
                + self._mww * w * np.abs(w) - self._zgw * np.sin(theta))

    def step(self, eta: np.ndarray, nu: np.ndarray, z_dot: np.ndarray, ref: Reference,
             dt: float, tau_achieved: np.ndarray | None = None) -> np.ndarray:
        """Pitch torques (n,) N m (``tau_achieved`` is unused, as in the scalar law)."""
        self._prologue(eta, nu, z_dot, ref, dt)
        z, theta, q = eta[2], eta[4], nu[4]
        self._update_accel(nu, dt)
        e_z = z - ref.z_d
        (theta_d0, e_th, v_th, q_d0, e_q, q_c_dot, th_c, th_c_dot,
         q_c) = self._kinematics(theta, q, z_dot, ref, dt, 0.0, 0.0, 0.0, 0.0, e_z, 0.0, 1.0)
        m_nom = self.nominal_moment(theta, nu)
        tau = -m_nom + self._rho_n * q_c_dot - self._k3 * e_q - v_th
        saturated = np.abs(tau) > self._tau_max
        tau_cmd = _clip(tau, self._tau_max)
        last = self._last
        last[11], last[12], last[13] = self._xi_z, self._xi_th, self._xi_q
        self._compensate(dt, theta_d0, q_d0, 0.0, self._rho_n)
        (last[0], last[1], last[2], last[3], last[4], last[5], last[6], last[7], last[8],
         last[9], last[10]) = (e_z, e_th, e_q, th_c, q_c, th_c_dot, q_c_dot, m_nom, tau,
                               tau_cmd, saturated)
        self._finish(ref.z_d_ddot, tau_cmd)
        return tau_cmd


class BatchPid(_BatchLaw):
    """``PidAutopilot`` (law ``pid``) for n plants sharing its params."""

    internal_names = PID_INTERNALS

    def __init__(self, params: ControllerParams, n: int) -> None:
        if params.law != 'pid':
            msg = f'BatchPid needs law pid, got {params.law!r}'
            raise ValueError(msg)
        super().__init__(params, n)
        self._v = dict(params.values)
        self._iz = np.zeros(self.n)
        self._ith = np.zeros(self.n)
        pv = params.values
        self._zf_on, self._zf_w = bool(pv['z_filter.enabled']), pv['z_filter.omega']
        self._z_f = np.zeros(self.n)
        self._zdot_prev = np.zeros(self.n)
        self.reset()

    def reset(self) -> None:
        """Zero the integrators and the depth filter."""
        self._iz[:] = 0.0
        self._ith[:] = 0.0
        self._z_f[:] = 0.0
        self._zdot_prev[:] = 0.0
        self._zf_init = False
        self._last[...] = 0.0

    def step(self, eta: np.ndarray, nu: np.ndarray, z_dot: np.ndarray, ref: Reference,
             dt: float, tau_achieved: np.ndarray | None = None) -> np.ndarray:
        """Pitch torques (n,) N m; integrators by explicit Euler (``tau_achieved`` unused)."""
        self._prologue(eta, nu, z_dot, ref, dt)
        v = self._v
        z, theta, q = eta[2], eta[4], nu[4]
        if self._zf_on:                  # complementary depth filter (as PidAutopilot)
            if self._zf_init:
                self._z_f[:] = complementary_step(self._z_f, self._zdot_prev, z, z_dot,
                                                  self._zf_w, dt)
            else:
                self._z_f[:] = z
                self._zf_init = True
            z = self._z_f.copy()
        self._zdot_prev[:] = z_dot
        e_z = z - ref.z_d
        ez_dot = z_dot - ref.z_d_dot
        ff = -ref.z_d_dot / v['u0'] if v['feedforward'] else 0.0
        ki_z = v['ki_z']
        theta_raw = ff + v['kp_z'] * e_z + ki_z * self._iz + v['kd_z'] * ez_dot
        theta_d = _clip(theta_raw, v['theta_max'])
        th_sat = theta_d != theta_raw
        e_th = theta - theta_d
        tau_raw = -(v['kp_theta'] * e_th + v['ki_theta'] * self._ith + v['kd_theta'] * q)
        tau = _clip(tau_raw, v['tau_max'])
        sat = tau != tau_raw
        if not self._frozen:
            # conditional integration: hold when saturated and the error pushes outward
            if ki_z > 0.0:
                hold = th_sat & (e_z * theta_raw > 0.0)
                new = _clip(self._iz + dt * e_z, v['int_z_max'] / ki_z)
                np.copyto(self._iz, new, where=~hold)
            ki_t = v['ki_theta']
            if ki_t > 0.0:
                hold = sat & (-e_th * tau_raw > 0.0)
                new = _clip(self._ith + dt * e_th, v['int_theta_max'] / ki_t)
                np.copyto(self._ith, new, where=~hold)
        last = self._last
        (last[0], last[1], last[2], last[3], last[4], last[5], last[6], last[7], last[8],
         last[9], last[10]) = (e_z, e_th, q, theta_d, 0.0, self._iz, self._ith, tau_raw, tau,
                               sat, th_sat)
        return tau


def make_batch_controller(params: ControllerParams, n: int) -> Any:
    """Build the batch law for ``params.law`` over ``n`` plants."""
    if params.law in ('paper', 'robust'):
        return BatchAdaptiveBackstepping(params, n)
    if params.law == 'backstepping':
        return BatchNominalBackstepping(params, n)
    if params.law == 'pid':
        return BatchPid(params, n)
    msg = f'no batch law for {params.law!r}'
    raise ValueError(msg)

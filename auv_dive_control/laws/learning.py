"""
The planar regressor of ``robust`` and its composite learning (a network that learns).

Regressor (``basis: planar``): the entries of (4.1) that can be nonzero in planar diving,
without ``eta''`` (collinear with ``rho q'`` in the learning regression, and an algebraic
loop) and without the duplicate halves of the Kronecker products, plus (``basis.extra``)
Prestero's quadratic drag terms ``q|q|`` and ``w|w|``, which are not in the span of (4.1).
Each entry is divided by a nominal scale (:data:`PLANAR`), so the weights ``W_s`` the law
adapts are of order one; the physical weights are ``W = W_s / scale``.

Composite learning (Pan and Yu, IEEE TAC 2018; ``shared/spec/control-law.md``), every
``T_l`` (``learning.period``): from ``rho q' = b^-1 f_q + tau`` over ``(t_l - T_l, t_l]``,
``dq = (q - q_prev)/T_l``, ``phi_bar = (phi_s + phi_s,prev)/2``, ``tau_bar = (tau_a +
tau_a,prev)/2`` (``tau_a`` the achieved torque), each low-passed by ``H = 1/(lambda s + 1)``
(``a = 1 - exp(-T_l/lambda)``) into ``dq_f, phi_f, tau_f``; the regression
``tau_f = rho dq_f - W_s^T phi_f + eps`` has ``psi = [dq_f / s_rho ; -phi_f]`` and
``theta = [s_rho rho ; W_s]``. Memory with forgetting ``beta = exp(-T_l / T_mem)``:
``Q <- beta Q + (1 - beta) psi psi^T``, ``r <- beta r + (1 - beta) tau_f psi``; the
normalised gradient step with ridge ``eps`` toward the prior ``theta0 = [s_rho rho0 ; W0]``
``theta <- theta - kappa ((Q theta - r) + eps (theta - theta0))``,
``kappa = T_l g / (1 + T_l g (tr Q + eps (k + 1)))``, contracts at every ``T_l``
(``kappa lambda_max(Q + eps I) < 1``). The prediction error ``e_p = psi^T theta - tau_f``
and ``tau_f`` feed mean squares (time constant ``learning.confidence_window``) whose ratio
``sqrt(E_p / E_tau)`` is the network's confidence measure.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Generic, NamedTuple

import numpy as np

from auv_dive_core.backend import ArrayNamespace, V

__all__ = ['PLANAR', 'EXTRA', 'RHO_SCALE', 'regressor_names', 'regressor', 'regressor_at',
           'LearnConfig',
           'LearnConstants', 'LearnState', 'learn_initial', 'composite_step']

#: (name, nominal scale) of the planar regressor entries, in order
PLANAR: tuple[tuple[str, float], ...] = (
    ('u', 1.5), ('w', 0.1), ('q', 0.1), ('u*u', 2.25), ('u*w', 0.15), ('u*q', 0.15),
    ('w*w', 0.01), ('w*q', 0.01), ('q*q', 0.01), ('stheta', 0.3), ('cphi', 1.0),
    ('ctheta', 1.0), ('stheta*stheta', 0.1), ('stheta*cphi', 0.3),
    ('stheta*ctheta', 0.3), ('cphi*cphi', 1.0), ('cphi*ctheta', 1.0),
    ('ctheta*ctheta', 1.0))
#: the two quadratic drag entries of ``basis.extra``
EXTRA: tuple[tuple[str, float], ...] = (('q|q|', 0.01), ('w|w|', 0.01))
#: rad/s^2, the nominal pitch acceleration scaling the rho column of the regression
RHO_SCALE = 0.05


def regressor_names(extra: bool) -> tuple[str, ...]:
    """Names of the planar regressor entries (``basis.extra``: with q|q|, w|w|)."""
    return tuple(n for n, _ in PLANAR + (EXTRA if extra else ()))


def regressor(xp: ArrayNamespace[V], roll: V, theta: V, u: V, w: V, q: V,
              extra: bool) -> list[V]:
    """Unscaled planar regressor entries at ``(roll, theta, u, w, q)`` (order of the names)."""
    cp = xp.cos(roll)
    return _entries(xp, u, w, u * u, u * w, w * w, cp, cp * cp,
                    w * xp.abs(w) if extra else None, theta, q)


#: positions of the entries that depend on neither theta nor q (what regressor_at reuses)
_U, _W, _UU, _UW, _WW, _CP, _CPCP, _WAW = (
    regressor_names(True).index(n)
    for n in ('u', 'w', 'u*u', 'u*w', 'w*w', 'cphi', 'cphi*cphi', 'w|w|'))


def regressor_at(xp: ArrayNamespace[V], raw: list[V], theta: V, q: V, extra: bool
                 ) -> list[V]:
    """
    Return the regressor at another pitch ``theta`` (rad) and pitch rate ``q`` (rad/s).

    ``raw`` is :func:`regressor` at the same roll and speeds ``u, w``: the entries that
    depend on neither ``theta`` nor ``q`` are taken from it (the same values, computed once).
    """
    return _entries(xp, raw[_U], raw[_W], raw[_UU], raw[_UW], raw[_WW], raw[_CP], raw[_CPCP],
                    raw[_WAW] if extra else None, theta, q)


def _entries(xp: ArrayNamespace[V], u: V, w: V, uu: V, uw: V, ww: V, cp: V, cpcp: V,
             waw: V | None, theta: V, q: V) -> list[V]:
    """
    Return the regressor (order of the names) from its speed and roll terms, theta, q.

    ``waw`` = w|w| with ``basis.extra`` (then q|q| is added too), None without.
    """
    st, ct = xp.sin(theta), xp.cos(theta)
    out = [u, w, q, uu, uw, u * q, ww, w * q, q * q, st, cp, ct, st * st, st * cp, st * ct,
           cpcp, cp * ct, ct * ct]
    if waw is not None:
        out.append(q * xp.abs(q))
        out.append(waw)
    return out


@dataclass(frozen=True, slots=True)
class LearnConfig:
    """Settings of the composite update (names as the ``learning.*`` parameters)."""

    gamma: float            # normalised gain, 1/s
    ridge: float            # Tikhonov term toward the prior, in units of the scaled Q
    learn_rho: bool         # the composite term also updates rho_hat
    lam: float              # regression filter time constant, s
    memory: float           # forgetting time constant, s
    window: float           # confidence mean-square time constant, s
    rho0: float             # prior of rho, kg m^2
    w0: float               # prior of every scaled weight


class LearnConstants(NamedTuple):
    """Per-period constants of the learning (``T_l`` = a whole number of periods)."""

    every: int              # control steps per learning instant
    tl: float               # T_l, s
    a: float                # 1 - exp(-T_l/lambda)
    beta: float             # exp(-T_l/T_mem)
    beta_c: float           # exp(-T_l/window)


class LearnState(NamedTuple, Generic[V]):
    """
    Regression filters and memory (one set per vehicle).

    ``q_l, tau_l``: pitch rate (rad/s) and achieved torque (N m) at the last instant;
    ``dq_f, tau_f``: filtered pitch acceleration and torque; ``phi_prev, phi_f``: last and
    filtered scaled regressor (k,); ``memory`` (k+2, k+2): the memory of ``[tau_f; psi]``
    (one product updates both parts), with ``Q`` (k+1, k+1) and ``r`` (k+1,) its views
    :attr:`Q` and :attr:`r` (the corner entry, the memory of ``tau_f^2``, is not used);
    ``tr_q``: the trace of ``Q``; ``ep2, tf2``: mean squares of the prediction error and of
    ``tau_f``; ``e_pred``: the last prediction error (N m).
    """

    q_l: V
    tau_l: V
    dq_f: V
    tau_f: V
    phi_prev: np.ndarray
    phi_f: np.ndarray
    memory: np.ndarray
    tr_q: V
    ep2: V
    tf2: V
    e_pred: V

    @property
    def Q(self) -> np.ndarray:  # noqa: N802  (the paper's name)
        """The memory ``Q`` of ``psi psi^T``, (k+1, k+1) / (k+1, k+1, n) (a view)."""
        return self.memory[1:, 1:]

    @property
    def r(self) -> np.ndarray:
        """The memory ``r`` of ``tau_f psi``, (k+1,) / (k+1, n) (a view)."""
        return self.memory[1:, 0]


def learn_initial(k: int, xp: ArrayNamespace[V]) -> LearnState[V]:
    """Empty memory for a k-entry regressor."""
    z = xp.full(0.0)
    return LearnState(z, z, z, z, xp.full_vector(0.0, k), xp.full_vector(0.0, k),
                      xp.full_vector(0.0, (k + 2) * (k + 2)).reshape(
                          (k + 2, k + 2) + (() if xp.n is None else (xp.n,))),
                      z, z, z, z)


def composite_step(cfg: LearnConfig, c: LearnConstants, ls: LearnState[V], q: V, tau_a: V,
                   phi_s: np.ndarray, theta: np.ndarray, update: bool,
                   xp: ArrayNamespace[V]) -> tuple[LearnState[V], np.ndarray]:
    """
    One learning instant: filters and memory, then (``update``) the composite step.

    ``q`` rad/s and ``tau_a`` N m at this instant, ``phi_s`` the scaled regressor (k,),
    ``theta = [s_rho rho ; W_s]`` (k+1,). Returns the new state and ``theta`` (unchanged
    when not ``update``: frozen, the filters and the memory keep running).
    """
    a, tl = c.a, c.tl
    dq_f = ls.dq_f + a * ((q - ls.q_l) * (1.0 / tl) - ls.dq_f)
    tau_f = ls.tau_f + a * (0.5 * (tau_a + ls.tau_l) - ls.tau_f)
    # fresh arrays updated in place (the sums are the same, a + b = b + a exactly)
    phi_f = phi_s + ls.phi_prev
    phi_f *= 0.5 * a
    phi_f += ls.phi_f * (1.0 - a)
    # [tau_f; psi], psi = [dq_f / s_rho ; -phi_f]: one outer product updates Q and r
    # (entries psi_i (psi_j g) and psi_i (tau_f g), the values of separate updates)
    z = xp.prepend((tau_f, dq_f * (1.0 / RHO_SCALE)), -phi_f)
    psi = z[1:]
    beta = c.beta
    g = 1.0 - beta
    mem = xp.outer(z, z * g)
    mem += ls.memory * beta
    q_mat, r = mem[1:, 1:], mem[1:, 0]
    tr_q = beta * ls.tr_q + g * xp.dot(psi, psi)
    e_pred = xp.dot(psi, theta) - tau_f
    bc = c.beta_c
    ep2 = bc * ls.ep2 + (1.0 - bc) * e_pred * e_pred
    tf2 = bc * ls.tf2 + (1.0 - bc) * tau_f * tau_f
    if update:
        k1 = theta.shape[0]
        gain = cfg.gamma * tl
        kappa = gain / (1.0 + gain * (tr_q + cfg.ridge * k1))
        grad = xp.matvec(q_mat, theta) - r                 # a fresh array
        if cfg.ridge > 0.0:
            prior = theta - cfg.w0
            prior[0] = theta[0] - RHO_SCALE * cfg.rho0
            prior *= cfg.ridge
            grad += prior
        if not cfg.learn_rho:
            grad[0] = 0.0
        grad *= kappa
        theta = theta - grad
    # tuple.__new__: the NamedTuple without its Python-level __new__ (every learning instant)
    new: LearnState[V] = tuple.__new__(
        LearnState, (q, tau_a, dq_f, tau_f, phi_s, phi_f, mem, tr_q, ep2, tf2, e_pred))
    return new, theta

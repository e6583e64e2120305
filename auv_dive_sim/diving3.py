"""
The paper's 3-state diving model (2.2) as a pure derivative function.

``z' = -u0 theta + dfz``, ``theta' = q``, ``q' = f_q + b tau`` with ``dfz = c z`` (the
paper's unbounded exogenous term, ``c = 0.01`` 1/s) and a representative ``f_q``, ``b``
built from the REMUS 100 (Prestero) coefficients for constant surge ``u0`` and
negligible heave ``w`` (the paper's assumptions):

``b = 1 / (Iyy - Mq_dot)``  (pitch inertia with added mass, 1/(kg m^2)),
``f_q = b [Mqq q|q| + Muq u0 q - zg W sin(theta)]``  (rad/s^2): quadratic and linear
pitch damping and the metacentric restoring moment (CB at the origin, ``xg = 0``).

State ``x = [z, theta, q]`` (m, rad, rad/s; NED depth positive down, FRD pitch nose
up); input ``tau`` (N m, + nose up). The integrator lives outside (e.g.
``auv_dive_sim.integrators.rk4_step``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ['Diving3Params', 'derivatives', 'pitch_terms']


@dataclass(frozen=True)
class Diving3Params:
    """
    Coefficients of the 3-state model.

    Attributes
    ----------
    u0
        forward speed, m/s.
    b
        control gain, 1/(kg m^2).
    m_qq
        quadratic pitch damping Mqq, kg m^2.
    m_uq
        linear pitch damping Muq, kg m (multiplied by u0 q).
    zg_w
        restoring moment coefficient zg W, N m.
    dfz_gain
        c in ``dfz = c z``, 1/s.

    """

    u0: float
    b: float
    m_qq: float
    m_uq: float
    zg_w: float
    dfz_gain: float = 0.01

    def __post_init__(self) -> None:
        for name in ('u0', 'b', 'm_qq', 'm_uq', 'zg_w', 'dfz_gain'):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                msg = f'{name} must be a finite number, got {v!r}'
                raise ValueError(msg)
        if self.b <= 0.0 or self.u0 <= 0.0:
            msg = f'b and u0 must be > 0, got b={self.b}, u0={self.u0}'
            raise ValueError(msg)

    @classmethod
    def from_vehicle(cls, vehicle: Any, u0: float = 1.54,
                     dfz_gain: float = 0.01) -> Diving3Params:
        """Build from a :class:`auv_dive_sim.remus100.Remus100Params`."""
        return cls(u0=float(u0), b=1.0 / (vehicle.Iyy - vehicle.Mq_dot),
                   m_qq=vehicle.Mqq, m_uq=vehicle.Muq, zg_w=vehicle.zg * vehicle.W,
                   dfz_gain=float(dfz_gain))


def pitch_terms(x: np.ndarray, p: Diving3Params) -> tuple[float, float, float]:
    """Return ``(f_q, b, b^-1 f_q)`` at state ``x`` (rad/s^2, 1/(kg m^2), N m)."""
    theta, q = float(x[1]), float(x[2])
    m = p.m_qq * q * abs(q) + p.m_uq * p.u0 * q - p.zg_w * math.sin(theta)
    return p.b * m, p.b, m


def derivatives(t: float, x: np.ndarray, u: float | np.ndarray,
                p: Diving3Params) -> np.ndarray:
    """
    Return ``x' = [z', theta', q']`` (new array) for ``x = [z, theta, q]``, ``u = tau``.

    Works on shape (3,) or batches (3, n) with ``u`` scalar or (n,).
    """
    x = np.asarray(x, dtype=float)
    z, theta, q = x[0], x[1], x[2]
    tau = np.asarray(u, dtype=float).reshape(np.shape(z)) if np.ndim(u) else float(u)
    m = p.m_qq * q * np.abs(q) + p.m_uq * p.u0 * q - p.zg_w * np.sin(theta)
    return np.array([-p.u0 * theta + p.dfz_gain * z, q, p.b * (m + tau)])

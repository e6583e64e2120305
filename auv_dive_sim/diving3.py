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

:data:`DIVING3` is the same model behind the plant's vehicle-model seam
(:class:`auv_dive_sim.vehicle_model.VehicleModel`): state ``[z, theta, q, x]`` (the
paper's three states plus the along-track distance ``x' = u0 cos(theta)``, an output for
plots that feeds nothing back), inputs ``[pitch_torque, heave_gain]`` (the plant's ideal
torque and its ``dfz`` gain c), so the plant, the closed loop and the campaigns run it
exactly as they run the REMUS 100.
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from auv_dive_core.backend import SCALAR, Backend
from auv_dive_core.errors import ConfigError
from auv_dive_sim import remus100
from auv_dive_sim.vehicle_model import ActuatorCoefficients, PitchTerms, Rhs, SensorOutputs

__all__ = ['DIVING3', 'Diving3Batch', 'Diving3Model', 'Diving3Params', 'derivatives',
           'pitch_terms']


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


_FIELDS = ('u0', 'b', 'm_qq', 'm_uq', 'zg_w', 'dfz_gain')


class Diving3Batch:
    """Per-vehicle (n,) coefficient arrays of n :class:`Diving3Params`."""

    def __init__(self, params: Sequence[Diving3Params]) -> None:
        if not params:
            msg = 'Diving3Batch needs at least one vehicle'
            raise ConfigError(msg)
        self.params = tuple(params)
        self.n = len(self.params)
        for name in _FIELDS:
            setattr(self, name, np.array([getattr(q, name) for q in self.params]))


def _rhs(x: Sequence[Any], u: Sequence[Any], p: Any, sin: Any = math.sin,
         cos: Any = math.cos) -> list[Any]:
    """``[z', theta', q', x']`` for ``x = [z, theta, q, x]``, ``u = [tau, c]`` (2.2)."""
    z, theta, q = x[0], x[1], x[2]
    tau, c_z = u[0], u[1]
    m = p.m_qq * q * abs(q) + p.m_uq * p.u0 * q - p.zg_w * sin(theta)
    return [-p.u0 * theta + c_z * z, q, p.b * (m + tau), p.u0 * cos(theta)]


def _rhs_numpy(x: Sequence[Any], u: Sequence[Any], p: Any) -> list[Any]:
    return _rhs(x, u, p, np.sin, np.cos)


class Diving3Model:
    """The 3-state model behind the vehicle-model seam (see the module docstring)."""

    name = 'diving3'
    state_names = ('z', 'theta', 'q', 'x')
    input_names = ('pitch_torque', 'heave_gain')
    coefficient_names = ('b', 'm_qq', 'm_uq', 'zg_w')
    #: the paper's kinematics (no heave velocity): nu = [u0, 0, 0, 0, q, 0] is the state
    #: the paper's laws were written for, passed on as it is
    nu_lacks_exogenous_heave = False

    def derivative(self, t: float, x: Sequence[Any], u: Sequence[Any], params: Any,
                   xp: Backend = SCALAR) -> list[Any]:
        """Return ``[z', theta', q', x']`` as a new list."""
        return _rhs(x, u, params, xp.sin, xp.cos)

    def rhs(self, params: Any, xp: Backend) -> tuple[Rhs, Any]:
        """Return ``(f, params)`` with ``f(x, u, params)`` = :meth:`derivative`."""
        return (_rhs if xp is SCALAR else _rhs_numpy), params

    def surge_through_water(self, x: Sequence[Any], current: Sequence[Any] | None,
                            xp: Backend = SCALAR) -> Any:
        """Not used (no fins or propeller inputs); the model's surge speed is ``u0``."""
        msg = 'the 3-state model has no surge state (constant u0)'
        raise NotImplementedError(msg)

    def achieved_pitch_torque(self, x: Sequence[Any], u: Sequence[Any], params: Any,
                              xp: Backend = SCALAR) -> Any:
        """Return the torque input itself (N m)."""
        return u[0]

    def pitch_terms(self, x: Sequence[Any], u: Sequence[Any], params: Any,
                    xp: Backend = SCALAR) -> PitchTerms:
        """``f_q = b m(theta, q)``, ``b``, ``b^-1 f_q = m`` and the torque input."""
        theta, q = x[1], x[2]
        p = params
        m = p.m_qq * q * abs(q) + p.m_uq * p.u0 * q - p.zg_w * xp.sin(theta)
        return PitchTerms(p.b * m, p.b, m, u[0])

    def split_pitch(self, q_dot: Any, x: Sequence[Any], u: Sequence[Any], params: Any,
                    xp: Backend = SCALAR) -> PitchTerms:
        """:meth:`pitch_terms` (cheap here; ``q_dot`` is not needed)."""
        return self.pitch_terms(x, u, params, xp)

    def outputs(self, x: Sequence[Any], xd: Sequence[Any], params: Any,
                xp: Backend = SCALAR) -> SensorOutputs:
        """``eta = [x, 0, z, 0, theta, 0]``, ``nu = [u0, 0, 0, 0, q, 0]``, z' = xd[0]."""
        zero = xp.full(0.0)
        return SensorOutputs([x[3], zero, x[0], zero, x[1], zero],
                             [params.u0 + zero, zero, zero, zero, x[2], zero], xd[0],
                             [zero, zero, zero, zero, xd[2], zero])

    def state_from(self, eta: Sequence[float], nu: Sequence[float]) -> list[float]:
        """``[z, theta, q, x]`` from the 6-DOF pose and velocity."""
        return [float(eta[2]), float(eta[4]), float(nu[4]), float(eta[0])]

    def actuator_coefficients(self, params: Any) -> ActuatorCoefficients:
        """No fins or propeller: all zero (never read)."""
        return ActuatorCoefficients(0.0, 0.0, 0.0, 0.0)

    def load_params(self, path: str | Path | None = None, u0: float = 1.54,
                    dfz_gain: float = 0.01) -> Diving3Params:
        """Reduce a REMUS 100 vehicle file (default the shipped one) at surge ``u0``."""
        return Diving3Params.from_vehicle(remus100.load_params(path), u0, dfz_gain)

    def perturb(self, params: Diving3Params, scales: Mapping[str, float]) -> Diving3Params:
        """Scale the named coefficients (fields of :class:`Diving3Params`), validated."""
        unknown = sorted(set(scales) - set(_FIELDS))
        if unknown:
            msg = f'unknown 3-state model coefficients {unknown}'
            raise ConfigError(msg)
        return dataclasses.replace(params, **{k: getattr(params, k) * float(v)
                                              for k, v in scales.items()})

    def stack(self, params: Sequence[Diving3Params]) -> Diving3Batch:
        """Per-vehicle arrays for a batch."""
        return Diving3Batch(params)


#: the 3-state model instance
DIVING3 = Diving3Model()

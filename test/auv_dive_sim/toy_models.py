"""Toy vehicle models for the seam tests (test-only; they know nothing of REMUS)."""
from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from auv_dive_core.backend import SCALAR, Backend
from auv_dive_sim.vehicle_model import ActuatorCoefficients, PitchTerms, Rhs, SensorOutputs


@dataclasses.dataclass(frozen=True)
class ToyParams:
    """A pitch double integrator: inertia ``inertia`` (kg m^2), surge ``u0`` (m/s)."""

    inertia: float = 8.0
    u0: float = 1.5
    growth: float = 0.0          # q' += growth q (1/s): > 0 makes it unstable


class ToyBatch:
    """Per-vehicle arrays of ToyParams."""

    def __init__(self, params: Sequence[ToyParams]) -> None:
        for f in dataclasses.fields(ToyParams):
            setattr(self, f.name, np.array([getattr(p, f.name) for p in params]))


def _rhs(x: Sequence[Any], u: Sequence[Any], p: Any) -> list[Any]:
    """z' = -u0 theta + c z, theta' = q, q' = tau / I + growth q."""
    z, theta, q = x
    tau, c = u
    return [-p.u0 * theta + c * z, q, tau / p.inertia + p.growth * q]


class ToyModel:
    """A third vehicle model: 3 states, the plant's ideal torque and heave gain as inputs."""

    name = 'toy'
    state_names = ('z', 'theta', 'q')
    input_names = ('pitch_torque', 'heave_gain')
    coefficient_names = ('inertia',)
    nu_lacks_exogenous_heave = False

    def derivative(self, t: float, x: Sequence[Any], u: Sequence[Any], params: Any,
                   xp: Backend = SCALAR) -> list[Any]:
        return _rhs(x, u, params)

    def rhs(self, params: Any, xp: Backend) -> tuple[Rhs, Any]:
        return _rhs, params

    def surge_through_water(self, x: Sequence[Any], current: Any, xp: Backend = SCALAR) -> Any:
        raise NotImplementedError

    def achieved_pitch_torque(self, x: Sequence[Any], u: Sequence[Any], params: Any,
                              xp: Backend = SCALAR) -> Any:
        return u[0]

    def pitch_terms(self, x: Sequence[Any], u: Sequence[Any], params: Any,
                    xp: Backend = SCALAR) -> PitchTerms:
        f_q = params.growth * x[2]
        return PitchTerms(f_q, 1.0 / params.inertia, f_q * params.inertia, u[0])

    def split_pitch(self, q_dot: Any, x: Sequence[Any], u: Sequence[Any], params: Any,
                    xp: Backend = SCALAR) -> PitchTerms:
        return self.pitch_terms(x, u, params, xp)

    def outputs(self, x: Sequence[Any], xd: Sequence[Any], params: Any,
                xp: Backend = SCALAR) -> SensorOutputs:
        zero = xp.full(0.0)
        return SensorOutputs([zero, zero, x[0], zero, x[1], zero],
                             [params.u0 + zero, zero, zero, zero, x[2], zero], xd[0],
                             [zero, zero, zero, zero, xd[2], zero])

    def state_from(self, eta: Sequence[float], nu: Sequence[float]) -> list[float]:
        return [float(eta[2]), float(eta[4]), float(nu[4])]

    def actuator_coefficients(self, params: Any) -> ActuatorCoefficients:
        return ActuatorCoefficients(0.0, 0.0, 0.0, 0.0)

    def load_params(self, path: str | Path | None = None) -> ToyParams:
        return ToyParams()

    def perturb(self, params: ToyParams, scales: Mapping[str, float]) -> ToyParams:
        return dataclasses.replace(params, **{k: getattr(params, k) * v
                                              for k, v in scales.items()})

    def stack(self, params: Sequence[ToyParams]) -> ToyBatch:
        return ToyBatch(params)


TOY = ToyModel()


def exact_toy(z0: float, tau: float, t: float, p: ToyParams) -> tuple[float, float, float]:
    """Exact (z, theta, q) of the stable toy from rest at depth z0, torque held, c = 0."""
    q = tau / p.inertia * t
    theta = tau / (2.0 * p.inertia) * t * t
    return z0 - p.u0 * tau / (6.0 * p.inertia) * t ** 3, theta, q


__all__ = ['TOY', 'ToyModel', 'ToyParams', 'exact_toy']

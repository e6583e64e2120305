"""
The vehicle-model seam: what a model gives the plant, the closed loop and the campaigns.

A vehicle model (REMUS 100 in :mod:`auv_dive_sim.remus100`, the paper's 3-state model in
:mod:`auv_dive_sim.diving3`, or any other) is a small stateless object that provides

* the derivative ``x' = f(t, x, u, params)`` (:meth:`VehicleModel.derivative`): pure, it
  never integrates and never mutates its inputs; :meth:`VehicleModel.rhs` hands the same
  function to the plant's integrator in its fastest calling form;
* the state and input layout (:attr:`~VehicleModel.state_names`,
  :attr:`~VehicleModel.input_names`; every input is one of the plant's actuator and
  environment :data:`SIGNALS`, in the model's own order);
* the pitch terms the truth log needs (:meth:`VehicleModel.pitch_terms`: ``f_q``, ``b``,
  ``b^-1 f_q`` of the paper's ``q' = f_q + b tau`` and the achieved ``tau``);
* what the sensors see (:meth:`VehicleModel.outputs`: NED/FRD ``eta``, ``nu``, ``z'``,
  ``nu'``) and the initial state from ``(eta, nu)``;
* its perturbable coefficients (:attr:`~VehicleModel.coefficient_names`), how a coefficient
  set is loaded (:meth:`~VehicleModel.load_params`), perturbed
  (:meth:`~VehicleModel.perturb`) and stacked into per-vehicle ``(n,)`` arrays for a batch
  (:meth:`~VehicleModel.stack`).

Every per-vehicle quantity is written against an array backend ``xp``
(:mod:`auv_dive_core.backend`): with :data:`~auv_dive_core.backend.SCALAR` a state is a
list of Python floats (one vehicle, the fast path), with :func:`~auv_dive_core.backend.batch`
each state entry is an ``(n,)`` array (rows of a ``(k, n)`` array, the batch axis last).
"""
from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple, Protocol

from auv_dive_core.backend import Backend, Num

__all__ = ['SIGNALS', 'ActuatorCoefficients', 'PitchTerms', 'SensorOutputs', 'VehicleModel',
           'Rhs']

#: What the plant can feed a model (its input vocabulary), in the plant's order:
#: stern-plane and rudder angles (rad), propeller thrust (N) and roll torque (N m), the
#: ideal pitch torque (N m, FRD, + nose up), the water current in NED (m/s) and the gain c
#: (1/s) of the paper's exogenous heave term ``dfz = c z``.
SIGNALS: tuple[str, ...] = ('stern_plane', 'rudder', 'thrust', 'prop_torque', 'pitch_torque',
                            'current_n', 'current_e', 'current_d', 'heave_gain')

#: ``rhs(x, u, c) -> x'`` as entries: the derivative in the integrator's calling form
Rhs = Callable[[Sequence[Any], Sequence[Any], Any], list[Any]]


class PitchTerms(NamedTuple):
    """
    The paper's split ``q' = f_q + b tau`` (2.2) at one state and input.

    ``f_q`` rad/s^2, ``b`` 1/(kg m^2), ``b_inv_f_q`` = ``f_q / b`` N m (what the adaptive
    law's ``W_hat^T phi`` approximates), ``tau`` the pitch moment the actuators make, N m.
    Floats for one vehicle, ``(n,)`` arrays for a batch.
    """

    f_q: Num
    b: Num
    b_inv_f_q: Num
    tau: Num


class SensorOutputs(NamedTuple):
    """
    The model state as the sensors see it (before noise).

    ``eta`` 6 entries ``[x, y, z, phi, theta, psi]`` (NED m, rad), ``nu`` 6 entries
    ``[u, v, w, p, q, r]`` (FRD m/s, rad/s), ``z_dot`` the depth rate (m/s, with every
    exogenous part), ``nu_dot`` 6 body accelerations at the held input.
    """

    eta: Sequence[Num]
    nu: Sequence[Num]
    z_dot: Num
    nu_dot: Sequence[Num]


class ActuatorCoefficients(NamedTuple):
    """
    Vehicle coefficients the plant's actuators need (floats, or (n,) arrays for a batch).

    ``fin_moment``: pitch moment per stern-plane angle and surge speed squared,
    ``Muu_ds`` (N m / (rad (m/s)^2)); ``surge_drag``: ``Xuu`` (kg/m) of the speed hold's
    drag feed-forward; ``prop_torque`` and ``prop_thrust``: the propeller roll torque
    ``Kprop`` (N m) at the nominal thrust ``Xprop`` (N). A model without the matching
    inputs may give 0.0 for the coefficients it does not use (they are never read).
    """

    fin_moment: Num
    surge_drag: Num
    prop_torque: Num
    prop_thrust: Num


class VehicleModel(Protocol):
    """What a vehicle model provides (see the module docstring)."""

    @property
    def name(self) -> str:
        """Return the short model name, e.g. ``remus100``: used in logs and scenario files."""

    @property
    def state_names(self) -> tuple[str, ...]:
        """Names of the state entries, in order."""

    @property
    def input_names(self) -> tuple[str, ...]:
        """Names of the input entries, in order; each one of :data:`SIGNALS`."""

    @property
    def coefficient_names(self) -> tuple[str, ...]:
        """Coefficients a campaign may perturb (scale): fields of the parameter set."""

    @property
    def nu_lacks_exogenous_heave(self) -> bool:
        """
        Whether the measured ``nu`` lacks the exogenous heave (``z' = (R nu)_z + dfz``).

        If so the controller's state moves it into ``nu`` (velocity over ground, as the
        simulator's ``odom`` does).
        """

    def derivative(self, t: float, x: Sequence[Any], u: Sequence[Any], params: Any,
                   xp: Backend = ...) -> list[Any]:
        """Return ``x' = f(t, x, u, params)`` as a new list of entries (pure)."""

    def rhs(self, params: Any, xp: Backend) -> tuple[Rhs, Any]:
        """Return ``(f, c)``: ``f(x, u, c)`` equals :meth:`derivative` (time invariant)."""

    def pitch_terms(self, x: Sequence[Any], u: Sequence[Any], params: Any,
                    xp: Backend = ...) -> PitchTerms:
        """Return the pitch split at ``(x, u)``."""

    def split_pitch(self, q_dot: Any, x: Sequence[Any], u: Sequence[Any], params: Any,
                    xp: Backend = ...) -> PitchTerms:
        """:meth:`pitch_terms` given ``q'`` at ``(x, u)`` (saves a derivative evaluation)."""

    def achieved_pitch_torque(self, x: Sequence[Any], u: Sequence[Any], params: Any,
                              xp: Backend = ...) -> Any:
        """Return the pitch moment (N m) the actuators make at ``(x, u)``."""

    def surge_through_water(self, x: Sequence[Any], current: Sequence[Any] | None,
                            xp: Backend = ...) -> Any:
        """Return the surge speed through the water (m/s) for the NED ``current`` (None: 0)."""

    def outputs(self, x: Sequence[Any], xd: Sequence[Any], params: Any,
                xp: Backend = ...) -> SensorOutputs:
        """Return what the sensors see at state ``x`` with derivative ``xd``."""

    def state_from(self, eta: Sequence[float], nu: Sequence[float]) -> list[float]:
        """Return the model state for a 6-DOF pose ``eta`` and velocity ``nu``."""

    def actuator_coefficients(self, params: Any) -> ActuatorCoefficients:
        """Return the coefficients the actuators need (see :class:`ActuatorCoefficients`)."""

    def load_params(self, path: str | Path | None = None) -> Any:
        """Load and validate a coefficient set (default: the shipped file)."""

    def perturb(self, params: Any, scales: Mapping[str, float]) -> Any:
        """Return a copy with each named coefficient multiplied by its scale (validated)."""

    def stack(self, params: Sequence[Any]) -> Any:
        """Return the per-vehicle ``(n,)`` coefficient arrays a batch derivative takes."""

"""The controller's input value type."""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ['VehicleState']


class VehicleState(NamedTuple):
    """
    What a diving controller sees at one control instant.

    Attributes
    ----------
    t
        time, s.
    eta
        shape (6,), ``[x, y, z, phi, theta, psi]`` NED position (m) and ZYX Euler
        angles (rad); ``z`` is depth, positive down.
    nu
        shape (6,), ``[u, v, w, p, q, r]`` FRD body velocity over ground (m/s) and
        body rates (rad/s).
    z_dot
        measured depth rate, m/s (includes exogenous heave and current).
    tau_achieved
        pitch torque the fins actually make, N m (FRD, + nose up), or
        ``None`` when unknown.

    """

    t: float
    eta: np.ndarray
    nu: np.ndarray
    z_dot: float
    tau_achieved: float | None = None

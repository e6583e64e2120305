"""Depth references: the paper's sinusoid (4.2) and a set-point prefilter."""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from scipy.linalg import expm

from auv_dive_control.errors import ParameterError

__all__ = ['Reference', 'SinusoidReference', 'ReferencePrefilter']


class Reference(NamedTuple):
    """Desired depth and its first two derivatives (m, m/s, m/s^2), depth positive down."""

    z_d: float
    z_d_dot: float
    z_d_ddot: float


class SinusoidReference:
    """
    The paper's trajectory (4.2): ``z_d = mean + amplitude sin(omega t)``.

    Parameters
    ----------
    mean
        m (paper: 10.0).
    amplitude
        m (paper: 3.0).
    omega
        rad/s (paper: 0.2).

    """

    def __init__(self, mean: float = 10.0, amplitude: float = 3.0,
                 omega: float = 0.2) -> None:
        self.mean = float(mean)
        self.amplitude = float(amplitude)
        self.omega = float(omega)

    def __call__(self, t: float) -> Reference:
        """Return the reference at time ``t`` (s)."""
        s = math.sin(self.omega * t)
        c = math.cos(self.omega * t)
        a, w = self.amplitude, self.omega
        return Reference(self.mean + a * s, a * w * c, -a * w * w * s)


class ReferencePrefilter:
    """
    Third-order critically damped prefilter ``omega^3 / (s + omega)^3``.

    Turns depth set-points (e.g. from the ``reference/depth`` topic) into a smooth
    ``(z_d, z_d', z_d'')``. The state is propagated exactly (zero-order hold on the
    set-point over each step), so the result does not depend on how ``dt`` is split
    into steps of equal size.

    Parameters
    ----------
    omega
        filter bandwidth, rad/s (> 0). A step of height h gives a peak rate of
        about 0.27 h omega.
    z0
        initial depth, m (the filter starts at rest there).

    """

    def __init__(self, omega: float = 0.1, z0: float = 0.0) -> None:
        if not (math.isfinite(omega) and omega > 0.0):
            msg = f'prefilter omega must be a finite value > 0 rad/s, got {omega}'
            raise ParameterError(msg)
        self.omega = float(omega)
        w = self.omega
        self._a = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0],
                            [-w ** 3, -3.0 * w ** 2, -3.0 * w]])
        self._b = np.array([0.0, 0.0, w ** 3])
        self._cache: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        self._x = np.zeros(3)
        self.reset(z0)

    def reset(self, z0: float) -> None:
        """Restart at rest at depth ``z0`` (m)."""
        self._x[:] = (float(z0), 0.0, 0.0)

    def _discrete(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        hit = self._cache.get(dt)
        if hit is None:
            aug = np.zeros((4, 4))
            aug[:3, :3] = self._a * dt
            aug[:3, 3] = self._b * dt
            e = expm(aug)
            hit = (e[:3, :3].copy(), e[:3, 3].copy())
            self._cache[dt] = hit
        return hit

    def step(self, setpoint: float, dt: float) -> Reference:
        """Advance by ``dt`` (s) toward ``setpoint`` (m) and return the new reference."""
        if not (math.isfinite(setpoint) and math.isfinite(dt) and dt > 0.0):
            msg = f'prefilter needs a finite set-point and dt > 0, got {setpoint}, {dt}'
            raise ValueError(msg)
        ad, bd = self._discrete(float(dt))
        self._x = ad @ self._x + bd * float(setpoint)
        return self.output()

    def output(self) -> Reference:
        """Return the current reference without advancing."""
        return Reference(float(self._x[0]), float(self._x[1]), float(self._x[2]))

    def get_state(self) -> dict:
        """Return a copy of the filter state."""
        return {'x': self._x.copy()}

    def set_state(self, state: dict) -> None:
        """Restore a state from :meth:`get_state`."""
        self._x = np.array(state['x'], dtype=float).reshape(3)

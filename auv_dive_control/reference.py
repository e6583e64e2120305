"""Depth references: the paper's sinusoid (4.2), a set-point prefilter, the runtime's source.

:class:`ReferenceSource` switches between them for the controller runtime.
"""
from __future__ import annotations

import math
from typing import Callable, NamedTuple

import numpy as np
from scipy.linalg import expm

from auv_dive_control.errors import ParameterError

__all__ = ['Reference', 'SinusoidReference', 'ReferencePrefilter', 'ReferenceSource',
           'REFERENCE_MODES']

REFERENCE_MODES = ('sinusoid', 'topic')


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

    def get_state(self) -> dict[str, np.ndarray]:
        """Return a copy of the filter state."""
        return {'x': self._x.copy()}

    def set_state(self, state: dict[str, np.ndarray]) -> None:
        """Restore a state from :meth:`get_state`."""
        self._x = np.array(state['x'], dtype=float).reshape(3)


class ReferenceSource:
    """
    The controller's reference: sinusoid (4.2), set-points through the prefilter, or f(t).

    ``mode`` ``'sinusoid'``: ``z_d(t)`` of :class:`SinusoidReference` at the state's time.
    ``'topic'``: the latest set-point (:meth:`set_setpoint`) through a
    :class:`ReferencePrefilter` stepped by each control step's ``dt``; before any
    set-point the target is the depth where the filter started. A ``function``
    (``t -> Reference``) overrides both (headless runs, replay with another reference).

    Bumpless restarts: :meth:`restart` (and switching the mode to ``'topic'``) makes the
    next :meth:`at` start the prefilter at rest at the current depth, toward the held
    set-point, so ``z_d`` never jumps to a value of an earlier episode.
    """

    def __init__(self, mode: str = 'sinusoid', sinusoid: SinusoidReference | None = None,
                 prefilter_omega: float = 0.1,
                 function: Callable[[float], Reference] | None = None) -> None:
        self._mode = 'sinusoid'
        self.set_mode(mode)
        self.sinusoid = sinusoid or SinusoidReference()
        self.prefilter = ReferencePrefilter(prefilter_omega)
        self.function = function
        self.setpoint: float | None = None
        self._restart = True
        self._hold = 0.0

    @property
    def mode(self) -> str:
        """``'sinusoid'`` or ``'topic'``."""
        return self._mode

    def set_mode(self, mode: str) -> None:
        """Switch the mode; entering ``'topic'`` restarts the prefilter at the next step."""
        if mode not in REFERENCE_MODES:
            msg = f'reference.mode must be one of {REFERENCE_MODES}, got {mode!r}'
            raise ParameterError(msg)
        if mode == 'topic' and self._mode != 'topic':
            self._restart = True
        self._mode = mode

    def set_prefilter_omega(self, omega: float) -> None:
        """Change the prefilter bandwidth (rad/s), keeping its state."""
        if omega != self.prefilter.omega:
            new = ReferencePrefilter(omega)
            new.set_state(self.prefilter.get_state())
            self.prefilter = new

    def set_setpoint(self, z: float) -> None:
        """Take a depth set-point, m; ValueError (state unchanged) if not finite."""
        if not math.isfinite(z):
            msg = f'depth set-point must be finite, got {z}'
            raise ValueError(msg)
        self.setpoint = float(z)

    def restart(self) -> None:
        """Start the prefilter at the current depth at the next step (bumpless)."""
        self._restart = True

    def at(self, t: float, z: float, dt: float) -> Reference:
        """Return the reference for the step at time ``t`` (s), depth ``z`` (m), of ``dt`` (s)."""
        if self.function is not None:
            return self.function(t)
        if self._mode == 'sinusoid':
            return self.sinusoid(t)
        if self._restart:
            self._restart = False
            self.prefilter.reset(z)
            self._hold = float(z)
        target = self._hold if self.setpoint is None else self.setpoint
        return self.prefilter.step(target, dt)

    def peek(self, t: float, z: float) -> Reference:
        """Return the reference at ``t`` without advancing anything (for safe outputs)."""
        if self.function is not None:
            return self.function(t)
        if self._mode == 'sinusoid':
            return self.sinusoid(t)
        if self._restart:
            return Reference(float(z), 0.0, 0.0)
        return self.prefilter.output()

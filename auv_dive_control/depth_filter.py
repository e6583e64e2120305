"""
Complementary depth filter shared by the laws (``z_filter.enabled``, ``z_filter.omega``).

``z_f' = z'_meas + omega (z_meas - z_f)``, discretised with a trapezoidal prediction on the
measured depth rate and an implicit correction (tune-notes section 1)::

    zp  = z_f + 0.5 dt (zdot_prev + z_dot)
    a   = omega dt / (1 + omega dt)
    z_f = zp + a (z - zp)

Depth noise above ``omega`` is attenuated (white noise of std s leaves
``s sqrt(a / (2 - a))``) while a depth ramp with an exact ``z'`` passes without lag.
Pure numpy/float arithmetic: :func:`complementary_step` works element-wise on arrays.
"""
from __future__ import annotations

from typing import Any

__all__ = ['DepthFilter', 'complementary_step']


def complementary_step(z_f: Any, zdot_prev: Any, z: Any, z_dot: Any, omega: float,
                       dt: float) -> Any:
    """
    Advance the filtered depth ``z_f`` (m) by one step of ``dt`` s.

    ``zdot_prev``/``z_dot``: measured depth rate at the previous/this step (m/s);
    ``z``: measured depth (m); ``omega``: crossover (rad/s). Floats or numpy arrays.
    """
    zp = z_f + 0.5 * dt * (zdot_prev + z_dot)
    a = omega * dt / (1.0 + omega * dt)
    return zp + a * (z - zp)


class DepthFilter:
    """Scalar complementary depth filter with its state (``z_f`` m, ``zdot_prev`` m/s)."""

    def __init__(self, omega: float, enabled: bool = True) -> None:
        self.omega = float(omega)
        self.enabled = bool(enabled)
        self.reset()

    def reset(self) -> None:
        """Forget the state: the next enabled step starts at the measured depth."""
        self.z_f = 0.0
        self.zdot_prev = 0.0
        self.initialised = False

    def step(self, z: float, z_dot: float, dt: float) -> float:
        """
        Return the depth (m) the law should use: ``z_f`` if enabled, else ``z`` unchanged.

        ``z``: measured depth (m), ``z_dot``: measured depth rate (m/s), ``dt``: s.
        ``zdot_prev`` is recorded on every step, also when disabled.
        """
        out = z
        if self.enabled:
            if self.initialised:
                self.z_f = complementary_step(self.z_f, self.zdot_prev, z, z_dot,
                                              self.omega, dt)
            else:
                self.z_f = z
                self.initialised = True
            out = self.z_f
        self.zdot_prev = z_dot
        return out

    def get_state(self) -> dict:
        """Return the state as ``{'z_f', 'zdot_prev', 'z_f_initialised'}``."""
        return {'z_f': self.z_f, 'zdot_prev': self.zdot_prev,
                'z_f_initialised': self.initialised}

    def set_state(self, state: dict) -> None:
        """Restore a state from :meth:`get_state` (extra keys are ignored)."""
        self.z_f = state['z_f']
        self.zdot_prev = state['zdot_prev']
        self.initialised = bool(state['z_f_initialised'])

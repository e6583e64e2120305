"""
Complementary depth filter shared by the laws (``z_filter.enabled``, ``z_filter.omega``).

``z_f' = z'_meas + omega (z_meas - z_f)``, discretised with a trapezoidal prediction on the
measured depth rate and an implicit correction (tune-notes section 1)::

    zp  = z_f + 0.5 dt (zdot_prev + z_dot)
    a   = omega dt / (1 + omega dt)
    z_f = zp + a (z - zp)

Depth noise above ``omega`` is attenuated (white noise of std s leaves
``s sqrt(a / (2 - a))``) while a depth ramp with an exact ``z'`` passes without lag.

:func:`depth_filter_step` is the explicit-state update the laws use (floats for one
vehicle or (n,) arrays for a batch); :class:`DepthFilter` wraps it with its state for
one vehicle.
"""
from __future__ import annotations

from typing import Any, Generic, NamedTuple

from auv_dive_core.backend import V

__all__ = ['DepthFilter', 'DepthFilterState', 'complementary_step', 'depth_filter_step']


def complementary_step(z_f: V, zdot_prev: V, z: V, z_dot: V, omega: float, dt: float,
                       gain: float | None = None) -> V:
    """
    Advance the filtered depth ``z_f`` (m) by one step of ``dt`` s.

    ``zdot_prev``/``z_dot``: measured depth rate at the previous/this step (m/s);
    ``z``: measured depth (m); ``omega``: crossover (rad/s). Floats or numpy arrays.
    ``gain``: the correction gain to use instead of the implicit ``omega dt / (1 + omega
    dt)`` (the exact ``1 - exp(-omega dt)`` of ``discretisation: exact``).
    """
    zp = z_f + 0.5 * dt * (zdot_prev + z_dot)
    if gain is None:
        a = omega * dt / (1.0 + omega * dt)
    else:
        a = gain
    out: V = zp + a * (z - zp)    # (numpy types float * array as Any)
    return out


class DepthFilterState(NamedTuple, Generic[V]):
    """Filter state: ``z_f`` (m), ``zdot_prev`` (m/s), whether ``z_f`` holds a value."""

    z_f: V
    zdot_prev: V
    initialised: bool


def depth_filter_step(s: DepthFilterState[V], z: V, z_dot: V, omega: float, dt: float,
                      enabled: bool, gain: float | None = None
                      ) -> tuple[DepthFilterState[V], V]:
    """
    One filter step: return ``(new_state, depth the law uses)``.

    The depth used is ``z_f`` when ``enabled`` (the first enabled step starts at the
    measured ``z``), else ``z`` unchanged. Once initialised, ``zdot_prev`` is recorded
    on every step, also while disabled (re-enabling continues from it). ``gain``: see
    :func:`complementary_step`.
    """
    if not enabled:        # zdot_prev is read only once initialised: no copy needed before
        return (DepthFilterState(s.z_f, z_dot, True) if s.initialised else s), z
    z_f = (complementary_step(s.z_f, s.zdot_prev, z, z_dot, omega, dt, gain)
           if s.initialised else z)
    new: DepthFilterState[V] = tuple.__new__(DepthFilterState, (z_f, z_dot, True))
    return new, z_f     # tuple.__new__: the NamedTuple without its Python-level __new__


class DepthFilter:
    """Scalar complementary depth filter with its state (``z_f`` m, ``zdot_prev`` m/s)."""

    def __init__(self, omega: float, enabled: bool = True) -> None:
        self.omega = float(omega)
        self.enabled = bool(enabled)
        self.reset()

    def reset(self) -> None:
        """Forget the state: the next enabled step starts at the measured depth."""
        self.state: DepthFilterState[float] = DepthFilterState(0.0, 0.0, False)

    @property
    def z_f(self) -> float:
        """Filtered depth, m."""
        return self.state.z_f

    @property
    def zdot_prev(self) -> float:
        """Depth rate of the last step, m/s."""
        return self.state.zdot_prev

    @property
    def initialised(self) -> bool:
        """Whether ``z_f`` holds a value."""
        return self.state.initialised

    def step(self, z: float, z_dot: float, dt: float) -> float:
        """
        Return the depth (m) the law should use: ``z_f`` if enabled, else ``z`` unchanged.

        ``z``: measured depth (m), ``z_dot``: measured depth rate (m/s), ``dt``: s.
        """
        self.state, out = depth_filter_step(self.state, float(z), float(z_dot), self.omega,
                                            float(dt), self.enabled)
        return out

    def get_state(self) -> dict[str, Any]:
        """Return the state as ``{'z_f', 'zdot_prev', 'z_f_initialised'}``."""
        return {'z_f': self.z_f, 'zdot_prev': self.zdot_prev,
                'z_f_initialised': self.initialised}

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore a state from :meth:`get_state` (extra keys are ignored)."""
        self.state = DepthFilterState(float(state['z_f']), float(state['zdot_prev']),
                                      bool(state['z_f_initialised']))

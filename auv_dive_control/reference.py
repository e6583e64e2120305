"""Depth references: the paper's sinusoid (4.2), set-points, and the runtime's reference stage.

* :class:`SinusoidReference` (4.2), :class:`ReferencePrefilter` (set-points to a smooth
  reference), :class:`StepScheduleReference` (a schedule of raw or prefiltered set-points).
* The **reference stage** shared by every law (:class:`StageConfig`, :func:`stage_step`,
  :class:`ReferenceStage`): the depth envelope ``[z_min, z_max]`` (the reference is kept
  ``margin`` inside it) and the reference governor, which shapes the reference to what the
  vehicle can fly at its measured speed (``|z_r'| <= rate_fraction u sin(theta_max)``,
  ``|z_r''| <= accel_fraction u q_max``). Its output, :class:`ShapedReference`, also tells
  the law the envelope (for its pitch barrier) and how far the governor moved the
  reference (for its infeasibility report).
* :class:`ReferenceSource` is the runtime's source: sinusoid, topic set-points through the
  prefilter, or a function, followed by the stage.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, Callable, Generic, NamedTuple

import numpy as np
from scipy.linalg import expm

from auv_dive_control.discrete import first_order_gain, second_order
from auv_dive_control.errors import ParameterError
from auv_dive_core.backend import SCALAR, ArrayNamespace, V
from auv_dive_core.specialise import specialise

# per-period constants of the stage, once per (time constant or omega, dt): a step reuses them
_gain = lru_cache(maxsize=32)(first_order_gain)
_phi = lru_cache(maxsize=32)(second_order)

__all__ = ['Reference', 'ShapedReference', 'SinusoidReference', 'ReferencePrefilter',
           'StepScheduleReference', 'StageConfig', 'StageState', 'stage_initial',
           'stage_step', 'ReferenceStage', 'ReferenceSource', 'REFERENCE_MODES']

REFERENCE_MODES = ('sinusoid', 'topic')


class Reference(NamedTuple):
    """Desired depth and its first two derivatives (m, m/s, m/s^2), depth positive down."""

    z_d: float
    z_d_dot: float
    z_d_ddot: float


class ShapedReference(NamedTuple):
    """
    The reference after the reference stage (what a law is given by the runtime).

    ``z_d, z_d_dot, z_d_ddot``: the governed reference (m, m/s, m/s^2); ``z_min, z_max``:
    the depth envelope in force (m; ``-inf``/``inf`` when off), for the laws' pitch
    barrier; ``z_d_shift``: requested (envelope-clipped) minus governed depth, m, for the
    laws' infeasibility report. Floats for one vehicle, (n,) arrays (or floats) for a batch.
    """

    z_d: Any
    z_d_dot: Any
    z_d_ddot: Any
    z_min: float = -math.inf
    z_max: float = math.inf
    z_d_shift: Any = 0.0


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


class StepScheduleReference:
    """
    A depth set-point schedule ``[(t_i, z_i), ...]``, raw or through the prefilter.

    Raw (``prefilter_omega = 0``): ``z_d`` jumps at each ``t_i``, ``z_d' = z_d'' = 0``.
    Prefiltered: the schedule through a :class:`ReferencePrefilter` started at rest at the
    first set-point. Call with non-decreasing times (s).
    """

    def __init__(self, steps: tuple[tuple[float, float], ...] | list[list[float]],
                 prefilter_omega: float = 0.0) -> None:
        pts = tuple(sorted((float(t), float(z)) for t, z in steps))
        if not pts or not all(math.isfinite(t) and math.isfinite(z) for t, z in pts):
            msg = f'a step schedule needs at least one finite (t, z) pair, got {steps!r}'
            raise ParameterError(msg)
        if not (math.isfinite(prefilter_omega) and prefilter_omega >= 0.0):
            msg = f'prefilter_omega must be >= 0 rad/s (0 = raw steps), got {prefilter_omega}'
            raise ParameterError(msg)
        self.steps = pts
        self.prefilter_omega = float(prefilter_omega)
        self._pf = (ReferencePrefilter(self.prefilter_omega, pts[0][1])
                    if self.prefilter_omega > 0.0 else None)
        self._t: float | None = None

    def setpoint(self, t: float) -> float:
        """Return the raw set-point in force at ``t`` (s), m."""
        z = self.steps[0][1]
        for ts, zs in self.steps:
            if t >= ts - 1e-9:
                z = zs
        return z

    def __call__(self, t: float) -> Reference:
        """Return the reference at ``t`` (s)."""
        sp = self.setpoint(t)
        if self._pf is None:
            return Reference(sp, 0.0, 0.0)
        if self._t is None or t <= self._t:
            self._t = t if self._t is None else self._t
            return self._pf.output()
        dt, self._t = t - self._t, t
        return self._pf.step(sp, dt)


# -- the reference stage: depth envelope and reference governor -----------------------

@dataclass(frozen=True)
class StageConfig:
    """
    Parameters of the reference stage (runtime parameters ``envelope.*``, ``governor.*``).

    Attributes
    ----------
    envelope
        clip the reference to ``[z_min + margin, z_max - margin]`` (rates zeroed there)
        and hand the envelope to the law (pitch barrier).
    z_min, z_max
        the depth envelope, m (NED, + down); the default minimum keeps the vehicle
        0.5 m below the surface.
    margin
        the reference is kept this far inside the envelope, m.
    governor
        shape the reference to what the vehicle can fly (else it passes unchanged).
    omega
        bandwidth of the (critically damped) governor, rad/s.
    rate_fraction, accel_fraction
        ``v_max = rate_fraction u sin(theta_max)`` (m/s), ``a_max = accel_fraction u q_max``
        (m/s^2) with ``u`` the measured, low-passed surge speed.
    theta_max, q_max
        pitch (rad) and pitch-rate (rad/s) limits the governor assumes (the laws' limits).
    bumpless
        the governor starts at the measured depth and depth rate (else on the reference).
    speed_tau, u_min
        time constant (s) of the surge-speed low-pass and its floor (m/s).

    """

    envelope: bool = True
    z_min: float = 0.5
    z_max: float = 100.0
    margin: float = 0.25
    governor: bool = True
    omega: float = 0.5
    rate_fraction: float = 0.7
    accel_fraction: float = 0.5
    theta_max: float = 0.6
    q_max: float = 0.2
    bumpless: bool = True
    speed_tau: float = 1.0
    u_min: float = 0.5

    def __post_init__(self) -> None:
        for name in ('z_min', 'z_max', 'margin', 'omega', 'rate_fraction', 'accel_fraction',
                     'theta_max', 'q_max', 'speed_tau', 'u_min'):
            v = getattr(self, name)
            if not math.isfinite(v):
                msg = f'reference stage {name} must be finite, got {v}'
                raise ParameterError(msg)
        if self.z_min + self.margin >= self.z_max - self.margin:
            msg = (f'envelope.z_min + envelope.margin must be < envelope.z_max - '
                   f'envelope.margin, got z_min {self.z_min}, z_max {self.z_max}, margin '
                   f'{self.margin} m')
            raise ParameterError(msg)


class StageState(NamedTuple, Generic[V]):
    """
    State of the reference stage.

    ``init``: False before the first step (one flag for a batch); ``u_f``: low-passed
    surge speed (m/s); ``x, x_dot, x_ddot``: the governed reference; ``u, u_dot,
    u_ddot``: the (envelope-clipped) request of the last step.
    """

    init: bool
    u_f: V
    x: V
    x_dot: V
    x_ddot: V
    u: V
    u_dot: V
    u_ddot: V


def stage_initial(xp: ArrayNamespace[V]) -> StageState[V]:
    """Return the state before the first step (and after a restart)."""
    z = xp.full(0.0)
    return StageState(False, z, z, z, z, z, z, z)


def stage_step(c: StageConfig, st: StageState[V], z_d: V, z_d_dot: V, z_d_ddot: V, z: V,
               z_dot: V, u: V, dt: float, xp: ArrayNamespace[V]
               ) -> tuple[StageState[V], ShapedReference]:
    """
    One step of the reference stage: envelope, then governor; returns the shaped reference.

    Inputs: the requested reference (m, m/s, m/s^2), the measured depth, depth rate and
    surge speed (m, m/s, m/s), the period ``dt`` (s).

    Envelope: a request at or beyond ``[z_min + margin, z_max - margin]`` is clipped
    there with zero rates. Governor (state ``x, x'``): with the request's jump over the
    period moved to its start, ``J = u_k - u_{k-1} - dt/2 (u'_{k-1} + u'_k)`` (and ``J'``
    likewise), the error ``e = x - u_{k-1} - J`` would follow the critically damped
    ``e'' = -w^2 e - 2 w e'``; if the acceleration that needs, at both ends of the period,
    stays within ``a_max`` and the rate within ``v_max``, ``e`` takes that exact step (a
    feasible request passes unchanged); otherwise the clipped acceleration is held over
    the period (``x += dt x' + dt^2 a/2``, ``x' += dt a``, ``x'`` clipped at ``v_max``).
    """
    init = st.init
    u_m = xp.maximum(u, c.u_min)
    u_f: V = st.u_f + _gain(dt, c.speed_tau) * (u_m - st.u_f) if init else u_m
    lo, hi = c.z_min + c.margin, c.z_max - c.margin
    if c.envelope:
        out = xp.logical_or(z_d <= lo, z_d >= hi)
        if xp.any(out):
            zero = xp.full(0.0)
            z_d = xp.clip(z_d, lo, hi)
            z_d_dot, z_d_ddot = xp.where(out, zero, z_d_dot), xp.where(out, zero, z_d_ddot)
    if not c.governor:
        new = StageState(True, u_f, z_d, z_d_dot, z_d_ddot, z_d, z_d_dot, z_d_ddot)
        return new, ShapedReference(z_d, z_d_dot, z_d_ddot, *_bounds(c), 0.0)
    v_max = c.rate_fraction * math.sin(c.theta_max) * u_f
    a_max = c.accel_fraction * c.q_max * u_f
    if not init:
        x, xd = (z, z_dot) if c.bumpless else (z_d, z_d_dot)
        x_dot = xp.maximum(xp.minimum(xd, v_max), -v_max)
        x_ddot = xp.full(0.0)
    else:
        w = c.omega
        jump = z_d - st.u - 0.5 * dt * (st.u_dot + z_d_dot)
        jump_d = z_d_dot - st.u_dot - 0.5 * dt * (st.u_ddot + z_d_ddot)
        e = st.x - st.u - jump
        ed = st.x_dot - st.u_dot - jump_d
        a0 = st.u_ddot - w * w * e - 2.0 * w * ed
        p = _phi(w, 1.0, dt)
        e1 = p.p00 * e + p.p01 * ed
        ed1 = p.p10 * e + p.p11 * ed
        a1 = z_d_ddot - w * w * e1 - 2.0 * w * ed1
        ok = xp.logical_and(xp.maximum(xp.abs(a0), xp.abs(a1)) <= a_max,
                            xp.abs(z_d_dot + ed1) <= v_max)
        x_lin, xd_lin = z_d + e1, z_d_dot + ed1
        if xp.all(ok):
            x, x_dot, x_ddot = x_lin, xd_lin, a1
        else:
            a = xp.maximum(xp.minimum(a0, a_max), -a_max)
            x_sat = st.x + dt * st.x_dot + 0.5 * dt * dt * a
            xd_sat = st.x_dot + dt * a
            over = xp.abs(xd_sat) > v_max
            xd_sat = xp.maximum(xp.minimum(xd_sat, v_max), -v_max)
            xdd_sat = xp.where(over, xp.full(0.0), a)
            x = xp.where(ok, x_lin, x_sat)
            x_dot = xp.where(ok, xd_lin, xd_sat)
            x_ddot = xp.where(ok, a1, xdd_sat)
    # tuple.__new__: the NamedTuples without their Python-level __new__ (every control step)
    state: StageState[V] = tuple.__new__(StageState, (True, u_f, x, x_dot, x_ddot, z_d,
                                                      z_d_dot, z_d_ddot))
    lo_env, hi_env = _bounds(c)
    shaped: ShapedReference = tuple.__new__(ShapedReference, (x, x_dot, x_ddot, lo_env,
                                                              hi_env, z_d - x))
    return state, shaped


def _bounds(c: StageConfig) -> tuple[float, float]:
    return (c.z_min, c.z_max) if c.envelope else (-math.inf, math.inf)


class ReferenceStage:
    """The reference stage for one vehicle (scalar backend) with its state."""

    def __init__(self, config: StageConfig | None = None) -> None:
        self.config = config or StageConfig()
        self.reset()

    @property
    def config(self) -> StageConfig:
        """The stage's parameters (setting them keeps the state)."""
        return self._config

    @config.setter
    def config(self, config: StageConfig) -> None:
        self._config = config
        # stage_step for this config on the scalar backend (auv_dive_core.specialise)
        self._step = specialise(stage_step, {0: config, 9: SCALAR})

    def reset(self) -> None:
        """Forget the state: the next step starts bumplessly at the measured depth."""
        self.state: StageState[float] = stage_initial(SCALAR)

    def step(self, ref: Reference, z: float, z_dot: float, u: float,
             dt: float) -> ShapedReference:
        """Shape ``ref`` for the state (depth m, depth rate m/s, surge m/s) over ``dt`` s."""
        out: ShapedReference
        self.state, out = self._step(self._config, self.state, ref.z_d, ref.z_d_dot,
                                     ref.z_d_ddot, z, z_dot, u, dt, SCALAR)
        return out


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

    Every reference then passes the reference stage (:attr:`stage`, :meth:`shape`: depth
    envelope and governor, shared by every law); :meth:`restart` restarts it too (the
    governor starts again at the measured depth and depth rate).
    """

    def __init__(self, mode: str = 'sinusoid', sinusoid: SinusoidReference | None = None,
                 prefilter_omega: float = 0.1,
                 function: Callable[[float], Reference] | None = None,
                 stage: StageConfig | None = None) -> None:
        self._mode = 'sinusoid'
        self.set_mode(mode)
        self.sinusoid = sinusoid or SinusoidReference()
        self.prefilter = ReferencePrefilter(prefilter_omega)
        self.function = function
        self.stage = ReferenceStage(stage)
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
        """Start the prefilter and the stage at the current state at the next step."""
        self._restart = True
        self.stage.reset()

    def shape(self, ref: Reference, z: float, z_dot: float, u: float,
              dt: float) -> ShapedReference:
        """Pass ``ref`` through the reference stage (envelope, governor) for one step."""
        return self.stage.step(ref, z, z_dot, u, dt)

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

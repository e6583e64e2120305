"""
The simulated vehicle: a vehicle model + actuators + disturbances at a fixed RK4 step.

One implementation for one vehicle and for a batch: :class:`Plant` is written once
against an array backend (:mod:`auv_dive_core.backend`). ``Plant(vehicle, config)`` is
one vehicle (Python floats, the fast path); ``Plant.batch(vehicles, configs)`` is ``n``
vehicles with a trailing batch axis (every per-vehicle value an ``(n,)`` array), the
same arithmetic in the same order, so a vehicle's trajectory does not depend on the
other vehicles of its batch (bit for bit) and agrees with its one-vehicle run to rounding
(``math`` against ``numpy`` sin/cos). The vehicle model is any
:class:`~auv_dive_sim.vehicle_model.VehicleModel` (default
:data:`~auv_dive_sim.remus100.REMUS100`; the paper's 3-state model is
:data:`~auv_dive_sim.diving3.DIVING3`).

``Plant.step(duration, cmd)`` holds an :class:`ActuatorCommand` (zero-order hold) for
``round(duration / dt)`` physics steps. Per physics step the actuator states (fin angles,
speed-hold integral) advance once and are held over one fused RK4 step of the model.
Every finite command keeps the plant finite: the ideal torque is clipped to
``torque_limit``, fin angles to ``fin_limit``, the speed set-point to ``speed_max`` and the
thrust to ``thrust_max``; :meth:`Plant.step` returns a :class:`StepResult` saying which
command entries were clipped (or beyond the fins' authority).
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from auv_dive_core.backend import SCALAR, Backend, batch
from auv_dive_core.errors import ConfigError
from auv_dive_core.paths import resolve_config
from auv_dive_core.yaml_file import read_yaml
from auv_dive_sim.actuators import (fin_advance, fin_lag_factor, propeller_roll_torque,
                                    speed_hold, stern_plane_for_torque)
from auv_dive_sim.disturbances import NoiseBank, SensorNoise, heave_disturbance
from auv_dive_sim.integrators import rk4_step_list, rk4_step_rows, stack_rows
from auv_dive_sim.remus100 import REMUS100, Remus100Params, load_params
from auv_dive_sim.vehicle_model import SIGNALS, VehicleModel

__all__ = ['ActuatorCommand', 'CommandClip', 'Measurement', 'Plant', 'SimConfig',
           'StepResult', 'ACTUATOR_MODES']

ACTUATOR_MODES = ('ideal', 'fins')
NODE_NAME = 'auv_dive_simulator'


@dataclasses.dataclass(frozen=True)
class SimConfig:
    """
    Simulator settings (SI, rad). Field names = keys of ``config/simulator.yaml``.

    Attributes
    ----------
    dt: physics step, s.
    actuator_mode: ``'ideal'`` (the paper's pitch torque enters the moment equation
        directly) or ``'fins'`` (the torque is made by the limited, lagged stern planes).
    fin_limit: stern-plane and rudder deflection limit, rad.
    fin_rate_limit: fin slew-rate limit, rad/s.
    fin_time_constant: first-order fin lag, s (0 = none).
    fin_speed_floor: surge speed floor in ds = tau / (Muu_ds u^2), m/s.
    speed: surge speed set-point before any command, m/s.
    speed_kp: speed-hold proportional gain, N/(m/s).
    speed_ki: speed-hold integral gain, N/m.
    thrust_max: propeller thrust limit (both directions), N.
    torque_limit: ideal-torque actuator limit (both directions), N m; a larger command is
        clipped (default 100: about 4x the paper law's peak of 22 N m, 25x the stern
        planes' authority at 1.54 m/s).
    speed_max: largest surge speed set-point (both directions), m/s; a larger command is
        clipped (REMUS 100: up to about 5 kn).
    dfz_enabled: add the paper's exogenous heave term dfz = dfz_gain * z to z'.
    dfz_gain: c in dfz = c z, 1/s.
    current_enabled: apply the constant water current current_ned.
    current_ned: water current (north, east, down), m/s.
    noise_enabled: add Gaussian noise to :meth:`Plant.measure`.
    noise_seed: seed of the noise generator.
    noise_position_std, noise_depth_std: m.  noise_attitude_std: rad.
    noise_velocity_std: m/s.  noise_rate_std: rad/s.  noise_depth_rate_std: m/s.
    noise_acceleration_std: m/s^2 (and rad/s^2).
    initial_eta: [x, y, z, phi, theta, psi] NED, m and rad.
    initial_nu: [u, v, w, p, q, r] FRD, m/s and rad/s.
    vehicle_file: vehicle parameter file, a name in the config dir or a path.

    """

    dt: float = 0.01
    actuator_mode: str = 'ideal'
    fin_limit: float = math.radians(15.0)
    fin_rate_limit: float = math.radians(30.0)
    fin_time_constant: float = 0.1
    fin_speed_floor: float = 0.5
    speed: float = 1.54
    speed_kp: float = 30.0
    speed_ki: float = 10.0
    thrust_max: float = 20.0
    torque_limit: float = 100.0
    speed_max: float = 2.5
    dfz_enabled: bool = True
    dfz_gain: float = 0.01
    current_enabled: bool = False
    current_ned: tuple[float, ...] = (0.0, 0.0, 0.0)
    noise_enabled: bool = False
    noise_seed: int = 0
    noise_position_std: float = 0.1
    noise_depth_std: float = 0.01
    noise_attitude_std: float = 0.002
    noise_velocity_std: float = 0.01
    noise_rate_std: float = 0.001
    noise_depth_rate_std: float = 0.005
    noise_acceleration_std: float = 0.01
    initial_eta: tuple[float, ...] = (0.0, 0.0, 10.0, 0.0, 0.0, 0.0)
    initial_nu: tuple[float, ...] = (1.54, 0.0, 0.0, 0.0, 0.0, 0.0)
    vehicle_file: str = 'remus100.yaml'

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, _check_type(f.name, getattr(self, f.name),
                                                         f.default))
        positive = ('dt', 'fin_limit', 'fin_rate_limit', 'fin_speed_floor', 'thrust_max',
                    'torque_limit', 'speed_max')
        for name in positive:
            if not getattr(self, name) > 0.0:
                msg = f'{name} must be > 0, got {getattr(self, name)}'
                raise ConfigError(msg)
        non_negative = ('fin_time_constant', 'speed_kp', 'speed_ki', 'noise_seed',
                        'noise_position_std', 'noise_depth_std', 'noise_attitude_std',
                        'noise_velocity_std', 'noise_rate_std', 'noise_depth_rate_std',
                        'noise_acceleration_std')
        for name in non_negative:
            if getattr(self, name) < 0:
                msg = f'{name} must be >= 0, got {getattr(self, name)}'
                raise ConfigError(msg)
        if self.dt > 0.1:
            msg = f'dt must be <= 0.1 s for the fin and roll dynamics, got {self.dt}'
            raise ConfigError(msg)
        if self.fin_limit >= math.pi / 2:
            msg = f'fin_limit must be < pi/2 rad, got {self.fin_limit}'
            raise ConfigError(msg)
        if self.actuator_mode not in ACTUATOR_MODES:
            msg = f'actuator_mode must be one of {ACTUATOR_MODES}, got {self.actuator_mode!r}'
            raise ConfigError(msg)
        if not self.vehicle_file:
            msg = 'vehicle_file must be a non-empty file name or path'
            raise ConfigError(msg)
        if abs(self.speed) > self.speed_max:
            msg = f'speed must be within +-speed_max ({self.speed_max} m/s), got {self.speed}'
            raise ConfigError(msg)
        if abs(self.initial_eta[4]) >= math.pi / 2:
            msg = f'initial_eta theta must be within +-pi/2, got {self.initial_eta[4]}'
            raise ConfigError(msg)

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        """Return the configuration keys."""
        return tuple(f.name for f in dataclasses.fields(cls))

    @classmethod
    def from_dict(cls, data: Any, strict: bool = True, source: str = '<dict>') -> SimConfig:
        """
        Build from a mapping; missing keys keep their defaults.

        Parameters
        ----------
        data : dict
            Key -> value (lists allowed for the tuple fields).
        strict : bool
            Unknown keys are an error (else they are ignored, e.g. node-only parameters
            in the same ROS parameter file).
        source : str
            Name used in error messages (e.g. the file path).

        Raises
        ------
        ConfigError
            Unknown key (strict), wrong type, non-finite or out-of-range value.

        """
        if not isinstance(data, dict):
            msg = f'simulator config {source} must be a mapping, got {type(data).__name__}'
            raise ConfigError(msg)
        names = cls.field_names()
        if strict:
            for key in data:
                if key not in names:
                    msg = f'unknown key {key!r} in simulator config {source}'
                    raise ConfigError(msg)
        try:
            return cls(**{k: v for k, v in data.items() if k in names})
        except ConfigError as exc:
            msg = f'{exc} (simulator config {source})'
            raise ConfigError(msg) from exc

    @classmethod
    def from_yaml(cls, path: str | Path, strict: bool = True,
                  node_name: str = NODE_NAME) -> SimConfig:
        """Load a YAML file: ROS 2 form (``node_name: ros__parameters:`` or ``/**``) or flat."""
        file = Path(path)
        data = read_yaml(file, 'simulator config', ConfigError)
        if isinstance(data, dict):
            for top in (node_name, f'/{node_name}', '/**'):
                if isinstance(data.get(top), dict) and 'ros__parameters' in data[top]:
                    data = data[top]['ros__parameters']
                    break
        if data is None:
            data = {}
        return cls.from_dict(data, strict=strict, source=str(file))

    def load_vehicle(self) -> Remus100Params:
        """Load the vehicle parameters named by :attr:`vehicle_file`."""
        return load_params(resolve_config(self.vehicle_file))


_VECTOR_LEN = {'current_ned': 3, 'initial_eta': 6, 'initial_nu': 6}


def _check_type(name: str, value: Any, default: Any) -> Any:
    """Check one SimConfig value against the type of its default; return it normalised."""
    if isinstance(default, bool):
        if not isinstance(value, bool):
            msg = f'{name} must be true or false, got {value!r}'
            raise ConfigError(msg)
        return value
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            msg = f'{name} must be an integer, got {value!r}'
            raise ConfigError(msg)
        return int(value)
    if isinstance(default, float):
        return _finite(name, value)
    if isinstance(default, str):
        if not isinstance(value, str):
            msg = f'{name} must be a string, got {value!r}'
            raise ConfigError(msg)
        return value
    n = _VECTOR_LEN[name]
    if isinstance(value, (str, bytes)) or not hasattr(value, '__len__') or len(value) != n:
        msg = f'{name} must be a list of {n} numbers, got {value!r}'
        raise ConfigError(msg)
    return tuple(_finite(f'{name}[{i}]', v) for i, v in enumerate(value))


def _finite(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        msg = f'{name} must be a number, got {value!r}'
        raise ConfigError(msg)
    if not math.isfinite(value):
        msg = f'{name} must be finite, got {value!r}'
        raise ConfigError(msg)
    return float(value)


class ActuatorCommand(NamedTuple):
    """
    Command held over one :meth:`Plant.step`.

    ``pitch_torque`` (N m, FRD, + = nose up) or ``stern_plane`` (rad; a given angle wins),
    ``rudder`` (rad), ``speed`` surge set-point through the water (m/s). For a batch each
    entry may be a float (every vehicle) or an (n,) array.
    """

    pitch_torque: Any = None
    stern_plane: Any = None
    rudder: Any = 0.0
    speed: Any = 1.54


class CommandClip(NamedTuple):
    """
    Which command entries of the last :meth:`Plant.step` exceeded the actuators (bools).

    ``pitch_torque``: beyond ``torque_limit`` (ideal actuator; clipped), or (fins) the
    stern-plane angle it needs at the step's start exceeds ``fin_limit`` (the fins then
    saturate); ``stern_plane``, ``rudder``: beyond ``fin_limit`` (clipped); ``speed``:
    beyond ``speed_max`` (clipped). (n,) bool arrays for a batch.
    """

    pitch_torque: Any = False
    stern_plane: Any = False
    rudder: Any = False
    speed: Any = False

    def any(self) -> bool:
        """Whether any entry of any vehicle was clipped."""
        return bool(any(np.any(v) for v in self))


class StepResult(NamedTuple):
    """
    Outcome of :meth:`Plant.step`.

    ``finite``: the state is finite (bool; (n,) bools for a batch). ``clipped``: a
    :class:`CommandClip`. ``applied``: the command after clipping (what the actuators
    were given; the fins' own saturation of a torque command is not in it).
    """

    finite: Any
    clipped: CommandClip
    applied: ActuatorCommand


class Measurement(NamedTuple):
    """
    What the vehicle's sensors/navigation give (noisy when noise is enabled).

    ``t`` s; ``eta`` (6,) NED m/rad; ``nu`` (6,) FRD m/s, rad/s over ground; ``z_dot``
    depth rate m/s (includes dfz and current); ``nu_dot`` (6,) body accelerations at the
    current state and held input; ``stern_plane``, ``rudder`` achieved fin angles rad;
    ``pitch_torque`` achieved pitch moment N m (fins' Muu_ds u_r^2 ds, or the ideal torque).
    For a batch: (6, n) arrays and (n,) arrays.
    """

    t: float
    eta: np.ndarray
    nu: np.ndarray
    z_dot: Any
    nu_dot: np.ndarray
    stern_plane: Any
    rudder: Any
    pitch_torque: Any


_NO_CLIP = CommandClip()
_STATE_KEYS = ('t', 'steps', 'x', 'stern_plane', 'rudder', 'speed_integral', 'u', 'noise')
_COMMAND_FIELDS = ('pitch_torque', 'stern_plane', 'rudder', 'speed')


class Plant:
    """
    A vehicle model with actuators and disturbances, integrated by RK4 at ``config.dt``.

    ``Plant(vehicle, config, x0=None, model=REMUS100)``: one vehicle, ``vehicle`` the
    model's parameter set (e.g. :class:`~auv_dive_sim.remus100.Remus100Params`), ``x0``
    the model state (default from ``config.initial_eta``/``initial_nu``).
    :meth:`Plant.batch` builds ``n`` vehicles (one config each, sharing ``dt`` and
    ``actuator_mode``). For one vehicle the state, input and outputs are floats and (k,)
    arrays; for a batch (n,) and (k, n) arrays.
    """

    def __init__(self, vehicle: Any, config: SimConfig, x0: Any = None, *,
                 model: VehicleModel = REMUS100) -> None:
        self._setup(model, [vehicle], [config], x0, SCALAR)

    @classmethod
    def batch(cls, vehicles: Sequence[Any], configs: Sequence[SimConfig], x0: Any = None, *,
              model: VehicleModel = REMUS100) -> Plant:
        """
        Return ``n = len(vehicles)`` vehicles stepped together (one config each).

        ``x0``: (k, n) model states, default from each config's initial pose/velocity.

        Raises
        ------
        ConfigError
            No vehicles, a vehicle count differing from the config count, or configs
            with different ``dt`` or ``actuator_mode``.

        """
        if not vehicles or len(vehicles) != len(configs):
            msg = (f'a batch plant needs one config per vehicle (>= 1), got '
                   f'{len(vehicles)} vehicles and {len(configs)} configs')
            raise ConfigError(msg)
        plant = cls.__new__(cls)
        plant._setup(model, list(vehicles), list(configs), x0, batch(len(vehicles)))
        return plant

    def _setup(self, model: VehicleModel, vehicles: list[Any], configs: list[SimConfig],
               x0: Any, xp: Backend) -> None:
        c0 = configs[0]
        for c in configs:
            if c.dt != c0.dt or c.actuator_mode != c0.actuator_mode:
                msg = 'a batch needs one physics step and one actuator mode'
                raise ConfigError(msg)
        self.model = model
        self.xp = xp
        self.batched = xp is not SCALAR
        self.n: int | None = len(vehicles) if self.batched else None
        self.config = c0
        self.configs = tuple(configs)
        self.vehicles = tuple(vehicles)
        self.vehicle = vehicles[0] if not self.batched else model.stack(vehicles)
        self.params = self.vehicle
        names = model.input_names
        unknown = [s for s in names if s not in SIGNALS]
        if unknown:
            msg = f'model {model.name} has inputs {unknown} the plant does not make ({SIGNALS})'
            raise ConfigError(msg)
        self._input_index = None if names == SIGNALS else [SIGNALS.index(s) for s in names]
        self._has_stern = 'stern_plane' in names
        self._has_rudder = 'rudder' in names
        self._has_thrust = 'thrust' in names or 'prop_torque' in names
        self._ideal = c0.actuator_mode == 'ideal'
        if self._ideal and 'pitch_torque' not in names:
            msg = f"model {model.name} takes no ideal pitch torque: actuator_mode must be 'fins'"
            raise ConfigError(msg)
        if not self._ideal and not self._has_stern:
            msg = f"model {model.name} has no stern planes: actuator_mode must be 'ideal'"
            raise ConfigError(msg)
        self._iz = model.state_names.index('z')
        self._iq = model.state_names.index('q')
        self._f, self._c = model.rhs(self.params, xp)

        def col(values: Sequence[Any]) -> Any:
            return float(values[0]) if not self.batched else np.array(values, dtype=float)

        dt = c0.dt
        self._limit = col([c.fin_limit for c in configs])
        self._max_move = col([c.fin_rate_limit * dt for c in configs])
        self._lag = col([fin_lag_factor(dt, c.fin_time_constant) for c in configs])
        self._floor = col([c.fin_speed_floor for c in configs])
        self._kp = col([c.speed_kp for c in configs])
        self._ki = col([c.speed_ki for c in configs])
        self._thrust_max = col([c.thrust_max for c in configs])
        self._torque_limit = col([c.torque_limit for c in configs])
        self._speed_max = col([c.speed_max for c in configs])
        cur = [tuple(c.current_ned) if c.current_enabled else (0.0, 0.0, 0.0) for c in configs]
        self._cur = tuple(col(v) for v in zip(*cur))
        # None: still water for every vehicle (the surge speed is then u itself)
        self._current = None if not any(any(v) for v in cur) else self._cur
        self._heave = col([c.dfz_gain if c.dfz_enabled else 0.0 for c in configs])
        coef = model.actuator_coefficients(self.params)
        self._coef = coef
        noisy = [SensorNoise.from_config(c) if c.noise_enabled else None for c in configs]
        self._noise = NoiseBank(noisy, self.batched) if any(noisy) else None
        k = len(model.state_names)
        if x0 is None:
            states = [model.state_from(c.initial_eta, c.initial_nu) for c in configs]
            x0 = np.array(states, dtype=float).T
            x0 = x0[:, 0] if not self.batched else x0
        x0 = np.asarray(x0, dtype=float)
        shape = (k, self.n) if self.batched else (k,)
        if x0.shape != shape or not np.all(np.isfinite(x0)):
            msg = f'x0 must be a finite array of shape {shape}, got {x0!r}'
            raise ValueError(msg)
        self._t0 = 0.0
        self._steps = 0
        self._x: Any = x0.tolist() if not self.batched else x0.copy()
        zero = xp.full(0.0)
        self._ds, self._dr, self._speed_int = zero, zero, zero
        thrust, prop = zero, zero
        if self._has_thrust:
            speed = col([c.speed for c in configs])
            u_rel = model.surge_through_water(self._x, self._current, xp)
            thrust, _ = speed_hold(u_rel, speed, zero, dt, coef.surge_drag, self._kp,
                                   self._ki, self._thrust_max, xp)
            prop = propeller_roll_torque(thrust, coef.prop_torque, coef.prop_thrust)
        self._u = self._inputs([zero, zero, thrust, prop, zero, *self._cur, self._heave])
        self._xd: list[Any] | None = None
        # everything _advance reads, unpacked once per step() (the float hot path)
        self._loop_constants = (
            dt, self._limit, self._max_move, self._lag, self._floor, coef.fin_moment,
            coef.surge_drag, coef.prop_torque, coef.prop_thrust, self._kp, self._ki,
            self._thrust_max, self._speed_max, self._torque_limit, *self._cur, self._heave,
            self._current, self._f, self._c, rk4_step_rows if self.batched else rk4_step_list,
            model.surge_through_water, self._input_index, self._has_stern, self._has_rudder,
            self._has_thrust, self._ideal, zero)
        self.last_step: StepResult | None = None

    def _inputs(self, signals: list[Any]) -> list[Any]:
        """Return the model input from the plant's SIGNALS (in the model's order)."""
        idx = self._input_index
        return signals if idx is None else [signals[i] for i in idx]

    # -- state ------------------------------------------------------------------------
    @property
    def t(self) -> float:
        """Simulation time, s."""
        return self._t0 + self._steps * self.config.dt

    @property
    def x(self) -> np.ndarray:
        """Copy of the model state, (k,) or (k, n) (REMUS 100: (eta, nu), 12 entries)."""
        return np.array(self._x, dtype=float)

    @property
    def inputs(self) -> np.ndarray:
        """Copy of the model input held over the last step, (m,) or (m, n) (input_names)."""
        return np.array(self._u, dtype=float) if not self.batched else stack_rows(self._u)

    def get_state(self) -> dict[str, Any]:
        """Everything needed to resume exactly (plain Python values)."""
        def plain(v: Any) -> Any:
            return v.tolist() if isinstance(v, np.ndarray) else v
        return {'t': self._t0, 'steps': self._steps, 'x': plain(np.array(self._x)),
                'stern_plane': plain(self._ds), 'rudder': plain(self._dr),
                'speed_integral': plain(self._speed_int),
                'u': [plain(v) for v in self._u],
                'noise': None if self._noise is None else self._noise.get_state()}

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore a state from :meth:`get_state`."""
        missing = [k for k in _STATE_KEYS if k not in state]
        if missing:
            msg = f'plant state is missing keys {missing}'
            raise ValueError(msg)
        x = np.array(state['x'], dtype=float)
        if x.shape != np.shape(self._x) or len(state['u']) != len(self._u):
            msg = (f'plant state x/u have wrong shape: {x.shape}, {len(state["u"])} '
                   f'(expected {np.shape(self._x)}, {len(self._u)})')
            raise ValueError(msg)

        def value(v: Any) -> Any:
            return float(v) if not self.batched else np.array(v, dtype=float)
        self._t0 = float(state['t'])
        self._steps = int(state['steps'])
        self._x = x.tolist() if not self.batched else x
        self._u = [value(v) for v in state['u']]
        self._ds = value(state['stern_plane'])
        self._dr = value(state['rudder'])
        self._speed_int = value(state['speed_integral'])
        if self._noise is not None and state['noise'] is not None:
            self._noise.set_state(state['noise'])
        self._xd = None

    # -- stepping ---------------------------------------------------------------------
    def _command(self, cmd: ActuatorCommand) -> list[Any]:
        """
        Coerce the command entries (floats, or (n,) arrays); refuse non-finite ones.

        Returns the four entries and whether they are the command's own values (one
        vehicle, Python floats, rudder and speed given).
        """
        xp: Any = self.xp
        out: list[Any] = []
        exact = not self.batched and cmd.rudder is not None and cmd.speed is not None
        for name, value in zip(_COMMAND_FIELDS, cmd):
            if value is None:
                out.append(None)
                continue
            if not self.batched and type(value) is float:   # the common case, fast
                if not math.isfinite(value):
                    msg = f'cmd.{name} must be finite, got {value}'
                    raise ValueError(msg)
                out.append(value)
                continue
            exact = False
            try:
                # Python floats only: a numpy scalar in the command (e.g. a law's
                # np.float64 output) would make the float hot path about 3x slower.
                v = xp.scalar(value)
            except (TypeError, ValueError) as exc:
                msg = f'cmd.{name} must be a number or {self.n} numbers, got {value!r}'
                raise ValueError(msg) from exc
            if not xp.all(xp.isfinite(v)):
                msg = f'cmd.{name} must be finite, got {value}'
                raise ValueError(msg)
            out.append(v)
        out.append(exact)
        return out

    def step(self, duration: float, cmd: ActuatorCommand) -> StepResult:
        """
        Hold ``cmd`` for ``round(duration / dt)`` physics steps.

        Returns
        -------
        StepResult
            finite flags, which entries were clipped, the command as applied (also kept
            in :attr:`last_step`).

        Raises
        ------
        ValueError
            Non-finite or negative duration, or a non-finite command entry.
        FloatingPointError
            One vehicle only: the state turned non-finite (a batch reports it in
            ``StepResult.finite`` instead and keeps stepping the others).

        """
        if not math.isfinite(duration) or duration < 0.0:
            msg = f'duration must be finite and >= 0, got {duration}'
            raise ValueError(msg)
        pitch_torque, stern_plane, rudder, speed, exact = self._command(cmd)
        if self.batched:
            with np.errstate(all='ignore'):
                result = self._advance(duration, pitch_torque, stern_plane, rudder, speed,
                                       cmd, exact)
        else:
            result = self._advance(duration, pitch_torque, stern_plane, rudder, speed, cmd,
                                   exact)
        self.last_step = result
        if not self.batched and not result.finite:
            msg = f'simulation diverged at t = {self.t:.3f} s (state {self._x})'
            raise FloatingPointError(msg)
        return result

    def _advance(self, duration: float, pitch_torque: Any, stern_plane: Any, rudder: Any,
                 speed: Any, cmd: ActuatorCommand, exact: bool) -> StepResult:
        """Run the physics steps of :meth:`step` (one code path for both backends)."""
        xp, batched = self.xp, self.batched
        (dt, limit, max_move, lag, floor, muu, xuu, kprop, xprop, kp, ki, thrust_max,
         smax, tlim, cn, ce, cd, heave, current, f, c, integrate, surge, idx, has_stern,
         has_rudder, has_thrust, ideal, zero) = self._loop_constants
        n = int(round(duration / dt))
        x = self._x
        # clipping at the command boundary (every finite command keeps the plant finite);
        # one vehicle: clip only what is out of range (a float compare is cheap)
        clip_tau: Any = False
        clip_ds: Any = False
        clip_speed = abs(speed) > smax
        if batched or clip_speed:
            speed = xp.clip(speed, -smax, smax)
        if rudder is None:
            rudder = zero
        clip_dr = abs(rudder) > limit
        if batched or clip_dr:
            rudder = xp.clip(rudder, -limit, limit)
        tau_ideal = ds_cmd = zero
        fins_from_torque = False
        if stern_plane is not None:
            clip_ds = abs(stern_plane) > limit
            if batched or clip_ds:
                stern_plane = xp.clip(stern_plane, -limit, limit)
            ds_cmd = stern_plane
        elif pitch_torque is not None:
            if ideal:
                clip_tau = abs(pitch_torque) > tlim
                if batched or clip_tau:
                    pitch_torque = xp.clip(pitch_torque, -tlim, tlim)
                tau_ideal = pitch_torque
            else:
                fins_from_torque = True      # clip_tau: from the angle it needs, below
        if batched or clip_tau or clip_ds or clip_dr or clip_speed or not exact:
            applied = ActuatorCommand(pitch_torque, stern_plane, rudder, speed)
        else:
            applied = cmd      # floats as given, none clipped: no tuple built on the hot path
        need_surge = fins_from_torque or has_thrust
        ds, dr, integral = self._ds, self._dr, self._speed_int
        thrust = prop = u_rel = zero
        u = self._u
        for _ in range(n):
            if need_surge:
                u_rel = surge(x, current, xp)
            if fins_from_torque:
                ds_cmd = stern_plane_for_torque(pitch_torque, u_rel, muu, floor, xp)
            # a settled fin stays put (fin_advance would return it): skipped for one vehicle
            if has_stern and (batched or ds != ds_cmd):
                ds = fin_advance(ds, ds_cmd, limit, max_move, lag, xp)
            if has_rudder and (batched or dr != rudder):
                dr = fin_advance(dr, rudder, limit, max_move, lag, xp)
            if has_thrust:
                thrust, integral = speed_hold(u_rel, speed, integral, dt, xuu, kp, ki,
                                              thrust_max, xp)
                prop = propeller_roll_torque(thrust, kprop, xprop)
            u = [ds, dr, thrust, prop, tau_ideal, cn, ce, cd, heave]  # SIGNALS order
            if idx is not None:
                u = [u[i] for i in idx]
            x = integrate(f, x, u, c, dt)
        if fins_from_torque:
            # beyond the fins' authority: the angle the torque needs at the last step
            if not n:
                ds_cmd = stern_plane_for_torque(pitch_torque, surge(x, current, xp), muu,
                                                floor, xp)
            clip_tau = abs(ds_cmd) > limit
        self._steps += n
        self._x, self._u = x, u
        self._ds, self._dr, self._speed_int = ds, dr, integral
        self._xd = None
        if batched:
            shape = (self.n or 0,)
            flags = [v if isinstance(v, np.ndarray) else np.zeros(shape, dtype=bool)
                     for v in (clip_tau, clip_ds, clip_dr, clip_speed)]
            return StepResult(np.all(np.isfinite(x), axis=0), CommandClip(*flags), applied)
        if clip_tau or clip_ds or clip_dr or clip_speed:
            clipped = CommandClip(bool(clip_tau), bool(clip_ds), bool(clip_dr),
                                  bool(clip_speed))
        else:
            clipped = _NO_CLIP
        return StepResult(all(map(math.isfinite, x)), clipped, applied)

    # -- outputs ----------------------------------------------------------------------
    def _derivative(self) -> list[Any]:
        """Return the x' entries at the current state and held input (once per state)."""
        if self._xd is None:
            self._xd = self._f(self._x, self._u, self._c)
        return self._xd

    def derivative(self) -> np.ndarray:
        """Return x' (k,) or (k, n) at the current state with the held input."""
        xd = self._derivative()
        return np.array(xd, dtype=float) if not self.batched else stack_rows(xd)

    def achieved_pitch_torque(self) -> Any:
        """Pitch moment the actuators make now (ideal torque + fin moment), N m."""
        return self.model.achieved_pitch_torque(self._x, self._u, self.params, self.xp)

    def measure(self) -> Measurement:
        """Measurement at the current time (noisy when ``noise_enabled``)."""
        xp = self.xp
        out = self.model.outputs(self._x, self._derivative(), self.params, xp)
        eta = np.array(out.eta, dtype=float)
        nu = np.array(out.nu, dtype=float)
        nu_dot = np.array(out.nu_dot, dtype=float)
        z_dot: Any = out.z_dot
        if self._noise is not None:
            bank = self._noise
            d = bank.next()
            eta = eta + bank.eta_std * d[0:6]
            nu = nu + bank.nu_std * d[6:12]
            z_dot = z_dot + bank.depth_rate_std * d[12]
            nu_dot = nu_dot + bank.acceleration_std * d[13:19]
        if not self.batched:
            return Measurement(self.t, eta, nu, float(z_dot), nu_dot, self._ds, self._dr,
                               self.achieved_pitch_torque())
        own = self._own
        return Measurement(self.t, eta, nu, own(z_dot), nu_dot, own(self._ds), own(self._dr),
                           own(self.achieved_pitch_torque()))

    def _own(self, value: Any) -> Any:
        """Return a batch output the caller owns: a new (n,) float array."""
        return np.array(np.broadcast_to(value, (self.n or 0,)), dtype=float)

    def truth(self) -> dict[str, Any]:
        """
        Noise-free quantities for reports and tests.

        Keys: ``t``; ``f_q``, ``b`` and ``b_inv_f_q`` of the paper's ``q' = f_q + b tau``
        (rad/s^2, 1/(kg m^2), N m) with tau the achieved pitch moment; ``tau`` (N m);
        ``q_dot`` (rad/s^2); ``z_dot`` (m/s); ``dfz`` (m/s); ``thrust`` (N; NaN for a
        model without a propeller). Floats, or (n,) arrays for a batch.
        """
        xd = self._derivative()
        terms = self.model.split_pitch(xd[self._iq], self._x, self._u, self.params,
                                       self.xp)
        names = self.model.input_names
        thrust = self._u[names.index('thrust')] if 'thrust' in names else math.nan
        out = {'f_q': terms.f_q, 'b': terms.b, 'b_inv_f_q': terms.b_inv_f_q,
               'tau': terms.tau, 'q_dot': xd[self._iq], 'z_dot': xd[self._iz],
               'dfz': heave_disturbance(self._x[self._iz], self._heave), 'thrust': thrust}
        if self.batched:
            out = {k: self._own(v) for k, v in out.items()}
        return {'t': self.t, **out}

"""
The simulated vehicle: REMUS 100 model + actuators + disturbances at a fixed RK4 step.

``Plant.step(duration, cmd)`` holds an :class:`ActuatorCommand` (zero-order hold) for
``round(duration / dt)`` physics steps. Per physics step the actuator states (fin angles,
speed-hold integral) advance once and are held over one fused RK4 step of the model.
"""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from auv_dive_sim.actuators import (fin_pitch_moment, fin_step, propeller_roll_torque,
                                    speed_hold, stern_plane_for_torque)
from auv_dive_sim.disturbances import SensorNoise, heave_disturbance
from auv_dive_core.errors import ConfigError
from auv_dive_sim.integrators import rk4_step_list
from auv_dive_core.paths import resolve_config
from auv_dive_core.yaml_file import read_yaml
from auv_dive_sim.remus100 import (Remus100Params, load_params, pitch_terms, rhs_constants,
                                   rhs_list)

__all__ = ['ActuatorCommand', 'Measurement', 'Plant', 'SimConfig', 'ACTUATOR_MODES']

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
        positive = ('dt', 'fin_limit', 'fin_rate_limit', 'fin_speed_floor', 'thrust_max')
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
    ``rudder`` (rad), ``speed`` surge set-point through the water (m/s).
    """

    pitch_torque: float | None = None
    stern_plane: float | None = None
    rudder: float = 0.0
    speed: float = 1.54


class Measurement(NamedTuple):
    """
    What the vehicle's sensors/navigation give (noisy when noise is enabled).

    ``t`` s; ``eta`` (6,) NED m/rad; ``nu`` (6,) FRD m/s, rad/s over ground; ``z_dot``
    depth rate m/s (includes dfz and current); ``nu_dot`` (6,) body accelerations at the
    current state and held input; ``stern_plane``, ``rudder`` achieved fin angles rad;
    ``pitch_torque`` achieved pitch moment N m (fins' Muu_ds u_r^2 ds, or the ideal torque).
    """

    t: float
    eta: np.ndarray
    nu: np.ndarray
    z_dot: float
    nu_dot: np.ndarray
    stern_plane: float
    rudder: float
    pitch_torque: float


_STATE_KEYS = ('t', 'steps', 'x', 'stern_plane', 'rudder', 'speed_integral', 'u', 'noise')


class Plant:
    """REMUS 100 with actuators and disturbances, integrated by RK4 at ``config.dt``."""

    def __init__(self, vehicle: Remus100Params, config: SimConfig,
                 x0: np.ndarray | None = None) -> None:
        self.vehicle = vehicle
        self.config = config
        if x0 is None:
            x0 = np.array(config.initial_eta + config.initial_nu)
        x0 = np.asarray(x0, dtype=float)
        if x0.shape != (12,) or not np.all(np.isfinite(x0)):
            msg = f'x0 must be a finite array of shape (12,), got {x0!r}'
            raise ValueError(msg)
        self._current = (tuple(config.current_ned) if config.current_enabled
                         else (0.0, 0.0, 0.0))
        self._heave_gain = config.dfz_gain if config.dfz_enabled else 0.0
        c = config
        self._noise = (SensorNoise(c.noise_seed, c.noise_position_std, c.noise_depth_std,
                                   c.noise_attitude_std, c.noise_velocity_std,
                                   c.noise_rate_std, c.noise_depth_rate_std,
                                   c.noise_acceleration_std)
                       if c.noise_enabled else None)
        self._t0 = 0.0
        self._steps = 0
        self._x = x0.tolist()
        self._ds = 0.0
        self._dr = 0.0
        self._speed_int = 0.0
        thrust, _ = self._thrust(self._x, config.speed, 0.0)
        self._u = [0.0, 0.0, thrust,
                   propeller_roll_torque(thrust, vehicle.Kprop, vehicle.Xprop),
                   0.0, *self._current, self._heave_gain]

    # -- state ------------------------------------------------------------------------
    @property
    def t(self) -> float:
        """Simulation time, s."""
        return self._t0 + self._steps * self.config.dt

    @property
    def x(self) -> np.ndarray:
        """Copy of the 12-state (eta, nu)."""
        return np.array(self._x)

    @property
    def inputs(self) -> np.ndarray:
        """Copy of the model input (9,) held over the last step (see remus100.INPUT_NAMES)."""
        return np.array(self._u)

    def get_state(self) -> dict[str, Any]:
        """Everything needed to resume exactly (plain Python values)."""
        return {'t': self._t0, 'steps': self._steps, 'x': list(self._x),
                'stern_plane': self._ds, 'rudder': self._dr,
                'speed_integral': self._speed_int, 'u': list(self._u),
                'noise': None if self._noise is None else self._noise.get_state()}

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore a state from :meth:`get_state`."""
        missing = [k for k in _STATE_KEYS if k not in state]
        if missing:
            msg = f'plant state is missing keys {missing}'
            raise ValueError(msg)
        x = [float(v) for v in state['x']]
        u = [float(v) for v in state['u']]
        if len(x) != 12 or len(u) != len(self._u):
            msg = f'plant state x/u have wrong length: {len(x)}, {len(u)}'
            raise ValueError(msg)
        self._t0 = float(state['t'])
        self._steps = int(state['steps'])
        self._x, self._u = x, u
        self._ds = float(state['stern_plane'])
        self._dr = float(state['rudder'])
        self._speed_int = float(state['speed_integral'])
        if self._noise is not None and state['noise'] is not None:
            self._noise.set_state(state['noise'])

    # -- stepping ---------------------------------------------------------------------
    def _surge_rel(self, x: list[float]) -> float:
        """Surge speed through the water, m/s."""
        cn, ce, cd = self._current
        if cn == 0.0 and ce == 0.0 and cd == 0.0:
            return x[6]
        theta, psi = x[4], x[5]
        cth = math.cos(theta)
        return x[6] - (math.cos(psi) * cth * cn + math.sin(psi) * cth * ce
                       - math.sin(theta) * cd)

    def _thrust(self, x: list[float], u_cmd: float, integral: float) -> tuple[float, float]:
        c = self.config
        return speed_hold(self._surge_rel(x), u_cmd, integral, c.dt, self.vehicle.Xuu,
                          c.speed_kp, c.speed_ki, c.thrust_max)

    def step(self, duration: float, cmd: ActuatorCommand) -> None:
        """
        Hold ``cmd`` for ``round(duration / dt)`` physics steps.

        Raises
        ------
        ValueError
            Non-finite or negative duration, or a non-finite command entry.

        """
        if not math.isfinite(duration) or duration < 0.0:
            msg = f'duration must be finite and >= 0, got {duration}'
            raise ValueError(msg)
        for name in ('pitch_torque', 'stern_plane', 'rudder', 'speed'):
            value = getattr(cmd, name)
            if value is not None and not math.isfinite(value):
                msg = f'cmd.{name} must be finite, got {value}'
                raise ValueError(msg)
        c, p = self.config, self.vehicle
        dt = c.dt
        n = int(round(duration / dt))
        limit, rate, lag = c.fin_limit, c.fin_rate_limit, c.fin_time_constant
        ideal = c.actuator_mode == 'ideal'
        kprop, xprop = p.Kprop, p.Xprop
        cn, ce, cd = self._current
        x, ds, dr, integral = self._x, self._ds, self._dr, self._speed_int
        # Python floats only: a numpy scalar in the command (e.g. a law's np.float64
        # output) would make every operation of the float hot path about 3x slower.
        rudder, speed = float(cmd.rudder), float(cmd.speed)
        stern_plane = None if cmd.stern_plane is None else float(cmd.stern_plane)
        pitch_torque = None if cmd.pitch_torque is None else float(cmd.pitch_torque)
        consts, heave = p.constants, self._heave_gain
        xuu, kp, ki, thrust_max = p.Xuu, c.speed_kp, c.speed_ki, c.thrust_max
        tau_ideal = 0.0
        for _ in range(n):
            u_rel = self._surge_rel(x)
            if stern_plane is not None:
                ds_cmd = stern_plane
            elif pitch_torque is None:
                ds_cmd = 0.0
            elif ideal:
                ds_cmd, tau_ideal = 0.0, pitch_torque
            else:
                ds_cmd = stern_plane_for_torque(pitch_torque, u_rel, p.Muu_ds,
                                                c.fin_speed_floor)
            if ds != ds_cmd:  # a settled fin stays put (fin_step would return it)
                ds = fin_step(ds, ds_cmd, dt, limit, rate, lag)
            if dr != rudder:
                dr = fin_step(dr, rudder, dt, limit, rate, lag)
            thrust, integral = speed_hold(u_rel, speed, integral, dt, xuu, kp, ki, thrust_max)
            u = [ds, dr, thrust, propeller_roll_torque(thrust, kprop, xprop), tau_ideal,
                 cn, ce, cd, heave]
            x = rk4_step_list(rhs_constants, x, u, consts, dt)
            self._steps += 1
            self._u = u
        self._x, self._ds, self._dr, self._speed_int = x, ds, dr, integral
        if not all(math.isfinite(v) for v in x):
            msg = f'simulation diverged at t = {self.t:.3f} s (state {x})'
            raise FloatingPointError(msg)

    # -- outputs ----------------------------------------------------------------------
    def derivative(self) -> np.ndarray:
        """Return x' (12,) at the current state with the held input."""
        return np.array(rhs_list(self._x, self._u, self.vehicle))

    def achieved_pitch_torque(self) -> float:
        """Pitch moment the actuators make now (ideal torque + fin moment), N m."""
        return self._u[4] + fin_pitch_moment(self._ds, self._surge_rel(self._x),
                                             self.vehicle.Muu_ds)

    def measure(self) -> Measurement:
        """Measurement at the current time (noisy when ``noise_enabled``)."""
        xd = self.derivative()
        x = np.array(self._x)
        eta, nu, z_dot, nu_dot = x[:6], x[6:], float(xd[2]), xd[6:]
        if self._noise is not None:
            eta, nu, z_dot, nu_dot = self._noise.apply(eta, nu, z_dot, nu_dot)
        return Measurement(self.t, eta, nu, z_dot, nu_dot, self._ds, self._dr,
                           self.achieved_pitch_torque())

    def truth(self) -> dict[str, float]:
        """
        Noise-free quantities for reports and tests.

        Keys: ``t``; ``f_q``, ``b`` and ``b_inv_f_q`` of the paper's ``q' = f_q + b tau``
        (rad/s^2, 1/(kg m^2), N m) with tau the achieved pitch moment; ``tau`` (N m);
        ``q_dot`` (rad/s^2); ``z_dot`` (m/s); ``dfz`` (m/s); ``thrust`` (N).
        """
        x = np.array(self._x)
        f_q, b, tau = pitch_terms(self.t, x, self._u, self.vehicle)
        xd = self.derivative()
        return {'t': self.t, 'f_q': f_q, 'b': b, 'b_inv_f_q': f_q / b, 'tau': tau,
                'q_dot': float(xd[10]), 'z_dot': float(xd[2]),
                'dfz': heave_disturbance(self._x[2], self._heave_gain),
                'thrust': self._u[2]}

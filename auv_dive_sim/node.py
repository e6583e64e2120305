"""
Simulator node ``auv_dive_simulator``: the REMUS 100 Plant over DDS.

Publishes per control period: ``odom`` (nav_msgs/Odometry, pose in ``odom`` ENU, twist
in ``base_link`` FLU, body velocity over ground, so ``R twist`` gives the depth rate with
the exogenous dfz), ``odom_ned`` (same in ``odom_ned`` / ``base_link_frd``), both with
covariances from the configured sensor noise, ``diving_state`` and ``sim/truth``
(labelled Float64MultiArray), ``fins`` (sensor_msgs/JointState, achieved angles in rad;
the stern plane's ``effort`` is the achieved pitch moment in N m, FRD), ``/clock``
(absolute; optional, ``publish_clock``) and ``/diagnostics`` (absolute, REP 107).

Consumes ``cmd/pitch_torque`` (WrenchStamped, frame ``base_link`` or ``base_link_frd``),
``cmd/fins`` (JointState, direct fin angles), ``cmd/speed`` (Float64, m/s). Torque and
fin commands expire after ``command_timeout`` (the speed set-point holds); see
:class:`CommandArbiter` for which one holds the fins.

* Lockstep (``lockstep: true``): the state at ``t_k`` is published, then the node waits
  for a command stamped ``t_k`` before integrating one ``control_period``. No command
  within ``command_timeout`` (steady clock) -> the period runs with neutral fins, ERROR
  on diagnostics; the run goes on at real-time pace until commands return.
* Several lockstep vehicles in one graph share one time: the clock owner lists the others
  in ``lockstep_peers`` and integrates period ``k`` only once each peer has published its
  state of ``t_k`` (on ``<peer>/odom``); a peer (``publish_clock: false``,
  ``use_sim_time: true``) integrates to ``t_k+1`` only once the shared clock has reached
  it. So no vehicle's state is ever ahead of ``/clock`` and none lags it by more than one
  period. A peer that has not caught up within ``command_timeout`` (``start_timeout``
  before its first state) is no longer waited for until it does (WARN on diagnostics).
* Free-running: period ``k`` is due at ``t0 + k control_period / real_time_factor`` on the
  steady clock (drift-free deadlines, not a periodic timer that accumulates lag); a late
  tick catches up (bounded per callback), a lag beyond ``_MAX_LAG`` s is dropped and
  reported.
"""
from __future__ import annotations

import dataclasses
import math
import sys
import time
from typing import Any, Callable, Mapping, NamedTuple

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.duration import Duration
from rclpy.exceptions import InvalidNamespaceException
from rclpy.node import Node
from rclpy.task import Future
from rclpy.validate_namespace import validate_namespace
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray

from auv_dive_ros import conversions as cv
from auv_dive_ros import contract
from auv_dive_ros.parameters import NodeParam, ParameterSet, undeclared_overrides
from auv_dive_ros.main_loop import StartupError, parse_wait_spec, run_node, wait_key
from auv_dive_core.errors import ConfigError
from auv_dive_sim.plant import ActuatorCommand, Plant, SimConfig

__all__ = ['SimulatorNode', 'NODE_PARAMS', 'CommandArbiter', 'sim_param_specs',
           'odometry_covariances', 'COVARIANCE_FLOOR', 'main']

NODE_NAME = 'auv_dive_simulator'
OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR
_HALF_PI = math.pi / 2
_NS = 1_000_000_000

#: variance added to every diagonal entry of the odometry covariances (SI units squared):
#: a noise-free simulator still reports a positive-definite covariance (zero would read
#: as "unknown" to many consumers).
COVARIANCE_FLOOR = 1e-9
#: a rejected / ignored / clipped command keeps its reason on diagnostics this long, s
REPORT_HOLD = 2.0
#: free-running: periods run per timer callback at most while catching up, so a late
#: simulator recovers at twice the pace instead of in a burst (a free-running controller
#: keeps answering the states, its commands stay within one period of them)
_MAX_CATCHUP = 2
#: clock following: a jump of the shared clock beyond this many periods is integrated at
#: once, only its last state published
_CLOCK_JUMP = 25
#: free-running: a lag beyond this (wall s) is dropped and reported, not caught up
_MAX_LAG = 5.0
#: follow mode: no shared clock message for this long (steady s) is reported as stalled
_CLOCK_STALL = 1.0
#: lockstep clock owner: until every peer has published once, the pending /clock is
#: published again after this long (steady s) without the peers' first state
_CLOCK_NUDGE = 2.0
#: free-running: a tick this many periods late is reported as behind the pace
_BEHIND_PERIODS = 5
#: free-running timers never fire faster than this (a high real_time_factor catches up)
_MIN_TIMER_PERIOD = 0.001
#: names of the ideal-torque and speed set-point limits: SimConfig fields once the plant
#: has them (then declared from SimConfig), else declared here with the same meaning
_TORQUE_LIMIT = 'torque_limit'
_SPEED_MAX = 'speed_max'

# Ranges and units of the SimConfig fields (the core re-checks them in SimConfig).
_SIM_RANGES: dict[str, tuple[float, float, str, bool]] = {
    'dt': (0.0, 0.1, 's', True),
    'fin_limit': (0.0, _HALF_PI, 'rad', True),
    'fin_rate_limit': (0.0, math.inf, 'rad/s', True),
    'fin_time_constant': (0.0, math.inf, 's', False),
    'fin_speed_floor': (0.0, math.inf, 'm/s', True),
    'speed': (-5.0, 5.0, 'm/s', False),
    'speed_kp': (0.0, math.inf, 'N s/m', False),
    'speed_ki': (0.0, math.inf, 'N/m', False),
    'thrust_max': (0.0, math.inf, 'N', True),
    'dfz_gain': (-math.inf, math.inf, '1/s', False),
    'noise_seed': (0, 2**31 - 1, '', False),
    _TORQUE_LIMIT: (0.0, math.inf, 'N m', True),
    _SPEED_MAX: (0.0, 5.0, 'm/s', True),
}

NODE_PARAMS = (
    NodeParam('lockstep', False, bool, 'advance one control period only after the command '
              'stamped with the published state arrived (deterministic, faster than real '
              'time)', read_only=True),
    NodeParam('control_period', 0.02, float, 'period of state publication and command hold; '
              'a multiple of dt', 0.0, 10.0, 's', True, read_only=True),
    NodeParam('command_timeout', 0.5, float, 'a command (torque, fins, speed) older than '
              'this (steady clock) no longer holds the actuators: neutral fins, reported '
              'on diagnostics', 0.0, 3600.0, 's', True),
    NodeParam('duration', 0.0, float, 'simulated time at which the run ends (0 = until shut '
              'down; following a shared clock: that clock\'s time); live: a value at or '
              'below the current time ends the run at once', 0.0, 1e7, 's'),
    NodeParam('exit_at_end', False, bool, 'shut the node down once duration is reached'),
    NodeParam('real_time_factor', 1.0, float, 'free-running pace: simulated s per wall s; '
              'live (the pace restarts from the current period)', 0.0, 1000.0, '', True),
    NodeParam('wait_for_subscribers', ['odom'], tuple, "before the first state wait until "
              "these publishers are matched: 'topic' or 'topic:count'", read_only=True),
    NodeParam('start_timeout', 20.0, float, 'give up waiting for subscribers after this',
              0.0, 3600.0, 's'),
    NodeParam('publish_clock', True, bool, 'publish /clock (false: another simulator or an '
              'external source owns the shared clock)', read_only=True),
    NodeParam('lockstep_peers', [''], tuple, "lockstep clock owner: namespaces of the other "
              "vehicles' lockstep simulators (e.g. ['/auv2']); a period is integrated only "
              "once each has published its state of the current time ([''] = none)",
              read_only=True),
    NodeParam('hardware_id', '', str, "REP 107 hardware_id on /diagnostics ('' = the "
              "node's name with its namespace, e.g. auv1/auv_dive_simulator)",
              read_only=True),
) + tuple(spec for spec in (
    NodeParam(_TORQUE_LIMIT, 100.0, float, 'ideal-torque actuator limit (both directions); '
              'a larger command is clipped and reported', 0.0, math.inf, 'N m', True,
              read_only=True),
    NodeParam(_SPEED_MAX, 2.5, float, 'largest surge speed set-point (both directions); '
              'cmd/speed beyond it is rejected', 0.0, 5.0, 'm/s', True, read_only=True),
) if spec.name not in SimConfig.field_names())


def lockstep_peers(values: list[str] | tuple[str, ...]) -> tuple[str, ...]:
    """
    Return the absolute namespaces of ``lockstep_peers`` ('' entries dropped).

    ValueError for an invalid ROS namespace or a repeated one.
    """
    peers = tuple('/' + v.strip().strip('/') for v in values if v.strip().strip('/'))
    for ns in peers:
        try:
            validate_namespace(ns)
        except InvalidNamespaceException as exc:
            why = str(exc).splitlines()[0].removeprefix('Invalid namespace: ').rstrip(':')
            msg = f'lockstep_peers: {ns!r} is not a valid namespace ({why})'
            raise ValueError(msg) from None
    if len(set(peers)) != len(peers):
        msg = f'lockstep_peers: a namespace is listed twice in {list(peers)}'
        raise ValueError(msg)
    return peers


def sim_param_specs() -> tuple[NodeParam, ...]:
    """ROS parameter specs of every SimConfig field (name, default, type, range)."""
    doc = SimConfig.__doc__ or ''
    out = []
    for f in dataclasses.fields(SimConfig):
        default: Any = f.default
        lo, hi, unit, excl = _SIM_RANGES.get(f.name, (-math.inf, math.inf, '', False))
        desc = _field_doc(doc, f.name)
        if isinstance(default, bool):
            out.append(NodeParam(f.name, default, bool, desc, read_only=True))
        elif isinstance(default, int):
            out.append(NodeParam(f.name, default, int, desc, lo, hi, unit, read_only=True))
        elif isinstance(default, float):
            out.append(NodeParam(f.name, default, float, desc, lo, hi, unit, excl,
                                 read_only=True))
        elif isinstance(default, str):
            choices = ('ideal', 'fins') if f.name == 'actuator_mode' else None
            out.append(NodeParam(f.name, default, str, desc, choices=choices,
                                 read_only=True))
        else:
            out.append(NodeParam(f.name, [float(v) for v in default], list, desc,
                                 length=len(default), read_only=True))
    return tuple(out)


def _field_doc(doc: str, name: str) -> str:
    for line in doc.splitlines():
        line = line.strip()
        if line.startswith(f'{name}:'):
            return line[len(name) + 1:].strip() or name
    return f'SimConfig.{name}'


# -- command arbitration (pure: no rclpy) ------------------------------------------------

class Held(NamedTuple):
    """A command value and the steady time (ns) it arrived."""

    value: float
    rx_ns: int


class Arbitration(NamedTuple):
    """What holds the actuators for one period and who commanded it."""

    command: ActuatorCommand
    stern_source: str       # 'fins', 'torque' or 'none'
    rudder_source: str      # 'fins' or 'none'


class CommandArbiter:
    """
    Which command holds the actuators, with limits; no ROS.

    Per joint, the freshest rule: the stern plane follows a direct ``cmd/fins`` angle
    while it is younger than ``timeout_ns``, else a ``cmd/pitch_torque`` younger than
    that, else it goes neutral (source ``'none'``). The rudder follows a fresh direct
    angle, else 0. Out-of-range values are clipped (fin angles to ``fin_limit`` rad, an
    ideal torque to ``torque_limit`` N m) and counted; ``cmd/speed`` outside
    ``[-speed_max, speed_max]`` m/s or non-finite is rejected (the set-point stays).
    """

    def __init__(self, timeout_ns: int, fin_limit: float, torque_limit: float | None,
                 speed_max: float, speed: float) -> None:
        self.timeout_ns = timeout_ns
        self.fin_limit = fin_limit
        self.torque_limit = torque_limit
        self.speed_max = speed_max
        self.speed = speed
        self.torque: Held | None = None
        self.stern: Held | None = None
        self.rudder: Held | None = None
        self.received = 0          # torque and fin commands taken
        self.speed_commands = 0
        self.clipped = 0
        self.rejected = 0

    def _clip(self, value: float, limit: float | None) -> float:
        if limit is not None and abs(value) > limit:
            self.clipped += 1
            return math.copysign(limit, value)
        return value

    def on_torque(self, tau: float, now_ns: int) -> bool:
        """Take a pitch torque (N m, FRD); return True when it was clipped."""
        n = self.clipped
        self.torque = Held(self._clip(tau, self.torque_limit), now_ns)
        self.received += 1
        return self.clipped > n

    def on_fins(self, stern_plane: float | None, rudder: float | None, now_ns: int) -> bool:
        """Take direct fin angles (rad; None = joint not commanded); True when clipped."""
        n = self.clipped
        if stern_plane is not None:
            self.stern = Held(self._clip(stern_plane, self.fin_limit), now_ns)
        if rudder is not None:
            self.rudder = Held(self._clip(rudder, self.fin_limit), now_ns)
        self.received += 1
        return self.clipped > n

    def on_speed(self, speed: float) -> str | None:
        """Take a surge set-point (m/s); return why it was rejected, or None."""
        if not math.isfinite(speed) or abs(speed) > self.speed_max:
            self.rejected += 1
            return (f'cmd/speed must be finite and within +-{self.speed_max} m/s, '
                    f'got {speed}')
        self.speed = float(speed)
        self.speed_commands += 1
        return None

    def _fresh(self, held: Held | None, now_ns: int) -> bool:
        return held is not None and now_ns - held.rx_ns <= self.timeout_ns

    def arbitrate(self, now_ns: int) -> Arbitration:
        """Return the command that holds the actuators at steady time ``now_ns``."""
        stern, tau, source = None, None, 'none'
        if self._fresh(self.stern, now_ns):
            stern, source = self.stern.value, 'fins'     # type: ignore[union-attr]
        elif self._fresh(self.torque, now_ns):
            tau, source = self.torque.value, 'torque'    # type: ignore[union-attr]
        rudder, r_source = 0.0, 'none'
        if self._fresh(self.rudder, now_ns):
            rudder, r_source = self.rudder.value, 'fins'  # type: ignore[union-attr]
        return Arbitration(ActuatorCommand(tau, stern, rudder, self.speed), source, r_source)

    def clear_attitude(self) -> None:
        """Forget the torque and fin commands (lockstep: each period needs its answer)."""
        self.torque = self.stern = self.rudder = None


# -- odometry covariances (pure) ---------------------------------------------------------

def odometry_covariances(config: SimConfig, eta: Any,
                         ned: bool) -> tuple[list[float], list[float]]:
    """
    Pose and twist covariances (6x6 row-major, 36 floats) of the published odometry.

    Pose (in the pose frame: ``odom`` ENU or ``odom_ned``): position variances from
    ``noise_position_std`` (horizontal) and ``noise_depth_std`` (vertical), orientation
    variances from ``noise_attitude_std``. Twist (in the child frame: ``base_link`` FLU or
    ``base_link_frd``): the linear twist is ``(I - a a^T) nu + a z_dot`` with ``a`` the
    body-frame down axis (third row of R(eta)), so its covariance is
    ``s_v^2 (I - a a^T) + s_zd^2 a a^T`` (``noise_velocity_std``,
    ``noise_depth_rate_std``); the angular twist has ``noise_rate_std``. Noise disabled:
    zero. :data:`COVARIANCE_FLOOR` is added to every diagonal entry.
    """
    c = config
    on = c.noise_enabled
    s_pos = c.noise_position_std if on else 0.0
    s_depth = c.noise_depth_std if on else 0.0
    s_att = c.noise_attitude_std if on else 0.0
    s_vel = c.noise_velocity_std if on else 0.0
    s_zd = c.noise_depth_rate_std if on else 0.0
    s_rate = c.noise_rate_std if on else 0.0
    floor = COVARIANCE_FLOOR
    pose = [0.0] * 36
    for i, s in enumerate((s_pos, s_pos, s_depth, s_att, s_att, s_att)):
        pose[7 * i] = s * s + floor
    phi, theta = float(eta[3]), float(eta[4])
    a = (-math.sin(theta), math.cos(theta) * math.sin(phi), math.cos(theta) * math.cos(phi))
    sign = (1.0, 1.0, 1.0) if ned else (1.0, -1.0, -1.0)    # FRD -> FLU: v, w flip
    twist = [0.0] * 36
    dv = s_zd * s_zd - s_vel * s_vel
    for i in range(3):
        for j in range(3):
            v = dv * a[i] * a[j] + (s_vel * s_vel if i == j else 0.0)
            twist[6 * i + j] = v * sign[i] * sign[j]
        twist[7 * i] += floor
        twist[7 * (i + 3)] = s_rate * s_rate + floor
    return pose, twist


class SimulatorNode(Node):
    """The simulator shell around :class:`auv_dive_sim.plant.Plant`."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self.exit_code = 0
        self.done = Future()
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._sim_specs = sim_param_specs()
        self.params = ParameterSet(self, NODE_PARAMS + self._sim_specs,
                                   check_all=self._check, on_change=self._on_params)
        unknown = undeclared_overrides(self)
        if unknown:
            msg = f'unknown parameter(s) {unknown} for {self.get_name()}'
            raise StartupError(msg)
        p = self.params
        try:
            self.config = self._sim_config(p.as_dict())
            vehicle = self.config.load_vehicle()
        except (ConfigError, OSError) as exc:
            raise StartupError(str(exc)) from exc
        self.plant = Plant(vehicle, self.config)
        self.period = p['control_period']
        self.period_ns = round(self.period * 1e9)
        self.lockstep = bool(p['lockstep'])
        self.n_end = self._n_end(p['duration'])
        self.k = 0
        fqn = self.get_fully_qualified_name()
        self.hardware_id = p['hardware_id'] or fqn.lstrip('/')
        self.status_name = f'{fqn.lstrip("/")}: commands'
        torque_limit = (p[_TORQUE_LIMIT] if self.config.actuator_mode == 'ideal' else None)
        self.arbiter = CommandArbiter(round(p['command_timeout'] * 1e9), self.config.fin_limit,
                                      torque_limit, p[_SPEED_MAX], self.config.speed)
        # Run state.
        self.started = False
        self.finished = False
        self.diverged = False
        self._pending_ns: int | None = None     # lockstep: stamp of the state awaiting a command
        self._wait_start_ns = 0
        self._lockstep_timed_out = False
        self._source = 'none'
        self._rudder_source = 'none'
        self.timeouts = 0                      # periods run neutral after commands stopped
        self.ignored_commands = 0
        self.overruns = 0                      # free-running lags dropped
        self._last_ignored_ns: int | None = None
        self._last_rejected_ns: int | None = None
        self._last_clipped_ns: int | None = None
        self._t0_ns = 0                        # free-running: deadline origin ...
        self._k0 = 0                           # ... and the period it counts from
        self._max_lag_ns = 0
        self._pace_ns = self.period_ns / p['real_time_factor']
        self._catchup = _MAX_CATCHUP
        self._last_behind_ns: int | None = None
        self._start_wall = time.time()
        self._start_mono = time.monotonic()
        self._t_first = self._start_mono
        self._health: tuple[Any, ...] = ()
        self._odom_msg, self._odom_ned_msg = Odometry(), Odometry()
        # Publishers (odom first: it is what the controller waits for).
        self._odom_pub = self.create_publisher(Odometry, contract.ODOM, contract.QOS_STATE)
        self._odom_ned_pub = self.create_publisher(Odometry, contract.ODOM_NED, contract.QOS_STATE)
        self._dive_pub = self.create_publisher(Float64MultiArray, contract.DIVING_STATE,
                                               contract.QOS_STATE)
        self._fins_pub = self.create_publisher(JointState, contract.FINS, contract.QOS_STATE)
        self._truth_pub = self.create_publisher(Float64MultiArray, contract.SIM_TRUTH,
                                                contract.QOS_STATE)
        self._clock_pub = (self.create_publisher(ClockMsg, contract.CLOCK, contract.QOS_CLOCK)
                           if p['publish_clock'] else None)
        self._diag_pub = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS,
                                               contract.QOS_DIAGNOSTICS)
        pubs = {contract.ODOM: self._odom_pub, contract.ODOM_NED: self._odom_ned_pub,
                contract.DIVING_STATE: self._dive_pub, contract.FINS: self._fins_pub,
                contract.SIM_TRUTH: self._truth_pub, contract.DIAGNOSTICS: self._diag_pub}
        if self._clock_pub is not None:
            pubs[contract.CLOCK] = self._clock_pub
        self._pubs = {wait_key(name): pub for name, pub in pubs.items()}
        self._need = parse_wait_spec(p['wait_for_subscribers'])
        unknown = [t for t in self._need if t not in self._pubs]
        if unknown:
            msg = f'wait_for_subscribers: the simulator publishes no {unknown}'
            raise StartupError(msg)
        self.create_subscription(WrenchStamped, contract.CMD_PITCH_TORQUE,
                                 self._guard(self._on_torque), contract.QOS_COMMAND)
        self.create_subscription(JointState, contract.CMD_FINS, self._guard(self._on_fins),
                                 contract.QOS_COMMAND)
        self.create_subscription(Float64, contract.CMD_SPEED, self._guard(self._on_speed),
                                 contract.QOS_COMMAND)
        # Not publishing /clock under use_sim_time: step on the shared clock (its owner's).
        self.follow_clock = (self._clock_pub is None
                             and bool(self.get_parameter('use_sim_time').value))
        self.peers = lockstep_peers(p['lockstep_peers'])
        if self.peers and not (self.lockstep and self._clock_pub is not None):
            msg = ('lockstep_peers: only a lockstep simulator that publishes /clock waits '
                   'for peers (lockstep true, publish_clock true)')
            raise StartupError(msg)
        own = self.get_fully_qualified_name().rpartition('/')[0]
        if own in self.peers:
            msg = f'lockstep_peers: {own} is this simulator'
            raise StartupError(msg)
        self._have_command = False   # lockstep: the pending state's command is in hand
        self._peer_stamp: dict[str, int] = {}       # latest state stamp of each peer, ns
        self._peer_lost: set[str] = set()           # peers not waited for until caught up
        self._clock_msg: ClockMsg | None = None      # the last /clock published
        self._nudge_ns = 0                           # when it was last published again
        for ns in self.peers:
            self.create_subscription(Odometry, f'{ns}/{contract.ODOM}',
                                     self._guard(self._peer_state(ns)), contract.QOS_STATE)
        self._clock_ns: int | None = None      # latest shared clock time
        self._episode_t0_ns = 0                # sim time of the episode's first state
        self.episodes = 1
        self._last_jump_ns: int | None = None
        self._clock_rx_ns = 0
        if self.follow_clock:
            self.create_subscription(ClockMsg, contract.CLOCK, self._guard(self._on_clock),
                                     contract.QOS_CLOCK)
        self._start_timer: Any = self.create_timer(0.01, self._guard(self._on_start),
                                                   clock=self._steady)
        self._tick_timer: Any = None
        self._watch_timer: Any = None
        self._make_watchdog(p['command_timeout'])
        self.create_timer(1.0, self._guard(self._heartbeat), clock=self._steady)
        self._update_health(force=True)
        self.get_logger().info(
            f'{"lockstep" if self.lockstep else "free-running"}, control period '
            f'{self.period} s, dt {self.config.dt} s, actuator {self.config.actuator_mode}, '
            f'{"publishing" if self._clock_pub else "not publishing"} {contract.CLOCK}')

    def _guard(self, callback: Callable[..., None]) -> Callable[..., None]:
        """
        Wrap a callback so a context shut down in the middle of it ends quietly.

        ``run_node`` stops on SIGINT/SIGTERM without raising inside callbacks; a context
        shut down by someone else (rclpy's own signal handlers, another thread) while a
        callback publishes makes ``publish`` raise, and the executor would log FATAL and
        a traceback. Such an error after shutdown is dropped; any other error propagates.
        """
        def run(*args: Any) -> None:
            try:
                callback(*args)
            except Exception:
                if self.context.ok():
                    raise
        return run

    # -- parameters -------------------------------------------------------------------
    def _sim_config(self, values: Mapping[str, Any]) -> SimConfig:
        names = SimConfig.field_names()
        return SimConfig.from_dict({k: v for k, v in values.items() if k in names},
                                   source='ROS parameters')

    def _n_end(self, duration: float) -> int | None:
        return round(duration / self.period) if duration > 0 else None

    def _periods_left(self) -> int | None:
        """
        Periods until ``duration`` (None: unlimited).

        ``duration`` is a time on the simulated clock: a simulator following a shared clock
        ends when that clock reaches it, whenever its episode started.
        """
        if self.n_end is None:
            return None
        return self.n_end - self._episode_t0_ns // self.period_ns - self.k

    def _check(self, values: dict[str, Any]) -> str | None:
        try:
            cfg = self._sim_config(values)
            parse_wait_spec(values['wait_for_subscribers'])
            lockstep_peers(values['lockstep_peers'])
        except (ConfigError, ValueError) as exc:
            return str(exc)
        ratio = values['control_period'] / cfg.dt
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            return (f"control_period ({values['control_period']} s) must be a whole "
                    f'multiple of dt ({cfg.dt} s)')
        return None

    def _on_params(self, values: dict[str, Any]) -> None:
        """Apply an accepted live update (raise ValueError to refuse it)."""
        old = self.params.as_dict()
        if values['duration'] != old['duration'] and self.finished:
            msg = 'duration: the run has already finished'
            raise ValueError(msg)
        self.n_end = self._n_end(values['duration'])
        self.arbiter.timeout_ns = round(values['command_timeout'] * 1e9)
        if values['command_timeout'] != old['command_timeout']:
            self._make_watchdog(values['command_timeout'])
        if (values['real_time_factor'] != old['real_time_factor']
                and self._tick_timer is not None):
            self._start_pace(values['real_time_factor'])

    def _make_watchdog(self, command_timeout: float) -> None:
        # fine enough to detect the timeout promptly and, once timed out, to keep the
        # lockstep run going at one control period per period of wall time
        if self._watch_timer is not None:
            self.destroy_timer(self._watch_timer)
        watch = min(0.05, command_timeout / 5.0, self.period)
        self._watch_timer = self.create_timer(watch, self._guard(self._on_watchdog),
                                              clock=self._steady)

    # -- commands ---------------------------------------------------------------------
    def _accept(self, stamp: Any) -> bool:
        """Lockstep: True when a command answers the pending state (else counted)."""
        if not self.lockstep:
            return True
        if self._pending_ns is None or cv.stamp_to_nanoseconds(stamp) != self._pending_ns:
            self.ignored_commands += 1
            self._last_ignored_ns = time.monotonic_ns()
            self.get_logger().warning(
                'ignored a command whose stamp is not the pending state (lockstep)',
                throttle_duration_sec=5.0)
            return False
        return True

    def _rejected(self, topic: str, reason: str) -> None:
        if topic != contract.CMD_SPEED:      # the arbiter counted its own rejection
            self.arbiter.rejected += 1
        self._last_rejected_ns = time.monotonic_ns()
        self.get_logger().warning(f'rejected {topic}: {reason}', throttle_duration_sec=1.0)
        self._update_health()

    def _clipped(self, topic: str) -> None:
        self._last_clipped_ns = time.monotonic_ns()
        self.get_logger().warning(f'clipped {topic} to the actuator limit',
                                  throttle_duration_sec=5.0)

    def _on_torque(self, msg: WrenchStamped) -> None:
        try:
            tau = cv.wrench_to_pitch_torque(msg)
        except cv.ConversionError as exc:
            self._rejected(contract.CMD_PITCH_TORQUE, str(exc))
            return
        if not self._accept(msg.header.stamp):
            return
        if self.arbiter.on_torque(tau, time.monotonic_ns()):
            self._clipped(contract.CMD_PITCH_TORQUE)
        if self.lockstep:
            self._have_command = True
            self._try_advance()

    def _on_fins(self, msg: JointState) -> None:
        try:
            ds, dr = cv.joint_state_to_fins(msg)
        except cv.ConversionError as exc:
            self._rejected(contract.CMD_FINS, str(exc))
            return
        if ds is None and dr is None:
            self._rejected(contract.CMD_FINS, 'no stern_plane or rudder joint')
            return
        if not self._accept(msg.header.stamp):
            return
        if self.arbiter.on_fins(ds, dr, time.monotonic_ns()):
            self._clipped(contract.CMD_FINS)
        if self.lockstep:
            self._have_command = True
            self._try_advance()

    def _on_speed(self, msg: Float64) -> None:
        err = self.arbiter.on_speed(float(msg.data))
        if err:
            self._rejected(contract.CMD_SPEED, err)

    # -- stepping ---------------------------------------------------------------------
    def _on_start(self) -> None:
        # One-shot: the executor may already have queued more calls of this timer.
        if self.started or self.finished:
            return
        if self.follow_clock and self._clock_ns is None:
            return                       # no shared clock yet: nothing to start from
        ready = all(self._pubs[t].get_subscription_count() >= n
                    for t, n in self._need.items()) and self._peers_listen()
        waited = time.monotonic() - self._start_mono
        if not ready and waited < self.params['start_timeout']:
            return
        self.started = True
        self._start_timer.cancel()
        self.destroy_timer(self._start_timer)
        if not ready:
            self.get_logger().warning(f'subscribers {self._need} not all matched after '
                                      f'{waited:.1f} s; starting anyway')
        self._t_first = time.monotonic()
        if self.follow_clock:
            self._begin_episode(self._clock_ns or 0)
        self._publish_state()
        if not self.lockstep and not self.follow_clock and not self.finished:
            self._start_pace(self.params['real_time_factor'])
        self._update_health()

    def _peers_listen(self) -> bool:
        """Whether every lockstep peer will receive the first /clock (its reader matched)."""
        if not self.peers or self._clock_pub is None:
            return True
        readers = self.get_subscriptions_info_by_topic(contract.CLOCK)
        listening = {r.node_namespace for r in readers}
        return (all(ns in listening for ns in self.peers)
                and self._clock_pub.get_subscription_count() >= len(readers))

    def _begin_episode(self, clock_ns: int) -> None:
        """Follow mode: the episode starts at the last period boundary of the clock."""
        t0_ns = clock_ns // self.period_ns * self.period_ns
        self._episode_t0_ns = t0_ns
        state = self.plant.get_state()
        state['t'] = t0_ns / 1e9
        self.plant.set_state(state)

    def _on_clock(self, msg: ClockMsg) -> None:
        """Follow mode: run every period the shared clock has passed."""
        ns = cv.stamp_to_nanoseconds(msg.clock)
        self._clock_ns = ns
        self._clock_rx_ns = time.monotonic_ns()
        if not self.started or self.finished:
            return
        state_ns = self._episode_t0_ns + self.k * self.period_ns
        if ns < state_ns - self.period_ns:
            # The clock's owner restarted: a new episode from its new time, no stale state.
            self.get_logger().warning('the shared clock jumped back: new episode',
                                      throttle_duration_sec=1.0)
            self.plant = Plant(self.plant.vehicle, self.config)
            self.k = 0
            self.episodes += 1
            self.arbiter.clear_attitude()
            self._have_command = False
            self._start_wall = time.time()
            self._last_jump_ns = time.monotonic_ns()
            self._begin_episode(ns)
            self._publish_state()
            self._update_health()
            return
        if self.lockstep:
            self._try_advance()     # a peer: the next period may now be due
            return
        behind = (ns - self._episode_t0_ns) // self.period_ns - self.k
        if behind > _CLOCK_JUMP:
            # A clock jump forward: integrate the gap at once, publish its last state.
            skip = behind - 1
            left = self._periods_left()
            if left is not None:
                skip = max(0, min(skip, left - 1))
            self.overruns += 1
            self._last_behind_ns = time.monotonic_ns()
            arb = self.arbiter.arbitrate(time.monotonic_ns())
            try:
                self.plant.step(skip * self.period, arb.command)
            except (FloatingPointError, ValueError) as exc:
                self.diverged = True
                self.get_logger().error(f'plant stopped: {exc}')
                self._finish(1)
                return
            self.k += skip
            behind = 1
        if behind > 0:
            self._run_periods(behind)

    def _start_pace(self, rtf: float) -> None:
        """Free-running: deadlines from now, period k0 + j due at t0 + j period / rtf."""
        self._t0_ns = time.monotonic_ns()
        self._k0 = self.k
        self._pace_ns = self.period_ns / rtf
        self._max_lag_ns = 0
        if self._tick_timer is not None:
            self._tick_timer.cancel()
            self.destroy_timer(self._tick_timer)
        timer_period = max(self._pace_ns * 1e-9, _MIN_TIMER_PERIOD)
        self._catchup = max(_MAX_CATCHUP, 2 * math.ceil(timer_period * 1e9 / self._pace_ns))
        self._tick_timer = self.create_timer(timer_period, self._guard(self._on_tick),
                                             clock=self._steady)

    def _on_tick(self) -> None:
        """Free-running: run every period whose deadline has passed (deadline-driven)."""
        if self.finished or not self.started:
            return
        now = time.monotonic_ns()
        due = self._k0 + int((now - self._t0_ns) // self._pace_ns)
        behind = due - self.k
        if behind <= 0:
            return
        lag = int(now - (self._t0_ns + (self.k + 1 - self._k0) * self._pace_ns))
        if lag > _MAX_LAG * 1e9:
            # Stalled for seconds (suspended?): catching up would be a burst; drop the lag.
            self.overruns += 1
            self.get_logger().warning(
                f'free-running: {lag * 1e-9:.1f} s behind the real-time pace; lag dropped',
                throttle_duration_sec=5.0)
            self._t0_ns, self._k0 = now, self.k + 1
            behind = 1
        self._max_lag_ns = max(self._max_lag_ns, lag)
        if lag > _BEHIND_PERIODS * self._pace_ns:
            self._last_behind_ns = now
        # Catch up, two periods per callback at most; the timer calls again within a pace.
        self._run_periods(min(behind, self._catchup))

    def _peer_state(self, ns: str) -> Callable[[Odometry], None]:
        def on_state(msg: Odometry) -> None:
            stamp = cv.stamp_to_nanoseconds(msg.header.stamp)
            self._peer_stamp[ns] = stamp
            if ns in self._peer_lost and self._pending_ns is not None \
                    and stamp >= self._pending_ns:
                self._peer_lost.discard(ns)
                self.get_logger().info(f'lockstep peer {ns} caught up; waiting for it again')
                self._update_health()
            self._try_advance()
        return on_state

    def _due(self) -> bool:
        """
        Lockstep: whether the pending period may be integrated as far as time goes.

        A peer: once the shared clock has reached the period's end. The clock owner: once
        every peer not lost has published its state of the pending time; a peer behind
        for longer than ``command_timeout`` (``start_timeout`` before its first state)
        is marked lost (not waited for until it catches up).
        """
        pending = self._pending_ns
        if pending is None:
            return False
        if self.follow_clock:
            return self._clock_ns is not None and self._clock_ns >= pending + self.period_ns
        behind = [ns for ns in self.peers if ns not in self._peer_lost
                  and self._peer_stamp.get(ns, -1) < pending]
        if not behind:
            return True
        waited = (time.monotonic_ns() - self._wait_start_ns) * 1e-9
        lost = [ns for ns in behind if waited > self.params[
            'command_timeout' if ns in self._peer_stamp else 'start_timeout']]
        for ns in lost:
            self._peer_lost.add(ns)
            self.get_logger().warning(
                f'lockstep peer {ns} has not published t = {pending * 1e-9:.3f} s in '
                f'{waited:.1f} s; no longer waiting for it until it catches up')
        if lost:
            self._update_health()
        return len(lost) == len(behind)

    def _nudge_peers(self) -> None:
        """
        Clock owner: publish the pending /clock again while a peer has never published.

        A peer starts on its first /clock. DDS matches the two ends of a topic one after
        the other: this writer can count the peer's reader (``_peers_listen``) before that
        reader knows the writer, and a volatile reader never gets what was published before
        it matched, so the first /clock can be lost and the peer would wait until this
        owner gives up on it (``start_timeout``). Every ``_CLOCK_NUDGE`` s of waiting the
        same time goes out again (a peer takes a time it has as nothing new), until every
        peer not lost has published a state. A bag of such a start holds that first clock
        more than once.
        """
        msg, pending = self._clock_msg, self._pending_ns
        if (msg is None or pending is None or self._clock_pub is None
                or all(ns in self._peer_stamp or ns in self._peer_lost for ns in self.peers)):
            return
        now = time.monotonic_ns()
        if now - max(self._wait_start_ns, self._nudge_ns) < _CLOCK_NUDGE * _NS:
            return
        self._nudge_ns = now
        self._clock_pub.publish(msg)

    def _try_advance(self) -> None:
        """Lockstep: integrate the pending period once its command is in and it is due."""
        if self._have_command and self._due():
            self._advance()

    def _run_periods(self, n: int) -> None:
        """Free-running: integrate ``n`` periods with the arbitrated commands."""
        for _ in range(n):
            if self.finished:
                break
            arb = self.arbiter.arbitrate(time.monotonic_ns())
            self._source, self._rudder_source = arb.stern_source, arb.rudder_source
            if arb.stern_source == 'none' and self.arbiter.received:
                self.timeouts += 1
            self._advance(arb.command)
        self._update_health()

    def _advance(self, command: ActuatorCommand | None = None) -> None:
        """Integrate one control period and publish the state (lockstep: the answer)."""
        if self.finished:
            return
        if command is None:     # lockstep: the command that answered the pending state
            arb = self.arbiter.arbitrate(time.monotonic_ns())
            self._source, self._rudder_source = arb.stern_source, arb.rudder_source
            command = arb.command
            self.arbiter.clear_attitude()
            self._lockstep_timed_out = False
        self._pending_ns = None
        self._have_command = False
        try:
            self.plant.step(self.period, command)
        except (FloatingPointError, ValueError) as exc:
            self.diverged = True
            self.get_logger().error(f'plant stopped: {exc}')
            self._finish(1)
            return
        self.k += 1
        self._publish_state()

    def _on_watchdog(self) -> None:
        if self.finished:
            return
        left = self._periods_left()
        if self.started and left is not None and left <= 0:
            self._finish(0)      # duration lowered live to the current time or below
            return
        if self.lockstep and self.peers:
            self._nudge_peers()
        if self.lockstep and self._have_command:
            self._try_advance()                   # a peer's time-out may make it due
        elif self.lockstep and self._pending_ns is not None:
            waited = (time.monotonic_ns() - self._wait_start_ns) * 1e-9
            limit = self.params['command_timeout']
            if self._lockstep_timed_out:
                limit = min(limit, self.period)   # keep going at real-time pace meanwhile
            if waited > limit and self._due():
                if not self._lockstep_timed_out:
                    self.get_logger().error('command timeout: no command for the pending '
                                            'state; fins neutral')
                self._lockstep_timed_out = True
                self.timeouts += 1
                self.arbiter.clear_attitude()
                self._source, self._rudder_source = 'none', 'none'
                self._advance(ActuatorCommand(None, None, 0.0, self.arbiter.speed))
        self._update_health()

    def _publish_state(self) -> None:
        m = self.plant.measure()
        t = m.t
        stamp = cv.seconds_to_stamp(t)
        if self.lockstep:
            self._pending_ns = cv.stamp_to_nanoseconds(stamp)
            self._wait_start_ns = time.monotonic_ns()
        odom = cv.state_to_odometry(t, m.eta.tolist(), m.nu.tolist(), m.z_dot,
                                    out=self._odom_msg)
        odom.header.stamp = stamp
        odom.pose.covariance, odom.twist.covariance = odometry_covariances(
            self.config, m.eta, ned=False)
        self._odom_pub.publish(odom)   # first: the controller waits for it
        fins = cv.fins_to_joint_state(t, m.stern_plane, m.rudder)
        fins.effort = [float(m.pitch_torque), 0.0]
        fins.header.stamp = stamp
        self._fins_pub.publish(fins)
        if self._clock_pub is not None:
            self._clock_msg = ClockMsg(clock=stamp)
            self._clock_pub.publish(self._clock_msg)
        odom_ned = cv.state_to_odometry(t, m.eta.tolist(), m.nu.tolist(), m.z_dot, ned=True,
                                        out=self._odom_ned_msg)
        odom_ned.header.stamp = stamp
        odom_ned.pose.covariance, odom_ned.twist.covariance = odometry_covariances(
            self.config, m.eta, ned=True)
        self._odom_ned_pub.publish(odom_ned)
        eta, nu = m.eta, m.nu
        self._dive_pub.publish(cv.labelled_array(
            contract.DIVING_STATE_LABELS,
            (t, eta[2], m.z_dot, eta[4], nu[4], eta[3], nu[0], nu[2])))
        tr = self.plant.truth()
        self._truth_pub.publish(cv.labelled_array(
            contract.SIM_TRUTH_LABELS,
            (t, tr['f_q'], tr['b'], tr['b_inv_f_q'], tr['dfz'], tr['tau'])))
        left = self._periods_left()
        if left is not None and left <= 0:
            self._finish(0)

    def _finish(self, code: int) -> None:
        if self.finished:
            return
        self.finished = True
        self._pending_ns = None
        self.exit_code = code
        if self._tick_timer is not None:
            self._tick_timer.cancel()
        wall = time.monotonic() - self._t_first
        self.get_logger().info(f'run finished at t = {self.plant.t:.3f} s '
                               f'({self.k} periods, {self.timeouts} neutral) in {wall:.3f} s '
                               f'wall: real-time factor {self.plant.t / max(wall, 1e-9):.2f}')
        self._update_health()
        if self.params['exit_at_end']:
            for pub in self._pubs.values():
                pub.wait_for_all_acked(Duration(seconds=2.0))
            self.done.set_result(code)

    # -- diagnostics ------------------------------------------------------------------
    def _recent(self, t_ns: int | None, now_ns: int) -> bool:
        return t_ns is not None and now_ns - t_ns <= REPORT_HOLD * 1e9

    def health(self) -> tuple[bytes, str]:
        """Level and reason text (no numbers: they go in the key/values)."""
        now = time.monotonic_ns()
        reasons: list[tuple[bytes, str]] = []
        if self.diverged:
            reasons.append((ERROR, 'plant stopped: non-finite state'))
        elif self.finished:
            reasons.append((OK, 'finished'))
        elif not self.started and self.follow_clock and self._clock_ns is None:
            reasons.append((WARN, 'waiting for the shared clock'))
        elif not self.started:
            reasons.append((WARN, 'waiting for subscribers'))
        elif self._source == 'none' and not self.arbiter.received:
            reasons.append((WARN, 'no command since start; fins neutral'))
        elif self._source == 'none':
            reasons.append((ERROR, 'command timeout; fins neutral'))
        if self.started and not self.finished:
            if self._recent(self._last_rejected_ns, now):
                reasons.append((WARN, 'commands rejected'))
            if self._recent(self._last_ignored_ns, now):
                reasons.append((WARN, 'commands ignored (stamp is not the pending state)'))
            if self._recent(self._last_clipped_ns, now):
                reasons.append((OK, 'commands clipped to the actuator limits'))
            if not self.lockstep and self._recent(self._last_behind_ns, now):
                reasons.append((WARN, 'behind the shared clock' if self.follow_clock
                                else 'behind the real-time pace'))
            if self.follow_clock and now - self._clock_rx_ns > _CLOCK_STALL * 1e9:
                reasons.append((WARN, 'shared clock stalled'))
            if self._recent(self._last_jump_ns, now):
                reasons.append((WARN, 'shared clock jumped back: new episode'))
            if self._peer_lost:
                reasons.append((WARN, 'lockstep peer not stepping; not waited for'))
        if not reasons or all(level == OK for level, _ in reasons) and not self.finished:
            reasons.insert(0, (OK, 'running'))
        level = max(lv for lv, _ in reasons)
        return level, '; '.join(text for _, text in reasons)

    def _values(self) -> dict[str, object]:
        a = self.arbiter
        return {'t': f'{self.plant.t:.3f}', 'periods': self.k, 'lockstep': self.lockstep,
                'active_source': self._source, 'rudder_source': self._rudder_source,
                'fins_neutral': self._source == 'none',
                'commands_received': a.received, 'speed_commands': a.speed_commands,
                'clipped_commands': a.clipped,
                'rejected_commands': a.rejected, 'ignored_commands': self.ignored_commands,
                'command_timeouts': self.timeouts, 'command_timeout': a.timeout_ns * 1e-9,
                'torque_limit': a.torque_limit if a.torque_limit is not None else 'none',
                'speed_setpoint': a.speed, 'real_time_factor': self.params['real_time_factor'],
                'max_lag': f'{self._max_lag_ns * 1e-9:.4f}', 'overruns': self.overruns,
                'publish_clock': self._clock_pub is not None,
                'follow_clock': self.follow_clock, 'episodes': self.episodes,
                'lockstep_peers': ','.join(self.peers),
                'lockstep_peers_lost': ','.join(sorted(self._peer_lost)),
                'episode_start': f'{self._start_wall:.3f}'}

    def _update_health(self, force: bool = False) -> None:
        """Publish /diagnostics when the health state changes (not on every period)."""
        level, message = self.health()
        key = (level, message, self._source, self._rudder_source, self.finished)
        if force or key != self._health:
            self._health = key
            self._publish_diagnostics(level, message)

    def _heartbeat(self) -> None:
        level, message = self.health()
        self._health = (level, message, self._source, self._rudder_source, self.finished)
        self._publish_diagnostics(level, message)

    def _publish_diagnostics(self, level: bytes, message: str) -> None:
        st = cv.diagnostic_status(self.status_name, self.hardware_id, level, message,
                                  self._values())
        self._diag_pub.publish(cv.diagnostic_array(self.plant.t, [st]))


def main(args: list[str] | None = None) -> None:
    """Entry point: ``python -m auv_dive_sim.node --ros-args --params-file f.yaml``."""
    sys.exit(run_node(SimulatorNode, args))


if __name__ == '__main__':
    main()

"""
Simulator node ``auv_dive_simulator``: the REMUS 100 Plant over DDS.

Publishes per control period: ``odom`` (nav_msgs/Odometry, pose in ``odom`` ENU, twist
in ``base_link`` FLU, body velocity over ground, so ``R twist`` gives the depth rate with
the exogenous dfz), ``odom_ned`` (same in ``odom_ned`` / ``base_link_frd``),
``diving_state`` and ``sim/truth`` (labelled Float64MultiArray), ``fins``
(sensor_msgs/JointState, achieved angles in rad; the stern plane's ``effort`` is the
achieved pitch moment in N m, FRD), ``clock``, and ``diagnostics``.

Consumes ``cmd/pitch_torque`` (WrenchStamped, frame ``base_link`` or ``base_link_frd``),
``cmd/fins`` (JointState, a direct fin angle wins over the torque), ``cmd/speed``
(Float64, m/s).

* Lockstep (``lockstep: true``): the state at ``t_k`` is published, then the node waits
  for a command stamped ``t_k`` before integrating one ``control_period``. No command
  within ``command_timeout`` (steady clock) -> the period runs with neutral fins, ERROR
  on diagnostics; the run goes on at real-time pace until commands return.
* Free-running: a steady-clock timer paces one control period per ``control_period /
  real_time_factor`` of wall time, with the latest command; a command older than
  ``command_timeout`` -> neutral fins, ERROR on diagnostics.
"""
from __future__ import annotations

import dataclasses
import math
import sys
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.task import Future
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray

from auv_dive_ros import conversions as cv
from auv_dive_ros import contract
from auv_dive_ros.parameters import NodeParam, ParameterSet, undeclared_overrides
from auv_dive_ros.main_loop import StartupError, parse_wait_spec, run_node
from auv_dive_core.errors import ConfigError
from auv_dive_sim.plant import ActuatorCommand, Plant, SimConfig

__all__ = ['SimulatorNode', 'NODE_PARAMS', 'sim_param_specs', 'main']

NODE_NAME = 'auv_dive_simulator'
OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR
_HALF_PI = math.pi / 2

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
}

NODE_PARAMS = (
    NodeParam('lockstep', False, bool, 'advance one control period only after the command '
              'stamped with the published state arrived (deterministic, faster than real '
              'time)', read_only=True),
    NodeParam('control_period', 0.02, float, 'period of state publication and command hold; '
              'a multiple of dt', 0.0, 10.0, 's', True, read_only=True),
    NodeParam('command_timeout', 0.5, float, 'no command for this long (steady clock) -> '
              'neutral fins, reported on diagnostics', 0.0, 3600.0, 's', True),
    NodeParam('duration', 0.0, float, 'simulated time to run (0 = until shut down)', 0.0,
              1e7, 's'),
    NodeParam('exit_at_end', False, bool, 'shut the node down once duration is reached'),
    NodeParam('real_time_factor', 1.0, float, 'free-running pace: simulated s per wall s',
              0.0, 1000.0, '', True),
    NodeParam('wait_for_subscribers', ['odom'], tuple, "before the first state wait until "
              "these publishers are matched: 'topic' or 'topic:count'", read_only=True),
    NodeParam('start_timeout', 20.0, float, 'give up waiting for subscribers after this',
              0.0, 3600.0, 's'),
)


def sim_param_specs() -> tuple[NodeParam, ...]:
    """ROS parameter specs of every SimConfig field (name, default, type, range)."""
    doc = SimConfig.__doc__ or ''
    out = []
    for f in dataclasses.fields(SimConfig):
        default = f.default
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


class SimulatorNode(Node):
    """The simulator shell around :class:`auv_dive_sim.plant.Plant`."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self.exit_code = 0
        self.done = Future()
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._sim_specs = sim_param_specs()
        self.params = ParameterSet(self, NODE_PARAMS + self._sim_specs,
                                   check_all=self._check)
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
        self.n_end = round(p['duration'] / self.period) if p['duration'] > 0 else None
        self.k = 0
        # Command state.
        self._tau: float | None = None
        self._ds: float | None = None
        self._dr = 0.0
        self._speed = self.config.speed
        self._cmd_rx = None              # steady time of the last command
        self._pending_ns: int | None = None
        self._wait_start = None
        self._timed_out = False
        self.timeouts = 0
        self.ignored_commands = 0
        self.finished = False
        self._level, self._message = WARN, 'waiting for subscribers'
        self._odom_msg, self._odom_ned_msg = Odometry(), Odometry()
        # Publishers (odom first: it is what the controller waits for).
        self._odom_pub = self.create_publisher(Odometry, contract.ODOM, contract.QOS_STATE)
        self._odom_ned_pub = self.create_publisher(Odometry, contract.ODOM_NED, contract.QOS_STATE)
        self._dive_pub = self.create_publisher(Float64MultiArray, contract.DIVING_STATE,
                                               contract.QOS_STATE)
        self._fins_pub = self.create_publisher(JointState, contract.FINS, contract.QOS_STATE)
        self._truth_pub = self.create_publisher(Float64MultiArray, contract.SIM_TRUTH,
                                                contract.QOS_STATE)
        self._clock_pub = self.create_publisher(ClockMsg, contract.CLOCK, contract.QOS_CLOCK)
        self._diag_pub = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS,
                                               contract.QOS_DIAGNOSTICS)
        self._pubs = {contract.ODOM: self._odom_pub, contract.ODOM_NED: self._odom_ned_pub,
                      contract.DIVING_STATE: self._dive_pub, contract.FINS: self._fins_pub,
                      contract.SIM_TRUTH: self._truth_pub,
                      contract.CLOCK.lstrip('/'): self._clock_pub,
                      contract.DIAGNOSTICS.lstrip('/'): self._diag_pub}
        self._need = parse_wait_spec(p['wait_for_subscribers'])
        unknown = [t for t in self._need if t not in self._pubs]
        if unknown:
            msg = f'wait_for_subscribers: the simulator publishes no {unknown}'
            raise StartupError(msg)
        self.create_subscription(WrenchStamped, contract.CMD_PITCH_TORQUE, self._on_torque,
                                 contract.QOS_COMMAND)
        self.create_subscription(JointState, contract.CMD_FINS, self._on_fins,
                                 contract.QOS_COMMAND)
        self.create_subscription(Float64, contract.CMD_SPEED, self._on_speed, contract.QOS_COMMAND)
        self._t_start = time.monotonic()
        self._t_first = self._t_start
        self._start_timer = self.create_timer(0.01, self._on_start, clock=self._steady)
        self._tick_timer = None
        # fine enough to detect the timeout promptly and, once timed out, to keep the
        # lockstep run going at one control period per period of wall time
        watch = min(0.05, p['command_timeout'] / 5.0, self.period)
        self._watch_timer = self.create_timer(watch, self._on_watchdog, clock=self._steady)
        self.create_timer(1.0, self._publish_diagnostics, clock=self._steady)
        self.get_logger().info(
            f'{"lockstep" if self.lockstep else "free-running"}, control period '
            f'{self.period} s, dt {self.config.dt} s, actuator {self.config.actuator_mode}')

    # -- parameters -------------------------------------------------------------------
    def _sim_config(self, values: dict[str, Any]) -> SimConfig:
        names = SimConfig.field_names()
        return SimConfig.from_dict({k: v for k, v in values.items() if k in names},
                                   source='ROS parameters')

    def _check(self, values: dict[str, Any]) -> str | None:
        try:
            cfg = self._sim_config(values)
            parse_wait_spec(values['wait_for_subscribers'])
        except (ConfigError, ValueError) as exc:
            return str(exc)
        ratio = values['control_period'] / cfg.dt
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            return (f"control_period ({values['control_period']} s) must be a whole "
                    f'multiple of dt ({cfg.dt} s)')
        return None

    # -- commands ---------------------------------------------------------------------
    def _accept(self, stamp: Any) -> bool:
        """Lockstep: True when a command answers the pending state."""
        if not self.lockstep:
            self._cmd_rx = self._steady.now()
            return True
        ns = cv.stamp_to_nanoseconds(stamp)
        if self._pending_ns is None or ns != self._pending_ns:
            self.ignored_commands += 1
            return False
        self._cmd_rx = self._steady.now()
        return True

    def _on_torque(self, msg: WrenchStamped) -> None:
        try:
            tau = cv.wrench_to_pitch_torque(msg)
        except cv.ConversionError as exc:
            self.get_logger().warning(f'ignored cmd/pitch_torque: {exc}',
                                      throttle_duration_sec=1.0)
            return
        if self._accept(msg.header.stamp):
            self._tau = tau
            if self.lockstep:
                self._advance()

    def _on_fins(self, msg: JointState) -> None:
        try:
            ds, dr = cv.joint_state_to_fins(msg)
        except cv.ConversionError as exc:
            self.get_logger().warning(f'ignored cmd/fins: {exc}', throttle_duration_sec=1.0)
            return
        if self._accept(msg.header.stamp):
            self._ds = ds
            self._dr = dr if dr is not None else self._dr
            if self.lockstep:
                self._advance()

    def _on_speed(self, msg: Float64) -> None:
        if math.isfinite(msg.data):
            self._speed = float(msg.data)

    # -- stepping ---------------------------------------------------------------------
    def _on_start(self) -> None:
        ready = all(self._pubs[t].get_subscription_count() >= n
                    for t, n in self._need.items())
        waited = time.monotonic() - self._t_start
        if not ready and waited < self.params['start_timeout']:
            return
        if not ready:
            self.get_logger().warning(f'subscribers {self._need} not all matched after '
                                      f'{waited:.1f} s; starting anyway')
        self.destroy_timer(self._start_timer)
        self._set_health(OK, 'running')
        self._t_first = time.monotonic()
        self._publish_state()
        if not self.lockstep:
            pace = self.period / self.params['real_time_factor']
            self._tick_timer = self.create_timer(pace, self._on_tick, clock=self._steady)

    def _command(self, neutral: bool) -> ActuatorCommand:
        if neutral:
            return ActuatorCommand(None, None, 0.0, self._speed)
        return ActuatorCommand(self._tau, self._ds, self._dr, self._speed)

    def _advance(self, neutral: bool = False) -> None:
        """Integrate one control period with the current command and publish the state."""
        if self.finished:
            return
        self._pending_ns = None
        try:
            self.plant.step(self.period, self._command(neutral))
        except FloatingPointError as exc:
            self._set_health(ERROR, f'plant diverged: {exc}')
            self._finish(1)
            return
        self.k += 1
        if not neutral and self._timed_out:
            self._timed_out = False
            self._set_health(OK, 'commands resumed')
        self._publish_state()

    def _on_tick(self) -> None:
        if self.finished:
            return
        stale = (self._cmd_rx is None or (self._steady.now() - self._cmd_rx).nanoseconds
                 > self.params['command_timeout'] * 1e9)
        if stale and self._cmd_rx is not None and not self._timed_out:
            self._timeout('no command for more than '
                          f"{self.params['command_timeout']} s")
        elif not stale and self._timed_out:
            self._timed_out = False
            self._set_health(OK, 'commands resumed')
        self._advance(neutral=stale)

    def _on_watchdog(self) -> None:
        if not self.lockstep or self._pending_ns is None or self.finished:
            return
        waited = (self._steady.now() - self._wait_start).nanoseconds * 1e-9
        limit = self.params['command_timeout']
        if self._timed_out:
            limit = min(limit, self.period)   # keep going at real-time pace meanwhile
        if waited > limit:
            if not self._timed_out:
                self._timeout(f'no command for t = {self._pending_ns * 1e-9:.3f} s within '
                              f'{self.params["command_timeout"]} s')
            self.timeouts += 1
            self._tau, self._ds = None, None
            self._advance(neutral=True)

    def _timeout(self, reason: str) -> None:
        self._timed_out = True
        self.get_logger().error(f'command timeout: {reason}; fins neutral')
        self._set_health(ERROR, f'command timeout: {reason}; fins neutral')

    def _publish_state(self) -> None:
        m = self.plant.measure()
        t = m.t
        stamp = cv.seconds_to_stamp(t)
        ns = cv.stamp_to_nanoseconds(stamp)
        if self.lockstep:
            self._pending_ns = ns
            self._wait_start = self._steady.now()
        odom = cv.state_to_odometry(t, m.eta, m.nu, m.z_dot, out=self._odom_msg)
        odom.header.stamp = stamp
        self._odom_pub.publish(odom)   # first: the controller waits for it
        fins = cv.fins_to_joint_state(t, m.stern_plane, m.rudder)
        fins.effort = [float(m.pitch_torque), 0.0]
        fins.header.stamp = stamp
        self._fins_pub.publish(fins)
        self._clock_pub.publish(ClockMsg(clock=stamp))
        odom_ned = cv.state_to_odometry(t, m.eta, m.nu, m.z_dot, ned=True,
                                        out=self._odom_ned_msg)
        odom_ned.header.stamp = stamp
        self._odom_ned_pub.publish(odom_ned)
        eta, nu = m.eta, m.nu
        self._dive_pub.publish(cv.labelled_array(
            contract.DIVING_STATE_LABELS,
            (t, eta[2], m.z_dot, eta[4], nu[4], eta[3], nu[0], nu[2])))
        tr = self.plant.truth()
        self._truth_pub.publish(cv.labelled_array(
            contract.SIM_TRUTH_LABELS,
            (t, tr['f_q'], tr['b'], tr['b_inv_f_q'], tr['dfz'], tr['tau'])))
        if self.n_end is not None and self.k >= self.n_end:
            self._set_health(OK, f'finished: {t:.3f} s simulated')
            self._finish(0)

    def _finish(self, code: int) -> None:
        self.finished = True
        self._pending_ns = None
        self.exit_code = code
        wall = time.monotonic() - self._t_first
        self.get_logger().info(f'run finished at t = {self.plant.t:.3f} s '
                               f'({self.k} periods, {self.timeouts} timed out) in {wall:.3f} s '
                               f'wall: real-time factor {self.plant.t / max(wall, 1e-9):.2f}')
        if self.params['exit_at_end']:
            for pub in self._pubs.values():
                pub.wait_for_all_acked(Duration(seconds=2.0))
            self.done.set_result(code)

    # -- diagnostics ------------------------------------------------------------------
    def _set_health(self, level: bytes, message: str) -> None:
        changed = (level, message) != (self._level, self._message)
        self._level, self._message = level, message
        if changed:
            self._publish_diagnostics()

    def _publish_diagnostics(self) -> None:
        values = {'t': f'{self.plant.t:.3f}', 'periods': self.k, 'lockstep': self.lockstep,
                  'command_timeouts': self.timeouts, 'ignored_commands': self.ignored_commands,
                  'fins_neutral': self._timed_out}
        st = cv.diagnostic_status(f'{NODE_NAME}: commands', NODE_NAME, self._level,
                                  self._message, values)
        self._diag_pub.publish(cv.diagnostic_array(self.plant.t, [st]))


def main(args: list[str] | None = None) -> None:
    """Entry point: ``python -m auv_dive_sim.node --ros-args --params-file f.yaml``."""
    sys.exit(run_node(SimulatorNode, args))


if __name__ == '__main__':
    main()

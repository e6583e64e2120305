"""
Controller node ``auv_dive_controller``: the controller runtime over DDS (a thin shell).

Consumes ``odom`` (nav_msgs/Odometry; ENU/FLU or NED/FRD by frame id, twist over ground,
as a vehicle's navigation filter publishes it), ``reference/depth`` (std_msgs/Float64,
m) and, with ``use_achieved_torque``, ``sim/truth``; publishes ``cmd/pitch_torque``
(WrenchStamped), ``controller/internals`` (labelled Float64MultiArray) and ``/diagnostics``
(REP-107: status ``<node>: depth control``, hardware_id the node's namespaced name).

Everything between "a state arrived" and "a command leaves" is
:class:`auv_dive_control.runtime.ControllerRuntime` (supervisor, safe state, reference,
step schedule, health); this module converts messages and calls it:

* lockstep (``lockstep: true``): each state is answered at once, the command stamped with
  the state's stamp (a rejected state is answered too: zero torque, or the held command
  for a repeated stamp), so the simulator never waits for a timeout;
* free-running: the odom callback only stores (the latest wins; the reader queue is 5
  deep so a flood cannot build a backlog), a timer at ``rate_hz`` on ROS time (sim time
  with ``use_sim_time``) commands: one law step per new state, the held command on a tick
  without one, zero torque in the safe state;
* health on ``/diagnostics`` at once on a change (at most 5 changes/s), else 1 Hz;
* every parameter applies live or is read-only (``ros2 param describe`` says which).

Two nodes: :class:`ControllerNode` (plain, active at once) and
:class:`LifecycleControllerNode` (``rclpy.lifecycle`` managed node, ``--lifecycle`` or
the ``controller_lifecycle`` entry point): configure creates the runtime and the
subscriptions, activate engages bumplessly (reference and filters from the current
state), deactivate commands neutral once and stops publishing, cleanup/shutdown
destroy everything.

Executor: SingleThreadedExecutor (see :func:`main`).
"""
from __future__ import annotations

import sys
import time
from typing import Any, Mapping

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.executors import SingleThreadedExecutor
from rclpy.experimental.events_executor import EventsExecutor
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.task import Future
from std_msgs.msg import Float64, Float64MultiArray

from auv_dive_control.errors import ParameterError
from auv_dive_control.health import DiagnosticsGate
from auv_dive_control.laws import law_names, make_controller, update_params
from auv_dive_control.params import NODE_NAME, schema, validate
from auv_dive_control.runtime import Command, ControllerRuntime
from auv_dive_control.runtime_config import RUNTIME_PARAMS, RuntimeConfig
from auv_dive_control.state import VehicleState
from auv_dive_control.supervisor import SequenceTracker
from auv_dive_ros import contract
from auv_dive_ros import conversions as cv
from auv_dive_ros.main_loop import StartupError, parse_wait_spec, run_node
from auv_dive_ros.parameters import NodeParam, ParameterSet, undeclared_overrides

__all__ = ['ControllerNode', 'LifecycleControllerNode', 'NODE_PARAMS', 'main',
           'main_lifecycle']

_NS = 1_000_000_000
_LEVEL = {0: DiagnosticStatus.OK, 1: DiagnosticStatus.WARN, 2: DiagnosticStatus.ERROR}
_FREE_RUNNING_DEPTH = 5       # odom reader queue when free-running: the latest wins
_WATCHDOG = 0.1               # s (steady): staleness, no-clock and deferred diagnostics
# rclpy's constructors are untyped: called through Any so mypy's strict checks pass.
_Future: Any = Future
_QoSProfile: Any = QoSProfile
_Clock: Any = Clock

# Node-level parameters that are not the runtime's (those come from RUNTIME_PARAMS).
_SHELL_PARAMS = (
    NodeParam('state_reliability', 'reliable', str, "QoS reliability of the odom "
              "subscription: 'reliable' (every sample; lockstep needs it) or 'best_effort' "
              "(also matches a navigation filter that publishes sensor-data QoS)",
              choices=('reliable', 'best_effort'), read_only=True),
    NodeParam('torque_frame', contract.FRAME_BASE_LINK, str, 'frame of cmd/pitch_torque '
              '(base_link: FLU, torque.y = -tau; base_link_frd: torque.y = tau)',
              choices=(contract.FRAME_BASE_LINK, contract.FRAME_BASE_LINK_FRD)),
    NodeParam('wait_for_subscribers', [''], tuple, "at start, wait until these publishers "
              "are matched: 'topic' or 'topic:count' (e.g. the recorder's; '' = none)",
              read_only=True),
    NodeParam('start_timeout', 20.0, float, 'give up waiting for subscribers after this',
              0.0, 3600.0, 's', read_only=True),
)
#: every node-level parameter (runtime + shell); the law's come from params.schema
NODE_PARAMS = tuple(RUNTIME_PARAMS) + _SHELL_PARAMS


def _differs(a: Any, b: Any) -> bool:
    if isinstance(a, (list, tuple)) or isinstance(b, (list, tuple)):
        return list(a or []) != list(b or [])
    return bool(a != b)


def _stamp(ns: int) -> Time:
    return Time(sec=ns // _NS, nanosec=ns % _NS)


def _sequence(info: Any) -> int | None:
    """Return the writer's publication sequence number from a MessageInfo dict (or None)."""
    try:
        seq = info['publication_sequence_number']
    except (KeyError, TypeError):
        return None
    return int(seq) if isinstance(seq, int) else None


class _ControllerShell:
    """The shell shared by the plain and the managed node (mixed into an rclpy Node)."""

    runtime: ControllerRuntime | None

    # -- set-up -----------------------------------------------------------------------
    def _setup(self) -> None:
        node: Any = self
        self.exit_code = 0
        self.done = _Future()
        self.runtime = None
        self._tick_timer: Any = None
        self._tick_gen = 0
        self._truth_sub: Any = None
        self._shell_subs: list[Any] = []
        self._shell_timers: list[Any] = []
        self._shell_pubs: dict[str, Any] = {}
        self._gate = DiagnosticsGate()
        self._writers = SequenceTracker()
        law_spec = schema('robust')[0]
        law_param = NodeParam(law_spec.name, law_spec.default, str, law_spec.description,
                              choices=law_names(), read_only=True)
        self.node_params = ParameterSet(node, (law_param,) + NODE_PARAMS,
                                        check_all=self._check_node, on_change=self._apply_node)
        self.law = self.node_params['law']
        self.law_params = ParameterSet(node, schema(self.law)[1:], check_all=self._check_law,
                                       on_change=self._apply_law)
        unknown = undeclared_overrides(node)
        if unknown:
            msg = f'unknown parameter(s) {unknown} for {node.get_name()}'
            raise StartupError(msg)
        try:
            self._law_checked = validate(self._law_values(self.law_params.as_dict()),
                                         strict_types=True)
            self._config = RuntimeConfig.from_values(self.node_params.as_dict())
            self.lockstep = self._config.lockstep
        except ParameterError as exc:
            raise StartupError(str(exc)) from exc
        fqn = node.get_fully_qualified_name()
        self._hardware_id = fqn.lstrip('/')
        self._status_name = f'{self._hardware_id}: depth control'
        self._use_sim_time = bool(node.get_parameter('use_sim_time').value)

    def _make_runtime(self, active: bool = True) -> ControllerRuntime:
        law = make_controller(validate(self._law_values(self.law_params.as_dict()),
                                       strict_types=True))
        return ControllerRuntime(law, self._config, log=self._log, active=active)

    def _log(self, level: str, text: str) -> None:
        """Runtime log sink (its lines are per change and throttled already).

        One call site per severity: rclpy refuses one site logging at two severities.
        """
        node: Any = self
        logger = node.get_logger()
        if level == 'error':
            logger.error(text)
        elif level == 'warn':
            logger.warning(text)
        elif level == 'info':
            logger.info(text)
        else:
            logger.debug(text)

    def _create_io(self, lifecycle: bool) -> None:
        """Create publishers, wait for subscribers, then subscriptions and timers."""
        node: Any = self
        p = self.node_params
        make_pub = node.create_lifecycle_publisher if lifecycle else node.create_publisher
        self._cmd_pub = make_pub(WrenchStamped, contract.CMD_PITCH_TORQUE, contract.QOS_COMMAND)
        self._int_pub = make_pub(Float64MultiArray, contract.CONTROLLER_INTERNALS,
                                 contract.QOS_INTERNALS)
        self._diag_pub = node.create_publisher(DiagnosticArray, contract.DIAGNOSTICS,
                                               contract.QOS_DIAGNOSTICS)
        self._shell_pubs = {contract.CMD_PITCH_TORQUE: self._cmd_pub,
                            contract.CONTROLLER_INTERNALS: self._int_pub,
                            contract.DIAGNOSTICS.lstrip('/'): self._diag_pub}
        self._wait_for(parse_wait_spec(p['wait_for_subscribers']), p['start_timeout'])
        base = (contract.QOS_STATE if p['state_reliability'] == 'reliable'
                else contract.QOS_STATE_BEST_EFFORT)
        qos = base if self._config.lockstep else _QoSProfile(
            history=base.history, depth=_FREE_RUNNING_DEPTH, reliability=base.reliability,
            durability=base.durability)
        self._shell_subs = [
            # lockstep runs on the EventsExecutor, which fails with MessageInfo callbacks
            node.create_subscription(Odometry, contract.ODOM, self._on_state_plain
                                     if self.lockstep else self._on_state, qos),
            node.create_subscription(Float64, contract.REFERENCE_DEPTH, self._on_reference,
                                     contract.QOS_REFERENCE)]
        self._set_truth_subscription(self._config.use_achieved_torque)
        self._set_tick_timer()
        steady = _Clock(clock_type=ClockType.STEADY_TIME)
        self._shell_timers = [node.create_timer(_WATCHDOG, self._on_watchdog, clock=steady)]
        node.get_logger().info(
            f'law {self.law}, {"lockstep" if self._config.lockstep else "timer"} at '
            f'{self._config.rate_hz} Hz, reference {self._config.reference_mode}')

    def _destroy_io(self) -> None:
        node: Any = self
        self._tick_gen += 1
        for t in self._shell_timers + ([self._tick_timer] if self._tick_timer else []):
            node.destroy_timer(t)
        for s in self._shell_subs + ([self._truth_sub] if self._truth_sub else []):
            node.destroy_subscription(s)
        for name, pub in self._shell_pubs.items():
            if hasattr(node, 'destroy_lifecycle_publisher') and name != 'diagnostics':
                node.destroy_lifecycle_publisher(pub)
            else:
                node.destroy_publisher(pub)
        self._shell_timers, self._shell_subs, self._shell_pubs = [], [], {}
        self._tick_timer = self._truth_sub = None

    def _set_tick_timer(self) -> None:
        """(Re)create the free-running tick timer; a stale callback is ignored by its gen."""
        node: Any = self
        self._tick_gen += 1
        if self._tick_timer is not None:
            node.destroy_timer(self._tick_timer)
            self._tick_timer = None
        if self._config.lockstep:
            return
        gen = self._tick_gen
        self._tick_timer = node.create_timer(self._config.period,
                                             lambda: self._on_tick(gen))

    def _set_truth_subscription(self, on: bool) -> None:
        node: Any = self
        if on and self._truth_sub is None:
            self._truth_sub = node.create_subscription(Float64MultiArray, contract.SIM_TRUTH,
                                                       self._on_truth, contract.QOS_STATE)
        elif not on and self._truth_sub is not None:
            node.destroy_subscription(self._truth_sub)
            self._truth_sub = None

    def _wait_for(self, need: dict[str, int], timeout: float) -> None:
        node: Any = self
        unknown = [t for t in need if t not in self._shell_pubs]
        if unknown:
            msg = f'wait_for_subscribers: the controller publishes no {unknown}'
            raise StartupError(msg)
        t_end = time.monotonic() + timeout
        while need and time.monotonic() < t_end:
            if all(self._shell_pubs[t].get_subscription_count() >= n for t, n in need.items()):
                return
            time.sleep(0.01)
        if need:
            node.get_logger().warning(f'start: subscribers {need} not all matched after '
                                      f'{timeout} s; starting anyway')

    # -- parameters -------------------------------------------------------------------
    @staticmethod
    def _check_node(values: dict[str, Any]) -> str | None:
        try:
            parse_wait_spec(values.get('wait_for_subscribers', []))
            RuntimeConfig.from_values(values)
        except (ValueError, ParameterError) as exc:
            return str(exc)
        return None

    def _apply_node(self, values: dict[str, Any]) -> None:
        """Apply a live node-parameter update (raising ValueError refuses it)."""
        new = RuntimeConfig.from_values(values, self._config)
        old = self._config
        if self.runtime is not None:
            self.runtime.configure(new)
        self._config = new
        if self.runtime is not None:
            if new.rate_hz != old.rate_hz:
                self._set_tick_timer()
            if new.use_achieved_torque != old.use_achieved_torque:
                self._set_truth_subscription(new.use_achieved_torque)

    def _law_values(self, values: Mapping[str, Any]) -> dict[str, Any]:
        out = {'law': self.law}
        out.update(values)
        return out

    def _check_law(self, values: dict[str, Any]) -> str | None:
        try:
            validate(self._law_values(values), strict_types=True)
        except ParameterError as exc:
            return str(exc)
        return None

    def _apply_law(self, values: dict[str, Any]) -> None:
        node: Any = self
        if self.runtime is None:
            return
        law = self.runtime.law
        current = law.params.as_dict()
        changes = {k: v for k, v in values.items() if _differs(current.get(k), v)}
        if changes:
            update_params(law, changes, strict_types=True)
            node.get_logger().info(f'parameters updated: {changes}')

    # -- callbacks --------------------------------------------------------------------
    def _on_state(self, msg: Odometry, info: Any = None) -> None:
        rt = self.runtime
        if rt is None:
            return
        node: Any = self
        rx = time.monotonic()
        stamp = msg.header.stamp
        ns = stamp.sec * _NS + stamp.nanosec
        try:
            f = cv.odometry_to_state_fields(msg)
            state: VehicleState | None = VehicleState(f.t, f.eta, f.nu, f.z_dot)
            error = ''
        except cv.ConversionError as exc:
            state, error = None, str(exc)
        source = self._writers.track(_sequence(info), rx) if info is not None else None
        cmd = rt.on_state(ns, state, rx, source, error, node.get_clock().now().nanoseconds)
        if cmd is not None:
            self._publish(cmd, stamp)
        self._diagnostics(rx)

    def _on_state_plain(self, msg: Odometry) -> None:
        self._on_state(msg, None)

    def _on_tick(self, gen: int) -> None:
        rt = self.runtime
        if gen != self._tick_gen or rt is None:
            return          # a callback of a destroyed timer (rate change, cleanup)
        node: Any = self
        now = time.monotonic()
        cmd = rt.on_tick(now, node.get_clock().now().nanoseconds)
        if cmd is not None:
            self._publish(cmd, None)
        self._diagnostics(now)

    def _on_reference(self, msg: Float64) -> None:
        if self.runtime is not None:
            now = time.monotonic()
            self.runtime.on_reference(msg.data, now)
            self._diagnostics(now)

    def _on_truth(self, msg: Float64MultiArray) -> None:
        if self.runtime is None:
            return
        try:
            tau = cv.labelled_array_to_dict(msg).get('tau')
        except cv.ConversionError:
            tau = None
        self.runtime.on_achieved_torque(tau)

    def _on_watchdog(self) -> None:
        rt = self.runtime
        if rt is None:
            return
        node: Any = self
        now = time.monotonic()
        rt.set_clock_ok(not self._use_sim_time or node.get_clock().now().nanoseconds > 0)
        rt.note_publishers(self._shell_subs[0].get_publisher_count(), now)
        rt.check(now)
        self._diagnostics(now)

    # -- output -----------------------------------------------------------------------
    def _publish(self, cmd: Command, stamp: Time | None) -> None:
        msg = cv.pitch_torque_to_wrench(cmd.tau, 0.0, self.node_params['torque_frame'])
        msg.header.stamp = stamp if stamp is not None else _stamp(cmd.stamp_ns)
        self._cmd_pub.publish(msg)
        if cmd.internals is not None and self.runtime is not None:
            self._int_pub.publish(cv.labelled_array(self.runtime.internal_names,
                                                    cmd.internals.tolist()))

    def _diagnostics(self, now: float, force: bool = False) -> None:
        rt = self.runtime
        if rt is None:
            return
        if not self._gate.due(rt.poll_health(now), now) and not force:
            return
        node: Any = self
        rep = rt.health(now)
        values = dict(rep.values)
        values['reason'] = rep.reason
        st = cv.diagnostic_status(self._status_name, self._hardware_id, _LEVEL[rep.level],
                                  rep.message, values)
        arr = DiagnosticArray(status=[st])
        arr.header.stamp = node.get_clock().now().to_msg()
        self._diag_pub.publish(arr)


class ControllerNode(_ControllerShell, Node):
    """The plain controller node: configured and active from the start."""

    def __init__(self, **kwargs: Any) -> None:
        Node.__init__(self, NODE_NAME, **kwargs)
        self._setup()
        self.runtime = self._make_runtime()
        self._create_io(lifecycle=False)


class LifecycleControllerNode(_ControllerShell, LifecycleNode):
    """The managed controller node (configure, activate, deactivate, cleanup, shutdown)."""

    def __init__(self, **kwargs: Any) -> None:
        LifecycleNode.__init__(self, NODE_NAME, **kwargs)
        self._exit_timer: Any = None
        self._setup()

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Create the runtime (inactive), publishers, subscriptions and timers."""
        try:
            self.runtime = self._make_runtime(active=False)
            self._create_io(lifecycle=True)
        except (StartupError, ParameterError, ValueError) as exc:
            node: Any = self
            node.get_logger().error(f'configure failed: {exc}')
            self.runtime = None
            return TransitionCallbackReturn.FAILURE
        self._diagnostics(time.monotonic(), force=True)
        return super().on_configure(state)

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Engage: bumpless (reference and filters from the current state)."""
        ret = super().on_activate(state)          # enables the lifecycle publishers
        if self.runtime is not None:
            self.runtime.activate()
            self._diagnostics(time.monotonic(), force=True)
        return ret

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Disengage: one neutral command, then nothing is published."""
        self._disengage()
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Destroy the runtime and every publisher, subscription and timer."""
        self._teardown()
        return super().on_cleanup(state)

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Neutral command if active, clean up, and end the process (exit code 0)."""
        self._disengage()
        self._teardown()
        ret = super().on_shutdown(state)
        # End the process once the transition's response is out (a one-shot timer,
        # guarded: the EventsExecutor may run a destroyed timer's queued callback).
        steady = _Clock(clock_type=ClockType.STEADY_TIME)
        self._exit_timer = self.create_timer(0.2, self._exit, clock=steady)
        return ret

    def _exit(self) -> None:
        if self._exit_timer is not None:
            self.destroy_timer(self._exit_timer)
            self._exit_timer = None
        done: Any = self.done
        if not done.done():
            done.set_result(0)

    def _disengage(self) -> None:
        rt = self.runtime
        if rt is not None and rt.active:
            cmd = rt.deactivate(self.get_clock().now().nanoseconds)
            self._publish(cmd, None)
            self._diagnostics(time.monotonic(), force=True)

    def _teardown(self) -> None:
        if self.runtime is not None:
            self._destroy_io()
            self.runtime = None


def _executor(node: Any) -> Any:
    """Return the executor for the node's mode (see :func:`main`)."""
    if node.lockstep:
        return EventsExecutor(context=node.context)
    return SingleThreadedExecutor(context=node.context)


def main(args: list[str] | None = None) -> None:
    """Entry point: ``python -m auv_dive_control.node [--lifecycle] --ros-args ...``.

    Executor per mode. Lockstep: the EventsExecutor, for latency (about half that of the
    SingleThreadedExecutor: the DDS lockstep loop runs 14-17x real time with it, 6.5-8.5x
    with the other, measured on this machine); it spins with
    ``spin_until_future_complete`` (main_loop) so the steady watchdog timer runs; no
    MessageInfo there, so a second publisher is told apart by its stamps (graph count).
    Free-running: the SingleThreadedExecutor: each wait serves ready timers before
    subscriptions, so a flood of odom cannot queue ahead of the control tick (with the
    EventsExecutor's FIFO it starved the timer up to 0.89 s); MessageInfo callbacks
    work (the writer's publication sequence number tells a second publisher apart:
    Jazzy's MessageInfo has no publisher gid); a destroyed timer's queued callback is
    guarded anyway (generation counter).
    """
    argv = list(sys.argv[1:] if args is None else args)
    lifecycle = '--lifecycle' in argv[:argv.index('--ros-args')] if '--ros-args' in argv \
        else '--lifecycle' in argv
    if lifecycle:
        argv.remove('--lifecycle')
    factory = LifecycleControllerNode if lifecycle else ControllerNode
    sys.exit(run_node(factory, [sys.argv[0]] + argv, executor_factory=_executor))


def main_lifecycle(args: list[str] | None = None) -> None:
    """Entry point of the managed node (``controller_lifecycle``)."""
    argv = list(sys.argv[1:] if args is None else args)
    main(['--lifecycle'] + argv)


if __name__ == '__main__':
    main()

"""
Controller node ``auv_dive_controller``: a diving law from auv_dive_control over DDS.

Consumes ``odom`` (nav_msgs/Odometry; ENU/FLU or NED/FRD by frame id, twist over ground,
as a vehicle's navigation filter publishes it) and ``reference/depth``; publishes
``cmd/pitch_torque`` (WrenchStamped), ``controller/internals`` (labelled
Float64MultiArray) and ``diagnostics``.

* Free-running: a timer at ``rate_hz`` on ROS time (sim time with ``use_sim_time``) steps
  the law on the latest state. Lockstep (``lockstep: true``): one step per received
  state, the command stamped with that state's stamp.
* Safety: a state with NaN/Inf or an unknown frame, a stamp that does not increase, or no
  state for ``state_timeout`` (s, steady clock) puts the node in a safe state: zero
  torque, adaptation frozen (``controller.freeze(True)``), ERROR on ``diagnostics`` with
  the reason. The next good state resumes control and unfreezes.
* Parameters: the law's schema (auv_dive_control.params) plus the node's own, each with
  a descriptor, validated in a callback registered before declaring: a bad value in the
  params file stops the node with a message naming the parameter (exit code 1); a bad
  live update is refused and changes nothing. Gains are tunable live.
"""
from __future__ import annotations

import math
import sys
import time
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.task import Future
from std_msgs.msg import Float64, Float64MultiArray

from auv_dive_control.errors import ParameterError
from auv_dive_control.laws import make_controller, update_params
from auv_dive_control.params import LAWS, NODE_NAME, schema, validate
from auv_dive_control.reference import Reference, ReferencePrefilter, SinusoidReference
from auv_dive_control.state import VehicleState
from auv_dive_ros import conversions as cv
from auv_dive_ros import contract
from auv_dive_ros.parameters import NodeParam, ParameterSet, undeclared_overrides
from auv_dive_ros.main_loop import StartupError, parse_wait_spec, run_node

__all__ = ['ControllerNode', 'NODE_PARAMS', 'main']

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR

# Node-level parameters (the law's own come from auv_dive_control.params.schema).
NODE_PARAMS = (
    NodeParam('rate_hz', 50.0, float, 'control rate; the lockstep period is 1/rate_hz',
              0.0, 1000.0, 'Hz', True, read_only=True),
    NodeParam('lockstep', False, bool, 'step once per received state (deterministic, with '
              'the simulator in lockstep) instead of on a timer', read_only=True),
    NodeParam('state_timeout', 0.5, float, 'no state for this long (steady clock) -> safe '
              'state', 0.0, 3600.0, 's', True),
    NodeParam('state_reliability', 'reliable', str, "QoS reliability of the odom "
              "subscription: 'reliable' (every sample; lockstep needs it) or 'best_effort' "
              "(also matches a navigation filter that publishes sensor-data QoS)",
              choices=('reliable', 'best_effort'), read_only=True),
    NodeParam('torque_frame', contract.FRAME_BASE_LINK, str, 'frame of cmd/pitch_torque '
              '(base_link: FLU, torque.y = -tau; base_link_frd: torque.y = tau)',
              choices=(contract.FRAME_BASE_LINK, contract.FRAME_BASE_LINK_FRD)),
    NodeParam('reference.mode', 'sinusoid', str, "'sinusoid' = the paper's z_d = mean + "
              "amplitude sin(omega t) (4.2); 'topic' = reference/depth through the prefilter",
              choices=('sinusoid', 'topic')),
    NodeParam('reference.mean', 10.0, float, 'sinusoid mean depth', -1e4, 1e4, 'm'),
    NodeParam('reference.amplitude', 3.0, float, 'sinusoid amplitude', 0.0, 1e4, 'm'),
    NodeParam('reference.omega', 0.2, float, 'sinusoid angular frequency', 0.0, 100.0,
              'rad/s'),
    NodeParam('reference.prefilter_omega', 0.1, float, 'bandwidth of the third-order '
              'set-point prefilter (topic mode)', 0.0, 100.0, 'rad/s', True),
    NodeParam('use_achieved_torque', False, bool, 'pass the achieved torque from sim/truth '
              '(tau) to saturation-aware adaptation (simulation only)'),
    NodeParam('wait_for_subscribers', [''], tuple, "at start, wait until these publishers "
              "are matched: 'topic' or 'topic:count' (e.g. the recorder's; '' = none)",
              read_only=True),
    NodeParam('start_timeout', 20.0, float, 'give up waiting for subscribers after this',
              0.0, 3600.0, 's'),
)
_NODE_NAMES = {p.name for p in NODE_PARAMS}
_EXTRA_INTERNALS = ('t', 'z_d', 'z_d_dot', 'z_d_ddot', 'tau_cmd', 'safe')


class ControllerNode(Node):
    """The diving controller shell: messages in, law step, messages out."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self.exit_code = 0
        self.done = Future()
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        law_spec = schema('robust')[0]
        law_param = NodeParam(law_spec.name, law_spec.default, str, law_spec.description,
                              choices=LAWS, read_only=True)
        self.node_params = ParameterSet(self, (law_param,) + NODE_PARAMS,
                                        check_all=self._check_node,
                                        on_change=self._apply_node)
        self.law = self.node_params['law']
        self.law_params = ParameterSet(self, schema(self.law)[1:], check_all=self._check_law,
                                       on_change=self._apply_law)
        unknown = undeclared_overrides(self)
        if unknown:
            msg = f'unknown parameter(s) {unknown} for {self.get_name()}'
            raise StartupError(msg)
        try:
            params = validate(self._law_values(self.law_params.as_dict()), strict_types=True)
        except ParameterError as exc:
            raise StartupError(str(exc)) from exc
        self.controller = make_controller(params)
        p = self.node_params
        self.period = 1.0 / p['rate_hz']
        self.lockstep = bool(p['lockstep'])
        self._names = _EXTRA_INTERNALS + tuple(self.controller.internal_names)
        self._sinusoid = SinusoidReference(p['reference.mean'], p['reference.amplitude'],
                                           p['reference.omega'])
        self._prefilter: ReferencePrefilter | None = None
        self._setpoint: float | None = None
        # Health.
        self._fault: str | None = None
        self._level = WARN
        self._message = 'waiting for the first state'
        self._last_ns: int | None = None
        self._last_rx = None
        self._latest: cv.StateFields | None = None
        self._tau_achieved: float | None = None
        self.steps = 0
        self.faults = 0
        # Publishers first, so waiting on them happens before anyone hears us.
        self._cmd_pub = self.create_publisher(WrenchStamped, contract.CMD_PITCH_TORQUE,
                                              contract.QOS_COMMAND)
        self._int_pub = self.create_publisher(Float64MultiArray, contract.CONTROLLER_INTERNALS,
                                              contract.QOS_INTERNALS)
        from diagnostic_msgs.msg import DiagnosticArray
        self._diag_pub = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS,
                                               contract.QOS_DIAGNOSTICS)
        self._wait_for(parse_wait_spec(p['wait_for_subscribers']), p['start_timeout'])
        state_qos = (contract.QOS_STATE if p['state_reliability'] == 'reliable'
                     else contract.QOS_STATE_BEST_EFFORT)
        self.create_subscription(Odometry, contract.ODOM, self._on_state, state_qos)
        self.create_subscription(Float64, contract.REFERENCE_DEPTH, self._on_reference,
                                 contract.QOS_REFERENCE)
        if p['use_achieved_torque']:
            self.create_subscription(Float64MultiArray, contract.SIM_TRUTH, self._on_truth,
                                     contract.QOS_STATE)
        if not self.lockstep:
            self.create_timer(self.period, self._on_tick)
        self.create_timer(min(0.1, p['state_timeout'] / 4.0), self._on_watchdog,
                          clock=self._steady)
        self.create_timer(1.0, self._publish_diagnostics, clock=self._steady)
        self.get_logger().info(
            f'law {self.law}, {"lockstep" if self.lockstep else "timer"} at '
            f'{p["rate_hz"]} Hz, reference {p["reference.mode"]}')

    # -- parameters -------------------------------------------------------------------
    @staticmethod
    def _check_node(values: dict[str, Any]) -> str | None:
        try:
            parse_wait_spec(values.get('wait_for_subscribers', []))
        except ValueError as exc:
            return str(exc)
        return None

    def _apply_node(self, values: dict[str, Any]) -> None:
        self._sinusoid = SinusoidReference(values['reference.mean'],
                                           values['reference.amplitude'],
                                           values['reference.omega'])
        if (self._prefilter is not None
                and values['reference.prefilter_omega'] != self._prefilter.omega):
            old = self._prefilter
            self._prefilter = ReferencePrefilter(values['reference.prefilter_omega'])
            self._prefilter.set_state(old.get_state())

    def _law_values(self, values: dict[str, Any]) -> dict[str, Any]:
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
        current = self.controller.params.as_dict()
        changes = {k: v for k, v in values.items() if _differs(current.get(k), v)}
        if changes:
            update_params(self.controller, changes, strict_types=True)
            self.get_logger().info(f'parameters updated: {changes}')

    # -- graph ------------------------------------------------------------------------
    def _wait_for(self, need: dict[str, int], timeout: float) -> None:
        pubs = {contract.CMD_PITCH_TORQUE: self._cmd_pub,
                contract.CONTROLLER_INTERNALS: self._int_pub,
                contract.DIAGNOSTICS.lstrip('/'): self._diag_pub}
        unknown = [t for t in need if t not in pubs]
        if unknown:
            msg = f'wait_for_subscribers: the controller publishes no {unknown}'
            raise StartupError(msg)
        if not need:
            return
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            if all(pubs[t].get_subscription_count() >= n for t, n in need.items()):
                return
            time.sleep(0.01)
        self.get_logger().warning(f'start: subscribers {need} not all matched after '
                                  f'{timeout} s; starting anyway')

    # -- inputs -----------------------------------------------------------------------
    def _on_reference(self, msg: Float64) -> None:
        if not math.isfinite(msg.data):
            self.get_logger().warning(f'ignored non-finite depth set-point {msg.data}')
            return
        self._setpoint = float(msg.data)

    def _on_truth(self, msg: Float64MultiArray) -> None:
        try:
            tau = cv.labelled_array_to_dict(msg).get('tau')
        except cv.ConversionError:
            return
        self._tau_achieved = tau if tau is not None and math.isfinite(tau) else None

    def _on_state(self, msg: Odometry) -> None:
        try:
            fields = cv.odometry_to_state_fields(msg)
        except cv.ConversionError as exc:
            self._enter_safe(f'bad state: {exc}', msg.header.stamp)
            return
        ns = cv.stamp_to_nanoseconds(msg.header.stamp)
        if self._last_ns is not None and ns <= self._last_ns:
            self._enter_safe(f'state stamp went backwards or repeated: {ns * 1e-9:.9f} s '
                             f'after {self._last_ns * 1e-9:.9f} s', msg.header.stamp)
            return
        self._last_ns = ns
        self._last_rx = self._steady.now()
        self._latest = fields
        if self._fault is not None:
            self._recover()
        elif self._level != OK:
            self._set_health(OK, 'controlling')
        if self.lockstep:
            self._control(fields, msg.header.stamp)

    def _on_tick(self) -> None:
        now = self.get_clock().now().to_msg()
        if self._fault is not None or self._latest is None:
            self._publish_torque(0.0, now)
            return
        self._control(self._latest, now)

    def _on_watchdog(self) -> None:
        if self._last_rx is None or self._fault is not None:
            return
        age = (self._steady.now() - self._last_rx).nanoseconds * 1e-9
        timeout = self.node_params['state_timeout']
        if age > timeout:
            self._enter_safe(f'no state for {age:.2f} s (state_timeout {timeout} s)', None)

    # -- control ----------------------------------------------------------------------
    def _reference(self, t: float, z: float) -> Reference:
        if self.node_params['reference.mode'] == 'sinusoid':
            return self._sinusoid(t)
        if self._prefilter is None:
            self._prefilter = ReferencePrefilter(self.node_params['reference.prefilter_omega'],
                                                 z)
        target = z if self._setpoint is None else self._setpoint
        if self._setpoint is None:
            self._setpoint = z
        return self._prefilter.step(target, self.period)

    def _control(self, f: cv.StateFields, stamp: Any) -> None:
        state = VehicleState(f.t, f.eta, f.nu, f.z_dot, self._tau_achieved)
        ref = self._reference(f.t, float(f.eta[2]))
        tau = self.controller.step(state, ref, self.period)
        internals = self.controller.internals()
        if not math.isfinite(tau) or not np.all(np.isfinite(internals)):
            self.controller.reset()
            self._enter_safe(f'law produced a non-finite output at t = {f.t:.3f} s; '
                             'estimates reset', stamp)
            return
        self.steps += 1
        self._publish_torque(tau, stamp)
        values = [f.t, ref.z_d, ref.z_d_dot, ref.z_d_ddot, tau, 0.0]
        self._int_pub.publish(cv.labelled_array(self._names,
                                                values + internals.tolist()))

    def _publish_torque(self, tau: float, stamp: Any) -> None:
        msg = cv.pitch_torque_to_wrench(tau, 0.0, self.node_params['torque_frame'])
        msg.header.stamp = stamp
        self._cmd_pub.publish(msg)

    # -- safe state -------------------------------------------------------------------
    def _enter_safe(self, reason: str, stamp: Any) -> None:
        if self._fault is None:
            self.faults += 1
            self.controller.freeze(True)
            self.get_logger().error(f'safe state (zero torque, adaptation frozen): {reason}')
        self._fault = reason
        self._set_health(ERROR, f'safe state: {reason}')
        if stamp is not None:
            # Lockstep: answer the state so the simulator does not wait for a timeout.
            self._publish_torque(0.0, stamp)

    def _recover(self) -> None:
        reason = self._fault
        self._fault = None
        self.controller.freeze(False)
        self.get_logger().info(f'good state again; control resumed (was: {reason})')
        self._set_health(OK, f'recovered from: {reason}')

    def _set_health(self, level: bytes, message: str) -> None:
        changed = level != self._level or message != self._message
        self._level, self._message = level, message
        if changed:
            self._publish_diagnostics()

    def _publish_diagnostics(self) -> None:
        values = {'law': self.law, 'lockstep': self.lockstep, 'steps': self.steps,
                  'faults': self.faults, 'frozen': self._fault is not None}
        st = cv.diagnostic_status(f'{NODE_NAME}: health', NODE_NAME, self._level,
                                  self._message, values)
        t = self._last_ns * 1e-9 if self._last_ns is not None else 0.0
        self._diag_pub.publish(cv.diagnostic_array(t, [st]))


def _differs(a: Any, b: Any) -> bool:
    if isinstance(a, (list, tuple)) or isinstance(b, (list, tuple)):
        return list(a or []) != list(b or [])
    return a != b


def main(args: list[str] | None = None) -> None:
    """Entry point: ``python -m auv_dive_control.node --ros-args --params-file f.yaml``."""
    sys.exit(run_node(ControllerNode, args))


if __name__ == '__main__':
    main()

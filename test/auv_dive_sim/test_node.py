"""
Simulator node: the pure helpers, then a real DDS graph for every behaviour.

Parameters, lockstep ticks, frames, command timeout, free-running pace and start-up once,
command arbitration (fin expiry, source, clipping, torque limit, speed range), absolute
/clock and /diagnostics under a namespace, running without /clock, honest health, live
parameters, odometry covariances, restarts after SIGINT / SIGTERM / SIGKILL.
"""
from __future__ import annotations

import math
import re
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray

from auv_dive_ros import conversions as cv
from auv_dive_ros import contract
from auv_dive_sim import frames
from auv_dive_sim import node as sim_node
from auv_dive_sim.node import (COVARIANCE_FLOOR, CommandArbiter, SimulatorNode,
                               odometry_covariances)
from auv_dive_sim.plant import SimConfig
from ros_probe import Probe
from auv_dive_bringup.processes import NodeProcess, start_node

NODE = 'auv_dive_simulator'
STATUS = f'{NODE}: commands'
MS = 1_000_000
_NS_S = 1_000_000_000


def _params(tmp_path: Path, body: str, name: str = 'sim.yaml', key: str = NODE) -> Path:
    path = tmp_path / name
    path.write_text(f'{key}:\n  ros__parameters:\n' + body)
    return path


def _start(config_dir: Path, tmp_path: Path, ros_env: dict, extra: Path,
           ns: str | None = None, log: str = 'sim.log') -> NodeProcess:
    args = ['--params-file', str(config_dir / 'simulator.yaml'), '--params-file', str(extra)]
    if ns:
        args += ['-r', f'__ns:={ns}']
    return start_node('simulator', 'auv_dive_sim.node', args, env=ros_env,
                      log_path=tmp_path / log)


def _statuses(probe: Probe, name: str = STATUS) -> list[Any]:
    return [s for m in probe.messages(contract.DIAGNOSTICS) for s in m.status if s.name == name]


def _values(status: Any) -> dict[str, str]:
    return {kv.key: kv.value for kv in status.values}


def _val(probe: Probe, key: str, name: str = STATUS) -> str:
    """Value of ``key`` in the latest status ``name`` ('' before the first)."""
    st = _last(probe, name)
    return _values(st).get(key, '') if st is not None else ''


def _has(probe: Probe, level: bytes, text: str, name: str = STATUS) -> bool:
    return any(s.level == level and text in s.message for s in _statuses(probe, name))


def _last(probe: Probe, name: str = STATUS) -> Any:
    sts = _statuses(probe, name)
    return sts[-1] if sts else None


def _stamps(probe: Probe, topic: str = contract.ODOM) -> list[int]:
    return [cv.stamp_to_nanoseconds(m.header.stamp) for m in probe.messages(topic)]


def _diag_probe(probe: Probe) -> list:
    return probe.record(contract.DIAGNOSTICS, DiagnosticArray, contract.QOS_DIAGNOSTICS)


# -- pure helpers ------------------------------------------------------------------------

def test_arbiter_fins_expire_per_joint_then_torque_then_neutral() -> None:
    arb = CommandArbiter(timeout_ns=500 * MS, fin_limit=0.25, torque_limit=3.0,
                         speed_max=2.5, speed=1.54)
    cmd = arb.arbitrate(0)
    assert (cmd.stern_source, cmd.rudder_source) == ('none', 'none')
    assert cmd.command.pitch_torque is None and cmd.command.stern_plane is None
    arb.on_torque(1.0, 0)
    arb.on_fins(0.1, None, 100 * MS)
    arb.on_fins(None, -0.05, 300 * MS)
    a = arb.arbitrate(550 * MS)          # fins fresh: they hold the stern plane
    assert (a.stern_source, a.command.stern_plane, a.command.pitch_torque) == ('fins', 0.1, None)
    assert (a.rudder_source, a.command.rudder) == ('fins', -0.05)
    arb.on_torque(2.0, 550 * MS)
    a = arb.arbitrate(700 * MS)          # stern fin command expired (600 ms): torque takes over
    assert (a.stern_source, a.command.pitch_torque, a.command.stern_plane) == ('torque', 2.0,
                                                                               None)
    assert a.rudder_source == 'fins'     # the rudder command is still fresh (300 ms)
    a = arb.arbitrate(1051 * MS)         # everything expired: neutral
    assert (a.stern_source, a.rudder_source, a.command.rudder) == ('none', 'none', 0.0)
    assert a.command.pitch_torque is None and a.command.stern_plane is None
    assert arb.received == 4 and arb.clipped == 0


def test_arbiter_clips_and_rejects() -> None:
    arb = CommandArbiter(500 * MS, 0.25, 3.0, 2.5, 1.54)
    assert arb.on_torque(1e9, 0) and arb.torque is not None and arb.torque.value == 3.0
    assert arb.on_torque(-4.0, 0) and arb.torque.value == -3.0
    assert not arb.on_torque(2.9, 0)
    assert arb.on_fins(1.0, -0.3, 0) and (arb.stern.value, arb.rudder.value) == (0.25, -0.25)
    assert arb.clipped == 4       # one per clipped value
    fins_actuator = CommandArbiter(500 * MS, 0.25, None, 2.5, 1.54)
    assert not fins_actuator.on_torque(50.0, 0)     # the stern-plane limit saturates it
    for bad in (1e6, -2.6, math.nan, math.inf):
        assert 'cmd/speed' in (arb.on_speed(bad) or '')
    assert arb.rejected == 4 and arb.speed == 1.54
    assert arb.on_speed(2.0) is None and arb.speed == 2.0 and arb.speed_commands == 1


def test_covariances_match_monte_carlo_in_both_frames() -> None:
    cfg = SimConfig(noise_enabled=True, noise_position_std=0.2, noise_depth_std=0.03,
                    noise_attitude_std=0.004, noise_velocity_std=0.02,
                    noise_depth_rate_std=0.05, noise_rate_std=0.003)
    eta = np.array([1.0, 2.0, 10.0, 0.3, -0.4, 0.7])
    nu = np.array([1.5, 0.1, -0.05, 0.01, 0.02, -0.03])
    z_dot = 0.2
    rng = np.random.default_rng(1)
    n = 20000
    for ned in (False, True):
        pose, twist = odometry_covariances(cfg, eta, ned)
        p = np.array(pose).reshape(6, 6)
        np.testing.assert_allclose(np.diag(p), np.array([0.2, 0.2, 0.03, 0.004, 0.004,
                                                         0.004]) ** 2 + COVARIANCE_FLOOR)
        assert np.count_nonzero(p - np.diag(np.diag(p))) == 0
        # Independent check: push noisy samples through the real message conversion.
        samples = np.empty((n, 6))
        for k in range(n):
            m = cv.state_to_odometry(0.0, eta, nu + np.r_[0.02 * rng.standard_normal(3),
                                                          0.003 * rng.standard_normal(3)],
                                     z_dot + 0.05 * rng.standard_normal(), ned=ned)
            lin, ang = m.twist.twist.linear, m.twist.twist.angular
            samples[k] = (lin.x, lin.y, lin.z, ang.x, ang.y, ang.z)
        emp = np.cov(samples.T)
        np.testing.assert_allclose(np.array(twist).reshape(6, 6), emp, atol=8e-5)
    quiet_pose, quiet_twist = odometry_covariances(SimConfig(), eta, False)
    np.testing.assert_array_equal(np.array(quiet_pose).reshape(6, 6),
                                  COVARIANCE_FLOOR * np.eye(6))
    np.testing.assert_allclose(np.array(quiet_twist).reshape(6, 6),
                               COVARIANCE_FLOOR * np.eye(6), atol=1e-24)


def test_startup_routine_runs_once_whatever_was_queued(ros_env: dict) -> None:
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = SimulatorNode(context=context, parameter_overrides=[
            Parameter('start_timeout', value=0.0), Parameter('wait_for_subscribers',
                                                             value=['odom'])])
        published: list[int] = []
        node._odom_pub.publish = lambda msg: published.append(
            cv.stamp_to_nanoseconds(msg.header.stamp))
        node._on_start()
        timers = list(node.timers)
        tick = node._tick_timer
        assert tick is not None and published == [0]
        for _ in range(3):        # callbacks the executor had queued before the cancel
            node._on_start()
        assert node._tick_timer is tick and list(node.timers) == timers and published == [0]
        # duration applies live until the run has finished, then it is refused.
        assert node.set_parameters([Parameter('duration', value=5.0)])[0].successful
        assert node.n_end == 250
        node._finish(0)
        res = node.set_parameters([Parameter('duration', value=9.0)])[0]
        assert not res.successful and 'finished' in res.reason and node.n_end == 250
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


def test_lockstep_owner_marks_a_silent_peer_lost_until_it_catches_up(ros_env: dict) -> None:
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = SimulatorNode(context=context, parameter_overrides=[
            Parameter('lockstep', value=True), Parameter('lockstep_peers', value=['auv2']),
            Parameter('start_timeout', value=5.0), Parameter('command_timeout', value=0.5),
            Parameter('wait_for_subscribers', value=['odom'])])
        assert node.peers == ('/auv2',)
        node.params.values['start_timeout'] = 0.0          # start without subscribers ...
        node._on_start()
        node.params.values['start_timeout'] = 5.0          # ... the peer gets 5 s to appear
        on_peer = node._peer_state('/auv2')
        node._have_command = True
        assert node._pending_ns == 0 and not node._due()    # never seen, within 5 s
        node._wait_start_ns -= 6 * _NS_S
        node._try_advance()                                  # lost: period 0 integrated
        assert node.k == 1 and node._peer_lost == {'/auv2'}
        assert 'lockstep peer not stepping' in node.health()[1]
        state = Odometry()
        state.header.stamp = cv.seconds_to_stamp(0.0)
        on_peer(state)                                       # behind (pending 0.02 s)
        assert node._peer_lost == {'/auv2'}
        state.header.stamp = cv.seconds_to_stamp(0.02)
        on_peer(state)                                       # caught up: waited for again
        assert node._peer_lost == set() and 'peer' not in node.health()[1]
        node._have_command = True
        node._try_advance()
        assert node.k == 2 and not node._due()               # 0.04 s: the peer is at 0.02 s
        node._wait_start_ns -= 1 * _NS_S                     # seen: command_timeout applies
        assert node._due() and node._peer_lost == {'/auv2'}
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


def test_lockstep_owner_publishes_the_clock_again_until_each_peer_has_published(
        ros_env: dict) -> None:
    """A peer whose /clock reader matched after the first clock still gets one (no stall
    until start_timeout): the owner repeats the pending clock every _CLOCK_NUDGE s of
    waiting, only until every peer has published a state."""
    nudge = int(sim_node._CLOCK_NUDGE * _NS_S) + 1
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = SimulatorNode(context=context, parameter_overrides=[
            Parameter('lockstep', value=True), Parameter('lockstep_peers', value=['auv2', 'auv3']),
            Parameter('start_timeout', value=20.0), Parameter('command_timeout', value=5.0),
            Parameter('wait_for_subscribers', value=['odom'])])
        sent: list[int] = []
        node._clock_pub.publish = lambda msg: sent.append(cv.stamp_to_nanoseconds(msg.clock))
        node.params.values['start_timeout'] = 0.0          # start without subscribers
        node._on_start()
        node.params.values['start_timeout'] = 20.0
        assert sent == [0]
        node._on_watchdog()                                # too early: not yet
        assert sent == [0]
        node._wait_start_ns -= nudge
        node._on_watchdog()
        node._on_watchdog()                                # once per interval, not per call
        assert sent == [0, 0]
        node._nudge_ns -= nudge
        node._on_watchdog()
        assert sent == [0, 0, 0]
        state = Odometry()
        state.header.stamp = cv.seconds_to_stamp(0.0)
        node._peer_state('/auv2')(state)                   # one peer is in, /auv3 is not
        node._nudge_ns -= nudge
        node._on_watchdog()
        assert sent == [0, 0, 0, 0]
        node._peer_state('/auv3')(state)                   # every peer has published
        node._nudge_ns -= nudge
        node._on_watchdog()
        assert sent == [0, 0, 0, 0] and node.k == 0        # (no command yet)
        node._have_command = True
        node._try_advance()
        assert node.k == 1 and sent == [0, 0, 0, 0, 20 * 1_000_000]
        node._wait_start_ns -= nudge
        node._on_watchdog()                                # peers known: no repeats
        assert sent[-1] == 20 * 1_000_000 and len(sent) == 5
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


# -- DDS: parameters, lockstep -----------------------------------------------------------

@pytest.mark.ros
def test_refuses_invalid_params_file(config_dir: Path, tmp_path: Path, ros_env: dict) -> None:
    cases = (('    dt: -0.01\n', 'dt'), ('    control_period: 0.015\n', 'control_period'),
             ('    actuator_mode: wings\n', 'actuator_mode'),
             ('    initial_eta: [0.0, 0.0, 10.0]\n', 'initial_eta'),
             ('    dfz_gain: 1\n', 'dfz_gain'), ('    speed_max: -1.0\n', 'speed_max'),
             ('    publish_clock: false\n    wait_for_subscribers: ["clock"]\n', 'clock'),
             ('    lockstep: false\n    lockstep_peers: ["/auv2"]\n', 'lockstep_peers'),
             ('    lockstep: true\n    lockstep_peers: ["/2x"]\n', 'not a valid namespace'),
             ('    lockstep: true\n    lockstep_peers: ["auv2", "/auv2"]\n', 'twice'),
             ('    lockstep: true\n    publish_clock: false\n    lockstep_peers: ["/a"]\n',
              'lockstep_peers'))
    for body, name in cases:
        bad = _params(tmp_path, body, f'bad_{name}.yaml')
        res = subprocess.run(
            [sys.executable, '-m', 'auv_dive_sim.node', '--ros-args', '--params-file',
             str(config_dir / 'simulator.yaml'), '--params-file', str(bad)],
            env=ros_env, capture_output=True, text=True, timeout=60)
        assert res.returncode != 0, res.stderr
        assert name in res.stderr, (name, res.stderr)


def _reply(probe: Probe, pub, cmds_sent: list, tau: float = 0.0, stop_after: int = 10**9):
    def on_odom(msg: Odometry) -> None:
        if len(cmds_sent) < stop_after:
            cmd = cv.pitch_torque_to_wrench(tau, 0.0)
            cmd.header.stamp = msg.header.stamp
            cmds_sent.append(cv.stamp_to_nanoseconds(msg.header.stamp))
            pub.publish(cmd)
    return on_odom


@pytest.mark.ros
def test_lockstep_one_state_per_command_and_frames(config_dir: Path, tmp_path: Path,
                                                   ros_env: dict) -> None:
    extra = _params(tmp_path, '    lockstep: true\n    duration: 4.0\n    exit_at_end: true\n'
                              '    initial_eta: [1.0, 2.0, 12.0, 0.0, 0.05, 0.3]\n'
                              '    wait_for_subscribers: ["odom", "odom_ned", "diving_state",'
                              ' "fins"]\n')
    with Probe() as probe:
        sent: list[int] = []
        pub = probe.publisher(contract.CMD_PITCH_TORQUE, WrenchStamped, contract.QOS_COMMAND)
        odom = probe.record(contract.ODOM, Odometry, contract.QOS_STATE,
                            _reply(probe, pub, sent, 0.5))
        probe.record(contract.ODOM_NED, Odometry, contract.QOS_STATE)
        probe.record(contract.DIVING_STATE, Float64MultiArray, contract.QOS_STATE)
        probe.record(contract.FINS, JointState, contract.QOS_STATE)
        proc = _start(config_dir, tmp_path, ros_env, extra)
        code = proc.wait(60)
        assert code == 0, proc.output()
        probe.wait_for(lambda: len(odom) >= 201, 5)
        stamps = _stamps(probe)
        # Exactly one state per control period, none missed or doubled, 0 .. 4 s.
        assert stamps == [k * 20_000_000 for k in range(201)]
        assert sent[:200] == stamps[:200]
        # First state = the initial state of the params file, in ENU / FLU.
        first = probe.messages(contract.ODOM)[0].pose.pose
        assert (first.position.x, first.position.y, first.position.z) == (2.0, 1.0, -12.0)
        # odom and odom_ned describe the same state; the depth rate matches diving_state.
        for m_enu, m_ned, dive in zip(probe.messages(contract.ODOM)[::20],
                                      probe.messages(contract.ODOM_NED)[::20],
                                      probe.messages(contract.DIVING_STATE)[::20]):
            a, b = cv.odometry_to_state_fields(m_enu), cv.odometry_to_state_fields(m_ned)
            np.testing.assert_allclose(a.eta[:5], b.eta[:5], atol=1e-14)
            np.testing.assert_allclose(a.nu, b.nu, atol=1e-14)
            d = cv.labelled_array_to_dict(dive)
            assert a.z_dot == pytest.approx(d['z_dot'], abs=1e-14)
            assert a.eta[2] == d['z'] and a.t == pytest.approx(d['t'], abs=1e-12)
            # NED position through the ENU message: z_enu = -depth.
            assert m_enu.pose.pose.position.z == -m_ned.pose.pose.position.z
            assert abs(frames.wrap_angle(a.eta[5] - b.eta[5])) < 1e-14
            # Noise disabled: the documented floor on every diagonal entry.
            for cov in (m_enu.pose.covariance, m_enu.twist.covariance,
                        m_ned.pose.covariance, m_ned.twist.covariance):
                np.testing.assert_allclose(np.asarray(cov).reshape(6, 6),
                                           COVARIANCE_FLOOR * np.eye(6), atol=1e-24)
        # The commanded +0.5 N m (nose up, ideal actuator) pitched the vehicle up.
        assert cv.odometry_to_state_fields(probe.messages(contract.ODOM)[-1]).eta[4] > 0.05


@pytest.mark.ros
def test_lockstep_health_reasons_and_timeout(config_dir: Path, tmp_path: Path,
                                             ros_env: dict) -> None:
    extra = _params(tmp_path, '    lockstep: true\n    command_timeout: 0.3\n'
                              '    actuator_mode: fins\n    fin_time_constant: 0.0\n'
                              '    fin_rate_limit: 10.0\n'
                              '    wait_for_subscribers: ["odom", "fins", "diagnostics"]\n')
    with Probe() as probe:
        sent: list[int] = []
        pub = probe.publisher(contract.CMD_PITCH_TORQUE, WrenchStamped, contract.QOS_COMMAND)
        fins = probe.record(contract.FINS, JointState, contract.QOS_STATE)
        _diag_probe(probe)
        proc = _start(config_dir, tmp_path, ros_env, extra)
        try:
            # Nobody commands yet: WARN, not OK, and the fins are neutral.
            assert probe.wait_for(lambda: _has(probe, b'\x01', 'no command since start'),
                                  30), proc.output()
            assert _val(probe, 'fins_neutral') == 'True'
            odom = probe.record(contract.ODOM, Odometry, contract.QOS_STATE,
                                _reply(probe, pub, sent, tau=-2.0, stop_after=50))
            assert probe.wait_for(lambda: len(sent) >= 50 and _has(probe, b'\x00', 'running'),
                                  30), proc.output()
            assert probe.wait_for(lambda: _has(probe, b'\x02', 'command timeout'), 30)
            last_cmd = sent[49]
            on_cmd = [m for m in probe.messages(contract.FINS)
                      if cv.stamp_to_nanoseconds(m.header.stamp) == last_cmd + 20 * MS]
            assert on_cmd and cv.joint_state_to_fins(on_cmd[0])[0] > 0.1   # -2 N m -> ds > 0
            n0 = len(odom)
            # The simulator keeps running at real-time pace with neutral fins ...
            assert probe.wait_for(lambda: len(odom) > n0 + 20, 20), proc.output()
            stamps = _stamps(probe)
            assert stamps == list(range(stamps[0], stamps[-1] + 1, 20 * MS))
            assert cv.joint_state_to_fins(fins[-1][1])[0] == 0.0
            status = _last(probe)
            assert status.level == b'\x02' and _values(status)['active_source'] == 'none'
            assert int(_values(status)['command_timeouts']) > 0
            # Invalid live update refused, old value kept; read-only refused.
            res = probe.set_parameters(NODE, {'command_timeout': -1.0})
            assert not res[0].successful
            assert probe.get_parameters(NODE, ['command_timeout']) == [0.3]
            for name, value in (('dt', 0.05), ('lockstep', False), ('publish_clock', False),
                                ('speed_max', 2.0), ('torque_limit', 5.0)):
                assert not probe.set_parameters(NODE, {name: value})[0].successful, name
            # A stale-stamped command is ignored and reported.
            old = cv.pitch_torque_to_wrench(1.0, 0.0)
            pub.publish(old)
            # (ERROR stays the level: the timeout still holds; the reason is added)
            assert probe.wait_for(lambda: 'commands ignored' in _last(probe).message, 10)
            assert int(_val(probe, 'ignored_commands')) >= 1
            for st in _statuses(probe):
                assert not re.search(r'\d', st.message), st.message
        finally:
            assert proc.stop() == 0, proc.output()


@pytest.mark.ros
def test_direct_fin_command_wins(config_dir: Path, tmp_path: Path, ros_env: dict) -> None:
    extra = _params(tmp_path, '    lockstep: true\n    duration: 1.0\n    exit_at_end: true\n'
                              '    actuator_mode: fins\n    fin_time_constant: 0.0\n'
                              '    fin_rate_limit: 10.0\n'
                              '    wait_for_subscribers: ["odom", "fins"]\n')
    with Probe() as probe:
        pub = probe.publisher(contract.CMD_FINS, JointState, contract.QOS_COMMAND)

        def on_odom(msg: Odometry) -> None:
            cmd = cv.fins_to_joint_state(0.0, 0.1, -0.05)
            cmd.header.stamp = msg.header.stamp
            pub.publish(cmd)
        probe.record(contract.ODOM, Odometry, contract.QOS_STATE, on_odom)
        fins = probe.record(contract.FINS, JointState, contract.QOS_STATE)
        proc = _start(config_dir, tmp_path, ros_env, extra)
        assert proc.wait(60) == 0, proc.output()
        probe.wait_for(lambda: len(fins) >= 51, 5)
    # Rate limit 10 rad/s at dt 0.01 s: 0.1 rad reached within one period and held.
    assert cv.joint_state_to_fins(fins[-1][1]) == pytest.approx((0.1, -0.05), abs=1e-12)
    assert len(fins) == 51


# -- DDS: free-running -------------------------------------------------------------------

def _pace(records: list, t_from: float, t_to: float) -> tuple[float, int]:
    """
    Sim seconds per wall second of the states received in [t_from, t_to] (wall s).

    Latency only ever delays a receive, so the least-delayed state of the first and of the
    last fifth of the window (smallest ``receive time - stamp / rate``) mark the send
    times; a probe stalled by the machine's load then does not bias the figure.
    """
    pts = np.array([(rx, cv.stamp_to_seconds(m.header.stamp)) for rx, m in records
                    if t_from <= rx <= t_to])
    rx, st = pts.T
    rough = (st[-1] - st[0]) / (rx[-1] - rx[0])
    fifth = max(1, len(pts) // 5)
    lag = rx - st / rough
    i = int(np.argmin(lag[:fifth]))
    j = len(pts) - fifth + int(np.argmin(lag[-fifth:]))
    return float((st[j] - st[i]) / (rx[j] - rx[i])), len(pts)


@pytest.mark.ros
def test_free_running_pace_exact_and_live_rtf(config_dir: Path, tmp_path: Path,
                                              ros_env: dict) -> None:
    extra = _params(tmp_path, '    lockstep: false\n    real_time_factor: 1.0\n')
    with Probe() as probe:
        odom = probe.record(contract.ODOM, Odometry, contract.QOS_STATE)
        proc = _start(config_dir, tmp_path, ros_env, extra)
        try:
            assert probe.wait_for(lambda: len(odom) > 10, 30), proc.output()
            t0 = odom[0][0]
            assert probe.wait_for(lambda: odom[-1][0] - t0 > 15.0, 60)
            rate, n = _pace(list(odom), t0 + 0.5, t0 + 15.0)
            print(f"pace at 1.0: {rate:.5f} ({n} states)")
            assert rate == pytest.approx(1.0, rel=0.02), (rate, n, proc.output()[-800:])
            assert probe.set_parameters(NODE, {'real_time_factor': 2.5})[0].successful
            t1 = odom[-1][0]
            assert probe.wait_for(lambda: odom[-1][0] - t1 > 8.5, 60)
            rate2, n2 = _pace(list(odom), t1 + 1.0, t1 + 8.0)
            print(f"pace at 2.5: {rate2:.5f} ({n2} states)")
            assert rate2 == pytest.approx(2.5, rel=0.02), (rate2, n2, proc.output()[-800:])
            # Start-up once, one state per period: every stamp once, none skipped.
            stamps = _stamps(probe)
            assert stamps == [k * 20 * MS for k in range(len(stamps))]
        finally:
            assert proc.stop() == 0, proc.output()
    assert 'Traceback' not in proc.output() and 'FATAL' not in proc.output()


@pytest.mark.ros
def test_free_running_arbitration_clipping_speed_and_health(config_dir: Path, tmp_path: Path,
                                                            ros_env: dict) -> None:
    extra = _params(tmp_path, '    lockstep: false\n    command_timeout: 0.4\n'
                              '    actuator_mode: fins\n    fin_time_constant: 0.0\n'
                              '    fin_rate_limit: 10.0\n')
    with Probe() as probe:
        tau_pub = probe.publisher(contract.CMD_PITCH_TORQUE, WrenchStamped,
                                  contract.QOS_COMMAND)
        fin_pub = probe.publisher(contract.CMD_FINS, JointState, contract.QOS_COMMAND)
        speed_pub = probe.publisher(contract.CMD_SPEED, Float64, contract.QOS_COMMAND)
        mode = {'fins': None, 'tau': None}

        def on_odom(msg: Odometry) -> None:        # a controller answering every state
            if mode['fins'] is not None:
                fin_pub.publish(cv.fins_to_joint_state(0.0, mode['fins']))
            if mode['tau'] is not None:
                tau_pub.publish(cv.pitch_torque_to_wrench(mode['tau'], 0.0))
        odom = probe.record(contract.ODOM, Odometry, contract.QOS_STATE, on_odom)
        fins = probe.record(contract.FINS, JointState, contract.QOS_STATE)
        diags = _diag_probe(probe)
        proc = _start(config_dir, tmp_path, ros_env, extra)

        def stern() -> float:
            return cv.joint_state_to_fins(fins[-1][1])[0] if fins else math.nan

        def source() -> str:
            return _val(probe, 'active_source')
        try:
            assert probe.wait_for(lambda: len(odom) > 10, 30), proc.output()
            assert probe.wait_for(lambda: _has(probe, b'\x01', 'no command since start'), 10)
            # Honest health without commands: 1 Hz heartbeat, no flood at the state rate.
            n0, w0 = len(diags), time.monotonic()
            assert probe.wait_for(lambda: time.monotonic() - w0 > 3.0, 10)
            assert len(diags) - n0 <= 5
            # Direct fins hold the stern plane while they are fresh ...
            mode['fins'] = 0.1
            assert probe.wait_for(lambda: source() == 'fins' and abs(stern() - 0.1) < 1e-9, 10)
            # ... then a torque controller takes over: the fin command expires.
            mode['tau'] = 2.0                       # nose up -> negative stern plane
            assert probe.wait_for(lambda: len(fins) > 20, 5)
            mode['fins'] = None
            assert probe.wait_for(lambda: source() == 'torque' and stern() < -0.05, 10)
            assert probe.wait_for(lambda: _last(probe).level == b'\x00'
                                  and _last(probe).message == 'running', 10)
            # Commands at the state rate: diagnostics still change only with the state.
            n1, w1 = len(diags), time.monotonic()
            assert probe.wait_for(lambda: time.monotonic() - w1 > 3.0, 10)
            assert len(diags) - n1 <= 5
            # Out-of-range fin angle: clipped to the limit and reported.
            mode['tau'], mode['fins'] = None, 1.0
            limit = 0.2617993877991494
            assert probe.wait_for(lambda: abs(stern() - limit) < 1e-9, 10)
            assert probe.wait_for(lambda: 'clipped' in _last(probe).message, 10)
            assert int(_val(probe, 'clipped_commands')) > 0
            # cmd/speed out of range: rejected, the set-point is kept.
            speed_pub.publish(Float64(data=1e6))
            assert probe.wait_for(lambda: _has(probe, b'\x01', 'commands rejected'), 10)
            assert probe.wait_for(lambda: _val(probe, 'rejected_commands') == '1', 10)
            assert _val(probe, 'speed_setpoint') == '1.54'
            bad = cv.pitch_torque_to_wrench(1.0, 0.0)
            bad.header.frame_id = 'map'                 # neither FLU nor FRD: rejected
            tau_pub.publish(bad)
            assert probe.wait_for(lambda: _val(probe, 'rejected_commands') == '2', 10)
            speed_pub.publish(Float64(data=2.0))
            assert probe.wait_for(lambda: _val(probe, 'speed_setpoint') == '2.0', 10)
            # All commands stop: ERROR, neutral fins.
            mode['fins'] = None
            assert probe.wait_for(lambda: _has(probe, b'\x02', 'command timeout'), 10)
            assert probe.wait_for(lambda: stern() == 0.0, 10)
            assert _val(probe, 'fins_neutral') == 'True'
            for st in _statuses(probe):
                assert not re.search(r'\d', st.message), st.message
                assert st.hardware_id == NODE
        finally:
            assert proc.stop() == 0, proc.output()
    log = proc.output()
    assert 'clipped cmd/fins' in log and 'rejected cmd/speed' in log


@pytest.mark.ros
def test_ideal_torque_limit_keeps_the_plant_finite(config_dir: Path, tmp_path: Path,
                                                   ros_env: dict) -> None:
    extra = _params(tmp_path, '    lockstep: false\n    torque_limit: 3.0\n'
                              '    real_time_factor: 5.0\n')
    with Probe() as probe:
        pub = probe.publisher(contract.CMD_PITCH_TORQUE, WrenchStamped, contract.QOS_COMMAND)
        odom = probe.record(contract.ODOM, Odometry, contract.QOS_STATE,
                            lambda m: pub.publish(cv.pitch_torque_to_wrench(1e9, 0.0)))
        fins = probe.record(contract.FINS, JointState, contract.QOS_STATE)
        _diag_probe(probe)
        proc = _start(config_dir, tmp_path, ros_env, extra)
        try:
            assert probe.wait_for(lambda: len(odom) > 500, 60), proc.output()   # 10 s sim
            assert proc.running()
            effort = [m.effort[0] for _, m in fins[-100:]]
            assert effort == [3.0] * 100                 # achieved torque = the limit
            state = cv.odometry_to_state_fields(odom[-1][1])
            assert np.all(np.isfinite(state.eta)) and np.all(np.isfinite(state.nu))
            assert probe.wait_for(lambda: int(_val(probe, 'clipped_commands') or 0) > 100, 10)
            assert float(_val(probe, 'torque_limit')) == 3.0
        finally:
            assert proc.stop() == 0, proc.output()


# -- DDS: namespaces, clock, covariances, parameters, restarts ---------------------------

@pytest.mark.ros
def test_namespaced_vehicles_share_one_absolute_clock(config_dir: Path, tmp_path: Path,
                                                      ros_env: dict) -> None:
    # `/**` keys: the shipped file and this one apply under any namespace.
    one = _params(tmp_path, '    initial_eta: [0.0, 0.0, 12.0, 0.0, 0.0, 0.0]\n', 'one.yaml',
                  key='/**')
    two = _params(tmp_path, '    initial_eta: [0.0, 0.0, 20.0, 0.0, 0.0, 0.0]\n'
                            '    publish_clock: false\n', 'two.yaml', key='/**')
    assert config_dir.joinpath('simulator.yaml').read_text().count('\n/**:\n') == 1
    with Probe() as probe:
        clock = probe.record('/clock', Clock, contract.QOS_CLOCK)
        rel_clock = probe.record('/auv1/clock', Clock, contract.QOS_CLOCK)
        odom1 = probe.record('/auv1/odom', Odometry, contract.QOS_STATE)
        odom2 = probe.record('/auv2/odom', Odometry, contract.QOS_STATE)
        _diag_probe(probe)
        sim1 = _start(config_dir, tmp_path, ros_env, one, ns='/auv1', log='sim1.log')
        sim2 = _start(config_dir, tmp_path, ros_env, two, ns='/auv2', log='sim2.log')
        try:
            assert probe.wait_for(lambda: len(odom1) > 20 and len(odom2) > 20, 30), (
                sim1.output() + sim2.output())
            assert odom1[0][1].pose.pose.position.z == -12.0     # the /** file applied
            assert odom2[0][1].pose.pose.position.z == -20.0
            assert probe.wait_for(lambda: len(clock) > 20, 10)
            assert probe.publishers_matched('/clock') == 1        # auv2 publishes no clock
            assert not rel_clock
            for ns in ('auv1', 'auv2'):
                name = f'{ns}/{NODE}: commands'
                assert probe.wait_for(lambda: _last(probe, name) is not None, 10), ns
                status = _last(probe, name)
                assert status.hardware_id == f'{ns}/{NODE}'
                assert _values(status)['publish_clock'] == str(ns == 'auv1')
        finally:
            assert sim1.stop() == 0, sim1.output()
            assert sim2.stop() == 0, sim2.output()


@pytest.mark.ros
def test_second_vehicle_steps_on_the_shared_clock(config_dir: Path, tmp_path: Path,
                                                  ros_env: dict) -> None:
    owner = _params(tmp_path, '    lockstep: false\n', 'owner.yaml', key='/**')
    follower = _params(tmp_path, '    lockstep: false\n    publish_clock: false\n'
                                 '    use_sim_time: true\n', 'follower.yaml', key='/**')
    name = f'auv2/{NODE}: commands'
    with Probe() as probe:
        clock = probe.record('/clock', Clock, contract.QOS_CLOCK)
        odom2 = probe.record('/auv2/odom', Odometry, contract.QOS_STATE)
        _diag_probe(probe)
        sim1 = _start(config_dir, tmp_path, ros_env, owner, ns='/auv1', log='sim1.log')
        sim2 = None
        try:
            assert probe.wait_for(lambda: len(clock) > 100, 30), sim1.output()   # t > 2 s
            sim2 = _start(config_dir, tmp_path, ros_env, follower, ns='/auv2', log='sim2.log')
            assert probe.wait_for(lambda: len(odom2) > 100, 30), sim2.output()
            stamps = _stamps(probe, '/auv2/odom')
            assert stamps[0] >= 2 * _NS_S and stamps[0] % (20 * MS) == 0   # on the clock
            assert stamps == list(range(stamps[0], stamps[-1] + 1, 20 * MS))
            last_clock = cv.stamp_to_nanoseconds(clock[-1][1].clock)
            assert abs(stamps[-1] - last_clock) <= 100 * MS
            assert _val(probe, 'follow_clock', name) == 'True'
            # The clock's owner restarts: the follower starts a new episode on it.
            assert sim1.stop() == 0, sim1.output()
            assert probe.wait_for(lambda: 'shared clock stalled' in _last(probe, name).message,
                                  10)
            n = len(odom2)
            sim1 = _start(config_dir, tmp_path, ros_env, owner, ns='/auv1', log='sim1b.log')
            assert probe.wait_for(lambda: len(odom2) > n + 20, 30), sim2.output()
            again = _stamps(probe, '/auv2/odom')[n:]
            assert again[0] < 2 * _NS_S
            assert again == list(range(again[0], again[-1] + 1, 20 * MS))
            assert probe.wait_for(lambda: _val(probe, 'episodes', name) == '2', 10)
            assert _has(probe, b'\x01', 'shared clock jumped back: new episode', name)
        finally:
            assert sim1.stop() == 0, sim1.output()
            if sim2 is not None:
                assert sim2.stop() == 0, sim2.output()


@pytest.mark.ros
def test_a_late_follower_ends_at_the_shared_clocks_duration(config_dir: Path, tmp_path: Path,
                                                            ros_env: dict) -> None:
    """duration is a time on the shared clock: a follower that joined late ends with the
    others at that time, not duration after its own start."""
    owner = _params(tmp_path, '    lockstep: false\n    real_time_factor: 1.0\n', 'owner.yaml',
                    key='/**')
    follower = _params(tmp_path, '    lockstep: false\n    publish_clock: false\n'
                                 '    use_sim_time: true\n    duration: 10.0\n'
                                 '    exit_at_end: true\n', 'follower.yaml', key='/**')
    with Probe() as probe:
        clock = probe.record('/clock', Clock, contract.QOS_CLOCK)
        probe.record('/auv2/odom', Odometry, contract.QOS_STATE)
        sim1 = _start(config_dir, tmp_path, ros_env, owner, ns='/auv1', log='sim1.log')
        sim2 = None
        try:
            assert probe.wait_for(lambda: len(clock) > 50, 30), sim1.output()   # t > 1 s
            sim2 = _start(config_dir, tmp_path, ros_env, follower, ns='/auv2', log='sim2.log')
            assert sim2.wait(60) == 0, sim2.output()
        finally:
            assert sim1.stop() == 0, sim1.output()
            if sim2 is not None:
                sim2.stop()
        stamps = _stamps(probe, '/auv2/odom')
        assert stamps[0] >= 1 * _NS_S and stamps[-1] == 10 * _NS_S, (stamps[0], stamps[-1])
        assert stamps == list(range(stamps[0], stamps[-1] + 1, 20 * MS))


@pytest.mark.ros
def test_lockstep_vehicles_share_one_time(config_dir: Path, tmp_path: Path,
                                          ros_env: dict) -> None:
    """The clock owner waits for its lockstep peer's state of each period, the peer for the
    clock: a stalled controller on either vehicle stalls both; a peer silent beyond the
    owner's command_timeout is reported and no longer waited for; both runs complete."""
    owner = _params(tmp_path, '    lockstep: true\n    lockstep_peers: ["auv2"]\n'
                              '    command_timeout: 1.5\n    duration: 2.0\n'
                              '    exit_at_end: true\n', 'owner.yaml', key='/**')
    peer = _params(tmp_path, '    lockstep: true\n    publish_clock: false\n'
                             '    use_sim_time: true\n    command_timeout: 600.0\n'
                             '    duration: 2.0\n    exit_at_end: true\n'
                             '    wait_for_subscribers: ["odom:2"]\n',   # probe and owner
                   'peer.yaml', key='/**')
    hold1, hold2 = 500 * MS, 1000 * MS      # auv1's state left unanswered; auv2's last answer
    lost = f'auv1/{NODE}: commands'
    with Probe() as probe:
        pubs = {ns: probe.publisher(f'/{ns}/{contract.CMD_PITCH_TORQUE}', WrenchStamped,
                                    contract.QOS_COMMAND) for ns in ('auv1', 'auv2')}
        answer2: dict[str, Any] = {'on': True, 'last': -1, 'stamp': None}

        def reply(ns: str, stamp) -> None:
            cmd = cv.pitch_torque_to_wrench(0.0, 0.0)
            cmd.header.stamp = stamp
            pubs[ns].publish(cmd)

        def on_odom1(msg: Odometry) -> None:
            if cv.stamp_to_nanoseconds(msg.header.stamp) != hold1:
                reply('auv1', msg.header.stamp)

        def on_odom2(msg: Odometry) -> None:
            ns = cv.stamp_to_nanoseconds(msg.header.stamp)
            answer2['last'], answer2['stamp'] = ns, msg.header.stamp
            if answer2['on'] and ns <= hold2:
                reply('auv2', msg.header.stamp)
            elif answer2['on'] is None:
                reply('auv2', msg.header.stamp)

        clock = probe.record('/clock', Clock, contract.QOS_CLOCK)
        odom1 = probe.record('/auv1/odom', Odometry, contract.QOS_STATE, on_odom1)
        odom2 = probe.record('/auv2/odom', Odometry, contract.QOS_STATE, on_odom2)
        _diag_probe(probe)
        sim1 = _start(config_dir, tmp_path, ros_env, owner, ns='/auv1', log='sim1.log')
        sim2 = _start(config_dir, tmp_path, ros_env, peer, ns='/auv2', log='sim2.log')
        try:
            assert probe.wait_for(lambda: _has(probe, b'\x01', 'lockstep peer not stepping',
                                               lost), 60), sim1.output() + sim2.output()
            assert answer2['last'] == hold2 + 20 * MS      # the peer waits for its command
            answer2['on'] = None                            # its controller is back
            reply('auv2', answer2['stamp'])
            assert sim1.wait(60) == 0, sim1.output()
            assert sim2.wait(60) == 0, sim2.output()
        finally:
            sim1.stop()
            sim2.stop()
        full = [k * 20 * MS for k in range(101)]
        assert _stamps(probe, '/auv1/odom') == full and _stamps(probe, '/auv2/odom') == full
        ticks = [cv.stamp_to_nanoseconds(m.clock) for _, m in clock]
        # (the first clock is repeated while a peer has not published: its reader may match
        # after the first one went out)
        assert [t for i, t in enumerate(ticks) if i == 0 or t != ticks[i - 1]] == full
        assert all(t == 0 for i, t in enumerate(ticks) if i > 0 and t == ticks[i - 1])
        rx_clock = {cv.stamp_to_nanoseconds(m.clock): t for t, m in clock}
        rx2 = {cv.stamp_to_nanoseconds(m.header.stamp): t for t, m in odom2}
        # auv1's controller stalls at 0.5 s: the peer's next state waits for the clock.
        assert rx2[hold1 + 20 * MS] - rx2[hold1] > 1.0
        assert rx2[hold1 + 20 * MS] >= rx_clock[hold1 + 20 * MS] - 0.05
        # auv2's controller stalls after 1.0 s (its state of 1.02 s unanswered): the owner
        # integrates to 1.04 s, one period ahead, then waits until its command_timeout
        # gives up on the peer.
        assert rx_clock[hold2 + 60 * MS] - rx_clock[hold2 + 40 * MS] > 1.0
        assert rx_clock[hold2 + 40 * MS] - rx_clock[hold2 + 20 * MS] < 1.0
        assert _val(probe, 'lockstep_peers', lost) == '/auv2'
        assert len(odom1) == len(odom2) == 101


@pytest.mark.ros
def test_noisy_odometry_carries_the_noise_covariance(config_dir: Path, tmp_path: Path,
                                                     ros_env: dict) -> None:
    extra = _params(tmp_path, '    noise_enabled: true\n    noise_position_std: 0.2\n'
                              '    noise_depth_std: 0.03\n    noise_depth_rate_std: 0.05\n'
                              '    initial_eta: [0.0, 0.0, 10.0, 0.1, 0.2, 0.3]\n')
    cfg = SimConfig(noise_enabled=True, noise_position_std=0.2, noise_depth_std=0.03,
                    noise_depth_rate_std=0.05)
    with Probe() as probe:
        odom = probe.record(contract.ODOM, Odometry, contract.QOS_STATE)
        odom_ned = probe.record(contract.ODOM_NED, Odometry, contract.QOS_STATE)
        proc = _start(config_dir, tmp_path, ros_env, extra)
        try:
            assert probe.wait_for(lambda: len(odom) > 5 and len(odom_ned) > 5, 30)
        finally:
            assert proc.stop() == 0, proc.output()
    for msgs, ned in ((odom, False), (odom_ned, True)):
        m = msgs[3][1]
        eta = cv.odometry_to_state_fields(m).eta
        pose, twist = odometry_covariances(cfg, eta, ned)
        np.testing.assert_allclose(m.pose.covariance, pose, rtol=1e-12)
        np.testing.assert_allclose(m.twist.covariance, twist, rtol=1e-9, atol=1e-15)
        cov = np.asarray(m.pose.covariance).reshape(6, 6)
        # Pose frame: ENU z (up) and NED z (down) both carry the depth noise.
        assert cov[2, 2] == pytest.approx(0.03 ** 2 + COVARIANCE_FLOOR)
        assert cov[0, 0] == pytest.approx(0.2 ** 2 + COVARIANCE_FLOOR)


@pytest.mark.ros
def test_live_duration_and_exit_at_end(config_dir: Path, tmp_path: Path, ros_env: dict) -> None:
    extra = _params(tmp_path, '    lockstep: false\n    real_time_factor: 4.0\n')
    with Probe() as probe:
        odom = probe.record(contract.ODOM, Odometry, contract.QOS_STATE)
        _diag_probe(probe)
        proc = _start(config_dir, tmp_path, ros_env, extra)
        try:
            assert probe.wait_for(lambda: len(odom) > 150, 30), proc.output()   # > 3 s sim
            res = probe.set_parameters(NODE, {'exit_at_end': True, 'duration': 2.0})
            assert all(r.successful for r in res), res
            # 2 s is already behind: the run ends at once and the node exits 0.
            assert proc.wait(30) == 0, proc.output()
            assert _has(probe, b'\x00', 'finished')
            n = len(odom)
            assert cv.stamp_to_seconds(odom[-1][1].header.stamp) < 10.0 and n < 500
        finally:
            proc.stop()


def _restart_round(probe: Probe, odom: list, start, sig: int, seen: set) -> None:
    proc = start()
    try:
        n0 = len(odom)
        assert probe.wait_for(lambda: len(odom) > n0 + 30, 40), proc.output()
        episode = [cv.stamp_to_nanoseconds(m.header.stamp) for _, m in odom[n0:]]
        assert episode[:30] == [k * 20 * MS for k in range(30)]    # a new episode from t = 0

        def new() -> list:
            return [s for s in _statuses(probe) if _values(s)['episode_start'] not in seen]
        # The new start is visible on diagnostics: no command yet, then running.
        assert probe.wait_for(lambda: any(s.message == 'running' for s in new()), 10)
        texts = [s.message for s in new()]
        assert texts.index('no command since start; fins neutral') < texts.index('running')
        seen.update(_values(s)['episode_start'] for s in new())
    finally:
        if sig == signal.SIGKILL:
            proc.proc.kill()
            proc.wait(10)
            proc.stop()
        else:
            proc.proc.send_signal(sig)
            assert proc.wait(20) == 0, proc.output()
            proc.stop()
            assert 'Traceback' not in proc.output() and 'FATAL' not in proc.output()


@pytest.mark.ros
@pytest.mark.parametrize('lockstep', [False, True], ids=['free-running', 'lockstep'])
def test_restart_after_any_signal_starts_a_clean_episode(config_dir: Path, tmp_path: Path,
                                                         ros_env: dict,
                                                         lockstep: bool) -> None:
    extra = _params(tmp_path, f'    lockstep: {str(lockstep).lower()}\n'
                              '    wait_for_subscribers: ["odom", "diagnostics"]\n')
    with Probe() as probe:
        pub = probe.publisher(contract.CMD_PITCH_TORQUE, WrenchStamped, contract.QOS_COMMAND)

        def on_odom(msg: Odometry) -> None:
            cmd = cv.pitch_torque_to_wrench(0.2, 0.0)
            cmd.header.stamp = msg.header.stamp
            pub.publish(cmd)
        odom = probe.record(contract.ODOM, Odometry, contract.QOS_STATE, on_odom)
        _diag_probe(probe)
        seen: set[str] = set()
        for i, sig in enumerate((signal.SIGINT, signal.SIGTERM, signal.SIGKILL,
                                 signal.SIGINT)):
            _restart_round(probe, odom, lambda i=i: _start(
                config_dir, tmp_path, ros_env, extra, log=f'sim{i}.log'), sig, seen)

"""Controller node in a real DDS graph: parameters, live updates, safe state, recovery."""
from __future__ import annotations

import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from std_msgs.msg import Float64MultiArray

from auv_dive_ros import conversions as cv
from auv_dive_ros import contract
from ros_probe import Probe
from auv_dive_bringup.processes import start_node

pytestmark = pytest.mark.ros
NODE = 'auv_dive_controller'


def _params_file(tmp_path: Path, body: str, name: str = 'ctl.yaml') -> Path:
    path = tmp_path / name
    path.write_text(f'{NODE}:\n  ros__parameters:\n' + body)
    return path


def _start(config_dir: Path, tmp_path: Path, ros_env: dict, extra: Path,
           more: list[str] | None = None):
    args = ['--params-file', str(config_dir / 'controller_robust.yaml'),
            '--params-file', str(extra), *(more or [])]
    return start_node('controller', 'auv_dive_control.node', args, env=ros_env,
                      log_path=tmp_path / 'controller.log')


def _state(t: float, z: float = 10.5, theta: float = 0.02, q: float = 0.0) -> Odometry:
    eta = [0.0, 0.0, z, 0.0, theta, 0.0]
    nu = [1.54, 0.0, 0.0, 0.0, q, 0.0]
    z_dot = -1.54 * math.sin(theta)
    return cv.state_to_odometry(t, eta, nu, z_dot)


def test_refuses_invalid_params_file(config_dir: Path, tmp_path: Path, ros_env: dict) -> None:
    for body, name in (('    k1: -2.0\n', 'k1'), ('    k3: 2\n', 'k3'),
                       ('    rate_hz: 0.0\n', 'rate_hz'), ('    k11: 2.0\n', 'k11')):
        bad = _params_file(tmp_path, body, f'bad_{name}.yaml')
        res = subprocess.run(
            [sys.executable, '-m', 'auv_dive_control.node', '--ros-args', '--params-file',
             str(config_dir / 'controller_robust.yaml'), '--params-file', str(bad)],
            env=ros_env, capture_output=True, text=True, timeout=60)
        assert res.returncode != 0, res.stderr
        assert name in res.stderr, res.stderr


def test_params_file_and_live_updates(config_dir: Path, tmp_path: Path,
                                      ros_env: dict) -> None:
    extra = _params_file(tmp_path, '    lockstep: true\n    k1: 0.75\n    state_timeout: 5.0\n')
    proc = _start(config_dir, tmp_path, ros_env, extra)
    try:
        with Probe() as probe:
            assert probe.get_parameters(NODE, ['k1', 'k2', 'law', 'lockstep']) == [
                0.75, 1.5, 'robust', True], proc.output()
            desc = probe.describe_parameters(NODE, ['k1'])[0]
            assert desc.floating_point_range[0].from_value == 0.0
            assert 'k1' in desc.description or 'depth error gain' in desc.description
            # Invalid live updates are refused and change nothing.
            res = probe.set_parameters(NODE, {'k1': -1.0})
            assert not res[0].successful and 'k1' in res[0].reason
            res = probe.set_parameters(NODE, {'rho.min': 60.0})   # cross-check rho.init
            assert not res[0].successful and 'rho' in res[0].reason
            res = probe.set_parameters(NODE, {'law': 'pid'})
            assert not res[0].successful
            assert probe.get_parameters(NODE, ['k1', 'rho.min', 'law']) == [0.75, 1.0,
                                                                            'robust']
            # A valid gain change is applied live.
            assert probe.set_parameters(NODE, {'k1': 0.9})[0].successful
            assert probe.get_parameters(NODE, ['k1']) == [0.9]
            assert probe.set_parameters(NODE, {'reference.mean': 12.0})[0].successful
            assert not probe.set_parameters(NODE, {'reference.amplitude': -1.0})[0].successful
            assert probe.get_parameters(NODE, ['reference.mean', 'reference.amplitude']) == [
                12.0, 3.0]
    finally:
        assert proc.stop() == 0, proc.output()
    assert 'parameters updated' in proc.output()


def _diag_levels(probe: Probe) -> list[tuple[bytes, str]]:
    return [(m.status[0].level, m.status[0].message) for m in probe.messages(contract.DIAGNOSTICS)
            if m.status and m.status[0].hardware_id == NODE]


def test_safe_state_and_recovery_lockstep(config_dir: Path, tmp_path: Path,
                                          ros_env: dict) -> None:
    extra = _params_file(tmp_path, '    lockstep: true\n    state_timeout: 0.4\n'
                                   '    wait_for_subscribers: ["cmd/pitch_torque"]\n')
    with Probe() as probe:
        cmds = probe.record(contract.CMD_PITCH_TORQUE, WrenchStamped, contract.QOS_COMMAND)
        probe.record(contract.DIAGNOSTICS, DiagnosticArray, contract.QOS_DIAGNOSTICS)
        probe.record(contract.CONTROLLER_INTERNALS, Float64MultiArray, contract.QOS_INTERNALS)
        pub = probe.publisher(contract.ODOM, Odometry, contract.QOS_STATE)
        proc = _start(config_dir, tmp_path, ros_env, extra)
        try:
            assert probe.wait_for(lambda: pub.get_subscription_count() > 0 and probe.
                                  publishers_matched(contract.CMD_PITCH_TORQUE) > 0, 30), \
                proc.output()
            sent = [0]

            def send(msg: Odometry) -> WrenchStamped:
                sent[0] += 1
                pub.publish(msg)
                assert probe.wait_for(lambda: len(cmds) >= sent[0], 10), proc.output()
                reply = cmds[-1][1]
                assert reply.header.stamp == msg.header.stamp
                return reply

            dt = 0.02
            t = 1.0
            for _ in range(5):
                t += dt
                good = send(_state(t))
            assert abs(good.wrench.torque.y) > 0.0
            assert _diag_levels(probe)[-1][0] == b'\x00'
            # 1) NaN in the state: zero torque, ERROR naming the cause.
            bad = _state(t + dt)
            bad.pose.pose.position.z = math.nan
            assert send(bad).wrench.torque.y == 0.0
            probe.wait_for(lambda: 'NaN' in _diag_levels(probe)[-1][1], 5)
            level, text = _diag_levels(probe)[-1]
            assert level == b'\x02' and 'NaN' in text
            n_int = len(probe.messages(contract.CONTROLLER_INTERNALS))
            # Recovery with the next good state.
            t += 2 * dt
            assert send(_state(t)).wrench.torque.y != 0.0
            probe.wait_for(lambda: _diag_levels(probe)[-1][0] == b'\x00', 5)
            assert 'recovered' in _diag_levels(probe)[-1][1]
            # 2) A stamp that goes backwards.
            assert send(_state(t - 0.5)).wrench.torque.y == 0.0
            probe.wait_for(lambda: 'backwards' in _diag_levels(probe)[-1][1], 5)
            assert _diag_levels(probe)[-1][0] == b'\x02'
            t += dt
            assert send(_state(t)).wrench.torque.y != 0.0
            probe.wait_for(lambda: _diag_levels(probe)[-1][0] == b'\x00', 5)
            # 3) A silent stream: after state_timeout, ERROR 'no state'.
            time.sleep(0.8)
            probe.wait_for(lambda: 'no state' in _diag_levels(probe)[-1][1], 5)
            assert _diag_levels(probe)[-1][0] == b'\x02'
            t += dt
            assert send(_state(t)).wrench.torque.y != 0.0
            probe.wait_for(lambda: _diag_levels(probe)[-1][0] == b'\x00', 5)
            assert _diag_levels(probe)[-1][0] == b'\x00'
            # Bad states did not step the law (one internals message per good state only).
            ints = probe.messages(contract.CONTROLLER_INTERNALS)
            assert len(ints) == 5 + 1 + 1 + 1 and n_int == 5
            for m in ints:
                assert np.all(np.isfinite(m.data))
        finally:
            assert proc.stop() == 0, proc.output()


def test_safe_state_free_running_commands_zero(config_dir: Path, tmp_path: Path,
                                               ros_env: dict) -> None:
    extra = _params_file(tmp_path, '    state_timeout: 0.3\n    rate_hz: 50.0\n')
    with Probe() as probe:
        cmds = probe.record(contract.CMD_PITCH_TORQUE, WrenchStamped, contract.QOS_COMMAND)
        probe.record(contract.DIAGNOSTICS, DiagnosticArray, contract.QOS_DIAGNOSTICS)
        pub = probe.publisher(contract.ODOM, Odometry, contract.QOS_STATE)
        proc = _start(config_dir, tmp_path, ros_env, extra)
        try:
            assert probe.wait_for(lambda: pub.get_subscription_count() > 0, 30), proc.output()
            t = 0.0
            for _ in range(25):    # 0.5 s of states at 50 Hz
                t += 0.02
                pub.publish(_state(t, z=11.0))
                time.sleep(0.02)
            n_live = len(cmds)
            assert n_live > 5 and any(m.wrench.torque.y != 0.0 for _, m in cmds[-5:])
            time.sleep(0.8)   # silent stream
            probe.wait_for(lambda: 'no state' in _diag_levels(probe)[-1][1], 5)
            assert _diag_levels(probe)[-1][0] == b'\x02'
            time.sleep(0.2)
            tail = [m.wrench.torque.y for _, m in cmds[-5:]]
            assert tail == [0.0] * 5      # the timer keeps commanding zero torque
        finally:
            assert proc.stop() == 0, proc.output()


def test_depth_reference_from_topic_through_prefilter(config_dir: Path, tmp_path: Path,
                                                      ros_env: dict) -> None:
    from std_msgs.msg import Float64
    w = 0.5
    extra = _params_file(tmp_path, '    lockstep: true\n    state_timeout: 5.0\n'
                                   '    reference.mode: topic\n'
                                   f'    reference.prefilter_omega: {w}\n')
    with Probe() as probe:
        cmds = probe.record(contract.CMD_PITCH_TORQUE, WrenchStamped, contract.QOS_COMMAND)
        ints = probe.record(contract.CONTROLLER_INTERNALS, Float64MultiArray,
                            contract.QOS_INTERNALS)
        pub = probe.publisher(contract.ODOM, Odometry, contract.QOS_STATE)
        ref_pub = probe.publisher(contract.REFERENCE_DEPTH, Float64, contract.QOS_REFERENCE)
        proc = _start(config_dir, tmp_path, ros_env, extra)
        try:
            assert probe.wait_for(lambda: pub.get_subscription_count() > 0 and probe.
                                  publishers_matched(contract.CMD_PITCH_TORQUE) > 0 and
                                  ref_pub.get_subscription_count() > 0, 30), proc.output()
            ref_pub.publish(Float64(data=13.0))
            time.sleep(0.3)
            for k in range(1, 101):
                pub.publish(_state(0.02 * k, z=10.0))
                assert probe.wait_for(lambda: len(cmds) >= k, 10), proc.output()
            probe.wait_for(lambda: len(ints) >= 100, 5)
        finally:
            assert proc.stop() == 0, proc.output()
    rows = [cv.labelled_array_to_dict(m) for m in probe.messages(contract.CONTROLLER_INTERNALS)]
    z_d = np.array([r['z_d'] for r in rows])
    # Analytic step response of w^3/(s+w)^3 from rest at 10 m towards 13 m (exact at the
    # samples: the prefilter is a zero-order-hold discretisation of a constant input).
    # The set-point takes effect at the first state after the node took it from DDS: on a
    # loaded machine that can be a few states late (z_d still exactly at rest before it).
    onset = int(np.argmax(np.abs(z_d - 10.0) > 1e-12))   # states before the set-point
    assert onset <= 5, z_d[:8]
    np.testing.assert_allclose(z_d[:onset], 10.0, rtol=0, atol=1e-12)
    tk = 0.02 * np.arange(1, 101 - onset)
    expected = 10.0 + 3.0 * (1.0 - np.exp(-w * tk) * (1.0 + w * tk + (w * tk) ** 2 / 2))
    np.testing.assert_allclose(z_d[onset:], expected, rtol=0, atol=1e-9)


def test_best_effort_navigation_source(config_dir: Path, tmp_path: Path,
                                       ros_env: dict) -> None:
    """A nav filter publishing sensor-data QoS (best effort) drives the controller only
    when ``state_reliability: best_effort``; the reliable default does not match it."""
    for reliability, expect_match in (('reliable', False), ('best_effort', True)):
        extra = _params_file(tmp_path, f'    rate_hz: 50.0\n    state_reliability: '
                             f'{reliability}\n', name=f'ctl_{reliability}.yaml')
        with Probe() as probe:
            cmds = probe.record(contract.CMD_PITCH_TORQUE, WrenchStamped, contract.QOS_COMMAND)
            pub = probe.publisher(contract.ODOM, Odometry, contract.QOS_STATE_BEST_EFFORT)
            proc = _start(config_dir, tmp_path, ros_env, extra)
            try:
                assert probe.wait_for(lambda: len(cmds) > 0, 30), proc.output()
                time.sleep(0.5)   # discovery settles: a reliable reader never matches
                assert (pub.get_subscription_count() > 0) == expect_match
                t = 0.0
                for _ in range(25):
                    t += 0.02
                    pub.publish(_state(t, z=11.0))
                    time.sleep(0.02)
                time.sleep(0.1)
                live = any(m.wrench.torque.y != 0.0 for _, m in cmds[-10:])
                assert live == expect_match, (reliability, cmds[-3:])
            finally:
                assert proc.stop() == 0, proc.output()

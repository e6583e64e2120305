"""Simulator node in a real DDS graph: parameters, lockstep ticks, frames, command timeout."""
from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from auv_dive_ros import conversions as cv
from auv_dive_ros import contract
from auv_dive_sim import frames
from ros_probe import Probe
from auv_dive_bringup.processes import start_node

pytestmark = pytest.mark.ros
NODE = 'auv_dive_simulator'


def _params(tmp_path: Path, body: str, name: str = 'sim.yaml') -> Path:
    path = tmp_path / name
    path.write_text(f'{NODE}:\n  ros__parameters:\n' + body)
    return path


def _start(config_dir: Path, tmp_path: Path, ros_env: dict, extra: Path):
    args = ['--params-file', str(config_dir / 'simulator.yaml'), '--params-file', str(extra)]
    return start_node('simulator', 'auv_dive_sim.node', args, env=ros_env,
                      log_path=tmp_path / 'sim.log')


def test_refuses_invalid_params_file(config_dir: Path, tmp_path: Path, ros_env: dict) -> None:
    cases = (('    dt: -0.01\n', 'dt'), ('    control_period: 0.015\n', 'control_period'),
             ('    actuator_mode: wings\n', 'actuator_mode'),
             ('    initial_eta: [0.0, 0.0, 10.0]\n', 'initial_eta'),
             ('    dfz_gain: 1\n', 'dfz_gain'))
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
        stamps = [cv.stamp_to_nanoseconds(m.header.stamp) for m in probe.messages(contract.ODOM)]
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
        # The commanded +0.5 N m (nose up, ideal actuator) pitched the vehicle up.
        assert cv.odometry_to_state_fields(probe.messages(contract.ODOM)[-1]).eta[4] > 0.05


def test_lockstep_command_timeout_goes_neutral(config_dir: Path, tmp_path: Path,
                                               ros_env: dict) -> None:
    extra = _params(tmp_path, '    lockstep: true\n    command_timeout: 0.3\n'
                              '    actuator_mode: fins\n    fin_time_constant: 0.0\n'
                              '    fin_rate_limit: 10.0\n')
    with Probe() as probe:
        sent: list[int] = []
        pub = probe.publisher(contract.CMD_PITCH_TORQUE, WrenchStamped, contract.QOS_COMMAND)
        odom = probe.record(contract.ODOM, Odometry, contract.QOS_STATE,
                            _reply(probe, pub, sent, tau=-2.0, stop_after=50))
        fins = probe.record(contract.FINS, JointState, contract.QOS_STATE)
        probe.record(contract.DIAGNOSTICS, DiagnosticArray, contract.QOS_DIAGNOSTICS)
        proc = _start(config_dir, tmp_path, ros_env, extra)
        try:
            assert probe.wait_for(lambda: len(sent) >= 50, 30), proc.output()
            ds_live = cv.joint_state_to_fins(fins[49][1])[0]
            assert ds_live > 0.1      # -2 N m (nose down) -> positive stern plane
            n0 = len(odom)
            time.sleep(2.0)
            # The simulator kept running (real-time pace) with neutral fins ...
            assert len(odom) > n0 + 20, proc.output()
            stamps = [cv.stamp_to_nanoseconds(m.header.stamp) for m in probe.messages(
                contract.ODOM)]
            assert stamps == [k * 20_000_000 for k in range(len(stamps))]
            assert cv.joint_state_to_fins(fins[-1][1])[0] == 0.0
            # ... and said so on /diagnostics.
            diags = [m.status[0] for m in probe.messages(contract.DIAGNOSTICS)
                     if m.status and m.status[0].hardware_id == NODE]
            assert any(s.level == b'\x02' and 'command timeout' in s.message for s in diags)
            # Invalid live update refused, old value kept.
            res = probe.set_parameters(NODE, {'command_timeout': -1.0})
            assert not res[0].successful
            assert probe.get_parameters(NODE, ['command_timeout']) == [0.3]
            res = probe.set_parameters(NODE, {'dt': 0.05})
            assert not res[0].successful     # read-only while running
        finally:
            assert proc.stop() == 0, proc.output()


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

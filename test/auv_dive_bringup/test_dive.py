"""The multi-process closed loop over DDS: lockstep = headless runner, one command per
period, controller killed mid-run, and the one-command bringup end to end."""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState

from auv_dive_sim import scenario as headless
from auv_dive_control.laws import make_controller
from auv_dive_control.params import load_params_file, validate
from auv_dive_control.state import VehicleState
from auv_dive_bringup import dive as bringup
from auv_dive_ros import conversions as cv
from auv_dive_ros import contract
from ros_probe import Probe
from auv_dive_bringup.processes import start_node

pytestmark = pytest.mark.ros


def _raw_velocity_state(meas) -> VehicleState:
    """The state with the core's nu, which lacks the exogenous dfz part of z'."""
    return VehicleState(float(meas.t), np.array(meas.eta, dtype=float),
                        np.array(meas.nu, dtype=float), float(meas.z_dot),
                        float(meas.pitch_torque))


def _start_loop(tmp_path: Path, ros_env: dict, config_dir: Path, cfg, sim_extra=None,
                wait=None, ctl_wait=None):
    sim = bringup.sim_parameters(cfg, lockstep=True, exit_at_end=True,
                                 wait_for=wait or ['odom:2', 'fins'])
    sim.update(sim_extra or {})
    sim_file = bringup.write_params_file(tmp_path / 'sim.yaml', contract.SIMULATOR_NODE, sim)
    ctl = bringup.controller_node_parameters(cfg, lockstep=True,
                                             wait_for=ctl_wait or ['cmd/pitch_torque:2'])
    ctl_file = bringup.write_params_file(tmp_path / 'ctl.yaml', contract.CONTROLLER_NODE, ctl)
    controller = start_node('controller', 'auv_dive_control.node',
                            ['--params-file', str(config_dir / 'controller_robust.yaml'),
                             '--params-file', str(ctl_file)], ros_env,
                            tmp_path / 'controller.log')
    simulator = start_node('simulator', 'auv_dive_sim.node', ['--params-file', str(sim_file)],
                           ros_env, tmp_path / 'sim.log')
    return simulator, controller


def test_lockstep_dds_loop_reproduces_headless_runner(tmp_path: Path, ros_env: dict,
                                                      config_dir: Path,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    cfg = headless.load_scenario(config_dir / 'scenario_paper.yaml').replace(duration=30.0)
    with Probe() as probe:
        cmds = probe.record(contract.CMD_PITCH_TORQUE, WrenchStamped, contract.QOS_COMMAND)
        odom = probe.record(contract.ODOM, Odometry, contract.QOS_STATE)
        probe.record(contract.FINS, JointState, contract.QOS_STATE)
        simulator, controller = _start_loop(tmp_path, ros_env, config_dir, cfg)
        try:
            assert simulator.wait(120) == 0, simulator.output()
            probe.wait_for(lambda: len(cmds) >= 1501 and len(odom) >= 1501, 5)
        finally:
            simulator.stop()
            assert controller.stop() == 0, controller.output()
    n = int(round(cfg.duration * cfg.control_rate_hz))
    cmd_ns = [cv.stamp_to_nanoseconds(m.header.stamp) for _, m in cmds]
    # Exactly one command per published state (t_0 .. t_n, the last one unused by the
    # simulator): no missed or doubled ticks.
    assert cmd_ns == [k * 20_000_000 for k in range(n + 1)]
    tau_dds = np.array([cv.wrench_to_pitch_torque(m) for _, m in cmds])[:n]
    z_dds = np.array([cv.odometry_to_state_fields(m).eta[2] for _, m in odom])[:n]
    # Headless: same Plant stepping and controller step sequence, with the state as the
    # ROS edge defines it (velocity over ground, which carries the exogenous dfz).
    params = validate(load_params_file(config_dir / 'controller_robust.yaml'),
                      strict_types=True)
    log = headless.run_scenario(make_controller(params), cfg)
    assert len(log.columns['t']) == n
    # Floating-point noise only: the ENU round trip differs from the core by ~1e-16.
    np.testing.assert_allclose(z_dds, log.columns['z'], rtol=0, atol=1e-9)
    np.testing.assert_allclose(tau_dds, log.columns['tau_cmd'], rtol=0, atol=1e-8)
    assert np.max(np.abs(tau_dds)) > 0.5          # the loop did something
    # The comparison is sensitive: a runner fed nu without the dfz part differs.
    monkeypatch.setattr(headless, 'measurement_to_state', _raw_velocity_state)
    raw = headless.run_scenario(make_controller(params), cfg)
    assert np.max(np.abs(raw.columns['tau_cmd'] - tau_dds)) > 1e-6


def test_killing_the_controller_leaves_the_simulator_running_neutral(
        tmp_path: Path, ros_env: dict, config_dir: Path) -> None:
    cfg = headless.load_scenario(config_dir / 'scenario_paper.yaml').replace(duration=1e6)
    with Probe() as probe:
        odom = probe.record(contract.ODOM, Odometry, contract.QOS_STATE)
        fins = probe.record(contract.FINS, JointState, contract.QOS_STATE)
        probe.record(contract.DIAGNOSTICS, DiagnosticArray, contract.QOS_DIAGNOSTICS)
        simulator, controller = _start_loop(
            tmp_path, ros_env, config_dir, cfg,
            sim_extra={'command_timeout': 0.3, 'exit_at_end': False,
                       'fin_time_constant': 0.0, 'fin_rate_limit': 10.0},
            wait=['odom:2', 'fins', 'diagnostics'], ctl_wait=['cmd/pitch_torque'])
        try:
            assert probe.wait_for(lambda: len(odom) > 500, 60), simulator.output()
            assert any(abs(cv.joint_state_to_fins(m)[0]) > 1e-3 for _, m in fins[-100:])
            controller.proc.kill()                 # SIGKILL: no goodbye
            controller.wait(10)
            time.sleep(2.0)
            n_after = len(odom)
            time.sleep(1.0)
            assert len(odom) >= n_after + 20, 'simulator stopped after the controller died'
            assert simulator.running()
            assert cv.joint_state_to_fins(fins[-1][1])[0] == 0.0      # neutral fins
            stamps = [cv.stamp_to_nanoseconds(m.header.stamp) for m in probe.messages(
                contract.ODOM)]
            assert stamps == [k * 20_000_000 for k in range(len(stamps))]
            diags = [m.status[0] for m in probe.messages(contract.DIAGNOSTICS)
                     if m.status and m.status[0].hardware_id == contract.SIMULATOR_NODE]
            assert any(s.level == b'\x02' and 'command timeout' in s.message for s in diags)
        finally:
            assert simulator.stop() == 0, simulator.output()
            controller.stop()


def test_bringup_end_to_end(tmp_path: Path, ros_env: dict, capsys) -> None:
    code = bringup.main(['--out', str(tmp_path / 'run'), '--duration', '12'])
    out = capsys.readouterr().out
    assert code == 0, out
    assert 'real-time factor' in out and 'RMS e_z' in out
    from auv_dive_bag.report import run_log_from_bag
    log = run_log_from_bag(tmp_path / 'run' / 'bag')
    # Every control period of the run (t_0 .. t_599; the final state at t = 12 s starts
    # no period and is left out) is in the bag with its command.
    assert len(log.columns['t']) == 600
    assert np.all(np.isfinite(log.columns['tau_cmd']))
    assert (tmp_path / 'run' / 'summary.txt').exists()
    assert list((tmp_path / 'run' / 'plots').glob('*.png'))

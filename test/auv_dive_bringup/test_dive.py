"""The multi-process closed loop over DDS: lockstep = headless runner, one command per
period, controller killed mid-run, and the one-command bringup end to end."""
from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState

from auv_dive_sim import scenario as headless
from auv_dive_control.laws import make_controller
from auv_dive_control.runtime import ControllerRuntime
from auv_dive_control.params import load_params_file, validate
from auv_dive_control.state import VehicleState
from auv_dive_bringup import dive as bringup
from auv_dive_bringup import plan as bringup_plan
from auv_dive_ros import conversions as cv
from auv_dive_ros import contract
from ros_probe import Probe
from auv_dive_bringup.processes import start_node
from auv_dive_bag.reader import open_bag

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


def _as_node(params: Any, cfg: Any) -> ControllerRuntime:
    """The runtime as the controller node runs it by default (no achieved torque)."""
    return ControllerRuntime.headless(make_controller(params), cfg.control_rate_hz,
                                      reference=cfg.reference(), use_achieved_torque=False)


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
    # the node by default (use_achieved_torque false) gives the law no achieved torque
    log = headless.run_scenario(_as_node(params, cfg), cfg)
    assert len(log.columns['t']) == n
    # Floating-point noise only: the ENU round trip differs from the core by ~1e-16.
    np.testing.assert_allclose(z_dds, log.columns['z'], rtol=0, atol=1e-9)
    np.testing.assert_allclose(tau_dds, log.columns['tau_cmd'], rtol=0, atol=1e-8)
    assert np.max(np.abs(tau_dds)) > 0.5          # the loop did something
    # The comparison is sensitive: a runner fed nu without the dfz part differs.
    monkeypatch.setattr(headless, 'measurement_to_state', _raw_velocity_state)
    raw = headless.run_scenario(_as_node(params, cfg), cfg)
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


def _log(run: Path, label: str) -> str:
    return (run / 'logs' / f'{label.replace("/", "_")}.log').read_text()


def _no_tracebacks(run: Path) -> None:
    for log in (run / 'logs').glob('*.log'):
        text = log.read_text()
        for bad in ('Traceback', 'FATAL', 'KeyboardInterrupt'):
            assert bad not in text, f'{log.name}:\n{text}'


def test_bringup_without_recording_starts_at_once(tmp_path: Path, ros_env: dict,
                                                  capsys) -> None:
    code = bringup.main(['--out', str(tmp_path / 'run'), '--duration', '4', '--no-record'])
    out = capsys.readouterr().out
    assert code == 0, out
    assert not (tmp_path / 'run' / 'bag').exists()
    # Nobody waits for a recorder that is not there (the old launch file stalled 20 s).
    sim = _log(tmp_path / 'run', 'simulator')
    assert 'run finished at t = 4.000 s' in sim and 'not all matched' not in sim, sim
    assert 'not all matched' not in _log(tmp_path / 'run', 'controller')
    _no_tracebacks(tmp_path / 'run')


def test_bringup_under_a_namespace(tmp_path: Path, ros_env: dict, capsys) -> None:
    code = bringup.main(['--out', str(tmp_path / 'run'), '--duration', '4',
                         '--namespace', '/auv1'])
    out = capsys.readouterr().out
    assert code == 0, out
    bag = open_bag(tmp_path / 'run' / 'bag')
    counts = {t: i.count for t, i in bag.topics.items()}
    # /clock and /diagnostics stay absolute; the vehicle's topics move with the namespace.
    assert counts['/clock'] == 201 and counts['/auv1/odom'] == 201, counts
    assert counts['/auv1/cmd/pitch_torque'] == 201 and counts['/diagnostics'] > 0
    assert not [t for t in counts if t.startswith('/auv1/clock') or t == '/odom']
    assert 'RMS e_z' in out        # the report finds the namespaced topics


def test_bringup_fails_fast_when_a_node_dies(tmp_path: Path, ros_env: dict) -> None:
    plan = bringup_plan.plan_run(bringup_plan.RunOptions(out=tmp_path / 'run', duration=600.0))
    import threading

    def kill_when_running(procs) -> None:
        def kill() -> None:
            deadline = time.monotonic() + 120
            while time.monotonic() < deadline and not (
                    'law robust' in procs['controller'].output()
                    and 'lockstep, control period' in procs['simulator'].output()):
                time.sleep(0.05)
            procs['controller'].proc.kill()
        threading.Thread(target=kill, daemon=True).start()

    t0 = time.monotonic()
    result, procs = bringup.run_plan(plan, on_start=kill_when_running)
    assert not result.ok
    assert result.failure == 'controller exited with code -9 during the run'
    assert time.monotonic() - t0 < 120 < plan.run_timeout
    assert result.codes['simulator'] == 0 and result.codes['recorder'] == 0, result.codes


def test_ctrl_c_stops_the_bringup_cleanly(tmp_path: Path, ros_env: dict) -> None:
    """A terminal's Ctrl-C (SIGINT to the whole process group) mid-run: every node exits 0,
    no traceback, the bag is closed and readable, dive exits 130."""
    import os
    import signal
    import subprocess
    import sys
    run = tmp_path / 'run'
    proc = subprocess.Popen([sys.executable, '-m', 'auv_dive_bringup.dive', '--out', str(run),
                             '--duration', '600'], env=ros_env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            bag = run / 'bag'
            if list(bag.glob('*.mcap')) and sum(f.stat().st_size for f in bag.glob('*')) > 4e4:
                break
            time.sleep(0.1)
        else:
            pytest.fail('the run never started recording')
        os.killpg(proc.pid, signal.SIGINT)
        out, _ = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, out
    for label in ('simulator', 'controller', 'recorder'):
        assert f'  {label}: ok' in out, out
    assert 'INTERRUPTED' in out
    _no_tracebacks(run)
    bag = open_bag(run / 'bag', strict=True)       # finished: summary and footer written
    assert bag.finished and bag.topics['/odom'].count > 100
    assert (run / 'bag' / 'metadata.yaml').exists()


def _vehicle_errors(bag_dir: Path, ns: str) -> tuple[int, float, float]:
    """(states, RMS e_z after 2 s, mean z_d) of one vehicle's controller/internals."""
    rows = []
    for _, msg in open_bag(bag_dir).decoded([f'{ns}/controller/internals']):
        labels = msg.layout.dim[0].label.split(',')
        rows.append((msg.data[labels.index('t')], msg.data[labels.index('e_z')],
                     msg.data[labels.index('z_d')]))
    arr = np.array(rows)
    late = arr[arr[:, 0] >= 2.0]
    return len(arr), float(np.sqrt(np.mean(late[:, 1] ** 2))), float(np.mean(arr[:, 2]))


def _safe_rows(bag_dir: Path, ns: str) -> int:
    """Rows of one vehicle's controller/internals with safe = 1."""
    n = 0
    for _, msg in open_bag(bag_dir).decoded([f'{ns}/controller/internals']):
        n += msg.data[msg.layout.dim[0].label.split(',').index('safe')] > 0.5
    return n


def _clock_times(bag_dir: Path) -> list[tuple[int, int]]:
    """(clock time ns, publish time ns) of every /clock message, in recording order."""
    return [(msg.clock.sec * 1_000_000_000 + msg.clock.nanosec, raw.publish_time)
            for raw, msg in open_bag(bag_dir).decoded(['/clock'])]


def _first_of_each_clock(bag_dir: Path) -> dict[int, int]:
    """Clock time -> publish time of its first message."""
    out: dict[int, int] = {}
    for t, sent in _clock_times(bag_dir):
        if t not in out or sent < out[t]:
            out[t] = sent
    return out


def _repeats_of_the_first(bag_dir: Path) -> int:
    """How many /clock messages repeat the first clock time (and no other is repeated)."""
    times = [t for t, _ in _clock_times(bag_dir)]
    first = min(times)
    assert all(times.count(t) == 1 for t in set(times) if t != first), 'a later clock repeats'
    return times.count(first) - 1


def test_two_vehicles_in_one_graph_one_bag(tmp_path: Path, ros_env: dict) -> None:
    plan = bringup_plan.plan_run(bringup_plan.RunOptions(
        out=tmp_path / 'run', duration=8.0, vehicles=('auv1', 'auv2'),
        vehicle_params={'auv2': {'controller': {'reference.mean': 12.0},
                                 'simulator': {'initial_eta': [0.0, 0.0, 12.0, 0.0, 0.0,
                                                               0.0]}}}))
    result, procs = bringup.run_plan(plan)
    assert result.ok, (result.failure, {k: p.output()[-2000:] for k, p in procs.items()})
    counts = {t: i.count for t, i in open_bag(plan.bag).topics.items()}
    for ns in ('/auv1', '/auv2'):
        assert counts[f'{ns}/odom'] == 401 and counts[f'{ns}/cmd/pitch_torque'] == 401, counts
    # one clock, from auv1's simulator; its first time may repeat while auv2 has not
    # published (the owner publishes it again, doc/nodes.md "Namespaces and a shared clock")
    clock = _first_of_each_clock(plan.bag)
    assert len(clock) == 401 and counts['/clock'] - 401 == _repeats_of_the_first(plan.bag)
    n1, rms1, zd1 = _vehicle_errors(plan.bag, '/auv1')
    n2, rms2, zd2 = _vehicle_errors(plan.bag, '/auv2')
    assert n1 == n2 == 401
    assert rms1 < 1.0 and rms2 < 1.0, (rms1, rms2)   # both track their own reference
    assert zd2 - zd1 == pytest.approx(2.0, abs=0.05)
    # One time for both: neither controller saw a state ahead of the shared clock (it
    # would go safe), and by the DDS source stamps (one system clock) auv2 published its
    # state of t after the clock reached t, the owner the clock of t + T after that state.
    for ns in ('/auv1', '/auv2'):
        assert _safe_rows(plan.bag, ns) == 0, ns
    bag = open_bag(plan.bag)
    sent = {'/clock': sorted(clock.values()),
            '/auv2/odom': sorted(r.publish_time for r in bag.messages(['/auv2/odom']))}
    order = [t for pair in zip(sent['/clock'], sent['/auv2/odom']) for t in pair]
    assert len(order) == 802 and order == sorted(order)
    _no_tracebacks(plan.out)

"""The Jazzy main loop of the nodes: SIGINT/SIGTERM end a node cleanly (exit 0, no traceback,
no FATAL from the executor) at any moment, during start-up too, and wait specs use the
contract's names."""
from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from nav_msgs.msg import Odometry

from auv_dive_ros import contract
from auv_dive_ros import conversions as cv
from auv_dive_ros.main_loop import parse_wait_spec, wait_key
from ros_probe import Probe


def test_wait_specs_use_the_contract_names() -> None:
    assert parse_wait_spec(['odom:2', 'clock', '/diagnostics', '', '/fins']) == {
        'odom': 2, 'clock': 1, 'diagnostics': 1, 'fins': 1}
    assert parse_wait_spec(['odom', 'odom:3', 'odom:2']) == {'odom': 3}
    # The nodes key their publishers by the contract name without its slash.
    assert wait_key(contract.CLOCK) == 'clock' == contract.CLOCK.lstrip('/')
    assert wait_key('cmd/pitch_torque') == 'cmd/pitch_torque'
    for bad in ('odom:0', 'odom:x', ':2', '/'):
        with pytest.raises(ValueError, match="'topic' or 'topic:count'"):
            parse_wait_spec([bad])


def _start(module: str, args: list[str], env: dict[str, str]) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, '-m', module, '--ros-args', *args], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _stop(proc: subprocess.Popen[str], signals: list[int]) -> tuple[int, str]:
    for i, sig in enumerate(signals):
        if i:
            time.sleep(0.02)       # ros2 launch's SIGINT right after the terminal's
        proc.send_signal(sig)
    out, _ = proc.communicate(timeout=30)
    return proc.returncode, out


def _clean(code: int, out: str) -> None:
    assert code == 0, out
    for bad in ('Traceback', 'FATAL', 'Exception in', 'KeyboardInterrupt'):
        assert bad not in out, out


@pytest.mark.ros
@pytest.mark.parametrize('signals', [[signal.SIGINT], [signal.SIGINT, signal.SIGINT],
                                     [signal.SIGTERM]], ids=['int', 'int-int', 'term'])
def test_simulator_stops_cleanly_while_running(ros_env: dict, signals: list[int]) -> None:
    with Probe() as probe:
        odom = probe.record(contract.ODOM, Odometry, contract.QOS_STATE)
        proc = _start('auv_dive_sim.node', ['-p', "wait_for_subscribers:=['odom']",
                                            '-p', 'real_time_factor:=5.0'], ros_env)
        try:
            assert probe.wait_for(lambda: len(odom) > 50, 60), 'simulator never published'
        finally:
            code, out = _stop(proc, signals)
    _clean(code, out)


@pytest.mark.ros
def test_controller_stops_cleanly_while_stepping(ros_env: dict, tmp_path: Path,
                                                 config_dir: Path) -> None:
    """Its 50 Hz timer, watchdog and diagnostics timers fire while the signal lands."""
    from geometry_msgs.msg import WrenchStamped
    for k in range(3):
        with Probe() as probe:
            cmds = probe.record(contract.CMD_PITCH_TORQUE, WrenchStamped, contract.QOS_COMMAND)
            pub = probe.publisher(contract.ODOM, Odometry, contract.QOS_STATE)
            proc = _start('auv_dive_control.node',
                          ['--params-file', str(config_dir / 'controller_robust.yaml')],
                          ros_env)
            try:
                t = 0.0
                deadline = time.monotonic() + 60
                while len(cmds) < 20 + 10 * k and time.monotonic() < deadline:
                    t += 0.02
                    pub.publish(cv.state_to_odometry(t, [0, 0, 10, 0, 0, 0],
                                                     [1.54, 0, 0, 0, 0, 0], 0.0))
                    time.sleep(0.005)
                assert len(cmds) >= 20, 'controller never commanded'
            finally:
                code, out = _stop(proc, [signal.SIGINT] * (1 + k % 2))
        _clean(code, out)


@pytest.mark.ros
def test_a_node_stops_cleanly_while_waiting_at_start(ros_env: dict) -> None:
    """Ctrl-C during the start-up wait for subscribers ends it at once, exit 0."""
    proc = _start('auv_dive_sim.node', ['-p', "wait_for_subscribers:=['odom:5']",
                                        '-p', 'start_timeout:=300.0'], ros_env)
    with Probe() as probe:
        # The node is up when its diagnostics publisher appears on the graph.
        assert probe.wait_for(lambda: contract.ODOM in {
            n.lstrip('/') for n, _ in probe.node.get_topic_names_and_types()}, 60)
    t0 = time.monotonic()
    code, out = _stop(proc, [signal.SIGINT])
    assert time.monotonic() - t0 < 10.0
    _clean(code, out)


def _catches(pid: int, sig: int) -> bool:
    """True once the process has a handler for ``sig`` (Linux /proc SigCgt mask)."""
    try:
        status = Path(f'/proc/{pid}/status').read_text()
    except OSError:
        return False
    mask = int(next(ln.split()[1] for ln in status.splitlines() if ln.startswith('SigCgt:')),
               16)
    return bool(mask >> (sig - 1) & 1)


@pytest.mark.ros
def test_entry_point_is_interruptible_while_importing(ros_env: dict) -> None:
    """The console scripts go through auv_dive_bringup.entry_points, which takes SIGTERM
    and SIGINT first: a SIGINT that lands while rclpy and numpy are still being imported
    is a quiet exit 0 (Python's default: a KeyboardInterrupt traceback, exit -2)."""
    proc = subprocess.Popen([sys.executable, '-m', 'auv_dive_bringup.entry_points',
                             'simulator', '--ros-args', '-p', 'start_timeout:=300.0'],
                            env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)
    deadline = time.monotonic() + 30
    while not _catches(proc.pid, signal.SIGTERM) and time.monotonic() < deadline:
        time.sleep(0.001)
    code, out = _stop(proc, [signal.SIGINT])
    _clean(code, out)

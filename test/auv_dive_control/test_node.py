"""Controller node in a real DDS graph: the runtime behind a thin shell, every case over DDS."""
from __future__ import annotations

import json
import math
import re
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64, Float64MultiArray

from auv_dive_bringup.processes import NodeProcess, start_node
from auv_dive_ros import contract
from auv_dive_ros import conversions as cv
from ros_probe import Probe

pytestmark = pytest.mark.ros
NODE = 'auv_dive_controller'
HERE = Path(__file__).resolve().parent
OK, WARN, ERROR = b'\x00', b'\x01', b'\x02'
# The mechanics tests feed fixed fake states: the reference stage (governor, envelope) and
# the law's infeasible-reference report (a WARN) are not what they check, so they are off.
NO_STAGE = '    governor.enabled: false\n    envelope.enabled: false\n    infeasible.e_z: 1000.0\n'


def _params_file(tmp_path: Path, body: str, name: str = 'ctl.yaml') -> Path:
    path = tmp_path / name
    path.write_text(f'{NODE}:\n  ros__parameters:\n' + body)
    return path


def _start(config_dir: Path, tmp_path: Path, ros_env: dict, extra: Path,
           more: list[str] | None = None, lifecycle: bool = False) -> NodeProcess:
    args = ['--params-file', str(config_dir / 'controller_robust.yaml'),
            '--params-file', str(extra), *(more or [])]
    return start_node('controller', 'auv_dive_control.node', args, env=ros_env,
                      log_path=tmp_path / f'controller_{extra.stem}.log',
                      extra_args=['--lifecycle'] if lifecycle else None)


def _state(t: float, z: float = 10.5, theta: float = 0.02, q: float = 0.0) -> Odometry:
    eta = [0.0, 0.0, z, 0.0, theta, 0.0]
    nu = [1.54, 0.0, 0.0, 0.0, q, 0.0]
    return cv.state_to_odometry(t, eta, nu, -1.54 * math.sin(theta))


def _stamped(msg: Odometry, sec: int, nanosec: int = 0) -> Odometry:
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    return msg


def _diags(probe: Probe) -> list[tuple[bytes, str, dict[str, str]]]:
    out = []
    for m in probe.messages(contract.DIAGNOSTICS):
        for st in m.status:
            if st.hardware_id == NODE:
                out.append((st.level, st.message, {kv.key: kv.value for kv in st.values}))
    return out


def _wait_diag(probe: Probe, pred: Callable[[bytes, str, dict[str, str]], bool],
               timeout: float = 15.0) -> tuple[bytes, str, dict[str, str]]:
    """Wait until the latest status satisfies ``pred``; return it."""
    def ok() -> bool:
        d = _diags(probe)
        return bool(d) and pred(*d[-1])
    assert probe.wait_for(ok, timeout), _diags(probe)[-5:]
    return _diags(probe)[-1]


def _row(msg: Float64MultiArray) -> dict[str, float]:
    """The runtime's columns of an internals row (the law's names may repeat one)."""
    names = cv.labelled_array_names(msg)
    assert names[:6] == ('t', 'z_d', 'z_d_dot', 'z_d_ddot', 'tau_cmd', 'safe'), names
    return dict(zip(names[:6], msg.data[:6]))


def _rows(probe: Probe) -> list[dict[str, float]]:
    return [_row(m) for m in probe.messages(contract.CONTROLLER_INTERNALS)]


def _changes(statuses: list[tuple[bytes, str, dict[str, str]]]) -> list[tuple[bytes, str]]:
    """The status transitions (heartbeats of an unchanged status dropped)."""
    out: list[tuple[bytes, str]] = []
    for level, text, _ in statuses:
        if not out or out[-1] != (level, text):
            out.append((level, text))
    return out


class Lockstep:
    """Send a state, wait for the command that answers it."""

    def __init__(self, probe: Probe, proc: NodeProcess) -> None:
        self.probe, self.proc = probe, proc
        self.cmds = probe.record(contract.CMD_PITCH_TORQUE, WrenchStamped, contract.QOS_COMMAND)
        self.ints = probe.record(contract.CONTROLLER_INTERNALS, Float64MultiArray,
                                 contract.QOS_INTERNALS)
        probe.record(contract.DIAGNOSTICS, DiagnosticArray, contract.QOS_DIAGNOSTICS)
        self.pub = probe.publisher(contract.ODOM, Odometry, contract.QOS_STATE)

    def ready(self) -> None:
        assert self.probe.wait_for(lambda: self.pub.get_subscription_count() > 0 and self.probe
                                   .publishers_matched(contract.CMD_PITCH_TORQUE) > 0, 60), \
            self.proc.output()
        self.probe.wait_for(lambda: bool(_diags(self.probe)), 10)

    def send(self, msg: Odometry, pub: Any = None) -> float:
        """Publish ``msg`` and return the FRD torque of the command stamped like it."""
        n = len(self.cmds)
        (pub or self.pub).publish(msg)
        stamp = msg.header.stamp
        assert self.probe.wait_for(lambda: len(self.cmds) > n and any(
            m.header.stamp == stamp for _, m in self.cmds[n:]), 20), self.proc.output()
        reply = next(m for _, m in self.cmds[n:] if m.header.stamp == stamp)
        return cv.wrench_to_pitch_torque(reply)

    def rows(self) -> list[dict[str, float]]:
        return _rows(self.probe)


def test_refuses_invalid_params_file(config_dir: Path, tmp_path: Path, ros_env: dict) -> None:
    for body, name in (('    k1: -2.0\n', 'k1'), ('    k3: 2\n', 'k3'),
                       ('    rate_hz: 0.0\n', 'rate_hz'), ('    k11: 2.0\n', 'k11'),
                       ('    supervisor.depth_max: -20.0\n', 'depth_max')):
        bad = _params_file(tmp_path, body, f'bad_{name}.yaml')
        res = subprocess.run(
            [sys.executable, '-m', 'auv_dive_control.node', '--ros-args', '--params-file',
             str(config_dir / 'controller_robust.yaml'), '--params-file', str(bad)],
            env=ros_env, capture_output=True, text=True, timeout=60)
        assert res.returncode != 0, res.stderr
        assert name in res.stderr, res.stderr
        assert 'Traceback' not in res.stderr, res.stderr


def test_params_live_or_read_only(config_dir: Path, tmp_path: Path, ros_env: dict) -> None:
    extra = _params_file(tmp_path, '    k1: 0.75\n    state_timeout: 5.0\n    rate_hz: 50.0\n')
    with Probe() as probe:
        cmds = probe.record(contract.CMD_PITCH_TORQUE, WrenchStamped, contract.QOS_COMMAND)
        truth = probe.publisher(contract.SIM_TRUTH, Float64MultiArray, contract.QOS_STATE)
        proc = _start(config_dir, tmp_path, ros_env, extra)
        try:
            assert probe.wait_for(lambda: len(cmds) > 5, 60), proc.output()
            assert probe.get_parameters(NODE, ['k1', 'k2', 'law', 'lockstep']) == [
                0.75, 1.5, 'robust', False], proc.output()
            desc = probe.describe_parameters(NODE, ['k1', 'lockstep', 'rate_hz',
                                                    'start_timeout', 'supervisor.depth_max'])
            assert desc[0].floating_point_range[0].from_value == 0.0
            assert [d.read_only for d in desc] == [False, True, False, True, False]
            # Invalid live updates are refused and change nothing.
            res = probe.set_parameters(NODE, {'k1': -1.0})
            assert not res[0].successful and 'k1' in res[0].reason
            res = probe.set_parameters(NODE, {'rho.min': 60.0})   # cross-check rho.init
            assert not res[0].successful and 'rho' in res[0].reason
            for name, value in (('law', 'pid'), ('lockstep', True), ('start_timeout', 1.0),
                                ('state_reliability', 'best_effort'),
                                ('wait_for_subscribers', ['odom'])):
                assert not probe.set_parameters(NODE, {name: value})[0].successful, name
            res = probe.set_parameters(NODE, {'supervisor.depth_min': 2000.0})
            assert not res[0].successful and 'depth_min' in res[0].reason
            assert probe.get_parameters(NODE, ['k1', 'rho.min', 'law']) == [0.75, 1.0,
                                                                            'robust']
            # Valid changes apply live: a gain, the reference, the rate, the achieved torque.
            assert probe.set_parameters(NODE, {'k1': 0.9})[0].successful
            assert probe.set_parameters(NODE, {'reference.mean': 12.0})[0].successful
            assert not probe.set_parameters(NODE, {'reference.amplitude': -1.0})[0].successful
            assert probe.get_parameters(NODE, ['k1', 'reference.mean',
                                               'reference.amplitude']) == [0.9, 12.0, 3.0]
            assert truth.get_subscription_count() == 0
            assert probe.set_parameters(NODE, {'use_achieved_torque': True})[0].successful
            assert probe.wait_for(lambda: truth.get_subscription_count() == 1, 20)

            def rate(window: float = 1.5) -> float:
                n0, t0 = len(cmds), time.monotonic()
                probe.wait_for(lambda: time.monotonic() - t0 > window, window + 1)
                return (len(cmds) - n0) / (time.monotonic() - t0)
            assert rate() > 30.0
            assert probe.set_parameters(NODE, {'rate_hz': 10.0})[0].successful
            probe.wait_for(lambda: False, 0.3)          # the old timer's last period
            assert 6.0 < rate() < 14.0
        finally:
            assert proc.stop() == 0, proc.output()
    assert 'parameters updated' in proc.output()


def test_lockstep_every_stamp_and_plausibility_case(config_dir: Path, tmp_path: Path,
                                                    ros_env: dict) -> None:
    extra = _params_file(tmp_path, '    lockstep: true\n    state_timeout: 30.0\n'
                                   '    wait_for_subscribers: ["cmd/pitch_torque"]\n')
    with Probe() as probe:
        proc = _start(config_dir, tmp_path, ros_env, extra)
        g = Lockstep(probe, proc)
        try:
            g.ready()
            assert _diags(probe)[-1][:2] == (WARN, 'no state received yet')
            # The very first state stamped sec = -5: answered with zero torque, no crash.
            assert g.send(_stamped(_state(0.0), -5)) == 0.0
            _wait_diag(probe, lambda lv, text, v: text == 'safe state: negative stamp')
            t, dt = 1.0, 0.02
            for _ in range(5):
                t += dt
                good = g.send(_state(t))
            assert good != 0.0
            _wait_diag(probe, lambda lv, text, v: lv == OK)

            def bad_case(msg: Odometry, text: str, detail: str = '') -> None:
                nonlocal t
                assert g.send(msg) == 0.0, text
                lv, got, values = _wait_diag(probe, lambda lv, m, v: m == f'safe state: {text}')
                assert lv == ERROR and detail in values['fault'], values
                t += dt
                assert g.send(_state(t)) != 0.0, text           # recovery
                _wait_diag(probe, lambda lv, m, v: lv == OK)

            nan = _state(t + dt)
            nan.pose.pose.position.z = math.nan
            bad_case(nan, 'unreadable state', 'NaN')
            bad_case(_state(t + dt, z=1e300), 'implausible state', 'depth')
            deep = _state(t + dt)
            deep.twist.twist.linear.x = 1e300
            deep.twist.twist.angular.y = 1e300
            bad_case(deep, 'implausible state', 'speed')
            bad_case(_state(t + dt, z=510.5), 'state jumped', 'depth moved')
            bad_case(_state(t - 0.5), 'stamp went backwards')
            bad_case(_stamped(_state(t), int(time.time()) + 1000), 'stamp ahead of the clock')
            bad_case(_stamped(_state(t), 0), 'zero (unset) stamp')
            # A repeated stamp is answered with the held command (no safe state).
            last = g.send(_state(t))
            assert last != 0.0 and g.send(_state(t)) == last
            n_rows = len(g.ints)
            # The law never stepped on a rejected state (safe rows carry safe = 1).
            rows = g.rows()
            stepped = [r for r in rows if r['safe'] == 0.0]
            assert all(r['safe'] == 1.0 and r['tau_cmd'] == 0.0 for r in rows
                       if r not in stepped)
            assert len({r['t'] for r in stepped}) == len(stepped)
            assert all(np.isfinite(list(r.values())).all() for r in stepped)
            assert sum(r['safe'] == 1.0 for r in rows) == 8
            # Source restart (stamps back 1 s): a new episode, control within one state.
            tau0 = g.send(_state(0.1, z=12.0))
            assert tau0 != 0.0
            _wait_diag(probe, lambda lv, m, v: m == 'state source restarted: new episode')
            assert g.send(_state(0.12, z=12.0)) != 0.0
            assert len(g.ints) == n_rows + 2
            # One diagnostics change per case, not one per message: every status change
            # above is a transition, heartbeats repeat the same status.
            changes = _changes(_diags(probe))
            errors = [c for c in changes if c[0] == ERROR]
            assert len(errors) == 8, changes
            assert len(_diags(probe)) < 80
        finally:
            assert proc.stop() == 0, proc.output()
    out = proc.output()
    assert 7 <= out.count('safe state (zero torque') <= 8, out   # throttled per case
    assert 'Traceback' not in out


def test_lockstep_stale_stream_is_an_error_and_recovers(config_dir: Path, tmp_path: Path,
                                                        ros_env: dict) -> None:
    # Lockstep runs on the EventsExecutor: its steady watchdog timer must still run.
    extra = _params_file(tmp_path, '    lockstep: true\n    state_timeout: 0.3\n')
    with Probe() as probe:
        proc = _start(config_dir, tmp_path, ros_env, extra)
        g = Lockstep(probe, proc)
        try:
            g.ready()
            t = 1.0
            for _ in range(3):
                t += 0.02
                assert g.send(_state(t)) != 0.0
            lv, text, values = _wait_diag(probe, lambda lv, m, v: 'state stale' in m)
            assert lv == ERROR and 'no accepted state' in values['fault']
            t += 0.02
            assert g.send(_state(t)) != 0.0
            _wait_diag(probe, lambda lv, m, v: lv == OK)
        finally:
            assert proc.stop() == 0, proc.output()


def test_lockstep_second_publisher_ignored_and_reported(config_dir: Path, tmp_path: Path,
                                                        ros_env: dict) -> None:
    extra = _params_file(tmp_path, '    lockstep: true\n    state_timeout: 30.0\n')
    with Probe() as probe:
        proc = _start(config_dir, tmp_path, ros_env, extra)
        g = Lockstep(probe, proc)
        other = probe.publisher(contract.ODOM, Odometry, contract.QOS_STATE)
        try:
            g.ready()
            assert probe.wait_for(lambda: other.get_subscription_count() > 0, 30)
            t = 1.0
            for _ in range(3):
                t += 0.02
                g.send(_state(t))
            _wait_diag(probe, lambda lv, m, v: v.get('publishers') == '2')
            for k in range(20):                 # a second source replaying other stamps
                other.publish(_state(300.0 + 0.02 * k, z=40.0))
                t += 0.02
                assert g.send(_state(t)) != 0.0
            lv, text, values = _wait_diag(
                probe, lambda lv, m, v: int(v.get('count.second_publisher', 0)) == 20)
            assert (lv, text) == (WARN, 'second publisher on the state topic: its states '
                                        'are ignored')
            assert values['restarts'] == '0' and values['safe'] == 'False'
            assert {m.header.stamp.sec for _, m in g.cmds} < set(range(0, 300))
            assert all(r['t'] < 300.0 for r in g.rows())
        finally:
            assert proc.stop() == 0, proc.output()


def test_free_running_steps_once_per_state_holds_between_and_goes_safe(
        config_dir: Path, tmp_path: Path, ros_env: dict) -> None:
    extra = _params_file(tmp_path, '    state_timeout: 0.5\n    rate_hz: 50.0\n' + NO_STAGE)
    with Probe() as probe:
        cmds = probe.record(contract.CMD_PITCH_TORQUE, WrenchStamped, contract.QOS_COMMAND)
        ints = probe.record(contract.CONTROLLER_INTERNALS, Float64MultiArray,
                            contract.QOS_INTERNALS)
        probe.record(contract.DIAGNOSTICS, DiagnosticArray, contract.QOS_DIAGNOSTICS)
        pub = probe.publisher(contract.ODOM, Odometry, contract.QOS_STATE)
        proc = _start(config_dir, tmp_path, ros_env, extra)
        try:
            assert probe.wait_for(lambda: pub.get_subscription_count() > 0 and len(cmds) > 0,
                                  60), proc.output()
            _wait_diag(probe, lambda lv, m, v: m == 'no state received yet')
            n_sent = 15
            for k in range(n_sent):             # 10 Hz states under a 50 Hz controller
                pub.publish(_state(0.1 * (k + 1), z=11.0))
                n0 = len(ints)
                assert probe.wait_for(lambda: len(ints) > n0, 10), proc.output()
                t_next = time.monotonic() + 0.1
                probe.wait_for(lambda: time.monotonic() > t_next, 0.2)
            rows = _rows(probe)
            stepped = [r for r in rows if r['safe'] == 0.0]
            # exactly one law step per state (never re-stepped on a tick without one)
            assert [round(r['t'], 6) for r in stepped] == [round(0.1 * (k + 1), 6)
                                                           for k in range(n_sent)]
            # the commands between two states hold the last step's torque
            by_tau = {r['tau_cmd'] for r in stepped}
            live = [cv.wrench_to_pitch_torque(m) for _, m in cmds[-20:]]
            assert set(live) <= by_tau | {0.0} and len(cmds) > 3 * n_sent
            _wait_diag(probe, lambda lv, m, v: lv == ERROR and 'state stale' in m)
            n = len(cmds)
            assert probe.wait_for(lambda: len(cmds) > n + 5, 10)
            assert all(cv.wrench_to_pitch_torque(m) == 0.0 for _, m in cmds[n:])
            pub.publish(_state(0.1 * (n_sent + 1), z=11.0))
            _wait_diag(probe, lambda lv, m, v: lv == OK)
        finally:
            assert proc.stop() == 0, proc.output()


def test_free_running_flood_is_coalesced_commands_keep_the_rate(
        config_dir: Path, tmp_path: Path, ros_env: dict) -> None:
    extra = _params_file(tmp_path, '    state_timeout: 1.0\n    rate_hz: 50.0\n')
    with Probe() as probe:
        cmds = probe.record(contract.CMD_PITCH_TORQUE, WrenchStamped, contract.QOS_COMMAND)
        probe.record(contract.CONTROLLER_INTERNALS, Float64MultiArray, contract.QOS_INTERNALS)
        probe.record(contract.DIAGNOSTICS, DiagnosticArray, contract.QOS_DIAGNOSTICS)
        proc = _start(config_dir, tmp_path, ros_env, extra)
        flood = None
        try:
            assert probe.wait_for(lambda: len(cmds) > 10, 60), proc.output()
            out = tmp_path / 'flood.json'
            flood = subprocess.Popen(
                [sys.executable, str(HERE / 'odom_proc.py'), '--rate', '10000', '--duration',
                 '4', '--out', str(out)], env=ros_env)
            assert flood.wait(90) == 0
            sent = json.loads(out.read_text())
            t_start = next(t for t, m in cmds if cv.wrench_to_pitch_torque(m) != 0.0)
            during = [t for t, m in cmds if t >= t_start and cv.wrench_to_pitch_torque(m) != 0.0]
            gaps = np.diff(during)
            steps = _rows(probe)
            steps = [r for r in steps if r['safe'] == 0.0]
            # the controller's own tick times (command stamps), not the probe's receipt
            stamps = [cv.stamp_to_seconds(m.header.stamp) for t, m in cmds
                      if t >= t_start and cv.wrench_to_pitch_torque(m) != 0.0]
            gaps = np.diff(stamps)
            print(f'flood: {sent["rate"]:.0f} states/s sent; {len(during)} commands, '
                  f'gaps max {gaps.max():.3f} s, p99 {np.percentile(gaps, 99):.3f} s, '
                  f'median {np.median(gaps):.4f} s; {len(steps)} law steps')
            assert sent['rate'] > 2000
            assert len(steps) < 0.2 * sent['sent']         # coalesced, not one per state
            # ~2 periods; the max stays below half the simulator's 0.5 s command timeout
            assert np.percentile(gaps, 95) <= 0.05 and gaps.max() < 0.25, gaps.max()
            _, _, values = _wait_diag(probe, lambda lv, m, v: int(v['coalesced']) > 1000)
            assert any(text.startswith('state flood') for _, text in _changes(_diags(probe)))
        finally:
            if flood is not None and flood.poll() is None:
                flood.kill()
            assert proc.stop() == 0, proc.output()


def test_free_running_restart_and_second_publisher(config_dir: Path, tmp_path: Path,
                                                   ros_env: dict) -> None:
    extra = _params_file(tmp_path, '    state_timeout: 1.0\n    rate_hz: 50.0\n')
    with Probe() as probe:
        ints = probe.record(contract.CONTROLLER_INTERNALS, Float64MultiArray,
                            contract.QOS_INTERNALS)
        probe.record(contract.DIAGNOSTICS, DiagnosticArray, contract.QOS_DIAGNOSTICS)
        pub = probe.publisher(contract.ODOM, Odometry, contract.QOS_STATE)
        other = probe.publisher(contract.ODOM, Odometry, contract.QOS_STATE)
        proc = _start(config_dir, tmp_path, ros_env, extra)
        try:
            assert probe.wait_for(lambda: pub.get_subscription_count() > 0 and
                                  other.get_subscription_count() > 0, 60), proc.output()

            def run(t0: float, n: int, z: float, also: Any = None) -> None:
                for k in range(n):
                    pub.publish(_state(t0 + 0.02 * k, z=z))
                    if also is not None:
                        also(k)
                    t_next = time.monotonic() + 0.02
                    probe.wait_for(lambda: time.monotonic() > t_next, 0.1, poll=0.002)

            run(20.0, 100, 10.5)
            assert probe.wait_for(lambda: len(ints) > 50, 10)
            # The source restarts: stamps back to 0 s, another depth.
            run(0.1, 60, 11.0)

            def steps_after_restart() -> list[dict[str, float]]:
                rows = _rows(probe)
                return [r for r in rows if r['safe'] == 0.0 and r['t'] < 10.0]
            assert probe.wait_for(lambda: len(steps_after_restart()) > 20, 10)
            first = steps_after_restart()[0]
            assert first['t'] <= 1.0                            # within 1 s of source time
            assert abs(first['z_d'] - 10.0) < 3.01              # the sinusoid at t, no bump
            _wait_diag(probe, lambda lv, m, v: int(v['restarts']) == 1)
            # A second writer publishing other states: ignored, reported.
            run(1.2, 50, 11.0, also=lambda k: other.publish(_state(500.0 + 0.02 * k, z=30.0)))
            lv, text, values = _wait_diag(
                probe, lambda lv, m, v: int(v.get('count.second_publisher', 0)) >= 45)
            rows = _rows(probe)
            assert all(r['t'] < 500.0 for r in rows if r['safe'] == 0.0)
            assert values['restarts'] == '1'
            assert any(text.startswith('second publisher') for _, text in _changes(
                _diags(probe)))
        finally:
            assert proc.stop() == 0, proc.output()


def test_free_running_timer_starvation_reaches_diagnostics(config_dir: Path, tmp_path: Path,
                                                           ros_env: dict) -> None:
    # The controller process loses the CPU for 0.4 s (SIGSTOP ... SIGCONT: what a loaded
    # machine does to it; seen for real on this 2-core machine, ticks 0.06-0.34 s late)
    # while states keep coming: its commands stop, and /diagnostics says why.
    import os
    import signal
    extra = _params_file(tmp_path, '    state_timeout: 2.0\n    rate_hz: 50.0\n' + NO_STAGE)
    with Probe() as probe:
        cmds = probe.record(contract.CMD_PITCH_TORQUE, WrenchStamped, contract.QOS_COMMAND)
        probe.record(contract.DIAGNOSTICS, DiagnosticArray, contract.QOS_DIAGNOSTICS)
        pub = probe.publisher(contract.ODOM, Odometry, contract.QOS_STATE)
        proc = _start(config_dir, tmp_path, ros_env, extra)
        t = [0.0]

        def states_for(seconds: float) -> None:
            t_end = time.monotonic() + seconds
            while time.monotonic() < t_end:
                t[0] += 0.02
                pub.publish(_state(t[0]))
                t_next = time.monotonic() + 0.02
                probe.wait_for(lambda: time.monotonic() > t_next, 0.1, poll=0.002)

        try:
            assert probe.wait_for(lambda: pub.get_subscription_count() > 0 and len(cmds) > 0,
                                  60), proc.output()
            for _ in range(60):                       # until a clean 1 s (a loaded machine
                states_for(0.5)                       # starves it by itself now and then)
                lv, text, values = _diags(probe)[-1]
                if lv == OK and text == 'controlling':
                    break
            n0 = len(cmds)
            os.kill(proc.pid, signal.SIGSTOP)
            try:
                states_for(0.4)
            finally:
                os.kill(proc.pid, signal.SIGCONT)
            lv, text, values = _wait_diag(
                probe, lambda lv, m, v: m == 'timer starvation: control tick late')
            assert lv == WARN and float(values['max_tick_gap']) >= 0.3, values
            for _ in range(60):                       # OK again after warn_hold (2 s)
                states_for(0.5)
                if _diags(probe)[-1][0] == OK:
                    break
            assert _diags(probe)[-1][:2] == (OK, 'controlling'), _diags(probe)[-3:]
            stamps = [cv.stamp_to_seconds(m.header.stamp) for _, m in cmds[n0 - 1:]]
            assert max(np.diff(stamps)) >= 0.3        # the commands really stopped
        finally:
            assert proc.stop() == 0, proc.output()


def _lifecycle(probe: Probe, transition: int | None = None, timeout: float = 20.0) -> int:
    """Trigger ``transition`` (or only read the state); return the state id after it."""
    node = probe.node
    if transition is not None:
        cli = node.create_client(ChangeState, f'/{NODE}/change_state')
        try:
            assert cli.wait_for_service(timeout_sec=timeout)
            fut = cli.call_async(ChangeState.Request(transition=Transition(id=transition)))
            assert probe.wait_for(fut.done, timeout)
            assert fut.result().success, transition
        finally:
            node.destroy_client(cli)
    cli = node.create_client(GetState, f'/{NODE}/get_state')
    try:
        assert cli.wait_for_service(timeout_sec=timeout)
        fut = cli.call_async(GetState.Request())
        assert probe.wait_for(fut.done, timeout)
        return int(fut.result().current_state.id)
    finally:
        node.destroy_client(cli)


def test_lifecycle_engage_disengage(config_dir: Path, tmp_path: Path, ros_env: dict) -> None:
    extra = _params_file(tmp_path, '    lockstep: true\n    state_timeout: 30.0\n'
                                   '    reference.mode: topic\n'
                                   '    reference.prefilter_omega: 0.5\n')
    with Probe() as probe:
        ref = probe.publisher(contract.REFERENCE_DEPTH, Float64, contract.QOS_REFERENCE)
        proc = _start(config_dir, tmp_path, ros_env, extra, lifecycle=True)
        g = Lockstep(probe, proc)
        try:
            assert _lifecycle(probe) == State.PRIMARY_STATE_UNCONFIGURED, proc.output()
            assert _lifecycle(probe, Transition.TRANSITION_CONFIGURE) == \
                State.PRIMARY_STATE_INACTIVE
            g.ready()
            _wait_diag(probe, lambda lv, m, v: m.startswith('inactive'))
            assert probe.wait_for(lambda: ref.get_subscription_count() > 0, 20)
            ref.publish(Float64(data=14.0))
            t = 0.0
            for _ in range(10):                 # inactive: states tracked, nothing published
                t += 0.02
                g.pub.publish(_state(t, z=10.5))
            _wait_diag(probe, lambda lv, m, v: int(v['states']) == 10)
            assert len(g.cmds) == 0 and len(g.ints) == 0
            assert _lifecycle(probe, Transition.TRANSITION_ACTIVATE) == \
                State.PRIMARY_STATE_ACTIVE
            for _ in range(50):
                t += 0.02
                assert g.send(_state(t, z=10.5)) != 0.0
            rows = g.rows()
            assert rows[0]['z_d'] == pytest.approx(10.5, abs=1e-4)   # from the current depth
            assert rows[-1]['z_d'] > 10.5                              # toward 14 m
            _wait_diag(probe, lambda lv, m, v: lv == OK)
            n = len(g.cmds)
            assert _lifecycle(probe, Transition.TRANSITION_DEACTIVATE) == \
                State.PRIMARY_STATE_INACTIVE
            assert probe.wait_for(lambda: len(g.cmds) == n + 1, 10)
            assert cv.wrench_to_pitch_torque(g.cmds[-1][1]) == 0.0     # neutral, once
            for _ in range(10):
                t += 0.02
                g.pub.publish(_state(t, z=11.0))
            _wait_diag(probe, lambda lv, m, v: int(v['states']) == 70)
            assert len(g.cmds) == n + 1                                # silent while inactive
            assert _lifecycle(probe, Transition.TRANSITION_ACTIVATE) == \
                State.PRIMARY_STATE_ACTIVE
            t += 0.02
            assert g.send(_state(t, z=11.0)) != 0.0
            assert g.rows()[-1]['z_d'] == pytest.approx(11.0, abs=1e-3)   # bumpless again
            assert _lifecycle(probe, Transition.TRANSITION_DEACTIVATE) == \
                State.PRIMARY_STATE_INACTIVE
            assert _lifecycle(probe, Transition.TRANSITION_CLEANUP) == \
                State.PRIMARY_STATE_UNCONFIGURED
            assert probe.wait_for(lambda: probe.publishers_matched(
                contract.CMD_PITCH_TORQUE) == 0, 20)
            assert _lifecycle(probe, Transition.TRANSITION_CONFIGURE) == \
                State.PRIMARY_STATE_INACTIVE
            assert _lifecycle(probe, Transition.TRANSITION_INACTIVE_SHUTDOWN) == \
                State.PRIMARY_STATE_FINALIZED
            assert proc.wait(30) == 0, proc.output()
        finally:
            assert proc.stop() == 0, proc.output()


def test_health_no_clock_then_not_stepping_then_ok(config_dir: Path, tmp_path: Path,
                                                   ros_env: dict) -> None:
    extra = _params_file(tmp_path, '    use_sim_time: true\n    state_timeout: 2.0\n'
                                   + NO_STAGE)
    with Probe() as probe:
        probe.record(contract.DIAGNOSTICS, DiagnosticArray, contract.QOS_DIAGNOSTICS)
        cmds = probe.record(contract.CMD_PITCH_TORQUE, WrenchStamped, contract.QOS_COMMAND)
        pub = probe.publisher(contract.ODOM, Odometry, contract.QOS_STATE)
        clock = probe.publisher(contract.CLOCK, Clock, contract.QOS_CLOCK)
        proc = _start(config_dir, tmp_path, ros_env, extra)
        try:
            assert probe.wait_for(lambda: clock.get_subscription_count() > 0, 60)
            lv, text, _ = _wait_diag(probe, lambda lv, m, v: m.startswith('no clock'))
            assert lv == ERROR and len(cmds) == 0      # no time: no tick, no command
            clock.publish(Clock(clock=cv.seconds_to_stamp(1.0)))   # then the clock stops
            # fresh states keep arriving (50 Hz) while the clock stands still: reported as
            # 'not stepping' (states are kept up until the report, however slow the machine;
            # their stamps stay within 0.3 s of the stopped clock, far from future_tolerance)

            def not_stepping() -> bool:
                return any(m.startswith('not stepping') for _, m, _ in _diags(probe))
            k = 0
            while not not_stepping() and k < 3000:
                pub.publish(_state(1.0 + 1e-4 * k))
                k += 1
                t_next = time.monotonic() + 0.02
                probe.wait_for(lambda: time.monotonic() > t_next, 0.1, poll=0.002)
            assert not_stepping(), _diags(probe)[-5:]
            lv = next(lv for lv, m, _ in _diags(probe) if m.startswith('not stepping'))
            assert lv == ERROR
            t = 1.0 + 1e-4 * k
            for _ in range(100):                  # clock and states at 50 Hz: controlling
                t += 0.02
                clock.publish(Clock(clock=cv.seconds_to_stamp(t)))
                pub.publish(_state(t))
                t_next = time.monotonic() + 0.02
                probe.wait_for(lambda: time.monotonic() > t_next, 0.1, poll=0.002)
            _wait_diag(probe, lambda lv, m, v: lv == OK and m == 'controlling')
            assert len(cmds) > 50
            stamps = [cv.stamp_to_seconds(m.header.stamp) for _, m in cmds]
            assert max(stamps) <= t + 1e-9          # commands stamped in sim time
        finally:
            assert proc.stop() == 0, proc.output()


def test_reference_mode_switch_back_to_topic_is_bumpless(config_dir: Path, tmp_path: Path,
                                                         ros_env: dict) -> None:
    extra = _params_file(tmp_path, '    lockstep: true\n    state_timeout: 30.0\n'
                                   '    reference.mode: topic\n'
                                   '    reference.prefilter_omega: 1.0\n' + NO_STAGE)
    with Probe() as probe:
        ref = probe.publisher(contract.REFERENCE_DEPTH, Float64, contract.QOS_REFERENCE)
        proc = _start(config_dir, tmp_path, ros_env, extra)
        g = Lockstep(probe, proc)
        try:
            g.ready()
            assert probe.wait_for(lambda: ref.get_subscription_count() > 0, 20)
            t = 0.0
            for _ in range(5):
                t += 0.02
                g.send(_state(t, z=10.0))
            for _ in range(20):
                ref.publish(Float64(data=math.nan))
            ref.publish(Float64(data=20.0))
            _wait_diag(probe, lambda lv, m, v: v['setpoint'] == '20.0')
            assert any(m == 'non-finite depth set-point ignored' for _, m in _changes(
                _diags(probe)))
            for _ in range(150):
                t += 0.02
                g.send(_state(t, z=10.0))
            assert g.rows()[-1]['z_d'] > 12.0
            assert probe.set_parameters(NODE, {'reference.mode': 'sinusoid'})[0].successful
            for _ in range(10):
                t += 0.02
                g.send(_state(t, z=10.0))
            assert g.rows()[-1]['z_d'] == pytest.approx(10.0 + 3.0 * math.sin(0.2 * t))
            assert probe.set_parameters(NODE, {'reference.mode': 'topic'})[0].successful
            t += 0.02
            g.send(_state(t, z=11.0))
            assert g.rows()[-1]['z_d'] == pytest.approx(11.0, abs=1e-4)   # not ~15 m
        finally:
            assert proc.stop() == 0, proc.output()
    assert proc.output().count('ignored non-finite depth set-point') == 1


def test_depth_reference_from_topic_through_prefilter(config_dir: Path, tmp_path: Path,
                                                      ros_env: dict) -> None:
    w = 0.5
    extra = _params_file(tmp_path, '    lockstep: true\n    state_timeout: 5.0\n'
                                   '    reference.mode: topic\n'
                                   f'    reference.prefilter_omega: {w}\n' + NO_STAGE)
    with Probe() as probe:
        ref_pub = probe.publisher(contract.REFERENCE_DEPTH, Float64, contract.QOS_REFERENCE)
        proc = _start(config_dir, tmp_path, ros_env, extra)
        g = Lockstep(probe, proc)
        try:
            g.ready()
            assert probe.wait_for(lambda: ref_pub.get_subscription_count() > 0, 30)
            ref_pub.publish(Float64(data=13.0))
            _wait_diag(probe, lambda lv, m, v: v['setpoint'] == '13.0')
            for k in range(1, 101):
                g.send(_state(0.02 * k, z=10.0))
        finally:
            assert proc.stop() == 0, proc.output()
    z_d = np.array([r['z_d'] for r in g.rows()])
    # Analytic step response of w^3/(s+w)^3 from rest at 10 m towards 13 m (exact at the
    # samples: the prefilter is a zero-order-hold discretisation of a constant input).
    tk = 0.02 * np.arange(1, 101)
    expected = 10.0 + 3.0 * (1.0 - np.exp(-w * tk) * (1.0 + w * tk + (w * tk) ** 2 / 2))
    np.testing.assert_allclose(z_d, expected, rtol=0, atol=1e-9)


def test_best_effort_navigation_source(config_dir: Path, tmp_path: Path,
                                       ros_env: dict) -> None:
    """A nav filter publishing sensor-data QoS (best effort) drives the controller only
    when ``state_reliability: best_effort``; the reliable default does not match it."""
    for reliability, expect_match in (('reliable', False), ('best_effort', True)):
        extra = _params_file(tmp_path, f'    rate_hz: 50.0\n    state_reliability: '
                             f'{reliability}\n', name=f'ctl_{reliability}.yaml')
        with Probe() as probe:
            cmds = probe.record(contract.CMD_PITCH_TORQUE, WrenchStamped, contract.QOS_COMMAND)
            ints = probe.record(contract.CONTROLLER_INTERNALS, Float64MultiArray,
                                contract.QOS_INTERNALS)
            pub = probe.publisher(contract.ODOM, Odometry, contract.QOS_STATE_BEST_EFFORT)
            proc = _start(config_dir, tmp_path, ros_env, extra)
            try:
                assert probe.wait_for(lambda: len(cmds) > 0, 60)
                if expect_match:
                    assert probe.wait_for(lambda: pub.get_subscription_count() > 0, 30)
                else:   # discovery settles: a reliable reader never matches
                    probe.wait_for(lambda: pub.get_subscription_count() > 0, 2.0)
                assert (pub.get_subscription_count() > 0) == expect_match
                for k in range(25):
                    pub.publish(_state(0.02 * (k + 1), z=11.0))
                    t_next = time.monotonic() + 0.02
                    probe.wait_for(lambda: time.monotonic() > t_next, 0.1, poll=0.002)
                if expect_match:
                    assert probe.wait_for(lambda: any(
                        _row(m)['safe'] == 0.0 for _, m in ints), 10)
                else:
                    assert not any(cv.wrench_to_pitch_torque(m) != 0.0 for _, m in cmds)
            finally:
                assert proc.stop() == 0, proc.output()


def test_doc_parameter_table_matches_the_declared_parameters() -> None:
    from auv_dive_control.node import NODE_PARAMS
    doc = (Path(__file__).resolve().parents[2] / 'doc' / 'nodes.md').read_text()
    section = doc[doc.index('### Controller node'):doc.index('### Lockstep')]
    rows = {}
    for line in section.splitlines():
        cells = [c.strip() for c in re.split(r'(?<!\\)\|', line.strip().strip('|'))]
        if len(cells) == 6 and cells[0].startswith('`'):
            rows[cells[0].strip('`')] = cells
    for p in NODE_PARAMS:
        assert p.name in rows, p.name
        _, unit, _, default, mode, _ = rows[p.name]
        assert mode == ('read-only' if p.read_only else 'live'), p.name
        if p.type is float:
            assert float(default) == p.default, p.name
        elif p.type is bool:
            assert default == ('true' if p.default else 'false'), p.name
        elif p.type is str:
            assert default == f'`{p.default}`', p.name
        assert unit == (p.unit or '-'), p.name
    assert set(rows) == {p.name for p in NODE_PARAMS} | {'law'}

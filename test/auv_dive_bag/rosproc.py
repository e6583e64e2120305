"""Start/stop recorder, player and test publisher processes for the DDS tests."""
from __future__ import annotations

import json
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


class Proc:
    """A child process whose stderr is collected in the background."""

    def __init__(self, cmd: list[str], env: dict[str, str]) -> None:
        self.popen = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE,
                                      stderr=subprocess.STDOUT, text=True)
        self.lines: list[str] = []
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        for line in self.popen.stdout:
            self.lines.append(line)

    @property
    def output(self) -> str:
        """Everything the process printed so far."""
        return ''.join(self.lines)

    def wait_for(self, text: str, timeout: float = 20.0) -> None:
        """Wait until ``text`` appears in the output."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if text in self.output:
                return
            if self.popen.poll() is not None:
                break
            time.sleep(0.05)
        msg = f'{text!r} not printed within {timeout} s; output:\n{self.output}'
        raise AssertionError(msg)

    def stop(self, sig: int = signal.SIGINT, timeout: float = 20.0) -> int:
        """Send ``sig`` and wait for the exit code (SIGKILL after the timeout)."""
        if self.popen.poll() is None:
            self.popen.send_signal(sig)
        try:
            rc = self.popen.wait(timeout)
        except subprocess.TimeoutExpired:
            self.popen.kill()
            rc = self.popen.wait(5)
        self._join()
        return rc

    def wait(self, timeout: float = 60.0) -> int:
        """Wait for a normal exit."""
        rc = self.popen.wait(timeout)
        self._join()
        return rc

    def _join(self) -> None:
        self._thread.join(5)
        if not self._thread.is_alive() and self.popen.stdout is not None:
            self.popen.stdout.close()


def recorder(env: dict[str, str], output: Path, *params: str,
             params_file: Path | None = None) -> Proc:
    """Start the recorder node writing ``output``; params as 'name:=value'.

    With ``params_file`` the -p overrides are node-qualified (a plain -p does not
    override a node-specific entry of the file).
    """
    node = 'auv_dive_recorder:' if params_file is not None else ''
    cmd = [sys.executable, '-m', 'auv_dive_bag.recorder', '--ros-args']
    if params_file is not None:
        cmd += ['--params-file', str(params_file)]
    cmd += ['-p', f'{node}output:={output}']
    for p in params:
        cmd += ['-p', node + p]
    return Proc(cmd, env)


def player(env: dict[str, str], bag: Path, *params: str) -> Proc:
    """Start the player node on ``bag``."""
    cmd = [sys.executable, '-m', 'auv_dive_bag.player', '--ros-args', '-p', f'bag:={bag}']
    for p in params:
        cmd += ['-p', p]
    return Proc(cmd, env)


def publisher(env: dict[str, str], out: Path, *args: str) -> Proc:
    """Start test/auv_dive_bag/publisher_proc.py; its summary goes to ``out``."""
    return Proc([sys.executable, str(HERE / 'publisher_proc.py'), '--out', str(out), *args],
                env)


def counter(env: dict[str, str], bag: Path, out: Path, depth: int = 10) -> Proc:
    """Start test/auv_dive_bag/counter_proc.py: depth-``depth`` subscribers of bag's topics."""
    return Proc([sys.executable, str(HERE / 'counter_proc.py'), '--bag', str(bag), '--out',
                 str(out), '--depth', str(depth)], env)


def sent(out: Path) -> dict[str, list[list[int]]]:
    """Return what the test publisher published: {topic: [[k, stamp_ns], ...]}."""
    return json.loads(out.read_text())['sent']


class StatusProbe:
    """In-process subscriber of /diagnostics keeping the statuses named ``name``.

    Use as a context manager (after the test's ROS environment is set: ``ros_env``).
    """

    def __init__(self, name: str = 'auv_dive_recorder: bag') -> None:
        self.name = name
        self.statuses: list = []

    def __enter__(self) -> StatusProbe:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.qos import QoSProfile

        rclpy.init()
        self._rclpy = rclpy
        self.node = rclpy.create_node('status_probe')
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_msg,
                                      QoSProfile(depth=100))
        self._stop = threading.Event()
        self._spin = threading.Thread(target=self._loop, daemon=True)
        self._spin.start()
        return self

    def _loop(self) -> None:
        while not self._stop.is_set():
            self._rclpy.spin_once(self.node, timeout_sec=0.05)

    def _on_msg(self, msg) -> None:
        self.statuses.extend(s for s in msg.status if s.name == self.name)

    def wait_for(self, predicate, what: str, timeout: float = 30.0):
        """Wait for a status satisfying ``predicate``; return it."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            for s in list(self.statuses):
                if predicate(s):
                    return s
            time.sleep(0.05)
        seen = [(s.level, s.message) for s in self.statuses[-5:]]
        msg = f'no status {what} within {timeout} s; last: {seen}'
        raise AssertionError(msg)

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._spin.join(5)
        self.node.destroy_node()
        self._rclpy.try_shutdown()


def values(status) -> dict[str, str]:
    """A DiagnosticStatus's key/values as a dict."""
    return {kv.key: kv.value for kv in status.values}


def wait_recorded(rec: Proc, n: int, timeout: float = 60.0) -> None:
    """Wait until recorder ``rec`` holds ``n`` messages (its health status says so).

    Held messages (log_time sim, waiting for their period's clock) count: the recorder
    writes them at the latest when it closes the bag.
    """
    def done(s) -> bool:
        v = values(s)
        return s.hardware_id.endswith(f'/{rec.popen.pid}') and \
            int(v['messages']) + int(v['held']) >= n

    with StatusProbe() as probe:
        try:
            probe.wait_for(done, f'with {n} messages', timeout)
        except AssertionError as exc:
            rec.stop(signal.SIGINT)     # leave nothing running; say what it had
            msg = f'{exc}\nrecorder output:\n{rec.output}'
            raise AssertionError(msg) from None

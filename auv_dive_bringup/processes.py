"""
Start and stop auv_dive nodes as separate processes (bringup, tests, benchmarks).

Children run ``sys.executable -m <module> --ros-args ...`` with the caller's environment
(the venv re-execs the interpreter to set LD_LIBRARY_PATH; keep PYTHONPATH and
ROS_DOMAIN_ID). Stopping is the ROS way: SIGINT, wait, then SIGTERM, then SIGKILL.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

__all__ = ['NodeProcess', 'start_node']


@dataclass
class NodeProcess:
    """A node running in a child process, its output going to ``log_path``."""

    name: str
    proc: subprocess.Popen
    log_path: Path | None = None
    _log: IO[bytes] | None = field(default=None, repr=False)

    @property
    def pid(self) -> int:
        """Process id."""
        return self.proc.pid

    def running(self) -> bool:
        """Return True while the child has not exited."""
        return self.proc.poll() is None

    def wait(self, timeout: float) -> int | None:
        """Wait up to ``timeout`` s for the exit; return the code or None if still running."""
        try:
            return self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            return None

    def stop(self, timeout: float = 10.0, interrupted: bool = False) -> int:
        """
        SIGINT, wait ``timeout`` s; then SIGTERM, then SIGKILL. Return the exit code.

        ``interrupted``: the child already got the terminal's SIGINT (Ctrl-C goes to the
        whole process group), so only wait for it before escalating, as ros2 launch does;
        a second SIGINT could land in the middle of its clean stop.
        """
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            if not self.running():
                break
            if not (interrupted and sig == signal.SIGINT):
                self.proc.send_signal(sig)
            if self.wait(timeout if sig == signal.SIGINT else 3.0) is not None:
                break
        code = self.proc.wait()
        if self._log is not None:
            self._log.close()
            self._log = None
        return code

    def output(self) -> str:
        """Return the child's combined stdout/stderr so far (from the log file)."""
        if self._log is not None:
            self._log.flush()
        if self.log_path is None or not self.log_path.exists():
            return ''
        return self.log_path.read_text(errors='replace')


def start_node(name: str, module: str, ros_args: list[str], env: dict[str, str] | None = None,
               log_path: str | os.PathLike[str] | None = None,
               extra_args: list[str] | None = None) -> NodeProcess:
    """Start ``python -m module [extra_args] --ros-args ros_args`` and return its handle."""
    cmd = [sys.executable, '-m', module, *(extra_args or []), '--ros-args', *ros_args]
    log = None
    out: int | IO[bytes] = subprocess.DEVNULL
    if log_path is not None:
        log_path = Path(log_path)
        log_path.parent.mkdir(parents=True, exist_ok=True)
        log = open(log_path, 'wb')   # noqa: SIM115 - closed in stop()
        out = log
    proc = subprocess.Popen(cmd, env=env if env is not None else dict(os.environ),
                            stdout=out, stderr=subprocess.STDOUT)
    return NodeProcess(name, proc, Path(log_path) if log_path else None, log)

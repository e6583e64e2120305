"""
Running auv_dive nodes: the Jazzy main loop, clean stops, start-up errors, graph waits.

``run_node`` checks the node's ``--params-file`` arguments (a missing or malformed file
is one line on stderr and exit 1, not an ``RCLError`` traceback), builds the node, spins
it on the EventsExecutor (about half the latency of the SingleThreadedExecutor) until
shutdown or until the node completes its ``done`` future, and ends the Jazzy way.

Signals: SIGINT and SIGTERM stop the node cleanly (exit 0, no traceback). rclpy's own
handlers are not installed: they shut the context down under the running executor, so a
timer firing during the stop raised inside the executor (``[FATAL] ... Exception in
'timers' callback`` under ``ros2 launch``). Here a signal only sets a flag while the
node spins; the loop then leaves the executor, destroys the node and shuts rclpy down.
Before the node spins (start-up waits) a signal interrupts the start-up as usual.

``parse_wait_spec`` reads the ``wait_for_subscribers`` parameter format ``'topic'`` or
``'topic:count'``.
"""
from __future__ import annotations

import signal
import sys
import threading
from types import FrameType
from typing import Any, Callable

import rclpy
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future

from auv_dive_ros import parameters

__all__ = ['run_node', 'spin_until_done', 'parse_wait_spec', 'wait_key', 'StartupError',
           'StopSignals']

#: longest time a stop signal waits for the spin loop to notice it, s (each re-entry of
#: the EventsExecutor re-processes its queue: shorter slices made the simulator's known
#: repeated start-up callback, fixed on the simnode branch, much more frequent)
SPIN_SLICE = 0.5


class StartupError(RuntimeError):
    """A node cannot start (invalid parameter file, unreadable config); message says why."""


def wait_key(topic: str) -> str:
    """
    Return the key of a topic in a parsed wait spec: the name without its leading slash.

    ``'clock'`` and ``'/clock'`` are both ``'clock'``: the nodes key their publishers by
    ``contract.NAME.lstrip('/')`` (``/clock`` and ``/diagnostics`` are absolute).
    """
    return topic.strip().lstrip('/')


def parse_wait_spec(specs: list[str]) -> dict[str, int]:
    """``['odom:2', '/clock']`` -> ``{'odom': 2, 'clock': 1}``; ValueError naming a bad entry."""
    out: dict[str, int] = {}
    for item in specs:
        if not item:
            continue
        topic, _, count = item.rpartition(':') if ':' in item else (item, '', '')
        try:
            n = int(count) if count else 1
        except ValueError:
            n = -1
        if not topic.strip('/ ') or n < 1:
            msg = f"wait_for_subscribers entries must be 'topic' or 'topic:count', got {item!r}"
            raise ValueError(msg)
        key = wait_key(topic)
        out[key] = max(out.get(key, 0), n)
    return out


class StopSignals:
    """
    SIGINT/SIGTERM handlers for the lifetime of a node process (a context manager).

    While ``spinning`` is False a signal raises KeyboardInterrupt (start-up is
    interruptible); while True it only sets :attr:`stop`, so no exception is ever raised
    inside an executor callback. On exit the previous handlers come back (``restore``)
    or the signals stay ignored.
    """

    def __init__(self, restore: bool = True) -> None:
        self.restore = restore
        self.stop = threading.Event()
        self.spinning = False
        self.received: list[int] = []
        self._old: dict[int, Any] = {}

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        self.received.append(signum)
        self.stop.set()
        if not self.spinning:
            raise KeyboardInterrupt

    def __enter__(self) -> StopSignals:
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._old[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc: object) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old if self.restore else signal.SIG_IGN)
        self._old.clear()


def spin_until_done(executor: Any, node: Node, stop: threading.Event | None = None) -> None:
    """
    Spin until the context shuts down, ``node.done`` completes or ``stop`` is set.

    ``node.done`` is an optional Future the node completes when its work is over.

    Loops over bounded ``spin_until_future_complete`` calls: on this rclpy build a bare
    ``EventsExecutor.spin()`` does not service timers, and the bound lets a stop signal
    end the loop within :data:`SPIN_SLICE`.
    """
    done = getattr(node, 'done', None) or Future()
    stop = stop or threading.Event()
    while node.context.ok() and not done.done() and not stop.is_set():
        executor.spin_until_future_complete(done, timeout_sec=SPIN_SLICE)


def _error(text: str) -> int:
    print(f'error: {text}', file=sys.stderr, flush=True)
    return 1


def _one_line(exc: BaseException) -> str:
    text = ' '.join(str(exc).split())
    if "of type 'INTEGER', expecting type 'DOUBLE'" in text:
        text += ' (write doubles with a decimal point: 2.0, not 2)'
    return text or type(exc).__name__


def run_node(factory: Callable[[], Node], args: list[str] | None = None,
             executor_factory: Callable[[Node], Any] | None = None) -> int:
    """
    Run a node process: check its params files, build it, spin it; return the exit code.

    Init rclpy (without its signal handlers), build the node, spin it until it is done
    or stopped.

    A :class:`StartupError`, a params-file error (:class:`parameters.ParamsFileError`) or
    a refused parameter (from ``--params-file`` or ``-p``) prints one clear line to stderr
    and returns 1. SIGINT/SIGTERM end it cleanly with the node's exit code (0).
    ``executor_factory(node)`` chooses the executor for the node (default: the
    EventsExecutor on the node's context).
    """
    argv = list(sys.argv if args is None else args)
    try:
        cmdline = parameters.CommandLine.parse(argv)
        cmdline.check_files()
    except parameters.ParamsFileError as exc:
        return _error(str(exc))
    node: Node | None = None
    code = 0
    # The process's main: after the node is gone, late stop signals (ros2 launch sends
    # SIGINT after the terminal did) are ignored, so they cannot interrupt the teardown
    # of rclpy objects in C++ (a KeyboardInterrupt there aborts the interpreter).
    with StopSignals(restore=False) as signals:
        try:
            rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        except _rclpy.RCLError as exc:
            return _error(f'cannot start: {_one_line(exc)}')
        except KeyboardInterrupt:
            return 0
        executor = None
        try:
            with parameters.command_line(cmdline):
                node = factory()
            executor = (executor_factory(node) if executor_factory is not None
                        else EventsExecutor(context=node.context))
            executor.add_node(node)
            signals.spinning = True
            if not signals.stop.is_set():
                spin_until_done(executor, node, signals.stop)
        except (StartupError, parameters.ParamsFileError, InvalidParameterValueException,
                InvalidParameterTypeException, ValueError) as exc:
            code = _error(_one_line(exc))
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        finally:
            signals.spinning = False
            # Stop signals from here on are late duplicates (ros2 launch sends SIGINT
            # after the terminal did): ignore them while tearing down.
            signal.signal(signal.SIGINT, signal.SIG_IGN)
            signal.signal(signal.SIGTERM, signal.SIG_IGN)
            if executor is not None and node is not None:
                executor.remove_node(node)
            if node is not None:
                code = code or int(getattr(node, 'exit_code', 0) or 0)
                node.destroy_node()
            rclpy.try_shutdown()
    return code

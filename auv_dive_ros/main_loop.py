"""
Running auv_dive nodes: the Jazzy main-loop pattern and graph waits.

``run_node`` spins one node on the EventsExecutor (about half the latency of the
SingleThreadedExecutor) until shutdown or until the node completes its ``done`` future,
and ends the Jazzy way. ``parse_wait_spec`` reads the
``wait_for_subscribers`` parameter format ``'topic'`` or ``'topic:count'``.
"""
from __future__ import annotations

import sys
from typing import Any, Callable

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.task import Future

__all__ = ['run_node', 'spin_until_done', 'parse_wait_spec', 'StartupError']


class StartupError(RuntimeError):
    """A node cannot start (invalid parameter file, unreadable config); message says why."""


def parse_wait_spec(specs: list[str]) -> dict[str, int]:
    """``['odom:2', 'fins']`` -> ``{'odom': 2, 'fins': 1}``; ValueError naming a bad entry."""
    out: dict[str, int] = {}
    for item in specs:
        if not item:
            continue
        topic, _, count = item.partition(':')
        try:
            n = int(count) if count else 1
        except ValueError:
            n = -1
        if not topic or n < 1:
            msg = f"wait_for_subscribers entries must be 'topic' or 'topic:count', got {item!r}"
            raise ValueError(msg)
        out[topic.lstrip('/')] = max(out.get(topic.lstrip('/'), 0), n)
    return out


def spin_until_done(executor: Any, node: Node) -> None:
    """
    Spin until the context shuts down or ``node.done`` (a Future, if any) completes.

    Loops over bounded ``spin_until_future_complete`` calls: on this rclpy build a bare
    ``EventsExecutor.spin()`` does not service timers.
    """
    done = getattr(node, 'done', None) or Future()
    while node.context.ok() and not done.done():
        executor.spin_until_future_complete(done, timeout_sec=0.5)


def run_node(factory: Callable[[], Node], args: list[str] | None = None,
             executor_factory: Callable[[Node], Any] | None = None) -> int:
    """
    Init rclpy, build the node, spin it until shutdown; return the exit code.

    A :class:`StartupError` or a refused parameter (from ``--params-file``) prints one
    clear line to stderr and returns 1, so the process exits non-zero.
    ``executor_factory(node)`` chooses the executor for the node (default: the
    EventsExecutor on the node's context).
    """
    from rclpy.exceptions import (InvalidParameterTypeException,
                                  InvalidParameterValueException)
    from rclpy.experimental import EventsExecutor

    rclpy.init(args=args)
    node = None
    code = 0
    try:
        try:
            node = factory()
        except (StartupError, InvalidParameterValueException, InvalidParameterTypeException,
                ValueError) as exc:
            print(f'error: {exc}', file=sys.stderr, flush=True)
            return 1
        executor = (executor_factory(node) if executor_factory is not None
                    else EventsExecutor(context=node.context))
        executor.add_node(node)
        spin_until_done(executor, node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            code = getattr(node, 'exit_code', 0)
            node.destroy_node()
        rclpy.try_shutdown()
    return code

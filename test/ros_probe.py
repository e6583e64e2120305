"""
A small in-process graph probe for tests and benchmarks.

:class:`Probe` owns its own rclpy Context, one node and a background executor thread, so
a test can record topics, publish, and call parameter services of nodes running in
subprocesses without touching the global rclpy state.
"""
from __future__ import annotations

import threading
import time
from typing import Any, Callable

import rclpy
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.srv import DescribeParameters, GetParameters, SetParameters
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile

__all__ = ['Probe']


class Probe:
    """Record / publish / call parameter services from a private rclpy context."""

    def __init__(self, name: str = 'auv_dive_probe') -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(name, context=self.context)
        self._lock = threading.Lock()
        self.records: dict[str, list[tuple[float, Any]]] = {}
        self.subscriptions: dict[str, Any] = {}
        self._executor = SingleThreadedExecutor(context=self.context)
        self._executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        try:
            self._executor.spin()
        except (ExternalShutdownException, Exception):   # noqa: BLE001 - ends with close()
            pass

    def record(self, topic: str, msg_type: Any, qos: QoSProfile,
               callback: Callable[[Any], None] | None = None,
               depth: int = 100_000) -> list[tuple[float, Any]]:
        """
        Subscribe and keep every message as (monotonic receive time s, msg).

        The reader queue is ``depth`` deep (same reliability/durability as ``qos``) so a
        probe slower than a lockstep loop loses nothing.
        """
        store = self.records.setdefault(topic, [])
        qos = QoSProfile(history=qos.history, depth=depth, reliability=qos.reliability,
                         durability=qos.durability)

        def on_msg(msg: Any) -> None:
            with self._lock:
                store.append((time.monotonic(), msg))
            if callback is not None:
                callback(msg)
        self.subscriptions[topic] = self.node.create_subscription(msg_type, topic, on_msg, qos)
        return store

    def publishers_matched(self, topic: str) -> int:
        """Return the number of publishers matched with the probe's subscription on ``topic``."""
        return self.subscriptions[topic].get_publisher_count()

    def messages(self, topic: str) -> list[Any]:
        """Copy of the messages recorded on ``topic``."""
        with self._lock:
            return [m for _, m in self.records.get(topic, [])]

    def publisher(self, topic: str, msg_type: Any, qos: QoSProfile) -> Any:
        """Create a publisher on the probe node."""
        return self.node.create_publisher(msg_type, topic, qos)

    @staticmethod
    def wait_for(predicate: Callable[[], bool], timeout: float, poll: float = 0.01) -> bool:
        """Poll ``predicate`` until true or ``timeout`` (s) passes; return its last value."""
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            if predicate():
                return True
            time.sleep(poll)
        return bool(predicate())

    def _call(self, node: str, srv_type: Any, name: str, request: Any,
              timeout: float) -> Any:
        client = self.node.create_client(srv_type, f'/{node}/{name}')
        try:
            if not client.wait_for_service(timeout_sec=timeout):
                msg = f'service /{node}/{name} not available after {timeout} s'
                raise TimeoutError(msg)
            future = client.call_async(request)
            if not self.wait_for(future.done, timeout):
                msg = f'service /{node}/{name} did not answer within {timeout} s'
                raise TimeoutError(msg)
            return future.result()
        finally:
            self.node.destroy_client(client)

    def get_parameters(self, node: str, names: list[str], timeout: float = 10.0) -> list[Any]:
        """Values of ``names`` on ``node`` (Python values)."""
        res = self._call(node, GetParameters, 'get_parameters',
                         GetParameters.Request(names=names), timeout)
        return [Parameter.from_parameter_msg(ParameterMsg(name=n, value=v)).value
                for n, v in zip(names, res.values)]

    def describe_parameters(self, node: str, names: list[str], timeout: float = 10.0) -> list:
        """Return the ParameterDescriptors of ``names`` on ``node``."""
        res = self._call(node, DescribeParameters, 'describe_parameters',
                         DescribeParameters.Request(names=names), timeout)
        return list(res.descriptors)

    def set_parameters(self, node: str, values: dict[str, Any],
                       timeout: float = 10.0) -> list[Any]:
        """Set parameters on ``node``; return the SetParametersResult of each."""
        req = SetParameters.Request(
            parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in values.items()])
        return list(self._call(node, SetParameters, 'set_parameters', req, timeout).results)

    def close(self) -> None:
        """Stop the executor thread and shut the private context down."""
        self._executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
        self._thread.join(timeout=2.0)

    def __enter__(self) -> Probe:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

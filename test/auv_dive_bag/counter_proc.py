"""Test subscriber process: count what keep-last subscriptions of a given depth receive.

Subscribes to every topic of a bag (types from the bag) with reliable subscriptions of
``--depth``, prints 'subscribed' once they exist, and keeps writing the per-topic counts
as JSON to ``--out`` (atomically, every 0.1 s) until SIGINT.

Run: python counter_proc.py --bag BAG --out counts.json [--depth 10]
"""
from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path
from typing import Any, Callable

import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.executors import ExternalShutdownException
from rclpy.qos import QoSProfile, ReliabilityPolicy

from auv_dive_bag.msgdefs import message_class
from auv_dive_bag.reader import open_bag


def _write(out: Path, counts: dict[str, int]) -> None:
    tmp = out.with_suffix('.tmp')
    tmp.write_text(json.dumps(counts))
    os.replace(tmp, out)


def main() -> None:
    """Subscribe and count until SIGINT."""
    ap = argparse.ArgumentParser()
    ap.add_argument('--bag', required=True)
    ap.add_argument('--out', required=True)
    ap.add_argument('--depth', type=int, default=10)
    args = ap.parse_args()
    topics = {t: i.msgtype for t, i in open_bag(args.bag).topics.items()}
    rclpy.init()
    node = rclpy.create_node('test_counter')
    counts = dict.fromkeys(topics, 0)

    def counter(topic: str) -> Callable[[Any], None]:
        def cb(msg: Any) -> None:
            counts[topic] += 1
        return cb

    qos = QoSProfile(depth=args.depth, reliability=ReliabilityPolicy.RELIABLE)
    subs = [node.create_subscription(message_class(m), t, counter(t), qos)
            for t, m in topics.items()]
    print(f'subscribed to {len(subs)} topics', flush=True)
    out = Path(args.out)
    last = 0.0
    try:
        while rclpy.ok():
            rclpy.spin_once(node, timeout_sec=0.05)
            if time.monotonic() - last > 0.1:
                _write(out, counts)
                last = time.monotonic()
    except (KeyboardInterrupt, ExternalShutdownException, RCLError):
        pass        # SIGINT; RCLError: the context was shut down while waiting
    finally:
        _write(out, counts)
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()

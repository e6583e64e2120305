"""Test publisher process: odom at a given rate (a flood, a second source), then exit.

``python odom_proc.py --rate 10000 --duration 3 --t0 0 --z 10.5 --out summary.json``:
states stamped ``t0 + k / rate`` (or ``--stamp-step``), wall-paced; the summary holds the
number sent. Runs in its own process so a flood does not share the test's interpreter.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import rclpy
from nav_msgs.msg import Odometry

from auv_dive_ros import contract
from auv_dive_ros import conversions as cv


def main() -> int:
    """Publish, then write the summary."""
    ap = argparse.ArgumentParser()
    ap.add_argument('--rate', type=float, default=50.0)
    ap.add_argument('--duration', type=float, default=1.0)
    ap.add_argument('--t0', type=float, default=0.0)
    ap.add_argument('--stamp-step', type=float, default=None)
    ap.add_argument('--z', type=float, default=10.5)
    ap.add_argument('--wait-subscribers', type=int, default=1)
    ap.add_argument('--out', required=True)
    a = ap.parse_args()
    rclpy.init()
    node = rclpy.create_node('auv_dive_odom_proc')
    pub = node.create_publisher(Odometry, contract.ODOM, contract.QOS_STATE)
    t_end = time.monotonic() + 30.0
    while pub.get_subscription_count() < a.wait_subscribers and time.monotonic() < t_end:
        time.sleep(0.01)
    step = a.stamp_step if a.stamp_step is not None else 1.0 / a.rate
    msg = Odometry()
    eta = [0.0, 0.0, a.z, 0.0, 0.02, 0.0]
    nu = [1.54, 0.0, 0.0, 0.0, 0.0, 0.0]
    z_dot = -1.54 * math.sin(0.02)
    n = 0
    start = time.monotonic()
    while True:
        now = time.monotonic() - start
        if now >= a.duration:
            break
        due = int(now * a.rate) + 1
        while n < due:
            cv.state_to_odometry(a.t0 + n * step, eta, nu, z_dot, out=msg)
            pub.publish(msg)
            n += 1
        if a.rate <= 1000.0:
            time.sleep(max(0.0, n / a.rate - (time.monotonic() - start)))
    wall = time.monotonic() - start
    Path(a.out).write_text(json.dumps({'sent': n, 'wall': wall, 'rate': n / wall}))
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())

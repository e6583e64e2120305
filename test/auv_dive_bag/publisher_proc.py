"""Test publisher process: the run's topic mix at a given rate, known content per message.

Message k on every topic carries k in its data (Odometry pose.position.x = k, ...) and
the wall-clock publish time in its header stamp (Clock: the simulated time k*dt). Writes
a JSON summary {topic: [[k, stamp_ns], ...]} of what it published to --out.

Run: python publisher_proc.py --out f.json --rate 100 --duration 2 [--best-effort]
"""
from __future__ import annotations

import argparse
import json
import time

import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

TOPICS = {'odom': Odometry, 'cmd/pitch_torque': WrenchStamped,
          'controller/internals': Float64MultiArray, 'clock': Clock,
          'diagnostics': DiagnosticArray}


def stamp(ns: int) -> Time:
    """Return a builtin_interfaces/Time of ns."""
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def make(topic: str, k: int, now_ns: int, dt: float) -> object:
    """Build message k of ``topic``."""
    if topic == 'odom':
        m = Odometry()
        m.header.stamp = stamp(now_ns)
        m.header.frame_id = 'odom'
        m.child_frame_id = 'base_link'
        m.pose.pose.position.x = float(k)
        m.pose.pose.position.z = -0.5 * k
        m.pose.pose.orientation.w = 1.0
        m.twist.twist.linear.x = 1.54
        m.twist.twist.angular.y = 1e-3 * k
        m.pose.covariance[0] = 0.01 * k
        return m
    if topic == 'cmd/pitch_torque':
        m = WrenchStamped()
        m.header.stamp = stamp(now_ns)
        m.header.frame_id = 'base_link_frd'
        m.wrench.torque.y = 0.25 * k
        return m
    if topic == 'controller/internals':
        m = Float64MultiArray()
        m.layout.dim = [MultiArrayDimension(label='e_z,e_theta,e_q', size=3, stride=3)]
        m.data = [float(k), 2.0 * k, -1.0 * k]
        return m
    if topic == 'clock':
        return Clock(clock=stamp(int(round(k * dt * 1e9))))
    m = DiagnosticArray()
    m.header.stamp = stamp(now_ns)
    m.status = [DiagnosticStatus(level=DiagnosticStatus.OK, name='test', message=f'k={k}',
                                 values=[KeyValue(key='k', value=str(k))])]
    return m


def main() -> None:
    """Publish, then write the JSON summary."""
    ap = argparse.ArgumentParser()
    ap.add_argument('--out', required=True)
    ap.add_argument('--rate', type=float, default=100.0)
    ap.add_argument('--duration', type=float, default=2.0)
    ap.add_argument('--topics', default=','.join(TOPICS))
    ap.add_argument('--best-effort', action='store_true')
    ap.add_argument('--depth', type=int, default=10)
    ap.add_argument('--wait', type=float, default=10.0, help='max wait for a subscriber, s')
    ap.add_argument('--tail', type=float, default=0.0, help='sleep after publishing, s')
    ap.add_argument('--lockstep', type=float, default=0.0, metavar='DT',
                    help='act like the lockstep simulator + controller: period k has sim '
                         'time k*DT; odom (stamped k*DT) goes out before clock k, the '
                         'rest after it, every stamp is sim time')
    ap.add_argument('--barrier', default='', help='directory: start publishing only when '
                                                  '--peers publishers have joined it')
    ap.add_argument('--peers', type=int, default=1)
    args = ap.parse_args()
    rclpy.init()
    node = rclpy.create_node('test_publisher')
    qos = QoSProfile(depth=args.depth, durability=DurabilityPolicy.VOLATILE,
                     reliability=ReliabilityPolicy.BEST_EFFORT if args.best_effort
                     else ReliabilityPolicy.RELIABLE)
    names = args.topics.split(',')
    pubs = {t: node.create_publisher(TOPICS[t], t, qos) for t in names}
    deadline = time.monotonic() + args.wait
    while time.monotonic() < deadline and any(p.get_subscription_count() == 0
                                              for p in pubs.values()):
        time.sleep(0.02)
    time.sleep(0.3)  # let reliable matching finish on both sides
    if args.barrier:
        import os
        from pathlib import Path
        Path(args.barrier, str(os.getpid())).touch()
        while len(os.listdir(args.barrier)) < args.peers:
            time.sleep(0.02)
        # every peer's publishers known here (the recorder discovers them alike) ...
        end = time.monotonic() + 30.0
        while time.monotonic() < end and any(node.count_publishers(t) < args.peers
                                             for t in names if t == 'diagnostics'):
            time.sleep(0.02)
        time.sleep(1.0)  # ... and by the recorder before the first sample
    dt = 1.0 / args.rate
    sim_dt = args.lockstep
    order = names
    if sim_dt:
        # the simulator's order: state of t_k, then clock t_k, then the controller's output
        order = [t for t in names if t == 'odom'] + [t for t in names if t == 'clock'] + [
            t for t in names if t not in ('odom', 'clock')]
    sent: dict[str, list[list[int]]] = {t: [] for t in names}
    n = int(round(args.duration * args.rate))
    t0 = time.monotonic()
    for k in range(n):
        wait = t0 + k * dt - time.monotonic()
        if wait > 0:
            time.sleep(wait)
        for t in order:
            now = time.time_ns()
            stamp_ns = int(round(k * sim_dt * 1e9)) if sim_dt else now
            pubs[t].publish(make(t, k, stamp_ns, sim_dt or dt))
            sent[t].append([k, stamp_ns])
    if not args.best_effort:
        # reliable: exit only once every matched reader has acknowledged every sample (a
        # process that exits first takes unacknowledged samples with it)
        for pub in pubs.values():
            pub.wait_for_all_acked(Duration(seconds=10.0))
    time.sleep(args.tail)
    with open(args.out, 'w', encoding='utf8') as f:
        json.dump({'sent': sent, 'elapsed': time.monotonic() - t0}, f)
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == '__main__':
    main()

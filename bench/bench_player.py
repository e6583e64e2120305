"""Benchmark: player pacing (recorded sim-time span at rate 1) and what subscribers lose.

A lockstep bag of the paper scenario (headless writer: log time = sim time, 6 topics per
20 ms period) is played by ``python -m auv_dive_bag.player`` to a subscriber process
that takes every topic with reliable, keep-last subscriptions of ``--depth`` (10: the
rclpy default) and counts what its callbacks get. Prints per run: rate, ack mode,
published, received, lost (%), the player's span from first to last message against the
recorded span / rate (error %), and the load average.

Target: at rate 1 the span is within 1 % of the recorded sim-time span; with
``wait_for_ack`` nothing is lost.
Run: python bench/bench_player.py [--sim-seconds 60] [--runs 1:off,1:on,50:off,50:on]
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def subscribe(bag: str, depth: int, out: str) -> None:
    """Child mode: count what reliable depth-``depth`` subscriptions receive, per topic."""
    import rclpy
    from rclpy._rclpy_pybind11 import RCLError
    from rclpy.executors import ExternalShutdownException
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from auv_dive_bag.msgdefs import message_class
    from auv_dive_bag.reader import open_bag

    topics = {t: i.msgtype for t, i in open_bag(bag).topics.items()}
    rclpy.init()
    node = rclpy.create_node('bench_subscriber')
    counts = {t: 0 for t in topics}

    def counter(topic: str):
        def cb(msg: object) -> None:
            counts[topic] += 1
        return cb

    qos = QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)
    subs = [node.create_subscription(message_class(m), t, counter(t), qos)
            for t, m in topics.items()]
    del subs
    last_write = 0.0
    try:
        while rclpy.ok():
            rclpy.spin_once(node, timeout_sec=0.05)
            if time.monotonic() - last_write > 0.2:
                Path(out + '.tmp').write_text(json.dumps(counts))
                os.replace(out + '.tmp', out)
                last_write = time.monotonic()
    except (KeyboardInterrupt, ExternalShutdownException, RCLError):
        pass        # SIGINT; RCLError: the context was shut down while waiting
    finally:
        Path(out + '.tmp').write_text(json.dumps(counts))
        os.replace(out + '.tmp', out)
        node.destroy_node()
        rclpy.try_shutdown()


def _counts(path: Path) -> dict[str, int]:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return {}


def run(bag: Path, rate: float, ack: bool, depth: int, tmp: Path, env: dict[str, str],
        tag: str, module: str = 'auv_dive_bag.player') -> dict:
    """One playback to a fresh subscriber; return the figures."""
    counts_file = tmp / f'counts_{tag}.json'
    sub = subprocess.Popen([sys.executable, __file__, '--subscribe', str(bag), str(depth),
                            str(counts_file)], env=env)
    report = tmp / f'report_{tag}.json'
    load0 = os.getloadavg()[0]
    play = subprocess.run(
        [sys.executable, '-m', module, '--ros-args', '-p', f'bag:={bag}',
         '-p', f'rate:={rate}', '-p', f'wait_for_ack:={str(ack).lower()}',
         '-p', 'wait_for_subscribers:=60.0', '-p', f'report_file:={report}'],
        env=env, capture_output=True, text=True, timeout=3600)
    if play.returncode != 0:
        sub.send_signal(signal.SIGINT)
        sub.wait(30)
        raise SystemExit(f'player failed: {play.stderr}')
    # the subscriber has taken everything when its counts stop changing
    stable_since, last = time.monotonic(), None
    while time.monotonic() - stable_since < 2.0:
        now = _counts(counts_file)
        if now != last:
            last, stable_since = now, time.monotonic()
        time.sleep(0.1)
    sub.send_signal(signal.SIGINT)
    sub.wait(30)
    got = _counts(counts_file)
    if report.exists():
        rep = json.loads(report.read_text())
    else:       # a player without report_file (--player): the bag's count, no span
        from auv_dive_bag.reader import open_bag
        rep = {'published': open_bag(bag).message_count, 'span_s': float('nan'),
               'recorded_span_s': float('nan'), 'max_late_s': float('nan')}
    published = rep['published']
    received = sum(got.values())
    warnings = [ln for ln in play.stderr.splitlines() if 'WARN' in ln]
    return {'rate': rate, 'ack': ack, 'published': published, 'received': received,
            'lost': published - received, 'span': rep['span_s'],
            'recorded': rep['recorded_span_s'], 'late': rep['max_late_s'],
            'load': (load0 + os.getloadavg()[0]) / 2, 'warnings': warnings}


def main() -> None:
    """Run the benchmark and print its figures."""
    ap = argparse.ArgumentParser()
    ap.add_argument('--subscribe', nargs=3, metavar=('BAG', 'DEPTH', 'OUT'))
    ap.add_argument('--sim-seconds', type=float, default=60.0)
    ap.add_argument('--depth', type=int, default=10)
    ap.add_argument('--runs', default='1:off,1:on,50:off,50:on',
                    help='comma-separated RATE:ACK (ack on|off)')
    ap.add_argument('--repeat', type=int, default=1)
    ap.add_argument('--player', default='auv_dive_bag.player',
                    help='player module (to measure another version)')
    args = ap.parse_args()
    if args.subscribe:
        subscribe(args.subscribe[0], int(args.subscribe[1]), args.subscribe[2])
        return
    sys.path.insert(0, str(REPO / 'test'))
    from ros_domain import DomainLease      # a domain no other DDS process here uses

    from auv_dive_bag.headless import record_headless

    lease = DomainLease()
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(lease.domain)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONPATH'] = os.pathsep.join([str(REPO)] + [
        p for p in env.get('PYTHONPATH', '').split(os.pathsep) if p])
    with tempfile.TemporaryDirectory() as tmpdir:
        tmp = Path(tmpdir)
        bag = tmp / 'lockstep'
        cfg = REPO / 'config'
        record_headless(bag, cfg / 'controller_robust.yaml', cfg / 'scenario_paper.yaml',
                        duration=args.sim_seconds)
        k = 0
        for _ in range(args.repeat):
            for spec in args.runs.split(','):
                rate_text, _, ack_text = spec.partition(':')
                k += 1
                r = run(bag, float(rate_text), ack_text == 'on', args.depth, tmp, env,
                        str(k), args.player)
                err = 100.0 * (r['span'] - r['recorded']) / r['recorded'] \
                    if r['recorded'] else float('nan')
                print(f"player: rate {r['rate']:g}, wait_for_ack {'on ' if r['ack'] else 'off'}"
                      f": published {r['published']}, received {r['received']} by a "
                      f"depth-{args.depth} reliable subscriber, lost {r['lost']} "
                      f"({100.0 * r['lost'] / r['published']:.1f} %); span "
                      f"{r['span']:.3f} s vs recorded {r['recorded']:.3f} s ("
                      f"{err:+.2f} %), max late {r['late']:.3f} s; load {r['load']:.1f}",
                      flush=True)
                for w in r['warnings'][:3]:
                    print(f'  player warned: {w[:300]}', flush=True)
    lease.release()


if __name__ == '__main__':
    main()

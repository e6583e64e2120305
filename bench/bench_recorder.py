"""Benchmark: recorder throughput (no loss) and offline replay/report speed.

Prints:
- recorder: Odometry messages per second sustained with zero loss, publisher in another
  process (reliable, keep-last 10000), recorder = ``python -m auv_dive_bag.recorder``;
  each rate runs for --seconds s; loss = published - recorded (and content checked).
- controller replay and report from a bag: simulated seconds per wall second.

Targets: >= 10,000 msg/s recorded with zero loss; controller replay >= 100x real time.
Run: python bench/bench_recorder.py [--rates 5000,10000,15000,20000] [--seconds 3]
"""
from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def publish(rate: float, seconds: float, out: str) -> None:
    """Child mode: publish Odometry at ``rate`` msg/s (1 ms batches); write count to out."""
    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    rclpy.init()
    node = rclpy.create_node('bench_publisher')
    pub = node.create_publisher(Odometry, 'odom', QoSProfile(
        depth=10000, reliability=ReliabilityPolicy.RELIABLE))
    end = time.monotonic() + 10.0
    while pub.get_subscription_count() == 0 and time.monotonic() < end:
        time.sleep(0.02)
    time.sleep(0.3)
    msg = Odometry()
    msg.header.frame_id = 'odom'
    msg.child_frame_id = 'base_link'
    n = int(rate * seconds)
    t0 = time.monotonic()
    k = 0
    while k < n:
        due = min(n, int((time.monotonic() - t0) * rate) + 1)
        while k < due:
            msg.pose.pose.position.x = float(k)
            pub.publish(msg)
            k += 1
        time.sleep(0.001)
    elapsed = time.monotonic() - t0
    Path(out).write_text(f'{n} {elapsed}')
    time.sleep(0.5)
    node.destroy_node()
    rclpy.try_shutdown()


def bench_rate(rate: float, seconds: float, tmp: Path, env: dict[str, str]) -> tuple:
    """Record one publisher run; return (sent, recorded, achieved rate, in order)."""
    from auv_dive_bag.reader import open_bag

    bag = tmp / f'bag_{int(rate)}'
    rec = subprocess.Popen([sys.executable, '-m', 'auv_dive_bag.recorder', '--ros-args',
                            '-p', f'output:={bag}', '-p', "topics:=['odom']"], env=env,
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    out = tmp / f'sent_{int(rate)}.txt'
    subprocess.run([sys.executable, __file__, '--publish', str(rate), str(seconds), str(out)],
                   env=env, check=True)
    time.sleep(1.5)
    rec.send_signal(signal.SIGINT)
    rec.wait(60)
    n, elapsed = out.read_text().split()
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')
        b = open_bag(bag)
    xs = [m.pose.pose.position.x for _, m in b.decoded(['odom'])]
    in_order = xs == [float(k) for k in range(len(xs))]
    return int(n), len(xs), int(n) / float(elapsed), in_order


def bench_offline(tmp: Path, sim_seconds: float) -> None:
    """Controller replay and report speed on a lockstep bag of the paper scenario."""
    import auv_dive_control.laws  # noqa: F401  (imports are not part of the figure)
    import auv_dive_control.metrics  # noqa: F401
    import auv_dive_ros.conversions  # noqa: F401
    from auv_dive_bag.headless import record_headless
    from auv_dive_bag.replay import replay_controller
    from auv_dive_bag.report import run_log_from_bag

    bag = tmp / 'lockstep'
    cfg = REPO / 'config'
    record_headless(bag, cfg / 'controller_paper.yaml', cfg / 'scenario_paper.yaml',
                    duration=sim_seconds)
    t0 = time.perf_counter()
    res = replay_controller(bag)
    total = time.perf_counter() - t0
    print(f'controller replay: {res.steps} steps, max |diff| {res.max_abs_diff:.3g} N m; '
          f'{sim_seconds / total:.0f}x real time incl. reading+decoding the bag '
          f'({res.speed:.0f}x for the controller steps alone)')
    t0 = time.perf_counter()
    from auv_dive_control.metrics import compute_metrics
    log = run_log_from_bag(bag)
    compute_metrics(log, 10.0)
    total = time.perf_counter() - t0
    print(f'report (run log from bag + metrics, no plots): {sim_seconds / total:.0f}x '
          f'real time ({len(log)} rows)')
    t0 = time.perf_counter()
    from auv_dive_control.plots import plot_all
    plot_all({'bench': log}, tmp / 'plots')
    print(f'plots: {time.perf_counter() - t0:.2f} s')


def bench_recover(tmp: Path, n_periods: int = 40000) -> None:
    """Recover a 240k-message lockstep-like bag with one corrupt chunk (target < 10 s)."""
    import shutil

    from mcap.reader import make_reader

    from auv_dive_bag.headless import record_headless
    from auv_dive_bag.recover import recover

    src = tmp / 'big'
    cfg = REPO / 'config'
    # 6 topics per period (headless bag): 40,000 periods ~ 240k messages
    record_headless(src, cfg / 'controller_robust.yaml', cfg / 'scenario_paper.yaml',
                    duration=n_periods * 0.02)
    mcap = next(src.glob('*.mcap'))
    with open(mcap, 'rb') as f:
        summary = make_reader(f).get_summary()
        chunks = summary.chunk_indexes
        total = summary.statistics.message_count
    for keep_summary in (True, False):
        bad = tmp / f'bad_{keep_summary}'
        shutil.copytree(src, bad)
        path = next(bad.glob('*.mcap'))
        data = bytearray(path.read_bytes())
        c = chunks[len(chunks) // 2]
        mid = c.chunk_start_offset + c.chunk_length // 2
        data[mid:mid + 64] = bytes(64)
        if not keep_summary:
            data = data[:chunks[-1].chunk_start_offset + chunks[-1].chunk_length]
            (bad / 'metadata.yaml').unlink()
        path.write_bytes(bytes(data))
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter('ignore')
            res = recover(bad, output=tmp / f'fixed_{keep_summary}')
        wall = time.perf_counter() - t0
        print(f'recover ({"summary" if keep_summary else "no summary, scan"}): '
              f'{res.messages}/{total} messages kept, {len(res.damaged)} damaged range(s), '
              f'{wall:.2f} s (target < 10 s)')


def bench_rss(tmp: Path, env: dict[str, str], seconds: float, rate: float) -> None:
    """Recorder RSS over a long recording at ``rate`` Odometry msg/s (slope, kB/s)."""
    import psutil

    bag = tmp / 'rss'
    rec = subprocess.Popen([sys.executable, '-m', 'auv_dive_bag.recorder', '--ros-args',
                            '-p', f'output:={bag}', '-p', "topics:=['odom']"], env=env,
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    out = tmp / 'rss_sent.txt'
    pub = subprocess.Popen([sys.executable, __file__, '--publish', str(rate), str(seconds),
                            str(out)], env=env)
    samples = []
    t0 = time.monotonic()
    proc = psutil.Process(rec.pid)
    while pub.poll() is None:
        time.sleep(5.0)
        try:
            samples.append((time.monotonic() - t0, proc.memory_info().rss))
        except psutil.NoSuchProcess:
            break
    rec.send_signal(signal.SIGINT)
    rec.wait(60)
    pts = [(t, r) for t, r in samples if t > 20.0]     # after start-up and discovery
    if len(pts) >= 3:
        import numpy as np
        t, r = np.array(pts, dtype=float).T
        slope = np.polyfit(t, r, 1)[0]
        print(f'recorder RSS: {r[0] / 1e6:.1f} -> {r[-1] / 1e6:.1f} MB over '
              f'{t[-1] - t[0]:.0f} s at {rate:.0f} msg/s; slope {slope / 1e3:.2f} kB/s '
              f'({slope * 3600 / 1e6:.1f} MB/h)')


def main() -> None:
    """Run the benchmark and print its figures."""
    ap = argparse.ArgumentParser()
    ap.add_argument('--publish', nargs=3, metavar=('RATE', 'SECONDS', 'OUT'))
    ap.add_argument('--rates', default='5000,10000,15000,20000')
    ap.add_argument('--seconds', type=float, default=3.0)
    ap.add_argument('--sim-seconds', type=float, default=120.0)
    ap.add_argument('--only', default='recorder,offline,recover,rss',
                    help='comma-separated parts to run')
    ap.add_argument('--rss-seconds', type=float, default=300.0)
    ap.add_argument('--rss-rate', type=float, default=500.0)
    args = ap.parse_args()
    if args.publish:
        publish(float(args.publish[0]), float(args.publish[1]), args.publish[2])
        return
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(1 + os.getpid() % 232)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONPATH'] = os.pathsep.join([str(REPO)] + [
        p for p in env.get('PYTHONPATH', '').split(os.pathsep) if p])
    best = 0.0
    parts = set(args.only.split(','))
    with tempfile.TemporaryDirectory() as tmpdir:
        tmp = Path(tmpdir)
        if 'recover' in parts:
            bench_recover(tmp)
        if 'rss' in parts:
            bench_rss(tmp, env, args.rss_seconds, args.rss_rate)
        for rate in (float(r) for r in args.rates.split(',') if 'recorder' in parts):
            sent, got, achieved, ordered = bench_rate(rate, args.seconds, tmp, env)
            lost = sent - got
            print(f'recorder: target {rate:>7.0f} msg/s, published {achieved:>7.0f} msg/s, '
                  f'{sent} sent, {got} recorded, lost {lost}, in order: {ordered}')
            if lost == 0 and ordered:
                best = max(best, achieved)
        if 'recorder' in parts:
            print(f'recorder throughput with zero loss: {best:.0f} msg/s (Odometry, target '
                  f'>= 20000)')
        if 'offline' in parts:
            bench_offline(tmp, args.sim_seconds)


if __name__ == '__main__':
    main()

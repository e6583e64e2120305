"""Benchmark: recorder throughput (no loss), memory, writer speed, offline replay/report.

Prints:
- writer: MCAP write speed per CPU second, the bag writer (own MCAP writer) against the
  ``mcap`` package's Writer.
- recorder: Odometry messages per second sustained with zero loss, ``--publishers``
  processes (reliable, keep-last 10000; CDR bytes, or ``--typed`` Odometry objects),
  recorder = ``python -m auv_dive_bag.recorder``; each rate runs for --seconds s
  (``--repeat`` times); loss = published - recorded (content and order checked); the
  recorder's CPU time per message.
- rss: the recorder's RSS over a long recording (values at 0/25/50/75/100 %, slope
  overall and over the second half).
- recover: recovery of a 240k-message bag with one corrupt chunk.
- controller replay and report from a bag: simulated seconds per wall second.

Targets: >= 20,000 msg/s recorded with zero loss; bounded RSS; recovery < 10 s;
controller replay >= 300x real time.
Run: python bench/bench_recorder.py [--only writer,recorder,offline,recover,rss]
     [--rates 5000,10000,15000,20000] [--seconds 3] [--repeat 3]
     [--rss-seconds 1500 --rss-rate 2000]
"""
from __future__ import annotations

import argparse
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def odom_cdr() -> tuple[bytearray, int]:
    """Serialized Odometry (frame ids set) and the byte offset of its pose.position.x."""
    import struct

    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message

    msg = Odometry()
    msg.header.frame_id = 'odom'
    msg.child_frame_id = 'base_link'
    msg.pose.pose.position.x = -1.2345e-300     # a sentinel found in the CDR bytes
    data = bytearray(serialize_message(msg))
    return data, data.index(struct.pack('<d', -1.2345e-300))


def publish(rate: float, seconds: float, out: str, first: int = 0, step: int = 1,
            raw: bool = True) -> None:
    """Child mode: publish Odometry at ``rate`` msg/s (1 ms batches); write count to out.

    Message j carries pose.position.x = first + j * step (several publishers interleave
    their numbers). ``raw``: publish the CDR bytes of an Odometry with x patched in
    (rclpy publishes serialized bytes as they are), so the Python message conversion,
    ~60 us per Odometry here, does not limit the rate; the recorder receives the same
    samples as from a typed publisher.
    """
    import struct

    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    rclpy.init()
    node = rclpy.create_node(f'bench_publisher_{first}')
    pub = node.create_publisher(Odometry, 'odom', QoSProfile(
        depth=10000, reliability=ReliabilityPolicy.RELIABLE))
    end = time.monotonic() + 30.0
    while pub.get_subscription_count() == 0 and time.monotonic() < end:
        time.sleep(0.02)
    time.sleep(0.3)
    msg = Odometry()
    msg.header.frame_id = 'odom'
    msg.child_frame_id = 'base_link'
    data, offset = odom_cdr()
    pack = struct.Struct('<d').pack_into
    n = int(rate * seconds)
    t0 = time.monotonic()
    k = 0
    while k < n:
        due = min(n, int((time.monotonic() - t0) * rate) + 1)
        while k < due:
            x = float(first + k * step)
            if raw:
                pack(data, offset, x)
                pub.publish(bytes(data))
            else:
                msg.pose.pose.position.x = x
                pub.publish(msg)
            k += 1
        time.sleep(0.001)
    elapsed = time.monotonic() - t0
    from rclpy.duration import Duration
    pub.wait_for_all_acked(Duration(seconds=30))   # a writer gone drops what is in flight
    Path(out).write_text(f'{n} {elapsed}')
    node.destroy_node()
    rclpy.try_shutdown()


def wait_written(bag: Path, quiet: float = 1.5, timeout: float = 120.0) -> None:
    """Wait until the recorder has written what it took (the MCAP stops growing).

    The recorder flushes at least every 0.5 s, so ``quiet`` s without growth means its
    DDS queue is empty.
    """
    end = time.monotonic() + timeout
    size, since = -1, time.monotonic()
    while time.monotonic() < end and time.monotonic() - since < quiet:
        now = sum(f.stat().st_size for f in bag.glob('*.mcap')) if bag.is_dir() else 0
        if now != size:
            size, since = now, time.monotonic()
        time.sleep(0.05)


def bench_rate(rate: float, seconds: float, tmp: Path, env: dict[str, str],
               publishers: int = 1, raw: bool = True, module: str = 'auv_dive_bag.recorder'
               ) -> tuple[int, int, float, bool, float]:
    """Record one run of ``publishers`` processes.

    Returns (sent, recorded, achieved rate, in order, recorder CPU s per message); in
    order: each publisher's messages are recorded in the order it published them.
    """
    from auv_dive_bag.reader import open_bag

    tag = f'{int(rate)}_{publishers}_{int(time.monotonic() * 1000)}'
    bag = tmp / f'bag_{tag}'
    rec = subprocess.Popen([sys.executable, '-m', module, '--ros-args',
                            '-p', f'output:={bag}', '-p', "topics:=['odom']"], env=env,
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    outs = [tmp / f'sent_{tag}_{i}.txt' for i in range(publishers)]
    pubs = [subprocess.Popen([sys.executable, __file__, '--publish', str(rate / publishers),
                              str(seconds), str(out), '--first', str(i), '--step',
                              str(publishers)] + ([] if raw else ['--typed']), env=env)
            for i, out in enumerate(outs)]
    import psutil
    proc = psutil.Process(rec.pid)
    cpu0 = None
    while any(p.poll() is None for p in pubs):
        if cpu0 is None and bag.is_dir():
            t = proc.cpu_times()            # after start-up, before the first message
            cpu0 = t.user + t.system
        time.sleep(0.05)
    wait_written(bag)
    t = proc.cpu_times()
    cpu = t.user + t.system - (cpu0 or 0.0)
    rec.send_signal(signal.SIGINT)
    rec.wait(120)
    sent, elapsed = 0, 0.0
    for out in outs:
        n, t = out.read_text().split()
        sent += int(n)
        elapsed = max(elapsed, float(t))
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')
        b = open_bag(bag)
    xs = [int(m.pose.pose.position.x) for _, m in b.decoded(['odom'])]
    in_order = all([x for x in xs if x % publishers == i] == list(
        range(i, sent, publishers)) for i in range(publishers)) if len(xs) == sent else \
        all(a < b for a, b in zip(xs, xs[1:]) if a % publishers == b % publishers)
    if len(xs) < sent:
        missing = sorted(set(range(sent)) - set(xs))
        print(f'  missing {len(missing)}: {missing[:5]} ... {missing[-5:]}', flush=True)
    shutil.rmtree(bag, ignore_errors=True)
    return sent, len(xs), sent / elapsed, in_order, cpu / max(1, len(xs))


def bench_writer(tmp: Path, n: int = 200_000) -> None:
    """Offline write speed (CPU time): the bag writer (own MCAP writer) vs the mcap Writer."""
    import struct

    from mcap.writer import CompressionType, Writer

    from auv_dive_bag.msgdefs import msgdef
    from auv_dive_bag.writer import BagWriter, qos_dict

    data, offset = odom_cdr()
    msgs = []
    for k in range(1000):
        struct.pack_into('<d', data, offset, float(k))
        msgs.append(bytes(data))
    figures = {}
    for compression in ('zstd', 'none'):
        t0 = time.process_time()
        with BagWriter(tmp / f'own_{compression}', compression=compression) as w:
            cid = w.add_topic('/odom', 'nav_msgs/msg/Odometry', [qos_dict()])
            write = w.write
            for k in range(n):
                write(cid, k * 1000, msgs[k % 1000], k * 1000)
        own = n / (time.process_time() - t0)
        definition, _ = msgdef('nav_msgs/msg/Odometry')
        t0 = time.process_time()
        with open(tmp / f'mcap_{compression}.mcap', 'wb') as f:
            mw = Writer(f, chunk_size=1024 * 1024, compression=CompressionType.ZSTD
                        if compression == 'zstd' else CompressionType.NONE)
            mw.start('ros2', 'bench')
            sid = mw.register_schema('nav_msgs/msg/Odometry', 'ros2msg', definition.encode())
            cid = mw.register_channel('/odom', 'cdr', sid)
            add = mw.add_message
            for k in range(n):
                add(cid, k * 1000, msgs[k % 1000], k * 1000, k)
            mw.finish()
        figures[compression] = (own, n / (time.process_time() - t0))
    for compression, (own, other) in figures.items():
        print(f'writer ({compression}, per CPU second): bag writer (own MCAP writer) '
              f'{own:,.0f} msg/s, mcap Writer {other:,.0f} msg/s ({n} Odometry, '
              f'{len(msgs[0])} B each)')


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
    sent = int(out.read_text().split()[0]) if out.exists() else 0
    pts = [(t, r) for t, r in samples if t > 20.0]     # after start-up and discovery
    if len(pts) >= 6:
        import numpy as np
        t, r = np.array(pts, dtype=float).T
        slope = np.polyfit(t, r, 1)[0]
        half = t >= t[0] + (t[-1] - t[0]) / 2
        slope2 = np.polyfit(t[half], r[half], 1)[0]
        quarters = ', '.join(f'{r[min(len(r) - 1, int(q * (len(r) - 1)))] / 1e6:.1f}'
                             for q in (0.0, 0.25, 0.5, 0.75, 1.0))
        print(f'recorder RSS over {t[-1] - t[0]:.0f} s at {rate:.0f} msg/s ({sent} '
              f'messages): {quarters} MB at 0/25/50/75/100 %; slope {slope / 1e3:.2f} kB/s '
              f'({slope * 3600 / 1e6:.1f} MB/h), second half {slope2 / 1e3:.2f} kB/s '
              f'({slope2 * 3600 / 1e6:.1f} MB/h); load {os.getloadavg()[0]:.1f}')


def main() -> None:
    """Run the benchmark and print its figures."""
    ap = argparse.ArgumentParser()
    ap.add_argument('--publish', nargs=3, metavar=('RATE', 'SECONDS', 'OUT'))
    ap.add_argument('--first', type=int, default=0, help='(--publish) first number')
    ap.add_argument('--step', type=int, default=1, help='(--publish) number step')
    ap.add_argument('--typed', action='store_true',
                    help='publish Odometry objects (rclpy converts each), not CDR bytes')
    ap.add_argument('--publishers', type=int, default=2,
                    help='publisher processes sharing the rate')
    ap.add_argument('--repeat', type=int, default=1, help='runs per rate (median)')
    ap.add_argument('--recorder', default='auv_dive_bag.recorder',
                    help='recorder module (to measure another version)')
    ap.add_argument('--rates', default='5000,10000,15000,20000')
    ap.add_argument('--seconds', type=float, default=3.0)
    ap.add_argument('--sim-seconds', type=float, default=120.0)
    ap.add_argument('--only', default='writer,recorder,offline,recover,rss',
                    help='comma-separated parts to run')
    ap.add_argument('--rss-seconds', type=float, default=300.0)
    ap.add_argument('--rss-rate', type=float, default=500.0)
    args = ap.parse_args()
    if args.publish:
        publish(float(args.publish[0]), float(args.publish[1]), args.publish[2],
                args.first, args.step, not args.typed)
        return
    sys.path.insert(0, str(REPO / 'test'))
    from ros_domain import DomainLease      # a domain no other DDS process here uses

    lease = DomainLease()
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(lease.domain)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONPATH'] = os.pathsep.join([str(REPO)] + [
        p for p in env.get('PYTHONPATH', '').split(os.pathsep) if p])
    best = 0.0
    parts = set(args.only.split(','))
    with tempfile.TemporaryDirectory() as tmpdir:
        tmp = Path(tmpdir)
        if 'writer' in parts:
            bench_writer(tmp)
        if 'recover' in parts:
            bench_recover(tmp)
        if 'rss' in parts:
            bench_rss(tmp, env, args.rss_seconds, args.rss_rate)
        for rate in (float(r) for r in args.rates.split(',') if 'recorder' in parts):
            ok = 0
            for _ in range(args.repeat):
                load = os.getloadavg()[0]
                sent, got, achieved, ordered, cpu = bench_rate(
                    rate, args.seconds, tmp, env, args.publishers, not args.typed,
                    args.recorder)
                lost = sent - got
                print(f'recorder: target {rate:>7.0f} msg/s, published {achieved:>7.0f} '
                      f'msg/s by {args.publishers} publisher(s) '
                      f'({"typed" if args.typed else "CDR bytes"}), {sent} sent, {got} '
                      f'recorded, lost {lost}, in order: {ordered}; recorder CPU '
                      f'{cpu * 1e6:.1f} us/msg; load {load:.1f}',
                      flush=True)
                if lost == 0 and ordered:
                    ok += 1
                    best = max(best, achieved)
            if ok * 2 <= args.repeat:
                break       # lost in most runs: higher rates will not do better
        if 'recorder' in parts:
            print(f'recorder throughput with zero loss: {best:.0f} msg/s (Odometry, target '
                  f'>= 20000)')
        if 'offline' in parts:
            bench_offline(tmp, args.sim_seconds)


if __name__ == '__main__':
    main()

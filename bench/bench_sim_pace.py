"""Measure the free-running simulator's pace over DDS; prints the error against the target.

Starts ``auv_dive_sim.node`` free-running (``real_time_factor`` from ``--rtf``) in a leased
ROS domain, answers every ``odom`` with a pitch torque as a controller would, and fits the
simulated time of the received states against their wall-clock receive times over
``--seconds`` of wall time (least squares, after a 1 s settling). Target: within 2 %.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(REPO), str(REPO / 'test')]

from geometry_msgs.msg import WrenchStamped  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402

from auv_dive_bringup.processes import start_node  # noqa: E402
from auv_dive_ros import contract  # noqa: E402
from auv_dive_ros import conversions as cv  # noqa: E402
from ros_domain import DomainLease  # noqa: E402


def envelope_rate(rx: np.ndarray, st: np.ndarray) -> float:
    """
    Sim s per wall s between the least-delayed states of the window's first and last fifth.

    Receive latency only ever adds delay, so the state with the smallest
    ``receive time - stamp / rate`` in each part marks the send time best.
    """
    rough = (st[-1] - st[0]) / (rx[-1] - rx[0])
    fifth = max(1, len(rx) // 5)
    lag = rx - st / rough
    i = int(np.argmin(lag[:fifth]))
    j = len(rx) - fifth + int(np.argmin(lag[-fifth:]))
    return float((st[j] - st[i]) / (rx[j] - rx[i]))


def measure(seconds: float, rtf: float,
            log: Path) -> tuple[float, float, int, int, float]:
    """Return (rtf least squares, rtf envelope, states, stamps out of sequence, max gap s)."""
    from ros_probe import Probe   # after ROS_DOMAIN_ID is set
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join([str(REPO), env.get('PYTHONPATH', '')])
    with Probe('bench_sim_pace') as probe:
        pub = probe.publisher(contract.CMD_PITCH_TORQUE, WrenchStamped, contract.QOS_COMMAND)

        def on_odom(msg: Odometry) -> None:
            cmd = cv.pitch_torque_to_wrench(0.1, 0.0)
            cmd.header.stamp = msg.header.stamp
            pub.publish(cmd)
        odom = probe.record(contract.ODOM, Odometry, contract.QOS_STATE, on_odom)
        proc = start_node('simulator', 'auv_dive_sim.node',
                          ['--params-file', str(REPO / 'config' / 'simulator.yaml'),
                           '-p', 'lockstep:=false', '-p', f'real_time_factor:={rtf}'],
                          env=env, log_path=log)
        try:
            if not probe.wait_for(lambda: len(odom) > 0, 60):
                raise RuntimeError(f'no odom from the simulator:\n{proc.output()}')
            t0 = odom[0][0]
            probe.wait_for(lambda: odom[-1][0] - t0 > seconds + 1.0, seconds + 60, poll=0.1)
        finally:
            proc.stop()
    pts = [(rx, cv.stamp_to_seconds(m.header.stamp)) for rx, m in odom
           if t0 + 1.0 <= rx <= t0 + 1.0 + seconds]
    rx, st = np.array(pts).T
    slope = float(np.polyfit(rx - rx[0], st - st[0], 1)[0])
    envelope = envelope_rate(rx, st)
    stamps = [cv.stamp_to_nanoseconds(m.header.stamp) for _, m in odom]
    period = stamps[1] - stamps[0]
    bad = sum(1 for a, b in zip(stamps, stamps[1:]) if b - a != period)
    return slope, envelope, len(pts), bad, float(np.max(np.diff(rx)))


def main() -> int:
    """Run the measurement and print the figure."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--seconds', type=float, default=60.0, help='measurement window, s')
    ap.add_argument('--rtf', type=float, default=1.0, help='real_time_factor')
    args = ap.parse_args()
    with DomainLease() as lease:
        os.environ['ROS_DOMAIN_ID'] = str(lease.domain)
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        log = Path(os.environ.get('TMPDIR', '/tmp')) / f'bench_sim_pace_{os.getpid()}.log'
        t_wall = time.monotonic()
        rate, envelope, n, bad, gap = measure(args.seconds, args.rtf, log)
    err = (rate / args.rtf - 1.0) * 100.0
    err_env = (envelope / args.rtf - 1.0) * 100.0
    print(f'free-running pace over {args.seconds:.0f} s wall ({n} states) at real_time_factor '
          f'{args.rtf:g}: least squares {rate:.5f} (error {err:+.3f} %), least-delayed '
          f'states {envelope:.5f} (error {err_env:+.3f} %), limit 2 %; stamps out of '
          f'sequence {bad}; largest receive gap {gap * 1e3:.1f} ms '
          f'[{time.monotonic() - t_wall:.0f} s total]')
    return 0 if abs(err_env) < 2.0 and bad == 0 else 1


if __name__ == '__main__':
    sys.exit(main())

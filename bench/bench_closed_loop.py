"""Benchmark of the multi-process closed loop over DDS (prints its figures).

1. Real-time factor of the three-process lockstep loop (the bring-up plan: simulator,
   controller, recorder) at the default 50 Hz control rate (target >= 19x), and how close
   the recorded run is to the headless runner.
2. Command round-trip latency: state published -> command received, against the
   controller node in lockstep (median, p99).
3. CPU use of each node in the free-running real-time loop (psutil).

Runs in a leased ROS domain (test/ros_domain.py), so it can run beside tests or a dive.

Run: ``python bench/bench_closed_loop.py [--duration 120] [--samples 2000]``.
"""
from __future__ import annotations

import argparse
import os
import re
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / 'test'))  # the DDS probe is a test helper

from auv_dive_bag.report import run_log_from_bag  # noqa: E402
from auv_dive_bringup import dive as bringup  # noqa: E402
from auv_dive_bringup import plan as bringup_plan  # noqa: E402
from auv_dive_bringup.processes import start_node  # noqa: E402
from auv_dive_control.laws import make_controller  # noqa: E402
from auv_dive_control.runtime import ControllerRuntime  # noqa: E402
from auv_dive_control.params import load_params_file, validate  # noqa: E402
from auv_dive_control.state import VehicleState  # noqa: E402
from auv_dive_ros import contract  # noqa: E402
from auv_dive_ros import conversions as cv  # noqa: E402
from auv_dive_ros.parameters import write_params_file  # noqa: E402
from auv_dive_sim import scenario as headless  # noqa: E402
from auv_dive_sim.frames import body_velocity_over_ground  # noqa: E402
from ros_domain import DomainLease  # noqa: E402

CONFIG = REPO / 'config'


def _env(domain: int) -> dict[str, str]:
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONPATH'] = os.pathsep.join([str(REPO)] + [p for p in env.get(
        'PYTHONPATH', '').split(os.pathsep) if p])
    return env


def _run(tmp: Path, domain: int, duration: float, lockstep: bool,
         on_start: Any = None) -> Any:
    """Run the bring-up plan (what dive and the launch file run); return (plan, result)."""
    plan = bringup_plan.plan_run(bringup_plan.RunOptions(out=tmp / 'run', duration=duration,
                                                         lockstep=lockstep))
    result, procs = bringup.run_plan(plan, _env(domain), on_start=on_start)
    return plan, result, procs


def bench_lockstep(duration: float, domain: int) -> None:
    """Print the lockstep real-time factor and the match with the headless runner."""
    cfg = headless.load_scenario(CONFIG / 'scenario_paper.yaml').replace(duration=duration)
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        t0 = time.monotonic()
        plan, result, procs = _run(tmp, domain, duration, lockstep=True)
        total = time.monotonic() - t0
        m = re.search(r'in ([0-9.]+) s wall: real-time factor ([0-9.]+)',
                      procs['simulator'].output())
        print(f'lockstep 3-process loop (the bring-up plan), {duration:g} s simulated at '
              f'50 Hz: exit codes {result.codes}')
        if m:
            print(f'  real-time factor {float(m.group(2)):.1f}x  (run {float(m.group(1)):.2f} s '
                  f'wall; {duration / total:.1f}x including start-up and stop, {total:.1f} s)')
        log = run_log_from_bag(plan.bag)
        n = int(round(duration * cfg.control_rate_hz))
        print(f'  bag: {len(log.columns["t"])} control instants (expected {n})')

        def edge_state(meas: Any) -> VehicleState:
            nu = body_velocity_over_ground(meas.eta, meas.nu, meas.z_dot)
            return VehicleState(meas.t, meas.eta, nu, meas.z_dot, meas.pitch_torque)
        headless.measurement_to_state = edge_state
        params = validate(load_params_file(CONFIG / 'controller_robust.yaml'),
                          strict_types=True)
        # as the node runs it by default: no measured achieved torque reaches the law
        ref = headless.run_scenario(ControllerRuntime.headless(
            make_controller(params), cfg.control_rate_hz, reference=cfg.reference(),
            use_achieved_torque=False), cfg)
        dz = np.max(np.abs(log.columns['z'][:n] - ref.columns['z']))
        dtau = np.max(np.abs(log.columns['tau_cmd'][:n] - ref.columns['tau_cmd']))
        print(f'  DDS vs headless runner: max |dz| {dz:.2e} m, max |dtau| {dtau:.2e} N m')


def bench_latency(samples: int, domain: int) -> None:
    """Print state -> command round-trip latency against the lockstep controller node."""
    from geometry_msgs.msg import WrenchStamped
    from nav_msgs.msg import Odometry

    from ros_probe import Probe
    env = _env(domain)
    os.environ.update({k: env[k] for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE')})
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        f = write_params_file(tmp / 'c.yaml', contract.CONTROLLER_NODE,
                              {'lockstep': True, 'state_timeout': 30.0})
        ctl = start_node('controller', 'auv_dive_control.node',
                         ['--params-file', str(CONFIG / 'controller_robust.yaml'),
                          '--params-file', str(f)], env, tmp / 'ctl.log')
        got = threading.Event()
        with Probe() as probe:
            probe.record(contract.CMD_PITCH_TORQUE, WrenchStamped, contract.QOS_COMMAND,
                         lambda m: got.set())
            pub = probe.publisher(contract.ODOM, Odometry, contract.QOS_STATE)
            probe.wait_for(lambda: pub.get_subscription_count() > 0 and probe.
                           publishers_matched(contract.CMD_PITCH_TORQUE) > 0, 30)
            lat = []
            for k in range(samples + 50):
                msg = cv.state_to_odometry(0.02 * (k + 1), [0, 0, 10.2, 0, 0.01, 0],
                                           [1.54, 0, 0, 0, 0, 0], 0.0)
                got.clear()
                t0 = time.perf_counter()
                pub.publish(msg)
                if not got.wait(2.0):
                    continue
                if k >= 50:
                    lat.append(time.perf_counter() - t0)
        ctl.stop()
    lat_us = np.array(lat) * 1e6
    print(f'command round trip (odom -> cmd/pitch_torque, lockstep controller, {len(lat)} '
          f'samples): median {np.median(lat_us):.0f} us, p99 {np.percentile(lat_us, 99):.0f} '
          'us  (probe on SingleThreadedExecutor, node on EventsExecutor)')


def bench_cpu(duration: float, domain: int) -> None:
    """Print the CPU use of each node in the free-running real-time loop."""
    import psutil   # only this benchmark needs it (requirements-test)
    usage: dict[str, float] = {}
    window = [0.0]

    def sample(procs: dict[str, Any]) -> None:
        def run() -> None:
            time.sleep(5.0)     # start-up, discovery
            ps = {n: psutil.Process(p.pid) for n, p in procs.items()}
            c0 = {n: sum(p.cpu_times()[:2]) for n, p in ps.items()}
            t0 = time.monotonic()
            time.sleep(duration)
            c1 = {n: sum(p.cpu_times()[:2]) for n, p in ps.items()}
            window[0] = time.monotonic() - t0
            usage.update({n: 100 * (c1[n] - c0[n]) / window[0] for n in ps})
        threading.Thread(target=run, daemon=True).start()

    with tempfile.TemporaryDirectory() as d:
        _run(Path(d), domain, duration + 10.0, lockstep=False, on_start=sample)
    parts = ', '.join(f'{n} {u:.1f} %' for n, u in usage.items())
    print(f'CPU in free-running real time (50 Hz, {window[0]:.0f} s, % of one core): {parts}')


def main() -> None:
    """Run the three benchmarks and print their figures."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--duration', type=float, default=120.0, help='lockstep sim time, s')
    ap.add_argument('--samples', type=int, default=2000, help='latency samples')
    ap.add_argument('--cpu-duration', type=float, default=10.0, help='real-time window, s')
    args = ap.parse_args()
    with DomainLease() as lease:      # a domain no other run on this machine uses
        bench_lockstep(args.duration, lease.domain)
        bench_latency(args.samples, lease.domain)
        bench_cpu(args.cpu_duration, lease.domain)


if __name__ == '__main__':
    main()

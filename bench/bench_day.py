"""Benchmark: a long (default 24 h) simulated paper-scenario run of ``robust``.

Prints, per simulated hour, the depth error (RMS, max), the approximation ratio from the
simulator's truth log and the range of every estimate over that hour, then the ranges over
the whole run (issue 11: estimates bounded over 24 h). A benchmark, not a unit test: it
takes about 10-15 min of CPU for 24 h. The loop runs hour by hour on one plant and one
controller runtime (the one closed loop, ``run_closed_loop``), so memory stays at one hour
of log. Run: ``python bench/bench_day.py [--hours 24]``.
"""
from __future__ import annotations

import argparse
import math
import time

import numpy as np

from auv_dive_sim.closed_loop import run_closed_loop
from auv_dive_sim.scenario import make_plant
from auv_dive_sim.suite import approximation_ratio, load_case, cases_dir, make_runtime

ESTIMATES = ('L1', 'L2', 'L3', 'L5', 'rho_hat', 'W_norm', 'd_hat', 'xi_z', 'xi_theta',
             'xi_q', 'trace_Q')


def main(argv: list[str] | None = None) -> int:
    """Run the long scenario and print the figures."""
    ap = argparse.ArgumentParser(description='long paper-scenario run of robust')
    ap.add_argument('--hours', type=float, default=24.0)
    ap.add_argument('--law', default='robust')
    args = ap.parse_args(argv)
    case = load_case(cases_dir() / 'paper.yaml')
    sc = case.scenario
    plant = make_plant(sc)
    rt = make_runtime(args.law, case)
    tc = sc.control_period
    per_hour = int(round(3600.0 / tc))
    lo = {n: math.inf for n in ESTIMATES}
    hi = {n: -math.inf for n in ESTIMATES}
    finite = True
    t0, c0 = time.perf_counter(), time.process_time()
    hours = int(math.ceil(args.hours))
    print(f'{"hour":>4} {"rms e_z":>8} {"max e_z":>8} {"ratio":>6}  ranges')
    for h in range(hours):
        n = per_hour if h + 1 <= args.hours else int(round((args.hours - h) * per_hour))
        log = run_closed_loop(plant, rt, n, tc, sc.u0, 10.0 * sc.divergence_bound)
        t = log['t']
        late = t >= max(t[0], sc.transient)
        e = log['e_z'][late]
        rng = []
        for name in ESTIMATES:
            v = log.internal(name)
            if v is None:
                continue
            finite = finite and bool(np.all(np.isfinite(v)))
            lo[name], hi[name] = min(lo[name], float(np.min(v))), max(hi[name], float(np.max(v)))
            rng.append(f'{name} [{np.min(v):.3g}, {np.max(v):.3g}]')
        print(f'{h + 1:>4} {np.sqrt(np.mean(e * e)):8.4f} {np.max(np.abs(e)):8.4f} '
              f'{approximation_ratio(log, max(t[0], 300.0)):6.3f}  ' + ', '.join(rng),
              flush=True)
        if log.meta['stopped_at'] is not None:
            print(f'stopped at t = {log.meta["stopped_at"]:.1f} s')
            break
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    print(f'\nranges over {args.hours:g} h (all finite: {finite}):')
    for name in ESTIMATES:
        if math.isfinite(lo[name]):
            print(f'  {name:<9} [{lo[name]:.4g}, {hi[name]:.4g}]')
    sim = args.hours * 3600.0
    print(f'{sim:.0f} simulated s in {wall:.0f} s wall ({sim / wall:.0f} x), '
          f'{cpu:.0f} s CPU ({sim / cpu:.0f} x)')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

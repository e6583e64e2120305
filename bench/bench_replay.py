"""Benchmark: controller replay speed, reading and decoding the bag included (issue 12).

A lockstep bag of the paper scenario is written headless (``--sim-seconds`` of simulated
time, the law of ``--controller``), then replayed ``--repeat`` times with each reader,
alternating:

- ``rosbags``: the bag reader's messages, every message decoded whole by rosbags (how
  replay read bags before ``auv_dive_bag.replay_input``);
- ``direct``: only the needed channels and fields, straight from the MCAP records.

Printed per reader (medians over the repeats): simulated seconds per wall second for the
whole ``replay_controller`` call (open, parameters, read + decode, step), for reading
alone and for the controller steps alone, and the whole call per second of process CPU
time (less sensitive to other load on the machine). Every replay must be bit-exact
(max |diff| = 0). Target: >= 300x real time for the whole call.

Run: python bench/bench_replay.py [--sim-seconds 120] [--repeat 9] [--controller paper]
"""
from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
TARGET = 300.0


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print its figures; exit 1 if a replay is not exact."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--sim-seconds', type=float, default=120.0)
    ap.add_argument('--repeat', type=int, default=9)
    ap.add_argument('--controller', default='paper',
                    help='config/controller_<name>.yaml (default: paper, as bench_recorder)')
    args = ap.parse_args(argv)
    import auv_dive_control.laws  # noqa: F401  (imports are not part of the figure)
    import auv_dive_ros.conversions  # noqa: F401
    from auv_dive_bag.headless import record_headless
    from auv_dive_bag.replay import clear_caches, replay_controller

    cfg = REPO / 'config'
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / 'lockstep'
        record_headless(bag, cfg / f'controller_{args.controller}.yaml',
                        cfg / 'scenario_paper.yaml', duration=args.sim_seconds)
        readers = {'rosbags': False, 'direct': True}
        for fast in readers.values():               # warm-up: caches, type store
            replay_controller(bag, fast_read=fast)
        runs: dict[str, list[tuple[float, float, float, float]]] = {k: [] for k in readers}
        exact = True
        for _ in range(args.repeat):
            for name, fast in readers.items():
                clear_caches()                      # each call parses the bag's files
                t0, c0 = time.perf_counter(), time.process_time()
                res = replay_controller(bag, fast_read=fast)
                wall, cpu = time.perf_counter() - t0, time.process_time() - c0
                runs[name].append((wall, cpu, res.read_time, res.wall_time))
                exact = exact and res.max_abs_diff == 0.0
        span = float(res.t[-1] - res.t[0])
        print(f'controller replay, {args.controller} law, {res.steps} states '
              f'({span:.0f} s simulated), medians of {args.repeat}; max |diff| '
              f'{res.max_abs_diff:.3g} N m')
        speeds = {}
        for name, rows in runs.items():
            wall, cpu, read, step = (statistics.median(c) for c in zip(*rows))
            walls = sorted(span / r[0] for r in rows)
            speeds[name] = span / wall
            print(f'  {name:>7}: whole call {span / wall:5.0f}x real time '
                  f'(range {walls[0]:.0f}-{walls[-1]:.0f}x; {span / cpu:.0f}x per CPU s); '
                  f'reading {span / read:5.0f}x ({read * 1e3:.0f} ms), '
                  f'steps {span / step:4.0f}x ({step * 1e3:.0f} ms)')
        print(f'  direct/rosbags: {speeds["direct"] / speeds["rosbags"]:.2f}x; target '
              f'>= {TARGET:.0f}x with reading: '
              f'{"met" if speeds["direct"] >= TARGET else "NOT met"}')
    return 0 if exact else 1


if __name__ == '__main__':
    sys.exit(main())

"""Campaign throughput: closed-loop runs per minute of the paper scenario (600 s).

Runs the example campaign (config/campaign_example.yaml: robust, paper, PID and
backstepping on +-20 % plants) with fewer draws on the local backend (every core), and
prints the per-run cost, runs per minute, the projected time of a 1,000-run campaign and
the campaign's result table. ``--draws 25`` reproduces the example campaign's table.

    python bench/bench_campaign.py [--draws 2] [--workers N] [--duration S] [--profile]
    python bench/bench_campaign.py --draws 25 --batched     # vectorised plants
"""
from __future__ import annotations

import argparse
import cProfile
import io
import os
import pstats
import statistics
import sys
import tempfile
import time
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from auv_dive_campaign import storage  # noqa: E402
from auv_dive_campaign.backends import LocalBackend  # noqa: E402
from auv_dive_campaign.report import write_report  # noqa: E402
from auv_dive_campaign.runner import make_tasks, run_campaign  # noqa: E402
from auv_dive_campaign.spec import loads_campaign  # noqa: E402

EXAMPLE = REPO / 'config' / 'campaign_example.yaml'


def _campaign_text(work: Path, draws: int, duration: float | None, batched: bool) -> str:
    data = yaml.safe_load(EXAMPLE.read_text())
    data['draws'] = draws
    if batched:
        data['run_function'] = 'auv_dive_campaign.batched:run'
    for name, file in list(data['controllers'].items()):
        if not (REPO / 'config' / file).is_file():  # control core's files not there yet
            from auv_dive_control.params import defaults, to_ros_yaml, validate
            path = work / file
            path.write_text(to_ros_yaml(validate(defaults(name))))
            data['controllers'][name] = str(path)
            print(f'note: {file} not in config/, using the {name} law defaults')
    scen = data.setdefault('scenario', {})
    if scen.get('file') and not (REPO / 'config' / scen['file']).is_file():
        print(f'note: {scen["file"]} not in config/, using the built-in paper scenario')
        scen.pop('file')
    if duration:
        scen['overrides'] = {**(scen.get('overrides') or {}), 'duration': duration}
    return yaml.safe_dump(data, sort_keys=False)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--draws', type=int, default=2, help='plants (runs = 4 x draws)')
    ap.add_argument('--workers', type=int, default=None, help='default: every core')
    ap.add_argument('--duration', type=float, default=None, help='override, s (600 s)')
    ap.add_argument('--batch-size', type=int, default=None, help='runs per batch')
    ap.add_argument('--out', default=None, help='keep the campaign here (default: temp)')
    ap.add_argument('--profile', action='store_true', help='profile one run in-process')
    ap.add_argument('--batched', action='store_true',
                    help='vectorised plants (auv_dive_campaign.batched:run, pays from ~50 '
                         'runs a batch)')
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        text = _campaign_text(work, args.draws, args.duration, args.batched)
        (work / 'campaign.yaml').write_text(text)
        spec = loads_campaign(text, source_path=str(work / 'campaign.yaml'),
                              base_dir=REPO / 'config')
        if args.profile:
            from auv_dive_campaign.runner import execute_batch
            pr = cProfile.Profile()
            pr.enable()
            execute_batch(make_tasks(spec)[:1])
            pr.disable()
            buf = io.StringIO()
            pstats.Stats(pr, stream=buf).sort_stats('tottime').print_stats(12)
            print(buf.getvalue())
        out = Path(args.out) if args.out else work / 'out'
        workers = args.workers or os.cpu_count() or 1
        t0 = time.perf_counter()
        with LocalBackend(workers) as pool:
            summary = run_campaign(spec, out, pool, batch_size=args.batch_size, progress=False)
        wall = time.perf_counter() - t0
        table = storage.read_results(out)
        per_run = table.column('wall_time_s').to_pylist()
        ctrl = table.column('controller').to_pylist()
        print(f'paper scenario ({spec.scenario_overrides.get("duration", 600.0)} s '
              f'simulated), {summary.executed} runs on {workers} workers, run function '
              f'{spec.run_function}: {wall:.1f} s wall')
        print(f'closed-loop runs per minute: {60.0 * summary.executed / wall:.1f}')
        print(f'per-run cost (one core; batched: batch time / runs): '
              f'median {statistics.median(per_run):.2f} s')
        for c in spec.controller_names:
            v = [w for w, k in zip(per_run, ctrl) if k == c]
            print(f'  {c:<13} median {statistics.median(v):.2f} s')
        print(f'projected 1,000-run campaign: {1000 * wall / summary.executed / 60.0:.1f} min')
        print(f'status: {summary.by_status}')
        _, report = write_report(out, with_plot=bool(args.out))
        print(report, end='')
    return 0


if __name__ == '__main__':
    sys.exit(main())

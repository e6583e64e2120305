"""Campaign throughput: closed-loop runs per minute of the paper scenario (600 s), both paths.

Runs the example campaign (config/campaign_example.yaml: robust, paper, PID and
backstepping on +-20 % plants) on the local backend (2 workers by default) twice: with
the batched run function (the default, `auv_dive_campaign.batched:run`: plants and laws
vectorised over the batch, batches sized as for a 1,000-run campaign) and with the
single-run path (`auv_dive_campaign.closed_loop:run`), and prints for each the runs per
minute, the per-run cost and the projected time of a 1,000-run campaign, then the result
table of the last path run.

    python bench/bench_campaign.py                              # both paths
    python bench/bench_campaign.py --path batched --draws 250   # a 1,000-run campaign
    python bench/bench_campaign.py --path single --single-draws 25 --profile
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
from auv_dive_campaign.runner import (default_batch_size, make_tasks,  # noqa: E402
                                      run_campaign)
from auv_dive_campaign.spec import loads_campaign  # noqa: E402

EXAMPLE = REPO / 'config' / 'campaign_example.yaml'
SINGLE = 'auv_dive_campaign.closed_loop:run'
BATCHED = 'auv_dive_campaign.batched:run'


def _campaign_text(work: Path, draws: int, duration: float | None, run_function: str) -> str:
    data = yaml.safe_load(EXAMPLE.read_text())
    data['draws'] = draws
    data['run_function'] = run_function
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


def _bench(work: Path, label: str, draws: int, run_function: str, args: argparse.Namespace,
           batch_size: int | None) -> tuple[Path, float]:
    """Run one path; print its figures; return (output dir, runs per minute)."""
    sub = work / label
    sub.mkdir()
    text = _campaign_text(sub, draws, args.duration, run_function)
    (sub / 'campaign.yaml').write_text(text)
    spec = loads_campaign(text, source_path=str(sub / 'campaign.yaml'),
                          base_dir=REPO / 'config')
    if args.profile:
        from auv_dive_campaign.runner import execute_batch
        tasks = make_tasks(spec)
        pr = cProfile.Profile()
        pr.enable()
        execute_batch(tasks[:batch_size or 1])
        pr.disable()
        buf = io.StringIO()
        pstats.Stats(pr, stream=buf).sort_stats('tottime').print_stats(12)
        print(buf.getvalue())
    out = Path(args.out) / label if args.out else sub / 'out'
    t0 = time.perf_counter()
    with LocalBackend(args.workers) as pool:
        summary = run_campaign(spec, out, pool, batch_size=batch_size, progress=False)
    wall = time.perf_counter() - t0
    table = storage.read_results(out)
    per_run = table.column('wall_time_s').to_pylist()
    ctrl = table.column('controller').to_pylist()
    rate = 60.0 * summary.executed / wall
    print(f'[{label}] run function {run_function}: paper scenario '
          f'({spec.scenario_overrides.get("duration", 600.0)} s simulated), '
          f'{summary.executed} runs on {args.workers} workers (local backend), batches of '
          f'{batch_size or "default"}: {wall:.1f} s wall')
    print(f'[{label}] closed-loop runs per minute: {rate:.1f}')
    print(f'[{label}] per-run cost (one core; batched: batch time / runs): median '
          f'{statistics.median(per_run):.3f} s')
    for c in spec.controller_names:
        v = [w for w, k in zip(per_run, ctrl) if k == c]
        print(f'[{label}]   {c:<13} median {statistics.median(v):.3f} s')
    print(f'[{label}] projected 1,000-run campaign: {1000.0 / rate:.1f} min')
    print(f'[{label}] status: {summary.by_status}')
    return out, rate


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--path', choices=('both', 'batched', 'single'), default='both')
    ap.add_argument('--draws', type=int, default=128,
                    help='plants of the batched path (runs = 4 x draws; default 128)')
    ap.add_argument('--single-draws', type=int, default=4,
                    help='plants of the single-run path (default 4)')
    ap.add_argument('--workers', type=int, default=2, help='local workers (default 2)')
    ap.add_argument('--duration', type=float, default=None, help='override, s (600 s)')
    ap.add_argument('--batch-size', type=int, default=None,
                    help='runs per batch of the batched path (default: as for 1,000 runs)')
    ap.add_argument('--out', default=None, help='keep the campaigns here (default: temp)')
    ap.add_argument('--profile', action='store_true', help='profile one batch in-process')
    args = ap.parse_args()
    print(f'load average before: {" ".join(f"{x:.2f}" for x in os.getloadavg())}, '
          f'{os.cpu_count()} cores')
    batch = args.batch_size or default_batch_size(1000, args.workers, 4, batched=True)
    rates = {}
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        out = None
        if args.path in ('both', 'single'):
            out, rates['single'] = _bench(work, 'single', args.single_draws, SINGLE, args,
                                          None)
        if args.path in ('both', 'batched'):
            out, rates['batched'] = _bench(work, 'batched', args.draws, BATCHED, args, batch)
        if len(rates) == 2:
            print(f'speed-up batched / single: {rates["batched"] / rates["single"]:.1f}x')
        print(f'load average after: {" ".join(f"{x:.2f}" for x in os.getloadavg())}')
        _, report = write_report(out, with_plot=bool(args.out))
        print(report, end='')
    return 0


if __name__ == '__main__':
    sys.exit(main())

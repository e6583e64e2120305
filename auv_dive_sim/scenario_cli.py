"""
Headless paper scenario with every controller: metrics table and the paper's figures.

``python -m auv_dive_sim.scenario_cli --out DIR`` runs ``config/scenario_paper.yaml``
for ``robust`` (stern planes), ``paper`` (ideal torque actuator, the paper's setting, and
stern planes), ``pid`` and ``backstepping`` (stern planes), prints the metrics side by
side and writes PNG figures (and ``metrics.txt``, ``<run>.npz`` logs) to DIR.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from auv_dive_control.errors import ParameterError
from auv_dive_control.laws import make_controller
from auv_dive_control.metrics import compute_metrics, format_table
from auv_dive_control.params import load_params_file, validate
from auv_dive_control.plots import plot_all
from auv_dive_control.runlog import RunLog
from auv_dive_core.paths import config_path
from auv_dive_sim.scenario import load_scenario, run_scenario

__all__ = ['main', 'RUNS']

# (label, controller params file, actuator mode)
RUNS: tuple[tuple[str, str, str], ...] = (
    ('robust/fins', 'controller_robust.yaml', 'fins'),
    ('paper/ideal', 'controller_paper.yaml', 'ideal'),
    ('paper/fins', 'controller_paper.yaml', 'fins'),
    ('pid/fins', 'controller_pid.yaml', 'fins'),
    ('backstepping/fins', 'controller_backstepping.yaml', 'fins'),
)


def _config(name: str) -> Path:
    return config_path(name)


def main(argv: list[str] | None = None) -> int:
    """Run the scenario for every controller; returns the process exit code."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--out', type=Path, default=Path('out/headless'),
                    help='output directory for figures, metrics and logs')
    ap.add_argument('--scenario', type=Path, default=None,
                    help='scenario YAML (default: config/scenario_paper.yaml)')
    ap.add_argument('--duration', type=float, default=None, help='override duration, s')
    ap.add_argument('--only', nargs='*', default=None,
                    help=f'subset of run labels {[r[0] for r in RUNS]}')
    args = ap.parse_args(argv)
    try:
        cfg = load_scenario(args.scenario or _config('scenario_paper.yaml'))
        if args.duration is not None:
            cfg = cfg.replace(duration=args.duration)
        runs = [r for r in RUNS if args.only is None or r[0] in args.only]
        params = {label: validate(load_params_file(_config(f)), strict_types=True)
                  for label, f, _ in runs}
    except ParameterError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    logs: dict[str, RunLog] = {}
    results = {}
    for label, _, mode in runs:
        t0 = time.perf_counter()
        log = run_scenario(make_controller(params[label]), cfg.replace(actuator_mode=mode))
        wall = time.perf_counter() - t0
        logs[label] = log
        results[label] = compute_metrics(log)
        log.save_npz(args.out / f"{label.replace('/', '_')}.npz")
        stopped = log.meta['stopped_at']
        note = f', stopped at {stopped:.1f} s' if stopped is not None else ''
        print(f'{label:<20} {cfg.duration:.0f} s simulated in {wall:.1f} s wall{note}',
              flush=True)
    table = format_table(results)
    head = (f'paper scenario: z_d = {cfg.ref_mean:g} + {cfg.ref_amplitude:g} sin('
            f'{cfg.ref_omega:g} t), u0 = {cfg.u0} m/s, dfz = {cfg.dfz_gain} z, '
            f'{cfg.duration:g} s, metrics for t >= {cfg.transient:g} s')
    print(head)
    print(table)
    (args.out / 'metrics.txt').write_text(head + '\n' + table + '\n')
    ok = {k: v for k, v in logs.items() if not results[k]['diverged']}
    paths = plot_all(ok or logs, args.out)
    bad = [k for k in logs if results[k]['diverged']]
    if bad:
        paths += plot_all({k: logs[k] for k in bad}, args.out / 'diverged')
    print(f'wrote {len(paths)} figures to {args.out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())

"""Command line: ``campaign run FILE --out DIR`` and ``campaign report DIR``."""
from __future__ import annotations

import argparse
import sys
from typing import Sequence

from .backends import make_backend
from .errors import CampaignError
from .report import write_report
from .runner import run_campaign
from .spec import REGISTERED_RUN_FUNCTIONS, load_campaign


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog='campaign', description=(
        'Monte Carlo robustness campaigns of the auv_dive controllers over plant '
        'uncertainty (headless, no DDS).'))
    sub = ap.add_subparsers(dest='command', required=True)
    run = sub.add_parser('run', help='run or resume a campaign')
    run.add_argument('file', help='campaign YAML file')
    run.add_argument('--out', required=True, help='output directory (resumed if it exists)')
    run.add_argument('--backend', choices=('local', 'dask'), default='local',
                     help='local process pool (default) or Dask distributed')
    run.add_argument('--scheduler', default=None,
                     help='Dask scheduler address, e.g. tcp://host:8786 (default: LocalCluster)')
    run.add_argument('--workers', type=int, default=None,
                     help='worker processes (default: every core)')
    run.add_argument('--batch-size', type=int, default=None, help='runs per stored batch')
    run.add_argument('--max-runs', type=int, default=None,
                     help='stop after this many new runs (resume later)')
    run.add_argument('--no-progress', action='store_true', help='no progress bar')
    run.add_argument('--no-report', action='store_true',
                     help='do not write the report when the campaign is complete')
    run.add_argument('--dashboard', default=None, metavar='[HOST:]PORT',
                     help='Dask LocalCluster dashboard (default off; a bare port listens '
                          'on 127.0.0.1 only)')
    run.add_argument('--allow-module', action='append', default=[], metavar='MODULE',
                     help='allow the campaign file to name a run_function from MODULE '
                          '(runs its code; default: registered run functions only)')
    rep = sub.add_parser('report', help='summarise a campaign output directory')
    rep.add_argument('dir', help='campaign output directory')
    rep.add_argument('--no-plot', action='store_true', help='skip the PNG plot')
    val = sub.add_parser('validate', help='check a campaign file without running it '
                                          '(never imports or runs user code)')
    val.add_argument('file', help='campaign YAML file')
    val.add_argument('--allow-module', action='append', default=[], metavar='MODULE',
                     help='accept a run_function from MODULE (not imported by validate)')
    return ap


def _run(args: argparse.Namespace) -> int:
    spec = load_campaign(args.file, allow_modules=tuple(args.allow_module))
    for name, value in (('--workers', args.workers), ('--batch-size', args.batch_size)):
        if value is not None and value <= 0:
            msg = f'{name} must be > 0, got {value}'
            raise CampaignError(msg)
    backend = make_backend(args.backend, workers=args.workers, scheduler=args.scheduler,
                           dashboard=args.dashboard)
    try:
        summary = run_campaign(spec, args.out, backend, batch_size=args.batch_size,
                               max_runs=args.max_runs, progress=not args.no_progress)
    finally:
        backend.close()
    counts = ', '.join(f'{k} {v}' for k, v in summary.by_status.items())
    stored = summary.already_done + summary.executed
    print(f'{spec.name}: {summary.executed} runs in {summary.wall_time_s:.1f} s '
          f'({summary.runs_per_minute:.1f} runs/min; {counts}); '
          f'{stored}/{summary.total} stored in {args.out}')
    if stored >= summary.total and not args.no_report:
        _, text = write_report(args.out)
        print(text, end='')
    elif stored < summary.total:
        print(f'incomplete: run the same command again to resume '
              f'({summary.total - stored} runs left)')
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``campaign`` console script; returns the exit status."""
    args = _parser().parse_args(argv)
    try:
        if args.command == 'run':
            return _run(args)
        if args.command == 'report':
            _, text = write_report(args.dir, with_plot=not args.no_plot)
            print(text, end='')
            return 0
        spec = load_campaign(args.file, allow_modules=tuple(args.allow_module),
                             import_code=False)
        print(f'{spec.name}: {spec.draws} draws x {len(spec.controllers)} controllers = '
              f'{spec.n_runs} runs; drawn: {", ".join(spec.draw_names()) or "nothing"}')
        if spec.run_function not in REGISTERED_RUN_FUNCTIONS:
            print(f'note: run function {spec.run_function} was not imported; its checks '
                  '(coefficients, controller files, scenario) run with `campaign run`')
        return 0
    except CampaignError as exc:
        print(f'campaign: error: {exc}', file=sys.stderr)
        return 2
    except MemoryError:
        print('campaign: error: out of memory', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print('campaign: interrupted; finished runs are stored, run again to resume',
              file=sys.stderr)
        return 130


if __name__ == '__main__':
    sys.exit(main())

"""
The one command: the paper's dive closed loop over DDS, recorded, with a summary.

``python -m auv_dive_bringup.dive --out DIR [--law robust] [--duration 600]
[--realtime] [--no-record] [--namespace /auv1 | --vehicles auv1,auv2]`` runs the
bring-up plan (:mod:`auv_dive_bringup.plan`, the same plan ``ros2 launch auv_dive
dive.launch.py`` runs): the recorder, the controller and the simulator as separate
processes (``python -m ...`` with this environment), waits until the simulators end the
scenario, stops the others cleanly (SIGINT, wait, report their exit codes), then prints
the metrics table of the run rebuilt from the bag (auv_dive_bag.report, i.e.
auv_dive_control's metrics) and writes the plots. A node that dies fails the run at once.

Lockstep by default (deterministic, faster than real time); ``--realtime`` runs the
simulator free-running at wall-clock pace and the controller on a timer on /clock.

Output: ``DIR/bag`` (rosbag2 MCAP), ``DIR/plots``, ``DIR/params`` (the exact parameter
files the nodes got), ``DIR/logs`` (each node's output), ``DIR/summary.txt``.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Callable

from auv_dive_bag.report import report
from auv_dive_bringup import plan as bringup_plan
from auv_dive_bringup.plan import Plan, PlanError, RunOptions
from auv_dive_bringup.processes import NodeProcess, start_node
from auv_dive_ros.parameters import write_params_file
from auv_dive_ros.run_params import controller_node_parameters, sim_parameters

__all__ = ['sim_parameters', 'controller_node_parameters', 'write_params_file', 'main',
           'RECORD_WAIT', 'run_plan', 'RunResult', 'options_from_cli']

# Kept for callers of the old module (the plan derives the waits from the contract).
RECORD_WAIT = ['odom:2', 'odom_ned', 'diving_state', 'fins', 'sim/truth', '/clock']
_POLL = 0.05     # s between checks of the children
# Nodes start through the entry points (interruptible while importing), as ros2 run does.
ENTRY_MODULE = 'auv_dive_bringup.entry_points'


def _arg(name: str) -> bringup_plan.Argument:
    return next(a for a in bringup_plan.ARGUMENTS if a.name == name)


def _parse(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog='python -m auv_dive_bringup.dive',
                                 description=(__doc__ or '').split('\n\n')[0])
    ap.add_argument('--out', required=True, help='output directory (created)')
    ap.add_argument('--law', default=None, choices=bringup_plan.law_names(),
                    help=_arg('law').description + ' (default robust)')
    ap.add_argument('--duration', type=float, default=None, help=_arg('duration').description)
    ap.add_argument('--realtime', action='store_true',
                    help='free-running at wall-clock pace instead of lockstep')
    ap.add_argument('--real-time-factor', type=float, default=1.0,
                    help=_arg('real_time_factor').description)
    ap.add_argument('--no-record', action='store_true', help='do not record (no summary)')
    ap.add_argument('--scenario', default=_arg('scenario').default,
                    help=_arg('scenario').description)
    ap.add_argument('--controller-params', default=None,
                    help=_arg('controller_params').description)
    ap.add_argument('--namespace', default='', help=_arg('namespace').description)
    ap.add_argument('--vehicles', default='', help=_arg('vehicles').description)
    return ap.parse_args(argv)


def options_from_cli(argv: list[str] | None) -> RunOptions:
    """Parse a dive command line into RunOptions (the launch file's arguments, CLI style)."""
    a = _parse(argv)
    return RunOptions(out=Path(a.out), law=a.law, lockstep=not a.realtime,
                      duration=a.duration, real_time_factor=a.real_time_factor,
                      record=not a.no_record, scenario=a.scenario,
                      controller_params=a.controller_params, namespace=a.namespace,
                      vehicles=tuple(v for v in a.vehicles.split(',') if v.strip()))


class RunResult:
    """Exit codes and timing of a run of the plan."""

    def __init__(self) -> None:
        self.codes: dict[str, int | None] = {}
        self.failure: str | None = None
        self.interrupted = False
        self.wall = 0.0

    @property
    def ok(self) -> bool:
        """True when the run ended and every node exited 0."""
        return (self.failure is None and not self.interrupted
                and all(c == 0 for c in self.codes.values()))


def run_plan(plan: Plan, env: dict[str, str] | None = None,
             on_start: Callable[[dict[str, NodeProcess]], None] | None = None
             ) -> tuple[RunResult, dict[str, NodeProcess]]:
    """
    Start the plan's processes, wait for the run to end, stop the rest; never raises.

    The run has ended when every ``ends_run`` process (the simulators) exited 0. Any
    process exiting otherwise, or before the end, fails the run; so does the run not
    ending within ``plan.run_timeout``. Ctrl-C stops everything (``interrupted``).
    ``on_start`` is called with the started processes (tests use it to inject faults).
    """
    env = bringup_plan.environment(env)
    logs = plan.out / 'logs'
    result = RunResult()
    procs: dict[str, NodeProcess] = {}
    t0 = time.monotonic()
    try:
        for p in plan.processes:
            procs[p.label] = start_node(p.label, ENTRY_MODULE, p.ros_args(), env,
                                        logs / f'{p.label.replace("/", "_")}.log',
                                        extra_args=[p.executable])
        if on_start is not None:
            on_start(procs)
        enders = {p.label for p in plan.processes if p.ends_run}
        while True:
            for p in plan.processes:
                code = procs[p.label].proc.poll()
                if code is None or p.label in result.codes:
                    continue
                result.codes[p.label] = code
                if code != 0:
                    result.failure = f'{p.label} exited with code {code} during the run'
                elif not p.ends_run:
                    result.failure = f'{p.label} exited before the end of the run'
            if result.failure or enders <= set(result.codes):
                break
            if plan.run_timeout is not None and time.monotonic() - t0 > plan.run_timeout:
                result.failure = f'the run did not end within {plan.run_timeout:.0f} s wall'
                break
            time.sleep(_POLL)
        if result.failure is None:
            time.sleep(plan.drain_time)     # the recorder takes the last acked samples
    except KeyboardInterrupt:
        result.interrupted = True
        print('bringup: interrupted; stopping the nodes', file=sys.stderr)
    result.wall = time.monotonic() - t0
    for label in reversed(list(procs)):     # simulators first, the recorder last
        code = procs[label].stop(timeout=plan.stop_timeout, interrupted=result.interrupted)
        if result.codes.get(label) is None:
            result.codes[label] = code
    return result, procs


def main(argv: list[str] | None = None) -> int:
    """Run the plan, stop it cleanly, print the summary; return the exit code.

    0: the run ended and every node exited 0; 1: it failed; 130: interrupted (Ctrl-C);
    2: bad options.
    """
    try:
        options = options_from_cli(argv)
        plan = bringup_plan.plan_run(options)
    except PlanError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    print(plan.describe(), flush=True)
    result, procs = run_plan(plan)
    logs = plan.out / 'logs'
    for label, code in result.codes.items():
        log = logs / f'{label.replace("/", "_")}.log'
        state = 'ok' if code == 0 else f'FAILED (exit {code}; see {log})'
        print(f'  {label}: {state}')
    if result.failure:
        print(f'bringup: FAILED: {result.failure}', file=sys.stderr)
    for label, code in result.codes.items():
        if code != 0:
            tail = procs[label].output().strip().splitlines()[-15:]
            print(f'--- {label} log (tail) ---', *tail, sep='\n', file=sys.stderr)
    rtf = plan.duration / result.wall if result.wall > 0 else float('nan')
    text = [f'wall time {result.wall:.1f} s for {plan.duration:g} s simulated '
            f'(real-time factor {rtf:.1f}x)' if result.ok else
            f'{"INTERRUPTED" if result.interrupted else "FAILED"} after {result.wall:.1f} s '
            f'wall (scenario of {plan.duration:g} s not finished)']
    code = 0 if result.ok else 130 if result.interrupted else 1
    if plan.bag is not None and len(plan.namespaces) == 1:
        try:
            table, plots = report([plan.bag], plan.out / 'plots')
            text += ['', table, ''] + [f'plot: {p}' for p in plots]
        except Exception as exc:   # noqa: BLE001 - report what failed, keep the bag
            text.append(f'summary from the bag failed: {type(exc).__name__}: {exc}')
            code = 1
    elif plan.bag is not None:
        text.append(f'bag {plan.bag} holds vehicles {", ".join(plan.namespaces)} '
                    '(the summary report reads one vehicle per bag)')
    summary = '\n'.join(text)
    print(summary)
    (plan.out / 'summary.txt').write_text(summary + '\n')
    return code


if __name__ == '__main__':
    sys.exit(main())

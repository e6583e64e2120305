"""
The one command: the paper's dive closed loop over DDS, recorded, with a summary.

``python -m auv_dive_bringup.dive --out DIR [--law robust] [--duration 600]
[--realtime]`` starts the simulator, the controller and the recorder as separate
processes (``python -m ...`` with this environment), runs the scenario
(``config/scenario_paper.yaml`` unless ``--scenario``) to its end, stops the controller
and the recorder cleanly (SIGINT, wait, report their exit codes), then prints the metrics
table of the run rebuilt from the bag (auv_dive_bag.report, i.e. auv_dive_control's
metrics) and writes the plots.

Lockstep by default (deterministic, faster than real time); ``--realtime`` runs the
simulator free-running at wall-clock pace and the controller on a timer on /clock.

Output: ``DIR/bag`` (rosbag2 MCAP), ``DIR/plots``, ``DIR/params`` (the exact parameter
files the nodes got), ``DIR/logs`` (each node's output), ``DIR/summary.txt``.
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path
from typing import Any, Mapping

from auv_dive_ros import contract
from auv_dive_bringup.processes import NodeProcess, start_node

__all__ = ['sim_parameters', 'controller_node_parameters', 'write_params_file', 'main',
           'RECORD_WAIT']

# The simulator starts once these are matched (controller + recorder on odom, recorder on
# the rest), so the bag holds every state from t = 0.
RECORD_WAIT = ['odom:2', 'odom_ned', 'diving_state', 'fins', 'sim/truth', 'clock']


def sim_parameters(cfg: Any, lockstep: bool = True, exit_at_end: bool = True,
                   wait_for: list[str] | None = None) -> dict[str, Any]:
    """Return the simulator parameters for a ScenarioConfig (as scenario.make_plant maps it)."""
    sim: dict[str, Any] = {
        'dt': float(cfg.physics_dt), 'actuator_mode': cfg.actuator_mode,
        'fin_limit': math.radians(cfg.fin_limit_deg), 'speed': float(cfg.u0),
        'dfz_enabled': True, 'dfz_gain': float(cfg.dfz_gain),
        'initial_eta': [float(v) for v in cfg.initial_eta],
        'initial_nu': [float(v) for v in cfg.initial_nu]}
    sim.update(dict(cfg.sim))
    sim.update({'lockstep': lockstep, 'control_period': cfg.control_period,
                'duration': float(cfg.duration), 'exit_at_end': exit_at_end,
                'command_timeout': 1.0, 'wait_for_subscribers': wait_for or ['odom']})
    return sim


def controller_node_parameters(cfg: Any, lockstep: bool = True,
                               wait_for: list[str] | None = None) -> dict[str, Any]:
    """Return the controller node-level parameters for a ScenarioConfig (rate, reference)."""
    return {'lockstep': lockstep, 'rate_hz': float(cfg.control_rate_hz),
            'reference.mode': 'sinusoid', 'reference.mean': float(cfg.ref_mean),
            'reference.amplitude': float(cfg.ref_amplitude),
            'reference.omega': float(cfg.ref_omega), 'use_sim_time': True,
            'state_timeout': 2.0, 'wait_for_subscribers': wait_for or ['']}


def _yaml_value(v: Any) -> str:
    if isinstance(v, bool):
        return 'true' if v else 'false'
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, str):
        return f"'{v}'"
    if isinstance(v, (list, tuple)):
        return '[' + ', '.join(_yaml_value(x) for x in v) + ']'
    return str(v)


def write_params_file(path: str | os.PathLike[str], node: str,
                      params: Mapping[str, Any]) -> Path:
    """Write a ROS 2 params file (``node: ros__parameters:``; dotted names kept flat)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = [f'{node}:', '  ros__parameters:']
    lines += [f'    {k}: {_yaml_value(v)}' for k, v in params.items()]
    path.write_text('\n'.join(lines) + '\n')
    return path


def _parse(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog='python -m auv_dive_bringup.dive',
                                 description=__doc__.split('\n\n')[0])
    ap.add_argument('--out', required=True, help='output directory (created)')
    ap.add_argument('--law', default='robust', choices=('robust', 'paper', 'pid',
                                                        'backstepping'))
    ap.add_argument('--duration', type=float, default=None,
                    help='simulated time, s (default: the scenario, 600)')
    ap.add_argument('--realtime', action='store_true',
                    help='free-running at wall-clock pace instead of lockstep')
    ap.add_argument('--scenario', default='scenario_paper.yaml',
                    help='scenario file (a name in config/ or a path)')
    ap.add_argument('--controller-params', default=None,
                    help='controller params file (default config/controller_<law>.yaml)')
    return ap.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    """Run the closed loop, stop it cleanly, print the summary; return the exit code."""
    args = _parse(argv)
    from auv_dive_control.errors import ParameterError
    from auv_dive_sim.scenario import load_scenario
    from auv_dive_core.errors import ConfigError
    from auv_dive_core.paths import resolve_config

    out = Path(args.out)
    try:
        scenario_file = resolve_config(args.scenario)
        cfg = load_scenario(scenario_file)
        if args.duration is not None:
            cfg = cfg.replace(duration=float(args.duration))
        ctl_file = resolve_config(args.controller_params or f'controller_{args.law}.yaml')
    except (ConfigError, ParameterError) as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    bag_dir = out / 'bag'
    if bag_dir.exists():
        print(f'error: {bag_dir} exists; choose a new --out', file=sys.stderr)
        return 2
    lockstep = not args.realtime
    pdir, logs = out / 'params', out / 'logs'
    sim_file = write_params_file(pdir / 'simulator.yaml', contract.SIMULATOR_NODE,
                                 sim_parameters(cfg, lockstep, True, RECORD_WAIT))
    ctl_node_file = write_params_file(
        pdir / 'controller_node.yaml', contract.CONTROLLER_NODE,
        controller_node_parameters(cfg, lockstep,
                                   ['cmd/pitch_torque:2', 'controller/internals']))
    # The bag embeds every parameter file a node got, so replay and report need nothing
    # else: the law's file (controller_params) and the node-level one (rate, reference).
    rec_file = write_params_file(
        pdir / 'recorder.yaml', contract.RECORDER_NODE,
        {'extra_files': [f'controller_node_params={ctl_node_file}',
                         f'simulator_params={sim_file}']})
    env = dict(os.environ)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    rec_args = ['--params-file', str(resolve_config('recorder.yaml')),
                '--params-file', str(rec_file),
                '-p', f'{contract.RECORDER_NODE}:output:={bag_dir}',
                '-p', f'{contract.RECORDER_NODE}:controller_params_file:={ctl_file}',
                '-p', f'{contract.RECORDER_NODE}:scenario_file:={scenario_file}']
    t0 = time.monotonic()
    procs: dict[str, NodeProcess] = {}
    print(f'bringup: {args.law}, {cfg.duration:g} s simulated, '
          f'{"lockstep" if lockstep else "real time"}; output {out}', flush=True)
    procs['recorder'] = start_node('recorder', 'auv_dive_bag.recorder', rec_args, env,
                                   logs / 'recorder.log')
    procs['controller'] = start_node(
        'controller', 'auv_dive_control.node',
        ['--params-file', str(ctl_file), '--params-file', str(ctl_node_file)], env,
        logs / 'controller.log')
    procs['simulator'] = start_node('simulator', 'auv_dive_sim.node',
                                    ['--params-file', str(sim_file)], env,
                                    logs / 'simulator.log')
    limit = 120.0 + (cfg.duration * 1.5 if args.realtime else cfg.duration)
    codes: dict[str, int | None] = {}
    interrupted = False
    try:
        codes['simulator'] = procs['simulator'].wait(limit)
    except KeyboardInterrupt:
        interrupted = True
        print('bringup: interrupted; stopping the nodes', file=sys.stderr)
    t_run = time.monotonic() - t0
    time.sleep(0.5)     # let the recorder drain the last messages
    for name in ('simulator', 'controller', 'recorder'):
        codes[name] = procs[name].stop(timeout=15.0)
    for name, code in codes.items():
        state = 'ok' if code == 0 else f'FAILED (exit {code}; see {logs / (name + ".log")})'
        print(f'  {name}: {state}')
    if any(code != 0 for code in codes.values()):
        for name, code in codes.items():
            if code != 0:
                tail = procs[name].output().strip().splitlines()[-15:]
                print(f'--- {name} log (tail) ---', *tail, sep='\n', file=sys.stderr)
    rtf = cfg.duration / t_run if t_run > 0 else float('nan')
    text = [f'wall time {t_run:.1f} s for {cfg.duration:g} s simulated '
            f'(real-time factor {rtf:.1f}x)' if not interrupted else
            f'INTERRUPTED after {t_run:.1f} s wall (scenario of {cfg.duration:g} s '
            'not finished)']
    try:
        from auv_dive_bag.report import report
        table, plots = report([bag_dir], out / 'plots')
        text += ['', table, ''] + [f'plot: {p}' for p in plots]
    except Exception as exc:   # noqa: BLE001 - report what failed, keep the bag
        text.append(f'summary from the bag failed: {type(exc).__name__}: {exc}')
        codes['report'] = 1
    summary = '\n'.join(text)
    print(summary)
    (out / 'summary.txt').write_text(summary + '\n')
    return 0 if all(code == 0 for code in codes.values()) and not interrupted else 1


if __name__ == '__main__':
    sys.exit(main())

"""
Scenario suite: every case of ``config/scenarios/`` for every law, one table, figures.

``auv-dive-suite --out DIR [--laws robust pid ...] [--only paper ...] [--workers 2]``
(or ``python -m auv_dive_sim.suite``, ``make suite``). Each case runs through the one
closed loop (:func:`auv_dive_sim.scenario.run_scenario` around the controller runtime,
reference stage included). Metrics per (case, law):

* ``rms``, ``max``: RMS / max of ``|z - z_target|`` over the case's ``metric_windows``
  (after the transient), ``z_target`` the case's reference (sinusoid, raw steps, or steps
  through the prefilter) before the runtime's governor, clipped to the envelope;
* ``overshoot``: largest excursion beyond a new set-point after a step (m), step cases;
* ``z_min``: shallowest depth of the run (the default envelope minimum is 0.5 m);
* ``clip``: % of the windows' control steps the law reports saturated / limited;
* ``ratio``: RMS(W^T phi - b^-1 f_q) / RMS(b^-1 f_q) from the simulator's truth log,
  t >= 300 s (half the run when shorter), for laws with a network;
* ``infeasible``: % of the windows the law reports the reference infeasible;
* ``diverged``: non-finite state, an early stop, or an error above ``divergence_bound``
  in a window.

A case file holds ``name``, ``description``, ``scenario`` (keys of
:class:`~auv_dive_sim.scenario.ScenarioConfig`), ``reference`` (``kind: sinusoid`` with
the scenario's sinusoid, or ``kind: steps`` with ``steps: [[t, z], ...]`` and
``prefilter_omega``), ``metric_windows`` and optional per-law ``controller`` overrides.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Optional, Sequence

import numpy as np

from auv_dive_control.errors import ParameterError
from auv_dive_control.laws import make_controller, update_params
from auv_dive_control.params import ControllerParams, load_params_file, validate
from auv_dive_control.reference import Reference, StageConfig, StepScheduleReference
from auv_dive_control.runlog import RunLog
from auv_dive_control.runtime import ControllerRuntime, RuntimeConfig
from auv_dive_core.paths import config_dirs, config_path
from auv_dive_core.yaml_file import read_yaml
from auv_dive_sim.scenario import ScenarioConfig, run_scenario, scenario_from_mapping

__all__ = ['LAWS', 'Case', 'case_metrics', 'format_table', 'load_case', 'load_cases',
           'law_params', 'learning_transfer', 'main', 'approximation_ratio', 'run_case',
           'run_suite', 'trace']

#: the laws the suite compares (robust first)
LAWS = ('robust', 'paper', 'backstepping', 'pid')
_COLUMNS = ('RMS (m)', 'max (m)', 'overshoot (m)', 'z_min (m)', 'clip %', 'ratio',
            'infeasible %', 'diverged')


@dataclass(frozen=True)
class Case:
    """One named scenario of the suite (see the module docstring for the file keys)."""

    name: str
    description: str
    scenario: ScenarioConfig
    steps: tuple[tuple[float, float], ...] = ()
    prefilter_omega: float = 0.0
    metric_windows: tuple[tuple[float, float], ...] = ()
    controller: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)

    def reference(self) -> Callable[[float], Reference]:
        """Return a fresh ``t -> Reference`` (the sinusoid or the step schedule)."""
        if self.steps:
            return StepScheduleReference(self.steps, self.prefilter_omega)
        return self.scenario.reference()

    def setpoint(self, t: np.ndarray) -> np.ndarray:
        """
        Return the case's reference ``z_d`` at the times ``t`` (s), m.

        The sinusoid, the raw steps, or the steps through the prefilter (before the
        runtime's reference stage).
        """
        ref = self.reference()
        return np.array([ref(float(ti)).z_d for ti in t])

    def windows(self) -> tuple[tuple[float, float], ...]:
        """Return the metric windows, s (default: from the transient to the end)."""
        sc = self.scenario
        return self.metric_windows or ((sc.transient, sc.duration),)


def _pairs(value: Any, key: str, path: Path) -> tuple[tuple[float, float], ...]:
    try:
        return tuple((float(a), float(b)) for a, b in value or ())
    except (TypeError, ValueError) as exc:
        msg = f'{key} in {path} must be a list of [a, b] pairs, got {value!r}'
        raise ParameterError(msg) from exc


def load_case(path: str | Path) -> Case:
    """Read one case file; unknown keys are errors naming the key."""
    path = Path(path)
    data = read_yaml(path, 'case', ParameterError) or {}
    known = {'name', 'description', 'scenario', 'reference', 'metric_windows', 'controller'}
    extra = sorted(set(data) - known) if isinstance(data, dict) else ['<not a mapping>']
    if extra:
        msg = f'unknown key(s) {extra} in case {path} (known: {sorted(known)})'
        raise ParameterError(msg)
    scen = dict(data.get('scenario') or {})
    ref = dict(data.get('reference') or {'kind': 'sinusoid'})
    kind = ref.pop('kind', 'sinusoid')
    steps: tuple[tuple[float, float], ...] = ()
    omega = 0.0
    if kind == 'sinusoid':
        scen['reference'] = {k: ref.pop(k) for k in ('mean', 'amplitude', 'omega') if k in ref}
    elif kind == 'steps':
        steps = _pairs(ref.pop('steps', None), 'reference.steps', path)
        omega = float(ref.pop('prefilter_omega', 0.0))
        if not steps:
            msg = f'reference.steps in {path} needs at least one [t, z] pair'
            raise ParameterError(msg)
    else:
        msg = f"reference.kind in {path} must be 'sinusoid' or 'steps', got {kind!r}"
        raise ParameterError(msg)
    if ref:
        msg = f'unknown reference key(s) {sorted(ref)} in case {path}'
        raise ParameterError(msg)
    scenario = scenario_from_mapping(scen, f'the scenario of case {path}')
    return Case(str(data.get('name', path.stem)), str(data.get('description', '')),
                scenario, steps, omega, _pairs(data.get('metric_windows'),
                                               'metric_windows', path),
                dict(data.get('controller') or {}))


def cases_dir() -> Path:
    """Return the ``scenarios/`` folder of the first config directory that has one."""
    for d in config_dirs():
        if (d / 'scenarios').is_dir():
            return d / 'scenarios'
    msg = f'no scenarios/ folder in any of {config_dirs()}'
    raise ParameterError(msg)


def load_cases(names: Sequence[str] | None = None, folder: Path | None = None) -> list[Case]:
    """Read ``config/scenarios/*.yaml`` (sorted; ``names`` selects by case name)."""
    files = sorted((folder or cases_dir()).glob('*.yaml'))
    cases = [load_case(f) for f in files]
    if names is not None:
        unknown = sorted(set(names) - {c.name for c in cases})
        if unknown:
            msg = f'unknown case(s) {unknown}; known: {[c.name for c in cases]}'
            raise ParameterError(msg)
        cases = [c for c in cases if c.name in names]
    return cases


def law_params(law: str, case: Case | None = None,
               extra: Mapping[str, Any] | None = None) -> ControllerParams:
    """Return the shipped parameters of ``law`` with the case's and ``extra`` overrides."""
    try:
        p = dict(load_params_file(config_path(f'controller_{law}.yaml')))
    except Exception:                       # no shipped file: the law's defaults
        p = {'law': law}
    if case is not None:
        p.update(case.controller.get(law, {}))
    p.update(extra or {})
    return validate(p)


def make_runtime(law: str, case: Case, extra: Mapping[str, Any] | None = None,
                 stage: StageConfig | None = None) -> ControllerRuntime:
    """Return the headless controller runtime for one (case, law) run."""
    config = RuntimeConfig(stage=stage) if stage is not None else None
    return ControllerRuntime.headless(make_controller(law_params(law, case, extra)),
                                      case.scenario.control_rate_hz,
                                      reference=case.reference(), config=config)


def approximation_ratio(log: RunLog, t_from: float, t_to: float = math.inf) -> float:
    """RMS(W^T phi - b^-1 f_q) / RMS(b^-1 f_q) over ``t_from <= t < t_to`` (truth log)."""
    w_phi = log.internal('W_phi')
    if w_phi is None:
        return math.nan
    t = log['t']
    m = (t >= t_from) & (t < t_to)
    truth = log['b_inv_f_q'][m]
    if not np.any(m) or not np.all(np.isfinite(w_phi[m])) or not np.all(np.isfinite(truth)):
        return math.nan
    return float(np.sqrt(np.mean((w_phi[m] - truth) ** 2) / np.mean(truth * truth)))


def case_metrics(log: RunLog, case: Case, stage: StageConfig | None = None) -> dict[str, float]:
    """Return the metrics of one run (see the module docstring)."""
    st = stage or StageConfig()
    lo, hi = (st.z_min + st.margin, st.z_max - st.margin) if st.envelope else (-math.inf,
                                                                               math.inf)
    t, z = log['t'], log['z']
    target = np.clip(case.setpoint(t), lo, hi)
    err = z - target
    sel = np.zeros(len(t), dtype=bool)
    for a, b in case.windows():
        sel |= (t >= a) & (t < b)
    sc = case.scenario
    stopped = log.meta.get('stopped_at') is not None
    finite = bool(np.all(np.isfinite(z))) and bool(np.all(np.isfinite(log['tau_cmd'])))
    e = err[sel] if np.any(sel) and not stopped else np.array([math.inf])
    out: dict[str, float] = {'rms': float(np.sqrt(np.mean(e * e))),
                             'max': float(np.max(np.abs(e)))}
    out['diverged'] = float(stopped or not finite or out['max'] > sc.divergence_bound)
    sat = log['saturated'][sel]
    out['clip'] = (float(100.0 * np.mean(sat > 0.5)) if len(sat) and not np.all(np.isnan(sat))
                   else math.nan)
    out['z_min'] = float(np.min(z)) if len(z) else math.nan
    over = math.nan
    if case.steps:
        over = 0.0
        pts = case.steps
        for i in range(1, len(pts)):
            t0 = pts[i][0]
            zi, zp = min(max(pts[i][1], lo), hi), min(max(pts[i - 1][1], lo), hi)
            t1 = pts[i + 1][0] if i + 1 < len(pts) else math.inf
            m = (t >= t0) & (t < t1)
            if np.any(m) and zi != zp:
                s = 1.0 if zi > zp else -1.0
                over = max(over, float(np.max(s * (z[m] - zi))))
    out['overshoot'] = over
    out['ratio'] = approximation_ratio(log, 300.0 if sc.duration >= 600.0
                                       else 0.5 * sc.duration)
    inf = log.internal('infeasible')
    out['infeasible'] = (float(100.0 * np.mean(inf[sel] > 0.5)) if inf is not None
                         and np.any(sel) and not stopped else math.nan)
    return out


def run_case(law: str, case: Case, extra: Mapping[str, Any] | None = None
             ) -> tuple[RunLog, dict[str, float], float]:
    """Run one case with one law; return ``(log, metrics, wall seconds)``."""
    rt = make_runtime(law, case, extra)
    t0 = time.perf_counter()
    log = run_scenario(rt, case.scenario)
    wall = time.perf_counter() - t0
    return log, case_metrics(log, case), wall


class _Then:
    """``first`` before ``t_switch``, then ``second`` (a ``t -> Reference``)."""

    def __init__(self, first: Callable[[float], Reference], t_switch: float,
                 second: Callable[[float], Reference]) -> None:
        self.first, self.t_switch, self.second = first, float(t_switch), second

    def __call__(self, t: float) -> Reference:
        return self.first(t) if t < self.t_switch else self.second(t)


#: the sinusoid (4.2) is at its crest (z_d' = 0) at 0.2 t = pi/2 + 36 pi (573.3 s)
TRANSFER_SWITCH = (math.pi / 2.0 + 36.0 * math.pi) / 0.2
#: prefiltered depth steps after the switch (s after the switch, m)
TRANSFER_STEPS = ((0.0, 13.0), (10.0, 16.0), (110.0, 6.0), (210.0, 12.0), (310.0, 8.0))


def learning_transfer(law: str = 'robust', train: float = TRANSFER_SWITCH,
                      after: float = 400.0, omega: float = 0.15,
                      extra: Mapping[str, Any] | None = None
                      ) -> tuple[RunLog, float, float]:
    """
    Learn on the paper scenario, freeze the weights, then fly prefiltered depth steps.

    The law runs the sinusoid (4.2) for ``train`` s (default: at a crest, 573.3 s); there
    ``learning.frozen`` is set (W_hat and rho_hat held) and the reference becomes the
    :data:`TRANSFER_STEPS` schedule through the prefilter (``omega`` rad/s) for ``after``
    s. Returns the log, the approximation ratio of the last 100 s of training and the
    ratio over the steps (from 20 s after the switch), both from the truth log.
    """
    case = load_case(cases_dir() / 'paper.yaml')
    sc = case.scenario.replace(duration=train + after)
    steps = StepScheduleReference(tuple((train + t, z) for t, z in TRANSFER_STEPS), omega)
    ref = _Then(sc.reference(), train, steps)
    rt = ControllerRuntime.headless(make_controller(law_params(law, case, extra)),
                                    sc.control_rate_hz, reference=ref)
    done = [False]

    def freeze(p: Any) -> None:
        if not done[0] and p.measurement.t >= train - 1e-9:
            update_params(rt.law, {'learning.frozen': True})
            done[0] = True

    log = run_scenario(rt, sc, observer=freeze)
    return (log, approximation_ratio(log, train - 100.0, train),
            approximation_ratio(log, train + 20.0))


def _fmt(v: float, nd: int = 3) -> str:
    if isinstance(v, float) and math.isnan(v):
        return '-'
    if isinstance(v, float) and math.isinf(v):
        return 'inf'
    return f'{v:.{nd}f}'


def format_table(results: Mapping[tuple[str, str], Mapping[str, float]],
                 cases: Sequence[str], laws: Sequence[str]) -> str:
    """Return the Markdown table: one row per (case, law); a diverged run shows only that."""
    lines = ['| case | law | ' + ' | '.join(_COLUMNS) + ' |',
             '|' + '---|' * (len(_COLUMNS) + 2)]
    for c in cases:
        for law in laws:
            m = results.get((c, law))
            if m is None:
                continue
            if m['diverged']:
                dashes = ' | '.join(['-'] * (len(_COLUMNS) - 1))
                lines.append(f'| {c} | {law} | {dashes} | yes |')
                continue
            lines.append(
                f"| {c} | {law} | {_fmt(m['rms'], 4)} | {_fmt(m['max'])} | "
                f"{_fmt(m['overshoot'], 2)} | {_fmt(m['z_min'], 2)} | {_fmt(m['clip'], 1)} | "
                f"{_fmt(m['ratio'])} | {_fmt(m['infeasible'], 0)} | no |")
    return '\n'.join(lines)


def format_summary(results: Mapping[tuple[str, str], Mapping[str, float]],
                   cases: Sequence[str], laws: Sequence[str]) -> str:
    """Return the short Markdown table: per case, each law's RMS / max depth error (m)."""
    lines = ['| case | ' + ' | '.join(f'{law} RMS / max (m)' for law in laws) + ' |',
             '|' + '---|' * (len(laws) + 1)]
    for c in cases:
        cells = []
        for law in laws:
            m = results.get((c, law))
            if m is None:
                cells.append('')
            elif m['diverged']:
                cells.append('diverged')
            else:
                cells.append(f"{_fmt(m['rms'], 4)} / {_fmt(m['max'])}")
        lines.append(f'| {c} | ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines)


Trace = dict[str, Any]


def trace(log: RunLog) -> Trace:
    """Return what the figures need of a run (small enough to pass between processes)."""
    w_phi = log.internal('W_phi')
    return {'t': log['t'], 'z': log['z'], 'b_inv_f_q': log['b_inv_f_q'],
            'W_phi': w_phi, 'control_period': float(log.meta.get('control_period', 0.02))}


JobResult = tuple[str, str, dict[str, float], float, Optional[Trace]]


def _job(args: tuple[str, Case, bool]) -> JobResult:
    law, case, keep = args
    log, m, wall = run_case(law, case)
    return case.name, law, m, wall, trace(log) if keep else None


def run_suite(cases: Sequence[Case], laws: Sequence[str], workers: int = 2,
              keep: Callable[[str, str], bool] | None = None,
              progress: Callable[[str], None] | None = None
              ) -> tuple[dict[tuple[str, str], dict[str, float]], dict[tuple[str, str], Trace]]:
    """
    Run every (case, law) on ``workers`` processes.

    Returns the metrics and the traces (:func:`trace`) of the runs ``keep(case, law)``
    asks for.
    """
    jobs = [(law, c, bool(keep and keep(c.name, law))) for c in cases for law in laws]
    results: dict[tuple[str, str], dict[str, float]] = {}
    traces: dict[tuple[str, str], Trace] = {}

    def take(r: JobResult) -> None:
        name, law, m, wall, tr = r
        results[(name, law)] = m
        if tr is not None:
            traces[(name, law)] = tr
        if progress is not None:
            progress(f'{name:<20} {law:<13} rms {_fmt(m["rms"], 4)} max {_fmt(m["max"])} '
                     f'diverged {bool(m["diverged"])} ({wall:.1f} s wall)')

    if workers > 1:
        with ProcessPoolExecutor(workers) as pool:
            for r in pool.map(_job, jobs):
                take(r)
    else:
        for j in jobs:
            take(_job(j))
    return results, traces


def plot_case(logs: Mapping[str, Trace], case: Case, out: Path) -> Path:
    """Write the depth and depth-error figure of one case; return its path."""
    # matplotlib is an optional heavy dependency: imported only when plotting
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt  # optional heavy dependency (plots only)
    fig, ax = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    first = next(iter(logs.values()))
    ref = case.setpoint(first['t'])
    ax[0].plot(first['t'], ref, 'k--', lw=1, label='reference')
    for law, log in logs.items():
        ax[0].plot(log['t'], log['z'], lw=1, label=law)
        n = len(log['t'])
        ax[1].plot(log['t'], log['z'] - ref[:n], lw=1, label=law)
    ax[0].invert_yaxis()
    ax[0].set_ylabel('depth (m)')
    ax[1].set_ylabel('z - reference (m)')
    ax[1].set_xlabel('t (s)')
    ax[1].set_ylim(-1.0, 1.0)
    ax[0].legend(fontsize=7)
    ax[0].set_title(f'{case.name}: {case.description}')
    fig.tight_layout()
    path = out / f'{case.name}.png'
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_learning(log: Trace, out: Path, title: str = 'robust, paper scenario') -> Path:
    """Fig. 3 of the paper: the network's W^T phi against the simulator's b^-1 f_q."""
    # matplotlib is an optional heavy dependency: imported only when plotting
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt  # optional heavy dependency (plots only)
    t, b, w = log['t'], log['b_inv_f_q'], log['W_phi']
    if w is None:
        msg = 'the log has no W_phi internal (a law without a network)'
        raise ParameterError(msg)
    fig, ax = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    ax[0].plot(t, b, 'k', lw=1, label='b^-1 f_q (simulator truth)')
    ax[0].plot(t, w, 'r', lw=0.8, label='W_hat^T phi')
    ax[0].set_ylabel('N m')
    ax[0].legend(fontsize=8)
    ax[0].set_title(f'NN approximation, Fig. 3 ({title})')
    win = max(1, int(round(30.0 / float(log['control_period']))))
    ker = np.ones(win) / win
    num = np.sqrt(np.convolve((w - b) ** 2, ker, mode='same'))
    den = np.sqrt(np.convolve(b * b, ker, mode='same'))
    ax[1].plot(t, num / np.maximum(den, 1e-9), lw=1)
    ax[1].axhline(0.3, color='k', ls=':', lw=1)
    ax[1].set_ylabel('ratio (30 s RMS)')
    ax[1].set_xlabel('t (s)')
    ax[1].set_ylim(0.0, 1.2)
    fig.tight_layout()
    path = out / 'fig3_learning.png'
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    """Run the suite; print the table; write ``suite.md`` and the figures to ``--out``."""
    ap = argparse.ArgumentParser(description='auv_dive scenario suite: every case x law')
    ap.add_argument('--out', type=Path, default=Path('out/suite'))
    ap.add_argument('--laws', nargs='*', default=list(LAWS))
    ap.add_argument('--only', nargs='*', default=None, help='case names')
    ap.add_argument('--workers', type=int, default=2)
    ap.add_argument('--no-plots', action='store_true')
    args = ap.parse_args(argv)
    cases = load_cases(args.only)
    args.out.mkdir(parents=True, exist_ok=True)
    plots = not args.no_plots
    results, logs = run_suite(cases, args.laws, args.workers,
                              keep=(lambda c, law: plots), progress=(
                                  lambda s: print(s, file=sys.stderr, flush=True)))
    if plots:
        for case in cases:
            mine = {law: logs[(case.name, law)] for law in args.laws
                    if (case.name, law) in logs}
            if mine:
                plot_case(mine, case, args.out)
        if ('paper', 'robust') in logs:
            plot_learning(logs[('paper', 'robust')], args.out)
    names = [c.name for c in cases]
    table = format_table(results, names, args.laws)
    summary = format_summary(results, names, args.laws)
    print(table)
    print()
    print(summary)
    (args.out / 'suite.md').write_text(table + '\n\n' + summary + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())

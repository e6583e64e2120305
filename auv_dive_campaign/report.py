"""
Campaign report: per-controller distributions, a table, a plot and the winners.

Statistics are over the *paired* draws: the draws on which every controller finished
(status ``ok`` or ``diverged``; draws with an ``error`` or ``crashed`` run are left out
and counted). For the tracking metrics (RMS and max depth error) a diverged run counts as
+inf, so a controller that diverges in more than 1 % of the draws has p99 = inf; effort
and saturation time are over the runs that did not diverge. Percentiles are
nearest-rank: ``p`` is the smallest value with at least ``p`` % of the runs at or below.
"""
from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from . import storage

#: (column, label, diverged runs count as +inf)
METRICS: tuple[tuple[str, str, bool], ...] = (
    ('rms_depth_error_m', 'RMS depth error (m)', True),
    ('max_depth_error_m', 'max |depth error| (m)', True),
    ('effort_rms_Nm', 'RMS pitch torque (N m)', False),
    ('saturation_time_s', 'time at the fin limit (s)', False),
)
PERCENTILES = (50, 90, 99)
WINNER_METRICS = ('rms_depth_error_m', 'max_depth_error_m')


def percentile(values: np.ndarray, p: float) -> float:
    """Return the nearest-rank percentile ``p`` (%) of ``values`` (inf allowed; NaN if empty)."""
    v = np.sort(np.asarray(values, dtype=float))
    if v.size == 0:
        return math.nan
    k = max(1, math.ceil(p / 100.0 * v.size))
    return float(v[k - 1])


@dataclass
class Report:
    """Per-controller statistics of a campaign."""

    controllers: list[str]
    n_draws_total: int
    n_paired: int
    counts: dict[str, dict[str, int]]
    divergence_rate: dict[str, float]
    stats: dict[str, dict[str, dict[str, float]]]
    winners: dict[str, dict[int, list[str]]]
    paired_wins: dict[str, float]
    samples: dict[str, dict[str, np.ndarray]]

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly form (no samples)."""
        def num(x: float) -> Any:
            return x if math.isfinite(x) else str(x)
        return {
            'controllers': self.controllers, 'n_draws_total': self.n_draws_total,
            'n_paired': self.n_paired, 'counts': self.counts,
            'divergence_rate': self.divergence_rate,
            'stats': {c: {m: {k: num(v) for k, v in s.items()} for m, s in ms.items()}
                      for c, ms in self.stats.items()},
            'winners': {m: {f'p{p}': w for p, w in ws.items()}
                        for m, ws in self.winners.items()},
            'paired_wins_rms': self.paired_wins,
        }


def _column(table: Any, name: str) -> np.ndarray:
    if name not in table.column_names:
        return np.full(table.num_rows, np.nan)
    return np.array([np.nan if v is None else v for v in table.column(name).to_pylist()],
                    dtype=float)


def build_report(table: Any, controllers: list[str] | None = None) -> Report:
    """Compute the report from a results table (see `storage.read_results`)."""
    ctrl = table.column('controller').to_pylist()
    status = table.column('status').to_pylist()
    draw = table.column('draw_index').to_pylist()
    if controllers is None:
        controllers = list(dict.fromkeys(ctrl))
    counts = {c: {s: 0 for s in storage.STATUSES} for c in controllers}
    for c, s in zip(ctrl, status):
        if c in counts:
            counts[c][s] = counts[c].get(s, 0) + 1
    finished: dict[int, set[str]] = {}
    for c, s, d in zip(ctrl, status, draw):
        if s in ('ok', 'diverged'):
            finished.setdefault(d, set()).add(c)
    paired = sorted(d for d, cs in finished.items() if cs >= set(controllers))
    paired_set = set(paired)
    cols = {m: _column(table, m) for m, _, _ in METRICS}
    samples: dict[str, dict[str, np.ndarray]] = {c: {} for c in controllers}
    div_rate: dict[str, float] = {}
    # per controller, per paired draw (in draw order) -> row index
    rows: dict[str, dict[Any, int]] = {c: {} for c in controllers}
    for i, (c, d) in enumerate(zip(ctrl, draw)):
        if c in rows and d in paired_set:
            rows[c][d] = i
    for c in controllers:
        idx = np.array([rows[c][d] for d in paired], dtype=int)
        diverged = np.array([status[i] == 'diverged' for i in idx], dtype=bool)
        div_rate[c] = float(diverged.mean()) if idx.size else math.nan
        for m, _, inf_on_div in METRICS:
            v = cols[m][idx] if idx.size else np.zeros(0)
            if inf_on_div:
                v = np.where(diverged | ~np.isfinite(v), np.inf, v)
            else:
                v = v[~diverged & np.isfinite(v)]
            samples[c][m] = v
    stats = {c: {m: _stats(samples[c][m]) for m, _, _ in METRICS} for c in controllers}
    winners: dict[str, dict[int, list[str]]] = {}
    for m in WINNER_METRICS:
        winners[m] = {}
        for p in PERCENTILES:
            vals = {c: stats[c][m][f'p{p}'] for c in controllers}
            finite = [v for v in vals.values() if math.isfinite(v)]
            best = min(finite) if finite else math.nan
            winners[m][p] = [c for c, v in vals.items() if finite and v == best]
    paired_wins = {c: 0.0 for c in controllers}
    if paired:
        rms = np.stack([samples[c]['rms_depth_error_m'] for c in controllers])
        best = rms.min(axis=0)
        for k, c in enumerate(controllers):
            paired_wins[c] = float(np.mean(rms[k] == best))
    return Report(controllers, len(set(draw)), len(paired), counts, div_rate, stats, winners,
                  paired_wins, samples)


def _stats(v: np.ndarray) -> dict[str, float]:
    out = {f'p{p}': percentile(v, p) for p in PERCENTILES}
    out['mean'] = float(np.mean(v)) if v.size else math.nan
    out['max'] = float(np.max(v)) if v.size else math.nan
    out['n'] = float(v.size)
    return out


def _fmt(x: float) -> str:
    if math.isnan(x):
        return '-'
    if math.isinf(x):
        return 'inf'
    return f'{x:.3g}' if abs(x) < 1000 else f'{x:.0f}'


def table_markdown(rep: Report) -> str:
    """Return the per-controller table as Markdown."""
    head = ['controller', 'runs', 'diverged', 'error', 'RMS p50', 'RMS p90', 'RMS p99',
            'max p50', 'max p90', 'max p99', 'effort p50', 'effort p90', 'sat p50',
            'sat p90']
    lines = ['| ' + ' | '.join(head) + ' |', '|' + '---|' * len(head)]
    for c in rep.controllers:
        s, n = rep.stats[c], rep.counts[c]
        cells = [c, str(sum(n.values())), f'{100.0 * rep.divergence_rate[c]:.1f} %'
                 if math.isfinite(rep.divergence_rate[c]) else '-',
                 str(n.get('error', 0) + n.get('crashed', 0))]
        for m in ('rms_depth_error_m', 'max_depth_error_m'):
            cells += [_fmt(s[m][f'p{p}']) for p in PERCENTILES]
        for m in ('effort_rms_Nm', 'saturation_time_s'):
            cells += [_fmt(s[m]['p50']), _fmt(s[m]['p90'])]
        lines.append('| ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines)


def winner_lines(rep: Report) -> list[str]:
    """Return sentences saying which controller wins at which percentile."""
    out = []
    for m in WINNER_METRICS:
        label = dict((k, lab) for k, lab, _ in METRICS)[m]
        for p, w in rep.winners[m].items():
            if not w:
                out.append(f'{label} p{p}: no controller finite (all diverged there)')
            else:
                val = rep.stats[w[0]][m][f'p{p}']
                tie = ' (tie)' if len(w) > 1 else ''
                out.append(f'{label} p{p}: {", ".join(w)} wins{tie} with {_fmt(val)}')
    wins = ', '.join(f'{c} {100.0 * f:.0f} %' for c, f in rep.paired_wins.items())
    out.append(f'lowest RMS depth error on the same draw (paired): {wins}')
    return out


def report_text(rep: Report) -> str:
    """Return the whole report as Markdown text."""
    lines = [f'paired draws: {rep.n_paired} of {rep.n_draws_total} '
             f'(units: m, N m, s; diverged runs count as inf in RMS/max)', '',
             table_markdown(rep), '']
    lines += [f'- {s}' for s in winner_lines(rep)]
    return '\n'.join(lines) + '\n'


def plot(rep: Report, path: str | Path) -> Path:
    """Box plots with violins of each metric per controller (finite runs) as PNG."""
    import matplotlib  # optional and heavy: only when a plot is asked for
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt  # optional and heavy (see above)
    fig, axes = plt.subplots(2, 2, figsize=(11, 8))
    labels = [f'{c}\n{100.0 * rep.divergence_rate[c]:.1f} % div.'
              if math.isfinite(rep.divergence_rate[c]) else c for c in rep.controllers]
    for ax, (m, label, _) in zip(axes.ravel(), METRICS):
        data = [rep.samples[c][m][np.isfinite(rep.samples[c][m])] for c in rep.controllers]
        pos = [i + 1 for i, d in enumerate(data) if d.size > 1 and np.ptp(d) > 0]
        if pos:
            ax.violinplot([data[i - 1] for i in pos], positions=pos, showextrema=False)
        ax.boxplot([d if d.size else [np.nan] for d in data], showfliers=True)
        ax.set_xticks(range(1, len(labels) + 1))
        ax.set_xticklabels(labels, fontsize=8)
        ax.set_title(label)
        ax.grid(True, axis='y', alpha=0.3)
        flat: np.ndarray = np.concatenate([d for d in data if d.size]) \
            if any(d.size for d in data) else np.zeros(0)
        if len(flat) and np.min(flat) > 0 and np.max(flat) / np.min(flat) > 100:
            ax.set_yscale('log')
    fig.suptitle(f'{rep.n_paired} paired draws (diverged runs not drawn)')
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_report(out_dir: str | Path, *, with_plot: bool = True) -> tuple[Report, str]:
    """Build the report of an output directory; write ``report/`` files; return it and text."""
    out = Path(out_dir)
    manifest = storage.read_manifest(out)
    table = storage.read_results(out)
    rep = build_report(table, manifest.get('controllers'))
    text = report_text(rep)
    rdir = out / 'report'
    rdir.mkdir(exist_ok=True)
    (rdir / 'summary.md').write_text(f'# Campaign {manifest.get("campaign")}\n\n{text}')
    (rdir / 'summary.json').write_text(json.dumps(rep.to_dict(), indent=2))
    with open(rdir / 'summary.csv', 'w', newline='') as fh:
        w = csv.writer(fh)
        w.writerow(['controller', 'metric', 'statistic', 'value'])
        for c in rep.controllers:
            w.writerow([c, 'divergence_rate', 'fraction', rep.divergence_rate[c]])
            for m, s in rep.stats[c].items():
                for k, v in s.items():
                    w.writerow([c, m, k, v])
    if with_plot and rep.n_paired:
        plot(rep, rdir / 'distributions.png')
    return rep, text

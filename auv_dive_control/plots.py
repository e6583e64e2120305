"""
Figures of the paper from run logs (matplotlib, Agg backend, PNG files).

Fig. 1 depth and trajectory, Fig. 2 tracking errors (depth, pitch, pitch rate), Fig. 3
``W_hat^T phi`` against the plant's true ``b^-1 f_q``, Fig. 4 weight estimates. Every
function takes only :class:`~auv_dive_control.runlog.RunLog` objects.
"""
from __future__ import annotations

from pathlib import Path
from typing import Mapping

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from auv_dive_control.runlog import RunLog  # noqa: E402

__all__ = ['plot_depth', 'plot_errors', 'plot_nn', 'plot_weights', 'plot_all']

_DEG = 180.0 / np.pi


def _save(fig: plt.Figure, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_depth(logs: Mapping[str, RunLog], path: str | Path) -> Path:
    """Fig. 1: depth z and z_d over time, and the horizontal trajectory (NED)."""
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.5))
    first = next(iter(logs.values()))
    ax1.plot(first['t'], first['z_d'], 'k--', lw=1.2, label='z_d')
    for label, log in logs.items():
        ax1.plot(log['t'], log['z'], lw=0.9, label=label)
        ax2.plot(log['y'], log['x'], lw=0.9, label=label)
    ax1.invert_yaxis()
    ax1.set(xlabel='t (s)', ylabel='depth z (m, down)', title='Depth tracking')
    ax2.set(xlabel='east y (m)', ylabel='north x (m)', title='Trajectory (NED)')
    ax2.axis('equal')
    ax1.legend(fontsize=8)
    ax2.legend(fontsize=8)
    return _save(fig, Path(path))


def plot_errors(logs: Mapping[str, RunLog], path: str | Path) -> Path:
    """Fig. 2: e_z (m), e_theta (deg), e_q (deg/s) over time."""
    fig, axes = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
    for label, log in logs.items():
        axes[0].plot(log['t'], log['e_z'], lw=0.8, label=label)
        axes[1].plot(log['t'], log['e_theta'] * _DEG, lw=0.8, label=label)
        axes[2].plot(log['t'], log['e_q'] * _DEG, lw=0.8, label=label)
    for ax, name in zip(axes, ('e_z (m)', 'e_theta (deg)', 'e_q (deg/s)')):
        ax.set_ylabel(name)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[2].set_xlabel('t (s)')
    axes[0].set_title('Tracking errors in depth, pitch and pitch rate')
    return _save(fig, Path(path))


def plot_nn(log: RunLog, path: str | Path, label: str = '') -> Path | None:
    """Fig. 3: W_hat^T phi against the true b^-1 f_q (N m); None if the law has no NN."""
    w_phi = log.internal('W_phi')
    if w_phi is None:
        return None
    fig, ax = plt.subplots(figsize=(10, 4))
    ax.plot(log['t'], log['b_inv_f_q'], 'k', lw=0.8, label='true b^-1 f_q')
    ax.plot(log['t'], w_phi, 'r', lw=0.8, label='W_hat^T phi')
    ax.set(xlabel='t (s)', ylabel='N m', title=f'NN approximation {label}'.strip())
    ax.legend(fontsize=8)
    return _save(fig, Path(path))


def plot_weights(log: RunLog, path: str | Path, label: str = '') -> Path | None:
    """Fig. 4: tracked weights W[...], ||W_hat|| and L_hat / rho_hat over time."""
    names = [n for n in log.internal_names if n.startswith('W[')]
    if not names:
        return None
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(10, 7), sharex=True)
    for n in names:
        ax1.plot(log['t'], log.internal(n), lw=0.8, label=n)
    ax1.plot(log['t'], log.internal('W_norm'), 'k', lw=1.2, label='||W_hat||')
    ax1.set(ylabel='weight', title=f'NN weight estimates {label}'.strip())
    ax1.legend(fontsize=7, ncol=3)
    for n in ('L1', 'L2', 'L3', 'L4', 'L5'):
        ax2.plot(log['t'], log.internal(n), lw=0.8, label=n)
    ax2.set(xlabel='t (s)', ylabel='L_hat')
    rho = log.internal('rho_hat')
    if rho is not None and np.ptp(rho) > 0.0:
        ax3 = ax2.twinx()
        ax3.plot(log['t'], rho, 'k:', lw=1.0, label='rho_hat')
        ax3.set_ylabel('rho_hat (kg m^2)')
        ax3.legend(fontsize=7, loc='lower right')
    ax2.legend(fontsize=7, ncol=5)
    return _save(fig, Path(path))


def plot_all(logs: Mapping[str, RunLog], out_dir: str | Path) -> list[Path]:
    """Write fig1_depth.png, fig2_errors.png and per adaptive run fig3/fig4 PNGs."""
    out = Path(out_dir)
    paths = [plot_depth(logs, out / 'fig1_depth.png'),
             plot_errors(logs, out / 'fig2_errors.png')]
    for label, log in logs.items():
        safe = ''.join(ch if ch.isalnum() else '_' for ch in label)
        for p in (plot_nn(log, out / f'fig3_nn_{safe}.png', label),
                  plot_weights(log, out / f'fig4_weights_{safe}.png', label)):
            if p is not None:
                paths.append(p)
    return paths

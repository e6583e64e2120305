"""Figures are written as PNG files."""
from __future__ import annotations

from pathlib import Path

from auv_dive_control.laws import make_controller
from auv_dive_control.plots import plot_all
from auv_dive_sim.scenario import ScenarioConfig, run_scenario


def test_plot_all_writes_pngs(tmp_path: Path) -> None:
    cfg = ScenarioConfig(model='diving3', duration=20.0, physics_dt=0.02,
                         actuator_mode='ideal')
    logs = {'paper': run_scenario(make_controller({'law': 'paper'}), cfg),
            'pid': run_scenario(make_controller({'law': 'pid'}), cfg)}
    paths = plot_all(logs, tmp_path)
    names = sorted(p.name for p in paths)
    assert names == ['fig1_depth.png', 'fig2_errors.png', 'fig3_nn_paper.png',
                     'fig4_weights_paper.png']
    for p in paths:
        assert p.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' and p.stat().st_size > 10_000

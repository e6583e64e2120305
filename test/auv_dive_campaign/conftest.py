"""Fixtures of the campaign tests: synthetic controller files and campaign files."""
from __future__ import annotations

from pathlib import Path
from typing import Callable

import pytest
import yaml

SYNTH = 'auv_dive_campaign.synthetic:run'


@pytest.fixture
def synth_campaign(tmp_path: Path) -> Callable[..., Path]:
    """Return a factory writing a synthetic campaign (and its controller files) to tmp_path."""

    def make(draws: int = 6, seed: int = 11, controllers: dict | None = None,
             name: str = 'synth', **extra: object) -> Path:
        controllers = controllers or {'stiff': {'kp': 4.0, 'kd': 3.0},
                                      'soft': {'kp': 1.0, 'kd': 1.5}}
        files = {}
        for cname, params in controllers.items():
            path = tmp_path / f'ctrl_{cname}.yaml'
            path.write_text(yaml.safe_dump(params))
            files[cname] = path.name
        data = {'name': name, 'seed': seed, 'draws': draws, 'run_function': SYNTH,
                'controllers': files, 'scenario': {'overrides': {'duration': 10.0}},
                'uncertainty': {'coefficients': {'spread': 0.2},
                                'dfz_coefficient': {'uniform': [0.0, 0.3]},
                                'initial_depth': {'normal': [1.0, 0.2]},
                                'sensor_noise_scale': {'uniform': [0.5, 2.0]}},
                'divergence': {'max_depth_error': 5.0}}
        data.update(extra)
        path = tmp_path / f'{name}.yaml'
        path.write_text(yaml.safe_dump(data, sort_keys=False))
        return path

    return make

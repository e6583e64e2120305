"""Backends: a Dask LocalCluster gives the same results as the local process pool."""
from __future__ import annotations

from pathlib import Path

import pytest

from auv_dive_campaign import storage
from auv_dive_campaign.backends import DaskBackend, LocalBackend, make_backend
from auv_dive_campaign.errors import CampaignConfigError
from auv_dive_campaign.runner import run_campaign
from auv_dive_campaign.spec import load_campaign

VOLATILE = ('worker', 'wall_time_s', 'attempts')


def stable(table) -> dict:
    return {c: table.column(c).to_pylist() for c in table.column_names if c not in VOLATILE}


@pytest.mark.parametrize('processes', [False, True])
def test_dask_local_cluster_matches_local_pool(synth_campaign, tmp_path: Path,
                                               processes: bool) -> None:
    ctrl = {'good': {'kp': 2.0, 'kd': 2.0}, 'unstable': {'kp': -1.0, 'kd': 0.5},
            'flaky': {'kp': 3.0, 'kd': 2.0, 'raise_on_draws': [3]}}
    spec = load_campaign(synth_campaign(draws=10, controllers=ctrl))
    with LocalBackend(2) as pool:
        run_campaign(spec, tmp_path / 'pool', pool, batch_size=6, progress=False)
    with DaskBackend(workers=2, processes=processes) as dask:
        assert dask.n_workers == 2
        s = run_campaign(spec, tmp_path / 'dask', dask, batch_size=3, max_runs=13,
                         progress=False)
        assert s.executed == 15  # whole batches of 3 up to >= 13
        s = run_campaign(spec, tmp_path / 'dask', dask, batch_size=3, progress=False)
        assert s.already_done == 15 and s.executed == 15
    a, b = storage.read_results(tmp_path / 'pool'), storage.read_results(tmp_path / 'dask')
    assert a.num_rows == b.num_rows == 30
    assert stable(a) == stable(b)
    assert b.column('status').to_pylist().count('diverged') == 10
    assert b.column('status').to_pylist().count('error') == 1


def test_make_backend_checks_its_arguments() -> None:
    with pytest.raises(CampaignConfigError, match='backend must be local, dask or inline'):
        make_backend('mpi')
    with pytest.raises(CampaignConfigError, match='--scheduler needs --backend dask'):
        make_backend('local', scheduler='tcp://127.0.0.1:8786')

"""Bags of the real nodes (simulator, controller, recorder processes in a DDS graph).

Module-scoped fixtures: one short bringup run each, in its own ROS domain, shared by the
replay and report tests.
"""
from __future__ import annotations

from pathlib import Path

import pytest


def _bringup(tmp: Path, args: list[str]) -> Path:
    import os

    from auv_dive_bringup import dive as bringup
    from ros_domain import DomainLease

    with pytest.MonkeyPatch.context() as mp, DomainLease() as lease:
        mp.setenv('ROS_DOMAIN_ID', str(lease.domain))
        mp.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
        assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
        code = bringup.main(['--out', str(tmp / 'run'), *args])
    assert code == 0, (tmp / 'run' / 'summary.txt').read_text() if (
        tmp / 'run' / 'summary.txt').exists() else 'bringup failed'
    return tmp / 'run' / 'bag'


@pytest.fixture(scope='module')
def node_lockstep_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """8 s of the paper scenario, robust law, real nodes in lockstep (400 periods)."""
    return _bringup(tmp_path_factory.mktemp('node_lockstep'), ['--duration', '8'])


@pytest.fixture(scope='module')
def node_realtime_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """12 s of the paper scenario, robust law, real nodes free-running in real time."""
    return _bringup(tmp_path_factory.mktemp('node_realtime'),
                    ['--duration', '12', '--realtime'])

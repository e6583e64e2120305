"""Controller replay: exact for a lockstep bag, detects a different controller."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from auv_dive_bag.errors import MissingTopicsError, ReplayError
from auv_dive_bag.headless import record_headless
from auv_dive_bag.replay import replay_controller


@pytest.fixture(scope='module')
def lockstep_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """20 s of the paper scenario recorded in lockstep (50 Hz: 1000 control steps)."""
    from test.conftest import CONFIG
    path = tmp_path_factory.mktemp('replay') / 'lockstep'
    record_headless(path, CONFIG / 'controller_paper.yaml', CONFIG / 'scenario_paper.yaml',
                    duration=20.0)
    return path


def test_replay_is_exact_for_lockstep_bag(lockstep_bag: Path) -> None:
    res = replay_controller(lockstep_bag)
    assert res.steps == res.matched == 1000
    assert res.law == 'paper'
    assert np.max(np.abs(res.tau_recorded)) > 1.0  # a non-trivial command history
    assert res.max_abs_diff == 0.0  # same code, same inputs, same order: bit-identical
    np.testing.assert_allclose(res.t, np.arange(1000) * 0.02, atol=1e-9)


def test_replay_with_other_gains_differs(lockstep_bag: Path, tmp_path: Path) -> None:
    from test.conftest import CONFIG
    data = yaml.safe_load((CONFIG / 'controller_paper.yaml').read_text())
    data['auv_dive_controller']['ros__parameters']['k1'] = 2.5
    other = tmp_path / 'other.yaml'
    other.write_text(yaml.safe_dump(data))
    res = replay_controller(lockstep_bag, params_file=other)
    assert res.max_abs_diff > 1.0
    assert 'max |tau_replay - tau_recorded|' in res.summary()


def test_replay_needs_state_and_command_topics(small_bag: Path) -> None:
    with pytest.raises(MissingTopicsError, match='cmd/pitch_torque') as info:
        replay_controller(small_bag)
    assert info.value.missing == ['cmd/pitch_torque']


def test_replay_without_embedded_params_is_named(lockstep_bag: Path, tmp_path: Path) -> None:
    # same topics, no run config: copy only the messages into a new bag
    from auv_dive_bag.reader import open_bag
    from auv_dive_bag.writer import BagWriter
    src = open_bag(lockstep_bag)
    with BagWriter(tmp_path / 'bare') as w:
        ids = {t: w.add_topic(t, i.msgtype, i.qos) for t, i in src.topics.items()}
        for raw in src.messages(['/odom', '/cmd/pitch_torque']):
            w.write(ids[raw.topic], raw.log_time, raw.data)
    with pytest.raises(ReplayError, match='embeds no controller parameter file'):
        replay_controller(tmp_path / 'bare')

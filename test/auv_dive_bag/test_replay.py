"""Controller replay: exact for lockstep bags (headless and real nodes), detects a change."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from auv_dive_bag.errors import MissingTopicsError, ReplayError
from auv_dive_bag.headless import record_headless
from auv_dive_bag.replay import replay_controller

from .real_bags import node_lockstep_bag, node_realtime_bag  # noqa: F401  (module fixtures)


@pytest.fixture(scope='module')
def lockstep_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """20 s of the paper scenario (robust law, fins) recorded headless in lockstep."""
    from test.conftest import CONFIG
    path = tmp_path_factory.mktemp('replay') / 'lockstep'
    record_headless(path, CONFIG / 'controller_robust.yaml', CONFIG / 'scenario_paper.yaml',
                    duration=20.0)
    return path


def _other_gain_file(bag: Path, tmp_path: Path, k1: float) -> Path:
    """The bag's embedded controller file with k1 changed."""
    from auv_dive_bag.reader import open_bag
    data = yaml.safe_load(open_bag(bag).run_config['controller_params'])
    key = '/**' if '/**' in data else 'auv_dive_controller'     # bring-up files: '/**'
    data[key]['ros__parameters']['k1'] = k1
    other = tmp_path / 'other.yaml'
    other.write_text(yaml.safe_dump(data))
    return other


def test_replay_is_exact_for_lockstep_bag(lockstep_bag: Path) -> None:
    res = replay_controller(lockstep_bag)
    assert res.steps == res.matched == 1000
    assert res.law == 'robust'
    assert np.max(np.abs(res.tau_recorded)) > 1.0  # a non-trivial command history
    assert res.max_abs_diff == 0.0  # same code, same inputs, same order: bit-identical
    np.testing.assert_allclose(res.t, np.arange(1000) * 0.02, atol=1e-9)


def test_replay_with_other_gains_differs(lockstep_bag: Path, tmp_path: Path) -> None:
    res = replay_controller(lockstep_bag, params_file=_other_gain_file(lockstep_bag,
                                                                       tmp_path, 2.5))
    assert res.max_abs_diff > 0.1
    assert 'max |tau_replay - tau_recorded|' in res.summary()


@pytest.mark.ros
def test_replay_reproduces_real_controller_node(node_lockstep_bag: Path) -> None:  # noqa: F811
    # Simulator, controller and recorder were separate processes over DDS: the replay
    # uses only the bag (embedded law + node files, odom through the node's conversion).
    res = replay_controller(node_lockstep_bag)
    n = 8 * 50 + 1          # t_0 .. t_400, the last state is answered too
    assert res.steps == res.matched == n
    np.testing.assert_allclose(res.t, np.arange(n) * 0.02, rtol=0, atol=1e-12)
    assert np.max(np.abs(res.tau_recorded)) > 1.0
    assert res.max_abs_diff == 0.0, res.summary()      # the node's own runtime: bit-identical
    assert res.speed > 100.0, res.summary()


@pytest.mark.ros
def test_replay_of_free_running_node_bag_steps_where_the_node_stepped(
        node_realtime_bag: Path) -> None:  # noqa: F811
    # The free-running node stepped on the states its internals name (t, safe = 0), once
    # each; the replay ticks after exactly those and reproduces each step's torque.
    res = replay_controller(node_realtime_bag)
    assert res.matched > 0.9 * 12 * 50, res.summary()
    assert len(np.unique(res.t)) == len(res.t)           # never a state stepped twice
    assert np.max(np.abs(res.tau_recorded)) > 1.0
    assert res.max_abs_diff == 0.0, res.summary()


@pytest.mark.ros
def test_replay_of_real_bag_detects_changed_gain(node_lockstep_bag: Path,  # noqa: F811
                                                 tmp_path: Path) -> None:
    from auv_dive_bag.reader import open_bag
    data = yaml.safe_load(open_bag(node_lockstep_bag).run_config['controller_params'])
    k1 = data['/**' if '/**' in data else 'auv_dive_controller']['ros__parameters']['k1']
    res = replay_controller(node_lockstep_bag,
                            params_file=_other_gain_file(node_lockstep_bag, tmp_path,
                                                         1.1 * k1))
    assert res.max_abs_diff > 1e-3, res.summary()
    # A different reference is detected too.
    from auv_dive_control.reference import SinusoidReference
    res = replay_controller(node_lockstep_bag, reference=SinusoidReference(10.0, 3.0, 0.21))
    assert res.max_abs_diff > 1e-3


def test_replay_safe_state_on_bad_state(lockstep_bag: Path, tmp_path: Path) -> None:
    # A NaN odom is answered with zero torque (the node's safe state), the rest replays.
    from auv_dive_bag.msgdefs import deserialize, serialize
    from auv_dive_bag.reader import open_bag
    from auv_dive_bag.writer import BagWriter
    src = open_bag(lockstep_bag)
    with BagWriter(tmp_path / 'bad', run_config=src.run_config) as w:
        ids = {t: w.add_topic(t, i.msgtype, i.qos) for t, i in src.topics.items()}
        for raw in src.messages(['/odom', '/cmd/pitch_torque']):
            data = raw.data
            if raw.topic == '/odom' and raw.log_time == 500 * 20_000_000:
                m = deserialize(data, raw.msgtype)
                m.pose.pose.position.z = float('nan')
                data = serialize(m, raw.msgtype)
            w.write(ids[raw.topic], raw.log_time, data)
    res = replay_controller(tmp_path / 'bad')
    assert res.steps == 1000
    np.testing.assert_array_equal(res.tau_replay[:500], res.tau_recorded[:500])
    assert res.tau_replay[500] == 0.0 != res.tau_recorded[500]
    assert np.all(np.isfinite(res.tau_replay[501:]))
    assert np.max(np.abs(res.tau_replay[501:])) > 0.1      # control resumed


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


def test_replay_names_gaps_in_the_state_stream(lockstep_bag: Path, tmp_path: Path) -> None:
    # 1 s of states and commands lost (as when a recorder falls behind its publishers).
    from auv_dive_bag.reader import open_bag
    from auv_dive_bag.report import report
    from auv_dive_bag.writer import BagWriter
    src = open_bag(lockstep_bag)
    with BagWriter(tmp_path / 'gap', run_config=src.run_config) as w:
        ids = {t: w.add_topic(t, i.msgtype, i.qos) for t, i in src.topics.items()}
        for raw in src.messages():
            if not 5e9 <= raw.log_time < 6e9:
                w.write(ids[raw.topic], raw.log_time, raw.data)
    res = replay_controller(tmp_path / 'gap')
    assert res.steps == 950 and res.gaps == 1
    assert 'WARNING: 1 gap(s)' in res.summary()
    assert res.max_abs_diff > 1e-3          # the controller after the gap differs
    table, _ = report([tmp_path / 'gap'], transient=5.0)
    assert 'WARNING: gap (robust) has 1 gap(s)' in table

"""Report from a bag: run log rebuilt from topics, checked against a second decoder and
against the headless runner; real-node bags in lockstep and in real time."""
from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from auv_dive_bag.errors import MissingTopicsError
from auv_dive_bag.report import NODE_LABELS, report, run_log_from_bag

from .real_bags import node_lockstep_bag, node_realtime_bag  # noqa: F401
from .test_replay import lockstep_bag  # noqa: F401  (module fixture)


def _mcap_decoded(bag: Path, topic: str) -> list:
    with open(next(bag.glob('*.mcap')), 'rb') as f:
        return [m for _, _, _, m in make_reader(
            f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(topics=[topic])]


def _stamp(m) -> float:
    return m.header.stamp.sec + m.header.stamp.nanosec * 1e-9


def _headless_log(bag: Path, duration: float):
    """The headless runner on the bag's embedded controller file and scenario.

    As the node does by default (``use_achieved_torque: false``), the law gets no measured
    achieved torque (it uses its own fin model).
    """
    from auv_dive_bag.reader import open_bag
    from auv_dive_control.laws import make_controller
    from auv_dive_control.params import load_params_file, validate
    from auv_dive_control.runtime import ControllerRuntime
    from auv_dive_sim.scenario import load_scenario, run_scenario
    config = open_bag(bag).run_config
    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / 'c.yaml').write_text(config['controller_params'])
        (Path(tmp) / 's.yaml').write_text(config['scenario_file'])
        params = validate(load_params_file(Path(tmp) / 'c.yaml'), strict_types=True)
        cfg = load_scenario(Path(tmp) / 's.yaml').replace(duration=duration)
    return run_scenario(ControllerRuntime.headless(
        make_controller(params), cfg.control_rate_hz, reference=cfg.reference(),
        use_achieved_torque=False), cfg)


def test_run_log_matches_raw_messages(lockstep_bag: Path) -> None:  # noqa: F811
    log = run_log_from_bag(lockstep_bag)
    odom = _mcap_decoded(lockstep_bag, '/odom')
    cmd = _mcap_decoded(lockstep_bag, '/cmd/pitch_torque')
    ints = _mcap_decoded(lockstep_bag, '/controller/internals')
    fins = _mcap_decoded(lockstep_bag, '/fins')
    names = ints[0].layout.dim[0].label.split(',')
    assert tuple(names[:len(NODE_LABELS)]) == NODE_LABELS
    assert len(log) == len(odom) == 1000
    np.testing.assert_allclose(log['z'], [-m.pose.pose.position.z for m in odom], atol=1e-12)
    np.testing.assert_allclose(log['t'], [_stamp(m) for m in odom], atol=1e-9)
    # base_link (FLU) command: tau = -torque.y
    np.testing.assert_allclose(log['tau_cmd'], [-m.wrench.torque.y for m in cmd], atol=0)
    np.testing.assert_allclose(log['z_d'], [m.data[names.index('z_d')] for m in ints], atol=0)
    np.testing.assert_allclose(log.internals, [list(m.data)[len(NODE_LABELS):] for m in ints],
                               atol=0)
    np.testing.assert_allclose(log['tau_achieved'], [m.effort[0] for m in fins], atol=0)
    assert np.all(np.isfinite(log['b_inv_f_q']))
    assert log.meta['law'] == 'robust'


def test_report_table_and_plots(lockstep_bag: Path, tmp_path: Path) -> None:  # noqa: F811
    table, plots = report([lockstep_bag], tmp_path / 'plots', transient=5.0)
    log = run_log_from_bag(lockstep_bag)
    sel = log['t'] >= 5.0
    rms = float(np.sqrt(np.mean(log['e_z'][sel] ** 2)))
    row = next(line for line in table.splitlines() if line.startswith('RMS e_z'))
    assert float(row.split()[-1]) == pytest.approx(rms, rel=1e-3)
    assert {p.name for p in plots} >= {'fig1_depth.png', 'fig2_errors.png'}
    assert all(p.stat().st_size > 1000 for p in plots)


def test_short_run_gets_a_shortened_transient(lockstep_bag: Path) -> None:  # noqa: F811
    # 20 s run, scenario transient 100 s: metrics on t >= 5 s instead of an empty table.
    table, _ = report([lockstep_bag])
    assert 'metrics use t >= 5.00 s' in table
    ref, _ = report([lockstep_bag], transient=5.0)
    assert table.splitlines()[:14] == ref.splitlines()[:14]


def test_report_of_headless_bag_equals_headless_runner(lockstep_bag: Path) -> None:  # noqa
    from auv_dive_control.metrics import compute_metrics
    log = run_log_from_bag(lockstep_bag)
    ref = _headless_log(lockstep_bag, 20.0)
    for key in ('z', 'z_d', 'e_z', 'theta', 'q', 'e_theta', 'e_q', 'tau_cmd'):
        np.testing.assert_allclose(log[key], ref[key], rtol=0, atol=1e-9, err_msg=key)
    a, b = compute_metrics(log, 5.0), compute_metrics(ref, 5.0)
    for key in a:
        np.testing.assert_allclose(a[key], b[key], rtol=1e-9, atol=1e-12, err_msg=key)


@pytest.mark.ros
def test_report_of_real_lockstep_bag_equals_headless_runner(node_lockstep_bag: Path  # noqa
                                                            ) -> None:
    from auv_dive_control.metrics import compute_metrics
    log = run_log_from_bag(node_lockstep_bag)
    ref = _headless_log(node_lockstep_bag, 8.0)
    assert len(log) == len(ref) == 400           # t_0 .. t_399
    assert log.internal_names == ref.internal_names
    for key in ('t', 'z', 'z_d', 'z_d_dot', 'z_dot', 'theta', 'theta_d', 'q', 'q_d', 'e_z',
                'e_theta', 'e_q', 'tau_cmd', 'tau_achieved', 'stern_plane', 'b_inv_f_q'):
        np.testing.assert_allclose(log[key], ref[key], rtol=0, atol=1e-9, err_msg=key)
    np.testing.assert_allclose(log.internals, ref.internals, rtol=0, atol=1e-9)
    a, b = compute_metrics(log, 2.0), compute_metrics(ref, 2.0)
    assert a['diverged'] == b['diverged'] == 0.0
    for key in a:
        np.testing.assert_allclose(a[key], b[key], rtol=1e-9, atol=1e-12, err_msg=key)


@pytest.mark.ros
def test_report_of_realtime_bag_is_complete(node_realtime_bag: Path) -> None:  # noqa: F811
    table, _ = report([node_realtime_bag])
    rows = table.splitlines()[2:14]
    assert len(rows) == 12 and not any(r.split()[-1] == '-' for r in rows), table
    assert rows[-1].split()[-1] == 'no'
    log = run_log_from_bag(node_realtime_bag)
    assert log.meta['lockstep'] is False
    assert len(log) >= 500 and np.all(np.isfinite(log['tau_cmd']))
    # Internals matched by their t label, checked with a second decoder.
    ints = _mcap_decoded(node_realtime_bag, '/controller/internals')
    names = ints[0].layout.dim[0].label.split(',')
    by_t = {round(m.data[0] * 1e9): m for m in reversed(ints)}   # first step on a state
    row_t = np.round(log['t'] * 1e9).astype(np.int64)
    hit = [i for i, t in enumerate(row_t) if int(t) in by_t]
    assert len(hit) > 0.8 * len(log)
    np.testing.assert_allclose(log['e_theta'][hit],
                               [by_t[int(row_t[i])].data[names.index('e_theta')]
                                for i in hit], atol=0)
    # Commands (stamped ROS now) matched by nearest stamp within one period.
    cmds = _mcap_decoded(node_realtime_bag, '/cmd/pitch_torque')
    stamps = np.array([_stamp(m) for m in cmds])
    for i in range(0, len(log), 50):
        j = int(np.argmin(np.abs(stamps - log['t'][i])))
        assert abs(stamps[j] - log['t'][i]) <= 0.02
        assert log['tau_cmd'][i] == -cmds[j].wrench.torque.y


def test_report_names_missing_topics(small_bag: Path) -> None:
    with pytest.raises(MissingTopicsError, match='cmd/pitch_torque'):
        run_log_from_bag(small_bag)


def test_truncated_bag_ends_at_last_complete_period(lockstep_bag: Path,  # noqa: F811
                                                    tmp_path: Path) -> None:
    """A cut bag: metrics up to the last state with a command, never 'diverged: yes'."""
    import warnings

    from auv_dive_bag.recover import recover
    mcap = next(lockstep_bag.glob('*.mcap'))
    (tmp_path / 'cut').mkdir()
    data = mcap.read_bytes()
    (tmp_path / 'cut' / 'cut_0.mcap').write_bytes(data[:len(data) * 2 // 3])
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')
        recover(tmp_path / 'cut', output=tmp_path / 'fixed')
        for bag in (tmp_path / 'cut', tmp_path / 'fixed'):
            table, _ = report([bag], transient=2.0)
            row = next(line for line in table.splitlines() if line.startswith('diverged'))
            assert row.split()[-1] == 'no', table
            log = run_log_from_bag(bag)
            assert np.all(np.isfinite(log['tau_cmd']))
            assert 0 < len(log) < 1000


def test_missing_first_commands_is_not_divergence(lockstep_bag: Path,  # noqa: F811
                                                  tmp_path: Path) -> None:
    """States before the first recorded command are left out (recording started late)."""
    from auv_dive_bag.reader import open_bag
    from auv_dive_bag.writer import BagWriter
    src = open_bag(lockstep_bag)
    with BagWriter(tmp_path / 'late', run_config=src.run_config) as w:
        ids = {t: w.add_topic(t, i.msgtype, i.qos, definition=i.definition, rihs01=i.rihs01)
               for t, i in src.topics.items()}
        for raw in src.messages():
            if raw.topic in ('/cmd/pitch_torque', '/controller/internals') and \
                    raw.log_time < 5_000_000_000:
                continue          # the first 5 s of commands were not recorded
            w.write(ids[raw.topic], raw.log_time, raw.data, raw.publish_time)
    table, _ = report([tmp_path / 'late'], transient=8.0)
    row = next(line for line in table.splitlines() if line.startswith('diverged'))
    assert row.split()[-1] == 'no', table
    assert 'first recorded command at t = 5.000 s' in table

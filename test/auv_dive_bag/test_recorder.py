"""Recorder node over DDS: no loss at run rates and 10x, signals, recovery, start errors."""
from __future__ import annotations

import signal
import time
import warnings
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader

from auv_dive_bag.msgdefs import typestore
from auv_dive_bag.reader import open_bag
from auv_dive_bag.recover import recover

from . import rosproc

pytestmark = pytest.mark.ros


def _check_content(bag_dir: Path, sent: dict[str, list[list[int]]]) -> None:
    """Every published message is in the bag, in order, decoded fields equal (2 readers)."""
    with AnyReader([bag_dir], default_typestore=typestore()) as reader:
        got: dict[str, list] = {}
        for c, _, raw in reader.messages():
            got.setdefault(c.topic.lstrip('/'), []).append(reader.deserialize(raw, c.msgtype))
    assert {t: len(v) for t, v in got.items()} == {t: len(v) for t, v in sent.items()}
    for topic, msgs in got.items():
        ks = [k for k, _ in sent[topic]]
        stamps = [s for _, s in sent[topic]]
        if topic == 'odom':
            assert [m.pose.pose.position.x for m in msgs] == [float(k) for k in ks]
            assert [m.pose.pose.position.z for m in msgs] == [-0.5 * k for k in ks]
            assert [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in msgs] == stamps
            assert msgs[-1].pose.covariance[0] == pytest.approx(0.01 * ks[-1])
        elif topic == 'cmd/pitch_torque':
            assert [m.wrench.torque.y for m in msgs] == [0.25 * k for k in ks]
        elif topic == 'controller/internals':
            assert [list(m.data) for m in msgs] == [[k, 2.0 * k, -1.0 * k] for k in ks]
            assert msgs[0].layout.dim[0].label == 'e_z,e_theta,e_q'
        elif topic == 'diagnostics':
            assert [m.status[0].values[0].value for m in msgs] == [str(k) for k in ks]
    # second, independent decoder: mcap + mcap-ros2-support on the raw MCAP file
    mcap = next(bag_dir.glob('*.mcap'))
    with open(mcap, 'rb') as f:
        decoded = [(c.topic, m) for _, c, _, m in make_reader(
            f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(topics=['/odom'])]
    assert [m.pose.pose.position.x for _, m in decoded] == \
        [float(k) for k, _ in sent['odom']]


def _record(ros_env: dict, tmp_path: Path, rate: float, duration: float, sig: int,
            *params: str, params_file: Path | None = None
            ) -> tuple[Path, dict, rosproc.Proc]:
    bag = tmp_path / 'bag'
    rec = rosproc.recorder(ros_env, bag, *params, params_file=params_file)
    pub = rosproc.publisher(ros_env, tmp_path / 'sent.json', '--rate', str(rate),
                            '--duration', str(duration))
    assert pub.wait(60) == 0, pub.output
    sent = rosproc.sent(tmp_path / 'sent.json')
    topics = next((yaml.safe_load(p[len('topics:='):]) for p in params
                   if p.startswith('topics:=')), list(sent))
    rosproc.wait_recorded(rec, sum(len(v) for t, v in sent.items() if t in topics))
    assert rec.stop(sig) == 0, rec.output
    return bag, sent, rec


def test_run_rates_every_message_recorded_sigint(ros_env: dict, tmp_path: Path,
                                                 config_dir: Path) -> None:
    bag, sent, rec = _record(ros_env, tmp_path, 100.0, 2.0, signal.SIGINT,
                             params_file=config_dir / 'recorder.yaml')
    assert 'closed: 1000 messages' in rec.output
    _check_content(bag, sent)
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    topics = {t['topic_metadata']['name']: t['topic_metadata']
              for t in meta['topics_with_message_count']}
    qos = topics['/odom']['offered_qos_profiles']
    # DDS discovery carries reliability/durability/deadline..., not history/depth: rosbag2
    # records them the same way (history unknown, depth 0)
    assert len(qos) == 1 and qos[0]['reliability'] == 'reliable'
    assert qos[0]['durability'] == 'volatile' and qos[0]['history'] == 'unknown'
    assert topics['/clock']['type'] == 'rosgraph_msgs/msg/Clock'


def test_ten_times_run_rates_sigterm(ros_env: dict, tmp_path: Path) -> None:
    bag, sent, rec = _record(ros_env, tmp_path, 1000.0, 2.0, signal.SIGTERM,
                             'compression:=lz4')
    assert (bag / 'metadata.yaml').exists()
    _check_content(bag, sent)


def test_sigkill_then_recover_loses_at_most_the_flush_interval(ros_env: dict,
                                                               tmp_path: Path) -> None:
    interval = 0.2
    bag = tmp_path / 'bag'
    rec = rosproc.recorder(ros_env, bag, f'max_chunk_interval:={interval}')
    pub = rosproc.publisher(ros_env, tmp_path / 'sent.json', '--rate', '100',
                            '--duration', '4', '--topics', 'odom,cmd/pitch_torque')
    rec.wait_for('recording')
    rosproc.wait_recorded(rec, 300)     # publisher is mid-run (800 messages in all)
    killed_at = time.time_ns()
    rec.stop(signal.SIGKILL)
    assert pub.wait(60) == 0
    assert not (bag / 'metadata.yaml').exists()
    with pytest.warns(UserWarning, match='unfinished'):
        open_bag(bag)
    res = recover(bag)
    sent = rosproc.sent(tmp_path / 'sent.json')
    bound = killed_at - int((interval + 0.3) * 1e9)  # flush interval + scheduling margin
    rb = open_bag(bag, strict=True)
    for topic in ('odom', 'cmd/pitch_torque'):
        stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
                  for _, m in rb.decoded([topic])]
        published = [s for _, s in sent[topic]]
        assert stamps == published[:len(stamps)]  # a gap-free prefix of what was sent
        before = sum(1 for s in published if s < bound)
        assert len(stamps) >= before > 0, (topic, len(stamps), before, res.summary())
        assert len(stamps) < len(published)  # the kill really was mid-run


def test_existing_bag_path_fails_at_start(ros_env: dict, tmp_path: Path) -> None:
    (tmp_path / 'bag').mkdir()
    rec = rosproc.recorder(ros_env, tmp_path / 'bag')
    assert rec.wait(30) == 2
    assert 'exists already' in rec.output


def test_unwritable_directory_fails_at_start(ros_env: dict, tmp_path: Path) -> None:
    (tmp_path / 'file').write_text('x')
    rec = rosproc.recorder(ros_env, tmp_path / 'file' / 'bag')
    assert rec.wait(30) == 2
    assert 'cannot create' in rec.output or 'not a directory' in rec.output
    rec = rosproc.recorder(ros_env, tmp_path / 'b2', 'controller_params_file:=/nonexistent.yaml')
    assert rec.wait(30) == 2
    assert 'controller_params' in rec.output and not (tmp_path / 'b2').exists()


def test_all_topics_discovered_best_effort_and_run_config(ros_env: dict, tmp_path: Path,
                                                          config_dir: Path) -> None:
    ctrl = config_dir / 'controller_paper.yaml'
    scen = config_dir / 'scenario_paper.yaml'
    bag = tmp_path / 'bag'
    rec = rosproc.recorder(ros_env, bag, 'topics:=[\'\']', 'all_topics:=true',
                           'exclude:=[\'/rosout\', \'/parameter_events\']',
                           f'controller_params_file:={ctrl}', f'scenario_file:={scen}',
                           'scenario:=paper dive')
    rec.wait_for('recording')
    pub = rosproc.publisher(ros_env, tmp_path / 'sent.json', '--rate', '100', '--duration',
                            '1', '--topics', 'odom,controller/internals', '--best-effort',
                            '--depth', '50')
    assert pub.wait(60) == 0
    sent = rosproc.sent(tmp_path / 'sent.json')
    rosproc.wait_recorded(rec, sum(len(v) for v in sent.values()))
    assert rec.stop(signal.SIGINT) == 0
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        b = open_bag(bag)
    assert sorted(b.topics) == ['/controller/internals', '/odom']
    assert b.topics['/odom'].count == len(sent['odom']) == 100
    assert b.topics['/odom'].qos[0]['reliability'] == 'best_effort'
    cfg = b.run_config
    assert cfg['controller_params'] == ctrl.read_text()
    assert cfg['scenario_file'] == scen.read_text()
    assert cfg['scenario'] == 'paper dive' and cfg['package_version']
    custom = b.custom_data
    assert custom['auv_dive.controller_params.path'] == str(ctrl.resolve())


def test_sim_time_log_times_follow_clock(ros_env: dict, tmp_path: Path) -> None:
    bag, sent, _ = _record(ros_env, tmp_path, 100.0, 1.0, signal.SIGINT,
                           'use_sim_time:=true', "topics:=['odom', 'clock']")
    b = open_bag(bag, strict=True)
    dt = 10_000_000  # ns: the publisher's clock advances k * 10 ms
    log = [raw.log_time for raw, _ in b.decoded(['odom'])]
    assert len(log) == 100
    # odom k goes out just before clock k: its log time is the recorder's sim time when
    # it takes the message. That is off k * dt only by the recorder's processing lag in
    # either direction (the odom taken before clock k arrived, or after later clocks
    # when the recorder runs behind; a burst taken in one callback shares one clock
    # value); 0.3 s here
    lag = [(k * dt - lt) / 1e9 for k, lt in enumerate(log)]
    assert max(abs(x) for x in lag) <= 0.3, lag
    assert log == sorted(log)
    assert sum(1 for x in lag if x <= 0.05) >= 90  # mostly within 5 clock ticks


def test_lower_priority_sets_every_thread_niceness(tmp_path: Path) -> None:
    """lower_priority raises each thread's nice (read back from /proc, field 19) to 7."""
    import subprocess
    import sys
    code = (
        'import os, threading\n'
        'from auv_dive_bag.recorder import lower_priority\n'
        'ev = threading.Event()\n'
        'th = [threading.Thread(target=ev.wait) for _ in range(3)]\n'
        '[t.start() for t in th]\n'
        'n = lower_priority(7)\n'
        'late = threading.Thread(target=ev.wait); late.start()\n'
        'nices = [int(open(f"/proc/self/task/{t}/stat").read().rsplit(")", 1)[1].split()[16])\n'
        '         for t in os.listdir("/proc/self/task")]\n'
        'print(n, lower_priority(3), *nices)\n'
        'ev.set()\n')
    if not Path('/proc/self/task').is_dir():
        pytest.skip('needs Linux /proc')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True, timeout=60).stdout.split()
    changed, again, nices = int(out[0]), int(out[1]), [int(v) for v in out[2:]]
    assert changed >= 4            # main thread + 3 workers (+ any interpreter threads)
    assert again == 0              # never lowers a niceness that is already higher
    assert len(nices) >= 5 and set(nices) == {7}   # the thread started later inherits it

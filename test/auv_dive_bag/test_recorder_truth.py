"""Recorder over DDS: sim-time log times, one QoS truth, full disk, failed start."""
from __future__ import annotations

import resource
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader

from auv_dive_bag.msgdefs import typestore
from auv_dive_bag.reader import open_bag

from . import rosproc

pytestmark = pytest.mark.ros


def _rosbags_counts(bag: Path) -> dict[str, int]:
    with AnyReader([bag], default_typestore=typestore()) as reader:
        counts: dict[str, int] = {}
        for c, _, _ in reader.messages():
            counts[c.topic] = counts.get(c.topic, 0) + 1
    return counts


def test_lockstep_bag_is_on_sim_time(ros_env: dict, tmp_path: Path) -> None:
    """20 s of sim time published in ~1 s of wall time: every log time = its period's clock."""
    bag = tmp_path / 'bag'
    rec = rosproc.recorder(ros_env, bag, 'log_time:=sim')
    rec.wait_for('log time: sim')
    dt = 0.02
    pub = rosproc.publisher(ros_env, tmp_path / 'sent.json', '--rate', '1000',
                            '--duration', '1.0', '--lockstep', str(dt))
    assert pub.wait(60) == 0, pub.output
    sent = rosproc.sent(tmp_path / 'sent.json')
    rosproc.wait_recorded(rec, sum(len(v) for v in sent.values()))
    assert rec.stop(signal.SIGINT) == 0, rec.output
    b = open_bag(bag, strict=True)
    for topic in ('odom', 'clock', 'cmd/pitch_torque', 'controller/internals',
                  'diagnostics'):
        log = [raw.log_time for raw in b.messages([topic])]
        # odom k goes out before clock k, the others after it: all get k * dt
        assert log == [s for _, s in sent[topic]], topic
    span = (b.end_time - b.start_time) * 1e-9
    assert span == pytest.approx(999 * dt, abs=1e-9)
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['duration']['nanoseconds'] == round(999 * dt * 1e9)
    assert meta['starting_time']['nanoseconds_since_epoch'] == 0


def test_receive_time_without_lockstep(ros_env: dict, tmp_path: Path) -> None:
    bag = tmp_path / 'bag'
    rec = rosproc.recorder(ros_env, bag, "topics:=['odom']")
    rec.wait_for('log time: receive')
    t0 = time.time_ns()
    pub = rosproc.publisher(ros_env, tmp_path / 'sent.json', '--rate', '100',
                            '--duration', '0.5', '--topics', 'odom')
    assert pub.wait(60) == 0
    rosproc.wait_recorded(rec, 50)
    assert rec.stop(signal.SIGINT) == 0
    log = [raw.log_time for raw in open_bag(bag).messages(['odom'])]
    assert len(log) == 50 and all(t0 < t < time.time_ns() for t in log)


def test_one_qos_truth_when_a_publisher_leaves(ros_env: dict, tmp_path: Path) -> None:
    """Two /diagnostics publishers at the first message, one gone before the close."""
    bag = tmp_path / 'bag'
    rec = rosproc.recorder(ros_env, bag, "topics:=['diagnostics', 'odom']")
    rec.wait_for('recording')
    barrier = tmp_path / 'barrier'
    barrier.mkdir()
    common = ['--rate', '50', '--barrier', str(barrier), '--peers', '2']
    long = rosproc.publisher(ros_env, tmp_path / 'a.json', '--duration', '3.0',
                             '--topics', 'diagnostics,odom', *common)
    short = rosproc.publisher(ros_env, tmp_path / 'b.json', '--duration', '0.5',
                              '--topics', 'diagnostics', *common)
    assert short.wait(60) == 0 and long.wait(60) == 0
    n_diag = len(rosproc.sent(tmp_path / 'a.json')['diagnostics']) + len(
        rosproc.sent(tmp_path / 'b.json')['diagnostics'])
    rosproc.wait_recorded(rec, n_diag + 150)
    assert rec.stop(signal.SIGINT) == 0, rec.output
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    in_yaml = {t['topic_metadata']['name']: t['topic_metadata']['offered_qos_profiles']
               for t in meta['topics_with_message_count']}
    with open(next(bag.glob('*.mcap')), 'rb') as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        in_channel = {c.topic: yaml.safe_load(c.metadata['offered_qos_profiles'])
                      for c in summary.channels.values()}
        record = yaml.safe_load(next(m for m in reader.iter_metadata()
                                     if m.name == 'rosbag2').metadata['serialized_metadata'])
        in_record = {t['topic_metadata']['name']: t['topic_metadata']['offered_qos_profiles']
                     for t in record['topics_with_message_count']}
        mcap_counts = dict(summary.statistics.channel_message_counts)
    assert len(in_yaml['/diagnostics']) == 2          # both publishers, as at the start
    assert in_yaml == in_channel == in_record
    # rosbags matches connections by QoS: every message, /diagnostics included
    assert _rosbags_counts(bag) == {'/diagnostics': n_diag, '/odom': 150}
    assert sum(mcap_counts.values()) == n_diag + 150


def test_full_disk_degrades(ros_env: dict, tmp_path: Path) -> None:
    """RLIMIT_FSIZE 1 MB: last complete chunk kept and finished, metadata.yaml, ERROR on
    /diagnostics, exit 1 with one line."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.qos import QoSProfile

    limit = 1024 * 1024

    def cap() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    rclpy.init()
    node = rclpy.create_node('diag_probe')
    errors: list[str] = []
    statuses: list[bytes] = []

    def on_diag(msg: DiagnosticArray) -> None:
        mine = [s for s in msg.status if 'recorder' in s.name]
        statuses.extend(s.level for s in mine)
        errors.extend(s.message for s in mine if s.level == b'\x02')

    node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, QoSProfile(depth=10))
    stop = threading.Event()
    spin = threading.Thread(target=lambda: [rclpy.spin_once(node, timeout_sec=0.05)
                                            for _ in iter(stop.is_set, True)], daemon=True)
    spin.start()
    try:
        bag = tmp_path / 'bag'
        cmd = [sys.executable, '-m', 'auv_dive_bag.recorder', '--ros-args', '-p',
               f'output:={bag}', '-p', 'compression:=none', '-p', "topics:=['odom']",
               '-p', 'chunk_size:=65536']
        proc = subprocess.Popen(cmd, env=ros_env, stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, text=True, preexec_fn=cap)
        # the probe hears the recorder (its periodic status) before the disk fills
        deadline = time.monotonic() + 30.0
        while not statuses and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert statuses == [b'\x00'] * len(statuses)
        pub = rosproc.publisher(ros_env, tmp_path / 'sent.json', '--rate', '2000',
                                '--duration', '4', '--topics', 'odom')
        out, _ = proc.communicate(timeout=90)
        pub.stop(signal.SIGINT)
        deadline = time.monotonic() + 10.0
        while not errors and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        stop.set()
        spin.join(5)
        node.destroy_node()
        rclpy.try_shutdown()
    assert proc.returncode == 1, out
    last = [ln for ln in out.splitlines() if 'error' in ln.lower()]
    assert len(last) == 1 and 'File too large' in last[0] and 'kept' in last[0], out
    assert 'Traceback' not in out
    mcap = bag / 'bag_0.mcap'
    assert mcap.stat().st_size <= limit
    assert (bag / 'metadata.yaml').exists()
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    kept = meta['message_count']
    assert kept > 1000
    b = open_bag(bag, strict=True)          # finished: no warning, no truncation
    xs = [m.pose.pose.position.x for _, m in b.decoded(['odom'])]
    assert xs == [float(k) for k in range(kept)]  # a gap-free prefix
    assert _rosbags_counts(bag) == {'/odom': kept}
    assert errors and "File too large" in errors[0], out


def test_unknown_topic_type_leaves_nothing(ros_env: dict, tmp_path: Path) -> None:
    rec = rosproc.recorder(ros_env, tmp_path / 'bag', "topics:=['odom=nope_msgs/msg/Nope']")
    assert rec.wait(30) == 2
    assert 'nope_msgs/msg/Nope' in rec.output and not (tmp_path / 'bag').exists()
    rec = rosproc.recorder(ros_env, tmp_path / 'bag', "topics:=['odom=this/msg/Zen']")
    assert rec.wait(30) == 2
    assert 'Zen of Python' not in rec.output and 'Beautiful is better' not in rec.output
    assert not (tmp_path / 'bag').exists()

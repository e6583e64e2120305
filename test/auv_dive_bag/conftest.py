"""Helpers for the auv_dive_bag tests: offline bags with known content."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from auv_dive_bag.msgdefs import serialize, typestore
from auv_dive_bag.writer import BagWriter, qos_dict, run_config

HERE = Path(__file__).resolve().parent


def odom_msg(k: int):
    """Odometry number k (rosbags object): x = k, z = -k/2, stamp = k * 10 ms."""
    ts = typestore().types
    ns = k * 10_000_000
    header = ts['std_msgs/msg/Header'](ts['builtin_interfaces/msg/Time'](
        ns // 1_000_000_000, ns % 1_000_000_000), 'odom')
    pose = ts['geometry_msgs/msg/Pose'](ts['geometry_msgs/msg/Point'](float(k), 0.0, -0.5 * k),
                                        ts['geometry_msgs/msg/Quaternion'](0.0, 0.0, 0.0, 1.0))
    vec = ts['geometry_msgs/msg/Vector3']
    twist = ts['geometry_msgs/msg/Twist'](vec(1.54, 0.0, 0.0), vec(0.0, 1e-3 * k, 0.0))
    cov = np.arange(36, dtype=np.float64) * k
    return ts['nav_msgs/msg/Odometry'](
        header, 'base_link', ts['geometry_msgs/msg/PoseWithCovariance'](pose, cov),
        ts['geometry_msgs/msg/TwistWithCovariance'](twist, cov.copy()))


def float_msg(k: int):
    """std_msgs/Float64 with data = 0.5 k."""
    return typestore().types['std_msgs/msg/Float64'](0.5 * k)


def write_bag(path: Path, n: int = 200, compression: str = 'zstd', chunk_size: int = 4096,
              close: bool = True, **kw) -> BagWriter:
    """Write n odom + n/2 Float64 messages (log time 1 s + k * 10 ms); return the writer."""
    cfg = run_config(values={'scenario': 'unit-test'})
    w = BagWriter(path, compression=compression, chunk_size=chunk_size, run_config=cfg,
                  custom_data={'purpose': 'test'}, **kw)
    c_odom = w.add_topic('/odom', 'nav_msgs/msg/Odometry', [qos_dict()])
    c_ref = w.add_topic('/reference/depth', 'std_msgs/msg/Float64',
                        [qos_dict(reliability='best_effort', depth=5)])
    for k in range(n):
        t = 1_000_000_000 + k * 10_000_000
        w.write(c_odom, t, serialize(odom_msg(k), 'nav_msgs/msg/Odometry'))
        if k % 2 == 0:
            w.write(c_ref, t + 1, serialize(float_msg(k), 'std_msgs/msg/Float64'))
    if close:
        w.close()
    return w


@pytest.fixture
def small_bag(tmp_path: Path) -> Path:
    """Return a finished 200 + 100 message bag."""
    path = tmp_path / 'small'
    write_bag(path)
    return path

"""Shared pytest fixtures: isolated ROS 2 domains for tests that use DDS."""
from __future__ import annotations

import itertools
import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / 'config'

_domain_counter = itertools.count()


def next_domain_id() -> int:
    """Return a ROS_DOMAIN_ID in [1, 232] unique within this pytest process.

    The process id offsets the sequence so concurrent pytest runs rarely collide;
    discovery is also restricted to localhost.
    """
    return 1 + (os.getpid() * 37 + next(_domain_counter)) % 232


@pytest.fixture
def ros_env(monkeypatch: pytest.MonkeyPatch) -> dict[str, str]:
    """Environment for a test's ROS processes: own domain, localhost discovery.

    Also applied to this process, so in-process ``rclpy.init()`` uses the same domain.
    """
    domain = str(next_domain_id())
    monkeypatch.setenv('ROS_DOMAIN_ID', domain)
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join(
        [str(REPO)] + [p for p in env.get('PYTHONPATH', '').split(os.pathsep) if p])
    return env


@pytest.fixture
def config_dir() -> Path:
    """The repository's config/ directory."""
    return CONFIG

"""Shared pytest fixtures: isolated ROS 2 domains for tests that use DDS."""
from __future__ import annotations

import os
from pathlib import Path
from typing import Iterator

import pytest
from ros_domain import DomainLease

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / 'config'


@pytest.fixture
def ros_env(monkeypatch: pytest.MonkeyPatch) -> Iterator[dict[str, str]]:
    """Environment for a test's ROS processes: own domain, localhost discovery.

    The domain is leased for the test (see ``test/ros_domain.py``: no other test run and
    no other DDS process on this machine uses it). Also applied to this process, so
    in-process ``rclpy.init()`` uses the same domain.
    """
    lease = DomainLease()
    domain = str(lease.domain)
    monkeypatch.setenv('ROS_DOMAIN_ID', domain)
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join(
        [str(REPO)] + [p for p in env.get('PYTHONPATH', '').split(os.pathsep) if p])
    yield env
    lease.release()


@pytest.fixture
def config_dir() -> Path:
    """The repository's config/ directory."""
    return CONFIG

"""
ROS 2 domain isolation for tests: a domain nobody else on this machine is using.

A test that starts DDS participants takes a :class:`DomainLease`. The lease picks a
``ROS_DOMAIN_ID`` in [1, 232] that

1. no other test process holds: an exclusive, non-blocking ``flock`` on
   ``<tmp>/auv_dive_ros_domains/<id>.lock`` (released by the kernel when the holder exits,
   so a killed run leaves nothing stale), and
2. no other DDS process is using right now: none of the unicast discovery ports of that
   domain's first participants can be bound by someone else (RTPS port mapping,
   ``7400 + 250 d + 10 + 2 i`` and ``+ 11 + 2 i``; Fast DDS binds them exclusively),

skipping 0 (the default domain of every ROS install), the caller's ``ROS_DOMAIN_ID`` and
the ids other leases of this process hold. Candidates start at a random offset, so two
runs started together do not race for the same first id. Discovery is restricted to
localhost by the caller (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``).
"""
from __future__ import annotations

import errno
import fcntl
import os
import random
import socket
import tempfile
from pathlib import Path

__all__ = ['DomainLease', 'domain_in_use', 'MAX_DOMAIN']

#: largest domain id whose RTPS ports stay below 65536 for every participant (REP 2005)
MAX_DOMAIN = 232
#: participants per domain whose ports are probed
_PROBED_PARTICIPANTS = 8
_LOCK_DIR = Path(tempfile.gettempdir()) / 'auv_dive_ros_domains'


def _port_taken(port: int) -> bool:
    for host in ('127.0.0.1', '0.0.0.0'):   # noqa: S104 - a bind probe, closed at once
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            try:
                s.bind((host, port))
            except OSError as exc:
                if exc.errno == errno.EADDRINUSE:
                    return True
                raise
    return False


def domain_in_use(domain: int) -> bool:
    """Return True when some process holds a discovery or user port of ``domain``."""
    base = 7400 + 250 * domain
    for i in range(_PROBED_PARTICIPANTS):
        if _port_taken(base + 10 + 2 * i) or _port_taken(base + 11 + 2 * i):
            return True
    return False


class DomainLease:
    """A ROS domain id held exclusively until :meth:`release` (or process exit)."""

    _held: set[int] = set()

    def __init__(self) -> None:
        _LOCK_DIR.mkdir(parents=True, exist_ok=True)
        avoid = {0} | set(self._held)
        ambient = os.environ.get('ROS_DOMAIN_ID', '')
        if ambient.isdigit():
            avoid.add(int(ambient))
        start = random.SystemRandom().randrange(1, MAX_DOMAIN + 1)
        for k in range(MAX_DOMAIN):
            domain = 1 + (start - 1 + k) % MAX_DOMAIN
            if domain in avoid:
                continue
            fd = os.open(_LOCK_DIR / f'{domain}.lock', os.O_RDWR | os.O_CREAT, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                continue
            if domain_in_use(domain):
                fcntl.flock(fd, fcntl.LOCK_UN)
                os.close(fd)
                continue
            self.domain = domain
            self._fd: int | None = fd
            self._held.add(domain)
            return
        msg = f'no free ROS domain id in [1, {MAX_DOMAIN}] on this machine'
        raise RuntimeError(msg)

    def release(self) -> None:
        """Give the domain back (idempotent)."""
        if self._fd is not None:
            self._held.discard(self.domain)
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> DomainLease:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()

"""Exclusive ``ROS_DOMAIN_ID`` leases, so concurrent runs on one machine never meet.

The idea of ament_cmake_ros' ``domain_coordinator``: a domain is held through an
``flock`` on a file in the system temp dir; the lock dies with its process, so a killed
run never leaks a domain.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import fcntl
import os
from pathlib import Path
import tempfile
import threading

# Usable with Fast DDS' default port mapping on Linux: 0..101 (0 is the default domain
# of any stray process: never leased).
DOMAIN_MIN, DOMAIN_MAX = 1, 101

_counter = 0
_counter_lock = threading.Lock()


@dataclass
class DomainLease:
    """A ``ROS_DOMAIN_ID`` held exclusively (on this machine) until :meth:`release`."""

    domain_id: int
    _fd: int = field(repr=False)

    def release(self) -> None:
        """Give the domain back."""
        if self._fd >= 0:
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = -1


def lease_domain() -> DomainLease:
    """Take a free ``ROS_DOMAIN_ID`` in 1..101 (lock files under the temp dir).

    The search starts at an offset derived from the pid and a per-process counter, so
    parallel sessions and consecutive runs spread over the range.
    """
    global _counter
    lock_dir = Path(tempfile.gettempdir()) / 'uvms-ros-domains'
    lock_dir.mkdir(exist_ok=True)
    with _counter_lock:
        _counter += 1
        start = (os.getpid() * 7 + _counter) % (DOMAIN_MAX - DOMAIN_MIN + 1)
    span = DOMAIN_MAX - DOMAIN_MIN + 1
    for k in range(span):
        domain = DOMAIN_MIN + (start + k) % span
        fd = os.open(lock_dir / f'{domain}.lock', os.O_CREAT | os.O_RDWR, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            continue
        return DomainLease(domain, fd)
    raise RuntimeError('no free ROS_DOMAIN_ID in 1..101')

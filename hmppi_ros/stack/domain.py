"""Find a ROS_DOMAIN_ID nobody on this host uses (for scripts/run.sh and the tests).

A DDS participant in domain ``d`` binds UDP ports from ``7400 + 250 d`` (RTPS port mapping,
participant ids 0-119 fit in the 250-port block), so a domain is taken on this host when any
bound UDP socket falls in that block. Linux lists bound sockets in ``/proc/net/udp{,6}``.
"""

import fcntl
import os
from pathlib import Path
import random
import tempfile

PORT_BASE = 7400
DOMAIN_GAIN = 250
# IDs above 101 map into the Linux ephemeral port range (DESIGN §6); above 232 fail outright.
MAX_DOMAIN = 101


def bound_udp_ports():
    """Return the set of locally bound UDP ports (IPv4 and IPv6)."""
    ports = set()
    for name in ('/proc/net/udp', '/proc/net/udp6'):
        try:
            lines = Path(name).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            parts = line.split()
            if len(parts) > 1 and ':' in parts[1]:
                ports.add(int(parts[1].rsplit(':', 1)[1], 16))
    return ports


def busy_domains(ports=None):
    """Return the set of domain ids with a participant on this host.

    :param ports: bound UDP ports (default: read them now)
    """
    ports = bound_udp_ports() if ports is None else ports
    out = set()
    for p in ports:
        if p >= PORT_BASE:
            d = (p - PORT_BASE) // DOMAIN_GAIN
            if d <= 232:
                out.add(d)
    return out


def free_domains(lo=0, hi=MAX_DOMAIN, exclude=()):
    """Return the domain ids in ``[lo, hi]`` that are not in use and not excluded.

    :param lo: lowest id
    :param hi: highest id
    :param exclude: ids to skip (for instance the test suite's default)
    """
    busy = busy_domains() | set(exclude)
    return [d for d in range(lo, hi + 1) if d not in busy]


def pick_domain(lo=0, hi=MAX_DOMAIN, exclude=(), rng=None):
    """Pick a random free domain id in ``[lo, hi]``.

    :param lo: lowest id
    :param hi: highest id
    :param exclude: ids to skip
    :param rng: ``random.Random`` (default: a fresh one)
    :raises RuntimeError: when every id in the range is taken
    """
    free = free_domains(lo, hi, exclude)
    if not free:
        raise RuntimeError(f'no free ROS_DOMAIN_ID in [{lo}, {hi}]')
    return (rng or random.Random()).choice(free)


class DomainLease:
    """Hold a free domain id for the life of this object (an flock'ed file per id).

    The UDP check alone races when two runs start at once (neither has bound its ports yet);
    the lock file closes that gap between cooperating processes.

    :param lo: lowest id
    :param hi: highest id
    :param exclude: ids to skip
    """

    def __init__(self, lo=0, hi=MAX_DOMAIN, exclude=()):
        lock_dir = Path(tempfile.gettempdir()) / 'hmppi_ros_domains'
        lock_dir.mkdir(exist_ok=True)
        candidates = free_domains(lo, hi, exclude)
        random.shuffle(candidates)
        for d in candidates:
            fd = os.open(lock_dir / f'{d}.lock', os.O_CREAT | os.O_RDWR, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                os.close(fd)
                continue
            self.domain_id, self._fd = d, fd
            return
        raise RuntimeError(f'no free ROS_DOMAIN_ID in [{lo}, {hi}]')

    def release(self):
        """Give the id back."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __enter__(self):
        """Return the lease."""
        return self

    def __exit__(self, *exc):
        """Release the lease."""
        self.release()

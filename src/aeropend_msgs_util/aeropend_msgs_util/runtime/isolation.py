"""Isolation of a run's DDS traffic: this host only, a domain of its own.

Two runs on one host must not share a domain by accident: a domain id taken from the
process id collides one time in 90. A run that is not given ``ROS_DOMAIN_ID`` claims a
free one with an exclusive lock file (``/tmp/aeropend-domains/<id>.lock``, held by the
process until it exits, released by the kernel even after a SIGKILL). A run that is
given one shares it knowingly; the scenario runner then keeps its /clock in its own
namespace and stops on a foreign publisher (see aeropend_bringup's ``scenario``).
"""

from __future__ import annotations

import fcntl
import os
import sys
import tempfile
from pathlib import Path

#: domain ids tried, as ROS 2 allows on Linux without colliding with port ranges
DOMAINS = range(10, 100)
LOCK_DIR = Path(tempfile.gettempdir()) / 'aeropend-domains'

_held: dict[int, int] = {}  # domain id -> open lock file descriptor


def claim_domain(start: int | None = None) -> int:
    """Claim a domain id that no other aeropend run on this host holds.

    The id stays locked until this process exits or :func:`release_domain` is called.

    Parameters
    ----------
    start : int, optional
        Where the search in :data:`DOMAINS` begins (modulo its length); by default the
        process id, so that runs started together try different ids first.

    Returns
    -------
    int
        The claimed domain id.

    Raises
    ------
    RuntimeError
        Every id in :data:`DOMAINS` is held.
    """
    LOCK_DIR.mkdir(parents=True, exist_ok=True)
    first = (os.getpid() if start is None else start) % len(DOMAINS)
    for i in range(len(DOMAINS)):
        domain = DOMAINS[(first + i) % len(DOMAINS)]
        if domain in _held:
            continue
        fd = os.open(LOCK_DIR / f'{domain}.lock', os.O_CREAT | os.O_RDWR, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        _held[domain] = fd
        return domain
    raise RuntimeError(
        f'no free ROS domain id in {DOMAINS.start}..{DOMAINS.stop - 1}: '
        f'{len(DOMAINS)} aeropend runs at once on this host?'
    )


def release_domain(domain: int) -> None:
    """Release a domain id this process claimed; an id it does not hold is ignored."""
    fd = _held.pop(domain, None)
    if fd is not None:
        os.close(fd)


def isolate_environment() -> int:
    """Keep DDS traffic on this host and on a domain of this run's own; return the id.

    Respects ROS_AUTOMATIC_DISCOVERY_RANGE and ROS_DOMAIN_ID when already set (tests and
    users set their own); otherwise LOCALHOST and a claimed free domain. Also puts the
    interpreter's prefix on AMENT_PREFIX_PATH, which nothing else sets here.
    """
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    if 'ROS_DOMAIN_ID' not in os.environ:
        os.environ['ROS_DOMAIN_ID'] = str(claim_domain())
    os.environ.setdefault('AMENT_PREFIX_PATH', sys.prefix)
    return int(os.environ['ROS_DOMAIN_ID'])

"""What a scenario run claims before it touches anything: its folder and namespace.

Its output folder, and its namespace on its ROS domain.

Two runs of one scenario into one folder would remove each other's bag; two runs of one
namespace on one domain (``ROS_DOMAIN_ID`` given to both) see each other's publishers,
and a supervisor stops on a foreign publisher: the newcomer stopped the run that was
there first. So a run holds an exclusive ``flock`` on each (released by the kernel when
its process ends, even by SIGKILL), taken before the bag is removed or a node started;
a run that finds one held refuses in one line, and the run that was there first goes on.
"""

from __future__ import annotations

import fcntl
import os
import time
from pathlib import Path

from aeropend_msgs_util.runtime.isolation import LOCK_DIR

#: the lock file in a run's output folder
OUT_LOCK = '.aeropend-run.lock'


class RunClaimed(RuntimeError):
    """Another run holds the output folder or the namespace on the domain (one line)."""


class RunClaims:
    """The locks of one run; :meth:`release` (or the end of the process) frees them."""

    def __init__(self) -> None:
        self._fds: list[int] = []

    def claim(self, path: Path, what: str, label: str) -> None:
        """Lock ``path`` for this run, or raise :class:`RunClaimed` naming the holder.

        ``what`` names the resource in the refusal; ``label`` is written into the file
        (who holds it) for the next run's refusal to quote.
        """
        try:
            fd = os.open(path, os.O_CREAT | os.O_RDWR, 0o666)
        except OSError as exc:
            raise RunClaimed(f'{path}: cannot create the lock of {what}: {exc.strerror}') from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = os.pread(fd, 200, 0).decode('utf-8', 'replace').strip() or 'another run'
            os.close(fd)
            self.release()
            raise RunClaimed(
                f'{what} is in use by {holder}: that run goes on; wait for it to end, or '
                'choose another --out / ROS_DOMAIN_ID'
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, label.encode(), 0)
        self._fds.append(fd)

    def release(self) -> None:
        """Free every lock this run holds (idempotent)."""
        while self._fds:
            os.close(self._fds.pop())


def claim_run(name: str, namespace: str, domain: int, out_dir: Path) -> RunClaims:
    """Claim ``out_dir`` and ``namespace`` on ``domain`` for a run of scenario ``name``.

    Raises
    ------
    RunClaimed
        Either is held by a run still going (one line naming it).
    """
    label = f'the run of {name} started at {time.strftime("%H:%M:%S")} (pid {os.getpid()})'
    claims = RunClaims()
    claims.claim(out_dir / OUT_LOCK, f'the output folder {out_dir}', label)
    LOCK_DIR.mkdir(parents=True, exist_ok=True)
    key = namespace.strip('/').replace('/', '.') or 'root'
    claims.claim(
        LOCK_DIR / f'{domain}-{key}.run.lock',
        f'namespace {namespace} on ROS_DOMAIN_ID={domain}',
        label,
    )
    return claims

"""Pick a ROS domain id no other process on this machine is using right now.

Tests (and benchmark runs) each take their own domain so that parallel runs
(pytest-xdist workers, several checkouts) never hear each other.  A domain is
held by an exclusive ``flock`` on a file in the temp directory; the lock goes
away with the holder, even if it crashes.  Fast DDS on Linux supports the
domain ids 0..101 and 215..232 (the port formula overflows in between);
0, 61 and 71 (the defaults of users, ``make demo`` and ``make bench``) are
never handed out.
"""
from __future__ import annotations

import fcntl
import os
import tempfile
import zlib
from pathlib import Path

RESERVED = (0, 61, 71)


def candidate_domains() -> tuple:
    return tuple(d for d in (*range(0, 102), *range(215, 233)) if d not in RESERVED)


class DomainLease:
    """An exclusively held ROS domain id; ``release()`` (or closing) frees it."""

    def __init__(self, domain_id: int, fd: int, path: Path):
        self.domain_id = domain_id
        self._fd = fd
        self.path = path

    def release(self) -> None:
        if self._fd >= 0:
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = -1

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.release()


def lease_domain(seed: str = "", lock_dir: str | Path | None = None) -> DomainLease:
    """Lease a free domain; ``seed`` (e.g. xdist worker id + pid) spreads the
    starting point so that concurrent callers rarely contend for a lock."""
    base = Path(lock_dir) if lock_dir else Path(tempfile.gettempdir()) / "delta_ros_domains"
    base.mkdir(parents=True, exist_ok=True)
    doms = candidate_domains()
    start = zlib.crc32(f"{seed}:{os.getpid()}".encode()) % len(doms)
    for k in range(len(doms)):
        d = doms[(start + k) % len(doms)]
        path = base / f"domain_{d}.lock"
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        return DomainLease(d, fd, path)
    raise RuntimeError(f"all {len(doms)} ROS domain ids are leased by other processes")


def ensure_domain(seed: str = "") -> DomainLease | None:
    """Lease a free domain into ``ROS_DOMAIN_ID`` unless it is set already (a script's first line).

    Keep the returned lease alive as long as the domain is in use (None when the
    variable was set: the caller chose the domain).
    """
    if os.environ.get("ROS_DOMAIN_ID", "").strip():
        return None
    lease = lease_domain(seed or "script")
    os.environ["ROS_DOMAIN_ID"] = str(lease.domain_id)
    return lease

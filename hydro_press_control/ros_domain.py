"""A ROS 2 domain of one's own on this machine, for tests, benchmarks and the demo (no rclpy).

Each process that wants an isolated DDS domain takes an exclusive, non-blocking ``fcntl`` lock on
``<tmp>/hydro_press_control_domain_<id>.lock`` and holds it (keeps the file open) for as long as it
uses the domain, so parallel runs on one machine (two checkouts, CI beside a developer) never
see each other's topics.  Discovery is kept on the machine with
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``.
"""

from __future__ import annotations

import errno
import fcntl
import os
import stat
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import IO

#: Domain ids tried, highest first: people who pick a domain by hand tend to pick small numbers.
#: With the default port mapping, ids above 101 collide with ephemeral ports on Linux; 0 is the
#: default domain that every unconfigured ROS 2 process joins.
DOMAIN_CANDIDATES = range(101, 0, -1)
LOCK_DIR = Path(tempfile.gettempdir())
LOCK_PATTERN = "hydro_press_control_domain_{}.lock"


class DomainClaimError(RuntimeError):
    """No ROS domain id could be claimed."""


def lock_path(domain_id: int) -> Path:
    """The lock file of ``domain_id``."""
    return LOCK_DIR / LOCK_PATTERN.format(domain_id)


def try_lock(domain_id: int) -> IO[str] | None:
    """Take the lock of ``domain_id`` without blocking; None if another process holds it.

    The lock file lives in the shared temporary directory (a domain is shared by every user of
    the machine), so it is opened as a file an attacker may have prepared: never through a
    symbolic link (``O_NOFOLLOW``), only if it is a regular file, and written (the holder's
    pid) only when it belongs to this user, after the lock is held.  A symbolic link, a file of
    another type or another user's file in its place counts as a domain taken.
    """
    path = lock_path(domain_id)
    flags = os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(path, flags, 0o644)
    except PermissionError:
        return None  # another user's lock file: that user may be on this domain
    except OSError as err:
        if err.errno in (errno.ELOOP, errno.EISDIR, errno.ENXIO, errno.EOPNOTSUPP):
            return None  # a symbolic link, directory, FIFO or socket: not a lock to trust
        raise DomainClaimError(f"cannot open {path}: {err}") from err
    info = os.fstat(fd)
    if not stat.S_ISREG(info.st_mode):
        os.close(fd)
        return None
    handle = os.fdopen(fd, "r+", encoding="ascii")
    try:
        fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as err:
        handle.close()
        if err.errno in (errno.EWOULDBLOCK, errno.EACCES, errno.EAGAIN):
            return None
        raise DomainClaimError(f"cannot lock {path}: {err}") from err
    if info.st_uid == os.getuid() and info.st_nlink == 1:
        handle.seek(0)
        handle.truncate()
        handle.write(f"{os.getpid()}\n")
        handle.flush()
    return handle


def claim_domain() -> tuple[int, IO[str]]:
    """A domain id no other process on this machine has claimed, and its lock (keep it open).

    Raises
    ------
    DomainClaimError
        If every candidate domain is locked by another process.
    """
    for domain_id in DOMAIN_CANDIDATES:
        handle = try_lock(domain_id)
        if handle is not None:
            return domain_id, handle
    raise DomainClaimError(
        f"every ROS domain id {DOMAIN_CANDIDATES[-1]}..{DOMAIN_CANDIDATES[0]} is locked by another"
        f" process (locks: {lock_path('*')})"  # type: ignore[arg-type]
    )


def isolated_environment(domain_id: int, base: Mapping[str, str] | None = None) -> dict[str, str]:
    """``base`` (default: this process's environment) with local discovery on ``domain_id``."""
    env = dict(os.environ if base is None else base)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env.pop("ROS_STATIC_PEERS", None)
    return env

"""An exclusive lock on a run directory, held for the life of the process.

``flock`` locks are released by the kernel when the process dies, so a
``kill -9`` never leaves a stale lock behind.
"""

from __future__ import annotations

import fcntl
import os
from pathlib import Path

from smctune.errors import RunBusyError


def is_held(run_path: str | Path) -> bool:
    """True while a process (this one included) holds ``<run>/.lock``; probing creates nothing."""
    try:
        fd = os.open(Path(run_path) / ".lock", os.O_RDONLY)
    except FileNotFoundError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    finally:
        os.close(fd)  # closing the descriptor releases a probe's lock
    return False


class RunLock:
    """Context manager: lock ``<run>/.lock`` or refuse at once."""

    def __init__(self, run_path: str | Path):
        self.path = Path(run_path) / ".lock"
        self.fd: int | None = None

    def __enter__(self):
        self.fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(self.fd)
            self.fd = None
            raise RunBusyError(
                f"{self.path.parent}: another tune process is using this run; wait for it to end"
            ) from None
        os.ftruncate(self.fd, 0)
        os.write(self.fd, f"{os.getpid()}\n".encode())
        return self

    def __exit__(self, *exc):
        if self.fd is not None:
            fcntl.flock(self.fd, fcntl.LOCK_UN)
            os.close(self.fd)
            self.fd = None

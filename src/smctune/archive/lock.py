"""An exclusive lock on a run directory, held for the life of the process.

``flock`` locks are released by the kernel when the process dies, so a
``kill -9`` never leaves a stale lock behind.
"""

from __future__ import annotations

import fcntl
import os
from pathlib import Path

from smctune.errors import RunBusyError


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

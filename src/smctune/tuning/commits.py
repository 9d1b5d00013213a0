"""Commits on a background thread: the next generation simulates while the last is written.

A generation's commit (its file, checksums, entrants file, checkpoint, log line
and manifest) runs on one writer thread, in the same order as before, one
commit at a time: :meth:`BackgroundCommits.submit` first waits for the
previous commit to finish.  So on disk nothing changes but the timing, and
a commit is always complete before the next begins.  The kernel and the
writes release the GIL, so the two overlap on a multi-core machine.

An error in a commit (a full disk, say) is raised in the generation loop at
the next :meth:`submit` or :meth:`wait`; the loop stops there, and what was
committed before it stays valid.
"""

from __future__ import annotations

import time
from concurrent.futures import Future, ThreadPoolExecutor


class BackgroundCommits:
    """One writer thread; ``busy_s`` sums the seconds its commits took."""

    def __init__(self):
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="smctune-commit")
        self._pending: Future | None = None
        self.busy_s = 0.0

    def submit(self, commit, *args) -> None:
        """Run ``commit(*args)`` on the writer thread once the previous commit is done."""
        self.wait()
        self._pending = self._pool.submit(self._timed, commit, *args)

    def _timed(self, commit, *args):
        t0 = time.perf_counter()
        try:
            commit(*args)
        finally:
            self.busy_s += time.perf_counter() - t0

    def wait(self) -> None:
        """Block until the last commit is done; re-raise its error, if any."""
        pending, self._pending = self._pending, None
        if pending is not None:
            pending.result()

    def close(self) -> None:
        """Finish the last commit and stop the thread."""
        try:
            self.wait()
        finally:
            self._pool.shutdown(wait=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

"""Detect torn or corrupt archive files and choose a safe point to resume from.

Each committed generation file's SHA-256 is appended to
``generations/SHA256SUMS`` (one ``gen sha256`` line, fsynced).  On resume,
every generation up to a checkpoint must match its recorded checksum and
have a readable parquet footer; the newest checkpoint whose generations all
verify is used, and everything after it is recomputed (deterministically, so
the rewritten files are byte-identical).  With no usable checkpoint the run
restarts from generation 0, which reproduces the same archive.
"""

from __future__ import annotations

import hashlib

import pyarrow.parquet as pq

from smctune.archive import checkpoint as ckpt_mod
from smctune.archive.rundir import RunDir
from smctune.errors import StorageError
from smctune.io import write_text

SUMS = "SHA256SUMS"


def sums_path(run: RunDir):
    """Path of the checksum list."""
    return run.generations / SUMS


def sha256(data: bytes) -> str:
    """Hex SHA-256 of ``data``."""
    return hashlib.sha256(data).hexdigest()


def record(run: RunDir, gen: int, data: bytes) -> None:
    """Append generation ``gen``'s checksum (after its file is committed).

    Not fsynced: after a power loss a missing entry only makes that
    generation fail verification, so it is recomputed.
    """
    try:
        with open(sums_path(run), "a", encoding="ascii") as fh:
            fh.write(f"{gen} {sha256(data)}\n")
    except OSError as err:
        raise StorageError(f"{sums_path(run)}: cannot write ({err.strerror})") from None


def read_sums(run: RunDir) -> dict[int, str]:
    """Recorded checksums; malformed (torn) lines are ignored, the last entry wins."""
    out: dict[int, str] = {}
    try:
        text = sums_path(run).read_text(encoding="ascii", errors="replace")
    except FileNotFoundError:
        return out
    for line in text.splitlines():
        parts = line.split()
        if len(parts) == 2 and parts[0].isdigit() and len(parts[1]) == 64:
            out[int(parts[0])] = parts[1]
    return out


def keep_sums(run: RunDir, upto: int) -> None:
    """Rewrite the checksum list with the entries of generations <= ``upto`` only."""
    sums = read_sums(run)
    lines = [f"{g} {sums[g]}\n" for g in sorted(sums) if g <= upto]
    write_text(sums_path(run), "".join(lines), durable=False)


def check_generation(run: RunDir, gen: int, sums: dict[int, str]) -> str | None:
    """None if generation ``gen``'s file is intact, else what is wrong with it."""
    path = run.generation_path(gen)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return f"{path.name} is missing"
    if gen not in sums:
        return f"{path.name} has no recorded checksum"
    if sha256(data) != sums[gen]:
        return f"{path.name} does not match its checksum (truncated or corrupt)"
    try:
        pq.ParquetFile(path).metadata  # noqa: B018 - reading the footer is the check
    except Exception as err:  # pyarrow raises several types for a bad footer
        return f"{path.name} has no valid parquet footer ({err})"
    return None


def recover(run: RunDir) -> tuple[ckpt_mod.Checkpoint | None, list[str]]:
    """The checkpoint to resume from (None: start over) and notes on what was repaired."""
    notes: list[str] = []
    sums = read_sums(run)
    for path in (run.checkpoint_path, run.previous_checkpoint_path):
        if not path.exists():
            continue
        try:
            state = ckpt_mod.loads(path.read_bytes())
        except Exception as err:  # any unreadable checkpoint: fall back to the older one
            notes.append(f"{path.name} is unusable ({err})")
            continue
        bad = next(
            (p for g in range(state.generation + 1) if (p := check_generation(run, g, sums))),
            None,
        )
        if bad is None:
            return state, notes
        notes.append(f"{path.name} (generation {state.generation}) is not usable: {bad}")
    if run.generation_files():
        notes.append("no usable checkpoint: recomputing the run from generation 0")
    return None, notes

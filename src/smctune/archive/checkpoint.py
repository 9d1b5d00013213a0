"""Checkpoints: the pickled algorithm after a committed generation.

The problem (with its scenario arrays) is rebuilt from the config on resume,
so it is detached before pickling.  The previous checkpoint is kept until the
new one is on disk, so a kill at any moment leaves at least one whole
checkpoint.
"""

from __future__ import annotations

import hashlib
import os
import pickle
from dataclasses import dataclass

from smctune.archive.rundir import RunDir
from smctune.io import write_bytes

MAGIC = b"SMCTUNE-CKPT-1\n"


@dataclass
class Checkpoint:
    """Algorithm state after generation ``generation``, plus loop state."""

    generation: int
    algorithm: object
    hv_ref: object = None


def dumps(ckpt: Checkpoint) -> bytes:
    """Serialise with a header and a SHA-256 of the payload, so corruption is detected."""
    algorithm = ckpt.algorithm
    problem = algorithm.problem
    algorithm.problem = None
    try:
        payload = pickle.dumps(ckpt, protocol=pickle.HIGHEST_PROTOCOL)
    finally:
        algorithm.problem = problem
    return MAGIC + hashlib.sha256(payload).hexdigest().encode() + b"\n" + payload


def loads(data: bytes) -> Checkpoint:
    """Inverse of :func:`dumps`; ValueError if the bytes are not a whole checkpoint."""
    if not data.startswith(MAGIC):
        raise ValueError("not a checkpoint (bad header)")
    digest, _, payload = data[len(MAGIC) :].partition(b"\n")
    if hashlib.sha256(payload).hexdigest().encode() != digest:
        raise ValueError("checksum mismatch (truncated or corrupt)")
    return pickle.loads(payload)  # noqa: S301 - our own file, checksum verified


def save(run: RunDir, ckpt: Checkpoint) -> None:
    """Write the checkpoint; the old one becomes checkpoint.prev.pkl first."""
    data = dumps(ckpt)
    if run.checkpoint_path.exists():
        os.replace(run.checkpoint_path, run.previous_checkpoint_path)
    write_bytes(run.checkpoint_path, data)

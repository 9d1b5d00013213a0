"""One run's folder, ``runs/<run-id>/``, and every file in it.

    config.toml            the config as given (for people)
    config.json            the resolved, validated config (what resume loads)
    manifest.json          versions, seed, config digest, times, status, progress
    manifest.prev.json     the manifest before its last update
    generations/gen_NNNNNN.parquet   one file per generation (the population after survival)
    generations/SHA256SUMS           checksum of each committed generation file
    entrants/gen_NNNNNN.parquet      the candidates of each generation that entered the run's
                                     best front (survivors or not)
    entrants/SHA256SUMS              checksum of each committed entrants file
    checkpoint.json         algorithm state after the last checkpointed generation
    checkpoint.prev.json    the previous checkpoint, kept until the next is on disk
    pareto.parquet         feasible non-dominated set of the final population, knee and
                           compromise marked
    pareto_all.parquet     feasible non-dominated set of every candidate the run evaluated,
                           knee and compromise marked
    sources/<role>-<file>.py  a copy of each outside source file the config loads
                           (``[plant] source``, ``[controller] source``), sha256 in the
                           manifest's ``sources``; the run loads its definitions from these
    log.txt                a line per generation

Every file except the log is written atomically (:mod:`smctune.io`).
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import platform
import shutil
import tempfile
from importlib import metadata
from pathlib import Path

from smctune import config as config_mod
from smctune import faults
from smctune.archive.lock import RunLock, is_held
from smctune.errors import RunBusyError, UserError
from smctune.files import read_text
from smctune.io import write_bytes, write_text
from smctune.registry import read_source

# 2: the plant zoo and control families (metrics energy_u, chatter_u, udot_max; g_settle).
FORMAT = 2
STAGING_MARK = ".smctune-staging"  # in a run directory still being created
FRONTS = ("final", "all")  # the final population's front, the best front of the whole run
# The packages a run's results depend on, recorded in its manifest and checked on resume.
PACKAGES = (
    "smctune",
    "numpy",
    "scipy",
    "pymoo",
    "numba",
    "llvmlite",
    "sympy",
    "pandas",
    "pyarrow",
    "pydantic",
)


def now() -> str:
    """Current UTC time, ISO 8601, seconds."""
    return _dt.datetime.now(_dt.UTC).replace(microsecond=0).isoformat()


def versions() -> dict[str, str]:
    """Python and package versions, for the manifest."""
    out = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "absent"
    return out


def version_changes(recorded: dict[str, str]) -> list[str]:
    """The recorded versions that differ from the installed ones, as ``"numpy 2.4.6 recorded,
    2.5.0 installed"``, in the manifest's order; packages the manifest does not name are left out.
    """
    installed = versions()
    return [
        f"{name} {was} recorded, {installed[name]} installed"
        for name, was in recorded.items()
        if name in installed and installed[name] != was
    ]


def remove_stale_staging(root: Path) -> list[Path]:
    """Remove the staging folders in ``root`` that a killed ``tune`` left; returns them.

    A staging folder is hidden and holds :data:`STAGING_MARK`; one whose lock
    is held belongs to a run being created right now and stays.
    """
    removed = []
    for folder in root.glob(".*"):
        if not (folder / STAGING_MARK).is_file():
            continue
        try:
            with RunLock(folder):
                shutil.rmtree(folder)
        except RunBusyError:
            continue
        except OSError:  # removed meanwhile by another process
            continue
        removed.append(folder)
    return removed


class RunDir:
    """Paths and small-file I/O of one run directory."""

    def __init__(self, path: str | Path):
        self.path = Path(path)

    # -- paths ----------------------------------------------------------------
    @property
    def manifest_path(self) -> Path:
        return self.path / "manifest.json"

    @property
    def config_path(self) -> Path:
        return self.path / "config.json"

    @property
    def generations(self) -> Path:
        return self.path / "generations"

    @property
    def checkpoint_path(self) -> Path:
        return self.path / "checkpoint.json"

    @property
    def previous_checkpoint_path(self) -> Path:
        return self.path / "checkpoint.prev.json"

    @property
    def pareto_path(self) -> Path:
        return self.path / "pareto.parquet"

    @property
    def pareto_all_path(self) -> Path:
        return self.path / "pareto_all.parquet"

    def front_path(self, front: str) -> Path:
        """``pareto.parquet`` (``final``: the final population's front) or
        ``pareto_all.parquet`` (``all``: the best front of every candidate of the run).
        """
        paths = {"final": self.pareto_path, "all": self.pareto_all_path}
        if front not in paths:
            raise UserError(f"--front: expected {' or '.join(FRONTS)} (got {front!r})")
        return paths[front]

    @property
    def entrants_dir(self) -> Path:
        return self.path / "entrants"

    def entrants_path(self, gen: int) -> Path:
        """Entrants file of generation ``gen`` (:mod:`smctune.archive.entrants_file`)."""
        return self.entrants_dir / f"gen_{gen:06d}.parquet"

    @property
    def log_path(self) -> Path:
        return self.path / "log.txt"

    def generation_path(self, gen: int) -> Path:
        """File of generation ``gen`` (0 is the initial population)."""
        return self.generations / f"gen_{gen:06d}.parquet"

    def generation_files(self) -> list[Path]:
        """Existing generation files, in order."""
        return sorted(self.generations.glob("gen_*.parquet"))

    # -- manifest ---------------------------------------------------------------
    @property
    def previous_manifest_path(self) -> Path:
        return self.path / "manifest.prev.json"

    @staticmethod
    def _parse_manifest(path: Path) -> dict:
        manifest = json.loads(read_text(path, "run manifest"))
        if not isinstance(manifest, dict) or not isinstance(manifest.get("format"), int):
            raise ValueError("not a smctune manifest (no integer 'format' key)")
        return manifest

    def created(self) -> str | None | bool:
        """The manifest's ``created`` time as written, unchecked (what picking the newest run
        needs): None if it has none, False if the manifest cannot be read.
        """
        try:
            return json.loads(self.manifest_path.read_text()).get("created")
        except (OSError, ValueError, AttributeError):
            return False

    def read_manifest(self) -> dict:
        """The manifest (or its previous copy if it is torn); one-line errors otherwise."""
        if not self.path.is_dir():
            raise UserError(f"{self.path}: no such run directory")
        if not (self.manifest_path.exists() or self.previous_manifest_path.exists()):
            raise UserError(f"{self.path}: not a run directory (no manifest.json)")
        problems = []
        for path in (self.manifest_path, self.previous_manifest_path):
            if not os.path.lexists(path):
                continue
            try:
                manifest = self._parse_manifest(path)
            except UserError as err:  # unreadable: its line names the path
                problems.append(f"{path.name}: {str(err).removeprefix(f'{path}: ')}")
                continue
            except ValueError as err:
                problems.append(f"{path.name}: {err}")
                continue
            if manifest["format"] > FORMAT:
                raise UserError(
                    f"{path}: format {manifest['format']} is newer than this "
                    f"smctune understands ({FORMAT}); upgrade smctune"
                )
            if manifest["format"] < FORMAT:
                raise UserError(
                    f"{path}: format {manifest['format']}, made by an older smctune whose "
                    f"archive lacks columns of format {FORMAT}; read it with that version, or "
                    "start a new run"
                )
            if problems:
                manifest["repaired"] = problems
            return manifest
        raise UserError(
            f"{self.manifest_path}: corrupt and no intact previous copy ({'; '.join(problems)}); "
            "cannot resume this run"
        )

    def status(self, manifest: dict) -> str:
        """The run's status now: ``manifest``'s, except that a run it says is ``running`` whose
        lock no process holds was killed before it could say so, and reads ``interrupted``.
        """
        status = manifest.get("status", "?")
        if status == "running" and not is_held(self.path):
            return "interrupted"
        return status

    def write_manifest(self, manifest: dict) -> None:
        """Atomically replace the manifest; the old one stays as manifest.prev.json."""
        manifest = {k: v for k, v in manifest.items() if k != "repaired"}
        text = json.dumps(manifest, indent=2, sort_keys=True) + "\n"
        if self.manifest_path.exists():
            faults.point("move", self.manifest_path, to=self.previous_manifest_path)
            os.replace(self.manifest_path, self.previous_manifest_path)
        write_text(self.manifest_path, text, durable=False)

    @property
    def sources(self) -> Path:
        return self.path / "sources"

    def create(
        self, config_text: str, resolved: dict, manifest: dict, sources: dict | None = None
    ) -> None:
        """Make a new run directory, atomically: it appears whole or not at all.

        It is staged in a hidden sibling folder, locked while it is written;
        a kill can leave such a folder behind, so the stale ones (unlocked)
        are removed first.
        """
        if self.path.exists():
            raise UserError(f"{self.path}: already exists; use --resume {self.path} to continue it")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        remove_stale_staging(self.path.parent)
        staging = RunDir(tempfile.mkdtemp(prefix=f".{self.path.name}.", dir=self.path.parent))
        try:
            with RunLock(staging.path):
                faults.point("create", staging.path / STAGING_MARK)
                (staging.path / STAGING_MARK).touch()
                staging.generations.mkdir()
                staging.entrants_dir.mkdir()
                for name, text in (sources or {}).items():  # name: relative to sources/
                    write_text(staging.sources / name, text)
                write_text(staging.path / "config.toml", config_text)
                write_text(
                    staging.config_path, json.dumps(resolved, indent=2, sort_keys=True) + "\n"
                )
                staging.write_manifest(manifest)
                faults.point("remove", staging.path / STAGING_MARK)
                (staging.path / STAGING_MARK).unlink()
                faults.point("move folder", staging.path, to=self.path)
                os.rename(staging.path, self.path)
        except BaseException:
            shutil.rmtree(staging.path, ignore_errors=True)
            raise

    def read_config(self, overrides=()):
        """The run's resolved config (config.json), validated, with ``--set`` overrides applied.

        The one place a run's config is read (resume, report, simulate --run).
        """
        self.read_manifest()
        try:
            data = json.loads(read_text(self.config_path, "run config"))
        except ValueError as err:
            raise UserError(f"{self.config_path}: unreadable run config ({err})") from None
        data = self.on_own_sources(data, self.read_manifest())
        cfg = config_mod.validate(data, str(self.config_path))
        if overrides:
            cfg = config_mod.validate(config_mod.apply_overrides(data, list(overrides)), "--set")
        return cfg

    def on_own_sources(self, data: dict, manifest: dict) -> dict:
        """Config ``data`` with each outside source pointing at the run's copy, checked
        against the sha256 the manifest recorded (a run never loads a file it did not copy).
        """
        data = dict(data)
        for role, entry in manifest.get("sources", {}).items():
            copy = self.path / entry["copy"]
            found = read_source(copy, f"{role} source (the run's copy)").sha256
            if found != entry["sha256"]:
                raise UserError(
                    f"{copy}: the run's copy of {entry['original']} was changed "
                    f"(sha256 {entry['sha256'][:16]} recorded, {found[:16]} now)"
                )
            data[role] = {**data[role], "source": str(copy)}
        return data

    def changed_originals(self, manifest: dict) -> list[str]:
        """One line per recorded source whose original still exists and differs from the copy."""
        lines = []
        for entry in manifest.get("sources", {}).values():
            original = Path(entry["original"])
            if not os.path.lexists(original):
                continue  # gone: the run's copy is all there is
            now_sha = read_source(original).sha256
            if now_sha != entry["sha256"]:
                lines.append(
                    f"{original}: differs from the run's copy {self.path / entry['copy']} "
                    f"(sha256 {entry['sha256']} in the run, {now_sha} now)"
                )
        return lines

    def log(self, line: str) -> None:
        """Append a line to the log (not fsynced: the log is not part of the archive)."""
        faults.point("append", self.log_path)
        with open(self.log_path, "a", encoding="utf-8") as fh:
            fh.write(f"{now()} {line}\n")

    def write_generation(self, gen: int, data: bytes) -> None:
        """Atomically write generation ``gen``'s parquet bytes."""
        write_bytes(self.generation_path(gen), data)

    def write_entrants(self, gen: int, data: bytes) -> None:
        """Atomically write generation ``gen``'s entrants parquet bytes."""
        write_bytes(self.entrants_path(gen), data)

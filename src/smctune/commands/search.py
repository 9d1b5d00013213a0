"""``tune --config FILE`` and ``tune --resume RUN``: the search, archived and resumable."""

from __future__ import annotations

import datetime as _dt
import json
import signal
import sys
from pathlib import Path

from smctune import config as config_mod
from smctune.archive.lock import RunLock
from smctune.archive.rundir import FORMAT, RunDir, now, versions
from smctune.errors import BackendLost, RunBusyError, UserError
from smctune.evaluation import make_setup
from smctune.execution import make_evaluator
from smctune.tuning.loop import run_generations
from smctune.tuning.progress import Progress, describe


def _raise_interrupt(signum, frame):
    raise KeyboardInterrupt


class _Committed:
    """After each committed generation: record it in the manifest, then report progress."""

    def __init__(self, run: RunDir, manifest: dict, progress: Progress):
        self.run, self.manifest, self.progress = run, manifest, progress

    def update(self, gen: int, stats: dict) -> None:
        self.manifest |= {"generations_done": gen, "updated": now()}
        self.run.write_manifest(self.manifest)
        self.progress.update(gen, stats)


def _new_run_path(cfg, config_file: str, run_id: str | None) -> Path:
    root = Path(cfg.archive.root)
    if run_id:
        return root / run_id
    stamp = _dt.datetime.now(_dt.UTC).strftime("%Y%m%d-%H%M%S")
    base = f"{stamp}-{Path(config_file).stem}"
    path, k = root / base, 1
    while path.exists():
        k += 1
        path = root / f"{base}-{k}"
    return path


def start_run(args) -> tuple[RunDir, config_mod.Config, int]:
    """Create a new run directory from ``--config``."""
    cfg = config_mod.load(args.config, args.set)
    target = args.generations if args.generations is not None else cfg.algorithm.generations
    run = RunDir(_new_run_path(cfg, args.config, args.run_id))
    manifest = {
        "format": FORMAT,
        "run_id": run.path.name,
        "config_file": str(args.config),
        "overrides": list(args.set),
        "config_digest": cfg.digest(),
        "seed": cfg.algorithm.seed,
        "created": now(),
        "status": "created",
        "generations_done": -1,
        "generations_target": target,
        "versions": versions(),
    }
    run.create(Path(args.config).read_text(), cfg.model_dump(mode="json"), manifest)
    return run, cfg, target


def open_run(args) -> tuple[RunDir, config_mod.Config, int]:
    """Open ``--resume RUN`` and check that its config still matches the manifest."""
    fixed = [item for item in args.set if not item.startswith("execution.")]
    if fixed:
        raise UserError(
            f"--set {fixed[0]}: a resumed run keeps its config; only execution.* may change"
        )
    run = RunDir(args.resume)
    manifest = run.read_manifest()
    try:
        data = json.loads(run.config_path.read_text())
    except (OSError, ValueError) as err:
        raise UserError(f"{run.config_path}: unreadable config ({err})") from None
    cfg = config_mod.validate(data, str(run.config_path))
    if args.set:
        data = config_mod.apply_overrides(data, args.set)
        cfg = config_mod.validate(data, "--set")
    if cfg.digest() != manifest.get("config_digest"):
        raise RunBusyError(
            f"{run.config_path}: config no longer matches the manifest's digest; "
            "refusing to resume (start a new run for a changed config)"
        )
    target = args.generations if args.generations is not None else manifest["generations_target"]
    return run, cfg, target


def run_search(args) -> int:
    """Run or resume a search; returns the exit code."""
    run, cfg, target = open_run(args) if args.resume else start_run(args)
    if target < 0:
        raise UserError(f"--generations must be >= 0 (got {target})")
    with RunLock(run.path):
        manifest = run.read_manifest()
        done = manifest["generations_done"]
        if args.resume and done >= target and manifest["status"] == "complete":
            print(f"{run.path}: already complete ({done} generations); nothing to do")
            return 0
        manifest |= {"status": "running", "generations_target": target, "started": now()}
        run.write_manifest(manifest)
        run.log(f"start: target {target} generations, from {done + 1}")
        setup = make_setup(cfg)
        objectives = list(setup.objectives)
        progress = Progress(done + 1, target, objectives, quiet=args.quiet)
        previous = signal.signal(signal.SIGTERM, _raise_interrupt)
        try:
            with make_evaluator(cfg, setup) as evaluator:
                stats = run_generations(
                    cfg, setup, run, target, _Committed(run, manifest, progress), evaluator
                )
        except (KeyboardInterrupt, BackendLost) as stop:
            progress.close()
            manifest |= {"status": "interrupted", "updated": now()}
            run.write_manifest(manifest)
            done = manifest["generations_done"]
            why = "interrupted" if isinstance(stop, KeyboardInterrupt) else f"stopped: {stop}"
            run.log(f"{why} after generation {done}")
            print(
                f"\ntune: {why}; generations 0..{done} are committed; "
                f"resume with: tune --resume {run.path}",
                file=sys.stderr,
            )
            return 130 if isinstance(stop, KeyboardInterrupt) else stop.exit_code
        finally:
            signal.signal(signal.SIGTERM, previous)
        progress.close()
        manifest |= {"status": "complete", "generations_done": target, "ended": now()}
        run.write_manifest(manifest)
        run.log("complete")
    if not args.quiet:
        print(f"{run.path}: {target} generations, {describe(stats, objectives)}")
        print(f"pareto set: {run.pareto_path}")
    return 0

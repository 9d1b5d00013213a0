"""Pick a member of a run's Pareto set: ``knee``, ``compromise`` or a row index."""

from __future__ import annotations

import json

import pandas as pd

from smctune import config as config_mod
from smctune.archive.rundir import RunDir
from smctune.controller import gain_names
from smctune.errors import UserError


def load_pareto(run_path) -> tuple[config_mod.Config, pd.DataFrame]:
    """The validated config and the Pareto set of a finished run."""
    run = RunDir(run_path)
    run.read_manifest()
    cfg = config_mod.validate(json.loads(run.config_path.read_text()), str(run.config_path))
    if not run.pareto_path.exists():
        raise UserError(f"{run.path}: no pareto.parquet yet (resume the run to finish it)")
    return cfg, pd.read_parquet(run.pareto_path)


def pick_row(front: pd.DataFrame, pick: str, source: str) -> int:
    """Row index of ``pick`` in a Pareto frame."""
    if front.empty:
        raise UserError(f"{source}: the Pareto set is empty (no feasible candidate was found)")
    if pick in ("knee", "compromise"):
        return int(front.index[front[pick]][0])
    try:
        index = int(pick)
    except ValueError:
        message = f"--pick: expected knee, compromise or a row index (got {pick!r})"
        raise UserError(message) from None
    if not 0 <= index < len(front):
        raise UserError(f"--pick {index}: the Pareto set has rows 0..{len(front) - 1}")
    return index


def load_pick(run_path, pick: str, overrides: list[str]):
    """Config (with overrides) and a one-row gain table for ``tune simulate --run``."""
    cfg, front = load_pareto(run_path)
    if overrides:
        cfg = config_mod.validate(
            config_mod.apply_overrides(cfg.model_dump(mode="json"), overrides), "--set"
        )
    row = pick_row(front, pick, str(run_path))
    names = gain_names(cfg.n)
    label = pick if pick in ("knee", "compromise") else f"pareto[{row}]"
    return cfg, pd.DataFrame([front.loc[row, names].to_numpy(float)], columns=names, index=[label])

"""Population <-> generation table.

A generation file holds everything about each member of the population after
survival, so it is also the state the algorithm resumes from:
:func:`population_from_frame` inverts :func:`generation_columns` exactly
(float64 columns round-trip through parquet bit for bit).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from pymoo.core.population import Population

from smctune import status as st
from smctune.objectives import CONSTRAINTS

ROW = "row"  # individual attribute: [candidate columns..., t_fail, status, born]
MIXED_ORIGIN = "crossover+mutation"  # pymoo's textbook mating does both to every child


def attach_results(pop, results: dict, columns: list[str], gen: int) -> None:
    """Store per-candidate results on freshly evaluated individuals, as one array each."""
    parts = [np.asarray(results[c], dtype=float) for c in columns]
    parts += [np.asarray(results["t_fail"], float), np.asarray(results["status"], float)]
    parts.append(np.full(len(pop), float(gen)))
    pop.set(ROW, np.column_stack(parts))


def generation_columns(pop, gen: int, space, columns: list[str]) -> dict[str, np.ndarray]:
    """One entry per column, one row per individual of ``pop``.

    The variables appear in their own units under their names, and log-scaled
    ones also as searched (``log10_<name>``), which is what a resume reads.

    ``rank`` is the non-dominated rank among feasible members (0 = first front)
    and -1 for infeasible ones, which rank by their violation ``cv`` instead;
    ``crowding`` is NaN for them.
    """
    X, G, CV, rows, origin, rank, crowd = pop.get("X", "G", "CV", ROW, "origin", "rank", "crowding")
    rows = np.stack(rows)
    n = len(pop)
    cv = CV[:, 0].astype(float)
    feasible = cv <= 0
    out = {
        "generation": np.full(n, gen, np.int32),
        "individual": np.arange(n, dtype=np.int32),
        "born": rows[:, -1].astype(np.int32),
        "origin": np.array([o if isinstance(o, str) else MIXED_ORIGIN for o in origin], object),
    }
    gains = space.to_gains(X.astype(float))
    out |= {name: gains[:, j] for j, name in enumerate(space.names)}
    out |= {
        name: X[:, j].astype(float)
        for j, (name, log) in enumerate(zip(space.search_names, space.log, strict=True))
        if log
    }
    out |= {name: rows[:, j] for j, name in enumerate(columns)}
    out |= {name: G[:, j].astype(float) for j, name in enumerate(CONSTRAINTS)}
    out["cv"] = cv
    out["feasible"] = feasible
    out["status"] = st.names(rows[:, -2].astype(np.int64))
    out["t_fail"] = rows[:, -3]
    rank = np.array([-1 if r is None else r for r in rank], dtype=np.int32)
    crowd = np.array([np.nan if c is None else c for c in crowd], dtype=float)
    out["rank"] = np.where(feasible, rank, -1).astype(np.int32)
    out["crowding"] = np.where(feasible, crowd, np.nan)
    return out


def population_from_frame(
    frame: pd.DataFrame, space, columns: list[str], objectives: list[str]
) -> Population:
    """Rebuild the population of a generation file, attributes included."""
    codes = {name: i for i, name in enumerate(st.NAMES)}
    status = frame["status"].map(codes).to_numpy(float)
    rows = np.column_stack(
        [frame[c].to_numpy(float) for c in columns]
        + [frame["t_fail"].to_numpy(float), status, frame["born"].to_numpy(float)]
    )
    feasible = frame["feasible"].to_numpy(bool)
    rank = frame["rank"].to_numpy()
    crowd = frame["crowding"].to_numpy(float)
    pop = Population.new(
        "X", frame[space.search_names].to_numpy(float),
        "F", frame[objectives].to_numpy(float),
        "G", frame[list(CONSTRAINTS)].to_numpy(float),
        "H", np.zeros((len(frame), 0)),
        "CV", frame[["cv"]].to_numpy(float),
    )  # fmt: skip
    pop.set(ROW, rows)
    pop.set("origin", [None if o == MIXED_ORIGIN else o for o in frame["origin"]])
    pop.set("rank", [int(r) if f else None for r, f in zip(rank, feasible, strict=True)])
    pop.set("crowding", [float(c) if f else None for c, f in zip(crowd, feasible, strict=True)])
    return pop

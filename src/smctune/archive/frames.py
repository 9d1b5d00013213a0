"""Population <-> table: the rows of a generation file."""

from __future__ import annotations

import numpy as np
import pandas as pd

from smctune import status as st
from smctune.tuning.problem import CONSTRAINTS

BORN = "born"  # individual attribute: the generation that evaluated it


def attach_results(pop, results: dict, gen: int) -> None:
    """Store per-candidate result columns on freshly evaluated individuals."""
    for name, values in results.items():
        pop.set(name, np.asarray(values))
    pop.set(BORN, gen)


def generation_frame(pop, gen: int, gain_names: list[str], metric_names: list[str]) -> pd.DataFrame:
    """One row per individual of ``pop``: gains, constraints, metrics, status, rank, crowding.

    ``rank`` is the non-dominated rank among feasible members (0 = first front)
    and -1 for infeasible ones, which rank by their violation ``cv`` instead;
    ``crowding`` is NaN for them.
    """
    X = pop.get("X")
    G = pop.get("G")
    cv = pop.get("CV")[:, 0]
    feasible = cv <= 0
    frame = pd.DataFrame(
        {
            "generation": np.full(len(pop), gen, np.int32),
            "individual": np.arange(len(pop), dtype=np.int32),
        }
    )
    frame["born"] = np.asarray(pop.get(BORN), dtype=np.int32)
    frame["origin"] = [o if isinstance(o, str) else "crossover+mutation" for o in pop.get("origin")]
    for j, name in enumerate(gain_names):
        frame[name] = X[:, j]
    for name in metric_names:
        frame[name] = np.asarray(pop.get(name), dtype=float)
    for j, name in enumerate(CONSTRAINTS):
        frame[name] = G[:, j]
    frame["cv"] = cv
    frame["feasible"] = feasible
    frame["status"] = st.names(np.asarray(pop.get("status"), dtype=np.int64))
    frame["t_fail"] = np.asarray(pop.get("t_fail"), dtype=float)
    rank = np.array([r if r is not None else -1 for r in pop.get("rank")], dtype=np.int64)
    crowd = np.array([c if c is not None else np.nan for c in pop.get("crowding")], dtype=float)
    frame["rank"] = np.where(feasible, rank, -1).astype(np.int32)
    frame["crowding"] = np.where(feasible, crowd, np.nan)
    return frame

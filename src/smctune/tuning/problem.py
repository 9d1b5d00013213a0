"""The vectorised pymoo problem: one batched simulation per generation.

Decision variables: c1..c2n, lam, k, xi, beta within ``[search.bounds]``.
Objectives: the ITAE metrics of ``[objectives]`` (minimised).
Inequality constraints (G <= 0 is feasible), see docs/algorithm.md:

- ``g_itau``, ``g_umax``: relative excess itau / itau_max - 1 (and umax alike)
  while within bounds; an excess v > 0 is squashed to v / (2 (1 + v)) < 1/2,
  so that any surviving candidate has a total violation below 1;
- ``g_stability``: 0 if every scenario survives, else 1 + (T - t_fail) / T,
  in [1, 2]: longer survival is better, so the search climbs toward stability.
  A failed candidate's effort constraints are not counted (its integrals
  cover only [0, t_fail]).
"""

from __future__ import annotations

import numpy as np
from pymoo.core.problem import Problem

from smctune import status as st
from smctune.evaluation import Setup, evaluate

CONSTRAINTS = ("g_itau", "g_umax", "g_stability")


def squash(excess: np.ndarray) -> np.ndarray:
    """Relative constraint value: itself when <= 0, else v / (2 (1 + v)) in (0, 1/2)."""
    with np.errstate(invalid="ignore", over="ignore"):
        over = np.where(np.isfinite(excess), excess / (2.0 * (1.0 + excess)), 0.5)
    return np.where(excess <= 0, excess, over)


def constraint_values(res: dict, itau_max: float, umax_max: float, t_final: float) -> np.ndarray:
    """G (P, 3) from per-candidate results, in :data:`CONSTRAINTS` order."""
    failed = res["status"] != st.OK
    g_itau = np.where(failed, 0.0, squash(res["itau"] / itau_max - 1.0))
    g_umax = np.where(failed, 0.0, squash(res["umax"] / umax_max - 1.0))
    survival = np.where(failed, 1.0 + (t_final - np.nan_to_num(res["t_fail"])) / t_final, 0.0)
    return np.column_stack([g_itau, g_umax, survival])


class TuningProblem(Problem):
    """Adaptive-SMC gain tuning as a pymoo problem.

    ``evaluator`` maps gains (P, n_var) to per-candidate result columns; it
    defaults to the local engine of ``setup``.  The last results are kept in
    ``last_results`` for the archive.
    """

    def __init__(self, setup: Setup, bounds, itau_max: float, umax_max: float, evaluator=None):
        lo, hi = bounds
        super().__init__(
            n_var=len(lo), n_obj=len(setup.objectives), n_ieq_constr=len(CONSTRAINTS),
            xl=np.asarray(lo), xu=np.asarray(hi), vtype=float,
        )
        self.setup = setup
        self.itau_max = itau_max
        self.umax_max = umax_max
        self.evaluator = evaluator or (lambda X: evaluate(setup, X))
        self.last_results: dict | None = None

    def _evaluate(self, X, out, *args, **kwargs):
        res = self.evaluator(np.asarray(X, dtype=float))
        self.last_results = res
        out["F"] = np.column_stack([res[name] for name in self.setup.objectives])
        out["G"] = constraint_values(
            res, self.itau_max, self.umax_max, self.setup.scenarios.t_final
        )

    def __getstate__(self):  # the problem is rebuilt from the config, never pickled with data
        raise TypeError("TuningProblem is rebuilt from the config; do not pickle it")

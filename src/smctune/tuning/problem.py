"""The vectorised pymoo problem: one batched simulation per generation.

Decision variables: c1..c2n, lam, k, xi, beta within ``[search.bounds]``.
Objectives: the ITAE metrics of ``[objectives]`` (minimised).
Inequality constraints (G <= 0 is feasible), see docs/algorithm.md:

- ``g_itau``, ``g_umax``, ``g_final``: relative excess itau / itau_max - 1
  (umax and final_error alike) while within bounds;
- ``g_zero``: zero_dyn_max_re + zero_dynamics_margin (1/s): the linearised
  sliding dynamics must be stable with that margin;
- an excess v > 0 of these is squashed to v / (4 (1 + v)) < 1/4, so that any
  surviving candidate has a total violation below 1.  ``g_final`` and
  ``g_zero`` are 0 when their bound is unset;
- ``g_stability``: 0 if every scenario survives, else 1 + (T - t_fail) / T,
  in [1, 2]: longer survival is better, so the search climbs toward stability.
  A failed candidate's effort constraints are not counted (its integrals
  cover only [0, t_fail]).
"""

from __future__ import annotations

import numpy as np
from pymoo.core.problem import Problem

from smctune import status as st
from smctune.evaluation import Setup, candidate_results, evaluate

CONSTRAINTS = ("g_itau", "g_umax", "g_final", "g_zero", "g_stability")
SOFT = 4  # constraints on surviving candidates, each squashed below 1 / SOFT


def squash(excess: np.ndarray) -> np.ndarray:
    """Relative constraint value: itself when <= 0, else v / (SOFT (1 + v)) in (0, 1/SOFT)."""
    excess = np.asarray(excess, dtype=float)
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        over = np.where(np.isfinite(excess), excess / (SOFT * (1.0 + excess)), 1.0 / SOFT)
    return np.where(excess <= 0, excess, over)


def constraint_values(res: dict, bounds: dict, t_final: float) -> np.ndarray:
    """G (P, 5) from per-candidate results, in :data:`CONSTRAINTS` order.

    ``bounds`` maps ``itau``, ``umax`` and ``final_error`` to their upper
    bounds and ``zero_dynamics_margin`` to the required stability margin (1/s);
    ``final_error`` and ``zero_dynamics_margin`` may be None: no constraint.
    """
    failed = res["status"] != st.OK
    cols = []
    for name in ("itau", "umax", "final_error"):
        bound = bounds.get(name)
        if bound is None:
            cols.append(np.zeros(len(failed)))
            continue
        cols.append(np.where(failed, 0.0, squash(res[name] / bound - 1.0)))
    margin = bounds.get("zero_dynamics_margin")
    if margin is None:
        cols.append(np.zeros(len(failed)))
    else:
        excess = np.nan_to_num(res["zero_dyn_max_re"], nan=np.inf) + margin
        cols.append(np.where(failed, 0.0, squash(excess)))
    survival = np.where(failed, 1.0 + (t_final - np.nan_to_num(res["t_fail"])) / t_final, 0.0)
    return np.column_stack([*cols, survival])


class TuningProblem(Problem):
    """Adaptive-SMC gain tuning as a pymoo problem.

    ``evaluator`` maps gains (P, n_var) to per-candidate result columns; it
    defaults to the local engine of ``setup``.  The last results are kept in
    ``last_results`` for the archive.
    """

    def __init__(self, setup: Setup, bounds, limits: dict, evaluator=None):
        lo, hi = bounds
        super().__init__(
            n_var=len(lo),
            n_obj=len(setup.objectives),
            n_ieq_constr=len(CONSTRAINTS),
            xl=np.asarray(lo),
            xu=np.asarray(hi),
            vtype=float,
        )
        self.setup = setup
        self.limits = dict(limits)
        self.evaluator = evaluator or (lambda X: evaluate(setup, X))
        self.last_results: dict | None = None

    def _evaluate(self, X, out, *args, **kwargs):
        X = np.asarray(X, dtype=float)
        res = candidate_results(self.setup, X, self.evaluator(X))
        self.last_results = res
        out["F"] = np.column_stack([res[name] for name in self.setup.objectives])
        out["G"] = constraint_values(res, self.limits, self.setup.scenarios.t_final)

    def __getstate__(self):  # the problem is rebuilt from the config, never pickled with data
        raise TypeError("TuningProblem is rebuilt from the config; do not pickle it")

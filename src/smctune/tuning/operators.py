"""Table 1 semantics on pymoo's classes (MATLAB gamultiobj, a controlled-elitist NSGA-II).

- :class:`FractionMating`: ``crossover_fraction`` of the children come from
  crossover alone, the rest from mutation alone (pymoo's textbook mating
  mutates every crossover child).
- :class:`ParetoFractionSurvival`: rank-and-crowding survival that keeps at
  most ``ceil(pareto_fraction * P)`` members of the first non-dominated
  front while lower fronts can fill the population.

Every operator draws only from the ``random_state`` that pymoo passes in.
"""

from __future__ import annotations

import math

import numpy as np
from pymoo.core.infill import InfillCriterion
from pymoo.core.population import Population
from pymoo.core.survival import Survival
from pymoo.operators.survival.rank_and_crowding.metrics import get_crowding_function
from pymoo.util.nds.non_dominated_sorting import NonDominatedSorting
from pymoo.util.randomized_argsort import randomized_argsort

ORIGIN = "origin"  # individual attribute: "sampling", "crossover" or "mutation"


def crossover_count(n_offsprings: int, fraction: float) -> int:
    """Children made by crossover in a brood of ``n_offsprings``."""
    return int(round(fraction * n_offsprings))


class FractionMating(InfillCriterion):
    """Children from crossover alone (a fraction) or from mutation alone (the rest)."""

    def __init__(self, selection, crossover, mutation, crossover_fraction: float, **kwargs):
        super().__init__(**kwargs)
        self.selection = selection
        self.crossover = crossover
        self.mutation = mutation
        self.crossover_fraction = crossover_fraction

    def _do(self, problem, pop, n_offsprings, random_state=None, **kwargs):
        n_cross = crossover_count(n_offsprings, self.crossover_fraction)
        n_mut = n_offsprings - n_cross
        parts = []
        if n_cross:
            n_matings = math.ceil(n_cross / self.crossover.n_offsprings)
            parents = self.selection(
                problem,
                pop,
                n_matings,
                n_parents=self.crossover.n_parents,
                random_state=random_state,
                **kwargs,
            )
            off = self.crossover(problem, parents, random_state=random_state, **kwargs)[:n_cross]
            off.set(ORIGIN, "crossover")
            parts.append(off)
        if n_mut:
            chosen = self.selection(
                problem,
                pop,
                n_mut,
                n_parents=1,
                to_pop=False,
                random_state=random_state,
                **kwargs,
            )[:, 0]
            off = Population.new("X", pop[chosen].get("X").copy())
            off = self.mutation(problem, off, random_state=random_state, **kwargs)
            off.set(ORIGIN, "mutation")
            parts.append(off)
        return Population.merge(*parts) if len(parts) > 1 else parts[0]


class ParetoFractionSurvival(Survival):
    """Rank-and-crowding survival with the first front capped at a fraction of P.

    Feasible members are ranked by non-dominated sorting; the first front
    contributes at most ``ceil(pareto_fraction * n_survive)`` members (the
    least crowded), later fronts fill the rest in rank order, and only if they
    cannot, more first-front members are taken.  Infeasible members follow by
    constraint violation, as in pymoo.
    """

    def __init__(self, pareto_fraction: float, crowding_func: str = "cd"):
        super().__init__(filter_infeasible=True)
        self.pareto_fraction = pareto_fraction
        self.nds = NonDominatedSorting()
        self.crowding = get_crowding_function(crowding_func)

    def _by_crowding(self, F, front, keep, random_state):
        """Indices into ``front`` of the ``keep`` least crowded members, and all crowdings."""
        n_remove = len(front) - keep
        cd = self.crowding.do(F[front], n_remove=max(n_remove, 0))
        if n_remove <= 0:
            return np.arange(len(front)), cd
        order = randomized_argsort(
            cd, order="descending", method="numpy", random_state=random_state
        )
        return order[:keep], cd

    def _do(self, problem, pop, *args, n_survive=None, random_state=None, **kwargs):
        F = pop.get("F").astype(float, copy=False)
        fronts = self.nds.do(F)
        cap = min(len(fronts[0]), math.ceil(self.pareto_fraction * n_survive))
        rest = sum(len(f) for f in fronts[1:])
        first_keep = max(cap, n_survive - rest)  # fill from front 1 only if the rest cannot

        survivors = []
        for k, front in enumerate(fronts):
            room = first_keep if k == 0 else n_survive - len(survivors)
            room = min(room, n_survive - len(survivors))
            if room <= 0:
                break
            keep, cd = self._by_crowding(F, front, min(room, len(front)), random_state)
            for j, i in enumerate(front):
                pop[i].set("rank", k)
                pop[i].set("crowding", cd[j])
            survivors.extend(front[keep])
        return pop[survivors]

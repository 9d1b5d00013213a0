"""MATLAB's gamultiobj on pymoo: trimming quotas, tournament and spread (docs/algorithm.md).

- :func:`rank_quotas` and :class:`TrimSurvival`: the extended population
  (parents and children) is trimmed to P members by giving each rank its own
  quota: the first rank at most ``ceil(pareto_fraction * P)``, the others a
  share that falls geometrically with rank (ratio 0.8), a rank that cannot fill
  its quota passing the rest to the next ranks; then the quotas are topped up
  from the last rank backwards until the population is overfull, and the
  overflow is cut from the worst rank, least crowded first.  Within a rank the
  least crowded members are kept (largest crowding distance).
- :class:`RankTournament`: binary tournament with replacement, by rank, then
  crowding distance.
- :func:`spread` and :class:`SearchState`: the spread of the first front, which
  the adaptive mutation and the optional stall test read.

Ranks and crowding distances are :mod:`smctune.tuning.ranking`'s.  Nothing
here draws random numbers except the tournament, from the generator passed in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from pymoo.core.selection import Selection
from pymoo.core.survival import Survival

from smctune.tuning.ranking import crowding, infeasible_ranks, rank_and_crowding

QUOTA_RATIO = 0.8  # geometric decrease of the quota from one rank to the next
TOP_UP = 0.10  # first relative increase of a quota in the top-up; it decays by 0.95 a step
TOP_UP_DECAY = 0.95
STEP_MIN = math.sqrt(np.finfo(float).eps)  # adaptive mutation's smallest step
STALL_WEIGHT = 0.5  # weight of a spread change one generation older than the next


def rank_quotas(available: np.ndarray, n_parents: int, pareto_fraction: float) -> np.ndarray:
    """Members (K,) to retain of each of the K ranks present, ``available`` (K,) of each.

    The quotas sum to more than ``n_parents`` whenever the ranks hold more
    members than that; the overflow is cut afterwards (:meth:`TrimSurvival.trim`).
    """
    available = np.asarray(available, dtype=np.int64)
    n_ranks = len(available)
    retain = np.zeros(n_ranks, dtype=np.int64)
    retain[0] = min(math.ceil(n_parents * pareto_fraction), available[0])
    share = (1 - QUOTA_RATIO) / (1 - QUOTA_RATIO**n_ranks) if n_ranks > 1 else 1.0
    carry = 0
    for i in range(1, n_ranks):
        allowed = math.ceil(n_parents * QUOTA_RATIO**i * share) + carry
        retain[i] = min(allowed, available[i])
        if allowed > available[i]:  # what a short rank cannot take goes on to the next ones
            carry = allowed - available[i]
    if available.sum() <= n_parents:
        return available.copy()
    front, increase, stuck = n_ranks - 1, TOP_UP, 0
    while retain.sum() <= n_parents:
        if retain[front] < available[front]:
            grown = math.ceil(retain[front] * (1 + increase))
            if stuck >= n_ranks:  # only empty quotas have room, and a ratio cannot grow them
                grown = retain[front] + 1
            stuck = 0 if grown > retain[front] else stuck + 1
            retain[front] = min(available[front], grown)
            increase *= TOP_UP_DECAY
        else:
            stuck += 1
        if front == 0:
            front, increase = n_ranks - 1, TOP_UP
        else:
            front -= 1
    return retain


def trim(rank: np.ndarray, distance: np.ndarray, n_parents: int, pareto_fraction: float):
    """Indices of the ``n_parents`` members kept, in population order.

    ``rank`` (n,) and crowding ``distance`` (n,) are those of the extended
    population; ties keep the earlier member.
    """
    _, inverse = np.unique(rank, return_inverse=True)
    counts = np.bincount(inverse)
    quotas = rank_quotas(counts, n_parents, pareto_fraction)
    order = np.lexsort((-distance, inverse))  # by rank, then least crowded; ties by index
    level = inverse[order]
    place = np.arange(len(rank)) - (np.cumsum(counts) - counts)[level]  # within its rank
    keep = np.zeros(len(rank), dtype=bool)
    keep[order[place < quotas[level]]] = True
    kept = np.flatnonzero(keep)
    if len(kept) > n_parents:  # the top-up overshoots: cut the worst rank, least crowded
        order = np.lexsort((-distance[kept], rank[kept]))
        kept = np.sort(kept[order[:n_parents]])
    return kept


def spread(F: np.ndarray, previous_extremes: np.ndarray | None) -> float:
    """The spread (gamultiobj's) of a first front F (n, m): smaller is a steadier, more even front.

    spread = (mu + sigma) / (mu + Q d): sigma and d are the standard deviation
    and mean of the finite crowding distances of the front, Q their count, mu
    the summed distance (objective space) that the best member of each
    objective moved since ``previous_extremes`` (m, m; none: mu = 0).
    """
    distance = crowding(F)
    finite = distance[np.isfinite(distance)]
    q = len(finite)
    sigma = float(np.std(finite, ddof=1)) if q > 1 else 0.0
    d = float(finite.mean()) if q else 0.0
    mu = 0.0
    if previous_extremes is not None:
        mu = float(np.linalg.norm(extremes(F) - previous_extremes, axis=1).sum())
    denominator = mu + q * d
    return (mu + sigma) / denominator if denominator > 0 else 0.0


def extremes(F: np.ndarray) -> np.ndarray:
    """Rows (m, m) of F (n, m) best in each objective (the first of equals)."""
    return F[np.argmin(F, axis=0)]


@dataclass
class SearchState:
    """What gamultiobj carries from generation to generation besides its population.

    ``spreads`` holds the spread of the last ``keep`` generations' first fronts
    (NaN with no feasible member; the step rule needs two, the stall test its
    window and one more), ``extremes`` the last front's best member per
    objective, and ``step`` the adaptive mutation's step size, a fraction of
    each variable's range.  Stored in the checkpoint so that a resumed run
    continues exactly.
    """

    spreads: list = field(default_factory=list)
    extremes: list | None = None
    step: float = 1.0
    keep: int = 2
    generations: int = 0  # observed so far

    def observe(self, F: np.ndarray, front: np.ndarray) -> None:
        """Record generation's first front ``front`` (indices into F (n, m))."""
        if len(front) == 0:
            self.spreads.append(math.nan)
        else:
            previous = None if self.extremes is None else np.asarray(self.extremes)
            self.spreads.append(spread(F[front], previous))
            self.extremes = extremes(F[front]).tolist()
        del self.spreads[: -self.keep]
        self.generations += 1
        self._adapt_step()

    def _adapt_step(self) -> None:
        """Larger steps after a generation whose spread fell (an improvement), else smaller."""
        if self.generations <= 2:
            self.step = 1.0
        elif self.spreads[-1] < self.spreads[-2]:
            self.step = min(1.0, self.step * 4)
        else:
            self.step = max(STEP_MIN, self.step / 4)

    def stalled(self, generations: int | None, tolerance: float) -> bool:
        """The spread's weighted mean relative change over ``generations`` is below
        ``tolerance`` and the last spread does not exceed their mean (never, with
        ``generations`` None: no stall test).
        """
        if generations is None:
            return False
        window = np.asarray(self.spreads[-(generations + 1) :], dtype=float)
        if len(window) < generations + 1 or not np.isfinite(window).all():
            return False
        change = np.abs(np.diff(window)) / (1 + np.abs(window[:-1]))
        weights = STALL_WEIGHT ** np.arange(generations)[::-1]  # the newest change weighs 1
        mean_change = float((weights * change).sum() / weights.sum())
        return mean_change < tolerance and window[-1] <= window[1:].mean()

    def restore(self, saved: dict) -> None:
        """Continue from :meth:`as_dict`'s ``saved`` (in place: the operators share this state)."""
        self.spreads = list(saved["spreads"])
        self.extremes = saved["extremes"]
        self.step = saved["step"]
        self.generations = saved["generations"]

    def as_dict(self) -> dict:
        """A JSON-able copy (NaN and inf survive Python's json)."""
        return {
            "spreads": list(self.spreads),
            "extremes": self.extremes,
            "step": self.step,
            "generations": self.generations,
        }


def population_arrays(pop) -> tuple[np.ndarray, np.ndarray]:
    """Objectives F (n, m) and total violations cv (n,) of a pymoo population."""
    F = pop.get("F").astype(float, copy=False)
    cv = pop.get("CV")
    cv = np.zeros(len(F)) if cv is None or cv.size == 0 else cv[:, 0].astype(float)
    return F, np.maximum(cv, 0.0)


def survive(F: np.ndarray, cv: np.ndarray, n_survive: int, pareto_fraction: float, state):
    """The survival of gamultiobj: of the members F (n, m) with violations cv (n,) (≥ 0).

    Returns the indices kept (in population order; all of them when
    ``n_survive`` ≥ n) with their ranks and crowding distances, and records
    their first front in ``state`` (:meth:`SearchState.observe`).
    """
    rank, distance = rank_and_crowding(F, cv)
    kept = np.arange(len(F))
    if n_survive < len(F):
        kept = trim(rank, distance, n_survive, pareto_fraction)
        F, cv, rank, distance = F[kept], cv[kept], rank[kept], distance[kept]
    state.observe(F, np.flatnonzero((rank == 0) & (cv <= 0)))
    return kept, rank, distance


class TrimSurvival(Survival):
    """gamultiobj's survival (:func:`survive`) on pymoo's population objects.

    Sets the attributes ``rank`` and ``crowding`` of the survivors.
    """

    def __init__(self, pareto_fraction: float, state: SearchState):
        super().__init__(filter_infeasible=False)
        self.pareto_fraction = pareto_fraction
        self.state = state

    def _do(self, problem, pop, *args, n_survive=None, **kwargs):
        F, cv = population_arrays(pop)
        kept, rank, distance = survive(F, cv, n_survive, self.pareto_fraction, self.state)
        pop = pop[kept] if len(kept) < len(pop) else pop
        pop.set("rank", rank)
        pop.set("crowding", distance)
        return pop


def tournament_keys(cv: np.ndarray, rank: np.ndarray, crowding: np.ndarray):
    """Rank (n,) and crowding (n,) for the tournament, from what a generation file restores.

    Feasible members (cv ≤ 0) keep their ``rank`` and ``crowding``; infeasible
    ones rank after all of them by violation, with infinite crowding
    (:mod:`smctune.tuning.ranking`), whatever their entries hold.
    """
    feasible = cv <= 0
    keys = np.zeros(len(cv), dtype=np.int64)
    distance = np.full(len(cv), np.inf)
    if feasible.any():
        keys[feasible] = np.asarray(rank, dtype=np.int64)[feasible]
        distance[feasible] = np.asarray(crowding, dtype=float)[feasible]
    top = keys[feasible].max() + 1 if feasible.any() else 0
    if (~feasible).any():
        keys[~feasible] = infeasible_ranks(cv[~feasible], top)
    return keys, distance


def tournament(rank, distance, n_select: int, n_parents: int, random_state) -> np.ndarray:
    """Winners (n_select, n_parents) of binary tournaments with replacement: the lower
    rank wins, then the larger crowding distance, then the first drawn.
    """
    players = random_state.integers(0, len(rank), size=(n_select * n_parents, 2))
    a, b = players[:, 0], players[:, 1]
    b_wins = (rank[b] < rank[a]) | ((rank[b] == rank[a]) & (distance[b] > distance[a]))
    return np.where(b_wins, b, a).reshape(n_select, n_parents)


def _object_keys(pop) -> tuple[np.ndarray, np.ndarray]:
    """:func:`tournament_keys` of a pymoo population (rank and crowding None where unset)."""
    F, cv = population_arrays(pop)
    ranks = [-1 if r is None else r for r in pop.get("rank")]
    crowd = [np.nan if c is None else c for c in pop.get("crowding")]
    return tournament_keys(cv, np.asarray(ranks), np.asarray(crowd, dtype=float))


class RankTournament(Selection):
    """:func:`tournament` on pymoo's population objects."""

    def _do(self, problem, pop, n_select, n_parents, random_state=None, **kwargs):
        rank, distance = _object_keys(pop)
        return tournament(rank, distance, n_select, n_parents, random_state)

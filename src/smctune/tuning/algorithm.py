"""Build the pymoo algorithm of ``[algorithm]`` (mapping in docs/algorithm.md)."""

from __future__ import annotations

import numpy as np
from pymoo.algorithms.moo.nsga2 import NSGA2, binary_tournament
from pymoo.operators.crossover.sbx import SBX
from pymoo.operators.mutation.pm import PM
from pymoo.operators.selection.tournament import TournamentSelection

from smctune.config import Config
from smctune.tuning.operators import FractionMating, ParetoFractionSurvival
from smctune.tuning.sampling import LinearisedSampling, UniformSampling

SBX_ETA = 15.0
PM_ETA = 20.0


def make_sampling(cfg: Config, plant, controller):
    """The initial-population sampler of ``cfg``."""
    if cfg.algorithm.sampling == "uniform":
        return UniformSampling()
    names = cfg.variable_names
    sets = [
        np.array([g[name] for name in names]) for _, g in sorted(cfg.family_gain_sets().items())
    ]
    return LinearisedSampling(plant, controller, sets)


def make_algorithm(cfg: Config, plant, controller) -> NSGA2:
    """NSGA-II with Table 1 semantics (``gamultiobj``) or pymoo's textbook form (``nsga2``)."""
    a = cfg.algorithm
    sampling = make_sampling(cfg, plant, controller)
    selection = TournamentSelection(func_comp=binary_tournament)
    if a.variant == "nsga2":
        return NSGA2(
            pop_size=a.population,
            sampling=sampling,
            selection=selection,
            crossover=SBX(eta=SBX_ETA, prob=0.9),
            mutation=PM(eta=PM_ETA),
            eliminate_duplicates=True,
        )
    n_var = len(cfg.variable_names)
    mating = FractionMating(
        selection=selection,
        crossover=SBX(eta=SBX_ETA, prob=1.0),
        mutation=PM(eta=PM_ETA, prob=1.0, prob_var=min(0.5, 2.0 / n_var)),
        crossover_fraction=a.crossover_fraction,
    )
    return NSGA2(
        pop_size=a.population,
        sampling=sampling,
        mating=mating,
        survival=ParetoFractionSurvival(a.pareto_fraction),
        eliminate_duplicates=False,
    )

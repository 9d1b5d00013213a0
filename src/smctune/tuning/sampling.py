"""Initial populations.

- ``uniform`` (the paper's method): uniform in the bounds.
- ``linearised``: the config's named gain sets, a share of designs that the
  control family derives from the linearised plant
  (:meth:`smctune.controllers.Controller.linear_designs`; for the ASMC, pole
  placement and LQR surfaces), and a uniform remainder.
"""

from __future__ import annotations

import numpy as np
from pymoo.core.sampling import Sampling

from smctune.tuning.operators import ORIGIN

LINEAR_SHARE = 0.2  # of the population


class UniformSampling(Sampling):
    """Uniform in the bounds, drawn from pymoo's random_state."""

    def _do(self, problem, n_samples, random_state=None, **kwargs):
        return random_state.uniform(problem.xl, problem.xu, (n_samples, problem.n_var))

    def do(self, problem, n_samples, **kwargs):
        pop = super().do(problem, n_samples, **kwargs)
        pop.set(ORIGIN, "sampling")
        return pop


class LinearisedSampling(UniformSampling):
    """Linear designs and named gain sets first, then uniform."""

    def __init__(self, plant, controller, gain_sets: list[np.ndarray]):
        super().__init__()
        self.plant = plant
        self.controller = controller
        self.gain_sets = gain_sets

    def _do(self, problem, n_samples, random_state=None, **kwargs):
        space = problem.setup.space  # designs and gain sets are in the variables' own units
        lo, hi = np.asarray(space.lower), np.asarray(space.upper)
        sets = [g for g in self.gain_sets if np.all(g >= lo) and np.all(g <= hi)]
        want = int(round(LINEAR_SHARE * n_samples))
        designs = self.controller.linear_designs(self.plant, lo, hi, want, random_state)
        seeds = [space.to_search(g) for g in (sets + designs)[:n_samples]]
        n_uniform = n_samples - len(seeds)
        uniform = random_state.uniform(problem.xl, problem.xu, (n_uniform, problem.n_var))
        return np.vstack([np.array(seeds).reshape(-1, problem.n_var), uniform])

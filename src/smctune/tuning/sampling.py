"""Initial populations.

- ``uniform`` (the paper's method): uniform in the bounds.
- ``linearised``: a share of designs from the linearised plant (pole
  placement and LQR surfaces, :mod:`smctune.linear`), the config's named gain
  sets, and a uniform remainder.  Surfaces are rescaled into the c bounds,
  which leaves the control unchanged (u is invariant to c -> alpha c).
"""

from __future__ import annotations

import numpy as np
from pymoo.core.sampling import Sampling

from smctune.linear import linearise, lqr_gains, surface_from_feedback
from smctune.tuning.operators import ORIGIN

LINEAR_SHARE = 0.2  # of the population, split between pole placement and LQR


def fit_scale(c: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float:
    """Largest |alpha| (either sign) with alpha c inside [lo, hi]; 0 if there is none."""
    best = 0.0
    for sign in (1.0, -1.0):
        v = sign * c
        with np.errstate(divide="ignore"):
            limits = np.where(v > 0, hi / v, np.where(v < 0, lo / v, np.inf))
        alpha = limits.min()
        if alpha > 0 and np.isfinite(alpha) and alpha > abs(best):
            best = sign * alpha
    return best


def linear_designs(plant, lo, hi, count, rng) -> list[np.ndarray]:
    """Up to ``count`` gain vectors with stabilising linearised sliding dynamics."""
    import scipy.signal

    n2 = 2 * plant.n
    A, b = linearise(plant)
    out = []
    for i in range(4 * count):
        if len(out) >= count:
            break
        lam = rng.uniform(max(lo[n2], 0.3), min(hi[n2], 6.0))
        try:
            if i % 2 == 0:
                others = -np.sort(rng.uniform(0.5, 15.0, n2 - 1))
                poles = np.r_[-lam, others]
                if np.unique(np.round(poles, 6)).size < poles.size:
                    continue
                K = scipy.signal.place_poles(A, b[:, None], poles).gain_matrix[0]
                c = surface_from_feedback(A, b, K, lam)
            else:
                Q = np.diag(10.0 ** rng.uniform(-1, 2, n2))
                c, lam = lqr_gains(plant, Q=Q, R=10.0 ** rng.uniform(-1, 1))
                if not lo[n2] <= lam <= hi[n2]:
                    continue
        except (ValueError, np.linalg.LinAlgError):
            continue
        alpha = fit_scale(c, lo[:n2], hi[:n2])
        if alpha == 0.0:
            continue
        c = c * alpha * rng.uniform(0.3, 0.95)
        rest = rng.uniform(lo[n2 + 1 :], hi[n2 + 1 :])
        out.append(np.r_[c, lam, rest])
    return out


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

    def __init__(self, plant, gain_sets: list[np.ndarray]):
        super().__init__()
        self.plant = plant
        self.gain_sets = gain_sets

    def _do(self, problem, n_samples, random_state=None, **kwargs):
        lo, hi = problem.xl, problem.xu
        sets = [g for g in self.gain_sets if np.all(g >= lo) and np.all(g <= hi)]
        want = int(round(LINEAR_SHARE * n_samples))
        designs = linear_designs(self.plant, lo, hi, want, random_state)
        seeds = (sets + designs)[:n_samples]
        n_uniform = n_samples - len(seeds)
        uniform = random_state.uniform(lo, hi, (n_uniform, problem.n_var))
        return np.vstack([np.array(seeds).reshape(-1, problem.n_var), uniform])

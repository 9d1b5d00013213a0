"""Static state feedback with its gain searched directly: u = -K x.

Gains: K1..K_{2n}, one per state in the plant's order (each coordinate, then
its rate), searched on a linear scale.  No states.  This is linear feedback in
its most general static form: every K an LQR can give, and the stabilising
ones it cannot (an LQR with Q = diag(q) reaches only part of them).

Default bounds on a plant (:meth:`StateFeedback.plant_bounds`): the central 90 %
(5th to 95th percentile) of each gain over the LQR gains that the ``lqr``
family's weight box gives on the nominal linearisation (:data:`DRAWS`
log-uniform draws of q and r with seed 0), rounded outward to two significant
digits.  Without a plant (a listing, or the law's own check), ±1e4.
"""

from __future__ import annotations

import functools

import numpy as np

from smctune.controllers.base import Controller, Law, Signals
from smctune.controllers.lqr import (
    box_weights,
    feedback_max_re,
    lqr_gain,
    seed_gains,
    state_feedback_law,
)

DRAWS = 500  # LQR designs the default bounds are read from


def _outward(x: float, up: bool) -> float:
    """The value x rounded to two significant digits, away from the box's inside."""
    if x == 0.0:
        return 0.0
    exponent = int(np.floor(np.log10(abs(x)))) - 1
    digits = int((np.ceil if up else np.floor)(x / 10.0**exponent))
    return float(f"{digits}e{exponent}")  # the decimal itself, no binary residue


def _lqr_designs(A, b, weights: np.ndarray) -> list[np.ndarray]:
    """The LQR gains of weight rows (q1..q2n, r), skipping weights without a solution."""
    n2 = len(b)
    gains = []
    for w in weights:
        try:
            gains.append(lqr_gain(A, b, np.diag(w[:n2]), w[n2]))
        except (np.linalg.LinAlgError, ValueError):
            continue
    return gains


@functools.cache
def _lqr_spread(A_bytes: bytes, b_bytes: bytes, n2: int) -> tuple[tuple[float, float], ...]:
    A = np.frombuffer(A_bytes).reshape(n2, n2)
    b = np.frombuffer(b_bytes)
    gains = _lqr_designs(A, b, box_weights(n2, DRAWS, np.random.default_rng(0)))
    low, high = np.percentile(np.array(gains), [5.0, 95.0], axis=0)
    return tuple((_outward(a, False), _outward(z, True)) for a, z in zip(low, high, strict=True))


def lqr_spread(A: np.ndarray, b: np.ndarray) -> dict[str, tuple[float, float]]:
    """Bounds of K1..K_{2n}: the 5th-95th percentiles of LQR gains on (A, b), rounded outward."""
    A, b = np.ascontiguousarray(A, float), np.ascontiguousarray(b, float)
    spread = _lqr_spread(A.tobytes(), b.tobytes(), len(b))
    return {f"K{j + 1}": bound for j, bound in enumerate(spread)}


class StateFeedback(Controller):
    """u = -K x with K the decision variables."""

    name = "sf"
    title = "static state feedback, K searched directly"
    reference = "any linear-systems text; the LQR family's K without its Riccati equation"
    law_text = """
u = -K x = -(K1 x1 + K2 x1' + ... + K2n xn')
"""

    def variables(self, n):
        return [f"K{j + 1}" for j in range(2 * n)]

    def default_bounds(self, n):
        return {f"K{j + 1}": (-1e4, 1e4) for j in range(2 * n)}

    def plant_bounds(self, plant):
        from smctune.plants.linear import linearise

        return lqr_spread(*linearise(plant))

    def law(self, s: Signals) -> Law:
        return state_feedback_law(s)

    def zero_dynamics(self, A, b, gains):
        """The largest real part of A - b K."""
        return feedback_max_re(A, b, np.atleast_2d(np.asarray(gains, float)))

    def true_zero_dynamics(self, nominal, true, gains):
        """The largest real part of A_true - b_true K: K is the same on every plant."""
        return self.zero_dynamics(*true, gains)

    def linear_designs(self, plant, lo, hi, count, rng):
        """LQR gains from the ``lqr`` family's box inside [lo, hi] whose loops RK4 follows:
        the seeds of that family (:func:`~smctune.controllers.lqr.seed_gains`).
        """
        weights = box_weights(2 * plant.n, 20 * count, rng)
        return self.designs_from_weights(plant, lo, hi, weights, count)

    def designs_from_weights(self, plant, lo, hi, weights, count):
        """Up to ``count`` gains inside [lo, hi]: the LQR gains of weight rows (q1..q2n, r)
        (m, 2n + 1) whose loops RK4 follows, in order.
        """
        from smctune.plants.linear import linearise

        A, b = linearise(plant)
        seeds = seed_gains(A, b, weights)
        return [K for _, K in seeds if (K >= lo).all() and (K <= hi).all()][:count]

"""What every engine takes and returns: options, limits and the batch result."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

MEASUREMENTS = ("measured", "model")


@dataclass(frozen=True)
class ControllerOptions:
    """How the controller measures the state and when its law counts as singular.

    measurement : ``measured`` gives the law the true x' (accelerations,
        disturbance included); ``model`` computes accelerations from the nominal
        model f + b u, so no acceleration sensor is needed.
    singular_tol : an element is ``singular`` once abs(B) < singular_tol * scale
        for the law's (B, scale) (for the ASMC, scale = Σ abs(c_{2i} b_i), so the
        test does not depend on the scale of c).
    """

    measurement: str = "measured"
    singular_tol: float = 1e-6

    def __post_init__(self):
        if self.measurement not in MEASUREMENTS:
            raise ValueError(f"unknown measurement {self.measurement!r}; expected {MEASUREMENTS}")


@dataclass(frozen=True)
class Limits:
    """When an element counts as failed, and the settling band.

    coordinate : per coordinate, abs(q) beyond this (rad or m) is a failure
        (status ``angle`` for angles, ``rail`` for positions); inf for none.
    diverge_limit : any abs(x_j) or abs(u) beyond this counts as divergence.
    settle_band : rad or m; settled once every coordinate stays inside.
    settle_after : s, the settling deadline: the metric ``late_peak`` is the
        largest |position| after it (after T / 2 when None).
    """

    coordinate: tuple[float, ...]
    diverge_limit: float = 1e6
    settle_band: float = 0.02
    settle_after: float | None = None

    @classmethod
    def of(cls, plant, **overrides) -> Limits:
        """The plant's default limits, with keyword overrides."""
        return cls(coordinate=tuple(plant.limits), **overrides)


@dataclass
class SimResult:
    """Outcome of one batch.

    metrics : dict name -> ndarray (P, S)
    status : ndarray (P, S) int8, codes of :mod:`smctune.status`
    t_fail : ndarray (P, S), s; NaN where the element survived
    trajectory : dict name -> ndarray, only when recorded:
        ``t`` (N+1,), ``x`` (P, S, N+1, 2n), ``u`` (P, S, N+1), one entry per
        controller state and law signal (P, S, N+1), ``d`` (S, N+1, n).
        Samples after a failure are NaN.
    """

    metrics: dict[str, np.ndarray]
    status: np.ndarray
    t_fail: np.ndarray
    trajectory: dict[str, np.ndarray] = field(default_factory=dict)

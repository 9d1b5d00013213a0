"""What every engine takes and returns: options, limits and the batch result."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

MEASUREMENTS = ("measured", "model")


@dataclass(frozen=True)
class ControllerOptions:
    """How the controller measures the state, drives the actuator and is sampled.

    measurement : ``measured`` gives the law the true x' (accelerations,
        disturbance included, plus any acceleration noise); ``model`` computes
        accelerations from the nominal model f + b u at the measured state, so
        no acceleration sensor is needed.
    singular_tol : an element is ``singular`` once abs(B) < singular_tol * scale
        for the law's (B, scale) (for the ASMC, scale = Σ abs(c_{2i} b_i), so the
        test does not depend on the scale of c).
    saturation : the actuator delivers sat(u) = clip(u, -saturation, saturation)
        (N or N m); inf: no limit.
    rate_limit : |u'| <= rate_limit (N/s or N m/s) for laws whose u is a state
        integrated from u'; inf: no limit.
    period_steps : 0 for a continuous-time law; else the law is evaluated every
        ``period_steps`` RK4 steps and its u held in between (zero-order hold),
        its own states advanced by forward Euler at that period.
    delay : computation delay in sampling periods (needs ``period_steps`` > 0):
        the u the law computes at sample j reaches the actuator at sample
        j + delay (it acts from then until the next sample); before the first
        of them arrives, the actuator receives u = 0.  The law itself is
        unchanged (its own states, its model's accelerations under
        ``measurement = "model"`` use the u it computed); the plant, measured
        accelerations and the effort metrics see the delayed u.  0: none.
    """

    measurement: str = "measured"
    singular_tol: float = 1e-6
    saturation: float = np.inf
    rate_limit: float = np.inf
    period_steps: int = 0
    delay: int = 0

    def __post_init__(self):
        if self.measurement not in MEASUREMENTS:
            raise ValueError(f"unknown measurement {self.measurement!r}; expected {MEASUREMENTS}")
        if not (self.saturation > 0 and self.rate_limit > 0 and self.period_steps >= 0):
            raise ValueError("saturation and rate_limit must be > 0 and period_steps >= 0")
        if self.delay < 0 or (self.delay and not self.period_steps):
            raise ValueError("delay must be >= 0 samples and needs period_steps > 0")


@dataclass(frozen=True)
class Limits:
    """When an element counts as failed, and the settling band.

    coordinate : per coordinate, abs(q) beyond this (rad or m) is a failure
        (status ``angle`` for angles, ``rail`` for positions); inf for none.
    diverge_limit : any abs(x_j) or abs(u) beyond this counts as divergence.
    settle_band : rad or m; settled once every coordinate stays inside.
    settling_time_max : s, the settling deadline: the metric ``late_peak`` is the
        largest |position| after it (after T / 2 when None).
    """

    coordinate: tuple[float, ...]
    diverge_limit: float = 1e6
    settle_band: float = 0.02
    settling_time_max: float | None = None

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

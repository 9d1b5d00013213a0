"""From a config to per-candidate results: build the scenarios once, simulate a
batch of gain vectors with the chosen engine, aggregate over scenarios.

Aggregation over the S scenarios of one candidate:

- objectives (``itae_*``) by ``objectives.aggregate`` (mean or max);
- the constrained metrics ``itau`` and ``umax`` by ``constraints.aggregate``;
- every other metric by its worst case (max);
- ``status`` is that of the scenario that failed first (``ok`` if none did),
  and ``t_fail`` the earliest failure time (NaN if none).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from smctune import status as st
from smctune.config import Config
from smctune.controller import ControllerOptions, gain_names
from smctune.disturbance import DisturbanceSpec
from smctune.engines import get_engine
from smctune.linear import linearise, zero_dynamics_max_re
from smctune.plants import Plant
from smctune.scenarios import Scenarios, build_scenarios
from smctune.simulate import Limits, SimResult, metric_names


@dataclass(frozen=True)
class Setup:
    """Everything static that a simulation of candidates needs."""

    plant: Plant
    scenarios: Scenarios
    options: ControllerOptions
    limits: Limits
    engine: str
    objectives: tuple[str, ...]
    objective_aggregate: str
    constraint_aggregate: str
    linearisation: tuple[np.ndarray, np.ndarray]  # A (2n, 2n), b (2n,) at upright, nominal

    @property
    def gain_names(self) -> list[str]:
        """Decision-variable names, in order."""
        return gain_names(self.plant.n)

    @property
    def metric_names(self) -> list[str]:
        """Per-scenario metric names of the simulator."""
        return metric_names(self.plant)

    @property
    def candidate_columns(self) -> list[str]:
        """Per-candidate result columns: the metrics and ``zero_dyn_max_re``."""
        return [*metric_names(self.plant), "zero_dyn_max_re"]

    def zero_dynamics(self, gains: np.ndarray) -> np.ndarray:
        """Largest real part (1/s) of each candidate's linearised sliding dynamics (P,)."""
        return zero_dynamics_max_re(*self.linearisation, gains)


def disturbance_spec(cfg: Config, plant: Plant) -> DisturbanceSpec:
    """The disturbance of ``cfg``, with the plant's paper defaults for offset and amplitude."""
    d = cfg.scenario.disturbance
    return DisturbanceSpec(
        kind=d.kind,
        offset=tuple(d.offset if d.offset is not None else plant.disturbance_offset),
        amplitude=tuple(d.amplitude if d.amplitude is not None else plant.disturbance_amplitude),
        knot_interval=d.knot_interval,
        hold_interval=d.hold_interval,
    )


def make_setup(cfg: Config, engine: str | None = None) -> Setup:
    """Build the plant and draw the scenarios of ``cfg``."""
    plant = cfg.plant.build()
    sc = cfg.scenario
    scenarios = build_scenarios(
        plant,
        sc.x0,
        sc.t_final,
        sc.dt,
        disturbance_spec(cfg, plant),
        count=sc.count,
        seed=sc.disturbance.seed,
        perturbation=dict(sc.perturbation),
    )
    return Setup(
        plant=plant,
        scenarios=scenarios,
        options=ControllerOptions(cfg.controller.measurement, cfg.controller.singular_tol),
        limits=Limits(sc.angle_limit, sc.rail_limit, sc.diverge_limit, sc.settle_band),
        engine=engine or cfg.execution.engine,
        objectives=tuple(cfg.objective_names),
        objective_aggregate=cfg.objectives.aggregate,
        constraint_aggregate=cfg.constraints.aggregate,
        linearisation=linearise(plant),
    )


def simulate(setup: Setup, gains: np.ndarray, record: bool = False) -> SimResult:
    """Per-scenario results for gains (P, 2n + 4) with the setup's engine."""
    run = get_engine("reference" if record else setup.engine)
    return run(setup.plant, gains, setup.scenarios, setup.options, setup.limits, record=record)


def _reduce(values: np.ndarray, how: str) -> np.ndarray:
    return values.mean(axis=1) if how == "mean" else values.max(axis=1)


def aggregate(setup: Setup, result: SimResult) -> dict[str, np.ndarray]:
    """Per-candidate columns (P,) from per-scenario results (P, S)."""
    out = {}
    for name, values in result.metrics.items():
        if name in setup.objectives:
            how = setup.objective_aggregate
        elif name in ("itau", "umax"):
            how = setup.constraint_aggregate
        else:
            how = "max"
        out[name] = _reduce(values, how)
    t_fail = np.where(np.isnan(result.t_fail), np.inf, result.t_fail)
    first = np.argmin(t_fail, axis=1)
    rows = np.arange(t_fail.shape[0])
    failed = np.isfinite(t_fail[rows, first])
    out["status"] = np.where(failed, result.status[rows, first], st.OK).astype(np.int8)
    out["t_fail"] = np.where(failed, t_fail[rows, first], np.nan)
    return out


def evaluate(setup: Setup, gains: np.ndarray) -> dict[str, np.ndarray]:
    """Simulate and aggregate: per-candidate metric columns, ``status`` codes and ``t_fail``."""
    return aggregate(setup, simulate(setup, gains))


def candidate_results(setup: Setup, gains: np.ndarray, simulated: dict) -> dict:
    """Per-candidate results of a backend plus ``zero_dyn_max_re`` (computed here, cheaply)."""
    return simulated | {"zero_dyn_max_re": setup.zero_dynamics(gains)}

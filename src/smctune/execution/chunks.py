"""Splitting a generation into chunks and putting the pieces back together."""

from __future__ import annotations

import dataclasses

import numpy as np

from smctune.scenarios import Scenarios
from smctune.simulate import SimResult


def candidate_blocks(n: int, n_chunks: int) -> list[slice]:
    """Contiguous, nearly equal slices covering range(n), at most ``n_chunks`` of them."""
    n_chunks = max(1, min(n_chunks, n))
    edges = np.linspace(0, n, n_chunks + 1).round().astype(int)
    return [slice(a, b) for a, b in zip(edges[:-1], edges[1:], strict=True) if b > a]


def scenario_subset(scenarios: Scenarios, block: slice) -> Scenarios:
    """The scenarios in ``block`` (their draws are unchanged: they were made per scenario)."""

    def part(a):
        return None if a is None else a[block]

    return dataclasses.replace(
        scenarios,
        disturbance=scenarios.disturbance[block],
        params=scenarios.params[block],
        initial=part(scenarios.initial),
        noise=part(scenarios.noise),
    )


def short_setup(setup, steps: int):
    """``setup`` cut to its first scenario and ``steps`` steps (at most its own).

    Same types and shapes but the lengths, so the same compiled code: for a
    warm-up (compiling or loading the kernel) or a quick timing.
    """
    first = scenario_subset(setup.scenarios, slice(0, 1))
    steps = min(steps, first.n_steps)
    short = dataclasses.replace(
        first,
        disturbance=np.ascontiguousarray(first.disturbance[:, : 2 * steps + 1]),
        noise=None if first.noise is None else np.ascontiguousarray(first.noise[:, : steps + 1]),
        n_steps=steps,
    )
    return dataclasses.replace(setup, scenarios=short)


def merge(pieces: list[tuple[slice, slice, SimResult]], P: int, S: int) -> SimResult:
    """One (P, S) result from (candidate block, scenario block, result) pieces."""
    first = pieces[0][2]
    metrics = {k: np.empty((P, S)) for k in first.metrics}
    status = np.empty((P, S), dtype=first.status.dtype)
    t_fail = np.empty((P, S))
    for cb, sb, res in pieces:
        for k in metrics:
            metrics[k][cb, sb] = res.metrics[k]
        status[cb, sb] = res.status
        t_fail[cb, sb] = res.t_fail
    return SimResult(metrics=metrics, status=status, t_fail=t_fail)

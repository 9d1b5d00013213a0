"""Python side of the compiled engine: lay the batch out as lanes, run, unpack.

Lanes are ordered scenario-major (lane = scenario * P + candidate), so a
work unit, a block of lanes of one scenario, sees one set of plant constants
and one disturbance signal as scalars.
"""

from __future__ import annotations

import warnings

import numba
import numpy as np

from smctune import status as st
from smctune.controller import ControllerOptions, Gains, sliding_offset
from smctune.kernel import _cartpole, _dipc
from smctune.kernel._layout import LANES
from smctune.kernel._loop import lane_rows
from smctune.plants import CartPole, DoubleInvertedPendulum, Plant
from smctune.scenarios import Scenarios, stack_params
from smctune.simulate import Limits, SimResult, metric_names
from smctune.simulate import simulate as reference_simulate

_KERNELS = {DoubleInvertedPendulum: _dipc, CartPole: _cartpole}
_WARNED: set[str] = set()


def has_kernel(plant: Plant) -> bool:
    """Whether ``plant`` has a compiled kernel (exact class: a subclass may change the model)."""
    return type(plant) in _KERNELS


def plan_units(P: int, S: int):
    """Work units of LANES lanes: each scenario's P candidates in consecutive blocks.

    Returns
    -------
    unit_s, unit_lo, unit_m : ndarray (U,) int64
        Scenario, first candidate and number of real lanes of each unit.
    """
    lo = np.arange(0, P, LANES, dtype=np.int64)
    m = np.minimum(LANES, P - lo)
    return np.repeat(np.arange(S, dtype=np.int64), lo.size), np.tile(lo, S), np.tile(m, S)


def simulate(
    plant: Plant,
    gains: np.ndarray,
    scenarios: Scenarios,
    options: ControllerOptions | None = None,
    limits: Limits | None = None,
    record: bool = False,
    *,
    compact: bool = True,
    stats: dict | None = None,
) -> SimResult:
    """Simulate every candidate under every scenario, as :func:`smctune.simulate.simulate`.

    Parameters
    ----------
    plant : Plant
        DIPC or cart-pole run compiled; any other plant runs on the reference
        (warned once per class).
    gains : ndarray (P, 2n + 4)
        Gains in :func:`smctune.controller.gain_names` order.
    scenarios : Scenarios
    options : ControllerOptions, optional
    limits : Limits, optional
    record : bool
        Trajectories are for a few candidates: delegated to the reference.
    compact : bool
        Repack surviving lanes into fewer work units as candidates fail
        (:mod:`smctune.kernel._loop`); False integrates every unit to the end
        of the horizon or to its last failure.  The results are the same bit
        for bit.
    stats : dict, optional
        Filled with ``units`` (work units at the start) and ``compactions``
        (times the survivors were repacked).

    Returns
    -------
    SimResult
        metrics (P, S) each, status (P, S) int8, t_fail (P, S) in s.
    """
    if record:
        return reference_simulate(plant, gains, scenarios, options, limits, record=True)
    kernel = _KERNELS.get(type(plant))
    if kernel is None:
        name = type(plant).__name__
        if name not in _WARNED:
            _WARNED.add(name)
            warnings.warn(
                f"no compiled kernel for plant {name}; using the numpy reference engine",
                RuntimeWarning,
                stacklevel=2,
            )
        return reference_simulate(plant, gains, scenarios, options, limits)
    options = options or ControllerOptions()
    limits = limits or Limits()
    if options.measurement not in ("measured", "model"):
        raise ValueError(f"unknown measurement {options.measurement!r}")
    n, dt, N = plant.n, scenarios.dt, scenarios.n_steps
    gains = np.atleast_2d(np.asarray(gains, dtype=float))
    if gains.ndim != 2 or gains.shape[1] != 2 * n + 4:
        raise ValueError(f"gains must have shape (P, {2 * n + 4}), got {gains.shape}")
    P, S = gains.shape[0], scenarios.count
    # np.array copies: writable C arrays, so numba sees one signature per plant.
    x0 = np.array(np.broadcast_to(np.asarray(scenarios.x0, float), (2 * n,)))
    D = np.array(scenarios.disturbance, dtype=float)

    # c.r(0) by the reference's own function, element order as the reference.
    cand = np.repeat(np.arange(P), S)
    scen = np.tile(np.arange(S), P)
    cr0 = sliding_offset(
        plant,
        np.broadcast_to(x0, (P * S, 2 * n)),
        Gains.from_array(gains[cand]),
        D[scen, 0],
        stack_params(scenarios.params, scen),
        options,
    )
    cr0 = np.ascontiguousarray(cr0.reshape(P, S).T)
    cst = np.ascontiguousarray(
        kernel.constants(plant, stack_params(scenarios.params, np.arange(S)))
    )
    cst = np.array(np.broadcast_to(cst, (S, cst.shape[-1])))
    lanes = lane_rows(gains, n)
    units = np.asarray(plant.units)
    lim_angle = np.where(units == "rad", float(limits.angle_limit), np.inf)
    lim_rail = np.where(units == "m", float(limits.rail_limit), np.inf)
    last_out0 = 0.0 if (np.abs(x0[0::2]) > limits.settle_band).any() else -1.0

    z_out = np.empty((S, 2 * n + 2, P))
    met = np.empty((S, n + 4, P))
    code = np.empty((S, P), dtype=np.int8)
    t_fail = np.empty((S, P))
    unit_s, unit_lo, unit_m = plan_units(P, S)
    compactions = kernel.run(
        unit_s, unit_lo, unit_m, x0, cst, D, lanes, cr0, float(dt), int(N),
        options.measurement == "measured", float(options.singular_tol), lim_angle, lim_rail,
        float(limits.diverge_limit), float(limits.settle_band), last_out0, bool(compact),
        numba.get_num_threads(), z_out, met, code, t_fail,
    )  # fmt: skip
    if stats is not None:
        stats.update(units=int(unit_s.size), compactions=int(compactions))

    code = code.T.copy()
    last_out = met[:, n + 3].T
    settling = np.where(last_out >= N * dt - 0.5 * dt, np.inf, np.maximum(last_out, 0.0))
    settling[code != st.OK] = np.inf
    final_error = np.abs(z_out[:, 0 : 2 * n : 2]).max(axis=1).T
    columns = [met[:, i].T for i in range(n + 3)] + [settling, final_error]
    metrics = {
        name: np.ascontiguousarray(col)
        for name, col in zip(metric_names(plant), columns, strict=True)
    }
    return SimResult(metrics=metrics, status=code, t_fail=t_fail.T.copy())

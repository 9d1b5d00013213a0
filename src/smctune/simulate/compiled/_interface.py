"""The arguments of a generated kernel's ``run``, by name.

``run(units, state, U, k0, k1, sched, inputs, dt, n_steps, law, limits,
compact, record, traj, out)`` (:func:`smctune.simulate.compiled._loop.run_units`)
takes these named tuples; numba types each as a named tuple, so the compiled
loops read their fields by name at no cost.  Shapes: P candidates, S
scenarios, U work units, N steps, n coordinates, nz state rows of a lane.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class Units(NamedTuple):
    """Work units (U,) int64 each: the scenario, first candidate and real lanes of each."""

    scenario: np.ndarray
    first: np.ndarray
    count: np.ndarray


class State(NamedTuple):
    """The work arrays of U units (:func:`~smctune.simulate.compiled._loop.new_state`).

    W (U, TOTAL * LANES) each unit's rows; idx (U, LANES) each lane's candidate
    (-1: padding); us (U,) each unit's scenario; n_alive (U,) its live lanes;
    Wn, idxn, usn are compaction's scratch (Wn one row when nothing is compacted).
    """

    W: np.ndarray
    Wn: np.ndarray
    idx: np.ndarray
    idxn: np.ndarray
    us: np.ndarray
    usn: np.ndarray
    n_alive: np.ndarray


class Inputs(NamedTuple):
    """What the scenarios and candidates feed in.

    x0 (S, nz) each scenario's initial state; cst (S, n_const) its plant
    constants; D (S, 2N + 1, n) its disturbance on the half-step grid; NU
    (S, N + 1, 3n) its sensors' noise, or (1, 1, 3n) zeros; lanes (S, n_lane, P)
    every element's constants.
    """

    x0: np.ndarray
    cst: np.ndarray
    D: np.ndarray
    NU: np.ndarray
    lanes: np.ndarray


class Law(NamedTuple):
    """The controller's options: the law sees measured states; its singularity tolerance;
    the actuator's saturation and a state u's rate limit (inf: none); the sampling period
    in steps (0: continuous); the computation delay in samples (0: none).
    """

    measured: bool
    tol: float
    usat: float
    rlim: float
    period: int
    delay: int


class KernelLimits(NamedTuple):
    """The failure and settling limits as the kernel checks them.

    lim_angle, lim_rail (n,) the limits of angles and of rails (inf for the
    other coordinates); diverge_limit the divergence bound; band the settling
    band (rad or m); settling_time_max the deadline (s) after which the largest
    |position| is kept; last_out0 (S,) each scenario's initial settling mark.
    """

    lim_angle: np.ndarray
    lim_rail: np.ndarray
    diverge_limit: float
    band: float
    settling_time_max: float
    last_out0: np.ndarray


class Outputs(NamedTuple):
    """Each element's results, written once its lane stops (:func:`..._loop.store_lane`).

    z (S, nz, P) the final states; met (S, n + N_METRICS_EXTRA, P) the metric rows;
    code (S, P) int8 the status; t_fail (S, P) the failure time (s).
    """

    z: np.ndarray
    met: np.ndarray
    code: np.ndarray
    t_fail: np.ndarray

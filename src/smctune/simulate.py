"""Reference closed-loop simulator: fixed-step RK4 in plain numpy, batched over
candidates x scenarios.

Metrics are accumulated while integrating (trapezoidal rule on the step grid),
so nothing of size N is kept unless a trajectory is asked for.  An element
(candidate, scenario) that fails is frozen at its last valid state, gets a
status and ``t_fail``, and is dropped from the arrays that are integrated, so
it never affects the rest of the batch.  This module is the readable
definition that faster engines are checked against.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from smctune import status as st
from smctune.controller import ControllerOptions, Gains, closed_loop, sliding_offset
from smctune.plants import Plant
from smctune.scenarios import Scenarios, stack_params


@dataclass(frozen=True)
class Limits:
    """When an element counts as failed, and the settling band.

    angle_limit : rad, applied to coordinates in rad.
    rail_limit : m, applied to coordinates in m.
    diverge_limit : any |x_j| or |u| beyond this counts as divergence.
    settle_band : rad or m; settled once every coordinate stays inside.
    """

    angle_limit: float = np.pi / 2
    rail_limit: float = 5.0
    diverge_limit: float = 1e6
    settle_band: float = 0.02


def metric_names(plant: Plant) -> list[str]:
    """Per-element metric names, objectives first (eq. 27), then eqs. 29-30 and extras."""
    return [f"itae_{c}" for c in plant.coordinates] + [
        "itau",
        "umax",
        "tv_u",
        "settling_time",
        "final_error",
    ]


@dataclass
class SimResult:
    """Outcome of one batch.

    metrics : dict name -> ndarray (P, S)
    status : ndarray (P, S) int8, codes of :mod:`smctune.status`
    t_fail : ndarray (P, S), s; NaN where the element survived
    trajectory : dict name -> ndarray, only when recorded:
        ``t`` (N+1,), ``x`` (P, S, N+1, 2n), ``u``, ``vhat``, ``s`` (P, S, N+1),
        ``d`` (S, N+1, n).  Samples after a failure are NaN.
    """

    metrics: dict[str, np.ndarray]
    status: np.ndarray
    t_fail: np.ndarray
    trajectory: dict[str, np.ndarray] = field(default_factory=dict)


def _coordinate_masks(plant: Plant):
    units = np.asarray(plant.units)
    return units == "rad", units == "m"


def check_state(z, b_ratio_min, n, is_angle, is_rail, limits: Limits, singular_tol):
    """Status code (E,) of new states z (E, 2n+2) given the smallest |B| ratio of the step."""
    code = np.zeros(z.shape[0], dtype=np.int8)
    q = z[:, 0 : 2 * n : 2]
    code[np.abs(q[:, is_rail]).max(axis=1, initial=0.0) > limits.rail_limit] = st.RAIL
    code[np.abs(q[:, is_angle]).max(axis=1, initial=0.0) > limits.angle_limit] = st.ANGLE
    bad = ~np.isfinite(z[:, : 2 * n + 1]).all(axis=1)
    bad |= (np.abs(z[:, : 2 * n + 1]) > limits.diverge_limit).any(axis=1)
    code[bad] = st.DIVERGED
    # A singular B is the cause of whatever else went wrong in that step.
    code[~(b_ratio_min >= singular_tol)] = st.SINGULAR  # NaN ratio is singular too
    return code


def simulate(
    plant: Plant,
    gains: np.ndarray,
    scenarios: Scenarios,
    options: ControllerOptions | None = None,
    limits: Limits | None = None,
    record: bool = False,
) -> SimResult:
    """Simulate every candidate under every scenario.

    Parameters
    ----------
    gains : ndarray (P, 2n + 4)
        Gains in :func:`smctune.controller.gain_names` order.
    record : bool
        Keep full trajectories (memory grows as P S N; use for a few candidates).
    """
    options = options or ControllerOptions()
    limits = limits or Limits()
    n, dt, N = plant.n, scenarios.dt, scenarios.n_steps
    gains = np.atleast_2d(np.asarray(gains, dtype=float))
    P, S = gains.shape[0], scenarios.count
    E = P * S
    cand = np.repeat(np.arange(P), S)
    scen = np.tile(np.arange(S), P)
    is_angle, is_rail = _coordinate_masks(plant)
    D = scenarios.disturbance  # (S, 2N+1, n)

    gains_all = Gains.from_array(gains[cand])
    params_all = stack_params(scenarios.params, scen)
    z = np.zeros((E, 2 * n + 2))
    z[:, : 2 * n] = scenarios.x0
    cr0_all = sliding_offset(plant, z[:, : 2 * n], gains_all, D[scen, 0], params_all, options)

    itae = np.zeros((E, n))
    itau = np.zeros(E)
    umax = np.zeros(E)
    tv_u = np.zeros(E)
    err0 = np.abs(z[:, 0 : 2 * n : 2])
    last_out = np.where((err0 > limits.settle_band).any(axis=1), 0.0, -1.0)
    code = np.zeros(E, dtype=np.int8)
    t_fail = np.full(E, np.nan)

    if record:
        traj_x = np.full((E, N + 1, 2 * n), np.nan)
        traj_u = np.full((E, N + 1), np.nan)
        traj_v = np.full((E, N + 1), np.nan)
        traj_s = np.full((E, N + 1), np.nan)
        traj_x[:, 0] = z[:, : 2 * n]
        traj_u[:, 0] = 0.0
        traj_v[:, 0] = 0.0

    active = np.arange(E)
    view = None
    for k in range(N):
        if view is None:  # (re)build the arrays of the elements still integrated
            g_a = gains_all.take(active)
            p_a = stack_params(scenarios.params, scen[active])
            cr0_a = cr0_all[active]
            s_a = scen[active]
            view = True
        t = k * dt
        za = z[active]

        def rhs(zz, tt, j, g_a=g_a, p_a=p_a, cr0_a=cr0_a, s_a=s_a):
            return closed_loop(plant, zz, tt, D[s_a, j], g_a, cr0_a, p_a, options)

        with np.errstate(all="ignore"):  # failing elements are caught by check_state
            k1, s1, r1 = rhs(za, t, 2 * k)
            k2, _, r2 = rhs(za + 0.5 * dt * k1, t + 0.5 * dt, 2 * k + 1)
            k3, _, r3 = rhs(za + 0.5 * dt * k2, t + 0.5 * dt, 2 * k + 1)
            k4, _, r4 = rhs(za + dt * k3, t + dt, 2 * k + 2)
            z_new = za + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            ratio = np.fmin(np.fmin(r1, r2), np.fmin(r3, r4))
            ratio = np.where(np.isnan(r1 + r2 + r3 + r4), np.nan, ratio)
        if record:
            traj_s[active, k] = s1
        new_code = check_state(z_new, ratio, n, is_angle, is_rail, limits, options.singular_tol)
        good = new_code == st.OK
        t1 = (k + 1) * dt
        if not good.all():
            failed = active[~good]
            code[failed] = new_code[~good]
            t_fail[failed] = t1
        ia, zn, zo = active[good], z_new[good], za[good]
        e_old, e_new = np.abs(zo[:, 0 : 2 * n : 2]), np.abs(zn[:, 0 : 2 * n : 2])
        u_old, u_new = zo[:, 2 * n], zn[:, 2 * n]
        itae[ia] += (0.5 * dt) * (t * e_old + t1 * e_new)
        itau[ia] += (0.5 * dt) * (t * np.abs(u_old) + t1 * np.abs(u_new))
        umax[ia] = np.maximum(umax[ia], np.abs(u_new))
        tv_u[ia] += np.abs(u_new - u_old)
        last_out[ia] = np.where((e_new > limits.settle_band).any(axis=1), t1, last_out[ia])
        z[ia] = zn
        if record:
            traj_x[ia, k + 1] = zn[:, : 2 * n]
            traj_u[ia, k + 1] = u_new
            traj_v[ia, k + 1] = zn[:, 2 * n + 1]
        if not good.all():
            active = ia
            view = None
        if active.size == 0:
            break

    if record and active.size:
        g_a = gains_all.take(active)
        p_a = stack_params(scenarios.params, scen[active])
        _, s_end, _ = closed_loop(
            plant, z[active], N * dt, D[scen[active], 2 * N], g_a, cr0_all[active], p_a, options
        )
        traj_s[active, N] = s_end

    settling = np.where(last_out >= N * dt - 0.5 * dt, np.inf, np.maximum(last_out, 0.0))
    settling[code != st.OK] = np.inf
    final_error = np.abs(z[:, 0 : 2 * n : 2]).max(axis=1)
    columns = [itae[:, i] for i in range(n)] + [itau, umax, tv_u, settling, final_error]
    metrics = {
        name: col.reshape(P, S) for name, col in zip(metric_names(plant), columns, strict=True)
    }
    result = SimResult(metrics=metrics, status=code.reshape(P, S), t_fail=t_fail.reshape(P, S))
    if record:
        result.trajectory = {
            "t": np.arange(N + 1) * dt,
            "x": traj_x.reshape(P, S, N + 1, 2 * n),
            "u": traj_u.reshape(P, S, N + 1),
            "vhat": traj_v.reshape(P, S, N + 1),
            "s": traj_s.reshape(P, S, N + 1),
            "d": D[:, 0::2],
        }
    return result

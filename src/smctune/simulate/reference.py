"""Reference closed-loop simulator: fixed-step RK4 in plain numpy, batched over
candidates x scenarios.

The closed-loop state of an element is z = [x (2n), controller states].  Per
RK4 stage (:meth:`Loop.rhs`): the true plant's f and b (generated equations,
Gaussian elimination) and, under model mismatch or measurement noise, the
nominal model's at the measured state; the law's u from the nominal model; the
true accelerations under the actuator's sat(u); the seen x' (the measured one,
or the nominal model's without the disturbance, ``options.measurement``); the
projections of the nominal f' and b' when the law asks for them (exact, by
forward-mode dual numbers); and the law's rates, u' within the rate limit.  The
law never sees the true plant's parameters: a scenario whose parameters are
perturbed (``[scenario.perturbation]``) is a plant the controller does not know.
A sampled-data law (``options.period_steps``) is evaluated at its sampling
instants only; between them the plant is integrated under the held u.  Under a
computation delay of d samples (``options.delay``) the plant is driven from
sample j on by the u the law computed at sample j - d (0 before the first).

Metrics are accumulated while integrating (:mod:`smctune.objectives`), so
nothing of size N is kept unless a trajectory is asked for.  An element
that fails is frozen at its last valid state, gets a status and ``t_fail``,
and is dropped from the arrays that are integrated, so it never affects the
rest of the batch.  This module is the readable definition that the compiled
engine is checked against.
"""

from __future__ import annotations

import numpy as np

from smctune import objectives as obj
from smctune import status as st
from smctune.controllers import Controller
from smctune.plants import Plant
from smctune.plants.linear import linearise
from smctune.scenarios import Scenarios, stack_params
from smctune.simulate.loop import Loop, saturate
from smctune.simulate.types import ControllerOptions, Limits, SimResult


def check_state(z, u, b_ratio_min, n, is_angle, is_rail, limits: Limits, singular_tol):
    """Status code (E,) of new states z (E, 2n + states) with u, given the step's smallest ratio."""
    code = np.zeros(z.shape[0], dtype=np.int8)
    q = np.abs(z[:, 0 : 2 * n : 2])
    lim = np.asarray(limits.coordinate, dtype=float)
    code[((q > lim) & is_rail).any(axis=1)] = st.RAIL
    code[((q > lim) & is_angle).any(axis=1)] = st.ANGLE
    watched = np.column_stack([z[:, : 2 * n], u])
    bad = ~np.isfinite(watched).all(axis=1) | (np.abs(watched) > limits.diverge_limit).any(axis=1)
    code[bad] = st.DIVERGED
    # A singular law is the cause of whatever else went wrong in that step.
    code[~(b_ratio_min >= singular_tol)] = st.SINGULAR  # NaN ratio is singular too
    return code


def simulate(
    plant: Plant,
    controller: Controller,
    gains: np.ndarray,
    scenarios: Scenarios,
    options: ControllerOptions | None = None,
    limits: Limits | None = None,
    record: bool = False,
    **_,
) -> SimResult:
    """Simulate every candidate under every scenario.

    Parameters
    ----------
    gains : ndarray (P, n_var)
        Decision variables in ``controller.variables(plant.n)`` order.
    record : bool
        Keep full trajectories (memory grows as P S N; use for a few candidates).
    """
    options = options or ControllerOptions()
    limits = limits or Limits.of(plant)
    n, dt, N = plant.n, scenarios.dt, scenarios.n_steps
    gains = np.atleast_2d(np.asarray(gains, dtype=float))
    n_var = len(controller.variables(n))
    if gains.shape[1] != n_var:
        raise ValueError(f"gains must have shape (P, {n_var}), got {gains.shape}")
    P, S = gains.shape[0], scenarios.count
    E = P * S
    cand = np.repeat(np.arange(P), S)
    scen = np.tile(np.arange(S), P)
    units = np.asarray(plant.units)
    is_angle, is_rail = units == "rad", units == "m"
    D = scenarios.disturbance  # (S, 2N+1, n)
    n_states = len(controller.states)
    nz = 2 * n + n_states

    derived = None
    if controller.derived_names(n):  # once per candidate, not per (candidate, scenario)
        derived = {
            k: np.asarray(v, float)[cand]
            for k, v in controller.derive(gains, *linearise(plant)).items()
        }
    params = stack_params(scenarios.params, scen)
    loop = Loop(
        plant, controller, gains[cand], params, options, derived, scenarios.two_models(plant.params)
    )
    z = np.zeros((E, nz))
    z[:, : 2 * n] = scenarios.initial_states[scen]
    noise = scenarios.noise  # (S, N + 1, 3n) or None
    loop.nu = None if noise is None else noise[scen, 0]
    loop.start(z, D[scen, 0])
    with np.errstate(all="ignore"):  # as in start()
        u = loop.output(z, 0.0)
    m = options.period_steps  # a sampled-data law: evaluated every m steps, else continuous
    delay = options.delay  # samples between the law's u and the actuator
    sent = np.zeros((E, delay))  # each element's last `delay` outputs, newest first
    n_rates = 2 * n + n_states

    names = obj.metric_names(plant.coordinate_names)
    itae = np.zeros((E, n))
    effort = [np.zeros(E) for _ in obj.EFFORT]  # the rows of objectives.EFFORT
    late0 = obj.late_start(N, dt)
    err0 = np.abs(z[:, 0 : 2 * n : 2])
    last_out = np.where((err0 > limits.settle_band).any(axis=1), 0.0, -1.0)
    settling_time_max = obj.settle_deadline(limits.settling_time_max, N, dt)
    late_peak = np.zeros(E)
    code = np.zeros(E, dtype=np.int8)
    t_fail = np.full(E, np.nan)
    u_all = np.asarray(u, dtype=float).copy()

    if record:
        signal_names = loop.law.SIGNALS
        traj_z = np.full((E, N + 1, nz), np.nan)
        traj_u = np.full((E, N + 1), np.nan)
        traj_sig = {k: np.full((E, N + 1), np.nan) for k in signal_names}
        traj_z[:, 0] = z
        traj_u[:, 0] = u_all

    active = np.arange(E)
    la = loop
    hdt = 0.5 * dt
    sat = options.saturation  # the effort metrics are of the u the actuator delivers
    for k in range(N):
        t = k * dt
        if noise is not None:  # the sensors' sample of this step, held over its stages
            la.nu = noise[scen[active], k]
        ratio_s = np.inf
        jump = 0.0  # |change| of the delivered u at t: a sampled law's step, else none
        if m and k % m == 0:  # a sampling instant
            u_before = u_all[active]
            if k:  # the law's own states, forward Euler over the period
                z[active, 2 * n : n_rates] += (m * dt) * la.hold[3]
            if delay:  # the u sent `delay` samples ago reaches the actuator now
                la.applied = sent[active, -1].copy()
            with np.errstate(all="ignore"):
                ratio_s = la.sample(z[active], t, D[scen[active], 2 * k])
            if delay:
                u_law, udot_s, sig_s, rates_s = la.hold
                sent[active] = np.column_stack([u_law, sent[active, :-1]])
                la.hold = (la.applied, udot_s, sig_s, rates_s)
            u_all[active] = la.hold[0]  # the new u holds from t on
            if k:
                jump = np.abs(saturate(u_all[active], sat) - saturate(u_before, sat))
        za = z[active]
        d_a = D[scen[active]]
        with np.errstate(all="ignore"):  # failing elements are caught by check_state
            k1, _, r1, sig, udot = la.rhs(za, t, d_a[:, 2 * k])
            k2, _, r2, _, _ = la.rhs(za + 0.5 * dt * k1, t + 0.5 * dt, d_a[:, 2 * k + 1])
            k3, _, r3, _, _ = la.rhs(za + 0.5 * dt * k2, t + 0.5 * dt, d_a[:, 2 * k + 1])
            k4, _, r4, _, _ = la.rhs(za + dt * k3, t + dt, d_a[:, 2 * k + 2])
            z_new = za + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            ratio = np.fmin(np.fmin(np.fmin(r1, r2), np.fmin(r3, r4)), ratio_s)
            ratio = np.where(np.isnan(r1 + r2 + r3 + r4 + ratio_s), np.nan, ratio)
            if noise is not None and not m:  # u at t + dt, as the next step's first stage sees it
                la.nu = noise[scen[active], k + 1]
            u_new = np.asarray(la.output(z_new, t + dt), dtype=float)
        if record:
            for name, values in zip(loop.law.SIGNALS, sig, strict=True):
                traj_sig[name][active, k] = values
        new_code = check_state(
            z_new, u_new, ratio, n, is_angle, is_rail, limits, options.singular_tol
        )
        good = new_code == st.OK
        t1 = (k + 1) * dt
        if not good.all():
            failed = active[~good]
            code[failed] = new_code[~good]
            t_fail[failed] = t1
        ia, zn, zo = active[good], z_new[good], za[good]
        e_old, e_new = np.abs(zo[:, 0 : 2 * n : 2]), np.abs(zn[:, 0 : 2 * n : 2])
        u_old, u_n = u_all[ia], u_new[good]
        itae[ia] = obj.trapezoid(itae[ia], hdt, t, t1, e_old, e_new)
        late = 1.0 if t >= late0 else 0.0
        ud = udot[good] if la.law.HAS_UDOT else 0.0
        ua_old, ua_new = saturate(u_old, sat), saturate(u_n, sat)
        jump_a = jump[good] if np.ndim(jump) else jump
        rows = tuple(e[ia] for e in effort)
        new = obj.effort_step(rows, hdt, t, t1, ua_old, ua_new, jump_a, late, ud)
        for e, v in zip(effort, new, strict=True):
            e[ia] = v
        last_out[ia] = np.where((e_new > limits.settle_band).any(axis=1), t1, last_out[ia])
        if t1 > settling_time_max:
            late_peak[ia] = np.maximum(late_peak[ia], e_new.max(axis=1))
        z[ia] = zn
        u_all[ia] = u_n
        if record:
            traj_z[ia, k + 1] = zn
            traj_u[ia, k + 1] = u_n
        if not good.all():
            active = ia
            la = la.take(np.flatnonzero(good))  # keeps what the time loop set on it
        if active.size == 0:
            break

    if record and active.size:
        with np.errstate(all="ignore"):
            _, _, _, sig, _ = la.rhs(z[active], N * dt, D[scen[active], 2 * N])
        for name, values in zip(loop.law.SIGNALS, sig, strict=True):
            traj_sig[name][active, N] = values

    settling = obj.settling_times(last_out, N, dt, code)
    final_error = obj.final_errors(z[:, 0 : 2 * n : 2])
    columns = {f"itae_{c}": itae[:, i] for i, c in enumerate(plant.coordinate_names)}
    columns |= obj.effort_columns(effort, N, dt, loop.law.HAS_UDOT)
    columns |= {"settling_time": settling, "final_error": final_error, "late_peak": late_peak}
    metrics = {name: columns[name].reshape(P, S) for name in names}
    result = SimResult(metrics=metrics, status=code.reshape(P, S), t_fail=t_fail.reshape(P, S))
    if record:
        result.trajectory = {
            "t": np.arange(N + 1) * dt,
            "x": traj_z[:, :, : 2 * n].reshape(P, S, N + 1, 2 * n),
            "u": traj_u.reshape(P, S, N + 1),
            "d": D[:, 0::2],
        }
        for j, name in enumerate(controller.states):
            if name != controller.control_state:
                result.trajectory[name] = traj_z[:, :, 2 * n + j].reshape(P, S, N + 1)
        for name in loop.law.SIGNALS:
            result.trajectory[name] = traj_sig[name].reshape(P, S, N + 1)
    return result

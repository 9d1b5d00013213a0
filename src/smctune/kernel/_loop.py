"""The time loop shared by the plant kernels: RK4 over blocks of SIMD lanes, with compaction.

A lane is one (candidate, scenario) element.  A work unit is a block of
LANES lanes of one scenario whose state lives in one row of a 2-D work array
(structure of arrays: row = quantity, column = lane), so every inner loop is
``for p in range(LANES)`` over contiguous memory and vectorises.  A lane that
fails is frozen (its state and metrics stop changing, selected rather than
multiplied by a mask, so nothing becomes NaN).

Each thread takes a group of consecutive units and integrates the horizon
in epochs: every unit of the group runs the same steps [k0, k1).  Between
epochs, if the surviving lanes of a scenario fit in fewer units, they are
compacted: failed lanes are written out and the survivors are packed, in
their order, into as few units as possible (the rest of a unit is padding,
never alive and never stored), so that failed lanes stop costing compute.
Lanes never interact and a lane computes the same operations whatever lane
or unit it sits in, so results do not depend on blocking, compaction or
thread count.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from smctune.kernel._exp import exp
from smctune.kernel._layout import LANES, rows

# Steps per epoch: a failed lane costs at most this many more steps.  Epochs
# are per thread (no synchronisation), so short ones cost only the check.
EPOCH = 32


def lane_rows(gains: np.ndarray, n: int) -> np.ndarray:
    """Per-candidate rows (4n + 6, P) the kernels read, from gains (P, 2n + 4).

    Rows: c (2n), lam, k, xi, beta, w_i = c_{2i-1} + lam c_{2i} (n),
    |c_{2i}| (n), 1 / k, -beta.  Derived rows use the reference's own numpy
    expressions, so they are bit-identical to what it computes per step.
    """
    c = gains[:, : 2 * n]
    lam = gains[:, 2 * n]
    c_pos, c_vel = c[:, 0::2], c[:, 1::2]
    w = c_pos + lam[:, None] * c_vel
    rows = [
        c.T,
        gains[:, 2 * n : 2 * n + 4].T,
        w.T,
        np.abs(c_vel).T,
        1.0 / gains[None, :, 2 * n + 1],
        -gains[None, :, 2 * n + 3],
    ]
    return np.ascontiguousarray(np.concatenate(rows, axis=0))


@njit(inline="always")
def _decay(w, dec, gnb, gcr0, t):
    # dec = c.r(0) exp(-beta t), as the reference: cr0 * np.exp(-beta * t).
    for p in range(LANES):
        w[dec + p] = w[gcr0 + p] * exp(w[gnb + p] * t)


@njit(inline="always")
def _copy_rows(w, dst, src, count):
    for i in range(count * LANES):
        w[dst + i] = w[src + i]


@njit(inline="always")
def _finish_step(w, n, t, t1, hdt, diverge_limit, band):
    """Status of the new states (rows zs) and metric updates of the lanes still alive.

    Status as :func:`smctune.simulate.check_state` (singular > diverged >
    angle > rail: a singular B causes whatever else fails in that step); a
    lane that fails keeps its step-start state and metrics.  Loops run row by
    row so that each one vectorises.  Returns the number of lanes alive.
    """
    L = LANES
    za, zs, _, _, rok, lim_a, lim_r, alive, code, t_fail, flags, met, _, _ = rows(n)
    za, zs, rok, lim_a, lim_r = za * L, zs * L, rok * L, lim_a * L, lim_r * L
    alive, code, t_fail, met = alive * L, code * L, t_fail * L, met * L
    f_bad, f_ang, f_rail, f_out = flags * L, (flags + 1) * L, (flags + 2) * L, (flags + 3) * L
    for i in range(4 * L):
        w[f_bad + i] = 0.0
    for j in range(2 * n + 1):
        for p in range(L):
            a = abs(w[zs + j * L + p])
            w[f_bad + p] = w[f_bad + p] if (a <= diverge_limit) & (a < np.inf) else 1.0
    for i in range(n):
        for p in range(L):
            q = abs(w[zs + 2 * i * L + p])
            w[f_ang + p] = 1.0 if q > w[lim_a + i * L + p] else w[f_ang + p]
            w[f_rail + p] = 1.0 if q > w[lim_r + i * L + p] else w[f_rail + p]
            w[f_out + p] = 1.0 if q > band else w[f_out + p]
    n_alive = 0
    for p in range(L):
        c = 2.0 if not (w[rok + p] > 0.0) else (
            1.0 if w[f_bad + p] > 0.0 else (
                3.0 if w[f_ang + p] > 0.0 else (4.0 if w[f_rail + p] > 0.0 else 0.0)
            )
        )  # fmt: skip
        was = w[alive + p] > 0.0
        fails = was & (c != 0.0)
        w[code + p] = c if fails else w[code + p]
        w[t_fail + p] = t1 if fails else w[t_fail + p]
        good = was & (c == 0.0)
        w[alive + p] = 1.0 if good else 0.0
        n_alive += 1 if good else 0
        # Trapezoid metrics of u, in the reference's operation order.
        u_old = w[za + 2 * n * L + p]
        u_new = w[zs + 2 * n * L + p]
        au = abs(u_new)
        old = w[met + n * L + p]
        w[met + n * L + p] = old + hdt * (t * abs(u_old) + t1 * au) if good else old
        um = w[met + (n + 1) * L + p]
        w[met + (n + 1) * L + p] = au if good & (au > um) else um
        old = w[met + (n + 2) * L + p]
        w[met + (n + 2) * L + p] = old + abs(u_new - u_old) if good else old
        old = w[met + (n + 3) * L + p]
        w[met + (n + 3) * L + p] = t1 if good & (w[f_out + p] > 0.0) else old
    for i in range(n):
        for p in range(L):
            e_old = abs(w[za + 2 * i * L + p])
            e_new = abs(w[zs + 2 * i * L + p])
            old = w[met + i * L + p]
            w[met + i * L + p] = old + hdt * (t * e_old + t1 * e_new) if w[alive + p] > 0.0 else old
    for j in range(2 * n + 2):
        for p in range(L):
            i = j * L + p
            w[za + i] = w[zs + i] if w[alive + p] > 0.0 else w[za + i]
    return n_alive


@njit(inline="always")
def init_unit(n, w, idx, s, lo, m, x0, lanes, cr0, lim_angle, lim_rail, last_out0):
    """Fill unit work row w with candidates [lo, lo + m) of scenario s (m <= LANES).

    Lanes past m are padding: copies of the first lane, never alive, never
    stored (idx -1).  idx (LANES,) receives each lane's candidate.
    """
    L = LANES
    za, _, _, _, _, lim_a, lim_r, alive, _, t_fail, _, met, g, _ = rows(n)
    nl = lanes.shape[0]
    g = g * L
    gcr0 = g + nl * L
    for r in range(nl):
        for p in range(L):
            w[g + r * L + p] = lanes[r, lo + (p if p < m else 0)]
    for p in range(L):
        idx[p] = lo + p if p < m else -1
        w[gcr0 + p] = cr0[s, lo + (p if p < m else 0)]
        w[alive * L + p] = 1.0 if p < m else 0.0
        w[t_fail * L + p] = np.nan
        w[(met + n + 3) * L + p] = last_out0
    for i in range(n):
        for p in range(L):
            w[(lim_a + i) * L + p] = lim_angle[i]
            w[(lim_r + i) * L + p] = lim_rail[i]
    for j in range(2 * n):
        for p in range(L):
            w[za * L + j * L + p] = x0[j]


@njit(inline="always")
def step_unit(rhs, n, w, s, k0, k1, cst_s, D, dt, measured, tol, diverge_limit, band):
    """Integrate a unit over steps [k0, k1); stops early once no lane is alive.

    Parameters
    ----------
    rhs : jitted stage function of the plant (``_dipc.rhs`` or ``_cartpole.rhs``).
    n : int
        Subsystems (a compile-time constant of the plant); 2n + 2 state rows.
    w : ndarray ((rows + scratch) * LANES,)
        The unit's work row.
    s : int
        Its scenario.
    cst_s : ndarray (nc,)
        Plant constants of scenario s.
    D : ndarray (S, 2N + 1, n)
        Disturbance on the half-step grid.

    Returns
    -------
    int : lanes alive after the last step run.
    """
    L = LANES
    za, zs, _, dec, rok, _, _, alive, _, _, _, _, g, _ = rows(n)
    za, zs, rok, g = za * L, zs * L, rok * L, g * L
    dec, dsave = dec * L, (dec + 1) * L
    nl = 4 * n + 6
    gnb, gcr0 = g + (nl - 1) * L, g + nl * L
    hdt = 0.5 * dt
    dt6 = dt / 6.0
    n_alive = 0
    for p in range(L):
        n_alive += 1 if w[alive * L + p] > 0.0 else 0
    for k in range(k0, k1):
        if n_alive == 0:
            break
        t = k * dt
        t1 = (k + 1) * dt
        # RK4 with the reference's stage times and operation order.
        for p in range(L):
            w[rok + p] = 1.0
        _copy_rows(w, zs, za, 2 * n + 2)
        # The decay at t is the previous step's at its t + dt when the two
        # times are the same number (exp is the costliest part of it).
        if (k > 0) and (t == (k - 1) * dt + dt):
            _copy_rows(w, dec, dsave, 1)
        else:
            _decay(w, dec, gnb, gcr0, t)
        rhs(w, True, 1.0, hdt, False, D[s, 2 * k], cst_s, measured, tol)
        _decay(w, dec, gnb, gcr0, t + hdt)
        rhs(w, False, 2.0, hdt, False, D[s, 2 * k + 1], cst_s, measured, tol)
        rhs(w, False, 2.0, dt, False, D[s, 2 * k + 1], cst_s, measured, tol)
        _decay(w, dec, gnb, gcr0, t + dt)
        _copy_rows(w, dsave, dec, 1)
        rhs(w, False, 1.0, dt6, True, D[s, 2 * k + 2], cst_s, measured, tol)
        n_alive = _finish_step(w, n, t, t1, hdt, diverge_limit, band)
    return n_alive


@njit(inline="always")
def store_lane(n, w, p, s, e, z_out, met_out, code_out, tfail_out):
    """Write lane p of unit row w, element (scenario s, candidate e), to the outputs.

    z_out (S, 2n + 2, P): final (or frozen) states; met_out (S, n + 4, P):
    ITAE (n), ITAU, max |u|, total variation of u, last time outside the band;
    code_out, tfail_out (S, P): status codes and failure times (s).
    """
    L = LANES
    za, _, _, _, _, _, _, _, code, t_fail, _, met, _, _ = rows(n)
    for j in range(2 * n + 2):
        z_out[s, j, e] = w[(za + j) * L + p]
    for r in range(n + 4):
        met_out[s, r, e] = w[(met + r) * L + p]
    code_out[s, e] = np.int8(w[code * L + p])
    tfail_out[s, e] = w[t_fail * L + p]


@njit(inline="always")
def next_stop(k0, n_steps, compact):
    """End of the epoch that starts at step k0."""
    if not compact:
        return n_steps
    return min(n_steps, k0 + EPOCH)


@njit(inline="always")
def compact_units(
    n, W, Wn, idx, idxn, us, usn, n_alive, u0, U, z_out, met_out, code_out, tfail_out
):  # fmt: skip
    """Pack the surviving lanes of units [u0, u0 + U), per scenario, into as few units as possible.

    Units are grouped by scenario, in order.  Nothing happens unless some
    scenario's survivors fit in fewer units than it has.  Otherwise failed
    lanes are written out, survivors are copied, in their order, into units
    built in Wn (idxn, usn) from row u0 on, the last unit of a scenario padded
    with copies of its first lane (never alive, idx -1), and the result copied
    back to W, idx, us.

    Returns
    -------
    int : the number of units now (from u0).
    """
    L = LANES
    alive = rows(n)[7]
    need = 0
    u = u0
    while u < u0 + U:
        s, total = us[u], 0
        while u < u0 + U and us[u] == s:
            total += n_alive[u]
            u += 1
        need += (total + L - 1) // L
    if need >= U:
        return U
    n_rows = W.shape[1] // L
    nu, fill = u0, 0
    for u in range(u0, u0 + U):
        s = us[u]
        if fill > 0 and usn[nu] != s:
            _pad(Wn, idxn, nu, fill, alive, n_rows)
            nu, fill = nu + 1, 0
        for p in range(L):
            e = idx[u, p]
            if e < 0:
                continue
            if W[u, alive * L + p] > 0.0:
                for r in range(n_rows):
                    Wn[nu, r * L + fill] = W[u, r * L + p]
                idxn[nu, fill] = e
                usn[nu] = s
                fill += 1
                if fill == L:
                    nu, fill = nu + 1, 0
            else:
                store_lane(n, W[u], p, s, e, z_out, met_out, code_out, tfail_out)
    if fill > 0:
        _pad(Wn, idxn, nu, fill, alive, n_rows)
        nu += 1
    for v in range(u0, nu):
        us[v] = usn[v]
        for p in range(L):
            idx[v, p] = idxn[v, p]
        for i in range(W.shape[1]):
            W[v, i] = Wn[v, i]
    return nu - u0


@njit(inline="always")
def _pad(Wn, idxn, nu, fill, alive, n_rows):
    L = LANES
    for q in range(fill, L):
        for r in range(n_rows):
            Wn[nu, r * L + q] = Wn[nu, r * L]
        Wn[nu, alive * L + q] = 0.0
        idxn[nu, q] = -1


@njit(inline="always")
def run_units(
    rhs, n, n_scratch, unit_s, unit_lo, unit_m, x0, cst, D, lanes, cr0, dt, n_steps, measured,
    tol, lim_angle, lim_rail, diverge_limit, band, last_out0, compact, threads, z_out, met_out,
    code_out, tfail_out,
):  # fmt: skip
    """Integrate every work unit over the horizon, in epochs with compaction between them.

    Unit u starts with candidates [unit_lo[u], unit_lo[u] + unit_m[u]) of
    scenario unit_s[u] (units grouped by scenario); see :func:`step_unit`,
    :func:`store_lane` and :func:`compact_units`.  ``compact`` False runs one
    epoch (the whole horizon), with the same results bit for bit.  ``threads``
    groups of units run in parallel (numba's thread count: asked for in
    Python, which keeps this function cacheable).  Returns the number of
    compactions.
    """
    L = LANES
    total = rows(n)[13]
    U_all = unit_s.shape[0]
    W = np.zeros((U_all, (total + n_scratch) * L))
    Wn = np.empty((U_all if compact else 1, W.shape[1]))
    idx = np.empty((U_all, L), dtype=np.int64)
    idxn = np.empty((U_all, L), dtype=np.int64)
    us = unit_s.copy()
    usn = unit_s.copy()
    n_alive = np.zeros(U_all, dtype=np.int64)
    # One group of consecutive units per thread, each with its own epochs and
    # compactions: no barrier between threads until the end.
    n_groups = max(1, min(threads, U_all))
    compactions = np.zeros(n_groups, dtype=np.int64)
    for grp in prange(n_groups):
        u0 = U_all * grp // n_groups
        U = U_all * (grp + 1) // n_groups - u0
        for u in range(u0, u0 + U):
            init_unit(
                n, W[u], idx[u], unit_s[u], unit_lo[u], unit_m[u], x0, lanes, cr0, lim_angle,
                lim_rail, last_out0,
            )  # fmt: skip
        k0 = 0
        while k0 < n_steps:
            k1 = next_stop(k0, n_steps, compact)
            for u in range(u0, u0 + U):
                n_alive[u] = step_unit(
                    rhs, n, W[u], us[u], k0, k1, cst[us[u]], D, dt, measured, tol,
                    diverge_limit, band,
                )  # fmt: skip
            k0 = k1
            if k0 < n_steps:
                U_new = compact_units(
                    n, W, Wn, idx, idxn, us, usn, n_alive, u0, U, z_out, met_out, code_out,
                    tfail_out,
                )  # fmt: skip
                compactions[grp] += 1 if U_new < U else 0
                U = U_new
        for u in range(u0, u0 + U):
            for p in range(L):
                if idx[u, p] >= 0:
                    store_lane(n, W[u], p, us[u], idx[u, p], z_out, met_out, code_out, tfail_out)
    return compactions.sum()

"""The time loop shared by the plant kernels: RK4 over a block of SIMD lanes.

A lane is one (candidate, scenario) element.  A work unit is a contiguous
block of lanes of one scenario; it is integrated over the whole horizon with
its state in small local arrays (structure of arrays: row = quantity,
column = lane), so every inner loop is ``for p in range(m)`` over contiguous
memory and vectorises.  A lane that fails is frozen (its state and metrics
stop changing, selected rather than multiplied by a mask, so nothing becomes
NaN) and a unit stops once all its lanes have failed.  Lanes never interact,
so results do not depend on blocking or thread count.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from smctune.kernel._exp import exp
from smctune.kernel._layout import LANES, rows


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
def run_unit(
    rhs, n, n_scratch, s, lo, m, x0, cst, D, lanes, cr0, dt, n_steps, measured, tol, lim_angle,
    lim_rail, diverge_limit, band, last_out0, z_out, met_out, code_out, tfail_out,
):  # fmt: skip
    """Integrate lanes [lo, lo + m) of scenario s (m <= LANES) and store their results.

    Parameters
    ----------
    rhs : jitted stage function of the plant (``_dipc.rhs`` or ``_cartpole.rhs``).
    n : int
        Subsystems (a compile-time constant of the plant); 2n + 2 state rows.
    n_scratch : int
        Rows the plant's rhs uses after the shared layout.
    x0 : ndarray (2n,)
    cst : ndarray (S, nc)
        Plant constants per scenario.
    D : ndarray (S, 2N + 1, n)
        Disturbance on the half-step grid.
    lanes : ndarray (4n + 6, P)
        :func:`lane_rows`.
    cr0 : ndarray (S, P)
        c.r(0).
    lim_angle, lim_rail : ndarray (n,)
        Per coordinate: angle_limit (rail_limit) where it is in rad (m), else inf.
    z_out : ndarray (S, 2n + 2, P)
        Final (or frozen) states.
    met_out : ndarray (S, n + 4, P)
        ITAE (n), ITAU, max |u|, total variation of u, last time outside the band.
    code_out, tfail_out : ndarray (S, P)
        Status codes and failure times (s).
    """
    L = LANES
    za, zs, ka, dec, rok, lim_a, lim_r, alive, code, t_fail, _, met, g, total = rows(n)
    nz = 2 * n + 2
    nl = lanes.shape[0]
    za, zs, dec, rok, g = za * L, zs * L, dec * L, rok * L, g * L
    gnb, gcr0 = g + (nl - 1) * L, g + nl * L
    w = np.zeros((total + n_scratch) * L)
    # Lanes past m are padding: copies of the first lane, never alive, never stored.
    for r in range(nl):
        for p in range(L):
            w[g + r * L + p] = lanes[r, lo + (p if p < m else 0)]
    for p in range(L):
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
            w[za + j * L + p] = x0[j]
    cst_s = cst[s]
    hdt = 0.5 * dt
    dt6 = dt / 6.0
    for k in range(n_steps):
        t = k * dt
        t1 = (k + 1) * dt
        # RK4 with the reference's stage times and operation order.
        for p in range(L):
            w[rok + p] = 1.0
        _copy_rows(w, zs, za, nz)
        _decay(w, dec, gnb, gcr0, t)
        rhs(w, True, 1.0, hdt, False, D[s, 2 * k], cst_s, measured, tol)
        _decay(w, dec, gnb, gcr0, t + hdt)
        rhs(w, False, 2.0, hdt, False, D[s, 2 * k + 1], cst_s, measured, tol)
        rhs(w, False, 2.0, dt, False, D[s, 2 * k + 1], cst_s, measured, tol)
        _decay(w, dec, gnb, gcr0, t + dt)
        rhs(w, False, 1.0, dt6, True, D[s, 2 * k + 2], cst_s, measured, tol)
        if _finish_step(w, n, t, t1, hdt, diverge_limit, band) == 0:
            break
    for j in range(nz):
        for p in range(m):
            z_out[s, j, lo + p] = w[za + j * L + p]
    for r in range(n + 4):
        for p in range(m):
            met_out[s, r, lo + p] = w[(met + r) * L + p]
    for p in range(m):
        code_out[s, lo + p] = np.int8(w[code * L + p])
        tfail_out[s, lo + p] = w[t_fail * L + p]

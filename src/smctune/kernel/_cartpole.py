"""Closed-loop right-hand side of the single cart-pole (n = 2).

Same construction as :mod:`smctune.kernel._dipc`: a scalar transcription of
:mod:`smctune.plants.cartpole` on the Dual ``(x, x'_seen)``, following
:func:`smctune.plants._base.solve_spd` operation by operation.

State rows: x = [theta, theta', z, z'], then u, vhat.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from smctune.kernel._control import b_ratio_ok, law, rk4_store
from smctune.kernel._layout import LANES, rows
from smctune.kernel._loop import run_units
from smctune.kernel._trig import sincos

N = 2
M11, M22, ML, NMLG, NML, IM11 = range(6)


def constants(plant, params) -> np.ndarray:
    """Per-scenario constants (S, 6): M11, M22, ML = m_pole l, NMLG = (-ml) g, NML = -ml, IM11.

    ``params`` has scalar or (S,) fields, as built by
    :func:`smctune.scenarios.stack_params`.
    """
    M = plant.mass_matrix([0.0, 0.0], params)  # cos(0) = 1: m12 = m_pole l
    ml = M[0][1]
    cols = [M[0][0], M[1][1], ml, (-ml) * params.g, -ml]
    cols.append(1.0 / np.asarray(cols[0], dtype=float))
    return np.stack(np.broadcast_arrays(*[np.asarray(v, dtype=float) for v in cols]), axis=-1)


@njit(inline="always")
def _lane(x0, x1, x2, x3, u, vhat, dec, d0, d1, measured, cst, w, gi, tol):
    m11, m22, ml, nmlg, nml, im11 = cst
    s1, c1 = sincos(x0)

    # -- values --------------------------------------------------------------
    m12v = c1 * ml
    h1v = s1 * nmlg
    h2v = ((s1 * nml) * x1) * x1
    # Reciprocals instead of repeated divides (the slowest SIMD op).
    f10v = m12v * im11
    a11v = m22 - f10v * m12v
    y0v = -h1v
    y1v = -h2v - f10v * y0v
    bz = 1.0 / a11v
    fz = y1v * bz
    fth = (y0v - m12v * fz) * im11
    bth = (0.0 - m12v * bz) * im11

    am1 = fth + bth * u
    am2 = fz + bz * u
    at1 = am1 + d0
    at2 = am2 + d1
    as1 = at1 if measured else am1
    as2 = at2 if measured else am2

    # -- derivatives along (x1, as1, x3, as2) --------------------------------
    ds1 = c1 * x1
    m12d = ((-s1) * x1) * ml
    h1d = ds1 * nmlg
    q1v = s1 * nml
    q1d = ds1 * nml
    q2v = q1v * x1
    q2d = q1d * x1 + q1v * as1
    h2d = q2d * x1 + q2v * as1

    f10d = m12d * im11
    a11d = -(f10d * m12v + f10v * m12d)
    y0d = -h1d
    y1d = -h2d - (f10d * y0v + f10v * y0d)
    fzd = (y1d - fz * a11d) * bz
    fthd = (y0d - (m12d * fz + m12v * fzd)) * im11
    bzd = (0.0 - bz * a11d) * bz
    bthd = -(m12d * bz + m12v * bzd) * im11

    # -- controller ------------------------------------------------------------
    L = LANES
    c0, c1_, c2, c3 = w[gi], w[gi + L], w[gi + 2 * L], w[gi + 3 * L]
    lam, xi, beta = w[gi + 4 * L], w[gi + 6 * L], w[gi + 7 * L]
    w0, w1 = w[gi + 8 * L], w[gi + 9 * L]
    av0, av1 = w[gi + 10 * L], w[gi + 11 * L]
    ik = w[gi + 12 * L]
    s = (
        ((c0 * (x1 + lam * x0) + c1_ * (as1 + lam * x1)) + c2 * (x3 + lam * x2))
        + c3 * (as2 + lam * x3)
    ) - dec
    B = c1_ * bth + c3 * bz
    Psi = (w0 * bth + w1 * bz) + (c1_ * bthd + c3 * bzd)
    F = ((w0 * fth + w1 * fz) + (c1_ * fthd + c3 * fzd)) + lam * (c0 * x1 + c2 * x3)
    G = beta * dec
    udot, vdot = law(u, vhat, s, B, Psi, F, G, xi, ik)
    scale = av0 * abs(bth) + av1 * abs(bz)
    ok = b_ratio_ok(B, scale, tol)
    return at1, at2, udot, vdot, ok


@njit(error_model="numpy")
def rhs(w, first, wk, h, final, d, cst_s, measured, tol):
    """One RK4 stage of the cart-pole closed loop for the LANES lanes of a unit.

    Same contract as :func:`smctune.kernel._dipc.rhs` with 6 state rows,
    d (2,) and cst_s (6,).
    """
    za, zs, ka, dec, rok, _, _, _, _, _, _, _, g, _ = rows(N)
    L = LANES
    d0, d1 = d[0], d[1]
    cst = (cst_s[0], cst_s[1], cst_s[2], cst_s[3], cst_s[4], cst_s[5])
    za, zs, ka, dec, rok, g = za * L, zs * L, ka * L, dec * L, rok * L, g * L
    for p in range(LANES):
        x0, x1, x2, x3 = w[zs + p], w[zs + L + p], w[zs + 2 * L + p], w[zs + 3 * L + p]
        u, vhat = w[zs + 4 * L + p], w[zs + 5 * L + p]
        at1, at2, udot, vdot, ok = _lane(
            x0, x1, x2, x3, u, vhat, w[dec + p], d0, d1, measured, cst, w, g + p, tol
        )
        w[rok + p] = w[rok + p] if ok else 0.0
        rk4_store(w, 0, p, x1, za, zs, ka, first, wk, h, final)
        rk4_store(w, 1, p, at1, za, zs, ka, first, wk, h, final)
        rk4_store(w, 2, p, x3, za, zs, ka, first, wk, h, final)
        rk4_store(w, 3, p, at2, za, zs, ka, first, wk, h, final)
        rk4_store(w, 4, p, udot, za, zs, ka, first, wk, h, final)
        rk4_store(w, 5, p, vdot, za, zs, ka, first, wk, h, final)


@njit(parallel=True, error_model="numpy", cache=True)
def run(
    unit_s, unit_lo, unit_m, x0, cst, D, lanes, cr0, dt, n_steps, measured, tol, lim_angle,
    lim_rail, diverge_limit, band, last_out0, compact, threads, z_out, met_out, code_out,
    tfail_out,
):  # fmt: skip
    """Integrate every work unit; see :func:`smctune.kernel._loop.run_units`."""
    return run_units(
        rhs, N, 0, unit_s, unit_lo, unit_m, x0, cst, D, lanes, cr0, dt, n_steps, measured, tol,
        lim_angle, lim_rail, diverge_limit, band, last_out0, compact, threads, z_out, met_out,
        code_out, tfail_out,
    )  # fmt: skip

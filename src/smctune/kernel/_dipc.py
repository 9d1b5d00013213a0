"""Closed-loop right-hand side of the double inverted pendulum on a cart.

A hand-written, scalar transcription of :mod:`smctune.plants.dipc` evaluated
on the forward-mode :class:`smctune.dual.Dual` ``(x, x'_seen)``: every value
``*_v`` and derivative ``*_d`` below follows the same operations, in the same
order, as the Dual arithmetic in :func:`smctune.plants._base.solve_spd`, so
f, b, f' and b' are exact (no finite differences) and match the reference
to the last bit up to the 1-ulp differences of the polynomial sine.

State rows: x = [theta1, theta1', theta2, theta2', z, z'], then u, vhat.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from smctune.kernel._control import b_ratio_ok, law, rk4_store
from smctune.kernel._layout import LANES, rows
from smctune.kernel._loop import run_unit
from smctune.kernel._trig import sincos

N = 3
# Columns of the per-scenario constants, see :func:`constants`.
M11, M22, M33, A, BB, CC, AG, BG, NEG_A, NEG_CC, IM11 = range(11)


def constants(plant, params) -> np.ndarray:
    """Per-scenario constants (S, 11) of the DIPC model.

    Parameters
    ----------
    plant : DoubleInvertedPendulum
    params : DIPCParams whose fields are scalars or arrays (S,)
        As built by :func:`smctune.scenarios.stack_params`, so that every
        product below is evaluated exactly as the reference evaluates it.

    Returns
    -------
    ndarray (S, 11) in the column order M11, M22, M33, A, BB, CC, AG, BG, NEG_A, NEG_CC,
    IM11 = 1 / M11.
    """
    zero = 0.0
    M = plant.mass_matrix([zero, zero, zero], params)  # cos(0) = 1: m12 = c, m13 = a, m23 = b
    a, b, c = M[0][2], M[1][2], M[0][1]
    cols = [M[0][0], M[1][1], M[2][2], a, b, c, a * params.g, b * params.g, -a, -c]
    cols.append(1.0 / np.asarray(cols[0], dtype=float))
    return np.stack(np.broadcast_arrays(*[np.asarray(v, dtype=float) for v in cols]), axis=-1)


# Scratch rows after the shared layout: intermediates passed between the
# stage's four loops.  One long loop body is latency-bound (the out-of-order
# window holds about one iteration of it); four shorter loops overlap.
(T_S1, T_C1, T_S2, T_C2, T_S12, T_C12,
 M12V, M13V, M23V, F10V, F20V, F21V, R11, A12V, BZ, Y0V, Y1V,
 FZ, F2, F1, B2, B1, AS1, AS2, AS3, AT1, AT2, AT3,
 FZD, F2D, F1D, BZD, B2D, B1D, SCRATCH) = range(35)  # fmt: skip


@njit(inline="always")
def _trig(w, zs, sc, p):
    L = LANES
    x0, x2 = w[zs + p], w[zs + 2 * L + p]
    s1, c1 = sincos(x0)
    s2, c2 = sincos(x2)
    # theta1 - theta2 by the difference identities: a third polynomial would
    # cost ~60 flops, these 6 add at most ~2 ulp (absolute, |s|, |c| <= 1).
    s12 = s1 * c2 - c1 * s2
    c12 = c1 * c2 + s1 * s2
    w[sc + T_S1 * L + p] = s1
    w[sc + T_C1 * L + p] = c1
    w[sc + T_S2 * L + p] = s2
    w[sc + T_C2 * L + p] = c2
    w[sc + T_S12 * L + p] = s12
    w[sc + T_C12 * L + p] = c12


@njit(inline="always")
def _values(w, zs, sc, p, cst, d0, d1, d2, measured):
    # f, b and the accelerations: M(q), h(q, q') and solve_spd's elimination.
    L = LANES
    m11, m22, m33, a, bb, cc, ag, bg, neg_a, neg_cc, im11 = cst
    x1, x3, u = w[zs + L + p], w[zs + 3 * L + p], w[zs + 6 * L + p]
    s1, c1 = w[sc + T_S1 * L + p], w[sc + T_C1 * L + p]
    s2, c2 = w[sc + T_S2 * L + p], w[sc + T_C2 * L + p]
    s12, c12 = w[sc + T_S12 * L + p], w[sc + T_C12 * L + p]
    m12v = c12 * cc
    m13v = c1 * a
    m23v = c2 * bb
    h1v = ((s12 * cc) * x3) * x3 - s1 * ag
    h2v = ((s12 * neg_cc) * x1) * x1 - s2 * bg
    h3v = ((s1 * neg_a) * x1) * x1 - ((s2 * bb) * x3) * x3
    # Divisions by one number are multiplications by its reciprocal: divides
    # are the slowest SIMD op (three per stage remain).
    f10v = m12v * im11
    a11v = m22 - f10v * m12v
    a12v = m23v - f10v * m13v
    f20v = m13v * im11
    a21v = m23v - f20v * m12v
    a22v = m33 - f20v * m13v
    r11 = 1.0 / a11v
    f21v = a21v * r11
    a22v2 = a22v - f21v * a12v
    # f = M^-1 (-h)
    y0v = -h1v
    y1v = -h2v - f10v * y0v
    y2v = -h3v - f20v * y0v
    y2v2 = y2v - f21v * y1v
    bz = 1.0 / a22v2
    fz = y2v2 * bz
    f2 = (y1v - a12v * fz) * r11
    f1 = ((y0v - m12v * f2) - m13v * fz) * im11
    # b = M^-1 e, e = (0, 0, 1)
    b2 = (0.0 - a12v * bz) * r11
    b1 = ((0.0 - m12v * b2) - m13v * bz) * im11
    # Accelerations: model, true (with d) and seen by the controller.
    am1 = f1 + b1 * u
    am2 = f2 + b2 * u
    am3 = fz + bz * u
    at1 = am1 + d0
    at2 = am2 + d1
    at3 = am3 + d2
    w[sc + M12V * L + p] = m12v
    w[sc + M13V * L + p] = m13v
    w[sc + M23V * L + p] = m23v
    w[sc + F10V * L + p] = f10v
    w[sc + F20V * L + p] = f20v
    w[sc + F21V * L + p] = f21v
    w[sc + R11 * L + p] = r11
    w[sc + A12V * L + p] = a12v
    w[sc + BZ * L + p] = bz
    w[sc + Y0V * L + p] = y0v
    w[sc + Y1V * L + p] = y1v
    w[sc + FZ * L + p] = fz
    w[sc + F2 * L + p] = f2
    w[sc + F1 * L + p] = f1
    w[sc + B2 * L + p] = b2
    w[sc + B1 * L + p] = b1
    w[sc + AS1 * L + p] = at1 if measured else am1
    w[sc + AS2 * L + p] = at2 if measured else am2
    w[sc + AS3 * L + p] = at3 if measured else am3
    w[sc + AT1 * L + p] = at1
    w[sc + AT2 * L + p] = at2
    w[sc + AT3 * L + p] = at3


@njit(inline="always")
def _derivatives(w, zs, sc, p, cst):
    # f' and b' along (x1, as1, x3, as2, x5, as3): the Dual parts, op by op.
    L = LANES
    m11, m22, m33, a, bb, cc, ag, bg, neg_a, neg_cc, im11 = cst
    x1, x3 = w[zs + L + p], w[zs + 3 * L + p]
    s1, c1 = w[sc + T_S1 * L + p], w[sc + T_C1 * L + p]
    s2, c2 = w[sc + T_S2 * L + p], w[sc + T_C2 * L + p]
    s12, c12 = w[sc + T_S12 * L + p], w[sc + T_C12 * L + p]
    m12v, m13v = w[sc + M12V * L + p], w[sc + M13V * L + p]
    f10v, f20v, f21v = w[sc + F10V * L + p], w[sc + F20V * L + p], w[sc + F21V * L + p]
    r11, a12v, bz = w[sc + R11 * L + p], w[sc + A12V * L + p], w[sc + BZ * L + p]
    y0v, y1v = w[sc + Y0V * L + p], w[sc + Y1V * L + p]
    fz, f2 = w[sc + FZ * L + p], w[sc + F2 * L + p]
    b2 = w[sc + B2 * L + p]
    as1, as2 = w[sc + AS1 * L + p], w[sc + AS2 * L + p]

    d12 = x1 - x3
    m12d = ((-s12) * d12) * cc
    m13d = ((-s1) * x1) * a
    m23d = ((-s2) * x3) * bb
    ds12 = c12 * d12
    ds1 = c1 * x1
    ds2 = c2 * x3
    # h1 = c s12 w2 w2 - (a g) sin th1
    p1v = s12 * cc
    p1d = ds12 * cc
    p2v = p1v * x3
    p2d = p1d * x3 + p1v * as2
    h1d = (p2d * x3 + p2v * as2) - ds1 * ag
    # h2 = -c s12 w1 w1 - (b g) sin th2
    q1v = s12 * neg_cc
    q1d = ds12 * neg_cc
    q2v = q1v * x1
    q2d = q1d * x1 + q1v * as1
    h2d = (q2d * x1 + q2v * as1) - ds2 * bg
    # h3 = -a sin th1 w1 w1 - b sin th2 w2 w2
    r1v = s1 * neg_a
    r1d = ds1 * neg_a
    r2v = r1v * x1
    r2d = r1d * x1 + r1v * as1
    e1v = s2 * bb
    e1d = ds2 * bb
    e2v = e1v * x3
    e2d = e1d * x3 + e1v * as2
    h3d = (r2d * x1 + r2v * as1) - (e2d * x3 + e2v * as2)
    # Elimination.
    f10d = m12d * im11
    a11d = -(f10d * m12v + f10v * m12d)
    a12d = m23d - (f10d * m13v + f10v * m13d)
    f20d = m13d * im11
    a21d = m23d - (f20d * m12v + f20v * m12d)
    a22d = -(f20d * m13v + f20v * m13d)
    f21d = (a21d - f21v * a11d) * r11
    a22d2 = a22d - (f21d * a12v + f21v * a12d)
    # f'
    y0d = -h1d
    y1d = -h2d - (f10d * y0v + f10v * y0d)
    y2d = -h3d - (f20d * y0v + f20v * y0d)
    y2d2 = y2d - (f21d * y1v + f21v * y1d)
    fzd = (y2d2 - fz * a22d2) * bz
    f2d = ((y1d - (a12d * fz + a12v * fzd)) - f2 * a11d) * r11
    t0d = -h1d - (m12d * f2 + m12v * f2d)
    f1d = (t0d - (m13d * fz + m13v * fzd)) * im11
    # b'
    bzd = (0.0 - bz * a22d2) * bz
    b2d = (-(a12d * bz + a12v * bzd) - b2 * a11d) * r11
    bt0d = -(m12d * b2 + m12v * b2d)
    b1d = (bt0d - (m13d * bz + m13v * bzd)) * im11
    w[sc + FZD * L + p] = fzd
    w[sc + F2D * L + p] = f2d
    w[sc + F1D * L + p] = f1d
    w[sc + BZD * L + p] = bzd
    w[sc + B2D * L + p] = b2d
    w[sc + B1D * L + p] = b1d


@njit(inline="always")
def _control(w, za, zs, ka, dec, rok, g, sc, p, tol, first, wk, h, final):
    # The sliding surface and the law (controller.closed_loop), then RK4.
    L = LANES
    x0, x1, x2, x3 = w[zs + p], w[zs + L + p], w[zs + 2 * L + p], w[zs + 3 * L + p]
    x4, x5 = w[zs + 4 * L + p], w[zs + 5 * L + p]
    u, vhat = w[zs + 6 * L + p], w[zs + 7 * L + p]
    f1, f2, fz = w[sc + F1 * L + p], w[sc + F2 * L + p], w[sc + FZ * L + p]
    b1, b2, bz = w[sc + B1 * L + p], w[sc + B2 * L + p], w[sc + BZ * L + p]
    f1d, f2d, fzd = w[sc + F1D * L + p], w[sc + F2D * L + p], w[sc + FZD * L + p]
    b1d, b2d, bzd = w[sc + B1D * L + p], w[sc + B2D * L + p], w[sc + BZD * L + p]
    as1, as2, as3 = w[sc + AS1 * L + p], w[sc + AS2 * L + p], w[sc + AS3 * L + p]
    gi = g + p
    c0, c1, c2, c3 = w[gi], w[gi + L], w[gi + 2 * L], w[gi + 3 * L]
    c4, c5 = w[gi + 4 * L], w[gi + 5 * L]
    lam, xi, beta = w[gi + 6 * L], w[gi + 8 * L], w[gi + 9 * L]
    w0, w1, w2 = w[gi + 10 * L], w[gi + 11 * L], w[gi + 12 * L]
    av0, av1, av2 = w[gi + 13 * L], w[gi + 14 * L], w[gi + 15 * L]
    ik = w[gi + 16 * L]
    decay = w[dec + p]
    s = (
        ((((c0 * (x1 + lam * x0) + c1 * (as1 + lam * x1)) + c2 * (x3 + lam * x2))
          + c3 * (as2 + lam * x3)) + c4 * (x5 + lam * x4))
        + c5 * (as3 + lam * x5)
    ) - decay  # fmt: skip
    B = (c1 * b1 + c3 * b2) + c5 * bz
    Psi = ((w0 * b1 + w1 * b2) + w2 * bz) + ((c1 * b1d + c3 * b2d) + c5 * bzd)
    F = (((w0 * f1 + w1 * f2) + w2 * fz) + ((c1 * f1d + c3 * f2d) + c5 * fzd)) + lam * (
        (c0 * x1 + c2 * x3) + c4 * x5
    )
    udot, vdot = law(u, vhat, s, B, Psi, F, beta * decay, xi, ik)
    scale = (av0 * abs(b1) + av1 * abs(b2)) + av2 * abs(bz)
    w[rok + p] = w[rok + p] if b_ratio_ok(B, scale, tol) else 0.0
    rk4_store(w, 0, p, x1, za, zs, ka, first, wk, h, final)
    rk4_store(w, 1, p, w[sc + AT1 * L + p], za, zs, ka, first, wk, h, final)
    rk4_store(w, 2, p, x3, za, zs, ka, first, wk, h, final)
    rk4_store(w, 3, p, w[sc + AT2 * L + p], za, zs, ka, first, wk, h, final)
    rk4_store(w, 4, p, x5, za, zs, ka, first, wk, h, final)
    rk4_store(w, 5, p, w[sc + AT3 * L + p], za, zs, ka, first, wk, h, final)
    rk4_store(w, 6, p, udot, za, zs, ka, first, wk, h, final)
    rk4_store(w, 7, p, vdot, za, zs, ka, first, wk, h, final)


@njit(error_model="numpy")
def rhs(w, first, wk, h, final, d, cst_s, measured, tol):
    """One RK4 stage of the DIPC closed loop for the LANES lanes of a unit.

    Parameters
    ----------
    w : ndarray ((rows + SCRATCH) * LANES,)
        The unit's work array (:mod:`smctune.kernel._layout`, then SCRATCH
        rows): reads the stage state, the step-start state, the decay and the
        gains; updates the RK4 sum, the stage state (next stage input or,
        when ``final``, the new state) and the |B| ratio flag.
    first, final : bool
        First and last stage of the step.
    wk, h : float
        Stage weight in the RK4 sum; step (s) from za to the next stage input.
    d : ndarray (3,)
        Disturbance at the stage time (rad/s^2, rad/s^2, m/s^2).
    cst_s : ndarray (11,)
        :func:`constants` of the unit's scenario.
    measured : bool
        ``measured`` option: the controller sees x' with d.
    tol : float
        singular_tol.
    """
    L = LANES
    za, zs, ka, dec, rok, _, _, _, _, _, _, _, g, total = rows(N)
    za, zs, ka, dec, rok, g, sc = za * L, zs * L, ka * L, dec * L, rok * L, g * L, total * L
    d0, d1, d2 = d[0], d[1], d[2]
    cst = (cst_s[0], cst_s[1], cst_s[2], cst_s[3], cst_s[4], cst_s[5], cst_s[6], cst_s[7],
           cst_s[8], cst_s[9], cst_s[10])  # fmt: skip
    for p in range(LANES):
        _trig(w, zs, sc, p)
    for p in range(LANES):
        _values(w, zs, sc, p, cst, d0, d1, d2, measured)
    for p in range(LANES):
        _derivatives(w, zs, sc, p, cst)
    for p in range(LANES):
        _control(w, za, zs, ka, dec, rok, g, sc, p, tol, first, wk, h, final)


@njit(parallel=True, error_model="numpy", cache=True)
def run(
    unit_s, unit_lo, unit_m, x0, cst, D, lanes, cr0, dt, n_steps, measured, tol, lim_angle,
    lim_rail, diverge_limit, band, last_out0, z_out, met_out, code_out, tfail_out,
):  # fmt: skip
    """Integrate every work unit (one prange chunk of units per thread).

    See :func:`smctune.kernel._loop.run_unit` for the arguments; unit w covers
    lanes [unit_lo[w], unit_lo[w] + unit_m[w]) of scenario unit_s[w].
    """
    for w in prange(unit_s.shape[0]):
        run_unit(
            rhs, N, SCRATCH, unit_s[w], unit_lo[w], unit_m[w], x0, cst, D, lanes, cr0, dt, n_steps,
            measured, tol, lim_angle, lim_rail, diverge_limit, band, last_out0, z_out, met_out,
            code_out, tfail_out,
        )  # fmt: skip

"""Closed-loop right-hand side of the double inverted pendulum on a cart.

A scalar, per-lane evaluation of :mod:`smctune.plants.dipc` and
:func:`smctune.controller.closed_loop` with cheaper algebra than the
reference's Dual Gaussian elimination (same quantities, different rounding,
a few ulp).  With p = m12 = c cos(th1 - th2), q = m13 = a cos th1,
r = m23 = b cos th2 the only angle-dependent entries of the symmetric M:

* M^-1 = adj(M) / det in closed form (6 cofactors, one divide),
  b = M^-1 e (e = (0, 0, 1): the last column) and f = M^-1 (-h);
* the controller needs f' and b' only in c_v . f' and c_v . b'
  (c_v = (c2, c4, c6)).  With (M^-1)' = -M^-1 M' M^-1 and y = M^-1 c_v,
  m = M' y (M symmetric): c_v . b' = -m . b and c_v . f' = -y . h' - m . f,
  so Psi = (w - m) . b and F = (w - m) . f - y . h' + lam c_pos . x_vel,
  with M' and h' written analytically along the seen x';
* sin and cos of th1, th2 are shared by M, h and their derivatives
  (th1 - th2 by the difference identities).

State rows: x = [theta1, theta1', theta2, theta2', z, z'], then u, vhat.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from smctune.kernel._control import b_ratio_ok, law, rk4_store
from smctune.kernel._layout import LANES, rows
from smctune.kernel._loop import run_units
from smctune.kernel._trig import sincos, sincos_small, small_angles

N = 3
# Columns of the per-scenario constants, see :func:`constants`.
M11, M22, M33, A, BB, CC, AG, BG, M22M33, M11M33, M11M22 = range(11)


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
    ndarray (S, 11) in the column order M11, M22, M33, A, BB, CC, AG = a g, BG = b g,
    M22M33 = m22 m33, M11M33 = m11 m33, M11M22 = m11 m22 (the constant cofactor terms).
    """
    zero = 0.0
    M = plant.mass_matrix([zero, zero, zero], params)  # cos(0) = 1: m12 = c, m13 = a, m23 = b
    a, b, c = M[0][2], M[1][2], M[0][1]
    m11, m22, m33 = (np.asarray(M[i][i], dtype=float) for i in range(3))
    cols = [m11, m22, m33, a, b, c, a * params.g, b * params.g, m22 * m33, m11 * m33, m11 * m22]
    return np.stack(np.broadcast_arrays(*[np.asarray(v, dtype=float) for v in cols]), axis=-1)


# Scratch rows after the shared layout: intermediates passed between the
# stage's loops.  One long loop body is latency-bound (the out-of-order
# window holds about one iteration of it); shorter loops overlap.
(T_S1, T_C1, T_S2, T_C2, T_S12, T_C12,
 PM, QM, RM, S12C, AS1S, BS2S,
 F1, F2, F3, B1, B2, B3, AS1, AS2, AT1, AT2, AT3, Y1, Y2, Y3, SV,
 SCRATCH) = range(28)  # fmt: skip


@njit(inline="always")
def _store_trig(w, sc, p, s1, c1, s2, c2):
    L = LANES
    # theta1 - theta2 by the difference identities: a third polynomial would
    # cost ~60 flops, these 6 add at most ~2 ulp (absolute, |s|, |c| <= 1).
    w[sc + T_S1 * L + p] = s1
    w[sc + T_C1 * L + p] = c1
    w[sc + T_S2 * L + p] = s2
    w[sc + T_C2 * L + p] = c2
    w[sc + T_S12 * L + p] = s1 * c2 - c1 * s2
    w[sc + T_C12 * L + p] = c1 * c2 + s1 * s2


@njit(inline="always")
def _values(w, zs, dec, g, sc, p, cst, d0, d1, d2, measured):
    # M, its adjugate and determinant, h, f, b, the accelerations, y = M^-1 c_v and s.
    L = LANES
    m11, m22, m33, a, bb, cc, ag, bg, m22m33, m11m33, m11m22 = cst
    x0, x1, x2 = w[zs + p], w[zs + L + p], w[zs + 2 * L + p]
    x3, x4, x5, u = w[zs + 3 * L + p], w[zs + 4 * L + p], w[zs + 5 * L + p], w[zs + 6 * L + p]
    s1, c1 = w[sc + T_S1 * L + p], w[sc + T_C1 * L + p]
    s2, c2 = w[sc + T_S2 * L + p], w[sc + T_C2 * L + p]
    s12, c12 = w[sc + T_S12 * L + p], w[sc + T_C12 * L + p]
    gi = g + p
    cv1, cv2, cv3 = w[gi + L], w[gi + 3 * L], w[gi + 5 * L]
    pm = c12 * cc
    qm = c1 * a
    rm = c2 * bb
    # Cofactors of the symmetric M = [[m11, p, q], [p, m22, r], [q, r, m33]].
    a11 = m22m33 - rm * rm
    a22 = m11m33 - qm * qm
    a33 = m11m22 - pm * pm
    a12 = qm * rm - pm * m33
    a13 = pm * rm - m22 * qm
    a23 = pm * qm - m11 * rm
    idet = 1.0 / ((m11 * a11 + pm * a12) + qm * a13)
    # -h
    w1sq = x1 * x1
    w2sq = x3 * x3
    s12c = s12 * cc
    as1 = s1 * a
    bs2 = s2 * bb
    g1 = s1 * ag - s12c * w2sq
    g2 = s12c * w1sq + s2 * bg
    g3 = as1 * w1sq + bs2 * w2sq
    f1 = ((a11 * g1 + a12 * g2) + a13 * g3) * idet
    f2 = ((a12 * g1 + a22 * g2) + a23 * g3) * idet
    f3 = ((a13 * g1 + a23 * g2) + a33 * g3) * idet
    b1 = a13 * idet
    b2 = a23 * idet
    b3 = a33 * idet
    y1 = ((a11 * cv1 + a12 * cv2) + a13 * cv3) * idet
    y2 = ((a12 * cv1 + a22 * cv2) + a23 * cv3) * idet
    y3 = ((a13 * cv1 + a23 * cv2) + a33 * cv3) * idet
    # Accelerations: model, true (with d) and seen by the controller.
    am1 = f1 + b1 * u
    am2 = f2 + b2 * u
    am3 = f3 + b3 * u
    at1 = am1 + d0
    at2 = am2 + d1
    at3 = am3 + d2
    as1_ = at1 if measured else am1
    as2_ = at2 if measured else am2
    as3_ = at3 if measured else am3
    # s = c . (x'_seen + lam x) - c.r(0) exp(-beta t), the reference's order.
    c0, c2_, c4 = w[gi], w[gi + 2 * L], w[gi + 4 * L]
    lam = w[gi + 6 * L]
    sv = (
        ((((c0 * (x1 + lam * x0) + cv1 * (as1_ + lam * x1)) + c2_ * (x3 + lam * x2))
          + cv2 * (as2_ + lam * x3)) + c4 * (x5 + lam * x4))
        + cv3 * (as3_ + lam * x5)
    ) - w[dec + p]  # fmt: skip
    w[sc + PM * L + p] = pm
    w[sc + QM * L + p] = qm
    w[sc + RM * L + p] = rm
    w[sc + S12C * L + p] = s12c
    w[sc + AS1S * L + p] = as1
    w[sc + BS2S * L + p] = bs2
    w[sc + F1 * L + p] = f1
    w[sc + F2 * L + p] = f2
    w[sc + F3 * L + p] = f3
    w[sc + B1 * L + p] = b1
    w[sc + B2 * L + p] = b2
    w[sc + B3 * L + p] = b3
    w[sc + AS1 * L + p] = as1_
    w[sc + AS2 * L + p] = as2_
    w[sc + AT1 * L + p] = at1
    w[sc + AT2 * L + p] = at2
    w[sc + AT3 * L + p] = at3
    w[sc + Y1 * L + p] = y1
    w[sc + Y2 * L + p] = y2
    w[sc + Y3 * L + p] = y3
    w[sc + SV * L + p] = sv


@njit(inline="always")
def _control(w, za, zs, ka, dec, rok, g, sc, p, cst, tol, first, wk, h, final):
    # M' y, h', Psi, F, the law (controller.closed_loop), then RK4.
    L = LANES
    ag, bg = cst[6], cst[7]
    x1, x3, x5 = w[zs + L + p], w[zs + 3 * L + p], w[zs + 5 * L + p]
    u, vhat = w[zs + 6 * L + p], w[zs + 7 * L + p]
    c1, c2 = w[sc + T_C1 * L + p], w[sc + T_C2 * L + p]
    pm, qm, rm = w[sc + PM * L + p], w[sc + QM * L + p], w[sc + RM * L + p]
    s12c, as1, bs2 = w[sc + S12C * L + p], w[sc + AS1S * L + p], w[sc + BS2S * L + p]
    f1, f2, f3 = w[sc + F1 * L + p], w[sc + F2 * L + p], w[sc + F3 * L + p]
    b1, b2, b3 = w[sc + B1 * L + p], w[sc + B2 * L + p], w[sc + B3 * L + p]
    y1, y2, y3 = w[sc + Y1 * L + p], w[sc + Y2 * L + p], w[sc + Y3 * L + p]
    e1, e2 = w[sc + AS1 * L + p], w[sc + AS2 * L + p]
    sv = w[sc + SV * L + p]
    gi = g + p
    c0, cv1, c2_, cv2, c4, cv3 = (w[gi], w[gi + L], w[gi + 2 * L], w[gi + 3 * L], w[gi + 4 * L],
                                  w[gi + 5 * L])  # fmt: skip
    lam, xi, beta = w[gi + 6 * L], w[gi + 8 * L], w[gi + 9 * L]
    w0, w1, w2 = w[gi + 10 * L], w[gi + 11 * L], w[gi + 12 * L]
    av0, av1, av2 = w[gi + 13 * L], w[gi + 14 * L], w[gi + 15 * L]
    ik = w[gi + 16 * L]
    decay = w[dec + p]
    # M' along the seen x': p' = -c s12 (w1 - w2), q' = -a s1 w1, r' = -b s2 w2.
    w12 = x1 - x3
    dp = -(s12c * w12)
    dq = -(as1 * x1)
    dr = -(bs2 * x3)
    v1 = w0 - (dp * y2 + dq * y3)
    v2 = w1 - (dp * y1 + dr * y3)
    v3 = w2 - (dq * y1 + dr * y2)
    # h' along the seen x' (h: see plants.dipc.bias).
    w1sq = x1 * x1
    w2sq = x3 * x3
    pw = pm * w12
    q1 = x1 * e1
    q2 = x3 * e2
    h1d = (pw * w2sq + 2.0 * (s12c * q2)) - ag * (c1 * x1)
    h2d = -(pw * w1sq + 2.0 * (s12c * q1)) - bg * (c2 * x3)
    h3d = -((qm * x1) * w1sq + 2.0 * (as1 * q1)) - ((rm * x3) * w2sq + 2.0 * (bs2 * q2))
    B = (cv1 * b1 + cv2 * b2) + cv3 * b3
    Psi = (v1 * b1 + v2 * b2) + v3 * b3
    F = (((v1 * f1 + v2 * f2) + v3 * f3) - ((y1 * h1d + y2 * h2d) + y3 * h3d)) + lam * (
        (c0 * x1 + c2_ * x3) + c4 * x5
    )
    udot, vdot = law(u, vhat, sv, B, Psi, F, beta * decay, xi, ik)
    scale = (av0 * abs(b1) + av1 * abs(b2)) + av2 * abs(b3)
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
        The unit's work row (:mod:`smctune.kernel._layout`, then SCRATCH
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
    # Angles small enough for the polynomials alone (the common case): the
    # same result, bit for bit, as the full sincos, without its reduction.
    if small_angles(w, zs, zs + 2 * L):
        for p in range(LANES):
            s1, c1 = sincos_small(w[zs + p])
            s2, c2 = sincos_small(w[zs + 2 * L + p])
            _store_trig(w, sc, p, s1, c1, s2, c2)
    else:
        for p in range(LANES):
            s1, c1 = sincos(w[zs + p])
            s2, c2 = sincos(w[zs + 2 * L + p])
            _store_trig(w, sc, p, s1, c1, s2, c2)
    for p in range(LANES):
        _values(w, zs, dec, g, sc, p, cst, d0, d1, d2, measured)
    for p in range(LANES):
        _control(w, za, zs, ka, dec, rok, g, sc, p, cst, tol, first, wk, h, final)


@njit(parallel=True, error_model="numpy", cache=True)
def run(
    unit_s, unit_lo, unit_m, x0, cst, D, lanes, cr0, dt, n_steps, measured, tol, lim_angle,
    lim_rail, diverge_limit, band, last_out0, compact, threads, z_out, met_out, code_out,
    tfail_out,
):  # fmt: skip
    """Integrate every work unit; see :func:`smctune.kernel._loop.run_units`."""
    return run_units(
        rhs, N, SCRATCH, unit_s, unit_lo, unit_m, x0, cst, D, lanes, cr0, dt, n_steps, measured,
        tol, lim_angle, lim_rail, diverge_limit, band, last_out0, compact, threads, z_out,
        met_out, code_out, tfail_out,
    )  # fmt: skip

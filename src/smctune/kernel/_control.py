"""The adaptive sliding-mode law for one lane, shared by every plant kernel.

Each function mirrors :func:`smctune.controller.closed_loop` operation by
operation (same association order, no fastmath), so that a lane reproduces
the reference to the last bit wherever the plant's inputs agree.
"""

from __future__ import annotations

from numba import njit

from smctune.kernel._layout import LANES


@njit(inline="always")
def law(u, vhat, s, B, Psi, F, G, xi, inv_k):
    """Control and adaptation rates of one lane.

    Parameters
    ----------
    u : float
        Control force (N).
    vhat : float
        Adapted switching gain.
    s : float
        Sliding variable.
    B, Psi, F, G : float
        The terms of eqs. 15-18 (docs/model.md).
    xi : float
        Gain on s (1/s).
    inv_k : float
        1 / k, k the adaptation gain.

    Returns
    -------
    (udot, vdot) : tuple of float
        u' (N/s) and vhat'.
    """
    sgn = 1.0 if s > 0.0 else (-1.0 if s < 0.0 else 0.0)
    udot = -((((Psi * u + F) + G) + vhat * sgn) + xi * s) / B
    vdot = abs(s) * inv_k
    return udot, vdot


@njit(inline="always")
def b_ratio_ok(B, scale, tol):
    """True when |B| / scale >= tol; False when scale is 0 or NaN (reference: NaN ratio).

    Tested as |B| >= tol scale, which saves a divide; it can differ from the
    reference only where the ratio is within an ulp of tol.
    """
    return (scale > 0.0) & (abs(B) >= tol * scale)


@njit(inline="always")
def rk4_store(w, j, p, kj, za, zs, ka, first, wk, h, final):
    """Fold stage rate kj of state row j, lane p into the RK4 sums.

    Row ``ka`` accumulates k1 + 2 k2 + 2 k3 + k4 in the reference's order
    (``first`` starts it, ``wk`` is the stage weight).  Row ``zs`` (read by
    this stage before any store) receives the next stage's input za + h kj
    or, at the last stage (``final``), the new state za + (dt/6) ka.
    """
    i = j * LANES + p
    acc = kj if first else w[ka + i] + wk * kj
    w[ka + i] = acc
    w[zs + i] = w[za + i] + h * (acc if final else kj)

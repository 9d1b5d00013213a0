"""Linearisation at the upright equilibrium and sliding surfaces from linear designs.

On s = 0 the linearised loop is x' = (A - b K) x with K = (c A + lam c) / (c b).
Any stabilising K with a closed-loop pole at -lam maps back to a surface
c ∝ K (A + lam I)^-1 (docs/model.md), so pole-placement and LQR designs on the
linearisation give stabilising sliding surfaces: useful seeds for the search.
"""

from __future__ import annotations

import numpy as np

from smctune.dual import Dual
from smctune.plants import Plant


def linearise(plant: Plant, x_eq=None, params=None) -> tuple[np.ndarray, np.ndarray]:
    """Exact Jacobians A (2n, 2n) and b (2n,) of x' = F(x, u) at x_eq, u = 0.

    Forward-mode duals give each column exactly; the tests compare with
    finite differences.
    """
    n2 = 2 * plant.n
    x_eq = np.zeros(n2) if x_eq is None else np.asarray(x_eq, float)
    A = np.empty((n2, n2))
    for j in range(n2):
        seed = np.zeros(n2)
        seed[j] = 1.0
        f, b = plant.f_b_lists(Dual(x_eq, seed), params)
        col = np.zeros(n2)
        col[0::2] = seed[1::2]
        col[1::2] = [fi.der for fi in f]  # u = 0, so b's derivative does not enter
        A[:, j] = col
    _, b = plant.f_b(x_eq, params)
    b_u = np.zeros(n2)
    b_u[1::2] = b
    return A, b_u


def surface_from_feedback(A: np.ndarray, b: np.ndarray, K: np.ndarray, lam: float) -> np.ndarray:
    """Surface vector c (2n,) whose sliding dynamics reproduce u = -K x.

    Exact when A - b K has an eigenvalue at -lam; c is normalised to c b = 1.
    """
    c = np.linalg.solve((A + lam * np.eye(A.shape[0])).T, K)
    return c / (c @ b)


def pole_placement_gains(plant: Plant, poles, params=None) -> tuple[np.ndarray, float]:
    """(c, lam) from placing the closed-loop poles; lam = -poles[0], which must be real."""
    import scipy.signal  # slow to import; only designs need it

    A, b = linearise(plant, params=params)
    poles = np.asarray(poles, dtype=complex)
    if poles[0].imag != 0 or poles[0].real >= 0:
        raise ValueError("the first pole must be real and negative: it becomes -lam")
    K = scipy.signal.place_poles(A, b[:, None], poles).gain_matrix[0]
    lam = -poles[0].real
    return surface_from_feedback(A, b, K, lam), lam


def lqr_gains(plant: Plant, Q=None, R: float = 1.0, params=None) -> tuple[np.ndarray, float]:
    """(c, lam) from an LQR design; lam is minus the closed loop's slowest real pole."""
    import scipy.linalg  # slow to import; only designs need it

    A, b = linearise(plant, params=params)
    Q = np.eye(A.shape[0]) if Q is None else np.asarray(Q, float)
    P = scipy.linalg.solve_continuous_are(A, b[:, None], Q, np.array([[R]]))
    K = (b @ P) / R
    eig = np.linalg.eigvals(A - np.outer(b, K))
    real = eig[np.abs(eig.imag) < 1e-9].real
    if real.size == 0:
        raise ValueError("the LQR closed loop has no real pole to use as -lam")
    lam = -real.max()
    return surface_from_feedback(A, b, K, lam), lam


def zero_dynamics_poles(plant: Plant, c: np.ndarray, lam: float, params=None) -> np.ndarray:
    """Eigenvalues (1/s) of the linearised loop on s = 0, for a surface (c, lam).

    They are the 2n eigenvalues of A - b K with K = c (A + lam I) / (c b); one
    of them is -lam.
    """
    A, b = linearise(plant, params=params)
    K = c @ (A + lam * np.eye(A.shape[0])) / (c @ b)
    return np.linalg.eigvals(A - np.outer(b, K))


def zero_dynamics_max_re(A: np.ndarray, b: np.ndarray, gains: np.ndarray) -> np.ndarray:
    """Largest real part (1/s) of the sliding dynamics of each candidate, batched.

    Parameters
    ----------
    A, b : ndarray (2n, 2n), (2n,)
        Linearisation at upright (:func:`linearise`).
    gains : ndarray (P, 2n + 4)
        Gain vectors; only c and lam enter.

    Returns
    -------
    ndarray (P,)
        > 0 means these gains cannot stabilise the plant near upright; NaN
        where c b = 0 (no sliding dynamics).
    """
    gains = np.atleast_2d(np.asarray(gains, dtype=float))
    n2 = A.shape[0]
    c, lam = gains[:, :n2], gains[:, n2]
    cb = c @ b
    with np.errstate(divide="ignore", invalid="ignore"):
        K = (c @ A + lam[:, None] * c) / cb[:, None]
    Acl = A[None] - b[None, :, None] * K[:, None, :]
    out = np.full(len(gains), np.nan)
    ok = np.isfinite(K).all(axis=1)
    if ok.any():
        out[ok] = np.linalg.eigvals(Acl[ok]).real.max(axis=1)
    return out

"""Sliding surfaces from linear designs, and the linearised sliding dynamics.

On s = 0 the linearised loop is x' = (A - b K) x with K = (c A + lam c) / (c b).
Any stabilising K with a closed-loop pole at -lam maps back to a surface
c ∝ K (A + lam I)^-1 (docs/model.md), so pole-placement and LQR designs on the
linearisation give stabilising sliding surfaces: useful seeds for the search.
"""

from __future__ import annotations

import numpy as np

from smctune.plants.base import Plant
from smctune.plants.linear import linearise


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
    from smctune.controllers.lqr import lqr_gain

    A, b = linearise(plant, params=params)
    K = lqr_gain(A, b, np.eye(A.shape[0]) if Q is None else np.asarray(Q, float), R)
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


def zero_dynamics_max_re(A: np.ndarray, b: np.ndarray, gains: np.ndarray, true=None) -> np.ndarray:
    """Largest real part (1/s) of the sliding dynamics of each candidate, batched.

    Parameters
    ----------
    A, b : ndarray (2n, 2n), (2n,)
        The law's model linearised at upright (:func:`linearise`): its
        equivalent control is K = c (A + lam I) / (c b).
    gains : ndarray (P, 2n + 4)
        Gain vectors; only c and lam enter.
    true : (A, b) or None
        The plant the law acts on, when it is not the model: the eigenvalues
        are those of A_true - b_true K, the loop the law's nominal terms enforce.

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
    A_t, b_t = (A, b) if true is None else true
    Acl = A_t[None] - b_t[None, :, None] * K[:, None, :]
    out = np.full(len(gains), np.nan)
    ok = np.isfinite(K).all(axis=1)
    if ok.any():
        out[ok] = np.linalg.eigvals(Acl[ok]).real.max(axis=1)
    return out


def fit_scale(c: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float:
    """Largest |alpha| (either sign) with alpha c inside [lo, hi]; 0 if there is none."""
    best = 0.0
    for sign in (1.0, -1.0):
        v = sign * c
        with np.errstate(divide="ignore"):
            limits = np.where(v > 0, hi / v, np.where(v < 0, lo / v, np.inf))
        alpha = limits.min()
        if alpha > 0 and np.isfinite(alpha) and alpha > abs(best):
            best = sign * alpha
    return best


def linear_designs(plant, lo, hi, count, rng) -> list[np.ndarray]:
    """Up to ``count`` gain vectors with stabilising linearised sliding dynamics."""
    import scipy.signal  # slow to import; only designs need it

    n2 = 2 * plant.n
    A, b = linearise(plant)
    out = []
    for i in range(4 * count):
        if len(out) >= count:
            break
        lam = rng.uniform(max(lo[n2], 0.3), min(hi[n2], 6.0))
        try:
            if i % 2 == 0:
                others = -np.sort(rng.uniform(0.5, 15.0, n2 - 1))
                poles = np.r_[-lam, others]
                if np.unique(np.round(poles, 6)).size < poles.size:
                    continue
                K = scipy.signal.place_poles(A, b[:, None], poles).gain_matrix[0]
                c = surface_from_feedback(A, b, K, lam)
            else:
                Q = np.diag(10.0 ** rng.uniform(-1, 2, n2))
                c, lam = lqr_gains(plant, Q=Q, R=10.0 ** rng.uniform(-1, 1))
                if not lo[n2] <= lam <= hi[n2]:
                    continue
        except (ValueError, np.linalg.LinAlgError):
            continue
        alpha = fit_scale(c, lo[:n2], hi[:n2])
        if alpha == 0.0:
            continue
        c = c * alpha * rng.uniform(0.3, 0.95)
        rest = rng.uniform(lo[n2 + 1 :], hi[n2 + 1 :])
        out.append(np.r_[c, lam, rest])
    return out


def state_surface_max_re(A: np.ndarray, b: np.ndarray, c: np.ndarray, rate, true=None):
    """Largest real part (1/s) of the linearised loop on a surface s = c.x, batched.

    Equivalent control plus a linear reaching term rate * s gives
    u = -(c A + rate c) x / (c b), so x' = (A - b (c A + rate c) / (c b)) x: the
    2n - 1 sliding dynamics and the reaching mode -rate.  ``rate`` None leaves
    the reaching mode out (a law whose reaching is not linear near s = 0, such
    as the super-twisting algorithm): the eigenvalue nearest 0 is dropped.

    Parameters
    ----------
    A, b : ndarray (2n, 2n), (2n,)
    c : ndarray (P, 2n)
    rate : ndarray (P,) or None
    true : (A, b) or None
        The plant the law acts on, when it is not the law's model (A, b): the
        eigenvalues are those of A_true - b_true K with K from the model.

    Returns
    -------
    ndarray (P,), NaN where c b = 0.
    """
    c = np.atleast_2d(np.asarray(c, float))
    cb = c @ b
    r = np.zeros(len(c)) if rate is None else np.asarray(rate, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        K = (c @ A + r[:, None] * c) / cb[:, None]
    out = np.full(len(c), np.nan)
    ok = np.isfinite(K).all(axis=1)
    if ok.any():
        A_t, b_t = (A, b) if true is None else true
        eig = np.linalg.eigvals(A_t[None] - b_t[None, :, None] * K[ok][:, None, :])
        if rate is None:  # drop the s mode (at 0 on the model; near it on a true plant)
            keep = np.argsort(np.abs(eig), axis=1)[:, 1:]
            eig = np.take_along_axis(eig, keep, axis=1)
        out[ok] = eig.real.max(axis=1)
    return out

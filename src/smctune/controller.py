"""The paper's adaptive sliding-mode controller (eqs. 9-21, corrected in docs/model.md).

Gains, per candidate, in the paper's order: c1..c_{2n}, lam, k, xi, beta.
The closed-loop state is z = [x (2n), u, vhat]:

    r     = x' + lam x
    s     = c.r - c.r(0) exp(-beta t)
    u'    = -(Psi u + F + G + vhat sgn(s) + xi s) / B
    vhat' = |s| / k

with B = sum c_{2i} b_i, Psi = sum (c_{2i-1} + lam c_{2i}) b_i + c_{2i} b_i',
F = sum (c_{2i-1} + lam c_{2i}) f_i + c_{2i} f_i' + lam c_{2i-1} x_{2i},
G = beta c.r(0) exp(-beta t).  f' and b' are exact (forward-mode duals).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from smctune.plants import Plant

MEASUREMENTS = ("measured", "model")


def gain_names(n: int) -> list[str]:
    """Column names of a gain vector for a plant with n subsystems."""
    return [f"c{i + 1}" for i in range(2 * n)] + ["lam", "k", "xi", "beta"]


@dataclass(frozen=True)
class ControllerOptions:
    """How the controller measures the state and when B counts as singular.

    measurement : ``measured`` uses the true x' (accelerations, disturbance
        included); ``model`` computes accelerations from the nominal model
        f + b u, so no acceleration sensor is needed.
    singular_tol : a candidate is ``singular`` once
        |B| < singular_tol * sum_i |c_{2i} b_i| (scale-free in c).
    """

    measurement: str = "measured"
    singular_tol: float = 1e-6


@dataclass(frozen=True)
class Gains:
    """Gains of a batch of candidates, each field broadcast over the batch.

    c : ndarray (..., 2n); lam (1/s), k, xi (1/s), beta (1/s) : ndarray (...).
    """

    c: np.ndarray
    lam: np.ndarray
    k: np.ndarray
    xi: np.ndarray
    beta: np.ndarray

    @classmethod
    def from_array(cls, g: np.ndarray) -> Gains:
        """Unpack an array (..., 2n + 4) in :func:`gain_names` order."""
        g = np.asarray(g, dtype=float)
        return cls(c=g[..., :-4], lam=g[..., -4], k=g[..., -3], xi=g[..., -2], beta=g[..., -1])

    def take(self, index) -> Gains:
        """The gains of the candidates at ``index`` along the leading axis."""
        return Gains(*(getattr(self, f)[index] for f in ("c", "lam", "k", "xi", "beta")))


def interleave(x: np.ndarray, acc: np.ndarray) -> np.ndarray:
    """X' from positions-velocities x (..., 2n) and accelerations acc (..., n)."""
    xdot = np.empty(acc.shape[:-1] + (2 * acc.shape[-1],))
    xdot[..., 0::2] = x[..., 1::2]
    xdot[..., 1::2] = acc
    return xdot


def dot_c(c: np.ndarray, v: np.ndarray) -> np.ndarray:
    """sum_j c_j v_j over the last axis, summed left to right (batch-independent)."""
    acc = c[..., 0] * v[..., 0]
    for j in range(1, c.shape[-1]):
        acc = acc + c[..., j] * v[..., j]
    return acc


def measured_xdot(plant: Plant, x, u, d, params, options: ControllerOptions):
    """True x' and the x' the controller sees, each (..., 2n), plus f and b (..., n)."""
    f, b = plant.f_b(x, params)
    acc_model = f + b * u[..., None]
    xdot_true = interleave(x, acc_model + d)
    xdot_seen = xdot_true if options.measurement == "measured" else interleave(x, acc_model)
    return xdot_true, xdot_seen, f, b


def sliding_offset(plant, x0, gains: Gains, d0, params, options) -> np.ndarray:
    """c.r(0) for each candidate (...), with u(0) = 0."""
    x0 = np.broadcast_to(x0, gains.c.shape)
    _, xdot0, _, _ = measured_xdot(plant, x0, np.zeros(x0.shape[:-1]), d0, params, options)
    return dot_c(gains.c, xdot0 + gains.lam[..., None] * x0)


def closed_loop(plant: Plant, z, t, d, gains: Gains, cr0, params, options: ControllerOptions):
    """Right-hand side of the closed loop.

    Parameters
    ----------
    z : ndarray (..., 2n + 2)
        [x, u (N), vhat].
    t : float
        Time (s).
    d : ndarray (..., n)
        Disturbance at t.
    cr0 : ndarray (...)
        c.r(0).

    Returns
    -------
    zdot : ndarray (..., 2n + 2)
    s : ndarray (...)
        Sliding variable.
    b_ratio : ndarray (...)
        |B| / sum |c_{2i} b_i|; NaN when that sum is zero.
    """
    n = plant.n
    x, u, vhat = z[..., : 2 * n], z[..., 2 * n], z[..., 2 * n + 1]
    c, lam = gains.c, gains.lam
    c_pos, c_vel = c[..., 0::2], c[..., 1::2]
    xdot_true, xdot_seen, f, b = measured_xdot(plant, x, u, d, params, options)
    _, _, fdot, bdot = plant.f_b_dot(x, xdot_seen, params)

    decay = cr0 * np.exp(-gains.beta * t)
    s = dot_c(c, xdot_seen + lam[..., None] * x) - decay
    w = c_pos + lam[..., None] * c_vel
    B = dot_c(c_vel, b)
    Psi = dot_c(w, b) + dot_c(c_vel, bdot)
    F = dot_c(w, f) + dot_c(c_vel, fdot) + lam * dot_c(c_pos, x[..., 1::2])
    G = gains.beta * decay
    udot = -(Psi * u + F + G + vhat * np.sign(s) + gains.xi * s) / B
    vdot = np.abs(s) / gains.k

    scale = dot_c(np.abs(c_vel), np.abs(b))
    with np.errstate(invalid="ignore", divide="ignore"):
        b_ratio = np.where(scale > 0, np.abs(B) / scale, np.nan)
    zdot = np.concatenate([xdot_true, udot[..., None], vdot[..., None]], axis=-1)
    return zdot, s, b_ratio

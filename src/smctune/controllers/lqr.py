"""Linear-quadratic regulation on the plant linearised at its equilibrium.

Gains: the weights q1..q_{2n} (Q = diag(q)) and r (R = r), searched in log10.
No states.  For each candidate, on the nominal model x' = A x + b u:

    K = R⁻¹ bᵀ P,   P from Aᵀ P + P A - P b R⁻¹ bᵀ P + Q = 0   (scipy's solve_continuous_are)
    u = -K x

A candidate whose Riccati equation has no stabilising solution gets K = NaN,
so it fails (``diverged``) at its first step.
"""

from __future__ import annotations

import numpy as np

from smctune.controllers.base import Controller, Law, Signals


def lqr_gain(A: np.ndarray, b: np.ndarray, Q: np.ndarray, r: float) -> np.ndarray:
    """K (2n,) of the LQR with weights Q (2n, 2n) and R = r on x' = A x + b u.

    Raises ValueError (numpy's LinAlgError is one) when the Riccati equation
    has no stabilising solution.
    """
    import scipy.linalg  # slow to import; only this needs it

    P = scipy.linalg.solve_continuous_are(A, b[:, None], Q, np.array([[r]]))
    return (b @ P) / r


def _gain_or_nan(A, b, q, r):
    try:
        return lqr_gain(A, b, np.diag(q), r)
    except (np.linalg.LinAlgError, ValueError):
        return np.full(len(b), np.nan)


class LQR(Controller):
    """u = -K x with K from the continuous-time algebraic Riccati equation."""

    name = "lqr"
    title = "linear-quadratic regulator on the linearised nominal plant"
    reference = "Anderson & Moore, Optimal Control: Linear Quadratic Methods (1990)"
    law_text = """
K = R^-1 b' P,  A'P + PA - P b R^-1 b' P + Q = 0,  Q = diag(q1..q2n), R = r
u = -K x   (A, b: the nominal plant linearised at its equilibrium)
"""

    def variables(self, n):
        return [f"q{i + 1}" for i in range(2 * n)] + ["r"]

    def default_bounds(self, n):
        return {f"q{i + 1}": (1e-3, 1e5) for i in range(2 * n)} | {"r": (1e-5, 1e2)}

    def log_scaled(self, n):
        return set(self.variables(n))

    def derived_names(self, n):
        return [f"K{j + 1}" for j in range(2 * n)]

    def derive(self, gains, A, b):
        gains = np.atleast_2d(np.asarray(gains, float))
        n2 = A.shape[0]
        K = np.array([_gain_or_nan(A, b, g[:n2], g[n2]) for g in gains]).reshape(len(gains), n2)
        return {f"K{j + 1}": K[:, j] for j in range(n2)}

    def law(self, s: Signals) -> Law:
        n2 = 2 * s.n
        K = [s.gains[f"K{j + 1}"] for j in range(n2)]
        u = -sum(K[j] * s.x[j] for j in range(n2))
        return Law(u=u, udot=-sum(K[j] * s.xdot[j] for j in range(n2)))

    def zero_dynamics(self, A, b, gains):
        """The largest real part of A - b K: negative whenever the Riccati solve succeeded."""
        return self.true_zero_dynamics((A, b), (A, b), gains)

    def true_zero_dynamics(self, nominal, true, gains):
        """The largest real part of A_true - b_true K, K designed on the nominal (A, b)."""
        K = np.column_stack(list(self.derive(gains, *nominal).values()))
        A, b = true
        out = np.full(len(K), np.nan)
        ok = np.isfinite(K).all(axis=1)
        if ok.any():
            eig = np.linalg.eigvals(A[None] - b[None, :, None] * K[ok][:, None, :])
            out[ok] = eig.real.max(axis=1)
        return out

    def linear_designs(self, plant, lo, hi, count, rng):
        """None: every LQR candidate is a linear design already (uniform in log10 does it)."""
        return []

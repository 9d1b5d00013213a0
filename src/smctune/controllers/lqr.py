"""Linear-quadratic regulation on the plant linearised at its equilibrium.

Gains: the weights q1..q_{2n} and r (R = r), searched in log10.  With the option
``weights = "diagonal"`` (the default) Q = diag(q).  With ``weights = "cholesky"``
Q = L Lᵀ, L lower triangular with L_ii = √q_i and L_ij = ρ_ij √(L_ii L_jj) below
the diagonal, the correlations ``rho<i>_<j>`` (i > j) searched in [-1, 1]: every
positive definite Q whose Cholesky factor's entries are so bounded, and
ρ = 0 is the diagonal Q.  No states.  For each candidate, on the nominal model
x' = A x + b u:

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


def _gain_or_nan(A, b, Q, r):
    try:
        return lqr_gain(A, b, Q, r)
    except (np.linalg.LinAlgError, ValueError):
        return np.full(len(b), np.nan)


def cholesky_weight(q: np.ndarray, rho: np.ndarray) -> np.ndarray:
    """Q = L Lᵀ (2n, 2n) from q (2n,) > 0 and the correlations rho below L's diagonal.

    rho holds L's strictly lower entries row by row (rho21, rho31, rho32, ...):
    L_ii = √q_i, L_ij = rho_ij √(L_ii L_jj).
    """
    d = np.sqrt(np.asarray(q, float))
    L = np.diag(d)
    rows, cols = np.tril_indices(len(d), -1)
    L[rows, cols] = np.asarray(rho, float) * np.sqrt(d[rows] * d[cols])
    return L @ L.T


def feedback_max_re(A: np.ndarray, b: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Largest real part (1/s) of A - b K for each gain row of K (P, 2n); NaN where K is."""
    K = np.atleast_2d(K)
    out = np.full(len(K), np.nan)
    ok = np.isfinite(K).all(axis=1)
    if ok.any():
        eig = np.linalg.eigvals(A[None] - b[None, :, None] * K[ok][:, None, :])
        out[ok] = eig.real.max(axis=1)
    return out


FASTEST = 500.0  # 1/s: the fastest mode of a seed design (|lambda| dt = 0.5 at dt = 1 ms)


def box_weights(n2: int, count: int, rng) -> np.ndarray:
    """``count`` weight rows (q1..q2n, r), log-uniform in the ``lqr`` family's default box."""
    box = LQR().default_bounds(n2 // 2)
    names = [f"q{i + 1}" for i in range(n2)] + ["r"]
    lo, hi = (np.log10([box[v][k] for v in names]) for k in (0, 1))
    return 10.0 ** rng.uniform(lo, hi, (count, n2 + 1))


def seed_gains(A, b, weights) -> list[tuple[np.ndarray, np.ndarray]]:
    """(weights, K) of the weight rows whose LQR loop's fastest mode is under :data:`FASTEST`.

    Seeds for the initial population: the corners of the ``lqr`` box give gains whose loops
    are stiff (modes RK4 at dt = 1 ms cannot follow).
    """
    n2 = len(b)
    out = []
    for w in weights:
        K = _gain_or_nan(A, b, np.diag(w[:n2]), w[n2])
        if np.isfinite(K).all() and np.abs(np.linalg.eigvals(A - np.outer(b, K))).max() < FASTEST:
            out.append((w, K))
    return out


def state_feedback_law(s: Signals) -> Law:
    """The law u = -K x with the gains K1..K_{2n} (variables or derived), and u' = -K x'."""
    n2 = 2 * s.n
    K = [s.gains[f"K{j + 1}"] for j in range(n2)]
    u = -sum(K[j] * s.x[j] for j in range(n2))
    return Law(u=u, udot=-sum(K[j] * s.xdot[j] for j in range(n2)))


class LQR(Controller):
    """u = -K x with K from the continuous-time algebraic Riccati equation."""

    name = "lqr"
    title = "linear-quadratic regulator on the linearised nominal plant"
    reference = "Anderson & Moore, Optimal Control: Linear Quadratic Methods (1990)"
    law_text = """
K = R^-1 b' P,  A'P + PA - P b R^-1 b' P + Q = 0,  R = r
Q = diag(q1..q2n), or with weights = "cholesky" Q = L L', L_ii = sqrt(q_i),
L_ij = rho_ij sqrt(L_ii L_jj) (i > j, rho in [-1, 1])
u = -K x   (A, b: the nominal plant linearised at its equilibrium)
"""
    option_defaults = {"weights": "diagonal"}
    variable_options = {"weights": ("cholesky",)}

    def __init__(self, **options):
        super().__init__(**options)
        if self.weights not in ("diagonal", "cholesky"):
            raise ValueError(
                f"lqr: weights must be 'diagonal' or 'cholesky' (got {self.weights!r})"
            )

    def options(self):
        """The options, without the default weights: a diagonal LQR keeps the key it had."""
        return {} if self.weights == "diagonal" else {"weights": self.weights}

    def _correlations(self, n):
        rows, cols = np.tril_indices(2 * n, -1)
        return [f"rho{i + 1}_{j + 1}" for i, j in zip(rows, cols, strict=True)]

    def variables(self, n):
        rho = self._correlations(n) if self.weights == "cholesky" else []
        return [f"q{i + 1}" for i in range(2 * n)] + rho + ["r"]

    def default_bounds(self, n):
        q = {f"q{i + 1}": (1e-3, 1e5) for i in range(2 * n)}
        rho = {name: (-1.0, 1.0) for name in self._correlations(n)}
        return q | (rho if self.weights == "cholesky" else {}) | {"r": (1e-5, 1e2)}

    def log_scaled(self, n):
        return {f"q{i + 1}" for i in range(2 * n)} | {"r"}

    def derived_names(self, n):
        return [f"K{j + 1}" for j in range(2 * n)]

    def weight(self, gains_row: np.ndarray, n2: int) -> np.ndarray:
        """Q (2n, 2n) of one decision vector in :meth:`variables` order."""
        q = gains_row[:n2]
        if self.weights == "diagonal":
            return np.diag(q)
        return cholesky_weight(q, gains_row[n2:-1])

    def derive(self, gains, A, b):
        gains = np.atleast_2d(np.asarray(gains, float))
        n2 = A.shape[0]
        K = [_gain_or_nan(A, b, self.weight(g, n2), g[-1]) for g in gains]
        K = np.array(K).reshape(len(gains), n2)
        return {f"K{j + 1}": K[:, j] for j in range(n2)}

    def law(self, s: Signals) -> Law:
        return state_feedback_law(s)

    def zero_dynamics(self, A, b, gains):
        """The largest real part of A - b K: negative whenever the Riccati solve succeeded."""
        return self.true_zero_dynamics((A, b), (A, b), gains)

    def true_zero_dynamics(self, nominal, true, gains):
        """The largest real part of A_true - b_true K, K designed on the nominal (A, b)."""
        K = np.column_stack(list(self.derive(gains, *nominal).values()))
        return feedback_max_re(*true, K)

    def linear_designs(self, plant, lo, hi, count, rng):
        """Diagonal designs from the default box (:func:`box_weights`; ρ = 0 in the Cholesky
        form) inside [lo, hi] whose loops RK4 follows (:func:`seed_gains`): the same seeds as
        ``sf``'s, so that every form of linear feedback starts alike.
        """
        weights = box_weights(2 * plant.n, 20 * count, rng)
        return self.designs_from_weights(plant, lo, hi, weights, count)

    def designs_from_weights(self, plant, lo, hi, weights, count):
        """Up to ``count`` decision vectors inside [lo, hi] from weight rows (q1..q2n, r)
        (m, 2n + 1), those whose LQR loop RK4 follows, in order.
        """
        from smctune.plants.linear import linearise

        A, b = linearise(plant)
        n2 = len(b)
        designs = []
        for w, _ in seed_gains(A, b, weights):
            rho = np.zeros(len(self._correlations(plant.n)) if self.weights == "cholesky" else 0)
            g = np.r_[w[:n2], rho, w[n2]]
            if (g >= lo).all() and (g <= hi).all():
                designs.append(g)
        return designs[:count]

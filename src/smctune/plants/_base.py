"""The plant interface: Lagrangian mechanical systems in the paper's form (eq. 8).

A plant with n generalised coordinates q and one input u obeys

    M(q) q'' + h(q, q') = e u,

where h holds Coriolis, centrifugal and gravity terms.  In the paper's state
form x = [q1, q1', q2, q2', ..., qn, qn'] this reads

    x'_{2i-1} = x_{2i},    x'_{2i} = f_i(x) + b_i(x) u (+ d_i),

with f = M^-1 (-h) and b = M^-1 e.  Plants list their coordinates in state
order, so no reordering is needed.  Every function here is batched over any
leading axes and also accepts :class:`smctune.dual.Dual` inputs, which is how
the controller gets the exact time derivatives f' and b'.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, ClassVar

import numpy as np

from smctune.dual import Dual


def solve_spd(M, rhs):
    """Solve M y = rhs for a small symmetric positive-definite M given as nested lists.

    Gaussian elimination without pivoting (safe for SPD matrices), written with
    plain arithmetic so that it works elementwise on arrays and on Duals.

    Parameters
    ----------
    M : list of list, n x n entries, each broadcastable.
    rhs : list, n entries.

    Returns
    -------
    list, n entries of y.
    """
    n = len(rhs)
    A = [list(row) for row in M]
    y = list(rhs)
    for k in range(n):
        for i in range(k + 1, n):
            factor = A[i][k] / A[k][k]
            for j in range(k + 1, n):
                A[i][j] = A[i][j] - factor * A[k][j]
            y[i] = y[i] - factor * y[k]
    out = [None] * n
    for i in reversed(range(n)):
        acc = y[i]
        for j in range(i + 1, n):
            acc = acc - A[i][j] * out[j]
        out[i] = acc / A[i][i]
    return out


def split_state(x, n):
    """Split a state (..., 2n) array or Dual into coordinate and velocity lists."""
    if isinstance(x, Dual):
        q = [Dual(x.val[..., 2 * i], x.der[..., 2 * i]) for i in range(n)]
        qd = [Dual(x.val[..., 2 * i + 1], x.der[..., 2 * i + 1]) for i in range(n)]
        return q, qd
    return [x[..., 2 * i] for i in range(n)], [x[..., 2 * i + 1] for i in range(n)]


class Plant(ABC):
    """A Lagrangian plant with one input, in the paper's system class.

    Subclasses set ``name``, ``n``, ``coordinates`` (state-order names with
    units), ``Params`` (a frozen dataclass of physical parameters) and
    implement :meth:`mass_matrix`, :meth:`bias`, :meth:`input_map` and
    :meth:`potential`.
    """

    name: ClassVar[str]
    n: ClassVar[int]
    coordinates: ClassVar[tuple[str, ...]]
    units: ClassVar[tuple[str, ...]]
    Params: ClassVar[type]
    # Channels of the paper's disturbance d_i = offset_i + amplitude_i p_i(t).
    disturbance_offset: ClassVar[tuple[float, ...]]
    disturbance_amplitude: ClassVar[tuple[float, ...]]

    def __init__(self, params: Any = None):
        self.params = self.Params() if params is None else params

    # -- model, in generalised coordinates ---------------------------------
    @abstractmethod
    def mass_matrix(self, q: list, p: Any) -> list:
        """Mass matrix M(q) as nested n x n lists (kg, kg m, kg m^2)."""

    @abstractmethod
    def bias(self, q: list, qd: list, p: Any) -> list:
        """Coriolis, centrifugal and gravity terms h(q, q') (N or N m), n entries."""

    @abstractmethod
    def input_map(self, q: list, p: Any) -> list:
        """Input vector e(q): how the force u (N) enters each coordinate, n entries."""

    @abstractmethod
    def potential(self, q: list, p: Any):
        """Potential energy V(q) (J)."""

    # -- derived, shared by every plant -------------------------------------
    def f_b_lists(self, x, params=None):
        """Drift f and input gain b, n-entry lists, for an array or Dual state (..., 2n)."""
        p = self.params if params is None else params
        q, qd = split_state(x, self.n)
        M = self.mass_matrix(q, p)
        h = self.bias(q, qd, p)
        e = self.input_map(q, p)
        f = solve_spd(M, [-hi for hi in h])
        b = solve_spd(M, e)
        return f, b

    def f_b(self, x: np.ndarray, params=None) -> tuple[np.ndarray, np.ndarray]:
        """Drift f(x) and input gain b(x), each (..., n), for states x (..., 2n)."""
        x = np.asarray(x, dtype=float)
        f, b = self.f_b_lists(x, params)
        shape = x.shape[:-1]
        return (
            np.stack([np.broadcast_to(fi, shape) for fi in f], axis=-1),
            np.stack([np.broadcast_to(bi, shape) for bi in b], axis=-1),
        )

    def f_b_dot(self, x: np.ndarray, xdot: np.ndarray, params=None):
        """f, b and their exact time derivatives along xdot.

        Parameters
        ----------
        x, xdot : ndarray (..., 2n)
            State and its time derivative.

        Returns
        -------
        f, b, fdot, bdot : ndarray (..., n)
        """
        f, b = self.f_b_lists(Dual(np.asarray(x, float), np.asarray(xdot, float)), params)
        shape = np.broadcast_shapes(np.shape(x), np.shape(xdot))[:-1]

        def stack(items, part):
            return np.stack([np.broadcast_to(getattr(v, part), shape) for v in items], axis=-1)

        return stack(f, "val"), stack(b, "val"), stack(f, "der"), stack(b, "der")

    def dynamics(self, x: np.ndarray, u, d=0.0, params=None) -> np.ndarray:
        """State derivative x' (..., 2n) for force u (...) and disturbance d (..., n)."""
        f, b = self.f_b(x, params)
        acc = f + b * np.asarray(u, float)[..., None] + d
        xdot = np.empty(np.broadcast_shapes(np.shape(x), acc.shape[:-1] + (2 * self.n,)))
        xdot[..., 0::2] = x[..., 1::2]
        xdot[..., 1::2] = acc
        return xdot

    def energy(self, x: np.ndarray, params=None) -> np.ndarray:
        """Total mechanical energy (J) of states x (..., 2n)."""
        p = self.params if params is None else params
        q, qd = split_state(np.asarray(x, float), self.n)
        M = self.mass_matrix(q, p)
        kinetic = 0.0
        for i in range(self.n):
            for j in range(self.n):
                kinetic = kinetic + 0.5 * M[i][j] * qd[i] * qd[j]
        return kinetic + self.potential(q, p)

    def mass_matrix_array(self, x: np.ndarray, params=None) -> np.ndarray:
        """M(q) as an array (..., n, n) for states x (..., 2n)."""
        p = self.params if params is None else params
        x = np.asarray(x, float)
        q, _ = split_state(x, self.n)
        M = self.mass_matrix(q, p)
        shape = x.shape[:-1]
        return np.stack(
            [np.stack([np.broadcast_to(Mij, shape) for Mij in row], -1) for row in M], -2
        )

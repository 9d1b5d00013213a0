"""How a family's decision variables are searched: in their own units or in log10.

Weights such as an LQR's Q and R span decades, so the search moves their
logarithms: the genetic operators see log10(q) within log10 of the bounds.
Everything a user reads (gain files, archive columns, the Pareto set) holds
the variables in their own units; the archive also keeps the searched values
(columns ``log10_<name>``), so that a resumed run breeds from exactly the
numbers the uninterrupted one would have (log10(10**x) is not always x).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class DecisionSpace:
    """Variables, their bounds (in their own units) and which are searched as log10.

    names : tuple of variable names, in the family's order.
    lower, upper : bounds, one per variable (> 0 where ``log``).
    log : one flag per variable.
    """

    names: tuple[str, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    log: tuple[bool, ...]

    def __post_init__(self):
        for name, lo, is_log in zip(self.names, self.lower, self.log, strict=True):
            if is_log and not lo > 0:
                raise ValueError(f"{name} is searched in log10: its lower bound must be > 0")

    @property
    def search_names(self) -> list[str]:
        """Names of the searched values: ``log10_<name>`` for log-scaled variables."""
        return [f"log10_{n}" if g else n for n, g in zip(self.names, self.log, strict=True)]

    def search_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of the searched values."""
        lo, hi = np.asarray(self.lower, float), np.asarray(self.upper, float)
        mask = np.asarray(self.log, bool)
        return np.where(mask, np.log10(np.where(mask, lo, 1.0)), lo), np.where(
            mask, np.log10(np.where(mask, hi, 1.0)), hi
        )

    def to_gains(self, X: np.ndarray) -> np.ndarray:
        """Variables in their own units (P, n_var) from searched values X (P, n_var)."""
        X = np.asarray(X, float)
        if not any(self.log):
            return X
        return np.where(np.asarray(self.log, bool), 10.0**X, X)

    def to_search(self, gains: np.ndarray) -> np.ndarray:
        """Searched values from variables in their own units (seeds, gain sets)."""
        gains = np.asarray(gains, float)
        if not any(self.log):
            return gains
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(np.asarray(self.log, bool), np.log10(gains), gains)

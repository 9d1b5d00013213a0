"""Scalar functions that generated lane code calls (branch-free, so loops vectorise)."""

from __future__ import annotations

from numba import njit

from smctune.simulate.compiled._exp import exp as exp  # noqa: F401  (re-exported)
from smctune.simulate.compiled._exp import expm1
from smctune.simulate.compiled._fma import fma as fma  # noqa: F401  (re-exported)


@njit(inline="always")
def sign(x):
    """-1, 0 or 1 (float), as numpy's sign of a finite number; NaN gives 0 (the lane fails)."""
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


@njit(inline="always")
def tanh(x):
    """Hyperbolic tangent within about 2 ulp: -expm1(-2|x|) / (2 + expm1(-2|x|))."""
    m = expm1(-2.0 * abs(x))
    t = -m / (2.0 + m)
    return t if x >= 0.0 else -t


@njit(inline="always")
def saturate(u, limit):
    """U within [-limit, limit]; NaN stays NaN (as the reference's)."""
    return limit if u > limit else (-limit if u < -limit else u)

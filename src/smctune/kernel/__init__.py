"""Compiled simulation engine: the reference's contract at SIMD speed.

:func:`simulate` has exactly the semantics of :func:`smctune.simulate.simulate`
(same metrics, statuses, freezing of failed elements), computed by numba
kernels in which each (candidate, scenario) element is one SIMD lane.  Plants
without a kernel, and recorded trajectories, go to the reference.
"""

from smctune.kernel._vector import configure_wide_vectors

# Before numba is imported (see _vector); a no-op otherwise.
WIDE_VECTORS = configure_wide_vectors()

from smctune.kernel._driver import has_kernel as has_kernel  # noqa: E402
from smctune.kernel._driver import simulate as simulate  # noqa: E402

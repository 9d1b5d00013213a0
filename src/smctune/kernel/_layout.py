"""Memory layout of a work unit: one flat array, rows of LANES lanes.

Everything a stage reads or writes lives in this single array at row
offsets that are compile-time constants (``n`` is a plant constant), and the
lane loops run exactly ``LANES`` iterations.  LLVM can then prove that the
rows never overlap and vectorise the stage loop without runtime alias checks,
which it gives up on when a loop touches many separate arrays.
"""

from __future__ import annotations

from numba import njit

# Lanes per work unit: a multiple of the 8 doubles of a 512-bit vector.
# 32 keeps a unit (~50 rows) inside L1 and wastes little on padding.
LANES = 32


@njit(inline="always")
def rows(n):
    """Row offsets (in lanes) of a unit for a plant with n subsystems.

    Returns
    -------
    za, zs, ka : int
        First rows of the state at the step start, the stage state (input of
        a stage, overwritten by the next stage's input or, after the last
        stage, the new state) and the sum k1 + 2 k2 + 2 k3 + k4; 2n + 2 rows each.
    dec, rok : int
        c.r(0) exp(-beta t) at the stage time, then the same at t + dt saved for
        the next step (2 rows); 1.0 while every |B| ratio test passed.
    lim_angle, lim_rail : int
        n rows each: the angle (rail) limit for coordinates in rad (m), inf for the others.
    alive, code, t_fail : int
        1.0 while the lane runs; status code (as a float); failure time (s).
    flags : int
        4 rows of 0.0/1.0 work flags of the status check (diverged, angle, rail,
        outside the settling band).
    met : int
        n + 4 rows: ITAE (n), ITAU, max |u|, total variation of u, last time outside the band.
    g : int
        First of the 4n + 7 lane rows: :func:`smctune.kernel._loop.lane_rows`, then c.r(0).
    total : int
        Rows in all.
    """
    nz = 2 * n + 2
    za, zs, ka = 0, nz, 2 * nz
    dec = 3 * nz
    rok = dec + 2
    lim_angle = rok + 1
    lim_rail = lim_angle + n
    alive = lim_rail + n
    code = alive + 1
    t_fail = code + 1
    flags = t_fail + 1
    met = flags + 4
    g = met + n + 4
    total = g + 4 * n + 7
    return za, zs, ka, dec, rok, lim_angle, lim_rail, alive, code, t_fail, flags, met, g, total

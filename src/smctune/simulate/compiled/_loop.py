"""The time loop shared by every generated kernel: RK4 over blocks of SIMD lanes, with compaction.

A lane is one (candidate, scenario) element.  A work unit is a block of
LANES lanes of one scenario whose state lives in one row of a 2-D work array
(structure of arrays: row = quantity, column = lane), so every inner loop is
``for p in range(LANES)`` over contiguous memory and vectorises.  A lane that
fails is frozen (its state and metrics stop changing, selected rather than
multiplied by a mask, so nothing becomes NaN).

A call integrates work units over a span of steps [k0, k1).  Alone, it
runs all of them in epochs: every unit runs the same steps.  Between epochs,
if the surviving lanes of a scenario fit in fewer units, they are compacted:
failed lanes are written out and the survivors are packed, in their order,
into as few units as possible (the rest of a unit is padding, never alive and
never stored), so that failed lanes stop costing compute.  Calls on several
threads share the units instead (:func:`_run_shared`): each takes the ready
unit furthest behind, integrates it alone over a span of steps and gives it
back, and the ready units at the same step are compacted as they are taken,
so that no thread waits for another until the last units.  Lanes never
interact and a lane computes the same operations whatever lane or unit it
sits in, so results depend neither on blocking, compaction, spans nor on
which thread runs a unit.

Every function works on the kernel's layout tuple ``lay``
(:func:`~smctune.simulate.compiled._layout.make_layout`), a compile-time
constant of the generated module, and the stage function ``rhs`` of the
plant x controller pair: the helpers take them as arguments, the time loop's
own functions as globals of their kernel's copies (:func:`time_loop`).
"""

from __future__ import annotations

import types

import numpy as np
from numba import njit

from smctune import objectives
from smctune.simulate.compiled._atomic import try_lock, unlock
from smctune.simulate.compiled._fma import fma
from smctune.simulate.compiled._interface import State
from smctune.simulate.compiled._layout import (
    ALIVE,
    CODE,
    DR,
    FLAGS,
    JUMP,
    KC,
    LANE_CONST,
    LANES,
    LAST_OUT,
    LATE_PEAK,
    LIM_A,
    LIM_R,
    LS,
    MET,
    N_CONST,
    N_COORD,
    N_EFFORT_ROWS,
    N_LANE,
    N_METRICS_EXTRA,
    N_RATES,
    N_SIG,
    NR,
    NZ,
    PACKED,
    RH,
    ROK,
    SIG,
    T_FAIL,
    TIME,
    TOTAL,
    U_ROW,
    UDOT,
    UH,
    ZA,
    ZS,
)
from smctune.simulate.compiled._ops import saturate, unliteral

# Steps per epoch: a failed lane costs at most this many more steps.
EPOCH = 32

# One kernel's layout tuple, stage functions and time-loop functions.  The functions that
# :func:`time_loop` compiles per kernel read them as globals, and each kernel's copies of those
# functions see its own values, which numba takes as compile-time constants (as any global).
LAY: tuple = ()
# Facts of the layout as globals of their own: numba drops a branch on a global constant
# before typing it (a kernel's dead branches then cost no compile time), not one on lay[...].
PACKED_LANES = False  # lay[PACKED]: lanes of their own scenarios
COMPUTED_U = False  # lay[U_ROW] >= lay[N_RATES]: u is computed from the state, not integrated
RHS = OUTPUT = FINISH_STEP = INTEGRATE = START = STORE = PACK = MERGE = None

# The per-step metric updates, from the one definition both engines use.
trapezoid = njit(inline="always")(objectives.trapezoid)
effort_step = njit(inline="always")(objectives.effort_step)


def _row_reader(count: int):
    """``rows(w, first, L)``: ``count`` values L apart from ``first``, as a tuple.

    numba builds no tuple in a loop, so the reader is written for the table's
    row count (:data:`N_EFFORT_ROWS`): one lane's effort rows, as effort_step takes them.
    """
    reads = "".join(f"w[first + {r} * L], " for r in range(count))
    source = f"def rows(w, first, L):\n    return ({reads})\n"
    namespace: dict = {}
    exec(compile(source, f"<effort rows {count}>", "exec"), namespace)  # noqa: S102
    return namespace["rows"]


effort_rows = njit(inline="always")(_row_reader(N_EFFORT_ROWS))


@njit(inline="always")
def rk4_store(w, j, p, kj, za, zs, ka, first, wk, h, final):
    """Fold stage rate kj of state row j, lane p into the RK4 sums.

    Row ``ka`` accumulates k1 + 2 k2 + 2 k3 + k4 in the reference's order
    (``first`` starts it, ``wk`` is the stage weight).  Row ``zs`` (read by
    this stage before any store) receives the next stage's input za + h kj
    or, at the last stage (``final``), the new state za + (dt/6) ka.  Both
    are fused multiply-adds (one rounding).
    """
    i = j * LANES + p
    acc = kj if first else fma(wk, kj, w[ka + i])
    w[ka + i] = acc
    w[zs + i] = fma(h, acc if final else kj, w[za + i])


@njit(inline="always")
def _copy_rows(w, dst, src, count):
    for i in range(count * LANES):
        w[dst + i] = w[src + i]


@njit(inline="always")
def _copy_row(dst, src):
    # An explicit loop: a slice assignment compiles numba's shape-mismatch error message
    # (string formatting), several seconds of every kernel's compile.
    for i in range(dst.shape[0]):
        dst[i] = src[i]


def finish_step(w, t, t1, hdt, late, jumped, diverge_limit, band, deadline, usat):
    """Status of the new states (rows zs) and metric updates of the lanes still alive.

    The effort metrics are of the u the actuator delivers, sat(u) within ``usat``;
    ``jumped``: the step starts at a sample, where u changed by the jump row.

    Status as :func:`smctune.simulate.reference.check_state` (singular >
    diverged > angle > rail: a singular law causes whatever else fails in
    that step); a lane that fails keeps its step-start state and metrics.
    Loops run row by row so that each one vectorises.  Returns the number of
    lanes alive.  Compiled per kernel (:func:`time_loop`).
    """
    lay = LAY
    L = LANES
    n, nz = lay[N_COORD], lay[NZ]
    za, zs, rok = lay[ZA] * L, lay[ZS] * L, lay[ROK] * L
    lim_a, lim_r = lay[LIM_A] * L, lay[LIM_R] * L
    alive, code, t_fail, met = lay[ALIVE] * L, lay[CODE] * L, lay[T_FAIL] * L, lay[MET] * L
    flags = lay[FLAGS] * L
    f_bad, f_ang, f_rail, f_out = flags, flags + L, flags + 2 * L, flags + 3 * L
    peak = flags + 4 * L
    u_row, udot, jmp = lay[U_ROW] * L, lay[UDOT] * L, lay[JUMP] * L
    for i in range(5 * L):
        w[flags + i] = 0.0
    for j in range(2 * n):
        for p in range(L):
            a = abs(w[zs + j * L + p])
            w[f_bad + p] = w[f_bad + p] if (a <= diverge_limit) & (a < np.inf) else 1.0
    for p in range(L):
        a = abs(w[zs + u_row + p])
        w[f_bad + p] = w[f_bad + p] if (a <= diverge_limit) & (a < np.inf) else 1.0
    for i in range(n):
        for p in range(L):
            q = abs(w[zs + 2 * i * L + p])
            w[f_ang + p] = 1.0 if q > w[lim_a + i * L + p] else w[f_ang + p]
            w[f_rail + p] = 1.0 if q > w[lim_r + i * L + p] else w[f_rail + p]
            w[f_out + p] = 1.0 if q > band else w[f_out + p]
            w[peak + p] = q if q > w[peak + p] else w[peak + p]
    n_alive = 0
    m = met + n * L  # the effort metrics' rows, the last time outside the band, the late peak
    due = t1 > deadline
    for p in range(L):
        c = 2.0 if not (w[rok + p] > 0.0) else (
            1.0 if w[f_bad + p] > 0.0 else (
                3.0 if w[f_ang + p] > 0.0 else (4.0 if w[f_rail + p] > 0.0 else 0.0)
            )
        )  # fmt: skip
        was = w[alive + p] > 0.0
        fails = was & (c != 0.0)
        w[code + p] = c if fails else w[code + p]
        w[t_fail + p] = t1 if fails else w[t_fail + p]
        good = was & (c == 0.0)
        w[alive + p] = 1.0 if good else 0.0
        n_alive += 1 if good else 0
        old = effort_rows(w, m + p, L)
        u0, u1 = saturate(w[za + u_row + p], usat), saturate(w[zs + u_row + p], usat)
        jump = w[jmp + p] if jumped else 0.0
        new = effort_step(old, hdt, t, t1, u0, u1, jump, late, w[udot + p])
        for r in range(N_EFFORT_ROWS):
            w[m + r * L + p] = new[r] if good else old[r]
        last = w[m + LAST_OUT * L + p]
        w[m + LAST_OUT * L + p] = t1 if good & (w[f_out + p] > 0.0) else last
        top = w[m + LATE_PEAK * L + p]
        w[m + LATE_PEAK * L + p] = w[peak + p] if good & due & (w[peak + p] > top) else top
    for i in range(n):
        for p in range(L):
            e_old = abs(w[za + 2 * i * L + p])
            e_new = abs(w[zs + 2 * i * L + p])
            old = w[met + i * L + p]
            new = trapezoid(old, hdt, t, t1, e_old, e_new)
            w[met + i * L + p] = new if w[alive + p] > 0.0 else old
    for p in range(L):  # lanes outside, rows inside: LLVM makes this masked vector stores
        if w[alive + p] > 0.0:
            for j in range(nz):
                w[za + j * L + p] = w[zs + j * L + p]
    return n_alive


@njit(inline="always")
def _element(lay, s, q, P):
    """(scenario, candidate) of element q of a unit: of scenario s, candidate q; in a
    packed kernel, element q of the scenario-major list of S * P, (q // P, q % P).
    """
    if lay[PACKED]:
        return q // P, q % P
    return s, q


@njit(inline="always")
def lane_scenario(lay, w, p, s):
    """The scenario of lane p of unit row w: the unit's s, or in a packed kernel its own."""
    return int(w[lay[LS] * LANES + p]) if lay[PACKED] else s


@njit(inline="always")
def init_unit(lay, w, idx, s, lo, m, x0, lanes, lim_angle, lim_rail, last_out0, cst):
    """Fill unit work row w with elements [lo, lo + m) of scenario s (m <= LANES).

    An element is a candidate of scenario s; in a packed kernel, element q of
    the scenario-major list of every (scenario, candidate) (:func:`_element`),
    whose scenario constants cst (S, n_const) and scenario go to the lane's rows.
    Lanes past m are padding: copies of the first lane, never alive, never
    stored (idx -1).  idx (LANES,) receives each lane's candidate; lanes
    (S, n_lane, P) holds every element's constants, x0 (S, NZ) and last_out0
    (S,) each scenario's initial state and its initial settling mark.
    """
    L = LANES
    n = lay[N_COORD]
    g = lay[LANE_CONST] * L
    P = lanes.shape[2]
    alive, t_fail, met = lay[ALIVE] * L, lay[T_FAIL] * L, lay[MET] * L
    for p in range(L):
        sc, e = _element(lay, s, lo + (p if p < m else 0), P)
        for r in range(lay[N_LANE]):
            w[g + r * L + p] = lanes[sc, r, e]
        idx[p] = e if p < m else -1
        w[alive + p] = 1.0 if p < m else 0.0
        w[t_fail + p] = np.nan
        w[lay[TIME] * L + p] = np.nan
        w[lay[UDOT] * L + p] = 0.0
        w[met + (n + 6) * L + p] = last_out0[sc]
        w[met + (n + 7) * L + p] = 0.0
        for j in range(lay[NZ]):
            w[lay[ZA] * L + j * L + p] = x0[sc, j]
        if lay[PACKED]:
            for j in range(lay[N_CONST]):
                w[lay[KC] * L + j * L + p] = cst[sc, j]
            w[lay[LS] * L + p] = sc
    for i in range(n):
        for p in range(L):
            w[lay[LIM_A] * L + i * L + p] = lim_angle[i]
            w[lay[LIM_R] * L + i * L + p] = lim_rail[i]


@njit(inline="always")
def _lane_disturbance(lay, w, D, h):
    """A packed kernel's disturbance rows: each lane's D (S, 2N + 1, n) at half-step h."""
    L = LANES
    dr = lay[DR] * L
    for p in range(L):
        s = lane_scenario(lay, w, p, 0)
        for i in range(lay[N_COORD]):
            w[dr + i * L + p] = D[s, h, i]


@njit(inline="always")
def _lane_noise(lay, w, NU, k, noisy):
    """A packed kernel's noise rows: each lane's NU (S, N + 1, 3n) at step k (zeros when
    not ``noisy``).
    """
    L = LANES
    nr = lay[NR] * L
    for p in range(L):
        s = lane_scenario(lay, w, p, 0)
        for j in range(3 * lay[N_COORD]):
            w[nr + j * L + p] = NU[s, k, j] if noisy else NU[0, 0, j]


def integrate_unit(w, s, k0, k1, inputs, dt, law, limits, late0, record, traj, idx):
    """Integrate a unit over steps [k0, k1); stops early once no lane is alive.

    A sampled-data law (``period`` > 0 steps) is evaluated at the sampling
    steps only, by one first stage with nothing integrated (its u and rates go
    to the held rows, its signals, u' and singularity test as in any first
    stage); the steps are then integrated with u held and the law's states
    still, which advance by forward Euler over the period at the next sample,
    as in the reference.  Under a computation delay of ``delay`` samples the
    actuator gets the u the law sent ``delay`` samples before
    (:func:`_send_start`, :func:`_send_finish`).

    Compiled per kernel (:func:`time_loop`), with the kernel's :data:`LAY`,
    :data:`RHS` and :data:`OUTPUT`.

    Parameters
    ----------
    w : ndarray (total * LANES,), the unit's work row.
    s : int, its scenario.
    inputs, law, limits : the named tuples of :mod:`._interface`
        (``Inputs``, ``Law``, ``KernelLimits``); NU of zeros means exact
        sensors (only the two-model kernel reads it).
    late0 : the second half of the horizon starts here (s).
    record, traj, idx : when ``record``, every step's state rows and the law's
        signals go to traj (S, P, N + 1, nz + n_signals) at the lanes'
        candidates idx (LANES,).

    Returns
    -------
    int : lanes alive after the last step run.
    """
    lay, rhs, output = LAY, RHS, OUTPUT
    L = LANES
    za, zs, rok, alive = lay[ZA] * L, lay[ZS] * L, lay[ROK] * L, lay[ALIVE] * L
    cst, D, NU = inputs.cst, inputs.D, inputs.NU
    cst_s = cst[s]
    measured, tol, usat, rlim, period, delay = law
    diverge_limit, band, deadline = limits.diverge_limit, limits.band, limits.settling_time_max
    hdt = 0.5 * dt
    dt6 = dt / 6.0
    held = period > 0
    delayed = delay > 0
    # first and final as values: one compiled rhs, which branches on them once per stage,
    # not per lane (generate.STAGE_VARIANTS).  As literals, each (first, final) pair compiled
    # a whole rhs of its own.
    yes, no = unliteral(True), unliteral(False)
    nl = idx.shape[0]  # LANES, as a value the compiler cannot fold (see all_small)
    noisy = NU.shape[0] > 1 or NU.shape[1] > 1
    n_alive = 0
    for p in range(L):
        n_alive += 1 if w[alive + p] > 0.0 else 0
    for k in range(k0, k1):
        if n_alive == 0:
            break
        t = k * dt
        t1 = (k + 1) * dt
        nu = NU[s, k] if noisy else NU[0, 0]
        if PACKED_LANES:
            _lane_noise(lay, w, NU, k, noisy)
        for p in range(L):
            w[rok + p] = 1.0
        sample = held and k % period == 0
        if sample:  # a sample: one first stage, nothing integrated
            _copy_rows(w, lay[JUMP] * L, za + lay[U_ROW] * L, 1)  # the u delivered until now
            if delayed:
                _restore_law_u(lay, w, k)
            _advance_held(lay, w, k, period * dt)
            if delayed:
                _send_start(lay, w, delay)
            _copy_rows(w, zs, za, lay[NZ])
            # hold: False, as a value (not held), like first and final: every call of rhs
            # shares one compiled stage function.
            if PACKED_LANES:
                _lane_disturbance(lay, w, D, 2 * k)
            rhs(w, yes, 1.0, 0.0, no, t, D[s, 2 * k], nu, cst_s, measured, tol, usat, rlim,
                not held, delayed, nl)  # fmt: skip
            if delayed:
                _send_finish(lay, w)
            if COMPUTED_U:  # held from t on
                _copy_rows(w, za + lay[U_ROW] * L, lay[UH] * L, 1)
            _jump(lay, w, usat)
        # RK4 with the reference's stage times and operation order.
        _copy_rows(w, zs, za, lay[NZ])
        d1, d2, d3 = D[s, 2 * k], D[s, 2 * k + 1], D[s, 2 * k + 2]
        if PACKED_LANES:
            _lane_disturbance(lay, w, D, 2 * k)
        rhs(w, yes, 1.0, hdt, no, t, d1, nu, cst_s, measured, tol, usat, rlim, held,
            delayed, nl)  # fmt: skip
        if PACKED_LANES:
            _lane_disturbance(lay, w, D, 2 * k + 1)
        rhs(w, no, 2.0, hdt, no, t + hdt, d2, nu, cst_s, measured, tol, usat, rlim, held,
            delayed, nl)  # fmt: skip
        rhs(w, no, 2.0, dt, no, t + hdt, d2, nu, cst_s, measured, tol, usat, rlim, held,
            delayed, nl)  # fmt: skip
        if PACKED_LANES:
            _lane_disturbance(lay, w, D, 2 * k + 2)
        rhs(w, no, 1.0, dt6, yes, t + dt, d3, nu, cst_s, measured, tol, usat, rlim, held,
            delayed, nl)  # fmt: skip
        # u at t + dt as the next step's first stage sees it: with its sample of the noise.
        if PACKED_LANES:
            _lane_noise(lay, w, NU, k + 1, noisy)
        output(w, t1, NU[s, k + 1] if noisy else nu, cst_s, held, nl)
        if record:
            _record_signals(lay, w, s, k, traj, idx)
        late = 1.0 if t >= late0 else 0.0
        jumped = sample and k > 0  # at k = 0 nothing was delivered before
        n_alive = FINISH_STEP(w, t, t1, hdt, late, jumped, diverge_limit, band, deadline, usat)
        if record:
            _record_states(lay, w, s, k + 1, traj, idx)
    return n_alive


@njit(inline="always")
def _jump(lay, w, usat):
    """After a sample: the jump row, which held the u delivered before it, becomes
    |sat(u now) - sat(u before)|, the step of the delivered u at the sample.
    """
    L = LANES
    jmp, u = lay[JUMP] * L, (lay[ZA] + lay[U_ROW]) * L
    for p in range(L):
        w[jmp + p] = abs(saturate(w[u + p], usat) - saturate(w[jmp + p], usat))


@njit(inline="always")
def _advance_held(lay, w, k, period_s):
    """At a sampled-data law's sample k > 0: its states by forward Euler over the period.

    z += period_s * (the rates held since the last sample), in lanes still alive.
    """
    L = LANES
    za, rh, alive = lay[ZA] * L, lay[RH] * L, lay[ALIVE] * L
    if k > 0:
        for j in range(2 * lay[N_COORD], lay[N_RATES]):
            r = rh + (j - 2 * lay[N_COORD]) * L
            for p in range(L):
                i = za + j * L + p
                w[i] = fma(period_s, w[r + p], w[i]) if w[alive + p] > 0.0 else w[i]


@njit(inline="always")
def _restore_law_u(lay, w, k):
    """At sample k > 0 of a delayed law whose u is a state: its own u back into the state row.

    Between samples that row holds the u the actuator has (:func:`_send_finish`);
    the law's own u, sent at the last sample, is the first sent row.
    """
    L = LANES
    if k > 0 and lay[U_ROW] < lay[N_RATES]:
        u, sent, alive = (lay[ZA] + lay[U_ROW]) * L, lay[TOTAL] * L, lay[ALIVE] * L
        for p in range(L):
            w[u + p] = w[sent + p] if w[alive + p] > 0.0 else w[u + p]


@njit(inline="always")
def _send_start(lay, w, delay):
    """Before a delayed law's sample: the u sent ``delay`` samples ago reaches the actuator.

    The sent rows (``delay`` rows after the layout's, newest first, 0 before
    anything was sent) move down one; the oldest goes to the held row uh, which
    the sample's stage reads as the actuator's u (``delayed``), and to the
    first sent row, until :func:`_send_finish` puts the law's new u there.
    """
    L = LANES
    sent, uh = lay[TOTAL] * L, lay[UH] * L
    for p in range(L):
        w[uh + p] = w[sent + (delay - 1) * L + p]
    for r in range(delay - 1, 0, -1):
        for p in range(L):
            w[sent + r * L + p] = w[sent + (r - 1) * L + p]
    for p in range(L):
        w[sent + p] = w[uh + p]


@njit(inline="always")
def _send_finish(lay, w):
    """After a delayed law's sample: its new u is sent, the actuator's u held until the next.

    The law's u (its state row, or the held row its sample wrote) goes to the
    first sent row; the actuator's u (there since :func:`_send_start`) to the
    held row and, for a law whose u is a state, to that state's row, so that
    the plant, the metrics and a recording see it (the row stands still while
    the law is held; :func:`_restore_law_u` puts the law's own u back).
    """
    L = LANES
    sent, uh, u = lay[TOTAL] * L, lay[UH] * L, (lay[ZA] + lay[U_ROW]) * L
    is_state = lay[U_ROW] < lay[N_RATES]
    for p in range(L):
        law_u = w[u + p] if is_state else w[uh + p]
        w[uh + p] = w[sent + p]
        w[sent + p] = law_u
    if is_state:
        alive = lay[ALIVE] * L
        for p in range(L):
            w[u + p] = w[uh + p] if w[alive + p] > 0.0 else w[u + p]


@njit(inline="always")
def _record_signals(lay, w, s, k, traj, idx):
    # The law's signals at the step's start, for the lanes that began it alive.
    L = LANES
    alive, sig, nz = lay[ALIVE] * L, lay[SIG] * L, lay[NZ]
    for p in range(L):
        if idx[p] >= 0 and w[alive + p] > 0.0:
            for r in range(lay[N_SIG]):
                traj[s, idx[p], k, nz + r] = w[sig + r * L + p]


@njit(inline="always")
def _record_states(lay, w, s, k, traj, idx):
    # The state after a step, for the lanes still alive.
    L = LANES
    alive, za = lay[ALIVE] * L, lay[ZA] * L
    for p in range(L):
        if idx[p] >= 0 and w[alive + p] > 0.0:
            for j in range(lay[NZ]):
                traj[s, idx[p], k, j] = w[za + j * L + p]


@njit(inline="always")
def no_output(w, t, nu, cst, hold, nl):
    """The ``output`` of laws whose u is a state: nothing to compute."""


@njit(inline="always")
def store_lane(lay, w, p, s, e, z_out, met_out, code_out, tfail_out):
    """Write lane p of unit row w, element (scenario s, candidate e), to the outputs.

    z_out (S, nz, P): final (or frozen) states; met_out (S, n + 7, P): the
    metric rows (:func:`~smctune.simulate.compiled._layout.make_layout`);
    code_out, tfail_out (S, P): status codes and failure times (s).
    """
    L = LANES
    s = lane_scenario(lay, w, p, s)
    for j in range(lay[NZ]):
        z_out[s, j, e] = w[(lay[ZA] + j) * L + p]
    for r in range(lay[N_COORD] + N_METRICS_EXTRA):
        met_out[s, r, e] = w[(lay[MET] + r) * L + p]
    code_out[s, e] = np.int8(w[lay[CODE] * L + p])
    tfail_out[s, e] = w[lay[T_FAIL] * L + p]


def compact_units(W, Wn, idx, idxn, us, usn, n_alive, U, out):
    """Pack the surviving lanes of units [0, U), per scenario, into as few units as possible.

    Units are grouped by scenario, in order.  Nothing happens unless some
    scenario's survivors fit in fewer units than it has.  Otherwise failed
    lanes are written out, survivors are copied, in their order, into units
    built in Wn (idxn, usn), the last unit of a scenario padded with copies of
    its first lane (never alive, idx -1), and the result copied back to W,
    idx, us.  Compiled per kernel (:func:`time_loop`).

    Returns
    -------
    int : the number of units now.
    """
    lay = LAY
    L = LANES
    alive = lay[ALIVE]
    need = 0
    u = 0
    while u < U:
        s, total = us[u], 0
        while u < U and us[u] == s:
            total += n_alive[u]
            u += 1
        need += (total + L - 1) // L
    if need >= U:
        return U
    n_rows = W.shape[1] // L
    nu, fill = 0, 0
    for u in range(U):
        s = us[u]
        if fill > 0 and usn[nu] != s:
            _pad(Wn, idxn, nu, fill, alive, n_rows)
            nu, fill = nu + 1, 0
        nu, fill = _pack_lanes(lay, W, u, s, idx, Wn, idxn, usn, nu, fill, out)
    if fill > 0:
        _pad(Wn, idxn, nu, fill, alive, n_rows)
        nu += 1
    for v in range(nu):
        us[v] = usn[v]
        for p in range(L):
            idx[v, p] = idxn[v, p]
        for i in range(W.shape[1]):
            W[v, i] = Wn[v, i]
    return nu


@njit(inline="always")
def _pack_lanes(lay, W, u, s, idx, Wn, idxn, usn, nu, fill, out):
    """Unit u's survivors (scenario s) into the packed units Wn from lane ``fill`` of unit
    ``nu`` on, in lane order; its failed lanes are written out.  Returns the new (nu, fill).
    """
    L = LANES
    alive, n_rows = lay[ALIVE], W.shape[1] // L
    z_out, met_out, code_out, tfail_out = out
    for p in range(L):
        e = idx[u, p]
        if e < 0:
            continue
        if W[u, alive * L + p] > 0.0:
            for r in range(n_rows):
                Wn[nu, r * L + fill] = W[u, r * L + p]
            idxn[nu, fill] = e
            usn[nu] = s
            fill += 1
            if fill == L:
                nu, fill = nu + 1, 0
        else:
            store_lane(lay, W[u], p, s, e, z_out, met_out, code_out, tfail_out)
    return nu, fill


@njit(inline="always")
def _pad(Wn, idxn, nu, fill, alive, n_rows):
    L = LANES
    for q in range(fill, L):
        for r in range(n_rows):
            Wn[nu, r * L + q] = Wn[nu, r * L]
        Wn[nu, alive * L + q] = 0.0
        idxn[nu, q] = -1


def new_state(lay, U: int, compact: bool, delay: int = 0) -> State:
    """The work arrays of U units (:class:`~smctune.simulate.compiled._interface.State`).

    A unit's row holds the layout's rows and, under a computation delay, ``delay``
    rows of the u its law sent (0 before the first).
    """
    W = np.zeros((U, (lay[TOTAL] + delay) * LANES))
    Wn = np.empty((U if compact else 1, W.shape[1]))
    idx = np.empty((U, LANES), dtype=np.int64)
    return State(W, Wn, idx, np.empty_like(idx), np.zeros(U, np.int64), np.zeros(U, np.int64),
                 np.zeros(U, np.int64))  # fmt: skip


def start_unit(w, idx_u, s, lo, m, inputs, limits, record, traj):
    """Build unit row w at t = 0: candidates [lo, lo + m) of scenario s (:func:`init_unit`).

    Compiled per kernel (:func:`time_loop`).
    """
    lay, output = LAY, OUTPUT
    L = LANES
    x0, cst, NU, lanes = inputs.x0, inputs.cst, inputs.NU, inputs.lanes
    lim_angle, lim_rail, last_out0 = limits.lim_angle, limits.lim_rail, limits.last_out0
    za, zs, u_row = lay[ZA] * L, lay[ZS] * L, lay[U_ROW] * L
    noisy = NU.shape[0] > 1 or NU.shape[1] > 1
    init_unit(lay, w, idx_u, s, lo, m, x0, lanes, lim_angle, lim_rail, last_out0, cst)
    if COMPUTED_U:  # u(0) too
        _copy_rows(w, zs, za, lay[NZ])
        if PACKED_LANES:
            _lane_noise(lay, w, NU, 0, noisy)
        output(w, 0.0, NU[s, 0] if noisy else NU[0, 0], cst[s], False, idx_u.shape[0])
        _copy_rows(w, za + u_row, zs + u_row, 1)
    if record:
        _record_states(lay, w, s, 0, traj, idx_u)


def store_unit(w, idx_u, s, out):
    """Write every real lane of unit row w (scenario s) to the outputs.

    Compiled per kernel (:func:`time_loop`).
    """
    lay = LAY
    z_out, met_out, code_out, tfail_out = out
    for p in range(LANES):
        if idx_u[p] >= 0:
            store_lane(lay, w, p, s, idx_u[p], z_out, met_out, code_out, tfail_out)


# A shared schedule (int64): [lock, span, status (U), step (U)].  A unit is ready to be
# taken, held by one thread, or done (its lanes stored, or merged into another unit).
READY, HELD, DONE = 0, 1, 2


@njit(inline="always")
def _lock(sched):
    while not try_lock(sched):
        pass


def merge_group(state, sched, U, best, out):
    """Pack the survivors of the ready units at unit ``best``'s step and scenario.

    Called under the schedule's lock.  The group's failed lanes are written
    out and its survivors, in unit then lane order, fill as few of its units
    as possible (the lowest-numbered ones; the rest are done), as
    :func:`compact_units` packs a scenario.  Lanes never interact, so which
    units meet here does not change any result.  Compiled per kernel
    (:func:`time_loop`).

    Returns
    -------
    (int, int) : the group's first unit (now to be taken), and 1 if it
    shrank, else 0.
    """
    lay = LAY
    W, Wn, idx, idxn, us, usn, n_alive = state
    L = LANES
    status, step = sched[2 : 2 + U], sched[2 + U : 2 + 2 * U]
    alive, n_rows = lay[ALIVE], W.shape[1] // L
    s, k = us[best], step[best]
    members = np.empty(U, np.int64)
    m, total = 0, 0
    for u in range(U):
        if status[u] == READY and step[u] == k and us[u] == s:
            members[m] = u
            total += n_alive[u]
            m += 1
    need = (total + L - 1) // L
    if need >= m:
        return members[0], 0
    nu, fill = 0, 0
    for i in range(m):
        nu, fill = _pack_lanes(lay, W, members[i], s, idx, Wn, idxn, usn, nu, fill, out)
    for i in range(nu):
        n_alive[members[i]] = L
    if fill > 0:
        _pad(Wn, idxn, nu, fill, alive, n_rows)
        n_alive[members[nu]] = fill
        nu += 1
    for i in range(m):
        u = members[i]
        if i < nu:
            for p in range(L):
                idx[u, p] = idxn[i, p]
            for j in range(W.shape[1]):
                W[u, j] = Wn[i, j]
        else:
            status[u] = DONE
    return members[0], 1


@njit(inline="always")
def _take(merge, state, sched, U, out):
    """Hold the ready unit furthest behind, after merging its group; (-1, 0) if none is ready."""
    status, step = sched[2 : 2 + U], sched[2 + U : 2 + 2 * U]
    _lock(sched)
    best = -1
    for u in range(U):
        if status[u] == READY and (best < 0 or step[u] < step[best]):
            best = u
    shrank = 0
    if best >= 0:
        if step[best] > 0:
            best, shrank = merge(state, sched, U, unliteral(best), out)
        status[best] = HELD
    unlock(sched)
    return best, shrank


@njit(inline="always")
def _run_shared(integrate, merge, start, store, units, state, U, sched, inputs, dt, n_steps, law,
                limits, record, traj, out):  # fmt: skip
    """One thread's share of units [0, U): take a unit, integrate it one span, give it back.

    Every call on the same ``sched`` (:data:`READY` ...) runs this loop side
    by side: each holds one unit at a time, the ready unit furthest behind,
    integrates it alone over the next ``sched[1]`` steps and gives it back,
    until no unit is ready (the rest are done, or held by calls that carry
    them on).  Before a unit is taken, the ready units at its step and of its
    scenario are compacted (:func:`merge_group`).  So no call waits for
    another between spans, and failed lanes stop costing compute.  Returns
    the number of compactions.
    """
    W_all, idx_all, us_all, n_alive = state.W, state.idx, state.us, state.n_alive
    unit_s, unit_lo, unit_m = units
    status, step = sched[2 : 2 + U], sched[2 + U : 2 + 2 * U]
    span = sched[1]
    late0 = 0.5 * n_steps * dt
    # The work row copied to an array of the call's own: run on the shared array itself,
    # two threads side by side were about 10% slower.
    W = np.empty((1, W_all.shape[1]))
    compactions = 0
    while True:
        u, shrank = _take(merge, state, sched, U, out)
        compactions += shrank
        if u < 0:
            return compactions
        k0 = step[u]
        k1 = min(n_steps, k0 + span)
        w, idx_u = W[0], idx_all[u]
        _copy_row(w, W_all[u])
        if k0 == 0:
            us_all[u] = unit_s[u]
            start(w, idx_u, unit_s[u], unit_lo[u], unit_m[u], inputs, limits, record, traj)
        s = us_all[u]
        live = integrate(w, s, k0, k1, inputs, dt, law, limits, late0, record, traj, idx_u)
        over = k1 == n_steps or live == 0
        if over:
            store(w, idx_u, s, out)
        else:
            _copy_row(W_all[u], w)
        _lock(sched)
        n_alive[u] = live
        step[u] = k1
        status[u] = DONE if over else READY
        unlock(sched)


def run_units(units, state, U, k0, k1, sched, inputs, dt, n_steps, law, limits, compact, record,
              traj, out):  # fmt: skip
    """Integrate work units [0, U) of ``state`` over steps [k0, k1).

    ``state``: the work arrays (:func:`new_state`).  At k0 = 0 the units are
    built first: unit u holds candidates [first[u], first[u] + count[u]) of
    scenario scenario[u] (``units``; units grouped by scenario).  At k1 =
    n_steps every lane is stored.

    Two ways to share the work:

    - ``sched`` empty: the call runs every unit, in epochs, compacting between
      them (if ``compact``) so that failed lanes stop costing compute.
    - ``sched`` a shared schedule (:data:`READY`): calls on several threads
      share the units over the whole horizon, span by span
      (:func:`_run_shared`; k0, k1 are 0 and n_steps).

    See :func:`integrate_unit`, :func:`store_lane` and :func:`compact_units`.
    Recording (``record``, into ``traj``) needs ``compact`` False.

    Compiled per kernel (:func:`time_loop`), with the kernel's functions.

    Parameters
    ----------
    units, state, inputs, law, limits, out : the named tuples of
        :mod:`._interface` (``Units``, ``State``, ``Inputs``, ``Law``,
        ``KernelLimits``, ``Outputs``).

    Returns
    -------
    (int, int) : the units live afterwards (0 when shared), and the
    compactions made.
    """
    lay, rhs, integrate, start, store = LAY, RHS, INTEGRATE, START, STORE
    pack, merge = PACK, MERGE
    if sched.shape[0] > 0:
        shrank = _run_shared(integrate, merge, start, store, units, state, U, sched, inputs, dt,
                             n_steps, law, limits, record, traj, out)  # fmt: skip
        return 0, shrank
    measured, tol, usat, rlim, period, delay = law
    W_all, Wn, idx, idxn, us, usn, n_alive = state
    cst, D, NU = inputs.cst, inputs.D, inputs.NU
    L = LANES
    compactions = 0
    late0 = 0.5 * n_steps * dt
    za, zs = lay[ZA] * L, lay[ZS] * L
    noisy = NU.shape[0] > 1 or NU.shape[1] > 1
    W = W_all[:U].copy()
    n_units = U
    if k0 == 0:
        unit_s, unit_lo, unit_m = units
        for u in range(n_units):
            us[u] = unit_s[u]
            start(W[u], idx[u], unit_s[u], unit_lo[u], unit_m[u], inputs, limits, record, traj)
    while k0 < k1:
        e1 = min(k1, k0 + EPOCH) if compact else k1
        for u in range(n_units):
            n_alive[u] = integrate(
                W[u], us[u], k0, e1, inputs, dt, law, limits, late0, record, traj, idx[u]
            )
        k0 = e1
        if k0 < k1:
            packed = pack(W, Wn, idx, idxn, us, usn, n_alive, n_units, out)
            compactions += 1 if packed < n_units else 0
            n_units = packed
    if k1 == n_steps:
        if record:  # the signals at T: one more first stage on the final states
            for u in range(n_units):
                w = W[u]
                s = us[u]
                _copy_rows(w, zs, za, lay[NZ])
                nu = NU[s, n_steps] if noisy else NU[0, 0]
                yes, no = unliteral(True), unliteral(False)
                rhs(w, yes, 1.0, 0.0, no, n_steps * dt, D[s, 2 * n_steps], nu, cst[s],
                    measured, tol, usat, rlim, period > 0, delay > 0, idx[u].shape[0])  # fmt: skip
                _record_signals(lay, w, s, n_steps, traj, idx[u])
        for u in range(n_units):
            store(W[u], idx[u], us[u], out)
    for u in range(n_units):
        _copy_row(W_all[u], W[u])
    return n_units, compactions


# A function called only from compiled code: no CPython wrapper (whose argument unboxing
# was about a second of each one's compile).
inner = njit(error_model="numpy", no_cpython_wrapper=True)


def _compiled_in(module: str, fn):
    """``fn`` compiled as a function of the generated module ``module`` (:data:`inner`).

    numba names compiled code by module, qualified name, argument types and a
    per-process counter.  Closures of this file made for two kernels differ
    only by that counter, which a cached kernel brings from the process that
    compiled it: two kernels in one process could then define the same symbol,
    and the linker bind one kernel's call to the other's code (wrong layout:
    garbage results or a crash).  Their own module's name keeps them apart.
    """
    fn.__module__ = module
    return inner(fn)


def time_loop(lay: tuple, rhs, output, module: str):
    """The kernel's time loop, compiled with its layout and stage functions as constants.

    Each function of the time loop (:func:`finish_step`, :func:`integrate_unit`,
    :func:`start_unit`, :func:`store_unit`, :func:`compact_units`,
    :func:`merge_group`, :func:`run_units`) is copied with the kernel's
    ``lay`` (the layout tuple), ``rhs`` and ``output`` (its stage functions)
    and the time-loop functions it calls among its globals (:data:`LAY` ...),
    which numba takes as compile-time constants: the layout's row offsets are
    literals in the lane loops, which then vectorise without alias checks,
    and branches on the layout's facts (:data:`PACKED_LANES`,
    :data:`COMPUTED_U`) are dropped before typing.  Each copy is compiled
    once for the kernel, as a function of its own, under ``module``, the
    generated kernel module's name.  Inlining them into their callers instead
    (numba's ``inline="always"``) copies the callee's IR, at a cost that grows
    with its blocks times its variables: about a third of a pair's compile.

    Returns
    -------
    numba dispatcher : :func:`run_units` of the kernel, which the generated
    ``run`` calls.
    """
    constants = {"LAY": lay, "RHS": rhs, "OUTPUT": output}
    constants |= {"PACKED_LANES": bool(lay[PACKED]), "COMPUTED_U": lay[U_ROW] >= lay[N_RATES]}

    def compiled(fn):
        return _compiled_in(module, _with_globals(fn, constants))

    constants["FINISH_STEP"] = compiled(finish_step)  # before integrate_unit, which calls it
    for name, fn in (("INTEGRATE", integrate_unit), ("START", start_unit), ("STORE", store_unit),
                     ("PACK", compact_units), ("MERGE", merge_group)):  # fmt: skip
        constants[name] = compiled(fn)
    return compiled(run_units)


def _with_globals(fn, constants: dict):
    """A copy of the function ``fn`` that sees ``constants`` among its globals."""
    out = types.FunctionType(fn.__code__, {**fn.__globals__, **constants}, fn.__name__)
    out.__qualname__, out.__doc__ = fn.__qualname__, fn.__doc__
    return out

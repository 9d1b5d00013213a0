"""The compiled engine against the numpy reference, over every plant x controller, and its
own determinism.  Nothing here is per plant or per family: a registry entry is tested as is.

Which parity test covers which pair x kernel (the one-model kernel: the law's model is the
plant; the two-model kernel: a perturbed plant or measurement noise), all on HORIZON:

- every pair, one-model kernel: ``test_parity_for_every_disturbance`` (none, constant,
  smooth, held) and ``test_recorded_trajectories_match_the_reference`` (held, recorded);
- every pair, two-model kernel: ``test_parity_with_model_accelerations_perturbed_plants_
  and_drawn_x0`` (three perturbed plants, drawn x0, measured and model accelerations);
- saturation with a rate limit, and either a sampled law (one-model kernel) or noise (two-model
  kernel): test_realism's ``test_parity_with_saturation_rate_limit_and_a_sampled_law_or_noise``
  on REALISM_PLANTS (the Furuta pendulum, n = 2, and the DIPC, n = 3) with every family;
  each option alone, the sampled law with noise included: ``test_parity_with_each_option_alone``
  (DIPC, ASMC, 1 s);
- the two-model kernel on the nominal plant against the one-model one: test_mismatch (DIPC,
  ASMC and SMC), and a plant defined outside the package: the last test here.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from conftest import (
    asmc,
    assert_identical,
    mixed_asmc,
    moderate_linear_designs,
    scenarios_for,
    small_x0,
)
from smctune import status as st
from smctune.plants import PLANTS
from smctune.simulate import ControllerOptions, Limits, get_engine
from smctune.simulate.compiled import simulate as compiled
from smctune.simulate.reference import simulate as reference

RTOL = 1e-9
# The parity matrices run on short horizons: the engines' arithmetic is the same over any
# horizon, and a short one both halves their cost and leaves round-off less time to grow
# in the ill-conditioned loops below (the gaps between the engines grow with T).
HORIZON = 0.4  # s; every disturbance kind changes within it (the held one at 0.3 s)
# Families whose disturbed runs chatter in s (sgn(s) in a rate that u follows
# directly). Their closed loop is ill-conditioned at round-off level: moving x0
# by one ulp moves the reference's own metrics by as much as the engines differ
# (super-twisting, 1 s: itau by 2.5e-3 on the cart-pole, chatter_u by 9 %
# on the Furuta pendulum). So under a disturbance (and any family in a saturated
# loop: ``sensitive``) the engines are compared on what is well defined there:
# - the statuses of the stable candidates;
# - the trajectories, strictly (RTOL), up to each element's first switching of sgn(s),
#   where the loop is a smooth ODE (``assert_until_switching``);
# - the quantised metrics (t_fail, settling_time: a grid time) to one step of dt, as the
#   step at which a lane leaves a band or a limit moves whenever the loop is ill-conditioned;
# - the other metrics within the larger of RTOL, SENSITIVITY times the reference's spread
#   over moves of x0 (``roundoff_spread``) and a floor, FLOOR times the metric's own scale.
CHATTERING = {"sta"}
SENSITIVITY = 300.0  # the largest gap measured: 115 times the spread (chatter_u, cart-pole)
NUDGE = 1e-12  # relative move of every entry of x0 that probes that spread
QUANTISED = ("settling_time",)  # metrics that are grid times (as t_fail)
# Four probes of the spread can miss the sign flips that another machine's round-off meets
# (at 1 s the engines' chatter_u gap on the cart-pole was 500 times it on one element). So
# the tolerance never falls below FLOOR times the metric's largest |value| in the test.
# Measured as the reference's own spread when x0 moves by twelve random 1e-13 steps (another
# machine's round-off, emulated), largest over the cart-pole (STA, model mismatch, 1 s and
# 0.4 s) and the saturated, sampled Furuta STA (0.4 s), in that unit: chatter_u 0.058,
# itau 0.026, energy_u 0.022, tv_u 0.009, itae 1.0e-3, late_peak 9.6e-4, final_error 8.9e-4;
# umax 1.5e-12 (unlisted: its spread term covers it). Twice those, rounded up:
FLOOR = {
    "chatter_u": 0.12, "itau": 0.06, "energy_u": 0.05, "tv_u": 0.02,
    "late_peak": 2e-3, "final_error": 2e-3,
}  # fmt: skip
ITAE_FLOOR = 2e-3  # every itae_<coordinate>


def perturbation(plant):
    """±20% on the first two parameters that have values of their own."""
    import dataclasses

    own = [f.name for f in dataclasses.fields(plant.Params) if getattr(plant.params, f.name)]
    return {own[0]: 0.2, own[1]: 0.2}


def gains_for(plant, controller, count=10, seed=0):
    """A mixed population: stabilising designs and uniform draws in the default search space."""
    if controller.name == "asmc":
        return mixed_asmc(plant, count, seed)
    rng = np.random.default_rng(seed)
    space = controller.space(plant.n)
    lo, hi = np.array(space.lower), np.array(space.upper)
    if hasattr(controller, "designs_from_weights"):  # linear feedback: well-behaved loops
        designs = moderate_linear_designs(plant, controller, 2, rng, lo, hi)
    else:
        designs = controller.linear_designs(plant, lo, hi, 2, rng)
    draws = space.to_gains(rng.uniform(*space.search_bounds(), (count, len(lo))))
    return np.vstack([*designs, draws])


def roundoff_spread(plant, controller, gains, sc, options=None, limits=None, record=False):
    """Per metric (or recorded signal), the largest change of the reference's results when x0
    moves by each of NUDGES.

    Four moves of every entry (all up, all down, alternating both ways); an element that
    fails in any gets an infinite spread (its status is compared, not its values).
    """
    import dataclasses

    def values(result):
        return result.trajectory if record else result.metrics

    ref = reference(plant, controller, gains, sc, options, limits, record=record)
    spread, fails = {}, np.zeros(ref.status.shape, bool)
    base = np.array(sc.initial_states, float)  # (S, 2n)
    n2 = base.shape[1]
    alternating = (-1.0) ** np.arange(n2)
    for signs in (np.ones(n2), -np.ones(n2), alternating, -alternating):
        x0 = base + NUDGE * signs * np.maximum(np.abs(base), 1.0)
        nudged = reference(
            plant, controller, gains, dataclasses.replace(sc, initial=x0), options, limits,
            record=record,
        )  # fmt: skip
        fails |= nudged.status != ref.status
        for name, r in values(ref).items():
            with np.errstate(invalid="ignore"):  # inf - inf: a never-settled element
                gap = np.abs(values(nudged)[name] - r)
            spread[name] = np.fmax(spread.get(name, gap), gap)

    def marked(v):  # per element (P, S, ...) only: t and d are the scenarios' own
        if v.shape[:2] != fails.shape:
            return v
        return np.where(fails.reshape(fails.shape + (1,) * (v.ndim - 2)), np.inf, v)

    return {name: marked(v) for name, v in spread.items()}


def floor(name, r, mask):
    """FLOOR[name] times the metric's own scale: the largest |r| on mask (0 where unlisted)."""
    values = np.abs(r[mask & np.isfinite(r)])
    share = ITAE_FLOOR if name.startswith("itae_") else FLOOR.get(name, 0.0)
    return share * (values.max() if values.size else 0.0)


def assert_within(name, k, r, tol, mask):
    """|k - r| <= tol on mask (equal infinities and NaNs agree), naming the largest gap."""
    with np.errstate(invalid="ignore"):
        gap = np.where((k == r) | (np.isnan(k) & np.isnan(r)), 0.0, np.abs(k - r))
    bad = np.broadcast_to(mask, gap.shape) & (gap > 0) & ~(gap <= tol)
    assert not bad.any(), (
        f"{name}: {bad.sum()} of {mask.sum()} elements differ; the largest gap "
        f"{gap[bad].max():.3g} was allowed {np.broadcast_to(tol, gap.shape)[bad].min():.3g}"
    )


def first_switching(s):
    """Per element (P, S), the first grid step at which sgn(s) differs from sgn(s(0)) (the
    horizon's steps + 1 where it never does; a NaN, after a failure, counts as one)."""
    sign = np.sign(s)
    switched = sign != sign[..., :1]
    return np.where(switched.any(axis=-1), switched.argmax(axis=-1), s.shape[-1])


def assert_until_switching(ref, out, mask):
    """Recorded trajectories agree strictly (RTOL of each signal's scale) up to each element's
    first switching of sgn(s) on either engine: until then the law is smooth, and so is the
    loop, whatever the disturbance.  The step before it is left out too (its RK4 stages may
    cross s = 0).  Returns the number of steps compared per element (P, S)."""
    until = np.minimum(first_switching(ref.trajectory["s"]), first_switching(out.trajectory["s"]))
    until = np.where(mask, np.maximum(until - 1, 0), 0)
    steps = np.arange(until.max(initial=0) + 1)
    for name, r in ref.trajectory.items():
        if r.shape[:2] != until.shape:  # t and d: the scenarios' own
            continue
        k, r = out.trajectory[name][:, :, steps], r[:, :, steps]
        before = steps < until[..., None]  # (P, S, steps)
        before = np.broadcast_to(before.reshape(before.shape + (1,) * (r.ndim - 3)), r.shape)
        before = before & np.isfinite(r)
        axes = (2, *range(3, r.ndim))
        scale = np.where(before, np.abs(r), 0.0).max(axis=axes, keepdims=True, initial=0.0)
        tol = RTOL * np.fmax(np.abs(r), scale)
        assert_within(f"{name} before sgn(s) switches", k, r, tol, before)
    return until


def within_rk4(controller, A, b, gains, dt):
    """False for a linear-feedback candidate (u = -K x: lqr's K, sf's gains) whose closed loop
    has a mode beyond RK4's stability interval (|lambda dt| < 2.78, with a margin: 2.5)."""
    if controller.derived_names(A.shape[0] // 2)[:1] == ["K1"]:
        K = np.column_stack(list(controller.derive(gains, A, b).values()))
    elif controller.variables(A.shape[0] // 2)[:1] == ["K1"]:
        K = np.atleast_2d(gains)
    else:
        return np.ones(len(gains), bool)
    fastest = [np.abs(np.linalg.eigvals(A - np.outer(b, k))).max() for k in K]
    return np.array(fastest) * dt < 2.5


def assert_parity(
    plant, controller, gains, sc, options=None, limits=None, disturbed=True, sensitive=False
):
    """The engines agree: statuses, failure times, and metrics within a tolerance.

    Candidates whose linearised loop is unstable are compared on their statuses
    only: they grow, or near-singular equivalent controls blow up, and amplify
    round-off (a crane SMC candidate with a mode at +4 /s drifts by 2e-3 in 1 s).
    So are LQR candidates with a mode beyond RK4's stability interval, which a
    uniform draw of Q and R can give: they survive only by luck of the
    nonlinearity and amplify round-off too (6.5e-9 in itau for a DIPC
    candidate with |lambda| dt = 3.2).
    A family in ``CHATTERING`` is compared on its stable candidates only, and
    under a disturbance as ill-conditioned (see CHATTERING; only where the strict
    comparison fails).  ``sensitive`` treats any family so: an unstable loop that the
    saturation keeps bounded is as ill-conditioned (a sampled cart-pole LQR: 6e-5 in
    itae between the engines; a Furuta LQR candidate with |lambda| dt = 4.6 survives on
    one engine and leaves its angle limit on the other).

    Returns the mask of the ``ok`` elements whose metrics were compared.
    """
    from smctune.plants.linear import linearise

    ref = reference(plant, controller, gains, sc, options, limits)
    out = compiled(plant, controller, gains, sc, options, limits)
    A, b = linearise(plant)
    stable = (controller.zero_dynamics(A, b, gains) < 0) & within_rk4(
        controller, A, b, gains, sc.dt
    )
    stable = np.broadcast_to(stable[:, None], ref.status.shape)
    chattering = controller.name in CHATTERING
    compared = stable if chattering or sensitive else np.ones_like(stable)
    np.testing.assert_array_equal(out.status[compared], ref.status[compared])
    ok = (ref.status == st.OK) & stable
    for name, r in ref.metrics.items():
        # Frozen (failed) elements: finite metrics, as the reference's.
        k = out.metrics[name]
        np.testing.assert_array_equal(np.isnan(k[compared]), np.isnan(r[compared]), err_msg=name)
    try:
        assert_within("t_fail", out.t_fail, ref.t_fail, 1e-12, compared)
        for name, r in ref.metrics.items():
            assert_within(name, out.metrics[name], r, RTOL * np.abs(r), ok)
    except AssertionError:
        if not ((chattering and disturbed) or sensitive):
            raise
        # Ill-conditioned: grid times to one step, the rest within the spread or the floor.
        step = sc.dt * (1 + 1e-9)
        assert_within("t_fail", out.t_fail, ref.t_fail, step, compared)
        spread = roundoff_spread(plant, controller, gains, sc, options, limits)
        for name, r in ref.metrics.items():
            k = out.metrics[name]
            if name in QUANTISED:  # never settled (inf) is one step beyond the last grid time
                T = sc.n_steps * sc.dt
                assert_within(name, np.minimum(k, T), np.minimum(r, T), step, ok)
                continue
            tol = np.fmax(RTOL * np.abs(r), SENSITIVITY * spread[name])
            assert_within(name, k, r, np.fmax(tol, floor(name, r, ok)), ok)
        if chattering:  # and strictly while the law is smooth
            recorded = (engine(plant, controller, gains, sc, options, limits, record=True)
                        for engine in (reference, compiled))  # fmt: skip
            assert_until_switching(*recorded, stable)
    return ok


# -- parity over the registry ---------------------------------------------------------
# Each disturbance kind from one initial state: near the equilibrium, where the linear
# designs survive, or the plant's own task state, where many candidates fail.
KINDS = {"none": "small", "constant": "task", "smooth": "small", "held": "task"}


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_parity_for_every_disturbance(plant, controller, kind):
    gains = gains_for(plant, controller)
    x0 = small_x0(plant) if KINDS[kind] == "small" else plant.x0
    sc = scenarios_for(plant, kind, x0, t_final=HORIZON, count=2, seed=7)
    ok = assert_parity(plant, controller, gains, sc, disturbed=kind != "none")
    if KINDS[kind] == "small":
        assert ok.any()  # the stabilising designs survive near the equilibrium


@pytest.mark.parametrize("measurement", ["measured", "model"])
def test_parity_with_model_accelerations_perturbed_plants_and_drawn_x0(
    plant, controller, measurement
):
    """Model mismatch (the law's nominal model, three true plants) and per-scenario x0."""
    gains = gains_for(plant, controller, seed=1)
    pert = perturbation(plant)
    widths = np.full(2 * plant.n, 0.01)
    sc = scenarios_for(plant, "smooth", t_final=HORIZON, count=3, seed=5, perturbation=pert,
                       initial_half_widths=widths)  # fmt: skip
    assert len(set(sc.params)) == 3 and sc.mismatch
    assert len({tuple(x) for x in sc.initial_states}) == 3
    ok = assert_parity(plant, controller, gains, sc, ControllerOptions(measurement))
    assert ok.any()


def test_statuses_cover_the_failures_and_limits_are_honoured():
    plant = PLANTS["dipc"]()
    gains = mixed_asmc(plant, count=40, seed=3)
    limits = Limits(coordinate=(0.8, 0.8, 0.3), diverge_limit=1e4, settle_band=0.05)
    sc = scenarios_for(plant, "smooth", plant.x0)
    assert_parity(plant, asmc(), gains, sc, limits=limits)
    ref = reference(plant, asmc(), gains, sc, limits=limits)
    assert {st.ANGLE, st.DIVERGED} <= set(ref.status.ravel().tolist())


def test_singular_and_zero_B_like_the_reference():
    plant = PLANTS["dipc"]()
    g = mixed_asmc(plant, count=20)
    sc = scenarios_for(plant, "none", t_final=0.2)
    # A strict singular_tol makes |B| / sum |c_2i b_i| < tol for mixed-sign surfaces.
    options = ControllerOptions(singular_tol=0.999)
    out = compiled(plant, asmc(), g, sc, options)
    ref = reference(plant, asmc(), g, sc, options)
    np.testing.assert_array_equal(out.status, ref.status)
    assert (ref.status == st.SINGULAR).any()
    np.testing.assert_array_equal(out.t_fail, ref.t_fail)
    # B = 0 exactly: u' is infinite and the state NaN, but singular outranks diverged.
    g[:, 1:6:2] = 0.0
    out = compiled(plant, asmc(), g, sc)
    np.testing.assert_array_equal(out.status, reference(plant, asmc(), g, sc).status)
    assert (out.status == st.SINGULAR).all()
    assert np.isfinite(out.metrics["itau"]).all() and np.isfinite(out.metrics["tv_u"]).all()


@pytest.mark.parametrize("family", ["asmc", "smc", "sta"])
def test_a_singular_law_at_t0_fails_quietly(family):
    """B = 0 from the start (c_even = 0): status singular, and no warning reaches the user."""
    import warnings

    from smctune.controllers import CONTROLLERS

    plant, controller = PLANTS["dipc"](), CONTROLLERS[family]()
    space = controller.space(plant.n)
    g = np.array(space.lower)[None] * 0.5 + np.array(space.upper)[None] * 0.5
    g[:, 1:6:2] = 0.0
    sc = scenarios_for(plant, "smooth", t_final=0.05)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for engine in (reference, compiled):
            assert (engine(plant, controller, g, sc).status == st.SINGULAR).all()


# -- the lanes' own arithmetic -----------------------------------------------------------
def test_sincos_exp_and_tanh_match_numpy():
    from numba import njit

    from smctune.simulate.compiled._exp import exp, expm1
    from smctune.simulate.compiled._ops import tanh
    from smctune.simulate.compiled._trig import sincos

    @njit(error_model="numpy")
    def evaluate(x, s, c, e, m, t):
        for p in range(x.size):
            s[p], c[p] = sincos(x[p])
            e[p] = exp(x[p])
            m[p] = expm1(x[p])
            t[p] = tanh(x[p])

    rng = np.random.default_rng(0)
    x = np.concatenate(
        [
            rng.uniform(-4, 4, 200_000),
            rng.uniform(-1e4, 1e4, 200_000),
            np.arange(-64, 65) * (np.pi / 4),  # near multiples of pi/4 and pi/2
            [0.0, -0.0, 1e-300, -1e-300, 5e-324, 1e-9, -1e-9],
        ]
    )
    s, c, e, m, t = (np.empty_like(x) for _ in range(5))
    evaluate(x, s, c, e, m, t)
    assert np.abs(s - np.sin(x)).max() <= 2.3e-16
    assert np.abs(c - np.cos(x)).max() <= 2.3e-16
    np.testing.assert_allclose(t, np.tanh(x), rtol=1e-15, atol=0)  # within ~2 ulp
    y = np.clip(x, -700, 700)
    evaluate(y, s, c, e, m, t)
    np.testing.assert_allclose(e, np.exp(y), rtol=4.5e-16, atol=0)
    np.testing.assert_allclose(m, np.expm1(y), rtol=1e-15, atol=0)
    special = np.array([np.nan, -800.0, 800.0, np.inf, -np.inf])
    s, c, e, m, t = (np.empty_like(special) for _ in range(5))
    evaluate(special, s, c, e, m, t)
    assert np.isnan(s[0]) and np.isnan(c[0]) and np.isnan(e[0]) and np.isnan(t[0])
    assert e[1] == 0.0 and e[2] == np.inf and e[3] == np.inf and e[4] == 0.0
    assert t[3] == 1.0 and t[4] == -1.0


def test_small_angle_sincos_is_bit_identical_to_the_full_one():
    from numba import njit

    from smctune.simulate.compiled._trig import SMALL, sincos, sincos_small

    @njit(error_model="numpy")
    def both(x, s, c, s2, c2):
        for p in range(x.size):
            s[p], c[p] = sincos(x[p])
            s2[p], c2[p] = sincos_small(x[p])

    rng = np.random.default_rng(1)
    edge = np.array([SMALL, -SMALL, np.nextafter(SMALL, 0), 0.0, -0.0, 5e-324, -1e-300, 1e-8])
    x = np.concatenate([rng.uniform(-SMALL, SMALL, 400_000), edge])
    s, c, s2, c2 = (np.empty_like(x) for _ in range(4))
    both(x, s, c, s2, c2)
    np.testing.assert_array_equal(s2.view(np.int64), s.view(np.int64))  # signed zeros too
    np.testing.assert_array_equal(c2.view(np.int64), c.view(np.int64))


def test_the_small_angle_test_reads_every_lane_of_every_row():
    from numba import njit

    from smctune.simulate.compiled._layout import LANES
    from smctune.simulate.compiled._trig import SMALL, all_small

    @njit
    def test(w, lanes):
        return all_small(w, (0, 2 * LANES), lanes)

    w = np.full(3 * LANES, 0.5)
    w[LANES : 2 * LANES] = 9.0  # the row between the two angles is not read
    assert test(w, LANES)
    for where in (0, LANES - 1, 2 * LANES, 3 * LANES - 1):  # first and last lane of each row
        for bad in (np.nextafter(SMALL, 1.0), -1.0, np.nan, np.inf):
            v = w.copy()
            v[where] = bad
            assert not test(v, LANES), (where, bad)
    v = w.copy()
    v[[0, 2 * LANES]] = [SMALL, -SMALL]  # the range is closed
    assert test(v, LANES)


# -- compaction, threads, slices ---------------------------------------------------------
@pytest.mark.parametrize("name", ["dipc", "furuta"])
def test_compaction_mid_run_changes_nothing(name):
    # 96 candidates, 3 units per scenario: most fail within the first epochs,
    # so the survivors of each scenario are repacked into fewer units mid-run.
    plant = PLANTS[name]()
    gains = mixed_asmc(plant, count=94, seed=11)
    sc = scenarios_for(plant, "smooth", t_final=1.0, count=3, perturbation=perturbation(plant))
    stats = {}
    packed = compiled(plant, asmc(), gains, sc, stats=stats)
    assert stats["units"] == 9 and stats["compactions"] >= 1
    assert_identical(packed, compiled(plant, asmc(), gains, sc, compact=False))


def test_results_do_not_depend_on_threads_calls_or_slices():
    plant = PLANTS["dipc"]()
    gains = mixed_asmc(plant, count=68, seed=9)
    sc = scenarios_for(plant, "held", count=2)
    batch = compiled(plant, asmc(), gains, sc, threads=2)
    assert_identical(batch, compiled(plant, asmc(), gains, sc, threads=1))
    assert_identical(batch, compiled(plant, asmc(), gains, sc, threads=3))
    assert_identical(batch, compiled(plant, asmc(), gains, sc, threads=2))
    survivors = np.flatnonzero((batch.status == st.OK).all(axis=1))
    for i in (0, 1, 33, survivors[-1], len(gains) - 1):  # lanes of different units
        assert_identical(compiled(plant, asmc(), gains[i], sc), batch, 0, i)


@pytest.mark.parametrize("span", [32, 100, 512])
def test_threads_sharing_spans_change_nothing(monkeypatch, span):
    # Three scenarios, lanes failing through the horizon: the threads take units for a span
    # at a time from a shared schedule, and the ready units at a step are compacted as they
    # are taken (spans of 32 steps: a compaction at every epoch; of 100: spans that end
    # inside epochs).
    from smctune.simulate.compiled import _driver

    plant = PLANTS["dipc"]()
    gains = mixed_asmc(plant, count=94, seed=5)
    sc = scenarios_for(plant, "smooth", t_final=1.5, count=3, perturbation=perturbation(plant))
    alone = compiled(plant, asmc(), gains, sc, threads=1)
    failed_in = np.unique(alone.t_fail[np.isfinite(alone.t_fail)] // (span * sc.dt))
    assert failed_in.size >= 2 and (alone.status == st.OK).any()  # merges with work left
    monkeypatch.setattr(_driver, "REBALANCE", span)
    for threads in (2, 3):
        stats = {}
        shared = compiled(plant, asmc(), gains, sc, threads=threads, stats=stats)
        assert stats["units"] == 9 and stats["compactions"] >= 1
        assert_identical(shared, alone)


def test_an_empty_population_gives_empty_results():
    plant = PLANTS["dipc"]()
    sc = scenarios_for(plant, "smooth", t_final=0.1, count=2)
    for threads in (1, 2):
        out = compiled(plant, asmc(), np.zeros((0, len(asmc().variables(plant.n)))), sc,
                       threads=threads)  # fmt: skip
        assert out.status.shape == (0, 2) and out.t_fail.shape == (0, 2)
        assert all(v.shape == (0, 2) for v in out.metrics.values())


def test_recorded_trajectories_match_the_reference(plant, controller):
    """Strictly; a chattering family strictly up to each element's first switching of sgn(s),
    and beyond it within SENSITIVITY times the reference's own spread."""
    gains = gains_for(plant, controller, count=4)
    sc = scenarios_for(plant, "held", t_final=HORIZON, count=2)
    ref = reference(plant, controller, gains, sc, record=True)
    out = compiled(plant, controller, gains, sc, record=True)
    np.testing.assert_array_equal(out.status, ref.status)
    from smctune.plants.linear import linearise

    # A linear loop beyond RK4's stability interval amplifies round-off: its statuses only.
    followed = within_rk4(controller, *linearise(plant), gains, sc.dt)
    spread = None
    if controller.name in CHATTERING:
        spread = roundoff_spread(plant, controller, gains, sc, record=True)
        assert assert_until_switching(ref, out, np.ones(ref.status.shape, bool)).any()
    assert set(out.trajectory) == set(ref.trajectory)
    for name, r in ref.trajectory.items():
        k = out.trajectory[name]
        assert k.shape == r.shape, name
        np.testing.assert_array_equal(np.isnan(k), np.isnan(r), err_msg=name)  # after failures
        scale = np.nanmax(np.abs(r)) if np.isfinite(r).any() else 1.0
        tol = RTOL * np.fmax(np.abs(r), scale)
        if spread is not None:
            tol = np.fmax(tol, SENSITIVITY * spread[name])
        rows = (
            followed.reshape((-1,) + (1,) * (r.ndim - 1))
            if r.shape[:1] == gains.shape[:1]
            else True
        )
        assert_within(name, k, r, tol, np.isfinite(r) & rows)
    # Recording changes nothing else: the metrics are those of an unrecorded run.
    assert_identical(out, compiled(plant, controller, gains, sc))


def test_engine_registry_serves_the_kernel():
    assert get_engine("compiled") is compiled
    assert get_engine("reference") is reference
    with pytest.raises(ValueError, match="unknown engine"):
        get_engine("gpu")


def test_a_plant_defined_outside_the_package_gets_its_own_kernel():
    """A plant declared in a file of its own (the worked example of docs/plants.md): both
    engines run it and agree."""
    root = Path(__file__).resolve().parents[1]
    plant = PLANTS.from_source(str(root / "examples" / "reaction_wheel" / "rig.py"))()
    sc = scenarios_for(plant, "smooth", t_final=0.5, count=2)
    gains = mixed_asmc(plant, count=6)
    ok = assert_parity(plant, asmc(), gains, sc)
    assert ok.any()


def test_each_kernels_stage_functions_are_compiled_under_its_own_module():
    """Two kernels' copies of _loop's time-loop functions must not share compiled names (numba
    names code by module, qualified name, types and a per-process counter that a cached kernel
    brings along): with a shared name, one kernel's call could be linked to the other's code.
    Each copy sees its own kernel's layout."""
    from smctune.controllers import make_controller
    from smctune.simulate.compiled import kernel_for

    kernels = [kernel_for(PLANTS[p](), make_controller("asmc")) for p in ("cartpole", "dipc")]
    for kernel in kernels:
        loop = kernel.run_units.py_func.__globals__
        stages = [kernel.run_units, *(loop[k] for k in ("INTEGRATE", "START", "STORE", "PACK"))]
        stages += [loop["MERGE"], loop["INTEGRATE"].py_func.__globals__["FINISH_STEP"]]
        for stage in stages:
            assert stage.py_func.__module__ == kernel.__name__
            assert stage.py_func.__globals__["LAY"] == kernel.LAYOUT
            assert stage.py_func.__globals__["RHS"] is kernel.rhs
    assert kernels[0].__name__ != kernels[1].__name__

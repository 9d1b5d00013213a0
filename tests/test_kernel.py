"""The compiled engine against the numpy reference, and its own determinism."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from conftest import assert_identical
from smctune import status as st
from smctune.controller import ControllerOptions
from smctune.disturbance import DisturbanceSpec
from smctune.kernel import simulate as ksim
from smctune.linear import pole_placement_gains
from smctune.plants import CartPole, DoubleInvertedPendulum, make_plant
from smctune.scenarios import build_scenarios
from smctune.simulate import simulate as rsim

PAPER_X0 = {
    "dipc": [np.pi / 6, 0.0, np.pi / 9, 0.0, 0.0, 0.0],
    "cartpole": [np.pi / 6, 0.0, 0.0, 0.0],
}
SMALL_X0 = {"dipc": [0.05, 0.0, -0.03, 0.0, 0.1, 0.0], "cartpole": [0.05, 0.0, 0.1, 0.0]}
POLES = {
    "dipc": [[-2, -3, -4, -5, -6, -7], [-3, -4, -5, -6, -7, -8], [-4, -4.5, -5, -5.5, -6, -6.5]],
    "cartpole": [[-2, -3, -4, -5], [-3, -4, -5, -6], [-1.5, -2, -2.5, -3]],
}
RTOL = 1e-9


def mixed_gains(plant, count=24, seed=0):
    """Uniform draws over the paper's box (mostly unstable) plus pole-placement surfaces."""
    rng = np.random.default_rng(seed)
    n2 = 2 * plant.n
    g = np.column_stack(
        [
            rng.uniform(-20, 20, (count, n2)),
            rng.uniform(0.01, 10, count),
            rng.uniform(0.01, 10, count),
            rng.uniform(0.1, 50, count),
            rng.uniform(0.1, 10, count),
        ]
    )
    stable = []
    for poles in POLES[plant.name]:
        c, lam = pole_placement_gains(plant, poles)
        stable.append(np.r_[c, lam, 1.0, 10.0, 1.0])
        stable.append(np.r_[2.5 * c, lam, 0.5, 5.0, 2.0])  # c scaled: same u(t) in theory
    return np.vstack([np.array(stable), g])


def scenarios(plant, kind, x0, t_final=1.0, count=2, perturbation=None, seed=7):
    spec = DisturbanceSpec(
        kind, plant.disturbance_offset, plant.disturbance_amplitude, knot_interval=0.3
    )
    return build_scenarios(plant, x0, t_final, 1e-3, spec, count, seed, perturbation)


def assert_parity(plant, gains, sc, options=None):
    """Same statuses and failure times; metrics within RTOL on ``ok`` elements.

    Returns the largest relative metric error seen on ``ok`` elements.
    """
    ref = rsim(plant, gains, sc, options)
    out = ksim(plant, gains, sc, options)
    np.testing.assert_array_equal(out.status, ref.status)
    np.testing.assert_array_equal(np.isnan(out.t_fail), np.isnan(ref.t_fail))
    np.testing.assert_allclose(out.t_fail, ref.t_fail, rtol=0, atol=1e-12)
    ok = ref.status == st.OK
    worst = 0.0
    for name, r in ref.metrics.items():
        k = out.metrics[name]
        assert k.shape == r.shape
        assert not np.isnan(k[ok]).any(), name
        np.testing.assert_allclose(k[ok], r[ok], rtol=RTOL, atol=1e-300, err_msg=name)
        finite = ok & np.isfinite(r)
        if finite.any():
            rel = np.abs(k[finite] - r[finite]) / np.maximum(np.abs(r[finite]), 1e-300)
            worst = max(worst, float(rel.max()))
        # Frozen (failed) elements: their metrics are finite, not NaN, as the reference's.
        np.testing.assert_array_equal(np.isnan(k), np.isnan(r), err_msg=name)
    return worst, ok


# -- polynomial sin / cos / exp --------------------------------------------------
def test_sincos_and_exp_match_numpy():
    from numba import njit

    from smctune.kernel._exp import exp
    from smctune.kernel._trig import sincos

    @njit(error_model="numpy")
    def evaluate(x, s, c, e):
        for p in range(x.size):
            s[p], c[p] = sincos(x[p])
            e[p] = exp(x[p])

    rng = np.random.default_rng(0)
    x = np.concatenate(
        [
            rng.uniform(-4, 4, 200_000),
            rng.uniform(-1e4, 1e4, 200_000),
            np.arange(-64, 65) * (np.pi / 4),  # near multiples of pi/4 and pi/2
            [0.0, -0.0, 1e-300, -1e-300, 5e-324],
        ]
    )
    s, c, e = np.empty_like(x), np.empty_like(x), np.empty_like(x)
    evaluate(x, s, c, e)
    assert np.abs(s - np.sin(x)).max() <= 2.3e-16
    assert np.abs(c - np.cos(x)).max() <= 2.3e-16
    y = np.clip(x, -700, 700)
    evaluate(y, s, c, e)
    np.testing.assert_allclose(e, np.exp(y), rtol=4.5e-16, atol=0)
    special = np.array([np.nan, -800.0, 800.0, np.inf, -np.inf])
    s, c, e = (np.empty_like(special) for _ in range(3))
    evaluate(special, s, c, e)
    assert np.isnan(s[0]) and np.isnan(c[0]) and np.isnan(e[0])
    assert e[1] == 0.0 and e[2] == np.inf and e[3] == np.inf and e[4] == 0.0


def test_small_angle_sincos_is_bit_identical_to_the_full_one():
    from numba import njit

    from smctune.kernel._trig import SMALL, sincos, sincos_small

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


# -- parity with the reference ---------------------------------------------------
@pytest.mark.parametrize("kind", ["none", "constant", "smooth", "held"])
@pytest.mark.parametrize("measurement", ["measured", "model"])
def test_dipc_parity(kind, measurement):
    plant = make_plant("dipc")
    gains = mixed_gains(plant)
    options = ControllerOptions(measurement=measurement)
    for x0 in (PAPER_X0["dipc"], SMALL_X0["dipc"]):
        worst, ok = assert_parity(plant, gains, scenarios(plant, kind, x0), options)
        assert worst < RTOL
    assert ok.any()  # the pole-placement surfaces survive


@pytest.mark.parametrize("kind", ["none", "smooth", "held"])
@pytest.mark.parametrize("measurement", ["measured", "model"])
def test_cartpole_parity(kind, measurement):
    plant = make_plant("cartpole")
    gains = mixed_gains(plant)
    options = ControllerOptions(measurement=measurement)
    for x0 in (PAPER_X0["cartpole"], SMALL_X0["cartpole"]):
        worst, ok = assert_parity(plant, gains, scenarios(plant, kind, x0), options)
        assert worst < RTOL
    assert ok.any()


@pytest.mark.parametrize("name", ["dipc", "cartpole"])
def test_parity_with_perturbed_plant_params(name):
    plant = make_plant(name)
    if name == "dipc":
        pert = {"m1": 0.2, "m2": 0.1, "l3": 0.1}
    else:
        pert = {"m_cart": 0.2, "m_pole": 0.1, "l": 0.1}
    sc = scenarios(plant, "smooth", PAPER_X0[name], count=3, perturbation=pert)
    assert len({p for p in sc.params}) == 3
    worst, ok = assert_parity(plant, mixed_gains(plant, count=12), sc)
    assert ok.any() and worst < RTOL


def test_statuses_cover_every_failure_and_limits_are_honoured():
    from smctune.simulate import Limits

    plant = make_plant("dipc")
    gains = mixed_gains(plant, count=40, seed=3)
    limits = Limits(angle_limit=0.8, rail_limit=0.3, diverge_limit=1e4, settle_band=0.05)
    sc = scenarios(plant, "smooth", PAPER_X0["dipc"], count=1)
    ref = rsim(plant, gains, sc, limits=limits)
    out = ksim(plant, gains, sc, limits=limits)
    np.testing.assert_array_equal(out.status, ref.status)
    assert len(np.unique(ref.status)) >= 2
    ok = ref.status == st.OK
    for name in ref.metrics:
        np.testing.assert_allclose(out.metrics[name][ok], ref.metrics[name][ok], rtol=RTOL)


def test_singular_and_zero_B_like_the_reference():
    plant = make_plant("dipc")
    g = mixed_gains(plant, count=20)
    sc = scenarios(plant, "none", SMALL_X0["dipc"], t_final=0.2, count=1)
    # A strict singular_tol makes |B| / sum |c_2i b_i| < tol for mixed-sign surfaces.
    options = ControllerOptions(singular_tol=0.999)
    out = ksim(plant, g, sc, options)
    ref = rsim(plant, g, sc, options)
    np.testing.assert_array_equal(out.status, ref.status)
    assert (ref.status == st.SINGULAR).any()
    np.testing.assert_array_equal(out.t_fail, ref.t_fail)
    # B = 0 exactly: u' is infinite and the state NaN, but singular outranks diverged.
    g[:, 1:6:2] = 0.0
    out = ksim(plant, g, sc)
    np.testing.assert_array_equal(out.status, rsim(plant, g, sc).status)
    assert (out.status == st.SINGULAR).all()
    assert np.isfinite(out.metrics["itau"]).all() and np.isfinite(out.metrics["tv_u"]).all()


# -- compaction of the surviving lanes ------------------------------------------------
@pytest.mark.parametrize("name", ["dipc", "cartpole"])
def test_compaction_mid_run_changes_nothing(name):
    # 96 candidates, 3 units per scenario: most fail within the first epochs,
    # so the survivors of each scenario are repacked into fewer units mid-run.
    plant = make_plant(name)
    gains = mixed_gains(plant, count=90, seed=11)
    pert = {"m1": 0.2, "l3": 0.1} if name == "dipc" else {"m_cart": 0.2, "l": 0.1}
    sc = scenarios(plant, "smooth", PAPER_X0[name], t_final=1.0, count=3, perturbation=pert)
    stats = {}
    packed = ksim(plant, gains, sc, stats=stats)
    assert stats["units"] == 9 and stats["compactions"] >= 1
    assert_identical(packed, ksim(plant, gains, sc, compact=False))
    worst, ok = assert_parity(plant, gains, sc)
    assert ok.any() and (~ok).any() and worst < RTOL


def test_compaction_keeps_a_candidate_equal_to_its_slice():
    plant = make_plant("dipc")
    gains = mixed_gains(plant, count=90, seed=11)
    sc = scenarios(plant, "held", PAPER_X0["dipc"], t_final=1.0, count=2)
    stats = {}
    batch = ksim(plant, gains, sc, stats=stats)
    assert stats["compactions"] >= 1
    survivors = np.flatnonzero((batch.status == st.OK).all(axis=1))
    for i in (0, survivors[-1], len(gains) - 1):  # lanes that move to other units and lanes
        assert_identical(ksim(plant, gains[i], sc), batch, 0, i)


# -- determinism -------------------------------------------------------------------
def test_two_calls_are_bit_identical_for_any_thread_count():
    import numba

    plant = make_plant("dipc")
    gains = mixed_gains(plant, count=60, seed=5)
    sc = scenarios(plant, "smooth", PAPER_X0["dipc"], count=2)
    a = ksim(plant, gains, sc)
    threads = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        b = ksim(plant, gains, sc)
    finally:
        numba.set_num_threads(threads)
    c = ksim(plant, gains, sc)
    for other in (b, c):
        assert_identical(a, other)


def test_one_candidate_equals_its_slice_of_a_batch():
    plant = make_plant("dipc")
    gains = mixed_gains(plant, count=70, seed=9)
    sc = scenarios(plant, "held", PAPER_X0["dipc"], count=2)
    batch = ksim(plant, gains, sc)
    for i in (0, 1, 33, len(gains) - 1):  # different lanes of different work units
        assert_identical(ksim(plant, gains[i], sc), batch, 0, i)


# -- contract ---------------------------------------------------------------------
def test_record_delegates_to_the_reference():
    plant = make_plant("cartpole")
    gains = mixed_gains(plant, count=1)[:2]
    sc = scenarios(plant, "smooth", SMALL_X0["cartpole"], t_final=0.2, count=1)
    out = ksim(plant, gains, sc, record=True)
    ref = rsim(plant, gains, sc, record=True)
    np.testing.assert_array_equal(out.trajectory["x"], ref.trajectory["x"])


def test_unknown_plant_falls_back_with_one_warning():
    class Tweaked(CartPole):
        name = "tweaked"

    plant = Tweaked()
    gains = mixed_gains(make_plant("cartpole"), count=1)[:2]
    sc = scenarios(plant, "none", SMALL_X0["cartpole"], t_final=0.05, count=1)
    with pytest.warns(RuntimeWarning, match="no compiled kernel"):
        out = ksim(plant, gains, sc)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ksim(plant, gains, sc)  # warned once only
    np.testing.assert_array_equal(out.status, rsim(plant, gains, sc).status)
    assert isinstance(DoubleInvertedPendulum(), DoubleInvertedPendulum)


def test_engine_registry_serves_the_kernel():
    from smctune.engines import get_engine

    assert get_engine("compiled") is ksim

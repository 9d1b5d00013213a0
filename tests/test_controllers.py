"""The control families beside the paper's: their laws in closed loop, the LQR's gain
against an independent computation, options, decision spaces and the listing."""

import numpy as np
import pytest

from conftest import ROOT, scenarios_for, small_x0
from smctune import config
from smctune import status as st
from smctune.controllers import CONTROLLERS, DecisionSpace
from smctune.errors import UserError
from smctune.plants.linear import linearise
from smctune.plants.physics import fd_linearisation
from smctune.simulate.reference import simulate as reference


def lqr_weights(plant):
    """Bryson's rule: q = 1 / limit^2 on positions (a tenth on rates), r = 1 / umax^2."""
    q_pos = np.array([1.0 / c.limit**2 for c in plant.coordinates])
    q = np.column_stack([q_pos, 0.1 * q_pos]).ravel()
    return np.r_[q, 1.0 / plant.effort.umax_max**2]


def test_lqr_gain_matches_an_independent_riccati_solve(plant):
    import scipy.linalg

    weights = lqr_weights(plant)
    n2 = 2 * plant.n
    lqr = CONTROLLERS["lqr"]()
    K = np.array(list(lqr.derive(weights[None], *linearise(plant)).values()))[:, 0]
    A, b = fd_linearisation(plant, h=1e-5)
    P = scipy.linalg.solve_continuous_are(A, b[:, None], np.diag(weights[:n2]), [[weights[n2]]])
    K_fd = (b @ P) / weights[n2]
    np.testing.assert_allclose(K, K_fd, rtol=1e-8)
    assert lqr.zero_dynamics(*linearise(plant), weights[None])[0] < 0


def test_lqr_applies_minus_K_x_in_closed_loop(plant):
    weights = lqr_weights(plant)
    lqr = CONTROLLERS["lqr"]()
    K = np.array(list(lqr.derive(weights[None], *linearise(plant)).values()))[:, 0]
    res = reference(plant, lqr, weights[None], scenarios_for(plant, t_final=3.0), record=True)
    assert res.status[0, 0] == st.OK
    x, u = res.trajectory["x"][0, 0], res.trajectory["u"][0, 0]
    np.testing.assert_allclose(u, -x @ K, rtol=1e-12, atol=1e-12 * np.abs(u).max())
    assert np.abs(x[-1]).max() < 0.5 * np.abs(x[0]).max()  # it regulates


@pytest.mark.parametrize("engine", ["reference", "compiled"])
def test_the_initial_kick_of_an_algebraic_law_counts_in_umax(engine):
    """u(0) = -K x0 of an LQR is its largest input from a tilt: umax is the max over the grid."""
    from smctune.plants import PLANTS
    from smctune.simulate import get_engine

    plant = PLANTS["cartpole"]()
    weights = lqr_weights(plant)
    sc = scenarios_for(plant, "none", plant.x0, t_final=1.0)
    res = get_engine(engine)(plant, CONTROLLERS["lqr"](), weights[None], sc, record=True)
    u = res.trajectory["u"][0, 0]
    assert abs(u[0]) > np.abs(u[1:]).max()  # the largest input is the first
    assert res.metrics["umax"][0, 0] == abs(u[0])


def _design(plant, family):
    """A decision vector of ``family`` whose surface comes from a linear design."""
    space = family.space(plant.n)
    lo, hi = np.array(space.lower), np.array(space.upper)
    for seed in range(20):
        for g in family.linear_designs(plant, lo, hi, 4, np.random.default_rng(seed)):
            if family.zero_dynamics(*linearise(plant), g[None])[0] < -0.1:
                return g
    raise AssertionError(f"no stable {family.name} design for {plant.name}")


def _named(family, plant, g, **values):
    names = family.variables(plant.n)
    g = g.copy()
    for key, v in values.items():
        g[names.index(key)] = v
    return g


def test_smc_reaches_its_surface_as_designed(plant):
    """Nominal model, no disturbance: s' = -eta sat(s / phi) - xi s exactly."""
    smc = CONTROLLERS["smc"](phi=0.05)
    g = _named(smc, plant, _design(plant, smc), eta=2.0, xi=5.0)
    sc = scenarios_for(plant, x0=small_x0(plant), t_final=2.0)
    res = reference(plant, smc, g[None], sc, record=True)
    assert res.status[0, 0] == st.OK
    s, t = res.trajectory["s"][0, 0], res.trajectory["t"]
    # The scalar reaching law, integrated on a 100x finer grid.
    expect, value, fine = [s[0]], s[0], 100
    h = (t[1] - t[0]) / fine
    law = lambda v: -2.0 * np.clip(v / 0.05, -1, 1) - 5.0 * v  # noqa: E731
    for _ in range(len(t) - 1):
        for _ in range(fine):
            value += h * law(value + 0.5 * h * law(value))
        expect.append(value)
    assert abs(s[0]) > 1e-3  # it had to reach
    # RK4 of the whole loop loses order at the kinks of sat: 5e-6 |s(0)| measured.
    np.testing.assert_allclose(s, expect, rtol=0, atol=2e-5 * abs(s[0]))


def test_super_twisting_reaches_s_zero_in_finite_time(plant):
    """Nominal model, no disturbance: |s| falls to round-off level and stays there."""
    sta = CONTROLLERS["sta"]()
    g = _named(sta, plant, _design(plant, sta), k1=3.0, k2=5.0)
    sc = scenarios_for(plant, x0=small_x0(plant), t_final=3.0)
    res = reference(plant, sta, g[None], sc, record=True)
    assert res.status[0, 0] == st.OK
    s = np.abs(res.trajectory["s"][0, 0])
    assert s[0] > 1e-3
    late = s[len(s) // 2 :]
    assert late.max() < 1e-5 * s[0]  # second-order sliding: |s| ~ k2 dt^2, not ~ dt
    x = res.trajectory["x"][0, 0]
    assert abs(x[-1, 0]) < 0.5 * abs(x[0, 0])  # and the first angle decays on the surface


def test_asmc_boundary_layer_tends_to_the_sign_switch():
    """tanh(s / phi) is sgn(s) as phi -> 0, and a different law at phi = 0.05."""
    from conftest import stabilising_asmc
    from smctune.plants import PLANTS

    plant = PLANTS["cartpole"]()
    g = stabilising_asmc(plant)[None]
    sc = scenarios_for(plant, "smooth", t_final=4.0, seed=3)
    sign = reference(plant, CONTROLLERS["asmc"](), g, sc)
    thin = reference(plant, CONTROLLERS["asmc"](switch="tanh", phi=1e-9), g, sc)
    wide = reference(plant, CONTROLLERS["asmc"](switch="tanh", phi=0.05), g, sc)
    assert sign.status[0, 0] == thin.status[0, 0] == wide.status[0, 0] == st.OK
    for name in ("itae_theta", "itau", "umax", "energy_u"):
        a, b = (r.metrics[name][0, 0] for r in (sign, thin))
        assert b == pytest.approx(a, rel=1e-6), name
    assert not np.allclose(wide.metrics["tv_u"], sign.metrics["tv_u"], rtol=1e-6, atol=0)


def test_options_are_checked():
    with pytest.raises(ValueError, match="no option 'phi'"):
        CONTROLLERS["lqr"](phi=0.1)
    with pytest.raises(ValueError, match="switch"):
        CONTROLLERS["asmc"](switch="soft")
    assert CONTROLLERS["smc"](phi=0.2).options() == {"phi": 0.2}
    assert CONTROLLERS["asmc"]().options() == {"switch": "sign", "phi": 0.05}
    with pytest.raises(ValueError, match="leakage must be a finite number >= 0"):
        CONTROLLERS["asmc"](leakage=-1.0)


QUICK = ROOT / "configs" / "quick.toml"


@pytest.mark.parametrize(
    "overrides, key",
    [
        (["controller.name='lqr'", "controller.phi=0.1"], "controller.phi"),
        (["controller.name='lqr'", "search.bounds.q1=[0.0, 1.0]"], "search.bounds.q1"),
        (["search.bounds.q9=[0.1, 1.0]"], "search.bounds.q9"),
        (["controller.name='smc'", "controller.leakage=0.1"], "controller.leakage"),
        (["controller.dead_zone=-0.1"], "controller.dead_zone"),
        (["controller.leakage='strong'"], "controller.leakage"),
        (["controller.leakage=inf"], "controller.leakage"),
        (["controller.weights='cholesky'"], "controller.weights"),
        (["controller.name='lqr'", "controller.weights='full'"], "controller.weights"),
    ],
)
def test_config_refuses_options_and_bounds_a_family_cannot_take(overrides, key):
    with pytest.raises(UserError) as err:
        config.load(QUICK, overrides)
    assert str(err.value).startswith(f"{QUICK}: {key}:")


def test_an_asmc_remedy_is_an_option_and_off_leaves_the_run_as_it_was():
    """``[controller] dead_zone`` / ``leakage`` reach the family; unset or 0, the resolved
    config (config.json) and the digest (what resume compares) are those of before."""
    base = config.load(QUICK)
    assert "dead_zone" not in base.model_dump(mode="json")["controller"]
    for off in (["controller.dead_zone=0.0"], ["controller.leakage=0"]):
        cfg = config.load(QUICK, off)
        assert cfg.model_dump(mode="json") == base.model_dump(mode="json")
        assert cfg.digest() == base.digest()
    on = config.load(QUICK, ["controller.dead_zone=0.2", "controller.leakage=0.5"])
    assert on.controller.build().options() == {
        "switch": "sign",
        "phi": 0.05,
        "dead_zone": 0.2,
        "leakage": 0.5,
    }
    assert on.digest() != base.digest()


def test_one_config_serves_every_family(controller):
    """quick.toml's ASMC gain set stays in the config, unused, for the other families."""
    options = [f"controller.{k}={v!r}" for k, v in controller.options().items()]
    cfg = config.load(QUICK, [f"controller.name='{controller.name}'", *options])
    assert cfg.variable_names == controller.variables(3)
    usable = cfg.family_gain_sets()
    assert ("paper_table2" in usable) == (controller.name == "asmc")
    if controller.name != "asmc":
        from smctune.gains import from_gain_set

        with pytest.raises(UserError, match="another controller"):
            from_gain_set(cfg, "paper_table2", cfg.variable_names)


def test_log_scaled_variables_are_searched_in_log10():
    space = CONTROLLERS["lqr"]().space(2, {"r": (1e-2, 1e2)})
    assert space.search_names[-1] == "log10_r" and all(space.log)
    lo, hi = space.search_bounds()
    np.testing.assert_allclose(lo[-1], -2.0) and np.testing.assert_allclose(hi[-1], 2.0)
    X = np.random.default_rng(0).uniform(lo, hi, (50, len(lo)))
    np.testing.assert_allclose(space.to_search(space.to_gains(X)), X, rtol=0, atol=1e-14)
    with pytest.raises(ValueError, match="lower bound must be > 0"):
        DecisionSpace(("q",), (0.0,), (1.0,), (True,))
    linear = CONTROLLERS["smc"]().space(2)
    assert linear.search_names == list(linear.names) and not any(linear.log)


def test_the_listing_names_every_variable_and_the_law(controller):
    text = controller.describe()
    assert text.startswith(f"{controller.name}: ")
    for name in controller.variables(2):
        assert name in text
    assert "u" in text and controller.reference in text


# A static feedback that meets every constraint of quick.toml on the DIPC, found by a search
# directly in K; no LQR with a diagonal Q gives it.
QUICK_DESIGN = (-214.5, 6.66, 567.6, 180.4, 137.8, 132.3)


def test_sf_default_bounds_on_the_dipc_hold_the_design_that_meets_quick_toml():
    cfg = config.load(QUICK, ["controller.name='sf'"])
    space = cfg.space()
    assert space.names == tuple(f"K{j + 1}" for j in range(6)) and not any(space.log)
    assert all(
        lo <= k <= hi for lo, k, hi in zip(space.lower, QUICK_DESIGN, space.upper, strict=True)
    )
    sf = cfg.controller.build()
    margin = cfg.constraints.zero_dynamics_margin
    assert sf.zero_dynamics(*linearise(cfg.plant.build()), np.array([QUICK_DESIGN]))[0] < -margin


def test_sf_default_bounds_are_the_central_spread_of_lqr_gains(plant):
    """Two significant digits, rounded outward; they hold most, not all, of the LQR gains of
    an independent draw over the lqr family's weight box (a box from the extremes would be
    far wider: the gains span decades)."""
    from smctune.controllers.lqr import lqr_gain

    bounds = CONTROLLERS["sf"]().plant_bounds(plant)
    lo = np.array([bounds[f"K{j + 1}"][0] for j in range(2 * plant.n)])
    hi = np.array([bounds[f"K{j + 1}"][1] for j in range(2 * plant.n)])
    for v in (*lo, *hi):
        assert v == float(f"{v:.2g}")
    A, b = linearise(plant)
    rng = np.random.default_rng(1)
    n2 = 2 * plant.n
    K = []
    for _ in range(200):
        q, r = 10 ** rng.uniform(-3, 5, n2), 10 ** rng.uniform(-5, 2)
        K.append(lqr_gain(A, b, np.diag(q), r))
    inside = ((np.array(K) >= lo) & (np.array(K) <= hi)).mean(axis=0)
    assert (inside > 0.8).all() and (inside < 0.99).all(), inside


def test_sf_applies_minus_K_x_and_its_zero_dynamics_are_the_closed_loops(plant):
    sf = CONTROLLERS["sf"]()
    A, b = linearise(plant)
    K = np.array(list(CONTROLLERS["lqr"]().derive(lqr_weights(plant)[None], A, b).values()))[:, 0]
    res = reference(plant, sf, K[None], scenarios_for(plant, t_final=2.0), record=True)
    x, u = res.trajectory["x"][0, 0], res.trajectory["u"][0, 0]
    assert res.status[0, 0] == st.OK
    np.testing.assert_allclose(u, -x @ K, rtol=1e-12, atol=1e-12 * np.abs(u).max())
    want = np.linalg.eigvals(A - np.outer(b, K)).real.max()
    assert sf.zero_dynamics(A, b, K[None])[0] == pytest.approx(want, rel=1e-12)


def test_cholesky_weights_by_hand_and_against_an_independent_riccati_solve(plant):
    import scipy.linalg

    from smctune.controllers.lqr import cholesky_weight

    # q = (4, 9), rho21 = 0.5: L = [[2, 0], [0.5 sqrt(2 * 3), 3]]
    Q = cholesky_weight([4.0, 9.0], [0.5])
    np.testing.assert_allclose(Q, [[4.0, np.sqrt(6.0)], [np.sqrt(6.0), 1.5 + 9.0]], rtol=1e-15)
    lqr = CONTROLLERS["lqr"](weights="cholesky")
    n2 = 2 * plant.n
    names = lqr.variables(plant.n)
    assert names[:n2] == [f"q{i + 1}" for i in range(n2)] and names[-1] == "r"
    assert len(names) == n2 + n2 * (n2 - 1) // 2 + 1 and names[n2] == "rho2_1"
    w = lqr_weights(plant)
    A, b = linearise(plant)
    diagonal = CONTROLLERS["lqr"]().derive(w[None], A, b)
    zero_rho = np.r_[w[:n2], np.zeros(len(names) - n2 - 1), w[n2]]
    same = lqr.derive(zero_rho[None], A, b)
    for k in diagonal:  # Q = L Lᵀ with L_ii = √q_i: q_i to rounding
        np.testing.assert_allclose(same[k], diagonal[k], rtol=1e-9)
    rho = np.random.default_rng(0).uniform(-0.9, 0.9, len(names) - n2 - 1)
    g = np.r_[w[:n2], rho, w[n2]]
    K = np.array(list(lqr.derive(g[None], A, b).values()))[:, 0]
    Q = cholesky_weight(w[:n2], rho)
    P = scipy.linalg.solve_continuous_are(A, b[:, None], Q, [[w[n2]]])
    np.testing.assert_allclose(K, (b @ P) / w[n2], rtol=1e-8)
    assert lqr.zero_dynamics(A, b, g[None])[0] < 0
    assert not np.allclose(K, np.array(list(diagonal.values()))[:, 0])


def test_the_diagonal_lqr_keeps_its_key_and_the_cholesky_form_is_a_config_option():
    diagonal, cholesky = CONTROLLERS["lqr"](), CONTROLLERS["lqr"](weights="cholesky")
    assert diagonal.definition_key(3) == CONTROLLERS["lqr"](weights="diagonal").definition_key(3)
    assert diagonal.options() == {} and cholesky.options() == {"weights": "cholesky"}
    base = config.load(QUICK, ["controller.name='lqr'"])
    assert "weights" not in base.model_dump(mode="json")["controller"]
    cfg = config.load(QUICK, ["controller.name='lqr'", "controller.weights='cholesky'"])
    assert cfg.variable_names == cholesky.variables(3) and cfg.digest() != base.digest()
    assert "rho2_1" in CONTROLLERS["lqr"].describe()

"""Actuator saturation, a rate limit on u, measurement noise and a sampled-data law: what each
does, that both engines do it alike on every plant x controller, and its config."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from conftest import ROOT, scenarios_for, stabilising_asmc
from smctune import config
from smctune import status as st
from smctune.controllers import CONTROLLERS
from smctune.errors import UserError
from smctune.plants import PLANTS
from smctune.simulate import ControllerOptions
from smctune.simulate.compiled import simulate as compiled
from smctune.simulate.reference import simulate as reference
from test_compiled import HORIZON, assert_parity, gains_for

PERIOD = 4  # steps of the sampled-data law's period in these tests (4 ms)
# The two-model x realism matrix runs on a representative subset of the pairs: an n = 2
# plant and an n = 3 one, with every family.  Every pair's kernels keep their own parity
# tests in test_compiled (the one-model kernel: every disturbance kind, recorded
# trajectories; the two-model kernel: perturbed plants, drawn x0, both measurements).
REALISM_PLANTS = ["dipc", "furuta"]


def noisy(plant, sc, state=1e-3, acceleration=1e-2, seed=11):
    """``sc`` with measurement noise drawn as build_scenarios draws it (3n per step)."""
    std = np.r_[np.full(2 * plant.n, state), np.full(plant.n, acceleration)]
    again = scenarios_for(plant, "smooth", sc.x0, sc.t_final, sc.dt, sc.count, seed, noise_std=std)
    return dataclasses.replace(sc, noise=again.noise)


def rate_limit_for(plant, controller):
    """A rate limit where u is a state (inf elsewhere: the config refuses one)."""
    return 20.0 * plant.effort.umax_max if controller.control_state is not None else np.inf


# -- the two engines agree, option by option, on every family -----------------------------
@pytest.mark.parametrize("noise", [False, True], ids=["sampled", "noisy"])
@pytest.mark.parametrize("controller", sorted(CONTROLLERS), indirect=True)
@pytest.mark.parametrize("plant", REALISM_PLANTS, indirect=True)
def test_parity_with_saturation_rate_limit_and_a_sampled_law_or_noise(plant, controller, noise):
    """Saturated where it binds, rate-limited where u is a state, and either sampled every
    PERIOD steps (the one-model kernel; every branch of a sampled law: its sample, Euler update
    and held steps) or measured with noise (the two-model kernel), on REALISM_PLANTS."""
    gains = gains_for(plant, controller, count=6, seed=2)
    sc = scenarios_for(plant, "smooth", t_final=HORIZON, count=2, seed=7)
    rate = rate_limit_for(plant, controller)
    if noise:
        sc, period = noisy(plant, sc), 0
    else:
        period = PERIOD  # more than one step: a sample late or early differs
    free = reference(
        plant, controller, gains, sc, ControllerOptions(rate_limit=rate, period_steps=period)
    )
    alive = free.status == st.OK
    # Where the hardest-working survivor would pass it (a furuta LQR sampled: none survive).
    umax = free.metrics["umax"]
    sat = 0.9 * umax[alive].max() if alive.any() else 0.5 * np.median(umax)
    options = ControllerOptions(saturation=sat, rate_limit=rate, period_steps=period)
    assert_parity(plant, controller, gains, sc, options, sensitive=True)
    # The effort metrics are of the delivered u: never beyond the saturation, and at it.
    umax = reference(plant, controller, gains, sc, options).metrics["umax"]
    assert (umax <= sat).all() and (umax == sat).any()


def test_parity_with_each_option_alone():
    """Each option by itself on the DIPC's ASMC, strictly (no round-off allowance)."""
    plant, controller = PLANTS["dipc"](), CONTROLLERS["asmc"]()
    gains = gains_for(plant, controller, seed=2)
    sc = scenarios_for(plant, "smooth", t_final=1.0, count=2, seed=7)
    sat, rate = 5.0, rate_limit_for(plant, controller)
    cases = [
        (sc, ControllerOptions(saturation=sat)),
        (sc, ControllerOptions(rate_limit=rate)),
        (sc, ControllerOptions(period_steps=PERIOD)),
        (noisy(plant, sc), ControllerOptions()),
        (noisy(plant, sc, acceleration=0.0), ControllerOptions("model")),
        (noisy(plant, sc), ControllerOptions(period_steps=PERIOD)),  # sensors at the samples
    ]
    for scenarios, options in cases:
        assert assert_parity(plant, controller, gains, scenarios, options).any(), options


# -- what each option does ----------------------------------------------------------------
def _dipc_asmc(t_final=1.0):
    plant = PLANTS["dipc"]()
    gains = stabilising_asmc(plant)[None]
    return plant, CONTROLLERS["asmc"](), gains, scenarios_for(plant, "smooth", t_final=t_final)


# The behaviour of saturation, rate limit and noise on each engine. The reference's long runs
# (3-11 s each) are left to `make test`; the inner loop keeps the compiled engine's, and
# meets the reference's saturation, rate limit and noise in the parity tests below.
BEHAVIOUR_ENGINES = [pytest.param(reference, id="reference", marks=pytest.mark.slow),
                     pytest.param(compiled, id="compiled")]  # fmt: skip


@pytest.mark.parametrize("engine", BEHAVIOUR_ENGINES)
def test_saturation_limits_the_delivered_u_not_the_command(engine):
    plant, asmc, gains, sc = _dipc_asmc()
    free = engine(plant, asmc, gains, sc, record=True)
    peak = free.metrics["umax"][0, 0]
    sat = 0.5 * peak
    held = engine(plant, asmc, gains, sc, ControllerOptions(saturation=sat), record=True)
    assert held.metrics["umax"][0, 0] == sat  # reached, never passed
    assert np.nanmax(np.abs(held.trajectory["u"])) > sat  # the command winds past it
    assert held.metrics["itae_theta1"][0, 0] != free.metrics["itae_theta1"][0, 0]
    # A limit above every |u| changes nothing, bit for bit.
    loose = engine(plant, asmc, gains, sc, ControllerOptions(saturation=2.0 * peak))
    for name, value in free.metrics.items():
        np.testing.assert_array_equal(loose.metrics[name], value, err_msg=name)


@pytest.mark.parametrize("engine", BEHAVIOUR_ENGINES)
def test_the_rate_limit_bounds_every_step_of_u(engine):
    plant, asmc, gains, sc = _dipc_asmc()
    free = engine(plant, asmc, gains, sc)
    rate = 0.25 * free.metrics["udot_max"][0, 0]
    out = engine(plant, asmc, gains, sc, ControllerOptions(rate_limit=rate), record=True)
    u = out.trajectory["u"][0, 0]
    steps = np.abs(np.diff(u[np.isfinite(u)]))
    assert steps.max() <= rate * sc.dt * (1 + 1e-9)  # RK4 of a clipped rate: at most r dt
    assert steps.max() >= 0.99 * rate * sc.dt  # and it binds
    assert out.metrics["udot_max"][0, 0] == rate


@pytest.mark.parametrize("engine", [reference, compiled], ids=["reference", "compiled"])
@pytest.mark.parametrize("family", ["asmc", "lqr"])
def test_a_sampled_law_holds_u_over_each_period(engine, family):
    """U is a staircase: constant between samples, whether it is a state (the ASMC's) or
    computed (an LQR's); the recorded u at a sampling instant is the value held before it."""
    plant = PLANTS["dipc"]()
    controller = CONTROLLERS[family]()
    gains = stabilising_asmc(plant)[None] if family == "asmc" else gains_for(plant, controller)[:1]
    sc = scenarios_for(plant, "smooth", t_final=0.5)
    m = 5
    out = engine(plant, controller, gains, sc, ControllerOptions(period_steps=m), record=True)
    assert out.status[0, 0] == st.OK
    u = out.trajectory["u"][0, 0]
    held = u[1:].reshape(-1, m)  # steps 1..m hold sample 0, m+1..2m sample 1, ...
    np.testing.assert_array_equal(held, held[:, :1].repeat(m, axis=1))
    assert np.unique(held[:, 0]).size > 10  # and it does change at the samples
    # u's variation is its steps at the samples: tv_u counts them (it was 0 once).
    steps = np.abs(np.diff(held[:, 0]))
    np.testing.assert_allclose(out.metrics["tv_u"][0, 0], steps.sum(), rtol=1e-12)
    continuous = engine(plant, controller, gains, sc)
    assert out.metrics["itau"][0, 0] != continuous.metrics["itau"][0, 0]


def test_a_sampled_law_approaches_the_continuous_one_as_its_period_shrinks():
    plant, asmc, gains, _ = _dipc_asmc()
    sc = scenarios_for(plant, "smooth", t_final=1.0, dt=2.5e-4)
    exact = reference(plant, asmc, gains, sc).metrics["itae_theta1"][0, 0]
    gaps = []
    for m in (16, 8, 4):
        got = reference(plant, asmc, gains, sc, ControllerOptions(period_steps=m))
        gaps.append(abs(got.metrics["itae_theta1"][0, 0] - exact))
    assert gaps[0] > gaps[1] > gaps[2]  # first order in the period (Euler and hold)
    assert 1.4 < gaps[0] / gaps[1] < 2.9 and 1.4 < gaps[1] / gaps[2] < 2.9


@pytest.mark.parametrize("engine", BEHAVIOUR_ENGINES)
def test_noise_reaches_the_law_and_zero_noise_is_exact(engine):
    plant, asmc, gains, sc = _dipc_asmc()
    exact = engine(plant, asmc, gains, sc)
    quiet = engine(plant, asmc, gains, noisy(plant, sc, 0.0, 0.0))
    mild = engine(plant, asmc, gains, noisy(plant, sc))
    loud = engine(plant, asmc, gains, noisy(plant, sc, 1e-2, 1e-1))
    for name, value in exact.metrics.items():
        np.testing.assert_allclose(quiet.metrics[name], value, rtol=1e-12, err_msg=name)
    # The law's u moves with its sensors: the more noise, the more late variation in u.
    chatter = [r.metrics["chatter_u"][0, 0] for r in (exact, mild, loud)]
    assert chatter[0] < chatter[1] < chatter[2] and chatter[2] > 1.5 * chatter[0], chatter


def test_noise_is_drawn_per_scenario():
    """Common random numbers: scenario j's noise depends neither on the count nor the subset."""
    from smctune.execution.chunks import scenario_subset

    plant = PLANTS["cartpole"]()
    std = np.arange(1.0, 3 * plant.n + 1)
    big = scenarios_for(plant, "smooth", count=5, seed=4, noise_std=std)
    small = scenarios_for(plant, "smooth", count=2, seed=4, noise_std=std)
    assert big.noise.shape == (5, big.n_steps + 1, 3 * plant.n)
    np.testing.assert_array_equal(big.noise[:2], small.noise)
    np.testing.assert_array_equal(scenario_subset(big, slice(3, 5)).noise, big.noise[3:])
    measured = big.noise.reshape(-1, 3 * plant.n).std(axis=0)
    np.testing.assert_allclose(measured, std, rtol=0.05)  # the configured deviations
    assert not np.array_equal(big.noise[0], big.noise[1])


# -- config --------------------------------------------------------------------------------
def test_config_builds_the_options_and_the_noise():
    from smctune.evaluation import make_setup

    cfg = config.validate(
        {
            "scenario": {"t_final": 0.2, "noise": {"state_std": [1e-3] * 6}},
            "controller": {"saturation": 50.0, "rate_limit": 900.0, "period": 0.005},
        }
    )
    setup = make_setup(cfg)
    assert setup.options == ControllerOptions(saturation=50.0, rate_limit=900.0, period_steps=5)
    noise = setup.scenarios.noise
    assert noise.shape == (1, 201, 9)
    assert (noise[..., 6:] == 0).all() and noise[..., :6].std() > 5e-4
    # Off by default, and the paper's config keeps its digest.
    plain = config.validate({})
    assert make_setup(plain).options == ControllerOptions()
    assert plain.digest() == config.validate({"controller": {"saturation": None}}).digest()
    assert plain.digest() != config.validate({"controller": {"saturation": 50.0}}).digest()


@pytest.mark.parametrize(
    ("data", "where"),
    [
        ({"controller": {"name": "lqr", "rate_limit": 10.0}}, "controller.rate_limit"),
        ({"controller": {"period": 0.0025}}, "controller.period"),
        ({"controller": {"period": 0.0004}}, "controller.period"),
        ({"controller": {"saturation": 0.0}}, "controller.saturation"),
        ({"scenario": {"noise": {"state_std": [0.1, 0.1]}}}, "scenario.noise.state_std"),
        ({"scenario": {"noise": {"state_std": [-1.0] * 6}}}, "scenario.noise.state_std"),
        ({"scenario": {"noise": {"sensor": [1.0]}}}, "scenario.noise.sensor"),
        (
            {
                "scenario": {"noise": {"acceleration_std": [1.0] * 3}},
                "controller": {"measurement": "model"},
            },
            "scenario.noise.acceleration_std",
        ),  # fmt: skip
    ],
)
def test_bad_realism_keys_get_one_line_errors(data, where):
    with pytest.raises(UserError) as err:
        config.validate(data, "cfg.toml")
    message = str(err.value)
    assert message.startswith(f"cfg.toml: {where}") and "\n" not in message, message


def test_a_run_of_a_sampled_law_digests_its_metrics_version(monkeypatch):
    """A sampled run made when tv_u and chatter_u missed the samples' steps (version 1) no
    longer matches its digest, so resume refuses it; a continuous run keeps its digest."""
    quick = ROOT / "configs" / "quick.toml"
    sampled, continuous = config.load(quick, ["controller.period=0.004"]), config.load(quick)
    now = sampled.digest(), continuous.digest()
    monkeypatch.setattr(config, "SAMPLED_METRICS_VERSION", 1)
    assert sampled.digest() != now[0]
    assert continuous.digest() == now[1]

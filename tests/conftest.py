import _posixsubprocess
import math
import os
import subprocess
import sys
from itertools import product
from pathlib import Path

import numpy as np
import pytest
from hypothesis import settings

from smctune.controllers import CONTROLLERS, make_controller
from smctune.plants import PLANTS
from smctune.scenarios import DisturbanceSpec, build_scenarios

# Property tests draw the same examples on every machine and every run: a failure is
# reproducible, and the suite has no flake (a new example is found by editing the strategy).
settings.register_profile("suite", derandomize=True, print_blob=True)
settings.load_profile("suite")

ROOT = Path(__file__).resolve().parents[1]
PAPER_X0 = [math.pi / 6, 0.0, math.pi / 9, 0.0, 0.0, 0.0]
TABLE2 = [14.8847, 0.9702, -9.0875, 0.9746, 0.9944, 2.4008, 0.0360, 0.1440, 5.2881, 0.5762]
ASMC_NAMES_N3 = ["c1", "c2", "c3", "c4", "c5", "c6", "lam", "k", "xi", "beta"]


@pytest.fixture(params=sorted(PLANTS))
def plant(request):
    """Every registered plant, with its default parameters."""
    return PLANTS[request.param]()


# Every registered family with its default options, and the option forms that change its
# decision variables (the LQR's Cholesky weights): "<family>-<form>" builds the form.
FAMILY_FORMS = {"lqr-cholesky": {"weights": "cholesky"}}
FAMILY_CASES = sorted([*CONTROLLERS, *FAMILY_FORMS])


def build_family(case: str):
    """The family of a :data:`FAMILY_CASES` name, with that form's options."""
    return CONTROLLERS[case.split("-")[0]](**FAMILY_FORMS.get(case, {}))


@pytest.fixture(params=FAMILY_CASES)
def controller(request):
    """Every registered control family, with its default options, and every family form."""
    return build_family(request.param)


# The long reference-engine cases (5-25 s each) of tests that run every plant, or one long
# scenario: ``make test`` runs them, the inner loop (``make test-fast``) keeps a cheaper case of
# the same test. Test name: the plants marked slow (None: the test as a whole). The closed-loop
# checks of a family on every plant keep an n = 2 and an n = 3 plant (the cart-pole, the DIPC).
OTHER_PLANTS = {"crane", "furuta", "tipc"}
SLOW = {
    "test_energy_is_conserved_without_input": {"crane", "dipc", "furuta", "tipc"},
    "test_lqr_designs_give_stabilising_surfaces": {"crane", "dipc", "furuta", "tipc"},
    "test_pole_placement_designs_give_stabilising_surfaces": {"dipc", "tipc"},
    "test_sliding_variable_stays_at_zero_in_the_nominal_case": {"crane", "dipc", "furuta", "tipc"},
    "test_trajectory_metrics_agree_with_accumulated_ones": {"crane", "dipc", "furuta", "tipc"},
    "test_smc_reaches_its_surface_as_designed": OTHER_PLANTS,
    "test_super_twisting_reaches_s_zero_in_finite_time": OTHER_PLANTS,
    "test_lqr_applies_minus_K_x_in_closed_loop": OTHER_PLANTS,
    "test_sf_default_bounds_are_the_central_spread_of_lqr_gains": OTHER_PLANTS,
    "test_sf_applies_minus_K_x_and_its_zero_dynamics_are_the_closed_loops": OTHER_PLANTS,
    "test_asmc_leaves_its_surface_only_when_the_plant_is_not_its_model": OTHER_PLANTS,
    # Record mode's parity: the inner loop keeps the DIPC's pairs (every pair's kernel stays
    # covered there by its other parity tests).
    "test_recorded_trajectories_match_the_reference": {"cartpole", *OTHER_PLANTS},
    "test_asmc_boundary_layer_tends_to_the_sign_switch": None,
    "test_model_measurement_also_stabilises_and_differs_under_disturbance": None,
    "test_a_sampled_law_approaches_the_continuous_one_as_its_period_shrinks": None,
    "test_parity_with_each_option_alone": None,
}
# A matrix over every pair and a parameter: the inner loop keeps one value per pair, in
# turn over the sorted pairs, so that it still covers every pair and every value. Test name:
# (the parameter, its values in order).
ROTATED = {
    "test_parity_for_every_disturbance": ("kind", ("constant", "held", "none", "smooth")),
    "test_parity_with_saturation_rate_limit_and_a_sampled_law_or_noise": ("noise", (False, True)),
    "test_parity_with_model_accelerations_perturbed_plants_and_drawn_x0": (
        "measurement",
        ("measured", "model"),
    ),
}


def pytest_collection_modifyitems(items):
    """Tests of one plant x controller pair run on one worker of a parallel session
    (``--dist loadgroup``), so that each pair's kernels are compiled once, not once per worker;
    the cases in SLOW, and in ROTATED all but one value per pair, are marked ``slow``."""
    # Each pair's turn in ROTATED, from the registries: the same whatever a run selects.
    turn = {f"{p}-{c}": i for i, (p, c) in enumerate(product(sorted(PLANTS), FAMILY_CASES))}
    for item in items:
        params = getattr(getattr(item, "callspec", None), "params", {})
        pair = None
        if "plant" in params and "controller" in params:
            pair = f"{params['plant']}-{params['controller']}"
            item.add_marker(pytest.mark.xdist_group(pair))
        name = getattr(item, "originalname", item.name)
        if name in SLOW:
            plants = SLOW[name]
            plant = params.get("plant", params.get("name"))
            if plants is None or plant in plants:
                item.add_marker(pytest.mark.slow)
        if name in ROTATED and pair:
            key, values = ROTATED[name]
            if params[key] != values[turn[pair] % len(values)]:
                item.add_marker(pytest.mark.slow)


# Tests that start Python child processes (``tune``, notebook kernels, joblib workers) are
# marked ``subprocess``, tests that start a Dask cluster ``cluster``: ``make test-fast`` leaves
# both out. A test outside both that starts a Python child fails, naming the marks.
_CHILD_MARKS = ("subprocess", "cluster")
_current = {"item": None, "children": []}


def _python(path) -> bool:
    path = os.fsdecode(path) if path is not None else ""
    return path == sys.executable or os.path.basename(path).startswith("python")


def _watch(name, real, program):
    def wrapper(*args, **kwargs):
        item = _current["item"]
        if (
            item is not None
            and program(args)
            and not any(item.get_closest_marker(m) for m in _CHILD_MARKS)
        ):
            _current["children"].append(name)
        return real(*args, **kwargs)

    return wrapper


def pytest_configure(config):
    """Watch the ways a Python child process starts (the session's own workers start before)."""

    def program(args):
        return _python(args[0][0] if args[0] else None)

    _posixsubprocess.fork_exec = _watch("fork_exec", _posixsubprocess.fork_exec, program)
    subprocess._fork_exec = _watch("fork_exec", subprocess._fork_exec, program)
    os.posix_spawn = _watch("posix_spawn", os.posix_spawn, lambda a: _python(a[0]))
    os.fork = _watch("fork", os.fork, lambda a: True)


@pytest.hookimpl(wrapper=True)
def pytest_runtest_setup(item):
    _current["item"], _current["children"] = item, []
    return (yield)


@pytest.hookimpl(wrapper=True)
def pytest_runtest_call(item):
    result = yield
    if _current["children"]:
        pytest.fail(
            f"{item.nodeid} (or a fixture it set up) started a Python child process "
            f"({_current['children'][0]}): mark it `subprocess` (or `cluster` for a Dask cluster)",
            pytrace=False,
        )
    return result


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


def random_states(plant, rng, count, scale=0.8):
    """Generic states, angles within +-scale rad and rates within +-2."""
    x = rng.uniform(-1, 1, (count, 2 * plant.n))
    x[:, 0::2] *= scale
    x[:, 1::2] *= 2.0
    return x


def scenarios_for(plant, kind="none", x0=None, t_final=1.0, dt=1e-3, count=1, seed=3, **kw):
    """Scenarios of a plant with its own disturbance channels; x0 defaults to a small state."""
    spec = DisturbanceSpec(
        kind, plant.disturbance_offset, plant.disturbance_amplitude, knot_interval=0.3
    )
    x0 = small_x0(plant) if x0 is None else x0
    return build_scenarios(plant, x0, t_final, dt, spec, count=count, seed=seed, **kw)


def small_x0(plant):
    """A tenth of the plant's task state: close enough that linear designs stabilise it."""
    return 0.1 * np.asarray(plant.x0, dtype=float) + np.r_[0.02, np.zeros(2 * plant.n - 1)]


def moderate_linear_designs(plant, controller, count, rng, lo=None, hi=None):
    """Up to ``count`` decision vectors of ``lqr`` (either form) or ``sf`` from LQR designs of
    moderate weights (q_i within a decade of 1, r from 1 to 100), inside [lo, hi] (default:
    the family's space without a plant).  Well-behaved loops for the engine and export tests,
    which the search's seeds from the whole ``lqr`` box need not be (on the Furuta pendulum
    many of those fall from x0 within 25 ms).
    """
    if lo is None:
        space = controller.space(plant.n)
        lo, hi = np.array(space.lower), np.array(space.upper)
    n2 = 2 * plant.n
    weights = 10.0 ** rng.uniform([-1.0] * n2 + [0.0], [1.0] * n2 + [2.0], (20 * count, n2 + 1))
    return controller.designs_from_weights(plant, lo, hi, weights, count)


def stabilising_asmc(plant, k=1.0, xi=10.0, beta=1.0, weights=None):
    """ASMC gains whose sliding surface comes from a design on the linearisation.

    LQR designs first (heavier weights on positions or rates, or a dearer input,
    where Q = I gives no real pole -lam or a stiff surface), then pole
    placement: the first whose surface is well conditioned at the equilibrium,
    that is |B| / Σ|c_2i b_i| > 0.05 and the u mode |Psi / B| < 200 1/s (RK4 at
    dt = 1 ms stays stable).
    """
    from smctune.controllers.surfaces import lqr_gains, pole_placement_gains
    from smctune.plants.linear import linearise

    A, b = linearise(plant)
    bv = b[1::2]
    n2 = 2 * plant.n
    base = np.ones(n2) if weights is None else np.asarray(weights, float)

    def designs():
        for R in (1.0, 1e2, 1e4):
            for pos, rate in ((1, 1), (10, 1), (1, 10), (100, 1), (1, 100)):
                w = base.copy()
                w[0::2] *= pos
                w[1::2] *= rate
                try:
                    yield lqr_gains(plant, Q=np.diag(w), R=R)
                except ValueError:
                    continue
        yield pole_placement_gains(plant, -np.linspace(1.0, 2.5, n2))

    for c, lam in designs():
        B = c[1::2] @ bv
        ratio = abs(B) / np.abs(c[1::2] * bv).sum()
        stiffness = abs((c[0::2] + lam * c[1::2]) @ bv / B)
        if ratio > 0.05 and stiffness < 200:
            return np.r_[c, lam, k, xi, beta]
    raise AssertionError(f"no well-conditioned linear surface for {plant.name}")


def mixed_asmc(plant, count=10, seed=0):
    """Stabilising LQR surfaces (two scalings of c) then uniform draws from the paper's box."""
    rng = np.random.default_rng(seed)
    n2 = 2 * plant.n
    base = stabilising_asmc(plant)
    stable = [base, np.r_[2.5 * base[:n2], base[n2], 0.5, 5.0, 2.0]]
    uniform = np.column_stack(
        [
            rng.uniform(-20, 20, (count, n2)),
            rng.uniform(0.01, 10, (count, 2)),
            rng.uniform(0.1, 50, count),
            rng.uniform(0.1, 10, count),
        ]
    )
    return np.vstack([np.array(stable), uniform])


def asmc():
    return make_controller("asmc")


def assert_identical(a, b, row_a=slice(None), row_b=slice(None)):
    """Two SimResults (or the given candidate rows of them) are equal bit for bit."""
    np.testing.assert_array_equal(a.status[row_a], b.status[row_b])
    np.testing.assert_array_equal(a.t_fail[row_a], b.t_fail[row_b])
    for name in a.metrics:
        np.testing.assert_array_equal(a.metrics[name][row_a], b.metrics[name][row_b], err_msg=name)

"""`tune export`: the exported C and Python laws, run in closed loop against the simulator's
plant, follow the reference engine's own sampled-data run of the same member."""

from __future__ import annotations

import importlib.util
import json
import math
import shutil
from dataclasses import replace

import numpy as np
import pytest

from conftest import moderate_linear_designs, scenarios_for, stabilising_asmc
from smctune.controllers import CONTROLLERS
from smctune.export import c as c_target
from smctune.export import python as py_target
from smctune.export.layout import stem
from smctune.export.program import build_program
from smctune.export.verify import CFLAGS, CLaw, c_compiler, closed_loop, compile_c
from smctune.simulate import ControllerOptions
from smctune.simulate.reference import simulate as reference

PLANTS_N2_N3 = ["furuta", "dipc"]
FAMILIES = sorted(CONTROLLERS)
HORIZON = 0.3  # s
PERIOD = 4  # steps of dt = 1 ms per call of the exported law
TIGHT = 1e-9  # double: max |error| / max |signal|, per signal
LOOSE = 1e-6  # double, under a disturbance, after sgn(s) first switches (measured: 2e-11)
SINGLE = 1e-3  # float, over HORIZON

needs_cc = pytest.mark.skipif(c_compiler() is None, reason="no C compiler (cc, gcc or clang)")


def member_gains(plant, controller):
    """A stabilising member of each family: linear designs (an LQR with a dear input)."""
    if controller.name == "asmc":
        return stabilising_asmc(plant)
    if controller.name == "lqr":
        return np.r_[np.ones(2 * plant.n), 100.0]
    rng = np.random.default_rng(0)
    if hasattr(controller, "designs_from_weights"):  # sf: a moderate LQR design's K
        return moderate_linear_designs(plant, controller, 1, rng)[0]
    space = controller.space(plant.n)
    lo, hi = np.array(space.lower), np.array(space.upper)
    return controller.linear_designs(plant, lo, hi, 1, rng)[0]


_PROGRAMS: dict = {}


def program_for(plant, controller, options):
    """The export program, built once per (plant, family, options) in this process."""
    key = (plant.name, controller.name, tuple(controller.options().items()), options)
    if key not in _PROGRAMS:
        _PROGRAMS[key] = build_program(plant, controller, member_gains(plant, controller), options)
    return _PROGRAMS[key]


def python_law(program, period, folder):
    path = folder / py_target.filename(program)
    path.write_text(py_target.source(program, period))
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def c_law(program, period, folder, single=False, extra=()):
    for name, text in c_target.sources(program, single, period).items():
        (folder / name).write_text(text)
    return CLaw(compile_c(folder, stem(program), extra), program, single)


def gap(a, b, upto=None):
    """Max |a - b| over max |b| on the grid points where b is finite (before ``upto``)."""
    a, b = np.asarray(a)[1:upto], np.asarray(b)[1:upto]
    ok = np.isfinite(b)
    scale = np.max(np.abs(b[ok]))
    return np.max(np.abs(a[ok] - b[ok])) / scale if scale > 0 else np.max(np.abs(a[ok]))


def first_switch(s):
    """Index of the first grid point where sgn(s) changes after t = 0 (None: never)."""
    sign = np.sign(np.asarray(s)[1:])
    flips = np.flatnonzero(np.isfinite(sign[1:]) & (sign[1:] != sign[:-1]) & (sign[:-1] != 0))
    return int(flips[0]) + 2 if len(flips) else None


def compare(plant, controller, options, kind, law_of, tol=TIGHT):
    """Run the exported law and the reference engine; return the worst gap (x, u).

    Under a delay (``options.delay``) the harness applies each u that many calls late.
    """
    program = program_for(plant, controller, replace(options, delay=0))  # the same law
    sc = scenarios_for(plant, kind, t_final=HORIZON)
    ref = reference(plant, controller, program_gains(plant, controller), sc, options, record=True)
    law = law_of(program, options.period_steps * sc.dt)
    out = closed_loop(plant, law, sc, 0, options.period_steps, delay=options.delay)
    tr = ref.trajectory
    assert out.status == ref.status[0, 0], (out.status, ref.status[0, 0])
    assert np.isfinite(out.x).all() and np.abs(out.u[1:]).max() > 0  # it ran and acted
    upto = None
    if kind != "none" and "s" in tr:  # a sliding law's chattering amplifies round-off
        upto = first_switch(tr["s"][0, 0])
        whole = gap(out.x, tr["x"][0, 0]), gap(out.u, tr["u"][0, 0])
        assert max(whole) <= LOOSE, f"{plant.name} {controller.name}: {whole}"
    gaps = gap(out.x, tr["x"][0, 0], upto), gap(out.u, tr["u"][0, 0], upto)
    assert max(gaps) <= tol, f"{plant.name} {controller.name}: x {gaps[0]:.2e}, u {gaps[1]:.2e}"
    return gaps


def program_gains(plant, controller):
    return member_gains(plant, controller)[None]


SAMPLED = ControllerOptions(period_steps=PERIOD)


@pytest.mark.parametrize("kind", ["none", "smooth"])
@pytest.mark.parametrize("family", FAMILIES)
@pytest.mark.parametrize("plant", PLANTS_N2_N3, indirect=True)
def test_python_export_follows_the_simulator(plant, family, kind, tmp_path):
    """Tight without a disturbance; under one, tight until sgn(s) first switches."""
    controller = CONTROLLERS[family]()
    compare(plant, controller, SAMPLED, kind, lambda p, T: python_law(p, T, tmp_path))


@pytest.mark.parametrize("kind", ["none", "smooth"])
def test_an_outside_plant_and_law_export_the_same_way(kind, tmp_path):
    """The worked example of docs/own-system.md (a reaction wheel with friction, a power-rate
    SMC), each from its own file: its Python export follows the simulator as the zoo's do."""
    from conftest import ROOT
    from smctune.controllers import CONTROLLERS as LAWS
    from smctune.plants import PLANTS as ZOO

    example = ROOT / "examples" / "reaction_wheel"
    plant = ZOO.from_source(str(example / "rig.py"))()
    controller = LAWS.from_source(str(example / "power_rate_smc.py"))()
    compare(plant, controller, SAMPLED, kind, lambda p, T: python_law(p, T, tmp_path))


@pytest.mark.parametrize("family", ["asmc", "lqr"])
def test_python_export_applied_one_sample_late_follows_the_delayed_simulator(family, tmp_path):
    """The rig applies each u one call late; the reference engine runs controller.delay = 1."""
    from smctune.plants import PLANTS

    plant, controller = PLANTS["dipc"](), CONTROLLERS[family]()
    late = replace(SAMPLED, delay=1)
    compare(plant, controller, late, "none", lambda p, T: python_law(p, T, tmp_path))
    # The delay acts: the simulator's u differs from the undelayed run's.
    sc, gains = scenarios_for(plant, "none", t_final=HORIZON), program_gains(plant, controller)
    runs = [reference(plant, controller, gains, sc, o, record=True) for o in (SAMPLED, late)]
    u = [run.trajectory["u"][0, 0] for run in runs]
    assert np.abs(u[1] - u[0]).max() > 1e-3 * np.abs(u[0]).max()


@pytest.mark.subprocess
@needs_cc
@pytest.mark.parametrize("family", FAMILIES)
@pytest.mark.parametrize("plant", PLANTS_N2_N3, indirect=True)
def test_c_export_compiles_cleanly_and_follows_the_simulator(plant, family, tmp_path):
    controller = CONTROLLERS[family]()
    compare(plant, controller, SAMPLED, "none", lambda p, T: c_law(p, T, tmp_path))


@pytest.mark.subprocess
@needs_cc
@pytest.mark.parametrize("family", FAMILIES)
@pytest.mark.parametrize("plant", PLANTS_N2_N3, indirect=True)
def test_c_export_under_a_disturbance(plant, family, tmp_path):
    """Equal statuses; tight until sgn(s) first switches (a linear law: throughout)."""
    controller = CONTROLLERS[family]()
    compare(plant, controller, SAMPLED, "smooth", lambda p, T: c_law(p, T, tmp_path))


@pytest.mark.subprocess
@needs_cc
@pytest.mark.parametrize("family, share", [("asmc", 0.5), ("smc", 0.9)])
def test_c_and_python_with_saturation_and_a_rate_limit(family, share, tmp_path):
    """A sampled law whose saturation binds (and, for the ASMC, its rate limit).

    ``share`` of the free run's max |u|: at half of it the SMC on the DIPC sits on the limit
    for most of the run and round-off grows to 4e-8 in 0.3 s (an ill-conditioned loop, the
    same in C and Python), so it is held at 0.9 there.
    """
    from smctune.plants import PLANTS

    plant, controller = PLANTS["dipc"](), CONTROLLERS[family]()
    sc = scenarios_for(plant, "none", t_final=HORIZON)
    free = reference(plant, controller, program_gains(plant, controller), sc, SAMPLED)
    sat = share * float(free.metrics["umax"][0, 0])
    rate = 0.5 * float(free.metrics["udot_max"][0, 0]) if family == "asmc" else math.inf
    options = ControllerOptions(saturation=sat, rate_limit=rate, period_steps=PERIOD)
    bound = reference(plant, controller, program_gains(plant, controller), sc, options)
    assert bound.metrics["umax"][0, 0] == sat  # the limit binds
    compare(plant, controller, options, "none", lambda p, T: c_law(p, T, tmp_path))
    compare(plant, controller, options, "none", lambda p, T: python_law(p, T, tmp_path))


# The ASMC's remedies (docs/controllers.md) on the Furuta member: a dead zone its |s| (up to
# 1.3e-3 in HORIZON under the smooth disturbance) enters and leaves, and a strong leakage.
EXPORT_REMEDIES = {"dead_zone": 5e-4, "leakage": 10.0}


@pytest.mark.subprocess
@needs_cc
@pytest.mark.parametrize("remedy", sorted(EXPORT_REMEDIES))
def test_c_and_python_with_each_asmc_remedy(remedy, tmp_path):
    """The remedy is exported: C and Python follow the reference engine's run of the law with
    it, which differs from the paper's law by far more than the tolerances."""
    from smctune.plants import PLANTS

    plant = PLANTS["furuta"]()
    controller = CONTROLLERS["asmc"](**{remedy: EXPORT_REMEDIES[remedy]})
    sc = scenarios_for(plant, "smooth", t_final=HORIZON)
    gains = program_gains(plant, controller)
    held = reference(plant, controller, gains, sc, SAMPLED, record=True).trajectory
    paper = reference(plant, CONTROLLERS["asmc"](), gains, sc, SAMPLED, record=True).trajectory
    assert gap(held["u"][0, 0], paper["u"][0, 0]) > 10 * LOOSE  # the remedy acts (8e-5)
    if remedy == "dead_zone":  # v̂' = 0 inside the zone, |s|/k outside: both happen
        s = np.abs(held["s"][0, 0, 1:])
        assert (s < EXPORT_REMEDIES[remedy]).any() and (s > EXPORT_REMEDIES[remedy]).any()
    folder = {"c": tmp_path / "c", "python": tmp_path / "py"}
    for f in folder.values():
        f.mkdir()
    compare(plant, controller, SAMPLED, "smooth", lambda p, T: c_law(p, T, folder["c"]))
    compare(plant, controller, SAMPLED, "smooth", lambda p, T: python_law(p, T, folder["python"]))


@pytest.mark.subprocess
@needs_cc
def test_model_measurement_takes_null_accelerations(tmp_path):
    """Under ``model`` the ASMC reads no accelerations: the C law runs on NULL x'."""
    from smctune.plants import PLANTS

    plant, controller = PLANTS["dipc"](), CONTROLLERS["asmc"]()
    options = ControllerOptions("model", period_steps=PERIOD)
    program = program_for(plant, controller, options)
    assert not program.reads_accelerations(program.step)
    assert not program.reads_accelerations(program.init)
    law = c_law(program, PERIOD * 1e-3, tmp_path)

    class NoAccelerations:  # passes NULL for x' to init and step
        State = law.State

        def init(self, state, x0, xdot0):
            law.init(state, x0, None)

        def command(self, state, t, x):
            return law.command(state, t, x)

        def step(self, state, t, x, xdot):
            return law.step(state, t, x, None)

    sc = scenarios_for(plant, "smooth", t_final=HORIZON)
    ref = reference(plant, controller, program_gains(plant, controller), sc, options, record=True)
    out = closed_loop(plant, NoAccelerations(), sc, 0, PERIOD)
    upto = first_switch(ref.trajectory["s"][0, 0])
    assert out.status == ref.status[0, 0]
    assert gap(out.x, ref.trajectory["x"][0, 0], upto) <= TIGHT
    assert gap(out.u, ref.trajectory["u"][0, 0], upto) <= TIGHT


@pytest.mark.subprocess
@needs_cc
@pytest.mark.parametrize("plant", PLANTS_N2_N3, indirect=True)
def test_single_precision_compiles_with_conversion_warnings_and_follows(plant, tmp_path):
    """Float code, -Wconversion too, within SINGLE of the double-precision simulator."""
    controller = CONTROLLERS["asmc"]()

    def law_of(program, T):
        return c_law(program, T, tmp_path, single=True, extra=("-Wconversion",))

    x_gap, u_gap = compare(plant, controller, SAMPLED, "none", law_of, tol=SINGLE)
    assert max(x_gap, u_gap) > 1e-12  # it really ran in float


def test_generated_c_has_only_math_h_and_no_mutable_globals():
    from smctune.plants import PLANTS

    plant = PLANTS["dipc"]()
    options = ControllerOptions(saturation=5.0, rate_limit=100.0, period_steps=PERIOD)
    program = program_for(plant, CONTROLLERS["asmc"](), options)
    files = c_target.sources(program, False, 0.004)
    source = files["dipc_asmc.c"]
    includes = [line for line in source.splitlines() if line.startswith("#include")]
    assert includes == ["#include <math.h>", '#include "dipc_asmc.h"']
    file_scope = [line for line in source.splitlines() if line and not line[0].isspace()]
    objects = [ln for ln in file_scope if ln.endswith(";") and "(" not in ln]
    assert objects and all(ln.startswith("static const ") for ln in objects), objects
    assert "malloc" not in source and "5.0" in source and "100.0" in source
    assert "#include <math.h>" not in files["dipc_asmc.h"]  # the header needs nothing


# -- the command: a run's member, its files and its bad input ---------------------------------
@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """A one-generation DIPC search (reference engine), in this process."""
    import smctune
    from search_helpers import write_tiny

    folder = tmp_path_factory.mktemp("export")
    config = write_tiny(folder, generations=1, population=8, t_final=0.3)
    result = smctune.tune(config, run_id="tiny")
    return result.path


def test_export_writes_c_python_and_json_with_a_readme(tiny_run, tmp_path):
    from smctune.export.write import export

    files = export(tiny_run, "knee", lang="json", out=tmp_path / "json", period=0.004)
    doc = json.loads((tmp_path / "json" / "dipc_asmc.json").read_text())
    assert doc["period_s"] == 0.004 and doc["controller"] == "asmc"
    assert [e["name"] for e in doc["state"]][:2] == ["theta1", "theta1_d"]
    assert doc["gains"]["lam"]["unit"] == "1/s" and doc["needs_accelerations"] is True
    readme = (tmp_path / "json" / "README.md").read_text()
    assert "sampled every 0.004 s" in readme and "accelerations" in readme
    # The member's metrics with u applied one sample late, beside the others.
    header = next(line for line in readme.splitlines() if line.startswith("| metric |"))
    assert header.endswith("| u one sample late |") and "`controller.delay = 1`" in readme
    itau = next(line for line in readme.splitlines() if line.startswith("| itau |"))
    cells = [float(c) for c in itau.strip("| ").split(" | ")[1:]]
    assert len(cells) == 3 and cells[2] != cells[1]  # the delay costs something
    assert "Not validated" in readme and {f.name for f in files} == {"dipc_asmc.json", "README.md"}
    files = export(tiny_run, "knee", lang="python", out=tmp_path / "py", resimulate=False)
    assert {f.name for f in files} == {"dipc_asmc.py", "README.md"}


def test_readme_gives_the_members_vhat_growth_and_the_remedies(tiny_run, tmp_path):
    """The README's growth rate of v̂ is the slope over the second half of the horizon of the
    member re-simulated as exported (median over the run's scenarios); it names the remedies."""
    import re

    from smctune import evaluation
    from smctune.export.member import load_member
    from smctune.export.write import export

    export(tiny_run, "knee", lang="python", out=tmp_path / "py", period=0.004)
    readme = (tmp_path / "py" / "README.md").read_text()
    assert "## Long runs" in readme and "the law has no remedy on" in readme
    assert "`dead_zone = δ`" in readme and "`leakage = σ`" in readme
    found = re.search(r"over the last (\S+) s of its (\S+) s run, v̂ grows at (\S+) per s", readme)
    window, horizon, rate = map(float, found.groups())
    member = load_member(tiny_run, "knee", period=0.004)
    cfg = member.run.config_override(["controller.period=0.004"])
    setup = evaluation.make_setup(cfg)
    tr = evaluation.per_scenario(setup, member.gains[None], record=True).trajectory
    late = tr["t"] >= 0.5 * tr["t"][-1]
    slopes = [np.polyfit(tr["t"][late], v[late], 1)[0] for v in tr["vhat"][0]]
    assert horizon == pytest.approx(tr["t"][-1]) and window == pytest.approx(0.15, abs=2e-3)
    assert rate == pytest.approx(np.median(slopes), rel=1e-2) and rate > 0


def stand_in_member(row, validation):
    """A member of a run "r1" as export.member.load_member gives one (knee, 4 ms period)."""
    from types import SimpleNamespace

    import pandas as pd

    run = SimpleNamespace(name="r1", path="runs/r1", objectives=["itae_x"])
    return SimpleNamespace(
        run=run,
        label="knee",
        front="final",
        row=row,
        period=0.004,
        period_steps=4,
        run_period_steps=4,
        dt=0.001,
        metrics=pd.Series({"itae_x": 1.5}),
        validation=validation,
    )


def test_readme_gives_each_resimulations_status_and_failure_time():
    """A re-simulation that fails has integrals over [0, t_fail] only (its ITAE can look
    better than the tuned one's), so the table leads with status and t_fail."""
    import pandas as pd

    from smctune.export import readme
    from smctune.plants import PLANTS

    program = program_for(PLANTS["dipc"](), CONTROLLERS["lqr"](), SAMPLED)
    member = stand_in_member(row=0, validation=None)
    member.metrics = pd.Series({"status": "ok", "t_fail": float("nan"), "itae_x": 1.5})
    member.run_period_steps = 0  # tuned in continuous time: the sampled column is shown
    sampled = pd.Series({"status": "angle", "t_fail": 0.439, "itae_x": 0.043})
    text = readme.text(program, member, "c", "double", sampled=sampled)
    rows = [line for line in text.splitlines() if line.startswith("| ")]
    assert rows[:4] == [
        "| metric | as tuned | sampled every 0.004 s |",
        "| status | ok | angle |",
        "| t_fail | - | 0.439 |",
        "| itae_x | 1.5 | 0.043 |",
    ]


def test_readme_of_a_law_with_a_remedy_says_so():

    from smctune.export import readme
    from smctune.export.growth import Growth
    from smctune.plants import PLANTS

    controller = CONTROLLERS["asmc"](dead_zone=0.2)
    program = program_for(PLANTS["furuta"](), controller, SAMPLED)
    member = stand_in_member(row=0, validation=None)
    growth = Growth(rate=1e-4, largest=2e-4, final=0.5, window=(5.0, 10.0), scenarios=3, of=4)
    text = readme.text(program, member, "c", "double", growth=growth)
    assert "This law has a dead zone, `dead_zone = δ`" in text
    assert "4 scenario(s) (3 survived)" in text and "v̂ grows at 0.0001 per s" in text
    assert "Remedies, options" not in text and "'dead_zone': 0.2" in text


@pytest.mark.parametrize(
    "kwargs, words",
    [
        ({"pick": "99"}, "member '99'"),
        ({"period": 0.0015}, "not a whole number of steps"),
        ({"period": -1.0}, "--period"),
        ({"lang": "rust"}, "--lang"),
        ({"precision": "single", "lang": "python"}, "only for --lang c"),
    ],
)
def test_export_refuses_bad_input_in_one_line(tiny_run, tmp_path, kwargs, words):
    from smctune.errors import UserError
    from smctune.export.write import export

    args = {"lang": "c", "out": tmp_path / "out", "resimulate": False} | kwargs
    with pytest.raises(UserError) as err:
        export(tiny_run, **args)
    assert words in str(err.value) and "\n" not in str(err.value)
    assert err.value.exit_code == 2


def test_export_refuses_a_non_empty_out_unless_forced_and_a_run_without_a_front(tiny_run, tmp_path):
    from smctune.errors import UserError
    from smctune.export.write import export

    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("x")
    with pytest.raises(UserError, match="not empty"):
        export(tiny_run, lang="json", out=out, resimulate=False)
    export(tiny_run, lang="json", out=out, resimulate=False, force=True)
    bare = tmp_path / "bare"
    shutil.copytree(tiny_run, bare)
    (bare / "pareto.parquet").unlink()
    with pytest.raises(UserError, match="Pareto"):
        export(bare, lang="json", out=tmp_path / "o2", resimulate=False)


@pytest.mark.subprocess
@needs_cc
def test_exported_knee_of_a_run_follows_the_simulator(tiny_run, tmp_path):
    """``tune export`` end to end: the run's knee, written as C and as Python, compiled and
    loaded, follows the reference engine over the whole horizon of the run's scenario (its
    disturbance off: the loop is then well conditioned), sampled every dt."""
    from smctune import evaluation
    from smctune.export.member import load_member
    from smctune.export.write import export, program_of

    member = load_member(tiny_run, "knee")
    cfg = member.run.config_override(
        [f"controller.period={member.period!r}", 'scenario.disturbance.kind="none"']
    )
    setup = evaluation.make_setup(cfg, "reference")
    program = program_of(setup.plant, setup.controller, member.gains, setup.options)
    ref = evaluation.per_scenario(setup, member.gains[None], record=True)
    tr = ref.trajectory
    export(tiny_run, "knee", lang="c", out=tmp_path / "c", resimulate=False)
    export(tiny_run, "knee", lang="python", out=tmp_path / "py", resimulate=False)
    name = stem(program)
    spec = importlib.util.spec_from_file_location(name, tmp_path / "py" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    laws = {"c": CLaw(compile_c(tmp_path / "c", name), program), "python": module}
    for lang, law in laws.items():
        out = closed_loop(setup.plant, law, setup.scenarios, 0, member.period_steps, setup.limits)
        assert out.status == ref.status[0, 0], lang
        assert np.isfinite(out.x).all() and np.abs(out.u[1:]).max() > 0, lang
        assert gap(out.x, tr["x"][0, 0]) <= TIGHT, lang
        assert gap(out.u, tr["u"][0, 0]) <= TIGHT, lang


def test_tune_export_command_lists_its_files(tiny_run, tmp_path, capsys):
    from smctune.cli import main

    out = tmp_path / "c"
    assert (
        main(["export", str(tiny_run), "--lang", "c", "--out", str(out), "--period", "0.004"]) == 0
    )
    printed = capsys.readouterr().out
    assert f"wrote 3 files to {out}" in printed
    assert sorted(p.name for p in out.iterdir()) == ["README.md", "dipc_asmc.c", "dipc_asmc.h"]
    assert "#define DIPC_ASMC_PERIOD 0.004" in (out / "dipc_asmc.h").read_text()


@pytest.mark.parametrize(
    "args, words",
    [
        (["{missing}", "--lang", "c"], "missing"),
        (["{run}", "--lang", "c", "--pick", "99"], "member '99'"),
        (["{run}", "--lang", "c", "--pick", "first"], "member 'first'"),
        (["{run}", "--lang", "c", "--period", "0.0015"], "--period 0.0015"),
        (["{run}", "--lang", "c", "--period", "0"], "--period 0"),
        (["{run}", "--lang", "rust"], "--lang"),
        (["{run}", "--lang", "c", "--front", "best"], "--front"),
        (["{run}", "--lang", "c", "--out", "{full}"], "not empty"),
    ],
)
def test_tune_export_refuses_bad_input_in_one_line(tiny_run, tmp_path, capsys, args, words):
    from smctune.cli import main

    full = tmp_path / "full"
    full.mkdir()
    (full / "keep.txt").write_text("x")
    where = {"run": tiny_run, "missing": tmp_path / "missing", "full": full}
    argv = ["export"] + [a.format(**where) for a in args]
    if "--out" not in argv:
        argv += ["--out", str(tmp_path / "out")]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("tune: error:") and "\n" not in err and words in err, err
    assert not (tmp_path / "out").exists()  # nothing written


@pytest.mark.subprocess
@needs_cc
def test_the_c_main_of_docs_export_compiles_and_holds_the_pendulum(tmp_path):
    """The example ``main`` of docs/export.md, against the Furuta ASMC's export, builds without
    a warning and keeps the pendulum upright for 2 s."""
    import re
    import subprocess

    from conftest import ROOT
    from smctune.plants import PLANTS

    text = (ROOT / "docs" / "export.md").read_text(encoding="utf-8")
    main = re.search(r"```c\n(.*?)```", text.split("<!-- example-main -->", 1)[1], re.S)
    assert main, "docs/export.md lost its example main"
    (tmp_path / "main.c").write_text(main.group(1))
    program = program_for(PLANTS["furuta"](), CONTROLLERS["asmc"](), SAMPLED)
    for name, source in c_target.sources(program, False, PERIOD * 1e-3).items():
        (tmp_path / name).write_text(source)
    cmd = [c_compiler(), *CFLAGS, "-o", "main", "main.c", "furuta_asmc.c", "-lm"]
    built = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True)
    assert built.returncode == 0 and not built.stderr.strip(), built.stderr
    done = subprocess.run([str(tmp_path / "main")], capture_output=True, text=True)
    assert done.returncode == 0, done.stdout
    alpha = float(re.search(r"alpha = (\S+) rad", done.stdout).group(1))
    assert done.stdout.startswith("t = 2.000 s") and abs(alpha) < 1e-3, done.stdout


def test_readme_gives_the_validated_success_rate_and_what_was_not_checked():
    """The README of a validated member quotes its success rate; a JSON README claims no run."""

    import pandas as pd

    from smctune.export import readme
    from smctune.plants import PLANTS

    program = program_for(PLANTS["dipc"](), CONTROLLERS["lqr"](), SAMPLED)
    validation = pd.Series(
        {
            "scenarios": 1000,
            "success": 0.956,
            "success_lo": 0.942,
            "success_hi": 0.967,
            "survived": 0.99,
        }
    )
    member = stand_in_member(row=3, validation=validation)
    text = readme.text(program, member, "c", "double")
    assert "1000 held-out scenarios): success 95.6% [94.2%, 96.7%], survived 99.0%" in text
    assert "| itae_x | 1.5 |" in text and "pass NULL" in text  # the LQR reads no x'
    assert "compiles the C target" in text and "no computation delay" in text
    json_text = readme.text(program, member, "json", "double")
    assert "compiles" not in json_text and "checked in closed loop" in json_text

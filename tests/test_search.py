"""The search: determinism, resume, Pareto set, Table 1 operators."""

import signal

import numpy as np
import pandas as pd
import pytest
from pymoo.core.population import Population
from pymoo.core.problem import Problem

from search_helpers import archive_bytes, interrupt_run, tune, write_tiny
from smctune import faults
from smctune.tuning.front import non_dominated
from smctune.tuning.operators import FractionMating, crossover_count


@pytest.mark.subprocess
def test_same_seed_gives_bit_identical_archives(tmp_path):
    """On the reference engine (the compiled one: test_compiled_engine_archives_...)."""
    cfg = write_tiny(tmp_path, generations=4, engine="reference", t_final=0.5)
    tune("--config", cfg, "--run-id", "a", "--quiet")
    tune("--config", cfg, "--run-id", "b", "--quiet")
    a, b = archive_bytes(tmp_path / "runs" / "a"), archive_bytes(tmp_path / "runs" / "b")
    assert list(a) == [
        f"{folder}/gen_{g:06d}.parquet" for folder in ("generations", "entrants") for g in range(5)
    ] + ["pareto.parquet", "pareto_all.parquet"]
    assert a == b
    other = write_tiny(
        tmp_path / "x" if (tmp_path / "x").mkdir() is None else None,
        engine="reference",
        t_final=0.5,
    )
    text = other.read_text().replace("seed = 7", "seed = 8")
    other.write_text(text)
    tune("--config", other, "--run-id", "c", "--quiet")
    c = archive_bytes(tmp_path / "x" / "runs" / "c")
    assert c["generations/gen_000004.parquet"] != a["generations/gen_000004.parquet"]


@pytest.mark.subprocess
@pytest.mark.parametrize("sig", [None, signal.SIGINT], ids=["crash", "SIGINT"])
def test_killed_run_resumes_bit_identical(tmp_path, sig):
    """A crash right after generation 3's commit, or a real SIGINT there (the process
    sends it itself at that write point, so it lands mid-run on any machine)."""
    cfg = write_tiny(tmp_path, generations=6, t_final=0.5)
    tune("--config", cfg, "--run-id", "whole", "--quiet")
    run = tmp_path / "runs" / "cut"
    code, err = interrupt_run(cfg, run, 3, sig=sig)
    if sig == signal.SIGINT:
        assert code == 130
        assert f"tune --resume {run}" in err
    else:
        assert code == faults.EXIT_CODE
    assert not (run / "pareto.parquet").exists()
    out = tune("--resume", run, "--quiet")
    assert out.returncode == 0
    assert archive_bytes(run) == archive_bytes(tmp_path / "runs" / "whole")


ROBUST = [  # three scenarios with their own true plants, x0 and sensor noise, combined by
    # CVaR, for a sampled-data law on a saturating actuator
    "scenario.count=3",
    "scenario.perturbation.m1=0.2",
    "scenario.perturbation.l2=0.2",
    "scenario.initial.half_widths=[0.05,0,0.05,0,0,0]",
    "objectives.aggregate=cvar",
    "objectives.cvar_level=0.5",
    "constraints.aggregate=cvar",
    "constraints.cvar_level=0.5",
    "scenario.noise.state_std=[0.001,0.01,0.001,0.01,0.001,0.01]",
    "controller.saturation=150",
    "controller.period=0.004",
]


@pytest.mark.subprocess
def test_a_killed_robust_run_resumes_bit_identical(tmp_path):
    cfg = write_tiny(tmp_path, generations=6)
    sets = [a for s in ROBUST for a in ("--set", s)]
    tune("--config", cfg, "--run-id", "whole", "--quiet", *sets)
    run = tmp_path / "runs" / "cut"
    interrupt_run(cfg, run, 2, *sets)
    assert not (run / "pareto.parquet").exists()
    tune("--resume", run, "--quiet")
    whole = archive_bytes(tmp_path / "runs" / "whole")
    assert archive_bytes(run) == whole
    # The archive's zero dynamics are the worst over the three true plants, not the nominal's.
    from smctune.analysis import load_run
    from smctune.evaluation import make_setup

    done = load_run(run)
    setup = make_setup(done.config)
    assert len(setup.true_plants) == 3
    frame = done.generation(6)
    gains = frame[setup.gain_names].to_numpy(float)
    archived = frame["zero_dyn_max_re"].to_numpy()
    np.testing.assert_allclose(archived, setup.zero_dynamics(gains), rtol=1e-12)  # LAPACK's ulp
    nominal = setup.controller.zero_dynamics(*setup.linearisation, gains)
    assert not np.array_equal(nominal, setup.zero_dynamics(gains), equal_nan=True)


@pytest.mark.subprocess
@pytest.mark.parametrize("variant", ["gamultiobj", "nsga2"])
def test_resume_of_finished_run_and_extension(tmp_path, variant):
    cfg = write_tiny(tmp_path, generations=3, variant=variant)
    tune("--config", cfg, "--run-id", "r", "--quiet")
    run = tmp_path / "runs" / "r"
    out = tune("--resume", run)
    assert "already complete" in out.stdout
    tune("--resume", run, "--generations", 6, "--quiet")
    tune("--config", cfg, "--run-id", "direct", "--generations", 6, "--quiet")
    assert archive_bytes(run) == archive_bytes(tmp_path / "runs" / "direct")


@pytest.mark.subprocess
def test_resume_refuses_a_changed_config(tmp_path):
    cfg = write_tiny(tmp_path, generations=2)
    tune("--config", cfg, "--run-id", "r", "--quiet")
    run = tmp_path / "runs" / "r"
    text = (run / "config.json").read_text().replace('"population": 16', '"population": 18')
    (run / "config.json").write_text(text)
    out = tune("--resume", run, "--generations", 4, check=False)
    assert out.returncode == 3
    assert "no longer matches" in out.stderr and "Traceback" not in out.stderr


def test_resume_refuses_a_run_of_another_search_version_in_one_line(tmp_path, capsys):
    import json

    from smctune.cli import main
    from smctune.config import SEARCH_VERSION
    from smctune.tuning.progress import Progress
    from smctune.tuning.run import tune as tune_run

    run = tune_run(write_tiny(tmp_path, generations=1), run_id="r", progress=Progress(True)).path
    manifest = json.loads((run / "manifest.json").read_text())
    assert manifest["search_version"] == SEARCH_VERSION == 2
    del manifest["search_version"]  # as a run made before the version was recorded
    (run / "manifest.json").write_text(json.dumps(manifest))
    assert main(["--resume", str(run), "--generations", "2", "--quiet"]) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "search version 1" in err[0] and "search version 2" in err[0]
    assert not (run / "generations" / "gen_000002.parquet").exists()


def test_resume_on_other_versions_warns_in_one_line_and_goes_on(tmp_path, capsys):
    import json

    from smctune.cli import main
    from smctune.tuning.progress import Progress
    from smctune.tuning.run import tune as tune_run

    run = tune_run(write_tiny(tmp_path, generations=1), run_id="r", progress=Progress(True)).path
    assert main(["--resume", str(run), "--generations", "2", "--quiet"]) == 0
    assert "warning" not in capsys.readouterr().err  # the versions it was made with
    manifest = json.loads((run / "manifest.json").read_text())
    installed = dict(manifest["versions"])
    assert {"numpy", "numba", "llvmlite", "scipy", "pymoo", "sympy"} <= set(installed)
    manifest["versions"] |= {"numpy": "1.0.0", "llvmlite": "0.1.0"}
    (run / "manifest.json").write_text(json.dumps(manifest))
    assert main(["--resume", str(run), "--generations", "3", "--quiet"]) == 0
    lines = capsys.readouterr().err.splitlines()
    assert lines == [
        f"tune: warning: {run} ran with other versions (llvmlite 0.1.0 recorded, "
        f"{installed['llvmlite']} installed; numpy 1.0.0 recorded, {installed['numpy']} "
        "installed): the resumed generations are bit-identical to an uninterrupted run only "
        "on the recorded ones"
    ]
    after = json.loads((run / "manifest.json").read_text())
    assert (after["status"], after["generations_done"]) == ("complete", 3)
    assert (run / "generations" / "gen_000003.parquet").exists()
    assert "warning: " in (run / "log.txt").read_text()


@pytest.mark.subprocess
@pytest.mark.parametrize("variant", ["gamultiobj", "nsga2"])
def test_pareto_set_is_feasible_and_non_dominated(tmp_path, variant):
    cfg = write_tiny(tmp_path, generations=6, variant=variant)
    tune("--config", cfg, "--run-id", "p", "--quiet")
    run = tmp_path / "runs" / "p"
    front = pd.read_parquet(run / "pareto.parquet")
    last = pd.read_parquet(run / "generations" / "gen_000006.parquet")
    objectives = ["itae_theta1", "itae_theta2", "itae_z"]
    assert len(front) > 0
    assert front["feasible"].all() and (front["status"] == "ok").all()
    assert (front[["g_itau", "g_umax", "g_final", "g_settle", "g_stability"]] <= 0).all().all()
    F = front[objectives].to_numpy()
    assert len(non_dominated(F)) == len(F)
    # nothing feasible in the final population dominates a member of the front
    feas = last[last["feasible"]][objectives].to_numpy()
    for f in F:
        assert not np.any(np.all(feas <= f, axis=1) & np.any(feas < f, axis=1))
    assert front["knee"].sum() == 1 and front["compromise"].sum() == 1
    assert len(last) == 16 and set(last["rank"][last["feasible"]]) >= {0}


class _Toy(Problem):
    def __init__(self):
        super().__init__(n_var=2, n_obj=2, xl=0.0, xu=1.0)


def _population(F):
    pop = Population.new("X", np.zeros((len(F), 2)), "F", np.asarray(F, float))
    pop.set("CV", np.zeros((len(F), 1)))
    return pop


@pytest.mark.parametrize("fraction", [0.0, 0.3, 0.7, 1.0])
def test_crossover_fraction_is_honoured(fraction):
    from pymoo.algorithms.moo.nsga2 import binary_tournament
    from pymoo.operators.crossover.sbx import SBX
    from pymoo.operators.mutation.pm import PM
    from pymoo.operators.selection.tournament import TournamentSelection

    class Algo:  # what binary_tournament reads
        tournament_type = "comp_by_dom_and_crowding"
        random_state = np.random.default_rng(3)

    rng = np.random.default_rng(2)
    pop = _population(rng.uniform(0, 1, (40, 2)))
    pop.set("X", rng.uniform(0, 1, (40, 2)))
    pop.set("rank", np.zeros(40, int))
    pop.set("crowding", rng.uniform(0, 1, 40))
    mating = FractionMating(
        TournamentSelection(func_comp=binary_tournament),
        SBX(prob=1.0),
        PM(prob=1.0, prob_var=1.0),
        crossover_fraction=fraction,
    )
    off = mating.do(_Toy(), pop, 41, algorithm=Algo(), random_state=Algo.random_state)
    origins = list(off.get("origin"))
    assert len(off) == 41
    assert origins.count("crossover") == crossover_count(41, fraction) == round(fraction * 41)
    assert origins.count("mutation") == 41 - round(fraction * 41)
    # mutation children differ from every parent, as mutation alone made them
    X = pop.get("X")
    for x in off.get("X")[np.array(origins) == "mutation"]:
        assert np.min(np.abs(X - x).sum(axis=1)) > 0


@pytest.mark.subprocess
def test_archive_records_origin_and_birth(tmp_path):
    """Each survivor's operator and generation of birth; the share of crossover children among
    all offspring (not archived, only survivors are) is test_crossover_fraction_is_honoured's."""
    cfg = write_tiny(tmp_path, generations=3)
    tune("--config", cfg, "--run-id", "o", "--quiet")
    gens = tmp_path / "runs" / "o" / "generations"
    frames = [pd.read_parquet(gens / f"gen_{g:06d}.parquet") for g in range(4)]
    assert set(frames[0]["origin"]) == {"sampling"} and (frames[0]["born"] == 0).all()
    later = pd.concat(frames[1:])
    assert (
        {"crossover", "mutation"} <= set(later["origin"]) <= {"sampling", "crossover", "mutation"}
    )
    assert ((later["origin"] == "sampling") == (later["born"] == 0)).all()
    assert (later["born"] <= later["generation"]).all()
    for g in range(1, 4):  # a survivor born before g was in generation g - 1 already
        older = frames[g][frames[g]["born"] < g]
        assert set(older["born"]) <= set(frames[g - 1]["born"])


@pytest.mark.subprocess
def test_simulate_pick_reproduces_archived_metrics(tmp_path):
    cfg = write_tiny(tmp_path, generations=4)
    tune("--config", cfg, "--run-id", "s", "--quiet")
    run = tmp_path / "runs" / "s"
    front = pd.read_parquet(run / "pareto.parquet")
    for pick, row in (("knee", int(np.flatnonzero(front["knee"])[0])), ("0", 0)):
        out_file = tmp_path / f"{pick}.parquet"
        tune("simulate", "--run", run, "--pick", pick, "--out", out_file)
        got = pd.read_parquet(out_file).iloc[0]
        for name in [
            "itae_theta1",
            "itae_theta2",
            "itae_z",
            "itau",
            "umax",
            "tv_u",
            "final_error",
            "settling_time",
            "status",
        ]:
            assert got[name] == front.loc[row, name], name
    bad = tune("simulate", "--run", run, "--pick", "99", check=False)
    assert bad.returncode == 2 and "rows 0.." in bad.stderr


@pytest.mark.subprocess
def test_local_process_pool_gives_the_same_archive(tmp_path):
    """The reference engine's pool of worker processes (the compiled engine's threads:
    test_compiled)."""
    one = write_tiny(tmp_path / "one" if (tmp_path / "one").mkdir() is None else None,
                     engine="reference", t_final=0.5)  # fmt: skip
    two = write_tiny(tmp_path / "two" if (tmp_path / "two").mkdir() is None else None,
                     engine="reference", t_final=0.5, threads=2)  # fmt: skip
    tune("--config", one, "--run-id", "r", "--quiet", "--generations", 2)
    tune("--config", two, "--run-id", "r", "--quiet", "--generations", 2)
    a = archive_bytes(tmp_path / "one" / "runs" / "r")
    b = archive_bytes(tmp_path / "two" / "runs" / "r")
    assert a == b


@pytest.mark.subprocess
def test_resume_may_change_only_execution(tmp_path):
    cfg = write_tiny(tmp_path, generations=2)
    tune("--config", cfg, "--run-id", "e", "--quiet")
    run = tmp_path / "runs" / "e"
    out = tune("--resume", run, "--set", "algorithm.seed=3", check=False)
    assert out.returncode == 2 and "only execution" in out.stderr
    tune("--resume", run, "--generations", 3, "--set", "execution.threads=2", "--quiet")
    tune("--config", cfg, "--run-id", "d", "--generations", 3, "--quiet")
    assert archive_bytes(run) == archive_bytes(tmp_path / "runs" / "d")


@pytest.mark.subprocess
def test_compiled_engine_archives_are_bit_identical_and_match_reference_statuses(tmp_path):
    cfg = write_tiny(tmp_path, generations=3, engine="compiled", threads=2)
    tune("--config", cfg, "--run-id", "a", "--quiet")
    tune("--config", cfg, "--run-id", "b", "--quiet")
    a, b = archive_bytes(tmp_path / "runs" / "a"), archive_bytes(tmp_path / "runs" / "b")
    assert a == b
    gen0 = pd.read_parquet(tmp_path / "runs" / "a" / "generations" / "gen_000000.parquet")
    ref = write_tiny(tmp_path / "r" if (tmp_path / "r").mkdir() is None else None, generations=1,
                     engine="reference")  # fmt: skip
    tune("--config", ref, "--run-id", "r", "--quiet")
    gen0_ref = pd.read_parquet(tmp_path / "r" / "runs" / "r" / "generations" / "gen_000000.parquet")
    assert list(gen0["status"]) == list(gen0_ref["status"])
    ok = gen0["status"] == "ok"
    np.testing.assert_allclose(
        gen0.loc[ok, "itae_theta1"], gen0_ref.loc[ok, "itae_theta1"], rtol=1e-9
    )


def test_constraint_tolerance_decides_feasibility_in_the_archive_and_the_pareto_set(tmp_path):
    from smctune.analysis.runs import load_run
    from smctune.tuning.progress import Progress
    from smctune.tuning.run import tune as tune_run

    runs = {}
    for tolerance in (0.0, 0.5):
        (tmp_path / str(tolerance)).mkdir()
        cfg = write_tiny(tmp_path / str(tolerance), generations=1)
        # an effort bound no design meets: every survivor of the horizon violates g_itau,
        # by less than 1/5 (the squashed excess), so within 0.5 and never within 0
        text = cfg.read_text().replace("itau_max = 20.0", "itau_max = 1e-6")
        line = f"[algorithm]\nconstraint_tolerance = {tolerance}\n"
        cfg.write_text(text.replace("[algorithm]\n", line))
        run = tune_run(cfg, run_id="t", progress=Progress(True)).path
        gens = [pd.read_parquet(run / "generations" / f"gen_{g:06d}.parquet") for g in (0, 1)]
        for gen in gens:
            g = gen[[c for c in gen.columns if c.startswith("g_")]].to_numpy()
            np.testing.assert_array_equal(gen["feasible"], (g <= tolerance).all(axis=1))
        runs[tolerance] = gens, pd.read_parquet(run / "pareto.parquet"), load_run(run)
    (strict, _), _, strict_run = runs[0.0]
    (loose, _), front, loose_run = runs[0.5]
    np.testing.assert_array_equal(strict["cv"], loose["cv"])  # one initial population
    survived = loose["g_stability"] == 0
    assert survived.any() and (loose["cv"][survived] > 0).all()
    np.testing.assert_array_equal(loose["feasible"], survived)
    assert not strict["feasible"].any() and not strict_run.has_front
    assert loose_run.has_front and len(front) and (front["cv"] > 0).all()

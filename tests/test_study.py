"""``tune study``: seeds x settings of tiny searches, their report, resume and refusals."""

import json
import shutil

import numpy as np
import pandas as pd
import pytest
from scipy.stats import mannwhitneyu

from search_helpers import archive_bytes, write_tiny
from smctune.cli import main as cli_main
from smctune.tuning import progress as progress_mod
from smctune.tuning.front import hypervolume, non_dominated
from smctune.workflows.study import parse_vary, settings_of, split_values
from smctune.workflows.study_stats import holm, pairwise_tests, vargha_delaney_a12

VARY = "algorithm.sampling=uniform,linearised"
FOLDERS = [f"sampling={s},seed={seed}" for s in ("uniform", "linearised") for seed in (7, 8)]


def study_args(config, run_id, *extra):
    return [
        "study",
        str(config),
        "--seeds",
        "2",
        "--vary",
        VARY,
        "--run-id",
        run_id,
        "--quiet",
        *map(str, extra),
    ]


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """A tiny config (2 generations of 16, 1 s) and the folder it keeps its runs in."""
    folder = tmp_path_factory.mktemp("study")
    return write_tiny(folder, generations=2, engine="compiled"), folder / "runs"


@pytest.fixture(scope="module")
def study(tiny):
    """A whole 2 settings x 2 seeds study, run without interruption."""
    config, runs = tiny
    assert cli_main(study_args(config, "whole")) == 0
    return runs / "whole"


def test_a_study_holds_its_spec_and_one_ordinary_run_per_setting_and_seed(study):
    names = sorted(p.name for p in study.iterdir() if not p.name.startswith("."))
    assert names == sorted([*FOLDERS, "report", "study.json"])
    spec = json.loads((study / "study.json").read_text())
    assert spec["seeds"] == [7, 8] and spec["vary"] == [VARY] and spec["generations"] == 2
    assert spec["sets"] == [] and spec["objectives"] == ["itae_theta1", "itae_theta2", "itae_z"]
    for folder in FOLDERS:
        manifest = json.loads((study / folder / "manifest.json").read_text())
        assert manifest["status"] == "complete" and manifest["generations_done"] == 2
        assert cli_main(["--resume", str(study / folder), "--quiet"]) == 0  # already complete
    assert sorted(p.name for p in (study / "report").iterdir()) == [
        "study.csv",
        "study.md",
        "study.png",
    ]


def test_a_run_of_the_study_is_the_standalone_run_of_its_config_and_seed(study, tiny):
    config, runs = tiny
    sets = ["--set", "algorithm.sampling=linearised", "--set", "algorithm.seed=8"]
    assert cli_main(["--config", str(config), "--run-id", "alone", "--quiet", *sets]) == 0
    alone = archive_bytes(runs / "alone")
    assert sum("gen_000002" in name for name in alone) >= 1  # every generation, 0..2
    assert archive_bytes(study / "sampling=linearised,seed=8") == alone


def _final_hypervolumes(study) -> dict[str, float]:
    """Each run's last-generation hypervolume, computed here from the run's files.

    The reference is one decade beyond the worst feasible value of every generation file and
    entrants file of every run.
    """
    objectives = ["itae_theta1", "itae_theta2", "itae_z"]
    frames = {
        f: [pd.read_parquet(p) for p in sorted((study / f / "generations").glob("gen_*.parquet"))]
        for f in FOLDERS
    }
    entrants = [
        pd.read_parquet(p)
        for f in FOLDERS  # the best front's, where runs keep them
        for p in sorted((study / f / "entrants").glob("gen_*.parquet"))
    ]
    feasible = [
        g.loc[g["feasible"], objectives].to_numpy(float)
        for g in [*(g for gens in frames.values() for g in gens), *entrants]
    ]
    ref = np.log10(np.vstack(feasible).max(axis=0)) + 1.0
    out = {}
    for folder, gens in frames.items():
        F = gens[-1].loc[gens[-1]["feasible"], objectives].to_numpy(float)
        out[folder] = hypervolume(F[non_dominated(F)], ref) if len(F) else 0.0
    return out


def test_the_report_gives_each_run_its_hypervolume_and_tests_the_settings(study):
    table = pd.read_csv(study / "report" / "study.csv")
    assert list(table["run"]) == FOLDERS and list(table["seed"]) == [7, 8, 7, 8]
    expected = _final_hypervolumes(study)
    np.testing.assert_allclose(table["hypervolume"], [expected[f] for f in FOLDERS], rtol=1e-12)
    uniform, linearised = (
        table.loc[table["setting"] == s, "hypervolume"].to_numpy()
        for s in ("sampling=uniform", "sampling=linearised")
    )
    p = mannwhitneyu(uniform, linearised, alternative="two-sided").pvalue
    wins = sum((u > v) + 0.5 * (u == v) for u in uniform for v in linearised)
    a12 = wins / 4
    md = (study / "report" / "study.md").read_text()
    row = next(
        line
        for line in md.splitlines()
        if line.startswith("| sampling=uniform vs sampling=linearised |")
    )
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[6] == f"{p:.4g}" and cells[7] == f"{a12:.4g}" and cells[8] == f"{2 * a12 - 1:.4g}"
    assert "p Holm" not in md  # one pair: nothing to correct
    assert md.count("```\ntune study ") == 1 and f"--vary {VARY} --run-id whole" in md
    assert "## Hypervolume reference" in md and "`itae_theta1` " in md
    for setting in ("sampling=uniform", "sampling=linearised"):
        assert f"| {setting} | 7, 8 |" in md


def test_study_data_holds_the_reports_rows_and_each_runs_first_feasible_generation(study, tmp_path):
    from smctune.reports import doc_tables

    argv = ["study", "--report", str(study), "--quiet", "--data", str(tmp_path / "study_x")]
    assert cli_main(argv) == 0
    group = doc_tables.read_group(tmp_path, "study_x")
    rows = group.frames["runs"].set_index("run")
    report = pd.read_csv(study / "report" / "study.csv").set_index("run")
    assert list(rows.index) == FOLDERS
    for column in ("setting", "seed", "generations", "feasible", "front_size", "hypervolume"):
        assert list(rows[column]) == list(report[column]), column  # exactly, read back
    for folder in FOLDERS:
        gens = sorted((study / folder / "generations").glob("gen_*.parquet"))
        firsts = [int(p.stem.split("_")[1]) for p in gens if pd.read_parquet(p)["feasible"].any()]
        assert rows.loc[folder, "first_feasible"] == (firsts[0] if firsts else -1), folder
        assert json.loads(rows.loc[folder, "overrides"])[-1].startswith("algorithm.seed=")
    assert group.meta["results_digest"] == doc_tables.results_digest(group.runs)
    # the table's statistics are the rows', recomputed
    table = "\n".join(doc_tables.study_settings(group))
    hv = rows.loc[rows["setting"] == "sampling=uniform", "hypervolume"].to_numpy(float)
    q1, median, q3 = np.percentile(hv, [25, 50, 75])
    assert "| `sampling=uniform` | " in table and f"{median:.3g} [{q1:.3g}, {q3:.3g}]" in table
    p = mannwhitneyu(hv, rows.loc[rows["setting"] == "sampling=linearised", "hypervolume"]).pvalue
    assert f"| `sampling=uniform` vs `sampling=linearised` | {p:.2g} |" in table
    firsts = ", ".join("none" if g < 0 else str(g) for g in rows["first_feasible"][:2])
    assert f"| `sampling=uniform` | {firsts} |" in "\n".join(doc_tables.first_feasible(group))


def test_an_interrupted_study_resumes_to_the_uninterrupted_one(study, tiny, monkeypatch):
    config, runs = tiny
    calls = []

    def stop_in_the_second_run(self, gen, stats):
        calls.append(gen)
        if len(calls) == 5:  # run 1 committed generations 0..2; run 2 has just committed 1
            raise KeyboardInterrupt

    with monkeypatch.context() as patch:
        patch.setattr(progress_mod.Progress, "update", stop_in_the_second_run)
        assert cli_main(study_args(config, "cut")) == 130
    cut = runs / "cut"
    status = [json.loads((cut / f / "manifest.json").read_text()) for f in FOLDERS[:2]]
    assert [m["status"] for m in status] == ["complete", "interrupted"]
    assert status[1]["generations_done"] == 1
    assert not any((cut / f).exists() for f in FOLDERS[2:]) and not (cut / "report").exists()
    first = (cut / FOLDERS[0] / "generations" / "gen_000002.parquet").stat().st_mtime_ns
    assert cli_main(study_args(config, "cut")) == 0
    assert (cut / FOLDERS[0] / "generations" / "gen_000002.parquet").stat().st_mtime_ns == first
    for folder in FOLDERS:
        assert archive_bytes(cut / folder) == archive_bytes(study / folder), folder
    whole, again = (pd.read_csv(s / "report" / "study.csv") for s in (study, cut))
    pd.testing.assert_frame_equal(whole, again)


def test_another_spec_under_an_existing_id_is_refused_naming_the_difference(study, tiny, capsys):
    config, _ = tiny
    cases = [
        (["--seeds", "3"], "the seeds differ ([7, 8] there, [7, 8, 9] now)"),
        (["--generations", "3"], "the generations differ (2 there, 3 now)"),
        (["--set", "scenario.t_final=0.5"], "the resolved config (the file or a --set changed)"),
    ]
    for extra, expected in cases:
        args = study_args(config, "whole", *extra)
        if extra[0] == "--seeds":
            args[3] = extra[1]
            args = args[: len(args) - len(extra)]
        assert cli_main(args) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "a study with another spec" in err, err
        assert expected in err, err
    vary = [
        "study",
        str(config),
        "--seeds",
        "2",
        "--vary",
        "algorithm.variant=gamultiobj,nsga2",
        "--run-id",
        "whole",
    ]
    assert cli_main(vary) == 2
    assert "--vary differ" in capsys.readouterr().err


@pytest.mark.parametrize(
    "extra, expected",
    [
        (["--seeds", "0"], "--seeds must be >= 1 (got 0)"),
        (["--seeds", "2", "--vary", "algorithm.nope=1,2"], "algorithm.nope: unknown key"),
        (["--seeds", "2", "--vary", "algorithm.variant="], "no values"),
        (["--seeds", "2", "--vary", "algorithm.variant=nsga2,,gamultiobj"], "an empty value"),
        (["--seeds", "2", "--vary", "algorithm.variant=nsga2,'nsga2'"], "is given twice"),
        (["--seeds", "2", "--vary", "algorithm.seed=1,2"], "the seeds are the study's own axis"),
        (
            [
                "--seeds",
                "2",
                "--vary",
                "algorithm.variant=nsga2,gamultiobj",
                "--vary",
                "algorithm.variant=nsga2",
            ],
            "varied twice",
        ),
        (
            [
                "--seeds",
                "2",
                "--set",
                "algorithm.variant=nsga2",
                "--vary",
                "algorithm.variant=nsga2,gamultiobj",
            ],
            "also given as --set algorithm.variant",
        ),
        (["--seeds", "2", "--vary", "algorithm.variant=nsga2,simplex"], "algorithm.variant: "),
        (
            ["--seeds", "2", "--vary", "objectives.names=['itae_z'],['itae_z','itae_theta1']"],
            "different objectives",
        ),
        (["--vary", "algorithm.variant=nsga2,gamultiobj"], "--seeds N is required"),
    ],
)
def test_bad_inputs_are_refused_in_one_line_before_anything_is_made(
    tmp_path, capsys, extra, expected
):
    config = write_tiny(tmp_path, generations=1, engine="compiled")
    assert cli_main(["study", str(config), "--run-id", "bad", *extra]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and expected in err, err
    assert not (tmp_path / "runs").exists()


def test_report_alone_rewrites_the_report_and_takes_nothing_else(study, capsys):
    before = (study / "report" / "study.csv").read_bytes()
    (study / "report" / "study.md").unlink()
    assert cli_main(["study", "--report", str(study), "--quiet"]) == 0
    assert (study / "report" / "study.md").exists()
    assert (study / "report" / "study.csv").read_bytes() == before
    assert cli_main(["study", "--report", str(study), "--seeds", "2"]) == 2
    assert "--report takes only STUDY_DIR (got --seeds too)" in capsys.readouterr().err
    assert cli_main(["study", "--report", str(study / FOLDERS[0])]) == 2
    assert "not a study directory (no study.json)" in capsys.readouterr().err
    assert cli_main(["report", str(study)]) == 2  # a study given to tune report: say what to run
    assert f"a study, not a run: tune study --report {study}" in capsys.readouterr().err


def test_an_unfinished_study_is_not_reported(study, tmp_path, capsys):
    copy = tmp_path / "runs" / "part"
    shutil.copytree(study, copy)
    shutil.rmtree(copy / FOLDERS[-1])
    assert cli_main(["study", "--report", str(copy)]) == 2
    err = capsys.readouterr().err
    assert f"{FOLDERS[-1]}: missing run of study part; finish the study first" in err


def test_the_best_front_over_the_run_is_reported_where_the_histories_give_it(
    study, tmp_path, monkeypatch
):
    from smctune.reports import study_measures, study_report
    from smctune.workflows.study import open_study

    plain = study_measures.hypervolume_history

    def with_best(run, reference=None):
        h = plain(run, reference=reference)
        return h.assign(**{study_measures.BEST: h["hypervolume"].cummax() + 0.5})

    monkeypatch.setattr(study_measures, "hypervolume_history", with_best)
    out = tmp_path / "report"
    study_report.write_study_report(open_study(study), out)
    table = pd.read_csv(out / "study.csv")
    np.testing.assert_allclose(table[study_measures.BEST], table["hypervolume"] + 0.5, rtol=1e-12)
    md = (out / "study.md").read_text()
    assert "### Final hypervolume of the best front over the run" in md
    assert "| setting | seeds | feasible runs | generations | HV median |" in md
    assert "| best HV median | best HV Q1 | best HV Q3 |" in md


def test_a_study_without_any_feasible_design_reports_zero(tiny):
    config, runs = tiny
    args = [
        "study",
        str(config),
        "--seeds",
        "1",
        "--generations",
        "1",
        "--run-id",
        "none",
        "--set",
        "constraints.umax_max=1.0",
        "--quiet",
    ]
    assert cli_main(args) == 0
    report = runs / "none" / "report"
    table = pd.read_csv(report / "study.csv")
    assert list(table["run"]) == ["seed=7"] and list(table["hypervolume"]) == [0.0]
    assert not table["feasible"].any()
    md = (report / "study.md").read_text()
    assert "none: no run of the study ever had a feasible design" in md
    assert "**base: no run found a feasible design**" in md and "One setting: nothing to test" in md
    assert (report / "study.png").stat().st_size > 0


# -- the pieces -----------------------------------------------------------------------


def test_vary_values_are_read_like_set_values():
    assert split_values(" [0.1,0], [0.2,0] ,'a,b', {x=1,y=2}") == [
        "[0.1,0]",
        "[0.2,0]",
        "'a,b'",
        "{x=1,y=2}",
    ]
    axis = parse_vary("scenario.x0=[0.1,0,0,0,0,0],[0.2,0,0,0,0,0]")
    assert axis.values == ([0.1, 0, 0, 0, 0, 0], [0.2, 0, 0, 0, 0, 0])
    assert parse_vary("algorithm.population=20,40").values == (20, 40)
    assert parse_vary("controller.name=asmc,'lqr'").values == ("asmc", "lqr")


def test_settings_are_the_cartesian_product_named_by_their_values():
    axes = [
        parse_vary("algorithm.variant=gamultiobj,nsga2"),
        parse_vary("controller.name=asmc,lqr"),
    ]
    settings = settings_of(axes)
    assert [s.name for s in settings] == [
        "variant=gamultiobj,name=asmc",
        "variant=gamultiobj,name=lqr",
        "variant=nsga2,name=asmc",
        "variant=nsga2,name=lqr",
    ]
    assert settings[1].overrides == ("algorithm.variant=gamultiobj", "controller.name=lqr")
    same_last = [
        parse_vary("objectives.aggregate=mean,max"),
        parse_vary("constraints.aggregate=max"),
    ]
    assert settings_of(same_last)[0].name == "objectives.aggregate=mean,constraints.aggregate=max"
    assert [s.name for s in settings_of([])] == ["base"]


def test_effect_sizes_and_holm_correction():
    rng = np.random.default_rng(4)
    a, b, c = rng.normal(0, 1, 6), rng.normal(1, 1, 7), rng.normal(0.2, 1, 5)
    u = mannwhitneyu(a, b, alternative="two-sided").statistic
    assert vargha_delaney_a12(a, b) == pytest.approx(u / (6 * 7))
    assert vargha_delaney_a12([1, 1], [1, 1]) == 0.5 and vargha_delaney_a12([2], [1]) == 1.0
    np.testing.assert_allclose(holm([0.01, 0.04, 0.03]), [0.03, 0.06, 0.06])
    np.testing.assert_allclose(holm([0.5, 0.2]), [0.5, 0.4])
    table = pairwise_tests({"a": a, "b": b, "c": c})
    assert list(table.index) == ["a vs b", "a vs c", "b vs c"]
    np.testing.assert_allclose(table["p Holm"].astype(float), holm(table["p"].astype(float)))
    np.testing.assert_allclose(
        table["rank-biserial"].astype(float), 2 * table["A12"].astype(float) - 1
    )

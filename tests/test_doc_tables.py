"""Docs tables written by commands (reports/doc_tables.py): raw rows in, fragments out.

The docs' own tables are checked against their rows under docs/data/ (no
study is rerun); the tiny comparison below checks that ``tune compare
--data`` writes rows a table can be made from, that every statistic is
recomputed from them, and that a table whose results digest is no longer
today's says it is stale.
"""

import json
import subprocess

import numpy as np
import pandas as pd
import pytest

from conftest import ROOT
from search_helpers import tune, write_tiny
from smctune.cli import main as cli_main
from smctune.errors import UserError
from smctune.reports import doc_tables


def test_every_docs_table_is_what_its_rows_give():
    changed = doc_tables.update_docs(ROOT, check=True)
    assert not changed, f"run `tune tables` (or the make target that makes them): {changed}"
    assert not doc_tables.unused(ROOT), "a docs table no doc holds"


def test_an_unknown_table_is_a_one_line_error(tmp_path):
    text = "<!-- table claims_nowhere -->\nold\n<!-- /table claims_nowhere -->\n"
    with pytest.raises(UserError, match="no such docs table") as err:
        doc_tables.update_text(text, tmp_path)
    assert "\n" not in str(err.value)


@pytest.fixture(scope="module")
def group(tmp_path_factory):
    folder = tmp_path_factory.mktemp("tables")
    config = write_tiny(folder, generations=2)
    runs = []
    for run_id, sets in {
        "a7": [],
        "a8": ["algorithm.seed=8"],
        "s7": ["controller.name=smc"],
    }.items():
        args = [a for s in sets for a in ("--set", s)]
        tune("--config", config, "--run-id", run_id, "--quiet", *args)
        runs.append(str(folder / "runs" / run_id))
    data = folder / "data" / "claims_dipc"
    argv = ["compare", *runs, "--out", str(folder / "cmp"), "--holdout", "2", "--data", str(data)]
    assert cli_main(argv) == 0
    return folder, config, data


@pytest.mark.subprocess
def test_compare_writes_rows_that_read_back_exactly(group):
    folder, config, data = group
    names = sorted(p.name for p in data.iterdir())
    assert names == ["holdout.csv", "members.csv", "meta.json", "runs.csv"]
    meta = json.loads((data / "meta.json").read_text())
    assert set(meta) == {"commit", "date", "results_digest"}
    g = doc_tables.read_group(data.parent, "claims_dipc")
    assert [f for f, _ in g.runs] == [str(config)] * 3
    assert g.runs[1][1] == ["algorithm.seed=8"] and g.runs[2][1] == ["controller.name=smc"]
    # the rows are the re-simulations' numbers to the bit
    from smctune.analysis import load_run
    from smctune.analysis.compare import resimulate

    run = load_run(folder / "runs" / "a7")
    if run.has_front:
        knee = resimulate([run])[0].disturbed[0]
        row = g.frames["members"].query("run == 'a7' and condition == 'disturbed'").iloc[0]
        assert row["itau"] == knee.metrics["itau"] and row["umax"] == knee.metrics["umax"]


@pytest.mark.subprocess
def test_tables_recompute_their_statistics_from_the_rows(group, monkeypatch):
    folder, _, data = group
    text = doc_tables.render("claims_dipc_effort", data.parent)
    g = doc_tables.read_group(data.parent, "claims_dipc")
    runs = g.frames["runs"]
    knees = g.frames["members"].query("condition == 'disturbed'")
    knees = knees[knees["pick"].str.contains("knee")].merge(runs, on="run")
    asmc = knees.loc[knees["controller"] == "asmc", "itau"].to_numpy(float)
    feasible = int(runs.loc[runs["controller"] == "asmc", "feasible"].sum())
    line = next(x for x in text.splitlines() if x.startswith("| `asmc` |"))
    assert f"| {feasible} of 2 |" in line
    if len(asmc) == 2:
        assert f"{np.median(asmc):.4g} [{asmc.min():.4g}, {asmc.max():.4g}]" in line
    assert f"results digest {g.meta['results_digest']}" in text and "Stale" not in text
    # rows changed by hand change the table: it is made from them, not from a record
    members = g.frames["members"].copy()
    members["itau"] = 1234.5
    members.to_csv(data / "members.csv", index=False, float_format="%.17g")
    try:
        assert "| 1234 |" in doc_tables.render("claims_dipc_effort", data.parent) or (
            "1234 [1234, 1234]" in doc_tables.render("claims_dipc_effort", data.parent)
        )
    finally:
        g.frames["members"].to_csv(data / "members.csv", index=False, float_format="%.17g")


@pytest.mark.subprocess
def test_a_table_of_other_results_says_it_is_stale(group):
    folder, config, data = group
    original = config.read_text()
    config.write_text(original.replace("itau_max = 20.0", "itau_max = 21.0"))
    doc_tables._today.cache_clear()
    try:
        text = doc_tables.render("claims_dipc_robustness", data.parent)
        assert "**Stale:**" in text
    finally:
        config.write_text(original)
        doc_tables._today.cache_clear()
    assert "**Stale:**" not in doc_tables.render("claims_dipc_robustness", data.parent)


def test_update_text_replaces_only_between_markers(tmp_path, monkeypatch):
    monkeypatch.setitem(doc_tables.TABLES, "t1", ("g1", lambda g: ["| a |", "|---|"]))
    monkeypatch.setitem(doc_tables.GROUPS, "g1", "make g1")
    (tmp_path / "g1").mkdir()
    pd.DataFrame({"run": [], "config_file": [], "overrides": []}).to_csv(
        tmp_path / "g1" / "runs.csv", index=False
    )
    digest = doc_tables.results_digest([])
    meta = {"commit": "abc", "date": "2026-12-24", "results_digest": digest}
    (tmp_path / "g1" / "meta.json").write_text(json.dumps(meta))
    text = "before\n<!-- table t1 -->\nold\n<!-- /table t1 -->\nafter\n"
    new = doc_tables.update_text(text, tmp_path)
    assert new.startswith("before\n<!-- table t1 -->\n| a |\n|---|\n\n*Made by `make g1` at")
    assert new.endswith("<!-- /table t1 -->\nafter\n")
    assert doc_tables.update_text(new, tmp_path) == new


@pytest.mark.subprocess
def test_validate_writes_counts_and_joins_the_run_to_the_group(group, tmp_path):
    folder, _, _ = group
    data = tmp_path / "data" / "robust_dipc"
    run = folder / "runs" / "a7"
    from smctune.analysis import load_run

    if not load_run(run).has_front:
        pytest.skip("the tiny run found no feasible design")
    argv = ["validate", str(run), "--scenarios", "12", "--data", str(data), "--loop", "hw"]
    assert cli_main([*argv, "--set", "controller.saturation=50.0"]) == 0
    rows = pd.read_csv(data / "validate_a7_hw.csv")
    frame = pd.read_parquet(run / "validation" / "validation.parquet")
    for member, mine in frame.groupby("member"):
        row = rows.set_index("member").loc[member]
        assert row["scenarios"] == len(mine) == 12 and row["loop"] == "hw"
        assert row["success"] == mine["success"].sum()
        assert row["survived"] == (mine["status"] == "ok").sum()
    assert "controller.saturation=50.0" in json.loads(rows["overrides"].iloc[0])
    g = doc_tables.read_group(data.parent, "robust_dipc")
    assert list(g.frames["runs"]["run"]) == ["a7"] and len(g.frames["validation"]) == len(rows)
    assert g.meta["results_digest"] == doc_tables.results_digest(g.runs)


def test_the_benchmark_rows_are_each_runs_igd_and_its_settings_are_digested(tmp_path, monkeypatch):
    from smctune.analysis import benchmarks
    from smctune.reports import benchmark_rows

    monkeypatch.setattr(benchmarks, "GENERATIONS", 3)  # a short run: the rows, not the IGDs
    monkeypatch.setattr(benchmarks, "PROBLEMS", ("zdt1",))
    monkeypatch.setattr(benchmark_rows, "PROBLEMS", ("zdt1",))
    benchmark_rows.main(["--data", str(tmp_path / "benchmarks"), "--seeds", "2"])
    group = doc_tables.read_group(tmp_path, "benchmarks")
    rows = group.frames["igd"]
    assert list(dict.fromkeys(rows["setting"])) == [doc_tables.STOCK, *benchmarks.SETTINGS]
    matlab = rows.query("setting == '`gamultiobj`, `matlab`' and seed == 2")["igd"].iloc[0]
    assert matlab == benchmarks.igd("zdt1", {"operators": "matlab"}, 2)
    table = doc_tables.igd(group)
    assert table[0] == "| P = 100, 3 generations, seeds 1–2 | ZDT1 |"
    assert "| `nsga2` | identical to stock |" in table  # nsga2 is pymoo's NSGA-II to the bit
    stock = rows.query(f"setting == '{doc_tables.STOCK}'")["igd"]
    lo, hi = (float(f"{v:.2g}") for v in (stock.min(), stock.max()))
    assert f"| stock NSGA-II | {lo:g}–{hi:g} |" in table
    # a setting's resolved AlgorithmConfig is digested: another default, another digest
    assert group.meta["results_digest"] == group.digest()
    runs = group.frames["runs"].copy()
    runs.loc[1, "algorithm"] = runs.loc[1, "algorithm"].replace('"crossover_fraction":0.7', "")
    assert doc_tables.Group("b", {"runs": runs}, {}).digest() != group.digest()


@pytest.mark.subprocess
def test_record_writes_each_runs_row_from_its_archive(group, tmp_path, capsys):
    from smctune.analysis import load_run

    folder, config, _ = group
    runs = [folder / "runs" / name for name in ("a7", "s7")]
    data = tmp_path / "configs"
    assert cli_main(["tables", "--record", str(data), *map(str, runs)]) == 0
    rows = doc_tables.read_group(tmp_path, "configs").frames["runs"].set_index("run")
    for path in runs:
        run, row = load_run(path), rows.loc[path.name]
        gens = sorted((path / "generations").glob("gen_*.parquet"))
        feasible = [pd.read_parquet(p)["feasible"] for p in gens]
        firsts = [k for k, f in enumerate(feasible) if f.any()]
        every = [k for k, f in enumerate(feasible) if f.all()]
        assert row["feasible_last"] == feasible[-1].sum() and row["generations"] == 2
        assert row["first_feasible"] == (firsts[0] if firsts else -1)
        assert row["all_feasible_from"] == (every[0] if every else -1)
        front = run.pareto
        settles = np.isfinite(front["settling_time"])
        assert row["pareto_members"] == len(front) and row["unsettled"] == (~settles).sum()
        assert row["zero_dyn_unstable"] == (front["zero_dyn_max_re"] > 0).sum()
        assert row["config_file"] == str(config) and row["controller"] == run.config.controller.name
    # A group without the run a table needs says so, in the fragment, not in a traceback.
    assert doc_tables.render("readme_full_run", tmp_path) == (
        "*Not made yet: `make configs` makes this table "
        "(its rows hold no run of `configs/paper.toml`).*\n"
    )
    assert "its rows hold no run of `configs/dipc.toml`" in doc_tables.render("zoo", tmp_path)
    older = pd.read_csv(data / "runs.csv").drop(columns="pareto_members")  # older code's rows
    older.to_csv(data / "runs.csv", index=False)
    assert "rows lack the column `pareto_members`" in doc_tables.render("configs", tmp_path)
    assert cli_main(["tables", "--record", str(data)]) == 2  # a folder without runs: one line
    assert "give the group's folder, then its runs" in capsys.readouterr().err


def test_a_group_remade_over_its_tracked_rows_is_made_at_a_clean_commit(tmp_path, monkeypatch):
    def git(*args):
        subprocess.run(["git", "-C", str(tmp_path), *args], check=True, capture_output=True)

    (tmp_path / "docs").mkdir()
    (tmp_path / "src.py").write_text("x = 1\n")
    (tmp_path / "docs" / "runs.csv").write_text("run\n")
    git("init", "-q")
    git("add", ".")
    git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "rows")
    monkeypatch.setattr(doc_tables, "commit", lambda: "abc+dirty")
    (tmp_path / "docs" / "runs.csv").write_text("run\na\n")  # the target's own rows
    assert doc_tables._made_at(tmp_path) == "abc"
    (tmp_path / "src.py").write_text("x = 2\n")  # code that decides results
    assert doc_tables._made_at(tmp_path) == "abc+dirty"

"""``tune report``, the analysis library and the notebook, on a tiny run."""

import json
import shutil

import matplotlib.image as mpimg
import nbformat
import numpy as np
import pandas as pd
import pytest
from nbclient import NotebookClient

from conftest import ASMC_NAMES_N3, ROOT, TABLE2
from search_helpers import tune, write_tiny
from smctune.analysis import hypervolume_history, load_run, newest_run, replay, run_reference
from smctune.archive.lock import RunLock, is_held
from smctune.archive.rundir import RunDir
from smctune.cli import main as cli_main
from smctune.reports import figures as fg
from smctune.tuning.front import reference_point

NOTEBOOK = ROOT / "notebooks" / "pareto_front.ipynb"
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
GAIN_SET = "\n[gain_sets.paper_table2]\n" + "\n".join(
    f"{name} = {value}" for name, value in zip(ASMC_NAMES_N3, TABLE2, strict=True)
)
FIGURES = [
    "front_3d",
    "front_pairs",
    "convergence",
    "statuses",
    "gains_parallel",
    "sliding_surface",
    "adaptive_parameter",
    "state_theta1",
    "state_theta2",
    "state_z",
    "control",
    "nominal_vs_disturbed",
    "gain_set_paper_table2",
]


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """One generation of 16: a front of a few members, failed and infeasible individuals,
    and the paper's Table 2 as a gain set (T = 1 s, dt = 2 ms)."""
    folder = tmp_path_factory.mktemp("report")
    config = write_tiny(folder, generations=1)
    config.write_text(config.read_text() + GAIN_SET + "\n")
    tune("--config", config, "--run-id", "tiny", "--quiet")
    return folder / "runs" / "tiny"


@pytest.fixture(scope="module")
def reported(tiny_run):
    out = tune("report", tiny_run, "--members", "knee,compromise,0")
    return tiny_run / "report", out


@pytest.mark.subprocess
def test_report_writes_every_figure(reported):
    folder, out = reported
    assert out.returncode == 0, out.stderr
    for name in FIGURES:
        path = folder / f"{name}.png"
        assert path.exists(), f"{name}.png missing"
        data = path.read_bytes()
        assert data[:8] == PNG_SIGNATURE
        assert len(data) > 20_000, f"{name}.png is suspiciously small ({len(data)} bytes)"
        image = mpimg.imread(path)
        assert image.ndim == 3 and image.shape[0] > 300 and image.shape[1] > 500
        assert image[..., :3].std() > 0.02, f"{name}.png looks blank"
    assert sorted(p.stem for p in folder.glob("*.png")) == sorted(FIGURES)


@pytest.mark.subprocess
def test_report_markdown(reported, tiny_run):
    folder, _ = reported
    text = (folder / "report.md").read_text()
    front = pd.read_parquet(tiny_run / "pareto.parquet")
    knee = front[front["knee"]].iloc[0]
    for name in ASMC_NAMES_N3:
        assert f"{knee[name]:.4g}" in text, name
    assert "paper_table2" in text and "`angle`" in text and "does not survive" in text
    assert "zero dynamics are unstable" in text
    for name in FIGURES:
        assert f"({name}.png)" in text
    assert "Traceback" not in text


@pytest.mark.subprocess
def test_report_replaces_its_own_files(tiny_run, reported, tmp_path):
    run = tmp_path / "copy"
    shutil.copytree(tiny_run, run)
    folder = run / "report"
    stale = folder / "gain_set_old.png"
    stale.write_bytes(PNG_SIGNATURE)
    # a second report with the knee only: its own files again, stale ones gone
    assert cli_main(["report", str(run), "--members", "knee"]) == 0
    assert not stale.exists()
    assert (folder / "gain_set_paper_table2.png").exists()
    assert "pareto[0]" not in (folder / "report.md").read_text()


@pytest.mark.subprocess
def test_a_killed_runs_report_says_it_did_not_finish(tiny_run, tmp_path):
    """A run killed after its last commit, before it wrote `complete`, leaves a manifest that
    says `running`. With no process holding its lock, the report calls it interrupted and says
    how to go on; while a process holds the lock, the run is running."""
    run = tmp_path / "killed"
    shutil.copytree(tiny_run, run, ignore=shutil.ignore_patterns("report"))
    manifest = json.loads((run / "manifest.json").read_text()) | {"status": "running"}
    (run / "manifest.json").write_text(json.dumps(manifest))
    assert RunDir(run).status(manifest) == "interrupted"
    with RunLock(run):
        assert is_held(run) and RunDir(run).status(manifest) == "running"
    assert not is_held(run)
    assert RunDir(tiny_run).status(RunDir(tiny_run).read_manifest()) == "complete"
    assert cli_main(["report", str(run), "--members", "knee"]) == 0
    text = (run / "report" / "report.md").read_text()
    assert f"run status `interrupted` (it did not finish: `tune --resume {run}` goes on)" in text


def test_probing_a_runs_lock_creates_nothing(tmp_path):
    assert not is_held(tmp_path) and not (tmp_path / ".lock").exists()


def _not_a_run(tmp_path):
    (tmp_path / "empty").mkdir()
    return [str(tmp_path / "empty")]


def _unfinished(tmp_path, run):
    copy = tmp_path / "unfinished"
    shutil.copytree(run, copy, ignore=shutil.ignore_patterns("report"))
    (copy / "pareto.parquet").unlink()
    return [str(copy)]


BAD = {
    "missing run dir": (lambda tmp, run: [str(tmp / "nope")], "no such run directory"),
    "not a run": (lambda tmp, run: _not_a_run(tmp), "not a run directory"),
    "no pareto set": (_unfinished, "no Pareto set"),
    "unknown gain set": (
        lambda tmp, run: [str(run), "--gain-set", "nope"],
        "gain set 'nope' is not in the config",
    ),
    "bad member": (lambda tmp, run: [str(run), "--members", "knee,99"], "member '99'"),
    "no member": (lambda tmp, run: [str(run), "--members", ","], "--members"),
    "no argument": (lambda tmp, run: [], "tune report"),
}


@pytest.mark.subprocess
@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_input_is_one_line(case, tmp_path, tiny_run, capsys):
    make, expected = BAD[case]
    argv = make(tmp_path, tiny_run)
    assert cli_main(["report", *argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("tune: error: "), err
    assert expected in err and "Traceback" not in err


@pytest.mark.subprocess
def test_bad_input_from_the_console(tmp_path):
    out = tune("report", tmp_path / "nope", check=False)
    assert out.returncode == 2
    assert out.stderr.count("\n") == 1 and "no such run directory" in out.stderr
    assert "Traceback" not in out.stderr


# Without a front: no front, gains or comparisons with the first member; the rest as usual.
FRONT_ONLY = {"front_3d", "front_pairs", "gains_parallel", "nominal_vs_disturbed"}
FAILED_FIGURES = [f for f in FIGURES if f not in FRONT_ONLY and not f.startswith("gain_set_")]


@pytest.fixture(scope="module")
def failed_run(tmp_path_factory):
    """The tiny search with an effort bound nothing meets (umax <= 1 N): no feasible design."""
    folder = tmp_path_factory.mktemp("failed")
    config = write_tiny(folder, generations=2)
    tune("--config", config, "--run-id", "failed", "--quiet", "--set", "constraints.umax_max=1.0")
    return folder / "runs" / "failed"


def assert_figure(path):
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE and len(data) > 20_000, path.name
    image = mpimg.imread(path)
    assert image[..., :3].std() > 0.02, f"{path.name} looks blank"


@pytest.mark.subprocess
def test_report_of_a_run_without_a_feasible_design(failed_run):
    run = load_run(failed_run)
    assert not run.has_front and run.final_population["status"].eq("ok").any()
    out = tune("report", failed_run)
    assert out.returncode == 0, out.stderr
    folder = failed_run / "report"
    assert sorted(p.stem for p in folder.glob("*.png")) == sorted(FAILED_FIGURES)
    for name in FAILED_FIGURES:
        assert_figure(folder / f"{name}.png")
    text = (folder / "report.md").read_text()
    assert "No design met the constraints" in text
    assert "**What binds:** `g_umax`" in text and "`constraints.umax_max`" in text
    best = run.least_violating(1).iloc[0]
    assert f"{best['c1']:.4g}" in text and "least-violating 1" in text
    assert f"cv = {run.final_population['cv'].min():.4g}" in text
    # the binding table counts the survivors that exceed the bound
    pop = run.final_population
    violated = int((pop["g_umax"] > 0).sum())
    survivors = int(((pop["status"] == "ok") & (pop["g_umax"] > 0)).sum())
    assert survivors > 0 and f"| g_umax | umax ≤ umax_max | {violated} | {survivors} |" in text
    for name in FAILED_FIGURES:
        assert f"({name}.png)" in text


@pytest.mark.subprocess
def test_convergence_without_a_feasible_design(failed_run):
    run = load_run(failed_run)
    h = hypervolume_history(run)
    assert h.attrs["reference"] is None and (h["hypervolume"] == 0).all()
    assert (h["best_cv"] > 0).all() and list(h["generation"]) == [0, 1, 2]
    np.testing.assert_array_equal(h["best_cv"], run.history.groupby("generation")["cv"].min())
    texts = [t.get_text() for t in fg.convergence(run).axes[0].texts]
    assert "no feasible design in any generation" in texts


@pytest.mark.subprocess
def test_library(tiny_run, tmp_path):
    run = load_run(tiny_run)
    assert newest_run(tiny_run.parent) == tiny_run
    # one hypervolume reference for the whole run: worst feasible value + one decade, over the
    # survivors and the best front's entrants
    history = run.history
    F = history.loc[history["feasible"], run.objectives].to_numpy(float)
    F = np.vstack([F, run.entrants[run.objectives].to_numpy(float)])
    np.testing.assert_allclose(run_reference(run), reference_point(F))
    hv = hypervolume_history(run)
    assert list(hv["generation"]) == [0, 1]
    assert (hv["hypervolume"][hv["feasible"] > 0] > 0).all()
    # a row picked twice appears once, with both names
    same = run.pareto.index[run.pareto["knee"]][0]
    members = run.members(["knee", str(same)])
    assert list(members.index) == [f"knee = pareto[{same}]"]
    # Table 2 fails on this model, and the figures say so
    responses = replay(run, pd.concat([members[run.gain_names], run.gain_set("paper_table2")]))
    knee, table2 = responses
    assert knee.status == "ok" and table2.status == "angle"
    assert 0.2 < table2.t_fail < 0.3
    assert np.isnan(table2.x[-1]).all() and np.isfinite(table2.x[table2.last_valid]).all()
    fig = fg.state(responses, "theta1")
    assert "paper_table2: angle at 0.264 s" in [
        t.get_text() for t in fig.axes[0].get_legend().texts
    ]
    # nominal re-simulation: the same gains without disturbance
    nominal = replay(run, members, overrides=["scenario.disturbance.kind='none'"])[0]
    assert nominal.condition == "no disturbance" and not np.any(nominal.d) and np.any(knee.d)
    assert nominal.metrics["itae_theta1"] != knee.metrics["itae_theta1"]
    assert fg.save(fg.overview([knee, nominal]), tmp_path / "o.png").stat().st_size > 20_000


def test_notebook_is_committed_without_outputs():
    nb = nbformat.read(NOTEBOOK, as_version=4)
    first = next(c for c in nb.cells if c.cell_type == "code")
    assert "parameters" in first.metadata.get("tags", [])
    assert "RUN = None" in first.source
    for cell in nb.cells:
        if cell.cell_type == "code":
            assert cell.outputs == [] and cell.execution_count is None
    raw = json.loads(NOTEBOOK.read_text())
    assert all("outputs" not in c or c["outputs"] == [] for c in raw["cells"])


@pytest.mark.subprocess
@pytest.mark.parametrize("which", ["tiny_run", "failed_run"])
def test_notebook_runs_end_to_end(which, request, tmp_path):
    run = request.getfixturevalue(which)
    nb = nbformat.read(NOTEBOOK, as_version=4)
    first = next(c for c in nb.cells if c.cell_type == "code")
    first.source = first.source.replace("RUN = None", f"RUN = {str(run)!r}", 1)
    client = NotebookClient(
        nb, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}
    )
    client.execute()  # raises CellExecutionError if any cell fails
    images = [
        o
        for c in nb.cells
        if c.cell_type == "code"
        for o in c.outputs
        if "image/png" in o.get("data", {})
    ]
    assert len(images) >= (12 if which == "tiny_run" else 6)
    errors = [
        o for c in nb.cells if c.cell_type == "code" for o in c.outputs if o.output_type == "error"
    ]
    assert not errors


def test_a_failed_runs_advice_suggests_linearised_sampling_only_where_it_is_not_used():
    from smctune.reports.run_report import failing_advice

    assert "linearised" in failing_advice("uniform")
    assert "linearised" not in failing_advice("linearised")
    assert failing_advice("linearised").startswith("more generations")

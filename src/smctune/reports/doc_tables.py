"""Docs tables written by commands: raw rows under docs/data/, fragments between markers.

A *group* is a folder ``docs/data/<group>/`` that one ``make`` target fills
(:data:`GROUPS`): the raw rows of its runs as CSV files (``runs.csv``, one row
per run with the config file and overrides that made it; ``members.csv``,
``holdout.csv``, ... as the command wrote them) and ``meta.json`` (the commit,
the date and the *results digest* of the runs,
:func:`smctune.analysis.provenance.results_digest`).  This module owns that
format: :func:`write_table_data` writes a group, :func:`read_group` reads it.

A *table* (:data:`TABLES`) is a function of one group's rows that returns
markdown lines; every statistic is computed here from the raw rows.  A doc
holds a table between two markers::

    <!-- table claims_dipc_effort -->
    ...
    <!-- /table claims_dipc_effort -->

:func:`update_docs` (``tune docs-tables``) rewrites what lies between them.
Each fragment ends with a line that names the make target, the commit, the
date and the results digest; when today's code gives another results digest,
the fragment says that the table is stale, so that a doc cannot show an old
table as today's (tests/test_doc_tables.py checks every fragment).
"""

from __future__ import annotations

import functools
import json
import re
import subprocess
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from smctune.analysis.compare import family as family_of
from smctune.analysis.compare import median_range
from smctune.analysis.provenance import commit, results_digest, today
from smctune.analysis.validation import wilson
from smctune.codegen.cache import digest
from smctune.errors import UserError
from smctune.io import write_text

# Each group's folder under docs/data/ and the make target that fills it.
GROUPS = {
    "claims_dipc": "make claims",
    "claims_cartpole": "make claims",
    "robust": "make robust",
    "robust_dipc": "make robust-compare",
    "robust_cartpole": "make robust-compare",
    "configs": "make configs",
    "benchmarks": "make algorithm-tables",
    "study_operators": "make algorithm-tables",
    "study_variants": "make algorithm-tables",
    "study_sampling": "make algorithm-tables",
}
META = "meta.json"
MARKER = re.compile(
    r"<!-- table (?P<name>[\w-]+) -->\n(?P<body>.*?)<!-- /table (?P=name) -->\n", re.S
)


@dataclass(frozen=True)
class Group:
    """One group's raw rows (by file stem) and its meta.json; ``root`` is the folder that
    the runs' relative config files are relative to (the checkout, for docs/data/).
    """

    name: str
    frames: dict[str, pd.DataFrame]
    meta: dict
    root: Path = Path(".")

    @property
    def runs(self) -> list[tuple[str, list[str]]]:
        """(config file, overrides) of each run, as ``runs.csv`` records them."""
        rows = self.frames["runs"]
        pairs = zip(rows["config_file"], rows["overrides"], strict=True)
        return [(str(self.root / f), json.loads(o)) for f, o in pairs]

    def digest(self) -> str:
        """Today's results digest of the group's runs.  A group of search settings on
        pymoo's problems (``runs.csv`` with an ``algorithm`` column: each setting's resolved
        AlgorithmConfig as JSON, no config file) digests the code and those settings.
        """
        runs = self.frames["runs"]
        if "algorithm" in runs:
            return digest([results_digest([]), *runs["algorithm"]])
        return results_digest(self.runs)


def write_table_data(folder: Path, frames: dict[str, pd.DataFrame]) -> list[Path]:
    """Write a group: each frame as ``<name>.csv`` and meta.json (commit, date, results digest).

    ``frames`` must hold ``runs`` (:func:`smctune.analysis.compare.run_rows`).
    Floats are written with 17 significant digits, so the rows read back exactly.
    """
    folder.mkdir(parents=True, exist_ok=True)
    files = [_write_csv(folder / f"{name}.csv", frame) for name, frame in frames.items()]
    return [*files, _write_meta(folder, frames["runs"])]


def _write_csv(path: Path, frame: pd.DataFrame) -> Path:
    write_text(path, frame.to_csv(index=False, float_format="%.17g", lineterminator="\n"))
    return path


def _write_meta(folder: Path, runs: pd.DataFrame) -> Path:
    """meta.json of a group whose runs are ``runs`` (config files as the runs gave them)."""
    group = Group(folder.name, {"runs": runs}, {}, Path.cwd())
    meta = {"commit": _made_at(), "date": today(), "results_digest": group.digest()}
    path = folder / META
    write_text(path, json.dumps(meta, indent=2, sort_keys=True) + "\n")
    return path


# What the make targets themselves rewrite: the docs, their rows and figures.
OUTPUTS = ("docs", "README.md")
CHECKOUT = Path(__file__).resolve().parents[3]


def _made_at(root: Path = CHECKOUT) -> str:
    """The commit a group is made at: ``commit()``, without ``+dirty`` when the only tracked
    changes in the checkout ``root`` are :data:`OUTPUTS` (a target that remakes a tracked
    group changes its rows before it writes meta.json).
    """
    made = commit()
    if not made.endswith("+dirty"):
        return made
    exclude = [f":(exclude){path}" for path in OUTPUTS]
    status = ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"]
    changed = subprocess.run([*status, "--", ".", *exclude], capture_output=True, check=True)
    return made if changed.stdout.strip() else made.removesuffix("+dirty")


def _identity(run) -> dict:
    """What names a run in a group's runs.csv and lets its results digest be made again:
    its name, family, search seed, and the config file and overrides (JSON) that made it.
    """
    m = run.manifest
    return {
        "run": run.name,
        "controller": family_of(run),
        "seed": run.config.algorithm.seed,
        "config_file": m.get("config_file", ""),
        "overrides": json.dumps(list(m.get("overrides", []))),
    }


def write_validation_rows(folder: Path, run, loop: str, validation) -> list[Path]:
    """One raw row per validated member into ``folder/validate_<run>_<loop>.csv``.

    Columns: its run, member, loop, the held-out scenarios' overrides, and the
    counts of scenarios, successes (ok and settled), survivals and successes
    within the effort bounds (from ``tune validate``'s frame of ``validation``).
    The run joins the group's ``runs.csv`` (when it is not there) and meta.json
    is made again, so the results digest covers every run validated.
    """
    frame = validation.per_scenario
    counts = frame.assign(survived=frame["status"] == "ok").groupby("member", sort=False)
    rows = pd.DataFrame(
        {
            "run": run.name,
            "member": list(counts.groups),
            "loop": loop,
            "overrides": json.dumps(list(validation.overrides)),
            "scenarios": counts.size().to_numpy(),
            "success": counts["success"].sum().to_numpy(),
            "survived": counts["survived"].sum().to_numpy(),
            "within_bounds": counts["within_bounds"].sum().to_numpy(),
        }
    )
    folder.mkdir(parents=True, exist_ok=True)
    files = [_write_csv(folder / f"validate_{run.name}_{loop}.csv", rows)]
    runs_csv = folder / "runs.csv"
    runs = pd.read_csv(runs_csv) if runs_csv.exists() else pd.DataFrame()
    if runs.empty or run.name not in set(runs["run"]):
        mine = {**_identity(run), "feasible": run.has_front}
        runs = pd.concat([runs, pd.DataFrame([mine])], ignore_index=True)
        files.append(_write_csv(runs_csv, runs))
    return [*files, _write_meta(folder, runs)]


def record_runs(folder: Path, runs: Sequence) -> list[Path]:
    """Write a group of independent runs (``tune tables --record``): ``runs.csv``, one row per
    run with how it was made (config file and overrides), its plant and family, budget,
    the feasible members of its last generation, the first generation with a feasible
    member and the first whose every member is feasible (-1: none), its Pareto set's size,
    statuses, latest settling time of those that settle, how many have not settled by T
    (settling time NaN or infinite), largest final error, how many members have unstable
    linearised zero dynamics and the largest real part (1/s), and the search's wall time;
    then meta.json.
    """
    import datetime as dt

    rows = []
    for run in runs:
        m, cfg = run.manifest, run.config
        front = run.pareto
        plant = run.plant
        started, ended = (dt.datetime.fromisoformat(m[k]) for k in ("started", "ended"))
        feasible = run.history.groupby("generation")["feasible"]
        some, every = feasible.any(), feasible.all()
        settled = front["settling_time"][np.isfinite(front["settling_time"])]
        rows.append(
            {
                **_identity(run),
                "plant": cfg.plant.name,
                "n": plant.n,
                "input_unit": plant.input.unit,
                "population": cfg.algorithm.population,
                "generations": int(m.get("generations_done", 0)),
                "feasible_last": int(run.generation()["feasible"].sum()),
                "pareto_members": len(front),
                "all_ok": bool((front["status"] == "ok").all()) if len(front) else False,
                "first_feasible": int(some.idxmax()) if some.any() else -1,
                "all_feasible_from": int(every.idxmax()) if every.any() else -1,
                "settled_by_max": float(settled.max()) if len(settled) else np.nan,
                "unsettled": int(len(front) - len(settled)),
                "settle_band": cfg.scenario.settle_band,
                "final_error_max": float(front["final_error"].max()) if len(front) else np.nan,
                "zero_dyn_unstable": int((front["zero_dyn_max_re"] > 0).sum()),
                "zero_dyn_max_re": float(front["zero_dyn_max_re"].max()) if len(front) else np.nan,
                "search_seconds": (ended - started).total_seconds(),
            }
        )
    folder.mkdir(parents=True, exist_ok=True)
    frame = pd.DataFrame(rows)
    return [_write_csv(folder / "runs.csv", frame), _write_meta(folder, frame)]


def write_study_rows(folder: Path, measures) -> list[Path]:
    """Write a study's group (``tune study --data``): ``runs.csv``, one row per run with how
    it was made, its setting, last generation, whether its final population is feasible,
    its front's size, its final hypervolume(s) against the study's one reference (log10
    objective space, :class:`~smctune.reports.study_measures.StudyMeasures`) and
    ``first_feasible``, the first generation with a feasible member (-1: none); then
    meta.json.
    """
    finals = measures.finals.set_index("run")
    rows = []
    for item, run in measures.runs:
        history = measures.histories[item.folder]
        feasible = history.loc[history["feasible"] > 0, "generation"]
        final = finals.loc[item.folder].drop(["setting", "seed"]).to_dict()
        first = int(feasible.iloc[0]) if len(feasible) else -1
        mine = {"setting": item.setting.name, **final, "first_feasible": first}
        rows.append({**_identity(run), **mine})
    folder.mkdir(parents=True, exist_ok=True)
    frame = pd.DataFrame(rows)
    return [_write_csv(folder / "runs.csv", frame), _write_meta(folder, frame)]


def read_group(data: Path, name: str) -> Group:
    """The group ``name`` under the folder ``data`` (docs/data/); a one-line error when it
    is missing.  Relative config files are read from two folders above ``data``.
    """
    folder = data / name
    if not (folder / META).exists():
        raise UserError(f"{folder}: no {META}; run `{GROUPS.get(name, 'its make target')}`")
    frames = {p.stem: pd.read_csv(p) for p in sorted(folder.glob("*.csv"))}
    checks = [frames.pop(k) for k in sorted(frames) if k.startswith("validate_")]
    if checks:  # every tune validate --data of the group, as one frame
        frames["validation"] = pd.concat(checks, ignore_index=True)
    meta = json.loads((folder / META).read_text(encoding="utf-8"))
    return Group(name, frames, meta, data.parent.parent)  # docs/data/ -> the checkout


# -- the tables ------------------------------------------------------------------------


def _knees(group: Group, condition: str = "disturbed") -> pd.DataFrame:
    """The members rows of each run's knee (``knee`` or ``knee = compromise``) under
    ``condition``, with the run's controller.
    """
    m = group.frames["members"]
    m = m[(m["condition"] == condition) & _is_knee(m["pick"])]
    return m.merge(group.frames["runs"][["run", "controller"]], on="run")


def _is_knee(picks: pd.Series) -> pd.Series:
    """Which picks name the knee (``knee``, or ``knee = compromise`` when they coincide)."""
    return picks.str.split(" = ").map(lambda p: "knee" in p)


def _compared(group: Group) -> pd.DataFrame:
    """The runs of the group's comparison (``tune compare --data``), not those that only a
    validation joined (which have no front size).
    """
    runs = group.frames["runs"]
    return runs[runs["pareto_members"].notna()] if "pareto_members" in runs else runs


def _families(group: Group) -> list[str]:
    return list(dict.fromkeys(_compared(group)["controller"]))


def _feasible(group: Group, family: str) -> str:
    runs = _compared(group)
    mine = runs[runs["controller"] == family]
    return f"{int(mine['feasible'].astype(bool).sum())} of {len(mine)}"


def _table(head: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    return [
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
        *("| " + " | ".join(r) + " |" for r in rows),
    ]


def _over_seeds(frame: pd.DataFrame, family: str, column: str) -> str:
    return median_range(frame.loc[frame["controller"] == family, column].astype(float))


def _per_family(group: Group, columns: Sequence[tuple[str, str, str]]) -> list[str]:
    """A table with one row per family: its feasible runs, then for each (heading,
    condition, column) the knees' median [min, max] over the feasible runs.
    """
    knees = {c: _knees(group, c) for c in {c for _, c, _ in columns}}
    rows = []
    for family in _families(group):
        cells = [f"`{family}`", _feasible(group, family)]
        cells += [_over_seeds(knees[c], family, col) for _, c, col in columns]
        rows.append(cells)
    return _table(["knee of", "feasible runs", *(h for h, _, _ in columns)], rows)


def effort(group: Group) -> list[str]:
    """Effort of the knees: ∫t|u|dt, max|u| and ∫u² dt, and max|u| without the disturbance."""
    return _per_family(
        group,
        [
            ("itau (N s²)", "disturbed", "itau"),
            ("umax (N)", "disturbed", "umax"),
            ("energy ∫u² dt (N² s)", "disturbed", "energy_u"),
            ("umax, no disturbance (N)", "no disturbance", "umax"),
        ],
    )


def convergence(group: Group) -> list[str]:
    """Settling of the knees with and without the disturbance, and the fronts' hypervolume
    (every run's, 0 for a run without a feasible design).
    """
    lines = _per_family(
        group,
        [
            ("settling (s)", "disturbed", "settling_time"),
            ("settling, no disturbance (s)", "no disturbance", "settling_time"),
        ],
    )
    runs = _compared(group)
    lines[0] += " hypervolume |"
    lines[1] += "---|"
    for k, family in enumerate(_families(group)):
        lines[2 + k] += f" {_over_seeds(runs, family, 'hypervolume')} |"
    return lines


def chattering(group: Group) -> list[str]:
    """Chattering of the knees: the amplitude (chatter_rms) and the total variation per
    second (chatter_u) over the second half, and the largest |u'|.
    """
    return _per_family(
        group,
        [
            ("amplitude chatter_rms (N)", "disturbed", "chatter_rms"),
            ("amplitude, no disturbance (N)", "no disturbance", "chatter_rms"),
            ("variation chatter_u (N/s)", "disturbed", "chatter_u"),
            ("udot_max (N/s)", "disturbed", "udot_max"),
        ],
    )


def robustness(group: Group) -> list[str]:
    """The knees under the held-out disturbance realisations: the shares that survive and
    that stay settled, median [min, max] over the feasible runs.
    """
    held = group.frames["holdout"]
    count = int(held["count"].iloc[0])
    held = held.assign(survived=100 * held["survived"], settled=100 * held["settled"])
    rows = []
    for family in _families(group):
        rows.append(
            [
                f"`{family}`",
                _feasible(group, family),
                _over_seeds(held, family, "survived"),
                _over_seeds(held, family, "settled"),
                _over_seeds(held, family, "late_peak worst"),
            ]
        )
    head = ["knee of", "feasible runs", f"survived, % of {count}", f"settled, % of {count}"]
    return _table([*head, "worst late excursion"], rows)


def _rate(success: int, n: int) -> str:
    """``p % [lo, hi]``: a success rate with its 95 % Wilson interval."""
    lo, hi = wilson(int(success), int(n))
    return f"{100 * success / n:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}]" if n else "-"


def _validations(group: Group) -> pd.DataFrame:
    """The validation rows with each run's controller and whether the run was tuned on
    the mismatched scenarios (a run of the comparison) or on the nominal one.
    """
    runs = group.frames["runs"]
    compared = runs["pareto_members"].notna() if "pareto_members" in runs else False
    runs = runs.assign(robust=compared)[["run", "controller", "robust"]]
    return group.frames["validation"].merge(runs, on="run")


def _knee_rows(v: pd.DataFrame) -> pd.DataFrame:
    return v[_is_knee(v["member"])]


def validated(group: Group) -> list[str]:
    """Each family's knees on the held-out scenarios, tuned robustly and nominally, on the
    ideal and the hardware-like loop: the success rate pooled over the seeds' knees with
    its Wilson interval, and the median [min, max] of the seeds' own rates.
    """
    v = _knee_rows(_validations(group))
    rows = []
    for family in _families(group):
        for robust, tuned in ((True, "mismatched"), (False, "nominal")):
            mine = v[(v["controller"] == family) & (v["robust"] == robust)]
            cells = [f"`{family}`", tuned, str(mine["run"].nunique())]
            for loop in ("ideal", "hardware"):
                here = mine[mine["loop"] == loop]
                n, k = int(here["scenarios"].sum()), int(here["success"].sum())
                per_seed = 100 * here["success"] / here["scenarios"]
                cells += [_rate(k, n), median_range(per_seed)]
            rows.append(cells)
    head = ["knee of", "tuned on", "knees", "ideal loop: success, pooled", "per seed (%)"]
    return _table([*head, "hardware-like: pooled", "per seed (%)"], rows)


def rungs(group: Group) -> list[str]:
    """The settling bands tried, tightest first, and the one the comparison uses."""
    r = group.frames["rungs"]
    return _table(["settling band (rad or m)", "outcome"], [[f"{b:g}", o] for b, o in r.values])


def study(group: Group) -> list[str]:
    """The robust study: each member of the two runs on the held-out scenarios, per loop:
    success (ok and settled) with its Wilson interval, survival, and success within the
    effort bounds.
    """
    v = _validations(group)
    rows = []
    for loop in ("ideal", "hardware"):
        for _, r in v[v["loop"] == loop].iterrows():
            n = int(r["scenarios"])
            tuned = "robust" if "robust" in r["run"] else "nominal"
            rows.append(
                [
                    f"{tuned} {r['member']}",
                    loop,
                    _rate(int(r["success"]), n),
                    f"{100 * r['survived'] / n:.1f} %",
                    f"{100 * r['within_bounds'] / n:.1f} %",
                ]
            )
    head = ["member", "loop", "success [95 % interval]", "survived", "success within bounds"]
    return _table(head, rows)


def headline(group: Group) -> list[str]:
    """README's sentence on the robust study: the robust and the nominal knee's success on
    the held-out scenarios (ideal loop), with their Wilson intervals.
    """
    v = _validations(group)
    ideal = _knee_rows(v[v["loop"] == "ideal"])
    rate = {}
    for _, r in ideal.iterrows():
        rate["robust" if "robust" in r["run"] else "nominal"] = (r["success"], r["scenarios"])
    k, n = rate["robust"]
    kn, nn = rate["nominal"]
    return [
        f"The knee tuned on 8 such scenarios settles in {_rate(k, n)} of {n:,} unseen ones, "
        f"the knee tuned on the nominal scenario in {_rate(kn, nn)}."
    ]


ZOO = ("dipc", "cartpole", "tipc", "crane", "furuta")


class NotMade(Exception):
    """A table's group holds no row of a run the table needs (say, a group recorded before
    the run joined its make target): the fragment says so instead of a traceback.
    """


def _config_row(group: Group, config: str) -> pd.Series:
    """The row of the run of ``config`` in the group's runs.csv (:class:`NotMade` if none)."""
    runs = group.frames["runs"].set_index("config_file")
    if config not in runs.index:
        raise NotMade(f"its rows hold no run of `{config}`")
    return runs.loc[config]


def zoo(group: Group) -> list[str]:
    """docs/plants.md's zoo: each plant's own config at its budget, one run (seed 1)."""
    rows = []
    for plant in ZOO:
        r = _config_row(group, f"configs/{plant}.toml")
        status = "all `ok`" if r["all_ok"] else "not all `ok`"
        rows.append(
            [
                f"`{plant}`",
                str(r["n"]),
                r["input_unit"],
                str(r["pareto_members"]),
                status,
                f"{r['settled_by_max']:.2g} s (band {r['settle_band']:g})"
                + (f"; {r['unsettled']} not settled by T" if r["unsettled"] else ""),
                f"{r['final_error_max']:.2g}",
                f"{r['search_seconds']:.0f} s",
            ]
        )
    head = ["plant", "n", "u", "members of the Pareto set", "status", "settled by (max)"]
    return _table([*head, "final error (max)", "search time"], rows)


def configs(group: Group) -> list[str]:
    """Every shipped config run at its own budget: the feasible members of the last
    generation, the Pareto set, and the search's wall time.
    """
    rows = []
    for _, r in group.frames["runs"].iterrows():
        rows.append(
            [
                f"`{r['config_file']}`",
                f"`{r['controller']}` on `{r['plant']}`",
                f"P = {r['population']}, {r['generations']} generations",
                f"{r['feasible_last']} of {r['population']}",
                str(r["pareto_members"]),
                f"{r['search_seconds']:.0f} s",
            ]
        )
    head = ["config", "tunes", "budget", "feasible, last generation", "Pareto set"]
    return _table([*head, "search time"], rows)


def full_run(group: Group) -> list[str]:
    """README's sentence on the paper's full setting: configs/paper.toml's search time."""
    r = _config_row(group, "configs/paper.toml")
    return [
        f"On this machine (2 cores) the paper's full setting, P = {r['population']} and "
        f"{r['generations']} generations, took {r['search_seconds'] / 60:.1f} min; "
        f"{r['feasible_last']} of its last {r['population']} members are feasible."
    ]


def formulation(group: Group) -> list[str]:
    """docs/algorithm.md's comparison of the paper's formulation (paper.toml: effort bounds
    only) with the main job's (quick.toml: settling, final error and zero dynamics too).
    """
    rows = []
    for config in ("configs/paper.toml", "configs/quick.toml"):
        r = _config_row(group, config)
        rows.append(
            [
                f"`{config}`",
                f"P = {r['population']}, {r['generations']} generations",
                _generation(r["first_feasible"]),
                _generation(r["all_feasible_from"]),
                str(r["pareto_members"]),
                str(r["unsettled"]),
                f"{r['final_error_max']:.2g}",
                f"{r['zero_dyn_unstable']} (largest {r['zero_dyn_max_re']:+.2f} 1/s)",
            ]
        )
    head = ["config", "budget", "first feasible generation", "all feasible from"]
    head += ["Pareto set", "not settled by T", "largest final error"]
    return _table([*head, "unstable zero dynamics"], rows)


def _generation(g: int) -> str:
    """A generation of the rows, where -1 means none."""
    return "none" if g < 0 else str(g)


def igd(group: Group) -> list[str]:
    """docs/algorithm.md's benchmark: the IGD range over the seeds of each setting on each
    of pymoo's problems, and its range as a multiple of stock NSGA-II's on the same seed.
    """
    from smctune.analysis.benchmarks import GENERATIONS, PROBLEMS, P

    rows = group.frames["igd"]
    seeds = sorted(set(rows["seed"]))

    def values(setting: str, problem: str) -> list[float]:
        mine = rows[(rows["setting"] == setting) & (rows["problem"] == problem)]
        return mine.sort_values("seed")["igd"].astype(float).tolist()

    def cell(setting: str, problem: str) -> str:
        mine, base = np.array(values(setting, problem)), np.array(values(STOCK, problem))
        if setting != STOCK and np.array_equal(mine, base):
            return "identical to stock"
        text = _span(mine)
        return text if setting == STOCK else f"{text} ({_span(mine / base)}×)"

    settings = list(dict.fromkeys(rows["setting"]))
    lines = [[s, *(cell(s, p) for p in PROBLEMS)] for s in settings]
    head = f"P = {P}, {GENERATIONS} generations, seeds {seeds[0]}–{seeds[-1]}"
    return _table([head, *(p.upper() for p in PROBLEMS)], lines)


# The setting name of pymoo's own NSGA2 in the benchmark's rows.
STOCK = "stock NSGA-II"


def _span(values: np.ndarray) -> str:
    """``min–max`` of ``values`` to two significant digits, without exponents."""
    return "–".join(f"{float(f'{v:.2g}'):g}" for v in (values.min(), values.max()))


def _settings(group: Group) -> list[str]:
    return list(dict.fromkeys(group.frames["runs"]["setting"]))


def study_settings(group: Group) -> list[str]:
    """A study (``tune study --data``): per setting its feasible runs, the median and
    quartiles of the final hypervolume (numpy's linear quantiles) and the median front
    size; then a two-sided Mann–Whitney test of every pair (Holm's correction when there
    are several) with Vargha–Delaney's A12 = P(first > second).
    """
    from smctune.workflows.study_stats import pairwise_tests

    runs = group.frames["runs"]
    samples, rows = {}, []
    for name in _settings(group):
        mine = runs[runs["setting"] == name]
        samples[name] = hv = mine["hypervolume"].to_numpy(float)
        none = mine.loc[~mine["feasible"].astype(bool), "seed"].tolist()
        feasible = f"{len(mine) - len(none)} of {len(mine)}"
        if none:
            feasible += f" (none with seed{'s' * (len(none) > 1)} {', '.join(map(str, none))})"
        q1, median, q3 = np.percentile(hv, [25, 50, 75])
        size = np.median(mine["front_size"].to_numpy(float))
        rows.append([f"`{name}`", feasible, f"{median:.3g} [{q1:.3g}, {q3:.3g}]", f"{size:g}"])
    head = ["setting", "feasible runs", "hypervolume, median [Q1, Q3]", "front size (median)"]
    tests = pairwise_tests(samples)
    p = "p Holm" if "p Holm" in tests else "p"
    pairs = [
        [f"`{r['A']}` vs `{r['B']}`", f"{r[p]:.2g}", f"{r['A12']:.2f}"] for _, r in tests.iterrows()
    ]
    return [*_table(head, rows), "", *_table(["pair", p, "A12"], pairs)]


def first_feasible(group: Group) -> list[str]:
    """A study of how soon a search finds a feasible design: per setting the first
    generation with a feasible member, seed by seed, and the runs whose last population
    holds one.
    """
    runs = group.frames["runs"]
    rows = []
    for name in _settings(group):
        mine = runs[runs["setting"] == name].sort_values("seed")
        firsts = [_generation(g) for g in mine["first_feasible"]]
        ended = f"{int(mine['feasible'].astype(bool).sum())} of {len(mine)}"
        rows.append([f"`{name}`", ", ".join(firsts), ended])
    seeds = ", ".join(map(str, sorted(set(runs["seed"]))))
    generations = int(runs["generations"].max())
    head = [
        "setting",
        f"first feasible generation, seeds {seeds} (none: not by generation {generations})",
        "feasible at the end",
    ]
    return _table(head, rows)


def _claims(plant: str) -> dict[str, tuple[str, Callable[[Group], list[str]]]]:
    kinds = {"effort": effort, "convergence": convergence, "chattering": chattering}
    kinds["robustness"] = robustness
    return {f"claims_{plant}_{k}": (f"claims_{plant}", f) for k, f in kinds.items()}


def _robust(plant: str) -> dict[str, tuple[str, Callable[[Group], list[str]]]]:
    kinds = {"effort": effort, "convergence": convergence, "chattering": chattering}
    kinds |= {"validated": validated, "rungs": rungs}
    return {f"robust_{plant}_{k}": (f"robust_{plant}", f) for k, f in kinds.items()}


# Table name -> (its group, the function that makes it from the group's rows).
TABLES = {
    **_claims("dipc"),
    **_claims("cartpole"),
    **_robust("dipc"),
    **_robust("cartpole"),
    "robust_study": ("robust", study),
    "readme_robust": ("robust", headline),
    "zoo": ("configs", zoo),
    "configs": ("configs", configs),
    "readme_full_run": ("configs", full_run),
    "algorithm_formulation": ("configs", formulation),
    "algorithm_igd": ("benchmarks", igd),
    "algorithm_operators": ("study_operators", study_settings),
    "algorithm_variants": ("study_variants", study_settings),
    "algorithm_sampling": ("study_sampling", first_feasible),
}


# -- the fragments ---------------------------------------------------------------------


@functools.cache
def _today(data: Path, group: str) -> str:
    return read_group(data, group).digest()


def render(name: str, data: Path) -> str:
    """The fragment of table ``name`` from the rows under ``data``: the table, then its
    provenance line, then (when today's results digest differs) a stale notice.
    """
    group_name, make = TABLES[name]
    if not (data / group_name / META).exists():  # said plainly, not left as an old table
        return _not_made(group_name)
    group = read_group(data, group_name)
    meta = group.meta
    try:
        lines = [*make(group), ""]
    except KeyError as missing:  # a column that rows recorded by older code lack
        columns = {c for frame in group.frames.values() for c in frame.columns}
        if missing.args[0] in columns:
            raise
        return _not_made(group_name, f"its rows lack the column `{missing.args[0]}`")
    except NotMade as why:
        return _not_made(group_name, str(why))
    lines.append(
        f"*Made by `{GROUPS[group_name]}` at commit {meta['commit']} on {meta['date']}; "
        f"results digest {meta['results_digest']}.*"
    )
    now = _today(data, group_name)
    if now != meta["results_digest"]:
        lines.append(
            f"**Stale:** today's code and configs give results digest {now}; "
            f"`{GROUPS[group_name]}` remakes this table."
        )
    return "\n".join(lines) + "\n"


def _not_made(group_name: str, why: str = "") -> str:
    """The fragment of a table that its group's rows cannot make yet, and why."""
    because = f" ({why})" if why else ""
    return f"*Not made yet: `{GROUPS[group_name]}` makes this table{because}.*\n"


def fragments(text: str) -> list[tuple[str, str]]:
    """(name, body) of every marked table in a doc's text."""
    return [(m["name"], m["body"]) for m in MARKER.finditer(text)]


def update_text(text: str, data: Path) -> str:
    """``text`` with every marked table rendered anew (an unknown name: a one-line error)."""

    def one(m: re.Match) -> str:
        name = m["name"]
        if name not in TABLES:
            raise UserError(f"table {name!r}: no such docs table (known: {', '.join(TABLES)})")
        return f"<!-- table {name} -->\n{render(name, data)}<!-- /table {name} -->\n"

    return MARKER.sub(one, text)


def doc_files(root: Path) -> list[Path]:
    """The files that may hold tables: README.md and docs/*.md."""
    return [root / "README.md", *sorted((root / "docs").glob("*.md"))]


def update_docs(root: Path, check: bool = False) -> list[Path]:
    """Render every marked table of :func:`doc_files` from ``root/docs/data``.

    Returns the files whose tables differ from what their rows give; unless
    ``check``, those files are rewritten.
    """
    data = root / "docs" / "data"
    changed = []
    for path in doc_files(root):
        text = path.read_text(encoding="utf-8")
        new = update_text(text, data)
        if new != text:
            changed.append(path)
            if not check:
                write_text(path, new)
    return changed


def unused(root: Path) -> list[str]:
    """Tables of :data:`TABLES` that no doc holds."""
    held = {name for p in doc_files(root) for name, _ in fragments(p.read_text(encoding="utf-8"))}
    return [name for name in TABLES if name not in held]

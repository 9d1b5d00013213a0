"""Figures and a one-page summary of a finished run (``tune report RUN_DIR``).

Writes into ``RUN_DIR/report/``: the front (3D and pairwise), convergence,
gains in parallel coordinates, the paper's Figs. 3-8 for the chosen members,
the first member with and without disturbance, a named gain set beside the
first member, and ``report.md`` (docs/report.md describes each file).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from smctune import status as st
from smctune.analysis.responses import NOMINAL, Response, replay
from smctune.analysis.runs import Run, hypervolume_history
from smctune.config import describe_condition
from smctune.io import write_text
from smctune.reports import figures as fg
from smctune.reports.helpers import clear_outputs, md_table, save_png

DEFAULT_GAIN_SET = "paper_table2"
FRONT_ROWS = 12  # at most this many rows of the front in report.md


def _front_rows(run: Run) -> tuple[pd.DataFrame, str]:
    """The rows of the front shown in report.md, and a note on what was left out."""
    front = run.front_table()
    if len(front) <= FRONT_ROWS:
        return front, ""
    keep = list(front.index[front["mark"] != ""])
    keep += [int(front[o].idxmin()) for o in run.objectives]
    spread = np.linspace(0, len(front) - 1, FRONT_ROWS).round().astype(int)
    for i in spread:
        if len(dict.fromkeys(keep)) >= FRONT_ROWS:
            break
        keep.append(int(front.index[i]))
    keep = sorted(dict.fromkeys(keep))
    note = (
        f"Showing {len(keep)} of {len(front)} members: knee, compromise, the best of each "
        "objective and rows spread along the first objective; all are in "
        f"`{run.front_file}.parquet`."
    )
    return front.loc[keep], note


def _front_heading(run: Run) -> str:
    """The heading of the front's section: which front, its size, where its members come from."""
    if run.front == "all":
        born = run.pareto["born"]
        return (
            f"Best front of the run: {len(run.pareto)} members (born in generations "
            f"{int(born.min())}..{int(born.max())})"
        )
    gen = int(run.pareto["generation"].iloc[0])
    return f"Pareto front: {len(run.pareto)} members (generation {gen})"


def _fronts_text(run: Run, h: pd.DataFrame) -> str:
    """Both fronts' sizes and hypervolumes against one reference, and which one the tables use."""
    final = (
        f"the final population's front (`pareto.parquet`): {len(run.pareto_final)} members, "
        f"hypervolume {h['hypervolume'].iloc[-1]:.4g}"
    )
    if run.pareto_all is None or "hypervolume_best" not in h:
        return (
            f"Hypervolume of {final} (log10 space, reference one decade beyond the worst feasible "
            "value of the run). The run has no best front of its own (`pareto_all.parquet`): it "
            "was made before that was archived."
        )
    other = "all" if run.front == "final" else "final"
    return (
        f"Two fronts, in log10 space against one reference (one decade beyond the worst feasible "
        f"value of the run): {final}; the best front of every candidate the run evaluated, "
        f"survivors or not (`pareto_all.parquet`): {len(run.pareto_all)} members, hypervolume "
        f"{h['hypervolume_best'].iloc[-1]:.4g}. The tables below use the {run.front_label} "
        f"(`tune report --front {other}` for the other)."
    )


METRIC_COLS = ("status", "t_fail", "itau", "umax", "tv_u", "settling_time", "final_error")


def _metrics_table(responses: list[Response], objectives: list[str]) -> pd.DataFrame:
    rows = {}
    for r in responses:
        label = r.name if r.condition == responses[0].condition else f"{r.name}, {r.condition}"
        m = r.metrics
        rows[label] = {c: m[c] for c in (*objectives, *METRIC_COLS, "zero_dyn_max_re")}
    return pd.DataFrame(rows).T


def _gains_table(run: Run, members: pd.DataFrame) -> str:
    """The members' gains as a markdown table, with their row in the Pareto set or population."""
    gains = members[run.gain_names].copy()
    gains.insert(0, "row", members["row"])
    return md_table(gains, "member")


def _header(run: Run) -> str:
    cfg = run.config
    sc, c, a = cfg.scenario, cfg.constraints, cfg.algorithm
    m = run.manifest
    status = run.archive.status(m)
    unfinished = status == "interrupted"
    unit = run.plant.input.unit
    scen = f"{sc.count} scenario{'s' if sc.count > 1 else ''}"
    return "\n".join(
        [
            f"# Run `{run.name}`",
            "",
            f"`{run.path}`: plant `{cfg.plant.name}`, T = {sc.t_final:g} s, dt = {sc.dt:g} s, "
            f"{describe_condition(cfg)}, {scen}, measurement `{cfg.controller.measurement}`, "
            f"x0 = [{', '.join(f'{v:.4g}' for v in sc.x0)}]. "
            f"Search: {m.get('generations_done', '?')} of {m.get('generations_target', '?')} "
            f"generations of {a.population} (`{a.variant}`, `{a.operators}` operators, seed "
            f"{a.seed}), run status `{status}`"
            + (f" ({m['stopped']}: the stall test ended it)" if "stopped" in m else "")
            + (f" (it did not finish: `tune --resume {run.path}` goes on)" if unfinished else "")
            + f". Objectives {', '.join(f'`{o}`' for o in run.objectives)} "
            f"({cfg.objectives.aggregate} over scenarios); constraints itau ≤ {c.itau_max:g} "
            f"{unit}·s², umax ≤ {c.umax_max:g} {unit}"
            + (f", final error ≤ {c.final_error_max:g}" if c.final_error_max else "")
            + ".",
        ]
    )


def _gain_set_text(gs: Response, first: Response) -> list[str]:
    lines = []
    if gs.failed:
        lines.append(
            f"**`{gs.name}` does not survive on this model**: status `{gs.status}` at "
            f"t = {gs.t_fail:.3g} s ({st.MEANINGS[gs.status]}); its integrals cover "
            f"[0, {gs.t_fail:.3g}] s only and are not comparable with those of `{first.name}`."
        )
    else:
        lines.append(f"`{gs.name}` survives the horizon ({describe_ok(gs, first)}).")
    zd = float(gs.metrics["zero_dyn_max_re"])
    if zd > 0:
        lines.append(
            f"Its linearised loop on s = 0 has an eigenvalue with real part {zd:+.4g} 1/s: the "
            "zero dynamics are unstable, so no choice of ξ, k, β can stabilise this model with "
            "these c and λ (docs/model.md)."
        )
    return lines


def describe_ok(gs: Response, first: Response) -> str:
    """ITAE of a gain set relative to a member, in words."""
    parts = []
    for name in gs.metrics.index:
        if name.startswith("itae_"):
            a, b = float(gs.metrics[name]), float(first.metrics[name])
            parts.append(f"{name} {a:.3g} vs {b:.3g}")
    return "; ".join(parts)


FIGURE_TEXT = {
    "front_3d": "the Pareto front in 3D, with the final population; knee and compromise marked",
    "front_pairs": "pairwise projections of the front and the final population",
    "convergence": "hypervolume (one reference for the whole run), feasible count and the "
    "least constraint violation per generation",
    "statuses": "the final population's statuses and when its failed individuals failed",
    "gains_parallel": "gains of every Pareto member, each axis spanning its search bound",
    "sliding_surface": "the sliding variable s(t) of the chosen members (paper Fig. 3)",
    "adaptive_parameter": "v̂(t) (paper Fig. 4)",
    "control": "u(t) (paper Fig. 8)",
    "nominal_vs_disturbed": "the first member with the run's disturbance and without any",
}


def _figure_text(stem: str) -> str:
    if stem.startswith("state_"):
        return f"{fg.pretty(stem.removeprefix('state_'))} and its rate (paper Figs. 5-7)"
    if stem.startswith("gain_set_"):
        return f"gain set `{stem.removeprefix('gain_set_')}` beside the first member"
    return FIGURE_TEXT.get(stem, "")


def write_markdown(
    run: Run,
    members: pd.DataFrame,
    tuned: list[Response],
    nominal: list[Response],
    gs: Response | None,
    files: list[Path],
) -> str:
    """The text of report.md."""
    objectives = run.objectives
    out = [_header(run), ""]
    rows, note = _front_rows(run)
    h = hypervolume_history(run)
    out += [
        f"## {_front_heading(run)}",
        "",
        f"Feasible in the final population: {int(h['feasible'].iloc[-1])} of "
        f"{int(h['size'].iloc[-1])}. {_fronts_text(run, h)} "
        "ITAE in rad·s² (angles) or m·s² (cart), itau in N·s², umax in N, tv_u in N, "
        "settling_time in s.",
        "",
    ]
    cols = ["mark", *objectives, "itau", "umax", "tv_u", "settling_time"]
    out += [md_table(rows[cols], "row"), ""]
    if note:
        out += [note, ""]
    out += ["## Chosen members", "", "Gains:", ""]
    out += [_gains_table(run, members), ""]
    out += [
        f"Re-simulated ({run.config.execution.engine} engine, scenario {tuned[0].scenario}): "
        f"`{tuned[0].name}` also "
        "without disturbance. zero_dyn_max_re (1/s) is the largest real part of the linearised "
        "closed loop's remaining dynamics (on s = 0 for a sliding-mode law; > 0: unstable).",
        "",
        md_table(_metrics_table(tuned + nominal, objectives), "member"),
        "",
    ]
    unstable = [r for r in tuned if float(r.metrics["zero_dyn_max_re"]) > 0]
    if unstable:
        worst = max(float(r.metrics["zero_dyn_max_re"]) for r in unstable)
        out += [
            f"{', '.join(f'`{r.name}`' for r in unstable)}: zero_dyn_max_re > 0 (up to "
            f"{worst:.3g} 1/s), so near the equilibrium their linearised loop drifts away slowly; "
            f"over T = {run.config.scenario.t_final:g} s they survive, but a longer horizon may "
            "not (compare settling_time and final_error).",
            "",
        ]
    if gs is not None:
        first = tuned[0]
        out += [f"## Gain set `{gs.name}` beside `{first.name}`", ""]
        out += _gain_set_text(gs, first) + [""]
        both = pd.DataFrame([gs.gains, first.gains], index=[gs.name, first.name])
        out += [md_table(both, "gains"), ""]
        out += [md_table(_metrics_table([gs, first], objectives), "outcome"), ""]
    out += _status_lines(run, tuned + nominal + ([gs] if gs is not None else []))
    out += ["", "## Figures", ""]
    out += [f"- [{f.name}]({f.name}): {_figure_text(f.stem)}" for f in files]
    return "\n".join(out) + "\n"


def _status_lines(run: Run, responses: list[Response]) -> list[str]:
    pop = run.final_population
    counts = pop["status"].value_counts()
    gen = int(pop["generation"].iloc[0])
    effort = int((~pop["feasible"] & (pop["status"] == "ok")).sum())
    shown = ", ".join(f"{name} {int(counts[name])}" for name in st.NAMES if name in counts)
    lines = [
        "## Statuses",
        "",
        f"Final population (generation {gen}, {len(pop)} individuals): {shown}; "
        f"{int(pop['feasible'].sum())} feasible, {effort} survived but exceeded an effort bound.",
        "",
    ]
    for name in st.NAMES:
        who = [r.name for r in responses if r.status == name and name != "ok"]
        if name in counts or who:
            extra = f" (here: {', '.join(f'`{w}`' for w in dict.fromkeys(who))})" if who else ""
            lines.append(f"- `{name}`: {st.MEANINGS[name]}{extra}")
    return lines


def _response_figures(run: Run, responses: list[Response], out: Path, files: list[Path]) -> None:
    """The paper's Figs. 3-8 for ``responses``: s and v̂ where the law has them, states, u."""
    series = responses[0].series
    if "s" in series:
        save_png(fg.sliding_surface(responses), out / "sliding_surface.png", files)
    if "vhat" in series:
        save_png(fg.adaptive_parameter(responses), out / "adaptive_parameter.png", files)
    for c in run.plant.coordinate_names:
        save_png(fg.state(responses, c), out / f"state_{c}.png", files)
    save_png(fg.control(responses), out / "control.png", files)


def failing_advice(sampling: str) -> str:
    """What to try when candidates fail, for a search that samples its start by ``sampling``."""
    seeds = (
        'use `algorithm.sampling = "linearised"` (it seeds the population with stabilising '
        "linear designs), "
        if sampling != "linearised"
        else ""
    )
    return seeds + "more generations, or check `scenario.x0` and `scenario.limits`"


# What to try when a constraint binds: the config keys that relax it, or the search's
# (g_stability's: failing_advice).
ADVICE = {
    "g_stability": "candidates fail before T",
    "g_itau": "the effort bound binds: raise `constraints.itau_max`, or search longer",
    "g_umax": "the peak-input bound binds: raise `constraints.umax_max`, or search longer",
    "g_final": "the state is not inside `constraints.final_error_max` at T: search longer, or "
    "raise the bound",
    "g_settle": "the state strays outside `scenario.settle_band` after "
    "`constraints.settling_time_max`: search longer (`algorithm.generations`), give a longer "
    "horizon (`scenario.t_final`), or widen the band or the deadline",
    "g_zero": "the linearised closed loop is not stable with `constraints.zero_dynamics_margin`: "
    'lower the margin, or use `algorithm.sampling = "linearised"`',
}
CONSTRAINT_TEXT = {
    "g_stability": "survive every scenario",
    "g_itau": "itau ≤ itau_max",
    "g_umax": "umax ≤ umax_max",
    "g_final": "final_error ≤ final_error_max",
    "g_settle": "settled in the band after the deadline",
    "g_zero": "zero_dyn_max_re ≤ −margin",
}


def binding_constraints(run: Run) -> pd.DataFrame:
    """Per constraint of the final population: how many violate it, and the least violation.

    Index: the constraint columns (``g_itau`` ...); columns ``violated`` (count
    of individuals with g > 0), ``survivors violating`` (among those that
    survived every scenario) and ``least-violating member`` (its g).  Sorted
    with the constraint that binds the least-violating member first.
    """
    pop = run.final_population
    g_cols = [c for c in pop.columns if c.startswith("g_")]
    best = run.least_violating(1).iloc[0]
    ok = pop["status"] == "ok"
    rows = {
        c: {
            "meaning": CONSTRAINT_TEXT.get(c, c),
            "violated": int((pop[c] > 0).sum()),
            "survivors violating": int(((pop[c] > 0) & ok).sum()),
            "least-violating member": float(best[c]),
        }
        for c in g_cols
    }
    frame = pd.DataFrame(rows).T
    return frame.sort_values("least-violating member", ascending=False, kind="stable")


def failed_markdown(run: Run, members: pd.DataFrame, tuned: list[Response], files) -> str:
    """The text of report.md for a run that found no feasible design."""
    a = run.config.algorithm
    done = int(run.manifest.get("generations_done", 0))
    history = run.history
    first_cv = float(history.loc[history["generation"] == 0, "cv"].min())
    binding = binding_constraints(run)
    worst = str(binding.index[0])
    pop = run.final_population
    failed = float((pop["status"] != "ok").mean())
    failing = failing_advice(a.sampling)
    more = ""
    if failed > 0.5 and worst != "g_stability":
        more = f" {failed:.0%} of the final population fails a scenario: {failing}."
    advice = ADVICE.get(worst, "search longer")
    if worst == "g_stability":
        advice += f": {failing}"
    out = [_header(run), ""]
    out += [
        "## No design met the constraints",
        "",
        f"In {done + 1} generations of {a.population} (generations 0..{done}), no candidate "
        f"met every constraint: the Pareto set is empty. The final population has "
        f"{int((pop['status'] == 'ok').sum())} of {len(pop)} individuals surviving every "
        f"scenario; its least total violation is cv = {float(pop['cv'].min()):.4g} "
        f"(generation 0: {first_cv:.4g}; cv < 1 means it survived).",
        "",
        f"**What binds:** `{worst}` ({CONSTRAINT_TEXT.get(worst, worst)}), the largest "
        "violation of the least-violating member. Per constraint, in the final population:",
        "",
        md_table(binding, "constraint"),
        "",
        f"**What to try next:** {advice}.{more} This run searched "
        f"{done} generation{'' if done == 1 else 's'} of {a.population}; "
        "`configs/quick.toml` searches 100 of 100 and finds feasible designs on the DIPC.",
        "",
        "## The least-violating members, re-simulated",
        "",
        "Gains:",
        "",
    ]
    out += [_gains_table(run, members), ""]
    out += [
        f"Re-simulated ({run.config.execution.engine} engine, scenario {tuned[0].scenario}). "
        "zero_dyn_max_re (1/s): the largest real part of the linearised closed loop's "
        "remaining dynamics (> 0: unstable).",
        "",
        md_table(_metrics_table(tuned, run.objectives), "member"),
        "",
    ]
    out += _status_lines(run, tuned)
    out += ["", "## Figures", ""]
    out += [f"- [{f.name}]({f.name}): {_figure_text(f.stem)}" for f in files]
    return "\n".join(out) + "\n"


def make_failed_report(run: Run, scenario: int = 0, out: Path | None = None) -> list[Path]:
    """The report of a run without a feasible design: what came closest, and why not."""
    members = run.least_violating()
    tuned = replay(run, members[run.gain_names], scenario=scenario)
    out = out or run.path / "report"
    clear_outputs(out, "report.md")
    files: list[Path] = []
    save_png(fg.convergence(run), out / "convergence.png", files)
    save_png(fg.statuses(run), out / "statuses.png", files)
    _response_figures(run, tuned, out, files)
    md = out / "report.md"
    write_text(md, failed_markdown(run, members, tuned, files))
    return [*files, md]


def make_report(
    run: Run,
    picks: list[str],
    gain_set: str | None = None,
    scenario: int = 0,
    out: Path | None = None,
) -> list[Path]:
    """Write the figures and report.md of ``run``; returns the files written.

    A run that found no feasible design gets :func:`make_failed_report`
    (``picks`` and ``gain_set`` do not apply).
    """
    if not run.has_front:
        return make_failed_report(run, scenario, out)
    members = run.members(picks)
    names = run.gain_names
    if gain_set is None and DEFAULT_GAIN_SET in run.config.family_gain_sets():
        gain_set = DEFAULT_GAIN_SET
    gs_table = run.gain_set(gain_set) if gain_set else None
    table = members[names]
    if gs_table is not None:
        table = pd.concat([table, gs_table])
    responses = replay(run, table, scenario=scenario)
    tuned = responses[: len(members)]
    gs = responses[len(members)] if gs_table is not None else None
    nominal = replay(run, members[names].iloc[:1], overrides=NOMINAL, scenario=scenario)

    out = out or run.path / "report"
    clear_outputs(out, "report.md")
    files: list[Path] = []
    if len(run.objectives) == 3:
        save_png(fg.front_3d(run), out / "front_3d.png", files)
    if len(run.objectives) >= 2:
        save_png(fg.front_pairs(run), out / "front_pairs.png", files)
    save_png(fg.convergence(run), out / "convergence.png", files)
    save_png(fg.statuses(run), out / "statuses.png", files)
    save_png(fg.gains_parallel(run, gain_sets=gs_table), out / "gains_parallel.png", files)
    _response_figures(run, tuned, out, files)
    save_png(
        fg.overview([tuned[0], nominal[0]], title="With and without disturbance"),
        out / "nominal_vs_disturbed.png",
        files,
    )
    if gs is not None:
        save_png(
            fg.side_by_side([tuned[0], gs], title=f"Tuned vs gain set {gs.name}"),
            out / f"gain_set_{gs.name}.png",
            files,
        )
    md = out / "report.md"
    write_text(md, write_markdown(run, members, tuned, nominal, gs, files))
    return [*files, md]

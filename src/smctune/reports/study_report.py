"""The report of a study (``tune study``): hypervolumes of every setting over seeds, and tests.

Every run of the study is measured against ONE hypervolume reference: one
decade beyond the worst feasible objective value of every individual of every
generation of every run (log10 objective space, as
:func:`smctune.analysis.runs.run_reference` for one run), so hypervolumes of
different settings, seeds and generations compare.  Writes into
``STUDY_DIR/report/``:

- ``study.md``: the command, the reference, one row per setting (seeds,
  feasible runs, generations, median and quartiles of the final
  hypervolume) and a Mann–Whitney test with effect sizes between every pair
  of settings (:mod:`smctune.workflows.study_stats`);
- ``study.png``: hypervolume against generation per setting (median and
  interquartile band over seeds) and the final values per setting;
- ``study.csv``: one row per run with its final values.

A run that never found a feasible design has hypervolume 0 in every
generation.  Where :func:`~smctune.analysis.runs.hypervolume_history` also
gives the hypervolume of the best front over the whole run so far
(:data:`BEST`), it is reported beside that of the population's front.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from smctune.io import write_text
from smctune.reports import study_figures
from smctune.reports.helpers import clear_outputs, md_table, save_png
from smctune.reports.study_measures import (
    MEASURE_SHORT,
    MEASURE_TEXT,
    StudyMeasures,
    measure_study,
)
from smctune.workflows.study import Study
from smctune.workflows.study_stats import pairwise_tests

OUT = "report"


def _generations_text(values: Sequence[int]) -> str:
    lo, hi = min(values), max(values)
    return f"{lo}" if lo == hi else f"{lo}–{hi}"


def setting_table(m: StudyMeasures) -> pd.DataFrame:
    """One row per setting: seeds, feasible runs, generations, median/Q1/Q3 of each measure."""
    rows = {}
    for name in m.setting_names:
        f = m.finals[m.finals["setting"] == name]
        row = {
            "seeds": ", ".join(map(str, f["seed"])),
            "feasible runs": f"{int(f['feasible'].sum())} of {len(f)}",
            "generations": _generations_text(f["generations"].tolist()),
        }
        for measure in m.measures:
            q1, median, q3 = np.percentile(f[measure].to_numpy(float), [25, 50, 75])
            short = MEASURE_SHORT[measure]
            row |= {f"{short} median": median, f"{short} Q1": q1, f"{short} Q3": q3}
        rows[name] = row
    return pd.DataFrame(rows).T


def reference_text(m: StudyMeasures) -> str:
    """The reference in words: each objective's bound in its own value and in log10."""
    if m.reference is None:
        return "none: no run of the study ever had a feasible design, so every hypervolume is 0"
    parts = [
        f"`{o}` {10**r:.4g} (log10 {r:.4f})" for o, r in zip(m.objectives, m.reference, strict=True)
    ]
    return ", ".join(parts)


def _setting_lines(m: StudyMeasures) -> list[str]:
    spec = m.study.spec
    cfg = m.runs[0][1].config
    a = cfg.algorithm
    lines = [
        f"Config `{spec['config']}`"
        + (f" with {', '.join(f'`--set {s}`' for s in spec['sets'])}" if spec["sets"] else "")
        + f": plant `{cfg.plant.name}`, population {a.population}, objectives "
        + ", ".join(f"`{o}`" for o in m.objectives)
        + ".",
        f"{len(spec['seeds'])} seed{'s' if len(spec['seeds']) > 1 else ''} per setting: "
        "`algorithm.seed` = "
        f"{', '.join(map(str, spec['seeds']))}.",
    ]
    if spec["vary"]:
        varied = "; ".join(f"`{a.key}` = {', '.join(a.texts)}" for a in m.study.axes)
        lines.append(f"Varied (every combination is a setting): {varied}.")
    else:
        lines.append("Nothing varied: one setting, `base`.")
    return lines


def _infeasible_lines(m: StudyMeasures) -> list[str]:
    lines = []
    for name in m.setting_names:
        f = m.finals[m.finals["setting"] == name]
        if not f["feasible"].any():
            lines.append(
                f"- **{name}: no run found a feasible design**; its hypervolume is 0 in every run."
            )
        elif not f["feasible"].all():
            lost = ", ".join(map(str, f.loc[~f["feasible"], "seed"]))
            lines.append(f"- {name}: no feasible design with seed {lost} (hypervolume 0).")
    return lines


def _test_sections(m: StudyMeasures) -> list[str]:

    if len(m.setting_names) < 2:
        return ["One setting: nothing to test.", ""]
    text = []
    for measure in m.measures:
        table = pairwise_tests(m.samples(measure)).drop(columns=["A", "B"])
        holm = " and Holm's correction over the pairs" if "p Holm" in table else ""
        text += [
            f"### Final hypervolume of {MEASURE_TEXT[measure]}",
            "",
            f"Two-sided Mann–Whitney rank-sum test per pair{holm}; U is A's statistic; A12 = "
            "P(A > B) + P(A = B)/2 over pairs of runs (0.5: no difference; above: A's "
            "hypervolumes tend to be larger, i.e. better); rank-biserial = 2 A12 − 1.",
            "",
            md_table(table, "A vs B"),
            "",
        ]
    return text


FILE_TEXT = {
    "study.png": "hypervolume against generation per setting (median line, interquartile band "
    "over seeds) and the final values (box and one dot per run)",
    "study.csv": "one row per run: setting, seed, run folder, last generation, whether its "
    "final population is feasible, front size and final hypervolume(s)",
}


def write_study_report(
    study: Study, out: Path | None = None, measures: StudyMeasures | None = None
) -> list[Path]:
    """Write study.md, study.png and study.csv of the study (measured here unless
    ``measures`` is given); returns the files.
    """
    m = measure_study(study) if measures is None else measures
    out = study.path / OUT if out is None else Path(out)
    clear_outputs(out, "study.md")
    files: list[Path] = []
    save_png(study_figures.study_figure(m), out / "study.png", files)
    csv = out / "study.csv"
    write_text(csv, m.finals.to_csv(index=False, float_format="%.17g"))
    files.append(csv)
    dims = len(m.objectives)
    text = [
        f"# Study {study.id}",
        "",
        "```",
        study.command(),
        "```",
        "",
        *_setting_lines(m),
        "",
        "## Hypervolume reference",
        "",
        "One reference for every run, seed and generation of the study: one decade beyond the "
        "worst feasible value of each objective over every individual of every run, in log10 "
        f"objective space; {reference_text(m)}. Hypervolumes are in log10 objective space "
        f"(decades^{dims}); larger is better.",
        "",
        "## Settings",
        "",
        "Per setting, over its seeds: the median and quartiles (Q1, Q3) of the hypervolume of "
        + " and of ".join(MEASURE_TEXT[x] for x in m.measures)
        + " at the last generation, and how many runs end with a feasible design.",
        "",
        md_table(setting_table(m), "setting"),
        "",
        *_infeasible_lines(m),
        "",
        "## Pairwise tests",
        "",
        *_test_sections(m),
        "## Files",
        "",
        *(f"- [{f.name}]({f.name}): {FILE_TEXT[f.name]}" for f in files),
    ]
    md = out / "study.md"
    write_text(md, "\n".join(text) + "\n")
    return [*files, md]

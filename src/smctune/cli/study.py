"""``tune study CONFIG --seeds N [--vary KEY=v1,v2 ...]``: runs over seeds and settings, compared.

``tune study --report STUDY_DIR`` writes the report of an existing study
again.  The work is :mod:`smctune.workflows.study`'s (running, resuming) and
:mod:`smctune.reports.study_report`'s (hypervolumes and tests).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from smctune.cli import Parser
from smctune.errors import BackendLost, UserError
from smctune.tuning.progress import Progress
from smctune.workflows.study import open_study, prepare_study, run_study

RUN_OPTIONS = ("seeds", "set", "vary", "run_id", "generations")


def parser() -> argparse.ArgumentParser:
    """The ``tune study`` command line."""
    p = Parser(
        prog="tune study",
        description="Search one config with N seeds for every setting of the --vary values, "
        "then compare the settings by hypervolume (report in STUDY_DIR/report/).",
    )
    p.add_argument("config", nargs="?", metavar="CONFIG", help="TOML config of every run")
    p.add_argument(
        "--seeds",
        type=int,
        metavar="N",
        help="runs per setting, with algorithm.seed = S..S+N-1 (S: the config's)",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a config key in every run, as for tune --config",
    )
    p.add_argument(
        "--vary",
        action="append",
        default=[],
        metavar="KEY=v1,v2,...",
        help="one setting per value (values read as --set values); given more "
        "than once, every combination",
    )
    p.add_argument(
        "--run-id",
        help="name of the study directory (default: time stamp); "
        "the same id again continues the study",
    )
    p.add_argument("--generations", type=int, metavar="G", help="every run to G generations")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.add_argument(
        "--data",
        metavar="DIR",
        help="also write the raw rows that docs tables are made from into DIR (docs/data/...)",
    )
    p.add_argument(
        "--report",
        metavar="STUDY_DIR",
        help="only write the report of an existing study (into STUDY_DIR/report/)",
    )
    return p


def main(argv: list[str]) -> int:
    """Run (or continue) a study and write its report, or only the report."""
    args = parser().parse_args(argv)
    if args.report is not None:
        given = [
            f"--{o.replace('_', '-')}" for o in RUN_OPTIONS if getattr(args, o) not in (None, [])
        ]
        if args.config is not None or given:
            extra = args.config if args.config is not None else given[0]
            raise UserError(f"tune study: --report takes only STUDY_DIR (got {extra} too)")
        return _report(open_study(args.report), args.quiet, args.data)
    if args.config is None:
        raise UserError("tune study: give CONFIG and --seeds N (or --report STUDY_DIR)")
    if args.seeds is None:
        raise UserError("tune study: --seeds N is required")
    study = prepare_study(
        args.config,
        args.seeds,
        sets=args.set,
        vary=args.vary,
        run_id=args.run_id,
        generations=args.generations,
    )
    total = len(study.runs)

    def progress(index, item, state):
        if not args.quiet:
            what = {"missing": "starting", "unfinished": "resuming", "complete": "complete"}
            print(
                f"study {study.id}: run {index + 1}/{total} {item.folder}: {what[state]}",
                file=sys.stderr,
                flush=True,
            )
        return Progress(quiet=args.quiet)

    try:
        run_study(study, progress)
    except (KeyboardInterrupt, BackendLost) as stop:
        why = "interrupted" if isinstance(stop, KeyboardInterrupt) else f"stopped: {stop}"
        print(
            f"\ntune study: {why}; complete runs and committed generations stay; continue "
            f"with: {study.command()}",
            file=sys.stderr,
        )
        return 130 if isinstance(stop, KeyboardInterrupt) else stop.exit_code
    return _report(study, args.quiet, args.data)


def _report(study, quiet: bool, data: str | None) -> int:
    from smctune.reports.doc_tables import write_study_rows
    from smctune.reports.study_measures import measure_study
    from smctune.reports.study_report import write_study_report

    measures = measure_study(study)
    files = write_study_report(study, measures=measures)
    rows = write_study_rows(Path(data), measures) if data is not None else []
    if not quiet:
        print(f"study {study.id}: {len(study.runs)} runs; report in {files[-1].parent}:")
        for f in files:
            print(f"  {f.name}")
        if rows:
            print(f"rows for docs tables in {rows[0].parent}")
    return 0

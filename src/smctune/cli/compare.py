"""``tune compare RUN_A RUN_B ...``: runs of several control families side by side."""

from __future__ import annotations

import time
from pathlib import Path

from smctune.analysis.compare import write_comparison
from smctune.analysis.runs import Run
from smctune.cli import Parser


def main(argv: list[str]) -> int:
    """Write compare.md and its figures for the given runs."""
    p = Parser(prog="tune compare", description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+", metavar="RUN_DIR", help="two or more run directories")
    p.add_argument("--out", default="comparison", help="output folder (default: ./comparison)")
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    runs = [Run(path) for path in args.runs]
    files = write_comparison(runs, Path(args.out))
    print(f"wrote {len(files)} files to {args.out} in {time.perf_counter() - t0:.1f} s:")
    for f in files:
        print(f"  {f}")
    return 0

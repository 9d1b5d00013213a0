"""The ZDT/DTLZ table of docs/algorithm.md: IGD of ``make_algorithm`` on pymoo's problems.

``python -m smctune.analysis.benchmarks [--seeds 5] [--settings a,b]`` prints one
markdown row per setting: the IGD range over the seeds against the true front
pymoo ships, and its range as a multiple of pymoo's stock ``NSGA2`` on the same
seed, with the version that made it (P = 100, 200 generations).
"""

from __future__ import annotations

import argparse
import subprocess
from pathlib import Path

P, GENERATIONS = 100, 200
PROBLEMS = ("zdt1", "zdt2", "dtlz2")
SETTINGS = {
    "`nsga2`": {"variant": "nsga2"},
    "`gamultiobj`, `sbx-pm`, Pareto fraction 0.45": {},
    "`gamultiobj`, `sbx-pm`, Pareto fraction 1": {"pareto_fraction": 1.0},
    "`gamultiobj`, `matlab`": {"operators": "matlab"},
    "`gamultiobj`, `matlab-scaled`": {"operators": "matlab-scaled"},
}


def version() -> str:
    """``git describe`` of the source tree, else the installed package's version."""
    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(
            ["git", "describe", "--always", "--dirty", "--tags"],
            cwd=here,
            capture_output=True,
            text=True,
            check=True,
        )
        return out.stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        from importlib.metadata import version as package_version

        return package_version("smctune")


def igd(problem_name: str, settings: dict | None, seed: int) -> float:
    """IGD of one run: ``settings`` for AlgorithmConfig, None for pymoo's stock NSGA2."""
    from pymoo.algorithms.moo.nsga2 import NSGA2
    from pymoo.indicators.igd import IGD
    from pymoo.optimize import minimize
    from pymoo.problems import get_problem

    from smctune.config import AlgorithmConfig
    from smctune.tuning import make_algorithm

    problem = get_problem(problem_name)
    if settings is None:
        algorithm = NSGA2(pop_size=P)
    else:
        a = AlgorithmConfig(population=P, **settings)
        algorithm = make_algorithm(a, n_var=problem.n_var)
    result = minimize(problem, algorithm, ("n_gen", GENERATIONS), seed=seed)
    return float(IGD(problem.pareto_front()).do(result.F))


def cell(values: list[float], stock: list[float]) -> str:
    """``min–max (ratio min–max×)`` of IGDs against the stock ones, seed by seed."""
    ratios = [v / s for v, s in zip(values, stock, strict=True)]
    if all(v == s for v, s in zip(values, stock, strict=True)):
        return "identical to stock"
    return f"{min(values):.2g}–{max(values):.2g} ({min(ratios):.2g}–{max(ratios):.2g}×)"


def table(seeds: int, names: list[str]) -> str:
    """The markdown table (header, stock row, one row per setting named in ``names``)."""
    seed_list = range(1, seeds + 1)
    stock = {p: [igd(p, None, s) for s in seed_list] for p in PROBLEMS}
    lines = [
        f"| P = {P}, {GENERATIONS} generations, seeds 1–{seeds} | ZDT1 | ZDT2 | DTLZ2 |",
        "|---|---|---|---|",
        "| stock NSGA-II | "
        + " | ".join(f"{min(v):.2g}–{max(v):.2g}" for v in stock.values())
        + " |",
    ]
    for name in names:
        runs = {p: [igd(p, SETTINGS[name], s) for s in seed_list] for p in PROBLEMS}
        lines.append(f"| {name} | " + " | ".join(cell(runs[p], stock[p]) for p in PROBLEMS) + " |")
    from smctune.config import SEARCH_VERSION

    lines.append(f"\nMade by smctune {version()}, search version {SEARCH_VERSION}.")
    return "\n".join(lines)


def main(argv=None) -> None:
    """Print the table (``--seeds``, ``--settings`` names separated by ``;``)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--settings", default="", help="names, separated by ;")
    args = parser.parse_args(argv)
    names = [n for n in SETTINGS if not args.settings or n in args.settings.split(";")]
    print(table(args.seeds, names))


if __name__ == "__main__":
    main()

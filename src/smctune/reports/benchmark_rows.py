"""The raw rows of docs/algorithm.md's benchmark table (``make algorithm-tables``).

``python -m smctune.reports.benchmark_rows --data DIR [--seeds 5]`` runs pymoo's
stock ``NSGA2`` and every setting of :data:`smctune.analysis.benchmarks.SETTINGS`
on each of its problems (P = 100, 200 generations, seeds 1..N) and writes the
group ``DIR`` (:mod:`smctune.reports.doc_tables`): ``igd.csv``, one row per
problem, setting and seed with the IGD against the true front pymoo ships, and
``runs.csv``, each setting with its resolved ``AlgorithmConfig`` as JSON, which
the results digest covers.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pandas as pd

from smctune.analysis.benchmarks import PROBLEMS, SETTINGS, P, igd
from smctune.config import AlgorithmConfig
from smctune.reports.doc_tables import STOCK, write_table_data


def rows(seeds: int) -> dict[str, pd.DataFrame]:
    """The group's frames: ``igd`` (problem, setting, seed, igd) and ``runs`` (setting,
    algorithm), stock NSGA-II first.
    """
    settings = {STOCK: None, **SETTINGS}
    igds = [
        {"problem": problem, "setting": name, "seed": seed, "igd": igd(problem, chosen, seed)}
        for name, chosen in settings.items()
        for problem in PROBLEMS
        for seed in range(1, seeds + 1)
    ]
    algorithms = [
        json.dumps({"pymoo": f"NSGA2(pop_size={P})"})
        if chosen is None
        else AlgorithmConfig(population=P, **chosen).model_dump_json()
        for chosen in settings.values()
    ]
    runs = pd.DataFrame({"setting": list(settings), "algorithm": algorithms})
    return {"runs": runs, "igd": pd.DataFrame(igds)}


def main(argv: list[str] | None = None) -> None:
    """Run the benchmark and write its group."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", required=True, type=Path, help="the group's folder")
    parser.add_argument("--seeds", type=int, default=5)
    args = parser.parse_args(argv)
    for path in write_table_data(args.data, rows(args.seeds)):
        print(f"wrote {path}")


if __name__ == "__main__":
    main()

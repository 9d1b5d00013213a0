"""The generation loop: ask, evaluate, tell, archive, checkpoint.

Generation 0 is the initial population; a run to G generations evaluates
G + 1 populations and writes gen_000000 .. gen_G.  A generation is committed
when its file is on disk; the checkpoint follows it.  A resume restarts from
the newest intact checkpoint and rewrites any later generation files, which
come out byte-identical because every draw comes from the checkpointed
random state.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass

import numpy as np
from pymoo.termination.max_gen import MaximumGenerationTermination

from smctune.archive import checkpoint as ckpt_mod
from smctune.archive import integrity
from smctune.archive.frames import attach_results, generation_frame
from smctune.archive.rundir import RunDir, now
from smctune.config import Config
from smctune.evaluation import Setup
from smctune.io import parquet_bytes, write_parquet
from smctune.tuning.algorithm import make_algorithm
from smctune.tuning.front import hypervolume, non_dominated, pareto_frame, reference_point
from smctune.tuning.problem import TuningProblem
from smctune.tuning.progress import describe


@dataclass
class Timings:
    """Wall time (s) spent per activity, summed over generations."""

    simulate: float = 0.0
    pymoo: float = 0.0
    archive: float = 0.0
    checkpoint: float = 0.0
    generations: int = 0

    def as_dict(self) -> dict:
        """Totals and per-generation means."""
        n = max(self.generations, 1)
        keys = ("simulate", "pymoo", "archive", "checkpoint")
        return {"generations": self.generations} | {
            f"{k}_s_per_gen": getattr(self, k) / n for k in keys
        }


def make_problem(cfg: Config, setup: Setup, evaluator=None) -> TuningProblem:
    """The pymoo problem of ``cfg``."""
    c = cfg.constraints
    limits = {
        "itau": c.itau_max,
        "umax": c.umax_max,
        "final_error": c.final_error_max,
        "zero_dynamics_margin": c.zero_dynamics_margin,
    }
    return TuningProblem(setup, cfg.bounds(), limits, evaluator)


def generation_stats(frame, objectives, hv_ref) -> dict:
    """Feasible count, hypervolume and best objective values of a generation frame."""
    feas = frame[frame["feasible"]]
    F = feas[objectives].to_numpy(dtype=float)
    front = F[non_dominated(F)] if len(F) else F
    return {
        "size": len(frame),
        "feasible": len(feas),
        "hv": hypervolume(front, hv_ref) if hv_ref is not None and len(front) else 0.0,
        "best": {name: (float(feas[name].min()) if len(feas) else None) for name in objectives},
    }


def run_generations(
    cfg: Config,
    setup: Setup,
    run: RunDir,
    target: int,
    progress,
    evaluator=None,
    timings: Timings | None = None,
) -> dict:
    """Advance the run in ``run`` to generation ``target``; returns the final stats.

    Raises KeyboardInterrupt through, after everything complete is committed.
    """
    timings = timings or Timings()
    problem = make_problem(cfg, setup, evaluator)
    state, notes = integrity.recover(run)
    for note in notes:
        run.log(f"repair: {note}")
        print(f"tune: {run.path}: {note}", file=sys.stderr)
    integrity.keep_sums(run, state.generation if state else -1)
    if state is None:
        algorithm = make_algorithm(cfg, setup.plant)
        algorithm.setup(
            problem,
            termination=MaximumGenerationTermination(np.iinfo(np.int32).max),
            seed=cfg.algorithm.seed,
            verbose=False,
        )
        state = ckpt_mod.Checkpoint(generation=-1, algorithm=algorithm)
    else:
        state.algorithm.problem = problem
    algorithm = state.algorithm
    objectives = list(setup.objectives)
    last_ckpt = time.monotonic()
    stats = None
    gen = state.generation + 1
    while gen <= target:
        t0 = time.perf_counter()
        pop = algorithm.ask()
        t1 = time.perf_counter()
        algorithm.evaluator.eval(problem, pop)
        attach_results(pop, problem.last_results, gen)
        t2 = time.perf_counter()
        algorithm.tell(infills=pop)
        t3 = time.perf_counter()
        frame = generation_frame(algorithm.pop, gen, setup.gain_names, setup.candidate_columns)
        data = parquet_bytes(frame)
        run.write_generation(gen, data)
        integrity.record(run, gen, data)
        if state.hv_ref is None and frame["feasible"].any():
            feas = frame.loc[frame["feasible"], objectives].to_numpy(dtype=float)
            state.hv_ref = reference_point(feas)
        stats = generation_stats(frame, objectives, state.hv_ref)
        t4 = time.perf_counter()
        state.generation = gen
        due = time.monotonic() - last_ckpt >= cfg.archive.checkpoint_seconds
        if due or gen == target:
            ckpt_mod.save(run, state)
            last_ckpt = time.monotonic()
        t5 = time.perf_counter()
        timings.pymoo += (t1 - t0) + (t3 - t2)
        timings.simulate += t2 - t1
        timings.archive += t4 - t3
        timings.checkpoint += t5 - t4
        timings.generations += 1
        run.log(f"gen {gen} {describe(stats, objectives)}")
        progress.update(gen, stats)
        gen += 1
    if stats is None:  # nothing to do: the run was already at target
        frame = read_generation(run, target)
        stats = generation_stats(frame, objectives, state.hv_ref)
    write_parquet(pareto_frame(frame, objectives), run.pareto_path)
    return stats


def read_generation(run: RunDir, gen: int):
    """A committed generation file as a frame."""
    import pandas as pd

    return pd.read_parquet(run.generation_path(gen))


__all__ = ["Timings", "run_generations", "make_problem", "now"]

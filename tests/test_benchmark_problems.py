"""make_algorithm on pymoo's own benchmark problems: IGD against pymoo's stock NSGA-II.

Budget: P = 100, 200 generations, seed 1, for every algorithm.  The margins
(docs/algorithm.md, "On pymoo's benchmark problems", seeds 1-5 measured):

- ``nsga2`` is pymoo's NSGA-II with its defaults: the same run, to the bit.
- ``gamultiobj`` with Table 1's Pareto fraction keeps at most ceil(0.45 P) = 45
  members on its first front, where NSGA-II keeps up to 100.  The IGD of an
  evenly spread front falls as 1 / (its size), so about 100/45 = 2.2 times
  the stock IGD is expected; measured 2.0-2.4 (ZDT1, ZDT2), 1.2-1.7 (DTLZ2).
  Margin: 3.
- ``gamultiobj`` with ``pareto_fraction = 1`` has no cap: measured 0.94-1.46
  times the stock IGD on 14 of the 15 runs, 2.56 on one ZDT2 run that lost a
  part of its front (1.0 at seed 1 on all three).  Margin: 2.
- ``operators = "matlab"`` (intermediate crossover, adaptive feasible mutation
  in absolute units) barely moves the ZDT fronts in 200 generations: at seed 1,
  with one crossover factor per child, 0.90 (ZDT1), 0.76 (ZDT2) and 0.66
  (DTLZ2) of the initial population's IGD.  The test asserts that the front
  moves towards the true one, to at most 0.95 of it, with the default crossover
  (a factor per variable, MATLAB's default Ratio).
"""

import pytest
from pymoo.algorithms.moo.nsga2 import NSGA2
from pymoo.indicators.igd import IGD
from pymoo.optimize import minimize
from pymoo.problems import get_problem

from smctune.config import AlgorithmConfig
from smctune.tuning import make_algorithm

P, GENERATIONS, SEED = 100, 200, 1
PROBLEMS = ["zdt1", "zdt2", "dtlz2"]


def _igd(problem, algorithm, generations=GENERATIONS) -> float:
    result = minimize(problem, algorithm, ("n_gen", generations), seed=SEED)
    return float(IGD(problem.pareto_front()).do(result.F))


# `make test` runs every problem; the inner loop keeps zdt1 (each problem costs about 7 s).
@pytest.fixture(
    scope="module",
    params=[PROBLEMS[0], *(pytest.param(p, marks=pytest.mark.slow) for p in PROBLEMS[1:])],
)
def case(request):
    problem = get_problem(request.param)
    return problem, _igd(problem, NSGA2(pop_size=P))


def test_nsga2_variant_is_pymoos_nsga2(case):
    problem, stock = case
    assert _igd(problem, make_algorithm(AlgorithmConfig(population=P, variant="nsga2"))) == stock


@pytest.mark.parametrize(("fraction", "margin"), [(0.45, 3.0), (1.0, 2.0)])
def test_gamultiobj_reaches_the_stock_igd_within_its_margin(case, fraction, margin):
    problem, stock = case
    a = AlgorithmConfig(population=P, pareto_fraction=fraction)
    assert _igd(problem, make_algorithm(a, n_var=problem.n_var)) <= margin * stock


def test_matlab_operators_move_the_front_towards_the_true_one(case):
    problem, _ = case
    a = AlgorithmConfig(population=P, operators="matlab")
    start = _igd(problem, make_algorithm(a), generations=1)
    assert _igd(problem, make_algorithm(a)) <= 0.95 * start

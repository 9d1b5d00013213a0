"""Where candidates are simulated: this process, a local pool, or a Dask cluster.

Every backend returns exactly what :func:`smctune.evaluation.evaluate` returns
for the whole batch: each (candidate, scenario) element is simulated
independently and results are reassembled in candidate order, so the backend
and the chunking never change a single bit of the archive.
"""

from smctune.execution.backends import make_evaluator as make_evaluator

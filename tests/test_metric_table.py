"""Adding an effort metric is one row of ``objectives.EFFORT``: both engines and the names follow.

The test copies the package, adds one row (the largest |u| of the horizon's second half) to
the table's text and nothing else, and runs both engines from the copy in a fresh process:
the new column must be in ``metric_names`` and in both engines' results, equal between them
and to the same quantity read off the reference's recorded u.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from smctune import objectives as obj

ROOT = Path(__file__).resolve().parents[1]
NEW_ROW = '    Effort("late_umax", "np.maximum(acc, late * a1)"),  # test-only\n'

SCRIPT = """
import json, sys
import numpy as np
sys.path.insert(0, sys.argv[1])  # the tests' helpers
from conftest import scenarios_for, stabilising_asmc
from smctune import objectives as obj
from smctune.controllers import make_controller
from smctune.plants import PLANTS
from smctune.simulate import get_engine

plant = PLANTS["cartpole"]()
law = make_controller("asmc")
sc = scenarios_for(plant, "smooth", t_final=0.5, count=2)
base = stabilising_asmc(plant)
gains = np.array([base, np.r_[1.5 * base[: 2 * plant.n], base[2 * plant.n :]]])
ref = get_engine("reference")(plant, law, gains, sc, record=True)
com = get_engine("compiled")(plant, law, gains, sc)
N, dt = sc.n_steps, sc.dt
first = next(k for k in range(N) if k * dt >= obj.late_start(N, dt))
u = ref.trajectory["u"]  # (P, S, N + 1)
print(json.dumps({
    "names": obj.metric_names(plant.coordinate_names),
    "status": ref.status.tolist(),
    "status_compiled": com.status.tolist(),
    "reference": ref.metrics["late_umax"].tolist(),
    "compiled": com.metrics["late_umax"].tolist(),
    "from_u": np.abs(u[:, :, first + 1 :]).max(axis=-1).tolist(),
    "umax_ref": ref.metrics["umax"].tolist(),
    "umax_compiled": com.metrics["umax"].tolist(),
}))
"""


@pytest.mark.subprocess
def test_one_row_of_the_effort_table_is_a_new_metric_in_both_engines(tmp_path):
    # the package with one row added to the table, nothing else
    src = tmp_path / "src"
    shutil.copytree(ROOT / "src" / "smctune", src / "smctune")
    path = src / "smctune" / "objectives.py"
    text = path.read_text()
    head = "EFFORT = (\n"
    assert text.count(head) == 1
    path.write_text(text.replace(head, head + NEW_ROW))
    # the suite's cache: the plant's generated code is reused, the kernel (another key) is new
    env = os.environ | {"PYTHONPATH": str(src)}
    done = subprocess.run(
        [sys.executable, "-c", SCRIPT, str(ROOT / "tests")],
        env=env,
        capture_output=True,
        text=True,
        check=False,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    out = json.loads(done.stdout.splitlines()[-1])

    names = out["names"]
    # the table's first row, as added; every other column keeps its order after it
    assert names == [*names[:2], "late_umax", *obj.metric_names([])]
    assert out["status"] == out["status_compiled"] == [[0, 0], [0, 0]]  # all ok: u is whole
    assert out["reference"] == out["from_u"]
    np.testing.assert_allclose(out["compiled"], out["reference"], rtol=1e-12, atol=0)
    # every other row still feeds its own column: the rows are matched by name, not place
    np.testing.assert_allclose(out["umax_compiled"], out["umax_ref"], rtol=1e-12, atol=0)
    umax, late = np.array(out["umax_ref"]), np.array(out["reference"])
    assert (umax >= late).all() and (umax > late).any() and (late > 0).all()


def test_the_kernels_metric_rows_are_the_effort_table_then_the_result_rows():
    """The kernel's rows by name: the table's effort rows in its order, then what the
    settling time and the late peak are computed from (the driver reads rows by name)."""
    from smctune.simulate.compiled._layout import METRIC_ROWS, N_EFFORT_ROWS, N_METRICS_EXTRA

    assert METRIC_ROWS[:N_EFFORT_ROWS] == tuple(e.name for e in obj.EFFORT)
    assert METRIC_ROWS[N_EFFORT_ROWS:] == ("last_out", "late_peak")
    assert len(METRIC_ROWS) == N_METRICS_EXTRA == len(set(METRIC_ROWS))
    assert obj.EFFORT_METRICS == ("itau", "umax", "tv_u", "energy_u", "chatter_u", "udot_max")


def test_effort_step_is_the_tables_expressions_and_its_source_is_readable():
    """effort_step is written from the table; the kernel's cache key reads its source."""
    import inspect

    source = inspect.getsource(obj.effort_step)
    for i, effort in enumerate(obj.EFFORT):
        assert effort.update.replace("acc", f"acc[{i}]") in source
    acc = tuple(float(i + 1) for i in range(len(obj.EFFORT)))
    new = obj.effort_step(acc, 0.5, 1.0, 2.0, -1.0, 3.0, 0.5, 1.0, -7.0)
    # itau: 1 + 0.5 (1 * 1 + 2 * 3); umax: max(2, 1, 3); tv: 3 + 0.5 (the jump) + 4;
    # energy: 4 + 0.5 (1 + 9); late tv: 5 + 0.5 + 4; max |u'|: max(6, 7)
    assert new == (4.5, 3.0, 7.5, 9.0, 9.5, 7.0)
    # Without a jump the variation rows are acc + du to the bit, as before the jump existed.
    plain = obj.effort_step(acc, 0.5, 1.0, 2.0, -1.0, 3.0, 0.0, 1.0, -7.0)
    assert plain == (4.5, 3.0, 7.0, 9.0, 9.0, 7.0)

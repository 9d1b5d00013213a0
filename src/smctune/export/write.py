"""``tune export``: write a member's law as code (C99, Python) or JSON, with its README."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd

from smctune import io
from smctune.errors import UserError
from smctune.export import c, growth, python, readme, spec
from smctune.export.layout import stem
from smctune.export.member import Member, load_member
from smctune.export.program import build_program

LANGS = ("c", "python", "json")
PRECISIONS = ("double", "single")

_PROGRAMS: dict = {}  # the last few programs built in this process (sympy takes seconds)


def program_of(plant, controller, gains, options):
    """:func:`~smctune.export.program.build_program`, once per plant, family, gains and options
    in this process: exporting one member in several languages builds its law once.
    """
    gains = np.asarray(gains, float)
    key = (
        plant.name,
        tuple(sorted(plant.parameter_values().items())),
        controller.name,
        tuple(sorted(controller.options().items())),
        gains.tobytes(),
        replace(options, period_steps=0, delay=0),  # nor on the period and the delay
    )
    if key not in _PROGRAMS:
        if len(_PROGRAMS) >= 8:
            _PROGRAMS.pop(next(iter(_PROGRAMS)))
        _PROGRAMS[key] = build_program(plant, controller, gains, options)
    return _PROGRAMS[key]


def _out_dir(member: Member, lang: str, out, force: bool) -> Path:
    path = Path(out) if out is not None else member.run.path / "export" / lang
    if path.exists() and not path.is_dir():
        raise UserError(f"--out {path}: exists and is not a directory")
    if path.is_dir() and any(path.iterdir()) and not force:
        raise UserError(f"--out {path}: exists and is not empty (give --force to overwrite)")
    return path


def resimulated(
    member: Member, engine: str | None = None, delay: int | None = None, growth_too: bool = True
):
    """The member re-simulated on the run's scenarios with its law sampled at the export's
    period: its metrics (aggregated as the search aggregates them, a pd.Series) and, for a law
    with an adaptive gain, that gain's growth at the end of the horizon
    (:class:`~smctune.export.growth.Growth`, else None).

    ``delay``: the computation delay in samples (``controller.delay``); None: the run's.
    ``growth_too``: False records no trajectory (the growth is then None).
    """
    from smctune import evaluation
    from smctune import status as st

    overrides = [f"controller.period={member.period!r}"]
    if delay is not None:
        overrides.append(f"controller.delay={int(delay)}")
    cfg = member.run.config_override(overrides)
    setup = evaluation.make_setup(cfg, engine)
    adaptive = growth_too and growth.has_adaptive_gain(setup.controller)
    result = evaluation.per_scenario(setup, member.gains[None], record=adaptive)
    res = evaluation.aggregate(setup, result)
    row = {k: float(v[0]) for k, v in res.items() if k != "status"}
    row["status"] = st.NAMES[int(res["status"][0])]
    return pd.Series(row), growth.adaptive_growth(result) if adaptive else None


def export(
    run_dir,
    pick="knee",
    front="final",
    lang="c",
    out=None,
    period=None,
    precision="double",
    force=False,
    resimulate=True,
    engine=None,
) -> list[Path]:
    """Write member ``pick`` of the run in ``run_dir`` as ``lang`` into ``out``.

    ``resimulate``: for the README, re-simulate the member sampled at the export's
    period (on ``engine``, default the run's): its metrics, for a run tuned in continuous
    time; its adaptive gain's growth, for a law with one; and, for a run tuned with no delay,
    its metrics with u applied one sample late (``controller.delay = 1``).
    Returns the files written.
    """
    if lang not in LANGS:
        raise UserError(f"--lang {lang!r}: expected one of {', '.join(LANGS)}")
    if precision not in PRECISIONS:
        raise UserError(f"--precision {precision!r}: expected double or single")
    if precision == "single" and lang != "c":
        raise UserError("--precision single: only for --lang c")
    member = load_member(run_dir, pick, front, period)
    folder = _out_dir(member, lang, out, force)
    cfg = member.config
    plant, controller = cfg.plant.build(), cfg.controller.build()
    options = cfg.controller.simulation_options(member.dt)
    program = program_of(plant, controller, member.gains, options)
    P = stem(program)
    if lang == "c":
        files = c.sources(program, precision == "single", member.period)
    elif lang == "python":
        files = {python.filename(program): python.source(program, member.period)}
    else:
        files = {f"{P}.json": spec.text(program, member, member.period)}
    sampled = late = grows = None
    adaptive = growth.has_adaptive_gain(controller)
    if resimulate and (member.run_period_steps == 0 or adaptive):
        sampled, grows = resimulated(member, engine)
        if member.run_period_steps:  # the run's own metrics are already at this period
            sampled = None
    if resimulate and not cfg.controller.delay:
        late, _ = resimulated(member, engine, delay=1, growth_too=False)
    files["README.md"] = readme.text(program, member, lang, precision, sampled, late, grows)
    written = []
    for name, text in files.items():
        io.write_text(folder / name, text)
        written.append(folder / name)
    return written

"""Lane loops of a generated stage: straight-line programs over per-lane values.

A stage is a few ``for p in range(LANES)`` loops (:class:`LaneLoop`); a value
that one loop computes and a later one reads passes through a scratch row of
the work unit (:func:`assemble`).  Subexpressions that do not change during a
run are hoisted out (:class:`Hoisted`): per-scenario constants of the plant's
parameters, and per-element lane rows of the gains.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import sympy as sp

from smctune.codegen.printers import KernelPrinter
from smctune.codegen.program import hoist
from smctune.simulate.compiled._layout import LANES

_K = KernelPrinter()


def _sym(name):
    return sp.Symbol(name, real=True)


class Hoisted:
    """Time-invariant subexpressions, as per-scenario constants (K) and lane rows (C)."""

    def __init__(self, params: set, lane: set):
        self.params, self.lane = params, lane
        self.scenario: dict[sp.Symbol, sp.Expr] = {}
        self.element: dict[sp.Symbol, sp.Expr] = {}
        self._memo: dict[sp.Expr, sp.Symbol] = {}

    def __call__(self, exprs: list) -> list:
        new, found = hoist(exprs, self.params | self.lane, prefix="_h")
        subs = {}
        for sym, expr in found.items():
            if expr not in self._memo:
                if expr.free_symbols <= self.params:
                    name = _sym(f"K{len(self.scenario)}")
                    self.scenario[name] = expr
                else:
                    name = _sym(f"C{len(self.element)}")
                    self.element[name] = expr
                self._memo[expr] = name
            subs[sym] = self._memo[expr]
        return [sp.sympify(e).xreplace(subs) for e in new]


def free_symbols(pairs) -> set:
    """Symbols that a sequence of assignments (symbol, expr) reads but does not define."""
    used, defined = set(), set()
    for sym, expr in pairs:
        used |= sp.sympify(expr).free_symbols - defined
        defined.add(sym)
    return used


@dataclass
class LaneLoop:
    """One ``for p in range(LANES)`` loop of the stage: assignments, then raw tail lines.

    ``tail_reads`` are the symbols the tail lines use.  ``guard`` (a condition
    on scalars) skips the loop when false.  ``variants``: the loop written once
    per (condition, words) in an if/elif chain on scalar conditions (the last
    condition None: else), each copy with the tail's whole words replaced by
    ``words`` (e.g. a flag by a literal, so the copy has no branch on it).
    """

    pairs: list
    tail: list = field(default_factory=list)
    tail_reads: set = field(default_factory=set)
    guard: str | None = None
    after: list = field(default_factory=list)  # lines after the loop (inside the guard)
    variants: tuple = ()

    @property
    def defines(self) -> set:
        return {s for s, _ in self.pairs}

    @property
    def reads(self) -> set:
        return free_symbols(self.pairs) | (self.tail_reads - self.defines)


def program_pairs(program) -> list:
    """Assignments of a straight-line program, its outputs bound to symbols of their names."""
    return [*program.assignments, *((_sym(k), e) for k, e in program.outputs.items())]


def assemble(loops: list, where: dict, scalars: set, first_scratch: int) -> tuple[list, int]:
    """Source lines of the loops, with scratch rows for values passed from one loop to a later one.

    A symbol with a place in ``where`` (a state, lane or fixed scratch row) is
    read from there; one that a loop defines and a later loop reads gets a
    scratch row from ``first_scratch`` on.  Returns the lines and the number
    of such rows.
    """
    L = LANES
    carried: dict[sp.Symbol, str] = {}
    later_reads = [set() for _ in loops]
    for k in range(len(loops) - 2, -1, -1):
        later_reads[k] = later_reads[k + 1] | loops[k + 1].reads
    row = first_scratch
    lines = []
    for k, loop in enumerate(loops):
        reads = loop.reads
        missing = {s for s in reads if s not in where and s not in carried and s not in scalars}
        if missing:
            raise AssertionError(f"kernel generation: no location for {sorted(map(str, missing))}")
        loads = [
            (s, f"{s} = {carried.get(s) or where[s]}")
            for s in sorted(reads, key=by_name)
            if s in where or s in carried
        ]
        assigned = [(s, f"{s} = {_K.doprint(e)}", free_symbols([(s, e)])) for s, e in loop.pairs]
        stores = []
        for s in sorted((loop.defines & later_reads[k]) - set(where), key=by_name):
            carried[s] = f"w[sc + {row * L} + p]"
            row += 1
            stores.append(f"{carried[s]} = {s}")
        if loop.variants:
            assert loop.guard is None and not loop.after, "a loop with variants has no guard"
            for i, (condition, words) in enumerate(loop.variants):
                keyword = "else:" if condition is None else ("if" if i == 0 else "elif")
                lines.append(keyword if condition is None else f"{keyword} {condition}:")
                tail = [_replace_words(t, words) for t in loop.tail]
                tail = [t for t in tail if not _NO_OP.match(t)]
                body = _live(loads, assigned, stores + tail)
                lines += ["    for p in range(LANES):", *[f"        {b}" for b in body]]
            continue
        body = [line for _, line in loads] + [line for _, line, _ in assigned] + stores
        body += loop.tail
        pad = "    " if loop.guard else ""
        if loop.guard:
            lines.append(f"if {loop.guard}:")
        lines += [f"{pad}for p in range(LANES):", *[f"{pad}    {b}" for b in body]]
        lines += [f"{pad}{a}" for a in loop.after]
    return lines, row - first_scratch


# A store of a row's own value (a flag replaced by False in ``x = v if flag else x``).
_NO_OP = re.compile(r"^(.+) = .+ if False else \1$")


def _live(loads: list, assigned: list, after: list) -> list:
    """The lines of ``loads`` and ``assigned`` that the lines ``after`` need, then those."""
    need = {name for line in after for name in re.findall(r"[A-Za-z_]\w*", line)}
    kept = []
    for sym, line, reads in reversed(assigned):
        if sym.name in need:
            kept.append(line)
            need |= {r.name for r in reads}
    return [line for sym, line in loads if sym.name in need] + kept[::-1] + after


def _replace_words(line: str, words: dict) -> str:
    """``line`` with each whole word that is a key of ``words`` replaced by its value."""
    if not words:
        return line
    pattern = r"\b(" + "|".join(map(re.escape, words)) + r")\b"
    return re.sub(pattern, lambda m: words[m.group(0)], line)


def by_name(s):
    return s.name

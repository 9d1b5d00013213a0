"""The controller interface: a control law declared once, symbolically.

A family writes its law in terms of what the plant and the measurement give
it (:class:`Signals`): the state x, the measured x' (rates and accelerations),
the nominal model's f(x) and b(x), optionally the projections
pf = Σ w_i f_i' and pb = Σ w_i b_i' of their time derivatives on weights w of
its choosing, the time, its own states and its gains.  The law
(:class:`Law`) gives the control u, the rates of its states, constants fixed
at t = 0, and an optional singularity test.  From that one definition the
reference engine gets numpy functions (:mod:`smctune.controllers.generate`)
and the compiled engine its lane code (:mod:`smctune.simulate.compiled.generate`).
A family never sees a plant's internals, and a plant never sees a law's.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from smctune.codegen.cache import digest, load_generated, package_code, versions
from smctune.registry import definition_parts


@dataclass
class Signals:
    """The symbols a law is written in (sympy Symbols), for a plant with n coordinates.

    x : 2n state entries [q1, q1', ..., qn, qn'].
    xdot : 2n entries of the measured x': rates, then accelerations a_i.
    f, b : n entries each, the nominal model's f(x) and b(x).
    pf, pb : projections Σ w_i f_i' and Σ w_i b_i' on the law's ``weights``.
    t : time (s).
    gains : decision variables by name.
    states : the law's states by name (initially 0).
    init : the law's constants fixed at t = 0, by name.
    """

    n: int
    x: tuple
    xdot: tuple
    f: tuple
    b: tuple
    pf: Any
    pb: Any
    t: Any
    gains: dict
    states: dict
    init: dict


@dataclass
class Law:
    """What a family computes from :class:`Signals`.

    u : the control (an expression, or a state symbol when u is integrated).
    rates : d/dt of each state, by name (may use accelerations and projections).
    init : constants fixed at t = 0 (expressions of the signals at t = 0 with
        the states 0; they may not use ``init`` symbols).
    weights : n expressions w_i for pf and pb, or None if the law needs no
        derivatives of f and b.
    singular : (B, scale), or None: the element stops with status
        ``singular`` once |B| < singular_tol * scale.
    signals : extra time series recorded in trajectories (e.g. ``s``).
    udot : u' where the law defines it (for ``udot_max``); by default the rate
        of the control state, when u is one.
    """

    u: Any
    rates: dict = field(default_factory=dict)
    init: dict = field(default_factory=dict)
    weights: tuple | None = None
    singular: tuple | None = None
    signals: dict = field(default_factory=dict)
    udot: Any = None


class Controller:
    """A control family: decision variables, states and its law.

    Class attributes a subclass sets: ``name``, ``title``, ``reference`` (the
    law's source), ``law_text`` (the law in a few lines, for ``tune
    controllers``), ``states`` (state names, initially 0), ``control_state``
    (the state that is u when the law integrates u, else None) and
    ``option_defaults`` (the family's options, e.g. a boundary layer; an
    instance holds them, fixed for a run).  Methods: :meth:`variables`,
    :meth:`default_bounds` and :meth:`law`.
    """

    name: ClassVar[str]
    title: ClassVar[str]
    reference: ClassVar[str] = ""
    law_text: ClassVar[str] = ""
    states: ClassVar[tuple[str, ...]] = ()
    control_state: ClassVar[str | None] = None
    option_defaults: ClassVar[dict[str, Any]] = {}
    # options whose other values change the decision variables (the listing shows each form)
    variable_options: ClassVar[dict[str, tuple]] = {}

    def __init__(self, **options):
        unknown = set(options) - set(self.option_defaults)
        if unknown:
            raise ValueError(
                f"controller {self.name!r} has no option {sorted(unknown)[0]!r}; "
                f"its options: {sorted(self.option_defaults) or 'none'}"
            )
        for key, value in (self.option_defaults | options).items():
            setattr(self, key, value)

    def variables(self, n: int) -> list[str]:
        """Decision-variable names for a plant with n coordinates, in archive order."""
        raise NotImplementedError

    def log_scaled(self, n: int) -> set[str]:
        """Variables searched in log10 (weights that span decades)."""
        return set()

    def space(self, n: int, bounds: dict | None = None, plant=None):
        """The :class:`~smctune.controllers.space.DecisionSpace` of the variables.

        ``bounds`` overrides the defaults for some variables: :meth:`plant_bounds`
        of ``plant`` when one is given, else :meth:`default_bounds`.
        """
        from smctune.controllers.space import DecisionSpace

        names = self.variables(n)
        defaults = self.default_bounds(n) if plant is None else self.plant_bounds(plant)
        full = defaults | (bounds or {})
        logs = self.log_scaled(n)
        return DecisionSpace(
            names=tuple(names),
            lower=tuple(float(full[v][0]) for v in names),
            upper=tuple(float(full[v][1]) for v in names),
            log=tuple(v in logs for v in names),
        )

    def derived_names(self, n: int) -> list[str]:
        """Per-candidate values the law uses beside its variables (computed by :meth:`derive`)."""
        return []

    def derive(self, gains: np.ndarray, A: np.ndarray, b: np.ndarray) -> dict[str, np.ndarray]:
        """The :meth:`derived_names` values (E,) for decision vectors gains (E, n_var).

        A (2n, 2n) and b (2n,) are the nominal plant linearised at its
        equilibrium (an LQR's gain comes from its Riccati equation, say).
        """
        return {}

    def default_bounds(self, n: int) -> dict[str, tuple[float, float]]:
        """Default search bounds of every variable."""
        raise NotImplementedError

    def plant_bounds(self, plant) -> dict[str, tuple[float, float]]:
        """Default search bounds on ``plant``: :meth:`default_bounds` unless the family's
        depend on the plant (``sf``'s come from LQR designs on its linearisation).
        """
        return self.default_bounds(plant.n)

    def law(self, s: Signals) -> Law:
        """The control law in terms of the signals."""
        raise NotImplementedError

    def zero_dynamics(self, A, b, gains) -> np.ndarray:
        """Largest real part (1/s) of the linearised closed loop of each candidate (P,).

        A (2n, 2n), b (2n,): the plant linearised at its equilibrium; gains
        (P, n_var).  > 0 means the candidate cannot stabilise the plant near the
        equilibrium; NaN where it is undefined.
        """
        raise NotImplementedError

    def true_zero_dynamics(self, nominal, true, gains) -> np.ndarray:
        """Like :meth:`zero_dynamics`, for a law designed on the ``nominal`` (A, b) that acts
        on a true plant linearised as ``true`` (A, b).

        By default :meth:`zero_dynamics` on the true plant, as if the law knew
        it: a family whose terms come from the model overrides it with the loop
        those terms enforce (smctune's own families do: A_true - b_true K, with
        K the law's linear part on the nominal model).
        """
        return self.zero_dynamics(*true, gains)

    def linear_designs(self, plant, lo, hi, count, rng) -> list:
        """Up to ``count`` decision vectors within [lo, hi] from designs on the linearised plant.

        Used by ``algorithm.sampling = "linearised"``; a family without such
        designs returns none.
        """
        return []

    def options(self) -> dict:
        """The family's options."""
        return {k: getattr(self, k) for k in self.option_defaults}

    @classmethod
    def describe(cls) -> str:
        """A few lines for ``tune controllers``: variables, states, options and the law."""
        example = cls()
        lines = [f"{cls.name}: {cls.title}"]
        lines.append(f"  variables (n = 2): {', '.join(example.variables(2))}")
        for key, values in cls.variable_options.items():
            for value in values:
                form = cls(**{key: value}).variables(2)
                lines.append(f"  variables with {key} = {value!r}: {', '.join(form)}")
        logs = sorted(example.log_scaled(2))
        if logs:
            lines.append(f"  searched in log10: {', '.join(logs)}")
        lines.append(f"  states: {', '.join(cls.states) or 'none'}")
        from smctune.controllers.generate import plant_needs  # sympy: only for the listing

        lines.append(f"  needs: {'; '.join(plant_needs(example)) or 'the state only'}")
        if cls.option_defaults:
            opts = ", ".join(f"{k} = {v!r}" for k, v in cls.option_defaults.items())
            lines.append(f"  options: {opts}")
        lines += [f"  {line}" for line in cls.law_text.strip().splitlines()]
        if cls.reference:
            lines.append(f"  reference: {cls.reference}")
        return "\n".join(lines)

    def __repr__(self) -> str:
        opts = ", ".join(f"{k}={v!r}" for k, v in self.options().items())
        return f"{type(self).__name__}({opts})"

    # -- generated code ------------------------------------------------------------
    def definition_key(self, n: int) -> str:
        """Digest of everything this family's generated code for n coordinates depends on."""
        parts = package_code("smctune.controllers", "smctune.codegen")
        parts += definition_parts(type(self), "smctune.controllers")
        parts += versions("sympy")
        parts += [f"{type(self).__module__}.{type(self).__qualname__}", repr(self.options())]
        parts.append(f"n={n}")
        return digest(parts)

    def equations(self, n: int):
        """The generated reference module of the law for n coordinates (numpy)."""
        cache = self.__dict__.setdefault("_equations", {})
        if n not in cache:

            def build():
                from smctune.controllers.generate import reference_source  # sympy: on a miss

                return reference_source(self, n)

            cache[n] = load_generated(f"law_{self.name}_n{n}", self.definition_key(n), build)
        return cache[n]

    def __getstate__(self):  # generated modules are per process
        return {k: v for k, v in self.__dict__.items() if k != "_equations"}

"""Simulation engines by name: all share :func:`smctune.simulate.simulate`'s contract.

``reference`` is the readable numpy definition; ``compiled`` is the numba
kernel, checked against it by the parity tests.
"""

from __future__ import annotations

from collections.abc import Callable

ENGINES = ("compiled", "reference")


def get_engine(name: str) -> Callable:
    """The simulate function of engine ``name`` (imported lazily: numba is slow to load)."""
    if name == "reference":
        from smctune.simulate import simulate

        return simulate
    if name == "compiled":
        from smctune.kernel import simulate

        return simulate
    raise ValueError(f"unknown engine {name!r}; expected one of {ENGINES}")

"""``tune controllers``: the registered control families, with their variables and laws."""

from __future__ import annotations

from smctune.cli.listing import list_registry
from smctune.controllers import CONTROLLERS


def main(argv: list[str]) -> int:
    """List every registered control family (or the named ones)."""
    return list_registry(argv, "tune controllers", __doc__, CONTROLLERS, "controller")

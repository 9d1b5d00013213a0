"""``tune plants``: the registered plants, with their coordinates, input and parameters."""

from __future__ import annotations

from smctune.cli.listing import list_registry
from smctune.plants import PLANTS


def main(argv: list[str]) -> int:
    """List every registered plant (or the named ones)."""
    return list_registry(argv, "tune plants", __doc__, PLANTS, "plant")

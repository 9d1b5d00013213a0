"""``tune controllers``: the registered control families, with their variables and laws."""

from __future__ import annotations

from smctune.cli import Parser
from smctune.controllers import CONTROLLERS


def main(argv: list[str]) -> int:
    """List every registered control family (or the named ones)."""
    p = Parser(prog="tune controllers", description=__doc__.splitlines()[0])
    p.add_argument("names", nargs="*", help="families to show (default: all)")
    args = p.parse_args(argv)
    unknown = [n for n in args.names if n not in CONTROLLERS]
    if unknown:
        p.error(f"unknown controller {unknown[0]!r}; expected one of {sorted(CONTROLLERS)}")
    for i, name in enumerate(args.names or CONTROLLERS):
        if i:
            print()
        print(CONTROLLERS[name].describe())
    return 0

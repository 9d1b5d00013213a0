"""Controller registry: the control families smctune tunes, by name.

Adding a family means one file (its symbolic law) and one entry here.
"""

from smctune.controllers.asmc import AdaptiveSMC as AdaptiveSMC
from smctune.controllers.base import Controller as Controller
from smctune.controllers.base import Law as Law
from smctune.controllers.base import Signals as Signals
from smctune.controllers.lqr import LQR as LQR
from smctune.controllers.smc import SlidingModeControl as SlidingModeControl
from smctune.controllers.space import DecisionSpace as DecisionSpace
from smctune.controllers.sta import SuperTwisting as SuperTwisting

CONTROLLERS: dict[str, type[Controller]] = {
    family.name: family for family in (AdaptiveSMC, LQR, SlidingModeControl, SuperTwisting)
}


def make_controller(name: str = "asmc", **options) -> Controller:
    """Build a registered family from its name and options."""
    return CONTROLLERS[name](**options)

"""Controller registry: the control families smctune tunes, by name.

smctune's own families are entry-point specs below; installed packages add
theirs in the entry-point group ``smctune.controllers``, and a config may load
one from a file (``[controller] source``): all through :mod:`smctune.registry`.
Adding a family to smctune means one file (its symbolic law) and one entry here.
"""

from smctune.controllers.asmc import AdaptiveSMC as AdaptiveSMC
from smctune.controllers.base import Controller as Controller
from smctune.controllers.base import Law as Law
from smctune.controllers.base import Signals as Signals
from smctune.controllers.lqr import LQR as LQR
from smctune.controllers.sf import StateFeedback as StateFeedback
from smctune.controllers.smc import SlidingModeControl as SlidingModeControl
from smctune.controllers.space import DecisionSpace as DecisionSpace
from smctune.controllers.sta import SuperTwisting as SuperTwisting
from smctune.controllers.validity import check_controller
from smctune.registry import Registry

GROUP = "smctune.controllers"
FAMILIES = {
    "asmc": "smctune.controllers.asmc:AdaptiveSMC",
    "lqr": "smctune.controllers.lqr:LQR",
    "sf": "smctune.controllers.sf:StateFeedback",
    "smc": "smctune.controllers.smc:SlidingModeControl",
    "sta": "smctune.controllers.sta:SuperTwisting",
}

CONTROLLERS = Registry("controller", GROUP, FAMILIES, Controller, check_controller)


def make_controller(name: str = "asmc", **options) -> Controller:
    """Build a registered family from its name and options."""
    return CONTROLLERS[name](**options)

"""Controllers behind one small protocol (`qcar_mj.controllers.base.Controller`).

One module per controller, each holding its class and its registry entry (``ENTRY``:
options, compiled law, description): `smc` (the paper's sliding-mode / backstepping
law), `hinf` (H∞ state feedback, the stand-in for the paper's ref. [35]), `hinf_delay`
(the same design on the plant with a Padé model of the delay bound), `lqr`, `skyhook`,
`open_loop` (passive and open-loop force). `laws` holds the compiled laws every path
calls, `linear_model` the linearised model the linear baselines are designed on,
`delay_margin` their delay margins, `hinf_margins` the H∞ designs' margins over
γ/γ_opt, design b_f and plant m_s, and `registry` builds any of them by name (or a
class of the user's own from a file).
"""

from qcar_mj.controllers.base import CommandHistory, Controller, Measurement
from qcar_mj.controllers.delay_margin import DelayMargin, delay_margin
from qcar_mj.controllers.entry import ControllerEntry, Option
from qcar_mj.controllers.hinf import HInfinityController, HInfinityDesign, design_hinf
from qcar_mj.controllers.hinf_delay import (
    DelayAwareHInfinityController,
    DelayAwareHInfinityDesign,
    design_hinf_delay,
)
from qcar_mj.controllers.hinf_margins import HInfMarginCase, hinf_delay_margin, hinf_margin_table
from qcar_mj.controllers.linear_model import (
    DesignLimits,
    LinearQuarterCar,
    LinearVehicle,
    linear_quarter_car,
    linear_vehicle,
)
from qcar_mj.controllers.lqr import LQRController, LQRDesign, design_lqr
from qcar_mj.controllers.open_loop import OpenLoopForce, PassiveController
from qcar_mj.controllers.registry import (
    CONTROLLER_NAMES,
    controller_from_file,
    entries,
    entry,
    law_of,
    make_controller,
    register,
)
from qcar_mj.controllers.skyhook import SkyhookController
from qcar_mj.controllers.smc import SlidingModeController, SmcSettings

__all__ = [
    "CONTROLLER_NAMES",
    "CommandHistory",
    "Controller",
    "ControllerEntry",
    "DelayAwareHInfinityController",
    "DelayAwareHInfinityDesign",
    "DelayMargin",
    "DesignLimits",
    "HInfMarginCase",
    "HInfinityController",
    "HInfinityDesign",
    "LQRController",
    "LQRDesign",
    "LinearQuarterCar",
    "LinearVehicle",
    "Measurement",
    "OpenLoopForce",
    "Option",
    "PassiveController",
    "SkyhookController",
    "SlidingModeController",
    "SmcSettings",
    "controller_from_file",
    "delay_margin",
    "design_hinf",
    "design_hinf_delay",
    "design_lqr",
    "entries",
    "entry",
    "hinf_delay_margin",
    "hinf_margin_table",
    "law_of",
    "linear_quarter_car",
    "linear_vehicle",
    "make_controller",
    "register",
]

"""Controllers behind one small protocol (`qcar_mj.controllers.base.Controller`).

One module per controller: `smc` (the paper's sliding-mode / backstepping law),
`hinf` (H∞ state feedback, the stand-in for the paper's ref. [35]), `hinf_delay` (the
same design on the plant with a Padé model of the delay bound), `lqr`, `skyhook`,
`open_loop` (passive and open-loop force); `linear_model` holds the linearised model the
linear baselines are designed on, `delay_margin` their delay margins, `hinf_margins`
the H∞ designs' margins over γ/γ_opt, design b_f and plant m_s, and `registry` builds
any of them by name.
"""

from qcar_mj.controllers.base import Controller, Measurement
from qcar_mj.controllers.delay_margin import DelayMargin, delay_margin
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
from qcar_mj.controllers.registry import CONTROLLER_NAMES, make_controller
from qcar_mj.controllers.skyhook import SkyhookController
from qcar_mj.controllers.smc import SlidingModeController, SmcSettings

__all__ = [
    "CONTROLLER_NAMES",
    "Controller",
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
    "PassiveController",
    "SkyhookController",
    "SlidingModeController",
    "SmcSettings",
    "delay_margin",
    "design_hinf",
    "design_hinf_delay",
    "design_lqr",
    "hinf_delay_margin",
    "hinf_margin_table",
    "linear_quarter_car",
    "linear_vehicle",
    "make_controller",
]

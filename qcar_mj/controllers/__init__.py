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

The names are loaded when first used (as in `qcar_mj`): ``import qcar_mj.controllers``
itself, and its light modules (`catalog`, the bundled controllers' names), import no
controller, no numba and no SciPy (the controllers together cost about 1.1 s of import,
measured with ``python -X importtime``: SciPy's optimize and linalg, numba).
"""

from __future__ import annotations

import importlib
from typing import Any

#: Public name -> the module it comes from.
_NAMES = {
    "CONTROLLER_NAMES": "qcar_mj.controllers.registry",
    "CommandHistory": "qcar_mj.controllers.base",
    "Controller": "qcar_mj.controllers.base",
    "ControllerEntry": "qcar_mj.controllers.entry",
    "DelayAwareHInfinityController": "qcar_mj.controllers.hinf_delay",
    "DelayAwareHInfinityDesign": "qcar_mj.controllers.hinf_delay",
    "DelayMargin": "qcar_mj.controllers.delay_margin",
    "DesignLimits": "qcar_mj.controllers.linear_model",
    "HInfMarginCase": "qcar_mj.controllers.hinf_margins",
    "HInfinityController": "qcar_mj.controllers.hinf",
    "HInfinityDesign": "qcar_mj.controllers.hinf",
    "LQRController": "qcar_mj.controllers.lqr",
    "LQRDesign": "qcar_mj.controllers.lqr",
    "LinearQuarterCar": "qcar_mj.controllers.linear_model",
    "LinearVehicle": "qcar_mj.controllers.linear_model",
    "Measurement": "qcar_mj.controllers.base",
    "OpenLoopForce": "qcar_mj.controllers.open_loop",
    "Option": "qcar_mj.controllers.entry",
    "PassiveController": "qcar_mj.controllers.open_loop",
    "SkyhookController": "qcar_mj.controllers.skyhook",
    "SlidingModeController": "qcar_mj.controllers.smc",
    "SmcSettings": "qcar_mj.controllers.smc",
    "controller_from_file": "qcar_mj.controllers.registry",
    "delay_margin": "qcar_mj.controllers.delay_margin",
    "design_hinf": "qcar_mj.controllers.hinf",
    "design_hinf_delay": "qcar_mj.controllers.hinf_delay",
    "design_lqr": "qcar_mj.controllers.lqr",
    "entries": "qcar_mj.controllers.registry",
    "entry": "qcar_mj.controllers.registry",
    "hinf_delay_margin": "qcar_mj.controllers.hinf_margins",
    "hinf_margin_table": "qcar_mj.controllers.hinf_margins",
    "law_of": "qcar_mj.controllers.registry",
    "linear_quarter_car": "qcar_mj.controllers.linear_model",
    "linear_vehicle": "qcar_mj.controllers.linear_model",
    "make_controller": "qcar_mj.controllers.registry",
    "register": "qcar_mj.controllers.registry",
}

__all__ = list(_NAMES)


def __getattr__(name: str) -> Any:
    module = _NAMES.get(name)
    if module is None:
        raise AttributeError(f"module 'qcar_mj.controllers' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # the next lookup is a plain attribute
    return value


def __dir__() -> list[str]:
    return sorted(__all__)

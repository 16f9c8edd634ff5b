"""qcar_mj: the nonlinear, delayed quarter car of the paper on MuJoCo, and half and full cars.

The Python API, ``import qcar_mj as qm`` (`qcar_mj.api` and the types it returns)::

    import qcar_mj as qm

    scenario = qm.load_scenario("paper-2")   # bundled, a TOML path, or qm.make_scenario()
    result = qm.run(scenario, "smc")         # a registered name, FILE.py:Class or an object
    print(result.verdict, result.metrics["itae_suspension"])  # units: result.metrics_units
    frame = result.to_pandas()               # one row per control instant

The names are loaded when first used: ``import qcar_mj`` itself costs almost nothing,
so the command line (``qcar-mj``, `qcar_mj.cli`) starts without the simulation's
imports (MuJoCo, numba's compiled code, SciPy: about 2 s on the project's machine).
"""

from __future__ import annotations

import importlib
from typing import Any

from qcar_mj.version import __version__

#: Public name -> the module it comes from.
_API = {
    # running
    "run": "qcar_mj.api",
    "sweep": "qcar_mj.api",
    "validate": "qcar_mj.api",
    "reproduce": "qcar_mj.api",
    "simulate": "qcar_mj.sim.simulate",
    # what a run returns
    "RunResult": "qcar_mj.analysis.result",
    "Verdict": "qcar_mj.analysis.verdict",
    "Trajectory": "qcar_mj.analysis.trajectory",
    "Metrics": "qcar_mj.analysis.metrics",
    "compute_metrics": "qcar_mj.analysis.metrics",
    # free decay: modes identified from a run
    "free_decay": "qcar_mj.api",
    "FreeDecay": "qcar_mj.analysis.free_decay",
    "DecayMode": "qcar_mj.analysis.free_decay",
    "ModeComparison": "qcar_mj.analysis.free_decay",
    "analytic_eigenvalues": "qcar_mj.analysis.free_decay",
    "compare_with_eigenvalues": "qcar_mj.analysis.free_decay",
    # scenarios and settings
    "load_scenario": "qcar_mj.scenarios",
    "make_scenario": "qcar_mj.scenarios",
    "Scenario": "qcar_mj.scenarios",
    "SimSettings": "qcar_mj.sim.settings",
    "InitialState": "qcar_mj.sim.settings",
    # vehicles
    "load_vehicle": "qcar_mj.api",
    # frequency domain
    "modes": "qcar_mj.api",
    "Mode": "qcar_mj.analysis.modes",
    "ModalAnalysis": "qcar_mj.analysis.modes",
    "linearise": "qcar_mj.analysis.linearise",
    "Linearisation": "qcar_mj.analysis.linearise",
    "response": "qcar_mj.api",
    "spectral_ride": "qcar_mj.api",
    "build_model": "qcar_mj.api",
    "Vehicle": "qcar_mj.vehicle.model",
    "VehicleParams": "qcar_mj.vehicle.params",
    "QuarterCarParams": "qcar_mj.vehicle.params",
    "CornerParams": "qcar_mj.vehicle.params",
    "AntiRollBar": "qcar_mj.vehicle.params",
    "VehicleDescription": "qcar_mj.vehicle.description",
    "load_description": "qcar_mj.vehicle.description",
    "parse_description": "qcar_mj.vehicle.description",
    # roads, delays, disturbances
    "FlatRoad": "qcar_mj.inputs.roads",
    "BumpRoad": "qcar_mj.inputs.roads",
    "SineRoad": "qcar_mj.inputs.roads",
    "SmoothStepRoad": "qcar_mj.inputs.roads",
    "Road": "qcar_mj.inputs.roads",
    "IsoRoad": "qcar_mj.inputs.iso8608",
    "MeasuredRoad": "qcar_mj.inputs.measured",
    "Tracks": "qcar_mj.inputs.tracks",
    "NoDelay": "qcar_mj.inputs.delay",
    "ConstantDelay": "qcar_mj.inputs.delay",
    "SinusoidalDelay": "qcar_mj.inputs.delay",
    "StepDelay": "qcar_mj.inputs.delay",
    "CallableDelay": "qcar_mj.inputs.delay",
    "DelayProfile": "qcar_mj.inputs.delay",
    "NoDisturbance": "qcar_mj.vehicle.disturbance",
    "SinusoidalDisturbance": "qcar_mj.vehicle.disturbance",
    "CoulombFriction": "qcar_mj.vehicle.disturbance",
    # controllers
    "Controller": "qcar_mj.controllers.base",
    "Measurement": "qcar_mj.controllers.base",
    "CommandHistory": "qcar_mj.controllers.base",
    "make_controller": "qcar_mj.controllers.registry",
    "register": "qcar_mj.controllers.registry",
    "registered_controllers": "qcar_mj.controllers.registry",
    "ControllerEntry": "qcar_mj.controllers.entry",
    "Option": "qcar_mj.controllers.entry",
    # errors
    "InputError": "qcar_mj.errors",
    "SimulationError": "qcar_mj.sim.simulate",
    "DivergenceError": "qcar_mj.sim.simulate",
}
_RENAMED = {"registered_controllers": "entries"}

__all__ = ["__version__", *_API]


def __getattr__(name: str) -> Any:
    module = _API.get(name)
    if module is None:
        raise AttributeError(f"module 'qcar_mj' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), _RENAMED.get(name, name))
    globals()[name] = value  # the next lookup is a plain attribute
    return value


def __dir__() -> list[str]:
    return sorted(__all__)

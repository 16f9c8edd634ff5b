"""Running one scenario with one controller: the plant, the controller, the metrics.

`run_scenario` is what ``qcar-mj run`` and ``qcar-mj reproduce`` call. A run that
diverges is a result, not a crash: its `RunResult` carries the trajectory up to the
divergence, the metrics over what exists, and the verdict
(`qcar_mj.analysis.verdict`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

from qcar_mj.analysis.metrics import compute_metrics
from qcar_mj.analysis.result import RunResult
from qcar_mj.analysis.trajectory import Trajectory
from qcar_mj.controllers.base import Controller
from qcar_mj.controllers.registry import make_controller
from qcar_mj.scenarios import Scenario
from qcar_mj.sim.simulate import DivergenceError, simulate
from qcar_mj.vehicle.params import VehicleParams

__all__ = [
    "build_controller",
    "run_scenario",
]


def build_controller(
    scenario: Scenario, name: str | None = None, nominal: VehicleParams | None = None
) -> Controller:
    """The scenario's controller (or ``name``) from its nominal model and delay estimate.

    ``nominal`` saves recompiling the model file when the caller has it already.
    """
    name = name or scenario.controller
    nominal = nominal if nominal is not None else scenario.nominal_params()
    return make_controller(name, nominal, scenario.delay_estimates, scenario.options_for(name))


def run_scenario(
    scenario: Scenario,
    controller: str | Controller | None = None,
    *,
    on_block: Callable[[Trajectory], None] | None = None,
    progress: Callable[[float], None] | None = None,
) -> RunResult:
    """Run ``scenario`` with its controller, or another by name or instance.

    Divergence is caught and reported in the result (verdict ``diverged``); other failures propagate
    (`SimulationError`, `SimulationInterrupted`, each carrying the partial trajectory).
    """
    nominal = scenario.nominal_params()
    if controller is None or isinstance(controller, str):
        controller = build_controller(scenario, controller, nominal)
    vehicle = scenario.plant()
    diverged_at = quantity = None
    try:
        trajectory = simulate(
            vehicle, scenario.tracks, controller, delay=scenario.delays,
            settings=scenario.settings, disturbance=scenario.disturbance,
            initial_state=scenario.initial_state, progress=progress, on_block=on_block,
        )  # fmt: skip
        diverged = False
    except DivergenceError as exc:
        trajectory, diverged = exc.trajectory, True
        diverged_at, quantity = exc.time_s, exc.quantity
    metadata = dict(trajectory.metadata)
    metadata.update(scenario=scenario.name, scenario_source=scenario.source_path)
    trajectory = dataclasses.replace(trajectory, metadata=metadata)
    metrics = compute_metrics(trajectory, vehicle.params, scenario.metrics_window_s)
    return RunResult.of_trajectory(
        trajectory, metrics, scenario=scenario.name, controller=controller.name,
        diverged=diverged, diverged_at_s=diverged_at, diverged_quantity=quantity,
        plant_params=vehicle.params, nominal_params=nominal,
        controller_settings=controller.describe(), controller_object=controller,
        scenario_spec=scenario,
    )  # fmt: skip

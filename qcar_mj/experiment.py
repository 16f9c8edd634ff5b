"""Running one scenario with one controller: the plant, the controller, the metrics.

`run_scenario` is what ``qcar-mj run`` and ``qcar-mj reproduce`` call. A run that
diverges is a result, not a crash: the outcome carries the trajectory up to the
divergence, the metrics over what exists, and a status that says what happened.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

from qcar_mj.analysis.metrics import Metrics, compute_metrics
from qcar_mj.analysis.trajectory import Trajectory
from qcar_mj.controllers.base import Controller
from qcar_mj.controllers.registry import make_controller
from qcar_mj.scenarios import Scenario
from qcar_mj.sim.simulate import DivergenceError, simulate
from qcar_mj.vehicle.params import VehicleParams


@dataclasses.dataclass(frozen=True, eq=False)
class RunOutcome:
    """One scenario × controller run.

    Attributes:
        diverged: the run stopped at a divergence (``trajectory`` ends there).
        status: ``"completed"`` or the divergence message.
        metrics: over the scenario's window, clipped to what the run reached.
    """

    scenario: Scenario
    controller: Controller
    plant_params: VehicleParams
    nominal_params: VehicleParams
    trajectory: Trajectory
    metrics: Metrics
    diverged: bool
    status: str

    def as_json(self) -> dict:
        return {
            "scenario": self.scenario.name,
            "controller": self.controller.name,
            "status": self.status,
            "diverged": self.diverged,
            "metrics": self.metrics.as_dict(),
            "plant_params": self.plant_params.flat_dict(),
            "nominal_params": self.nominal_params.flat_dict(),
            "controller_settings": self.controller.describe(),
            "duration_s": self.scenario.settings.duration_s,
            "samples": len(self.trajectory),
        }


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
) -> RunOutcome:
    """Run ``scenario`` with its controller, or another by name or instance.

    Divergence is caught and reported in the outcome; other failures propagate
    (`SimulationError`, `SimulationInterrupted`, each carrying the partial trajectory).
    """
    nominal = scenario.nominal_params()
    if controller is None or isinstance(controller, str):
        controller = build_controller(scenario, controller, nominal)
    vehicle = scenario.plant()
    try:
        trajectory = simulate(
            vehicle, scenario.tracks, controller, delay=scenario.delays,
            settings=scenario.settings, disturbance=scenario.disturbance,
            progress=progress, on_block=on_block,
        )  # fmt: skip
        diverged, status = False, "completed"
    except DivergenceError as exc:
        trajectory, diverged, status = exc.trajectory, True, str(exc)
    metadata = dict(trajectory.metadata)
    metadata.update(scenario=scenario.name, scenario_source=scenario.source_path)
    trajectory = dataclasses.replace(trajectory, metadata=metadata)
    metrics = compute_metrics(trajectory, vehicle.params, scenario.metrics_window_s)
    return RunOutcome(
        scenario=scenario, controller=controller, plant_params=vehicle.params,
        nominal_params=nominal, trajectory=trajectory, metrics=metrics,
        diverged=diverged, status=status,
    )  # fmt: skip

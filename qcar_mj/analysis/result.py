"""One run's result, exact or batch: its metrics, its verdict and (exact runs) its trajectory.

`RunResult` is what every path that runs a scenario returns: `qcar_mj.experiment.run`
(one exact run, ``qcar-mj run``), `qcar_mj.sim.batch.run_batch` (many runs stepped
together, the sweeps) and the reproduction. The verdict comes from one ladder
(`qcar_mj.analysis.verdict.judge`), so a run reads the same in ``qcar-mj run``, its
``--json``, a sweep's results table, the report and the recordings.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

from qcar_mj.analysis.metrics import Metrics, metric_unit
from qcar_mj.analysis.trajectory import Trajectory
from qcar_mj.analysis.verdict import DIVERGED, STOPPED, Verdict, growth_ratio, judge
from qcar_mj.vehicle.params import parameter_unit

__all__ = ["RunResult", "max_travel_m"]


def max_travel_m(metrics: Metrics) -> float:
    """The largest suspension travel of any corner in ``metrics`` (m); NaN if none."""
    travels = [v for k, v in metrics.as_dict().items() if k.startswith("max_suspension_travel")]
    return max(travels) if travels else math.nan


@dataclasses.dataclass(frozen=True, eq=False)
class RunResult:
    """What one run gave (SI units).

    Attributes
    ----------
    scenario
        the scenario's name.
    controller
        the controller's name.
    metrics
        over the scenario's metrics window, clipped to what the run reached
        (keys and units: `qcar_mj.analysis.metrics`; `metrics_units`).
    verdict
        how the run ended (`qcar_mj.analysis.verdict`).
    status
        ``"completed"`` or the message of what stopped the run.
    samples
        control instants recorded.
    growth_ratio
        late over earlier peak deflection of the worst corner (1; inf if
        the run diverged).
    max_travel_m
        the largest suspension travel of any corner over the metrics
        window (m).
    diverged_at_s, diverged_quantity
        when (s) and on which quantity (``zs``,
        ``zu_dot_fl``, ``u_rr``, ...) the run diverged; None otherwise.
    trajectory
        the run at every control instant (exact runs; None for batch runs,
        which keep their metrics only).
    plant_params, nominal_params
        the plant's and the controller's parameters (exact
        runs).
    controller_settings
        the controller's `describe()` (exact runs).
    controller_object
        the controller as it ran (exact runs).
    scenario_spec
        the `qcar_mj.scenarios.Scenario` run (exact runs).
    """

    scenario: str
    controller: str
    metrics: Metrics
    verdict: Verdict
    status: str
    samples: int
    growth_ratio: float
    max_travel_m: float
    diverged_at_s: float | None = None
    diverged_quantity: str | None = None
    trajectory: Trajectory | None = None
    plant_params: Any = None
    nominal_params: Any = None
    controller_settings: Mapping[str, Any] | None = None
    controller_object: Any = None
    scenario_spec: Any = None

    @classmethod
    def of_trajectory(
        cls,
        trajectory: Trajectory,
        metrics: Metrics,
        *,
        scenario: str,
        controller: str,
        diverged: bool = False,
        stopped: bool = False,
        diverged_at_s: float | None = None,
        diverged_quantity: str | None = None,
        **provenance: Any,
    ) -> RunResult:
        """The result of an exact run from its trajectory and metrics (the verdict by
        `judge`, the growth ratio from the trajectory's deflection)."""
        ratio = growth_ratio(trajectory.suspension_deflection_m, diverged)
        travel = max_travel_m(metrics)
        status = trajectory.status
        verdict = judge(status=status, diverged=diverged, stopped=stopped, growth_ratio=ratio,
                        max_travel_m=travel)  # fmt: skip
        return cls(
            scenario=scenario, controller=controller, metrics=metrics, verdict=verdict,
            status=status, samples=len(trajectory), growth_ratio=ratio, max_travel_m=travel,
            diverged_at_s=diverged_at_s, diverged_quantity=diverged_quantity,
            trajectory=trajectory, **provenance,
        )  # fmt: skip

    @classmethod
    def from_row(cls, row: Mapping[str, Any], metric_names: tuple[str, ...]) -> RunResult:
        """A result from a row of a sweep's results table (`qcar_mj.studies`), with the
        metrics ``metric_names`` (those present and not None)."""
        metrics = Metrics({k: float(row[k]) for k in metric_names
                           if k in row and row[k] is not None})  # fmt: skip
        diverged = bool(row["diverged"])
        status = str(row["status"])
        verdict = judge(status=status, diverged=diverged, growth_ratio=float(row["growth_ratio"]),
                        max_travel_m=float(row["max_travel_m"]))  # fmt: skip
        return cls(
            scenario=str(row.get("scenario", "")), controller=str(row.get("controller", "")),
            metrics=metrics, verdict=verdict, status=status, samples=int(row.get("samples", 0)),
            growth_ratio=float(row["growth_ratio"]), max_travel_m=float(row["max_travel_m"]),
            diverged_at_s=row.get("diverged_at_s"),
            diverged_quantity=row.get("diverged_quantity") or None,
        )  # fmt: skip

    @property
    def diverged(self) -> bool:
        """The run stopped at a divergence."""
        return self.verdict.word == DIVERGED

    @property
    def stopped(self) -> bool:
        """The run stopped before its end for another reason than a divergence."""
        return self.verdict.word == STOPPED

    @property
    def kept_stability(self) -> bool:
        return self.verdict.kept_stability

    @property
    def metrics_units(self) -> dict[str, str]:
        """The unit of each metric (`qcar_mj.analysis.metrics.metric_unit`)."""
        return {key: metric_unit(key) for key in self.metrics}

    def as_json(self) -> dict[str, Any]:
        """The ``qcar-mj run --json`` object (shared/DESIGN.md contracts)."""
        out: dict[str, Any] = {
            "scenario": self.scenario,
            "controller": self.controller,
            "verdict": self.verdict.word,
            "verdict_figure": self.verdict.figure,
            "status": self.status,
            "diverged": self.diverged,
            "metrics": self.metrics.as_dict(),
            "metrics_units": self.metrics_units,
            "growth_ratio": self.growth_ratio,
            "max_travel_m": self.max_travel_m,
            "samples": self.samples,
        }
        units = {"growth_ratio": "1", "max_travel_m": "m", "samples": "1"}
        if self.plant_params is not None:
            out["plant_params"] = self.plant_params.flat_dict()
        if self.nominal_params is not None:
            out["nominal_params"] = self.nominal_params.flat_dict()
        for params in (self.plant_params, self.nominal_params):
            if params is not None:  # "params_units": the unit of each parameter key
                out.setdefault("params_units", {}).update(
                    {key: parameter_unit(key) for key in params.flat_dict()}
                )
        if self.controller_settings is not None:
            out["controller_settings"] = dict(self.controller_settings)
        if self.scenario_spec is not None:
            out["duration_s"] = self.scenario_spec.settings.duration_s
            units["duration_s"] = "s"
            spec = self.scenario_spec
            if not spec.initial_state.at_rest:  # absent: from rest (the outputs of the runs
                # from rest, reproduce's among them, stay what they were)
                out["initial_state"] = spec.initial_state.describe(
                    spec.model_params.dofs, spec.model_params.corner_names)  # fmt: skip
        out["units"] = units  # of the other top-level numbers (issue 19)
        return out

    def to_pandas(self):  # -> pandas.DataFrame
        """The trajectory as a DataFrame, one row per control instant
        (`qcar_mj.analysis.trajectory.Trajectory.to_pandas`).

        Raises
        ------
        ValueError
            a batch run, which keeps no trajectory.
        """
        if self.trajectory is None:
            raise ValueError(f"run {self.scenario}/{self.controller}: a batch run keeps no "
                             "trajectory (run it alone with qcar_mj.run)")  # fmt: skip
        return self.trajectory.to_pandas()

"""The linear tyre's validity: a scenario run with the paper's linear tyre and with the
unilateral tyre side by side.

The paper's tyre is linear: it pulls the wheel down whenever the dynamic tyre force
F = k_f (z_u - z_r) + b_f (ż_u - ż_r) exceeds the static load W the tyre carries
(`qcar_mj.vehicle.params.VehicleParams.static_tyre_loads_N`), where a real wheel would
leave the road. `compare_tyres` runs a scenario with each controller under both laws
(``[vehicle] tyre = "linear"`` and ``"unilateral"``) and reports, per run, the metrics,
the share of time each wheel is (or, linear, would be) airborne
(``airborne_time_fraction``) and the largest tyre load ratio (``peak_tyre_load_ratio``).
A run whose linear tyre pulls at any instant of the metrics window is outside the linear
tyre's validity (`TyreComparison.outside_linear_validity`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence

from qcar_mj.analysis.result import RunResult
from qcar_mj.experiment import run_scenario
from qcar_mj.progress import task
from qcar_mj.scenarios import Scenario
from qcar_mj.vehicle.params import TYRE_LINEAR, TYRE_MODELS, TYRE_UNILATERAL

__all__ = [
    "TyreComparison",
    "TyreRun",
    "compare_tyres",
    "format_tyre_table",
    "unilateral_tyre_report",
    "with_tyre",
]


def with_tyre(scenario: Scenario, tyre: str) -> Scenario:
    """``scenario`` with the plant's tyre law set (``"linear"`` or ``"unilateral"``), as
    ``[vehicle] tyre = ...`` in its file would set it; the controllers are unchanged."""
    if tyre not in TYRE_MODELS:
        raise ValueError(f"tyre must be one of {TYRE_MODELS}, got {tyre!r}")
    overrides = {**scenario.plant_overrides, "tyre": tyre}
    return dataclasses.replace(scenario, plant_overrides=overrides)


@dataclasses.dataclass(frozen=True)
class TyreRun:
    """One run under one tyre law.

    Attributes
    ----------
    tyre
        the law.
    status
        ``"completed"`` or the divergence message.
    metrics
        every metric of the run (keys of `qcar_mj.analysis.metrics`).
    airborne_time_fraction
        per corner, share of the window with F > W (-).
    peak_tyre_load_ratio
        per corner, max |F| / W (linear) or max |min(F, W)| / W
        (unilateral) over the window (-).
    tyre_events
        lift-offs and touch-downs the driver located (unilateral), else None.
    """

    tyre: str
    status: str
    metrics: dict[str, float]
    airborne_time_fraction: dict[str, float]
    peak_tyre_load_ratio: dict[str, float]
    tyre_events: int | None


@dataclasses.dataclass(frozen=True)
class TyreComparison:
    """One scenario × controller under both tyre laws.

    Attributes
    ----------
    scenario, controller
        names.
    static_tyre_loads_N
        W per corner (N), `VehicleParams.static_tyre_loads_N`.
    linear, unilateral
        the two runs.
    """

    scenario: str
    controller: str
    static_tyre_loads_N: dict[str, float]
    linear: TyreRun
    unilateral: TyreRun

    @property
    def outside_linear_validity(self) -> bool:
        """The linear tyre pulls the wheel down at some instant (a real one lifts off)."""
        return any(value > 0.0 for value in self.linear.airborne_time_fraction.values())

    def as_json(self) -> dict:
        return {
            "scenario": self.scenario,
            "controller": self.controller,
            "static_tyre_loads_N": self.static_tyre_loads_N,
            "outside_linear_validity": self.outside_linear_validity,
            "linear": dataclasses.asdict(self.linear),
            "unilateral": dataclasses.asdict(self.unilateral),
        }


def _tyre_run(scenario: Scenario, controller: str, tyre: str) -> tuple[TyreRun, dict]:
    return _summary(run_scenario(with_tyre(scenario, tyre), controller), tyre)


def _summary(outcome: RunResult, tyre: str) -> tuple[TyreRun, dict]:
    """The `TyreRun` of one outcome, and its static tyre loads per corner (N)."""
    values = outcome.metrics.as_dict()
    corners = outcome.plant_params.corner_names
    suffix = {c: "" if len(corners) == 1 else f"_{c}" for c in corners}
    run = TyreRun(
        tyre=tyre,
        status=outcome.status,
        metrics=values,
        airborne_time_fraction={c: values[f"airborne_time_fraction{suffix[c]}"] for c in corners},
        peak_tyre_load_ratio={c: values[f"peak_tyre_load_ratio{suffix[c]}"] for c in corners},
        tyre_events=outcome.trajectory.diagnostics.get("tyre_events_located"),
    )
    loads = dict(zip(corners, outcome.plant_params.static_tyre_loads_N().tolist(), strict=True))
    return run, loads


def compare_tyres(
    scenario: Scenario,
    controllers: Sequence[str],
    linear: Mapping[str, RunResult] | None = None,
) -> tuple[TyreComparison, ...]:
    """Run ``scenario`` with each controller under the linear and the unilateral tyre.

    ``linear``: runs of ``scenario`` as given (its linear tyre) already made, by
    controller; those are not run again. The unilateral runs step with the Python
    callbacks (no compiled form): about 5× the time of a compiled run.
    """
    out = []
    with task(f"{scenario.name} under the unilateral tyre", len(controllers),
              "controllers") as runs:  # fmt: skip
        for name in controllers:
            if linear is not None and name in linear:
                linear_run, loads = _summary(linear[name], TYRE_LINEAR)
            else:
                linear_run, loads = _tyre_run(scenario, name, TYRE_LINEAR)
            unilateral, _ = _tyre_run(scenario, name, TYRE_UNILATERAL)
            out.append(TyreComparison(scenario.name, name, loads, linear_run, unilateral))
            runs.advance(detail=name)
    return tuple(out)


def format_tyre_table(comparisons: Sequence[TyreComparison],
                      keys: Sequence[str] = ("ise_suspension", "max_suspension_travel",
                                             "rms_sprung_acc")) -> str:  # fmt: skip
    """A Markdown table: per scenario × controller, the airborne share and the peak load
    ratio (worst corner) and ``keys`` under the linear and the unilateral tyre."""
    header = ["scenario", "controller", "outside linear validity",
              "airborne linear", "airborne unilateral", "peak load ratio linear",
              "peak load ratio unilateral"]  # fmt: skip
    for key in keys:
        header += [f"{key} linear", f"{key} unilateral"]
    lines = ["| " + " | ".join(header) + " |", "|---|---|---|" + "---:|" * (len(header) - 3)]
    for c in comparisons:
        cells = [c.scenario, c.controller, "yes" if c.outside_linear_validity else "no"]
        for field in ("airborne_time_fraction", "peak_tyre_load_ratio"):
            for run in (c.linear, c.unilateral):
                cells.append(f"{max(getattr(run, field).values()):.3g}")
        for key in keys:
            for run in (c.linear, c.unilateral):
                value = max(v for k, v in run.metrics.items()
                            if k == key or k.startswith(f"{key}_"))  # fmt: skip
                cells.append(f"{value:.4g}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def unilateral_tyre_report(reproduction) -> list[str]:
    """The report's lines on the reproduction's unilateral-tyre runs (Markdown): the
    static load, the table of `format_tyre_table` and what changes.

    Parameters
    ----------
    reproduction
        a `qcar_mj.studies.reproduce.Reproduction`.
    """
    comparisons = reproduction.tyre_comparisons
    if not comparisons:
        return ["Results with a unilateral tyre: not run (`reproduce(tyres=False)`)."]
    loads = comparisons[0].static_tyre_loads_N
    outside = [c.controller for c in comparisons if c.outside_linear_validity]
    worse = [c.controller for c in comparisons
             if c.unilateral.metrics.get("ise_suspension", 0.0)
             > c.linear.metrics.get("ise_suspension", 0.0)]  # fmt: skip
    return [
        f"The same scenario with the unilateral tyre (`[vehicle] tyre = \"unilateral\"`: the "
        f"tyre cannot pull, the wheel lifts off when the dynamic tyre force exceeds the static "
        f"load W = {', '.join(f'{v:.0f} N' for v in loads.values())}). The "
        f"linear tyre pulls at some instant with {len(outside)} of {len(comparisons)} "
        f"controllers ({', '.join(outside) or 'none'}); with the unilateral tyre the "
        f"suspension ISE is larger for {', '.join(worse) or 'none'}. Airborne: the share of "
        "the metrics window with the wheel off the road (linear: the tyre would pull); peak "
        "load ratio: max |F| / W (worst corner).",
        "",
        format_tyre_table(comparisons),
        "",
        "The linear columns are the paper's model (Tables 1 and 2: a wheel that cannot leave "
        "the road); the unilateral ones are a wheel that can. Where they differ, scenario 3's "
        "figures describe the model, not a car.",
    ]

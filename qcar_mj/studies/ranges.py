"""Verdicts over the choices that matter: the many runs behind `reproduce`'s ranges.

The claims of the paper are checked once on the documented design (`reproduce`). Several
verdicts depend on choices the paper does not make for us; this module reruns them over
those choices with the batch engine (`qcar_mj.studies.sweeps`, in this process: see
`RangeSettings.executor`) and gives each claim the range of its verdict:

- the H∞ design: γ / γ_opt in `HINF_GAMMA_RATIOS`, the design model's tyre damping b_f
  in `HINF_DESIGN_B_F`, with the plant's sprung mass in `HINF_PLANT_M_S` (every
  controller keeps its nominal 600 kg);
- the delay's effect on the sliding-mode controller: the noise floor (what changes the
  criteria by as much without any delay: half and twice the control rate, 1 kg more
  plant mass) and a constant, known delay of `CONSTANT_DELAYS_S`;
- model uncertainty: every controller on plants with m_s in `UNCERTAIN_M_S` and the
  spring (k_s1, k_n1 together) and the damper (b_e, b_c together) scaled by
  `UNCERTAIN_SCALES` (the controllers keep the model file's values);
- a second parameter set (`PARAMETER_SET_B`), plant and nominal model alike.

Every value here that the paper does not print is our choice (the grids are the ones
the audit of issue 11 names). The sweeps are written to ``DIR/sweeps/<name>/`` (each a
Parquet/CSV table, one row per run, and ``sweep.json``, the sweep file's content), so a
second `reproduce` into the same folder resumes instead of rerunning.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from qcar_mj.analysis.metrics import metric_keys
from qcar_mj.analysis.result import RunResult
from qcar_mj.controllers.hinf_margins import (
    ISSUE_DESIGN_B_F_N_S_PER_M,
    ISSUE_PLANT_M_S_KG,
    ISSUE_SUBOPTIMALITIES,
)
from qcar_mj.progress import Task, task
from qcar_mj.scenarios import load_scenario
from qcar_mj.studies.sweeps import parse_sweep, plan_sweep, read_rows, run_sweep

__all__ = [
    "CONSTANT_DELAYS_S",
    "HINF_DESIGN_B_F",
    "HINF_GAMMA_RATIOS",
    "HINF_PLANT_M_S",
    "NOISE_FLOOR_VARIATIONS",
    "PARAMETER_SET_B",
    "PARAMETER_SET_B_SOURCE",
    "QUICK",
    "SPREAD_METRICS",
    "SWEEP_METRICS",
    "UNCERTAIN_M_S",
    "UNCERTAIN_SCALES",
    "RangeRuns",
    "RangeSettings",
    "hinf_variants",
    "nominal_row",
    "relative_spread",
    "run_ranges",
    "run_rows",
    "spread_table",
    "variant_outcomes",
]

#: The H∞ grid (issue 11's, `qcar_mj.controllers.hinf_margins`): γ / γ_opt (the default
#: design is 1.05), the design model's tyre damping b_f (N s/m: the model file's 1000 and
#: none) and the plant's sprung mass (kg; the controllers keep 600 kg).
HINF_GAMMA_RATIOS = ISSUE_SUBOPTIMALITIES
HINF_DESIGN_B_F = ISSUE_DESIGN_B_F_N_S_PER_M
HINF_PLANT_M_S = ISSUE_PLANT_M_S_KG
#: Plant sprung mass (kg) of the uncertainty test (controllers nominal 600 kg).
UNCERTAIN_M_S = (500.0, 600.0, 650.0, 700.0)
#: Scale factors of the plant's spring and damper coefficients (±20 %).
UNCERTAIN_SCALES = (0.8, 1.0, 1.2)
#: Constant, known delays (s) for the delay-effect sweep on scenario 1 (issue 11's).
CONSTANT_DELAYS_S = (0.0, 0.001, 0.005, 0.015, 0.025)
#: The noise floor's variations of scenario 1: (label, dotted keys -> values).
NOISE_FLOOR_VARIATIONS: tuple[tuple[str, dict[str, float]], ...] = (
    ("control rate 500 Hz", {"sim.control_rate_hz": 500.0}),
    ("control rate 2 kHz", {"sim.control_rate_hz": 2000.0, "sim.timestep_s": 0.0005}),
    ("plant m_s + 1 kg", {"vehicle.m_s": 601.0}),
)
#: A second parameter set: a linear quarter car in the style of Chen & Guo (2005),
#: 320/40 kg, 18 kN/m, 1 kN s/m, 200 kN/m, no tyre damping, as issue 11 gives it. We could
#: not confirm these values against the original paper from the material available to us;
#: they are "a documented linear set of the literature as quoted by the issue", our choice.
PARAMETER_SET_B = {
    "m_s": 320.0, "m_u": 40.0, "k_s1": 18000.0, "k_n1": 0.0, "b_e": 1000.0, "b_c": 1000.0,
    "k_f": 200000.0, "b_f": 0.0,
}  # fmt: skip
PARAMETER_SET_B_SOURCE = (
    "linear quarter car after Chen & Guo (2005, constrained H∞ control of active "
    "suspensions) as quoted in issue 11; source not confirmed by us"
)
#: Metrics whose spread the uncertainty test compares.
SPREAD_METRICS = ("itae_suspension", "ise_tyre", "rms_sprung_acc", "max_suspension_travel")


@dataclasses.dataclass(frozen=True)
class RangeSettings:
    """What the range sweeps run (the defaults are the report's; tests shrink them)."""

    duration_s: float = 10.0
    gamma_ratios: tuple[float, ...] = HINF_GAMMA_RATIOS
    design_b_f: tuple[float, ...] = HINF_DESIGN_B_F
    plant_m_s: tuple[float, ...] = HINF_PLANT_M_S
    uncertain_m_s: tuple[float, ...] = UNCERTAIN_M_S
    uncertain_scales: tuple[float, ...] = UNCERTAIN_SCALES
    constant_delays_s: tuple[float, ...] = CONSTANT_DELAYS_S
    parameter_set_b: bool = True
    #: the batches' size is the sweeps' own for this many workers (default one per core)
    workers: int | None = None
    #: ``"serial"``: the batches run in this process, which has the batch engine loaded
    #: once. A process pool per sweep (13 sweeps, ~680 runs, ~10 s of stepping in all)
    #: cost more than it saved on 2 cores: each worker loads numba's cached code, builds
    #: the compiled callbacks and imports pandas (5-8 s wall per pool, measured); our
    #: choice, the same rows bit for bit whatever the executor.
    executor: str = "serial"


#: The smallest grids (a smoke test of the machinery, ``qcar-mj reproduce --quick``).
QUICK = RangeSettings(
    duration_s=2.0, gamma_ratios=(1.05, 1.2), design_b_f=(1000.0,), plant_m_s=(600.0,),
    uncertain_m_s=(600.0, 700.0), uncertain_scales=(1.0,), constant_delays_s=(0.0, 0.005),
)


#: The metrics a range row carries (a quarter car's keys).
SWEEP_METRICS = metric_keys(("fl",))


def _vehicle_base(scenario: str) -> dict[str, float]:
    """The model file's force-law coefficients of the scenario's plant (one corner)."""
    params = load_scenario(scenario).model_params.quarter_car(0)
    return {k: float(getattr(params, k)) for k in ("k_s1", "k_n1", "b_e", "b_c")}


def run_rows(
    name: str,
    base: str,
    controllers: Sequence[str],
    out_dir: Path,
    *,
    fixed: Mapping[str, Any] | None = None,
    grid: Sequence[Mapping[str, Any]] = (),
    settings: RangeSettings = RangeSettings(),
) -> list[dict[str, Any]]:
    """Run one sweep (a sweep file's content as a mapping) and return its rows."""
    folder = out_dir / name
    folder.mkdir(parents=True, exist_ok=True)
    table = {
        "sweep": {"name": name, "base": base, "controllers": list(controllers),
                  "description": f"range sweep of qcar-mj reproduce on {base}"},
        "set": {"sim.duration_s": settings.duration_s, **dict(fixed or {})},
        "grid": [dict(g) for g in grid],
    }  # fmt: skip
    (folder / "sweep.json").write_text(json.dumps(table, indent=2), encoding="utf-8")
    spec = parse_sweep(table, folder / "sweep.toml")
    plan = plan_sweep(spec)
    result = run_sweep(plan, folder, workers=settings.workers, executor=settings.executor,
                       report=False)  # fmt: skip
    if result.interrupted:
        raise KeyboardInterrupt
    rows = sorted(read_rows(folder), key=lambda r: r["run"])
    failed = [r for r in rows if r.get("failed")]
    if failed:
        raise RuntimeError(f"range sweep {name}: {len(failed)} runs failed: {failed[0]['error']}")
    return rows


@dataclasses.dataclass(frozen=True, eq=False)
class RangeRuns:
    """The rows of every range sweep, by what they vary."""

    hinf: dict[str, list[dict[str, Any]]]  # scenario -> rows (γ, b_f, plant m_s)
    uncertain: dict[str, list[dict[str, Any]]]  # scenario -> rows (m_s, spring, damper)
    delays: list[dict[str, Any]]  # smc, scenario 1, constant delays
    noise: list[tuple[str, dict[str, Any]]]  # (label, smc row) on scenario 1
    set_b: dict[str, list[dict[str, Any]]]  # scenario -> rows, every controller
    settings: RangeSettings


def run_ranges(
    out_dir: str | Path,
    scenarios: Sequence[str],
    controllers: Sequence[str],
    settings: RangeSettings = RangeSettings(),
) -> RangeRuns:
    """Run every range sweep into ``out_dir`` (module docstring)."""
    out = Path(out_dir)
    count = len(scenarios) * (3 if settings.parameter_set_b else 2) + 1 + len(
        NOISE_FLOOR_VARIATIONS)
    with task("the range sweeps", count, "sweeps") as sweeps:
        return _run_ranges(out, scenarios, controllers, settings, sweeps)


def _run_ranges(out: Path, scenarios: Sequence[str], controllers: Sequence[str],
                settings: RangeSettings, sweeps: Task) -> RangeRuns:  # fmt: skip
    """`run_ranges`' sweeps, ``sweeps`` (a `qcar_mj.progress.Task`) advanced after each."""
    hinf, uncertain, set_b = {}, {}, {}
    for scenario in scenarios:
        hinf[scenario] = run_rows(
            f"hinf-designs-{scenario}", scenario, ["hinf"], out, settings=settings,
            grid=[
                {"key": "controller.options.hinf.suboptimality",
                 "values": list(settings.gamma_ratios)},
                {"key": "controller.nominal.b_f", "values": list(settings.design_b_f)},
                {"key": "vehicle.m_s", "values": list(settings.plant_m_s)},
            ],
        )  # fmt: skip
        sweeps.advance(detail=f"hinf-designs-{scenario}")
        base = _vehicle_base(scenario)
        scales = settings.uncertain_scales
        uncertain[scenario] = run_rows(
            f"uncertainty-{scenario}", scenario, controllers, out, settings=settings,
            grid=[
                {"key": "vehicle.m_s", "values": sorted({*settings.uncertain_m_s,
                                                         *settings.plant_m_s})},
                {"keys": ["vehicle.k_s1", "vehicle.k_n1"],
                 "values": [[s * base["k_s1"], s * base["k_n1"]] for s in scales]},
                {"keys": ["vehicle.b_e", "vehicle.b_c"],
                 "values": [[s * base["b_e"], s * base["b_c"]] for s in scales]},
            ],
        )  # fmt: skip
        sweeps.advance(detail=f"uncertainty-{scenario}")
        if settings.parameter_set_b:
            fixed = {f"vehicle.{k}": v for k, v in PARAMETER_SET_B.items()}
            fixed.update({f"controller.nominal.{k}": v for k, v in PARAMETER_SET_B.items()})
            set_b[scenario] = run_rows(f"parameter-set-b-{scenario}", scenario, controllers,
                                       out, fixed=fixed, settings=settings)  # fmt: skip
            sweeps.advance(detail=f"parameter-set-b-{scenario}")
    first = scenarios[0]
    delays = run_rows(
        f"constant-delay-{first}", first, ["smc"], out, settings=settings,
        fixed={"delay.type": "constant"},
        grid=[{"key": "delay.delay_s", "values": list(settings.constant_delays_s)}],
    )  # fmt: skip
    sweeps.advance(detail=f"constant-delay-{first}")
    noise = []
    for i, (label, changes) in enumerate(NOISE_FLOOR_VARIATIONS):
        rows = run_rows(f"noise-floor-{first}-{i + 1}", first, ["smc"], out, fixed=changes,
                        settings=settings)  # fmt: skip
        noise.append((label, rows[0]))
        sweeps.advance(detail=f"noise-floor-{first}-{i + 1}")
    return RangeRuns(hinf, uncertain, delays, noise, set_b, settings)


def nominal_row(rows: Sequence[Mapping[str, Any]], controller: str, m_s: float = 600.0
                ) -> Mapping[str, Any]:  # fmt: skip
    """The uncertainty sweep's row of the nominal spring and damper at plant ``m_s``."""
    candidates = [r for r in rows if r["controller"] == controller
                  and math.isclose(r["vehicle.m_s"], m_s)]  # fmt: skip
    # the middle spring and damper value of the grid is the model file's (scale 1)
    springs = sorted({r["vehicle.k_s1"] for r in candidates})
    dampers = sorted({r["vehicle.b_e"] for r in candidates})
    spring, damper = springs[len(springs) // 2], dampers[len(dampers) // 2]
    return next(r for r in candidates
                if r["vehicle.k_s1"] == spring and r["vehicle.b_e"] == damper)  # fmt: skip


def hinf_variants(runs: RangeRuns) -> list[tuple[float, float, float]]:
    """Every (γ/γ_opt, design b_f, plant m_s) of the H∞ sweep, in plan order."""
    rows = next(iter(runs.hinf.values()))
    return [(r["controller.options.hinf.suboptimality"], r["controller.nominal.b_f"],
             r["vehicle.m_s"]) for r in rows]  # fmt: skip


def variant_outcomes(runs: RangeRuns, variant: tuple[float, float, float]
                     ) -> dict[tuple[str, str], RunResult]:  # fmt: skip
    """Runs of one H∞ variant, keyed like `reproduce`'s outcomes: (scenario, controller).

    The sliding-mode controller's runs are those of the same plant m_s (nominal spring
    and damper) from the uncertainty sweep.
    """
    _ratio, _b_f, m_s = variant
    out: dict[tuple[str, str], RunResult] = {}
    for scenario, rows in runs.hinf.items():
        row = next(r for r in rows if (r["controller.options.hinf.suboptimality"],
                                       r["controller.nominal.b_f"], r["vehicle.m_s"]) == variant)
        out[(scenario, "hinf")] = RunResult.from_row(row, SWEEP_METRICS)
        out[(scenario, "smc")] = RunResult.from_row(
            nominal_row(runs.uncertain[scenario], "smc", m_s), SWEEP_METRICS)
    return out


def relative_spread(values: Sequence[float]) -> float:
    """(max − min) / |median| of a metric over the uncertainty grid (inf if median 0)."""
    ordered = sorted(values)
    median = ordered[len(ordered) // 2]
    return (ordered[-1] - ordered[0]) / abs(median) if median else math.inf


def spread_table(rows: Sequence[Mapping[str, Any]], controllers: Sequence[str]) -> dict:
    """Per controller: runs, runs that kept stability, and each `SPREAD_METRICS` spread."""
    out = {}
    for controller in controllers:
        mine = [r for r in rows if r["controller"] == controller]
        entry = {"runs": len(mine), "kept_stability": sum(bool(r["kept_stability"]) for r in mine)}
        for metric in SPREAD_METRICS:
            values = [float(r[metric]) for r in mine]
            entry[metric] = {"min": min(values), "max": max(values),
                             "relative_spread": relative_spread(values)}  # fmt: skip
        out[controller] = entry
    return out

"""Reproducing the paper's Tables 1 and 2 and checking each of its claims.

Runs the paper's three scenarios (and their parameter-uncertainty variants) with the
sliding-mode controller and the baselines, tabulates ISE, ITSE, IAE and ITAE of the
suspension and tyre deflections beside the paper's published values, and checks each
claim of the paper against our numbers. Nothing here is tuned: parameters, gains and the
delay profile are the documented choices of the scenario files and controllers.

Windows: every scenario runs `WINDOW_S` (10 s) here, whatever its file says (the bundled
paper-1 and paper-2 files keep 5 s for ``qcar-mj run``); the paper's own Table 1 rules
out 5 s (`window_bounds`). The 5 s figures are kept: the metrics over [0, 5] s of the same
runs (causal, and ITSE/ITAE weigh t from 0, so they equal a 5 s run's) and the claims on
them. With ``ranges`` the claims get the range of their verdict over the choices that
matter (`qcar_mj.studies.ranges`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence

import numpy as np

from qcar_mj import background
from qcar_mj.analysis.lyapunov import LyapunovAudit, audit
from qcar_mj.analysis.metrics import Metrics, compute_metrics
from qcar_mj.analysis.result import RunResult, max_travel_m
from qcar_mj.analysis.verdict import KEPT_STABILITY, growth_ratio, judge
from qcar_mj.controllers.hinf_margins import hinf_margin_table
from qcar_mj.controllers.registry import CONTROLLER_NAMES
from qcar_mj.experiment import run_scenario
from qcar_mj.progress import task
from qcar_mj.scenarios import PAPER_SCENARIOS, Scenario, load_scenario
from qcar_mj.studies import ranges as rng
from qcar_mj.studies.ranges import SWEEP_METRICS, RangeRuns, RangeSettings
from qcar_mj.studies.tyre import TyreComparison, compare_tyres
from qcar_mj.vehicle.params import TYRE_LINEAR

__all__ = [
    "BOUNDARY_LAYERS",
    "CONTROLLERS",
    "CRITERIA",
    "DEFLECTIONS",
    "HINF_VARIANTS",
    "PAPER_TABLES",
    "SHORT_WINDOW_S",
    "UNCERTAIN_SUFFIX",
    "UNCHANGED_RELATIVE_TOLERANCE",
    "WINDOW_S",
    "Claim",
    "Reproduction",
    "attach_ranges",
    "audit_smc_runs",
    "available_hinf_variants",
    "check_claims",
    "delay_changes",
    "delay_effect",
    "error_comparisons",
    "hinf_variant_table",
    "reproduce",
    "short_summary",
    "short_tables",
    "tables_of",
    "uncertainty_verdict",
    "window_bounds",
    "with_duration",
]

CONTROLLERS = ("smc", "hinf", "lqr", "skyhook", "passive")
#: H∞ designs the claims compare the sliding-mode controller against, in order; the first
#: is the primary one (claim keys without a suffix), the others add claims keyed
#: ``<claim>_vs_<name>``. A name the controller registry lacks is skipped with a note
#: (``"hinf-delay"``, the delay-aware design of issue 11 item 3, until it is merged).
HINF_VARIANTS = ("hinf", "hinf-delay")
#: Metrics window of every scenario (s): our choice, justified by `window_bounds`.
WINDOW_S = 10.0
#: The earlier window (s) of scenarios 1 and 2, kept as a second table.
SHORT_WINDOW_S = 5.0
#: Boundary layers φ (one value for all four z_i, in m and m/s) of the sliding-mode
#: variants that show convergence without condition (14): our choice, two sizes.
BOUNDARY_LAYERS = (0.01, 0.05)
CRITERIA = ("ise", "itse", "iae", "itae")
DEFLECTIONS = ("suspension", "tyre")
UNCERTAIN_SUFFIX = "-uncertain"

#: The paper's Table 1 (suspension deflection) and Table 2 (tyre deflection), as printed:
#: (ISE, ITSE, IAE, ITAE) per controller and scenario.
PAPER_TABLES: dict[str, dict[tuple[str, str], tuple[float, float, float, float]]] = {
    "suspension": {
        ("smc", "paper-1"): (1.65e-4, 1.02e-4, 0.0179, 0.0218),
        ("smc", "paper-2"): (1.65e-4, 1.02e-4, 0.0179, 0.0218),
        ("smc", "paper-3"): (1.9340, 9.2721, 3.9000, 19.2931),
        ("hinf", "paper-1"): (0.0011, 0.0046, 0.0944, 0.4259),
        ("hinf", "paper-2"): (0.0031, 0.0231, 0.1421, 0.8927),
        ("hinf", "paper-3"): (136.72, 1.11e3, 26.796, 186.67),
    },
    "tyre": {
        ("smc", "paper-1"): (1.16e-4, 1.75e-5, 0.0089, 0.0084),
        ("smc", "paper-2"): (1.16e-4, 1.75e-5, 0.0089, 0.0084),
        ("smc", "paper-3"): (0.0633, 0.2411, 0.6790, 3.0848),
        ("hinf", "paper-1"): (1.76e-4, 2.98e-4, 0.0275, 0.1075),
        ("hinf", "paper-2"): (4.09e-4, 0.0022, 0.0478, 0.2778),
        ("hinf", "paper-3"): (17.0482, 143.373, 8.8235, 62.850),
    },
}

#: "Unchanged by the delay": every criterion of the sliding-mode controller within this
#: relative difference between scenarios 1 and 2 (the paper prints identical values).
UNCHANGED_RELATIVE_TOLERANCE = 0.01


@dataclasses.dataclass(frozen=True)
class Claim:
    """One claim of the paper, checked against our numbers."""

    key: str
    text: str
    held: bool
    evidence: str
    #: "held", "not held" or "partly held" (``held`` is True only for "held").
    verdict: str = ""
    #: the verdict over the choices that matter (empty when not computed).
    range: str = ""
    #: the verdict differs somewhere within those ranges (None when not computed).
    flips: bool | None = None

    def __post_init__(self) -> None:
        """An empty ``verdict`` follows ``held``."""
        if not self.verdict:
            object.__setattr__(self, "verdict", "held" if self.held else "not held")

    def as_json(self) -> dict:
        """The claim's fields (an entry of ``--json`` ``claims``)."""
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True, eq=False)
class Reproduction:
    """Every run of the reproduction, the tables and the claims."""

    outcomes: Mapping[tuple[str, str], RunResult]
    claims: tuple[Claim, ...]
    audits: Mapping[str, LyapunovAudit] = dataclasses.field(default_factory=dict)
    #: metrics window of the runs (s) and the earlier one, with its metrics and claims
    window_s: float = WINDOW_S
    short_window_s: float | None = None
    short_metrics: Mapping[tuple[str, str], Metrics] = dataclasses.field(default_factory=dict)
    short_claims: tuple[Claim, ...] = ()
    #: sliding-mode variants by label ("z4_zu_sign -1", "boundary layer 0.01"): runs and audits
    variants: Mapping[str, Mapping[str, RunResult]] = dataclasses.field(default_factory=dict)
    variant_audits: Mapping[str, Mapping[str, LyapunovAudit]] = dataclasses.field(
        default_factory=dict)
    #: the claims with the sliding-mode controller built with the sign the proof needs
    z4_claims: tuple[Claim, ...] = ()
    #: the range sweeps (None: not run) and the claims on the second parameter set
    ranges: RangeRuns | None = None
    set_b_claims: tuple[Claim, ...] = ()
    hinf_variants: tuple[str, ...] = ("hinf",)
    notes: tuple[str, ...] = ()
    #: the last scenario (paper-3) with each controller under the linear and the
    #: unilateral tyre (`qcar_mj.studies.tyre`); empty when not run
    tyre_comparisons: tuple[TyreComparison, ...] = ()
    #: `hinf_variant_table` of ``ranges``, made once (its margin table costs ~16 s of CPU)
    #: and read by the claims, the JSON and the report; empty when the ranges were not run
    hinf_table: tuple[dict, ...] = ()

    def hinf_variant_rows(self) -> list[dict]:
        """`hinf_table`, or made from ``ranges`` when this reproduction was built without
        it (empty without ranges)."""
        if self.hinf_table or self.ranges is None:
            return list(self.hinf_table)
        scenarios = [s for s in self.scenarios if not s.endswith(UNCERTAIN_SUFFIX)]
        return hinf_variant_table(self.ranges, scenarios)

    @property
    def scenarios(self) -> tuple[str, ...]:
        """The scenarios run, in order."""
        return tuple(dict.fromkeys(s for s, _ in self.outcomes))

    @property
    def controllers(self) -> tuple[str, ...]:
        """The controllers run, in order."""
        return tuple(dict.fromkeys(c for _, c in self.outcomes))

    def tables(self) -> dict:
        """Our Table 1 and Table 2: ``{deflection: {scenario: {controller: {criterion: v}}}}``."""
        return tables_of(self.outcomes)


def tables_of(outcomes: Mapping[tuple[str, str], RunResult]) -> dict:
    """Table 1 and 2 of the runs: ``{deflection: {scenario: {controller: {criterion: v}}}}``
    (ISE m²s, ITSE m²s², IAE m s, ITAE m s²)."""
    out: dict = {d: {} for d in DEFLECTIONS}
    for (scenario, controller), outcome in outcomes.items():
        metrics = outcome.metrics.as_dict()
        for deflection in DEFLECTIONS:
            out[deflection].setdefault(scenario, {})[controller] = {
                c: metrics[f"{c}_{deflection}"] for c in CRITERIA
            }
    return out


def audit_smc_runs(outcomes: Mapping[tuple[str, str], RunResult]) -> dict[str, LyapunovAudit]:
    """The Lyapunov audit of every sliding-mode run, by scenario."""
    return {
        scenario: audit(outcome.trajectory, outcome.plant_params, outcome.controller_object)
        for (scenario, controller), outcome in outcomes.items()
        if controller == "smc"
    }


def window_bounds() -> list[dict]:
    """Lower bounds on the paper's window T from its own Tables 1-2, per printed row.

    For e ≥ 0 on [0, T]: IAE² ≤ T·ISE (Cauchy-Schwarz), ITSE ≤ T·ISE and ITAE ≤ T·IAE
    (t ≤ T), so T ≥ max(IAE²/ISE, ITSE/ISE, ITAE/IAE).
    """
    out = []
    for deflection in DEFLECTIONS:
        for (controller, scenario), (ise_, itse_, iae_, itae_) in PAPER_TABLES[deflection].items():
            ratios = {"IAE²/ISE": iae_**2 / ise_, "ITSE/ISE": itse_ / ise_,
                      "ITAE/IAE": itae_ / iae_}  # fmt: skip
            out.append({"deflection": deflection, "controller": controller, "scenario": scenario,
                        **ratios, "bound_s": max(ratios.values())})  # fmt: skip
    return out


def error_comparisons(tables: dict, scenarios: Sequence[str], hinf: str = "hinf") -> list[tuple]:
    """(scenario, deflection, criterion, smc, hinf, smc lower) for every table cell."""
    out = []
    for scenario in scenarios:
        for deflection in DEFLECTIONS:
            for criterion in CRITERIA:
                a = tables[deflection][scenario]["smc"][criterion]
                b = tables[deflection][scenario][hinf][criterion]
                out.append((scenario, deflection, criterion, a, b, a < b))
    return out


def delay_changes(tables: dict, one: str, two: str) -> dict[str, float]:
    """Relative change of each criterion of the sliding-mode controller from ``one`` to ``two``."""
    out = {}
    for name in DEFLECTIONS:
        a, b = tables[name][one]["smc"], tables[name][two]["smc"]
        for c in CRITERIA:
            out[f"{name} {c.upper()}"] = abs(b[c] - a[c]) / abs(a[c]) if a[c] else math.inf
    return out


def _finite_time_claim(audits: Mapping[str, LyapunovAudit], scenarios: Sequence[str]) -> Claim:
    """The claim of finite-time stability, from the Lyapunov audits of the smc runs."""
    audited = [s for s in scenarios if s in audits]
    parts = []
    for s in audited:
        a = audits[s]
        failed = [f"k_{c.index} = {c.gain:g} <= w_{c.index} = {c.max_abs:.3g}"
                  for c in a.checks if not c.holds]  # fmt: skip
        settle = "never" if a.settle_time_s is None else f"from {a.settle_time_s:.3g} s"
        verdict = "holds" if not failed else f"fails ({', '.join(failed)})"
        text = (f"{s}: condition (14) {verdict}; V below {a.v_threshold:g} {settle}, "
                f"final V = {float(a.V[-1]):.3g}")  # fmt: skip
        if math.isfinite(a.residual_zs_amplitude_m):
            text += (f" ({100 * a.final_v_velocity_share:.0f} % of it ½z_2²+½z_4²; "
                     f"residual max abs z_s {1e3 * a.residual_zs_amplitude_m:.3g} mm)")  # fmt: skip
        parts.append(text)
    structural = next((audits[s].structural for s in audited if audits[s].structural), None)
    lead = ""
    if structural is not None:
        lead = (
            "The proof's condition (14) cannot hold for any gains: w_2 ≥ (m_u/m_s) k_4 = "
            f"{structural.w2_lower:.3g} (measured max abs u_2/m_s {structural.u2_over_ms_max:.3g})"
            f" and w_4 ≥ (m_s/m_u) k_2 = {structural.w4_lower:.3g} (measured max abs u_1/m_u "
            f"{structural.u1_over_mu_max:.3g}) give k_4 > w_4 ≥ (m_s/m_u) k_2 > k_4; α̇ is an "
            "impulse at each sgn switch; V = 0 is not invariant while the road moves. (14) is "
            "only sufficient, so convergence is measured separately: "
        )
    return Claim(
        "smc_finite_time_stability",
        "With k_1..k_4 = 1 the sliding-mode controller satisfies the stability condition "
        "(14) and drives V of eq. (6) to zero in finite time (eq. (21)-(22)).",
        bool(audited) and all(
            audits[s].condition_14_holds and audits[s].settle_time_s is not None
            for s in audited),
        lead + "; ".join(parts),
    )  # fmt: skip


def check_claims(
    outcomes: Mapping[tuple[str, str], RunResult],
    scenarios: Sequence[str] = PAPER_SCENARIOS,
    audits: Mapping[str, LyapunovAudit] | None = None,
    hinf_variants: Sequence[str] = ("hinf",),
) -> tuple[Claim, ...]:
    """Check the paper's claims on the runs (keys: (scenario, controller)).

    ``audits`` (Lyapunov audits of the sliding-mode runs, by scenario) add the claim of
    finite-time stability; without them it is not checked. ``hinf_variants``: the H∞
    designs to compare against (each must have runs in ``outcomes``; the first gives
    the claims their plain keys, the others add ``<key>_vs_<name>`` claims). Runs may be
    `RunResult` of exact runs or of a sweep's rows (`RunResult.from_row`).
    """
    tables = tables_of(outcomes)
    claims = []
    if audits:
        claims.append(_finite_time_claim(audits, scenarios))
    for index, hinf in enumerate(hinf_variants):
        suffix = "" if index == 0 else f"_vs_{hinf}"
        label = "H∞" if index == 0 else f"H∞ ({hinf})"
        claims += _hinf_claims(outcomes, tables, scenarios, hinf, suffix, label)

    changes = delay_changes(tables, scenarios[0], scenarios[1])
    worst = max(changes, key=changes.get)
    over = [k for k, v in changes.items() if v > UNCHANGED_RELATIVE_TOLERANCE]
    claims.append(Claim(
        "smc_unchanged_by_delay",
        "The sliding-mode controller's errors are unchanged by the delay (Tables 1-2 print "
        "identical values for scenarios 1 and 2).",
        not over,
        f"largest relative change scenario 1 → 2: {worst} {100 * changes[worst]:.2f} % "
        f"(tolerance {100 * UNCHANGED_RELATIVE_TOLERANCE:g} %); per criterion: "
        + ", ".join(f"{k} {100 * v:.3g} %" for k, v in changes.items()),
    ))  # fmt: skip

    uncertain = [
        s + UNCERTAIN_SUFFIX for s in scenarios if (s + UNCERTAIN_SUFFIX, "smc") in outcomes
    ]
    if uncertain:
        kept = {s: outcomes[(s, "smc")].kept_stability for s in uncertain}
        others = sorted({c for (s, c) in outcomes if s in uncertain and c != "smc"})
        also = [c for c in others if all(outcomes[(s, c)].kept_stability for s in uncertain)]
        claims.append(Claim(
            "smc_robust_to_mass_uncertainty",
            "The sliding-mode controller keeps the suspension stable despite model "
            "uncertainty (plant m_s = 700 kg, controller nominal 600 kg).",
            all(kept.values()),
            "; ".join(f"{s}: {outcomes[(s, 'smc')].verdict}" for s in uncertain)
            + (f". Does not discriminate: {', '.join(also)} also keep stability in all of them"
               if also else ""),
        ))  # fmt: skip
    return tuple(claims)


def _hinf_claims(outcomes, tables, scenarios, hinf, suffix, label) -> list[Claim]:
    """The three claims against one H∞ design (errors, stability under delay, effort in
    N); keys end in ``suffix``, texts name the design ``label``."""
    claims = []
    comparisons = error_comparisons(tables, scenarios, hinf)
    lost = [c for c in comparisons if not c[5]]
    claims.append(Claim(
        "smc_lower_errors_than_hinf" + suffix,
        f"The sliding-mode controller has lower ISE, ITSE, IAE and ITAE than {label} for both "
        "deflections in every scenario (Tables 1-2).",
        not lost,
        f"{len(comparisons) - len(lost)} of {len(comparisons)} comparisons hold"
        + ("" if not lost else "; fails: " + "; ".join(
            f"{s} {d} {c.upper()}: smc {a:.3g} vs {hinf} {b:.3g}" for s, d, c, a, b, _ in lost)),
    ))  # fmt: skip

    smc2, hinf2 = outcomes[(scenarios[1], "smc")], outcomes[(scenarios[1], hinf)]
    hinf_lost, smc_kept = not hinf2.kept_stability, smc2.kept_stability
    claims.append(Claim(
        "hinf_unstable_under_delay" + suffix,
        f"Under the time-varying delay of scenario 2, {label} loses stability (its states tend "
        "to infinity) while the sliding-mode controller does not (Figures 7-10).",
        hinf_lost and smc_kept,
        f"{hinf}: {hinf2.verdict}; smc: {smc2.verdict}",
    ))  # fmt: skip

    effort = []
    for scenario in scenarios:
        a, b = outcomes[(scenario, "smc")].metrics, outcomes[(scenario, hinf)].metrics
        effort.append((scenario, a.rms_control, b.rms_control, a.max_control, b.max_control))
    rms_ok = all(e[1] < e[2] for e in effort)
    peak_ok = all(e[3] < e[4] for e in effort)
    verdict = "held" if rms_ok and peak_ok else ("not held" if not (rms_ok or peak_ok)
                                                 else "partly held")  # fmt: skip
    claims.append(Claim(
        "smc_less_control_effort" + suffix,
        f"The sliding-mode controller needs less control effort than {label} (Figures 5, 10, 14).",
        verdict == "held",
        f"in RMS {'held' if rms_ok else 'NOT held'}, in peak {'held' if peak_ok else 'NOT held'}: "
        + "; ".join(f"{s}: RMS smc {a:.4g} N vs {hinf} {b:.4g} N, peak {c:.4g} N vs {d:.4g} N"
                    for s, a, b, c, d in effort),
        verdict=verdict,
    ))  # fmt: skip
    return claims


def with_duration(scenario: Scenario, duration_s: float, **options: dict) -> Scenario:
    """The scenario run for ``duration_s`` (whole run as metrics window), with
    ``options`` replacing controller option tables (``smc={"z4_zu_sign": -1}``)."""
    table = dict(scenario.controller_options)
    table.update(options)
    return dataclasses.replace(
        scenario, settings=dataclasses.replace(scenario.settings, duration_s=duration_s),
        metrics_window_s=None, controller_options=table,
    )  # fmt: skip


def short_summary(outcome: RunResult, end_s: float) -> RunResult:
    """The run cut at ``end_s``: its metrics over [0, end_s], its growth ratio there (inf
    if the whole run diverged) and its verdict."""
    n = int(np.searchsorted(outcome.trajectory.t, end_s + 1e-9, side="right"))
    cut = outcome.trajectory.take(slice(0, n))
    metrics = compute_metrics(outcome.trajectory, outcome.plant_params, (None, end_s))
    diverged = outcome.diverged and len(cut) == len(outcome.trajectory)
    ratio = growth_ratio(cut.suspension_deflection_m, outcome.diverged)
    travel = max_travel_m(metrics)
    verdict = judge(status=outcome.status, diverged=diverged, growth_ratio=ratio,
                    max_travel_m=travel)  # fmt: skip
    return dataclasses.replace(
        outcome, metrics=metrics, verdict=verdict, samples=len(cut), growth_ratio=ratio,
        max_travel_m=travel, trajectory=cut,
    )  # fmt: skip


def available_hinf_variants(names: Sequence[str]) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(the names the registry has, a note per name it lacks)."""
    have = tuple(n for n in names if n in CONTROLLER_NAMES)
    notes = tuple(f"H∞ variant '{n}' is not in the controller registry of this build: its "
                  "claims are skipped" for n in names if n not in CONTROLLER_NAMES)  # fmt: skip
    return have, notes


def reproduce(
    scenarios: Sequence[str] = PAPER_SCENARIOS,
    controllers: Sequence[str] = CONTROLLERS,
    *,
    uncertain: bool = True,
    progress: Callable[[str, str, RunResult], None] | None = None,
    on_run: Callable[[Scenario, str], Callable | None] | None = None,
    window_s: float = WINDOW_S,
    short_window_s: float | None = SHORT_WINDOW_S,
    hinf_variants: Sequence[str] = HINF_VARIANTS,
    variants: bool = True,
    ranges_dir: str | None = None,
    range_settings: RangeSettings | None = None,
    tyres: bool = True,
    while_sweeping: Callable[[Mapping[tuple[str, str], RunResult]], None] | None = None,
) -> Reproduction:
    """Run every scenario (and its uncertain variant) with every controller.

    Parameters
    ----------
    window_s
        duration and metrics window of every run (s).
    short_window_s
        the second, earlier window (s) for the second table; None: none.
    hinf_variants
        the H∞ designs to compare against (`HINF_VARIANTS`; missing ones
        are skipped with a note).
    variants
        also run the sliding-mode controller with z4_zu_sign = -1 and with the
        boundary layers `BOUNDARY_LAYERS` (audited).
    ranges_dir
        where the range sweeps go (`qcar_mj.studies.ranges`); None: no ranges.
    range_settings
        their grids (default `RangeSettings` with ``window_s``).
    tyres
        also run the last scenario (paper-3, whose wheel would leave the road) with
        every controller under the unilateral tyre beside the linear one.
    while_sweeping
        called with the exact runs ((scenario, controller) → run) once this process's
        runs are done, before it waits for the range sweeps: work that needs only the
        runs (the report's figures) done while the sweeps finish in their child.
    """
    hinf_names, notes = available_hinf_variants(hinf_variants)
    controllers = tuple(controllers) + tuple(n for n in hinf_names if n not in controllers)
    names = list(scenarios) + ([s + UNCERTAIN_SUFFIX for s in scenarios] if uncertain else [])
    # the range sweeps (batches, no recording) go on in a forked child beside the runs here
    sweeps = None
    if ranges_dir is not None:
        settings = range_settings or RangeSettings(duration_s=window_s)
        sweeps = background.start("the range sweeps", ranges_and_margins, ranges_dir,
                                  scenarios, settings)  # fmt: skip
    try:
        return _reproduce(scenarios, controllers, names, hinf_names, notes, sweeps,
                          progress=progress, on_run=on_run, window_s=window_s,
                          short_window_s=short_window_s, variants=variants,
                          tyres=tyres, while_sweeping=while_sweeping)  # fmt: skip
    finally:
        if sweeps is not None:
            sweeps.cancel()


def ranges_and_margins(ranges_dir: str, scenarios: Sequence[str], settings: RangeSettings
                       ) -> tuple[RangeRuns, tuple[dict, ...]]:  # fmt: skip
    """The range sweeps (`qcar_mj.studies.ranges.run_ranges`) and the H∞ variant table
    (`hinf_variant_table`) made from them."""
    runs = rng.run_ranges(ranges_dir, scenarios, CONTROLLERS, settings)
    return runs, tuple(hinf_variant_table(runs, scenarios))


def _reproduce(scenarios, controllers, names, hinf_names, notes, sweeps, *, progress, on_run,
               window_s, short_window_s, variants, tyres,
               while_sweeping) -> Reproduction:  # fmt: skip
    """`reproduce`'s work in this process; ``sweeps``: the range sweeps' `Background`."""
    outcomes: dict[tuple[str, str], RunResult] = {}
    with task("Tables 1-2: exact runs", len(names) * len(controllers), "runs") as exact:
        for name in names:
            scenario = with_duration(load_scenario(name), window_s)
            for controller in controllers:
                on_block = on_run(scenario, controller) if on_run is not None else None
                outcome = run_scenario(scenario, controller, on_block=on_block)
                outcomes[(name, controller)] = outcome
                exact.advance(detail=f"{name} {controller}")
                if progress is not None:
                    progress(name, controller, outcome)
    audits = audit_smc_runs(outcomes)
    claims = check_claims(outcomes, scenarios, audits, hinf_names)

    short_metrics, short_claims = {}, ()
    if short_window_s is not None and short_window_s < window_s:
        summaries = {k: short_summary(o, short_window_s) for k, o in outcomes.items()}
        short_metrics = {k: v.metrics for k, v in summaries.items()}
        short_claims = check_claims(summaries, scenarios, None, hinf_names)

    smc_variants: dict[str, dict[str, RunResult]] = {}
    variant_audits: dict[str, dict[str, LyapunovAudit]] = {}
    z4_claims: tuple[Claim, ...] = ()
    if variants:
        options = {"z4_zu_sign -1": {"z4_zu_sign": -1}}
        options.update({f"boundary layer {phi:g}": {"boundary_layer": phi}
                        for phi in BOUNDARY_LAYERS})  # fmt: skip
        variants_task = task("the SMC's variants: runs and Lyapunov audits",
                             len(options) * len(scenarios), "runs")  # fmt: skip
        for label, opts in options.items():
            runs = {}
            for name in scenarios:
                scenario = with_duration(load_scenario(name), window_s, smc=opts)
                runs[name] = run_scenario(scenario, "smc")
                variants_task.advance(detail=f"{name} smc ({label})")
                if progress is not None:
                    progress(name, f"smc ({label})", runs[name])
            smc_variants[label] = runs
            variant_audits[label] = {
                s: audit(o.trajectory, o.plant_params, o.controller_object) for s, o in runs.items()
            }
        variants_task.close()
        flipped = dict(outcomes)
        flipped.update({(s, "smc"): o for s, o in smc_variants["z4_zu_sign -1"].items()})
        z4_claims = check_claims(flipped, scenarios, variant_audits["z4_zu_sign -1"], hinf_names)

    tyre_comparisons: tuple[TyreComparison, ...] = ()
    if tyres and scenarios:
        scenario = with_duration(load_scenario(scenarios[-1]), window_s)
        # the linear-tyre runs of this scenario are the outcomes already made
        linear = {c: outcomes[(scenarios[-1], c)] for c in controllers
                  if outcomes[(scenarios[-1], c)].plant_params.tyre == TYRE_LINEAR}  # fmt: skip
        tyre_comparisons = compare_tyres(scenario, controllers, linear)  # with its progress
        if progress is not None:
            for c in tyre_comparisons:
                progress(scenarios[-1], f"{c.controller} (unilateral tyre)", c.unilateral)
    if while_sweeping is not None:
        while_sweeping(outcomes)
    range_runs, set_b_claims, hinf_table = None, (), ()
    if sweeps is not None:
        range_runs, hinf_table = sweeps.result()
        claims = attach_ranges(claims, range_runs, scenarios, outcomes, smc_variants,
                               variant_audits, short_claims, hinf_table)  # fmt: skip
        if range_runs.set_b:
            rows = {(s, r["controller"]): RunResult.from_row(r, SWEEP_METRICS)
                    for s, rs in range_runs.set_b.items() for r in rs}  # fmt: skip
            set_b_claims = check_claims(rows, scenarios)
    return Reproduction(
        tyre_comparisons=tyre_comparisons,
        outcomes=outcomes, claims=claims, audits=audits, window_s=window_s,
        short_window_s=short_window_s if short_metrics else None,
        short_metrics=short_metrics, short_claims=short_claims, variants=smc_variants,
        variant_audits=variant_audits, z4_claims=z4_claims, ranges=range_runs,
        set_b_claims=set_b_claims, hinf_variants=hinf_names, notes=notes,
        hinf_table=hinf_table,
    )  # fmt: skip


def hinf_variant_table(runs: RangeRuns, scenarios: Sequence[str]) -> list[dict]:
    """Per H∞ variant (γ/γ_opt, design b_f, plant m_s): its delay margin and the three
    H∞ claims on its runs (the sliding-mode runs at the same plant m_s)."""
    out = []
    variants = list(rng.hinf_variants(runs))
    # each design's margin on each variant's plant (its m_s; the plant's b_f), one design
    # per (γ/γ_opt, b_f)
    with task("the H∞ designs' delay margins (the margin table)"):
        margins = {(c.suboptimality, c.design_b_f_N_s_per_m, c.plant_m_s_kg): c.delay_margin_s
                   for c in hinf_margin_table(*(sorted({v[i] for v in variants})
                                               for i in range(3)))}  # fmt: skip
    for variant in variants:
        ratio, b_f, m_s = variant
        margin = margins[(float(ratio), float(b_f), float(m_s))]
        runs_v = rng.variant_outcomes(runs, variant)
        tables = tables_of(runs_v)
        wins = sum(c[5] for c in error_comparisons(tables, scenarios))
        claims = {c.key: c for c in check_claims(runs_v, scenarios)}
        two = runs_v[(scenarios[1], "hinf")]
        out.append({
            "gamma_ratio": ratio, "design_b_f": b_f, "plant_m_s": m_s,
            "delay_margin_s": margin if math.isfinite(margin) else None,
            "hinf_scenario2": two.verdict.word, "hinf_scenario2_growth": two.growth_ratio,
            "smc_wins": wins, "comparisons": len(error_comparisons(tables, scenarios)),
            "verdicts": {k: c.verdict for k, c in claims.items()
                         if k in ("smc_lower_errors_than_hinf", "hinf_unstable_under_delay",
                                  "smc_less_control_effort")},
            "rms_control": {s: (runs_v[(s, "smc")].metrics.rms_control,
                                runs_v[(s, "hinf")].metrics.rms_control) for s in scenarios},
            "max_control": {s: (runs_v[(s, "smc")].metrics.max_control,
                                runs_v[(s, "hinf")].metrics.max_control) for s in scenarios},
        })  # fmt: skip
    return out


def _count_text(rows: list[dict], key: str) -> tuple[str, bool]:
    """("n held, m not held of k H∞ variants", whether the verdict differs among them)."""
    verdicts = [r["verdicts"][key] for r in rows]
    kinds = sorted(set(verdicts))
    text = ", ".join(f"{verdicts.count(k)} {k}" for k in kinds) + f" of {len(rows)} H∞ variants"
    return text, len(kinds) > 1


def _variant_name(r: dict) -> str:
    """An H∞ variant as text: γ/γ_opt, design b_f (N s/m), plant m_s (kg)."""
    return f"γ/γ_opt {r['gamma_ratio']:g}, b_f {r['design_b_f']:g}, m_s {r['plant_m_s']:g}"


def delay_effect(runs: RangeRuns) -> dict:
    """Relative changes of the sliding-mode controller's criteria on scenario 1: the noise
    floor (without delay) and each constant known delay, against the delay-free run."""
    def criteria(row):
        return {f"{d} {c.upper()}": float(row[f"{c}_{d}"]) for d in DEFLECTIONS for c in CRITERIA}

    zero = next(r for r in runs.delays if r["delay.delay_s"] == 0.0)
    ref = criteria(zero)

    def change(row):
        values = criteria(row)
        return {k: abs(values[k] - ref[k]) / abs(ref[k]) for k in ref}

    return {
        "noise_floor": {label: change(row) for label, row in runs.noise},
        "constant_delay": {float(r["delay.delay_s"]): change(r) for r in runs.delays
                           if r["delay.delay_s"] != 0.0},
    }  # fmt: skip


def uncertainty_verdict(runs: RangeRuns, scenarios: Sequence[str]) -> tuple[Claim, dict]:
    """Whether the sliding-mode controller's metrics spread less than every baseline's over
    the uncertainty grid (and it keeps stability in every run)."""
    spreads = {s: rng.spread_table(runs.uncertain[s], CONTROLLERS) for s in scenarios}
    wins, total, parts = 0, 0, []
    for s in scenarios:
        table = spreads[s]
        for metric in rng.SPREAD_METRICS:
            smc = table["smc"][metric]["relative_spread"]
            best_other = min(table[c][metric]["relative_spread"] for c in table if c != "smc")
            total += 1
            wins += smc < best_other
        lost = [f"{c} {table[c]['runs'] - table[c]['kept_stability']}" for c in table
                if table[c]["kept_stability"] < table[c]["runs"]]  # fmt: skip
        parts.append(f"{s}: smc spread " + ", ".join(
            f"{m} {100 * table['smc'][m]['relative_spread']:.3g} % (others "
            + "/".join(f"{100 * table[c][m]['relative_spread']:.3g}" for c in table if c != "smc")
            + " %)" for m in rng.SPREAD_METRICS)
            + (f"; runs that lost stability: {', '.join(lost)}" if lost else ""))  # fmt: skip
    verdict = "held" if wins == total else ("not held" if wins == 0 else "partly held")
    n = len(runs.uncertain[scenarios[0]]) // len(CONTROLLERS)
    masses = ", ".join(f"{m:g}" for m in sorted({*runs.settings.uncertain_m_s,
                                                 *runs.settings.plant_m_s}))  # fmt: skip
    scales = ", ".join(f"{x:g}" for x in runs.settings.uncertain_scales)
    claim = Claim(
        "smc_more_robust_than_baselines",
        "Under model uncertainty the sliding-mode controller's performance varies less than "
        f"the baselines' (our test: plant m_s ∈ {{{masses}}} kg, "
        f"spring and damper ×{{{scales}}}, "
        f"{n} plants per controller; controllers nominal).",
        verdict == "held",
        f"smc has the smallest relative spread ((max − min)/median; others in the order "
        f"{', '.join(c for c in CONTROLLERS if c != 'smc')}) in {wins} of {total} "
        "(scenario, metric) cases. " + "; ".join(parts),
        verdict=verdict,
    )  # fmt: skip
    return claim, spreads


def attach_ranges(claims, runs, scenarios, outcomes, smc_variants, variant_audits,
                  short_claims, table=None) -> tuple[Claim, ...]:  # fmt: skip
    """Each claim with the range of its verdict over the choices that matter (``table``:
    `hinf_variant_table` of ``runs``, made here when None)."""
    table = hinf_variant_table(runs, scenarios) if table is None else list(table)
    short = {c.key: c for c in short_claims}
    out = []
    for claim in claims:
        extra, flips = [], False
        if claim.key in ("smc_lower_errors_than_hinf", "hinf_unstable_under_delay",
                         "smc_less_control_effort"):  # fmt: skip
            text, flips = _count_text(table, claim.key)
            extra.append(text)
            if claim.key == "smc_lower_errors_than_hinf":
                wins = [r["smc_wins"] for r in table]
                extra.append(f"smc wins {min(wins)}–{max(wins)} of {table[0]['comparisons']}")
                stable = [r for r in table if r["hinf_scenario2"] == KEPT_STABILITY]
                if stable:
                    w = [r["smc_wins"] for r in stable]
                    extra.append(f"against the designs that keep stability in scenario 2: "
                                 f"{min(w)}–{max(w)}")  # fmt: skip
            if claim.key == "hinf_unstable_under_delay":
                held = [r for r in table if r["verdicts"][claim.key] == "held"]
                extra.append("held only for " + ("; ".join(_variant_name(r) for r in held)
                                                  if held else "none"))  # fmt: skip
                margins = {}
                for r in table:
                    margins.setdefault((r["gamma_ratio"], r["design_b_f"]), []).append(
                        r["delay_margin_s"])
                extra.append("delay margins (linear, constant delay; plant m_s " + "/".join(
                    f"{r['plant_m_s']:g}" for r in table
                    if (r["gamma_ratio"], r["design_b_f"]) == next(iter(margins)))
                    + " kg) " + ", ".join(
                    f"γ/γ_opt {g:g} b_f {b:g}: " + "/".join(
                        "—" if m is None else f"{1e3 * m:.3g}" for m in ms) + " ms"
                    for (g, b), ms in sorted(margins.items())) + "; peak delay 25 ms")  # fmt: skip
        elif claim.key == "smc_unchanged_by_delay":
            effect = delay_effect(runs)
            floor = max(max(v.values()) for v in effect["noise_floor"].values())
            extra.append(f"noise floor {100 * floor:.2g} % (" + ", ".join(
                f"{k} {100 * max(v.values()):.2g} %" for k, v in effect["noise_floor"].items())
                + f"), tolerance {100 * UNCHANGED_RELATIVE_TOLERANCE:g} %")  # fmt: skip
            floors = {k: max(v[k] for v in effect["noise_floor"].values())
                      for k in next(iter(effect["noise_floor"].values()))}  # fmt: skip
            nominal_changes = delay_changes(tables_of(outcomes), scenarios[0], scenarios[1])
            above = [k for k, v in nominal_changes.items()
                     if v > max(UNCHANGED_RELATIVE_TOLERANCE, floors.get(k, 0.0))]  # fmt: skip
            extra.append(f"{len(above)} of {len(nominal_changes)} criteria change by more than "
                         "both the tolerance and their own noise floor")  # fmt: skip
            extra.append("constant known delay, largest change: " + ", ".join(
                f"{1e3 * h:g} ms {100 * max(v.values()):.3g} %"
                for h, v in effect["constant_delay"].items()))  # fmt: skip
            held_masses = []
            for m_s in sorted({r["vehicle.m_s"] for r in runs.uncertain[scenarios[0]]}):
                pair = {(s, "smc"): RunResult.from_row(
                    rng.nominal_row(runs.uncertain[s], "smc", m_s), SWEEP_METRICS)
                        for s in scenarios[:2]}  # fmt: skip
                changes = delay_changes(tables_of(pair), scenarios[0], scenarios[1])
                held_masses.append(all(v <= UNCHANGED_RELATIVE_TOLERANCE
                                       for v in changes.values()))  # fmt: skip
            flips = any(held_masses) != all(held_masses) or any(held_masses) != claim.held
            extra.append(f"held at {sum(held_masses)} of {len(held_masses)} plant masses")
        elif claim.key == "smc_finite_time_stability":
            verdicts = [claim.held]
            for label, audits in variant_audits.items():
                parts = []
                for s, a in audits.items():
                    settle = ("never" if a.settle_time_s is None
                              else f"from {a.settle_time_s:.3g} s")  # fmt: skip
                    parts.append(f"{s} (14) {'holds' if a.condition_14_holds else 'fails'}, "
                                 f"V < {a.v_threshold:g} {settle}, final {float(a.V[-1]):.2g}")
                extra.append(f"{label}: " + "; ".join(parts))
                if label.startswith("z4"):
                    verdicts.append(all(a.condition_14_holds and a.settle_time_s is not None
                                        for a in audits.values()))  # fmt: skip
            flips = len(set(verdicts)) > 1
        elif claim.key == "smc_robust_to_mass_uncertainty":
            kept = {c: all(r["kept_stability"] for s in scenarios for r in runs.uncertain[s]
                           if r["controller"] == c) for c in CONTROLLERS}  # fmt: skip
            extra.append("over the whole uncertainty grid, kept stability in every run: "
                         + ", ".join(f"{c} {'yes' if v else 'no'}" for c, v in kept.items()))
            flips = kept["smc"] != claim.held
        if claim.key in short and short[claim.key].verdict != claim.verdict:
            flips = True
            extra.append(f"with the {SHORT_WINDOW_S:g} s window: {short[claim.key].verdict}")
        elif claim.key in short:
            extra.append(f"same with the {SHORT_WINDOW_S:g} s window")
        out.append(dataclasses.replace(claim, range="; ".join(extra), flips=flips))
    robust, _ = uncertainty_verdict(runs, scenarios)
    out.append(dataclasses.replace(robust, range="one grid, no range", flips=None))
    return tuple(out)


def short_tables(reproduction: Reproduction) -> dict:
    """Tables 1 and 2 over the short window (empty without one)."""
    out: dict = {d: {} for d in DEFLECTIONS}
    for (scenario, controller), metrics in reproduction.short_metrics.items():
        for d in DEFLECTIONS:
            out[d].setdefault(scenario, {})[controller] = {
                c: metrics[f"{c}_{d}"] for c in CRITERIA}
    return out

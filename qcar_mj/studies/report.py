"""The reproduction report: ``DIR/report.md`` with tables, claims, audit and figures."""

from __future__ import annotations

import datetime
import math
import platform
from collections.abc import Mapping
from pathlib import Path

import mujoco
import numpy as np

from qcar_mj.analysis.result import RunResult
from qcar_mj.analysis.verdict import GROWTH_RATIO_LIMIT, PLAUSIBLE_TRAVEL_LIMIT_M
from qcar_mj.controllers.hinf import HInfinityController
from qcar_mj.errors import OutputError
from qcar_mj.outputs import write_text
from qcar_mj.scenarios import PAPER_SCENARIOS
from qcar_mj.studies import figures
from qcar_mj.studies import ranges as rng
from qcar_mj.studies.report_text import (
    format_claims,
    format_claims_side_by_side,
    format_tables,
    ratio_table,
    short_window_table,
)
from qcar_mj.studies.reproduce import (
    BOUNDARY_LAYERS,
    CONTROLLERS,
    UNCERTAIN_SUFFIX,
    UNCHANGED_RELATIVE_TOLERANCE,
    Reproduction,
    delay_effect,
    window_bounds,
)
from qcar_mj.studies.tyre import unilateral_tyre_report
from qcar_mj.version import __version__

__all__ = [
    "CITATION",
    "unilateral_tyre_lines",
    "write_report",
]

#: The paper, as far as its text and the publisher's page say (the text we have prints
#: no authors or venue; the venue is from the publisher's abstract page).
CITATION = (
    '"A novel robust finite time control approach for a nonlinear disturbed '
    'quarter-vehicle suspension system with time delay actuation", *Automatika* 63(4), '
    "627–639 (2022), doi:10.1080/00051144.2022.2059205 (five authors; their names are not "
    "in the text available to us)"
)


def _hinf_delay_lines(reproduction: Reproduction) -> list[str]:
    """The delay-aware H∞ (`hinf-delay`) as designed for each delayed scenario."""
    rows = []
    for (scenario, name), outcome in reproduction.outcomes.items():
        design = getattr(outcome.controller_object, "design", None)
        if name != "hinf-delay" or design is None or not design.h_max_s:
            continue
        margin = design.delay_margin.delay_s
        rows.append(f"| {scenario} | {1e3 * design.h_max_s:.3g} | {design.pade_order} | "
                    f"{design.gamma_optimal:.4g} / {design.gamma_design:.4g} | "
                    f"{1e3 * margin:.3g} |")  # fmt: skip
    if not rows:
        return []
    return [
        "## The delay-aware H∞ baseline (`hinf-delay`)",
        "",
        "In the spirit of ref. [35], which is delay-dependent: the same H∞ problem (outputs, "
        "normalisation, γ = 1.05 γ_opt) on the plant with each actuator's delay replaced by "
        "a Padé approximant of h_max (order 2, our choice: within 1 % of order 3's margin), "
        "h_max the peak of the scenario's delay estimate; the controller runs the Padé model "
        "on the commands it sent, so it needs the same measurements as `hinf`. Without a "
        "delay (scenario 1) it is the `hinf` design. The margin is that of the linear loop "
        "with a constant true delay (necessary, not sufficient, for the time-varying h(t)).",
        "",
        "| scenario | h_max (ms) | Padé order | γ_opt / γ | delay margin (ms) |",
        "|---|---|---|---|---|",
        *rows,
        "",
    ]


def unilateral_tyre_lines(reproduction: Reproduction) -> list[str]:
    """Scenario 3: why it is outside the linear tyre's validity (the peak tyre load ratio
    and travel), then its runs with the unilateral tyre (`qcar_mj.studies.tyre`)."""
    lines = []
    comparisons = reproduction.tyre_comparisons
    if comparisons:
        outside = all(c.outside_linear_validity for c in comparisons)
        lines += [
            f"Scenario 3 (z_r = 0.2 sin(6πt) m, road acceleration amplitude 0.2·(6π)² ≈ "
            f"{0.2 * (6 * math.pi) ** 2:.0f} m/s²) is "
            + ("**outside the linear tyre's validity** with every controller" if outside
               else "outside the linear tyre's validity with some controllers")
            + ": a peak tyre load ratio above 1 means the tyre would have to pull the wheel "
            "down, i.e. the wheel would leave the road. Peak tyre load ratio / peak travel "
            "(m): " + ", ".join(
                f"{c.controller} {max(c.linear.peak_tyre_load_ratio.values()):.3g} / "
                f"{c.linear.metrics['max_suspension_travel']:.3g}" for c in comparisons)
            + ".",
            "",
        ]  # fmt: skip
    return lines + unilateral_tyre_report(reproduction)


#: What `draw_figures` gives: per scenario the figures written, or why they were not.
DrawnFigures = Mapping[str, "list[Path] | OutputError"]


def draw_figures(outcomes: Mapping[tuple[str, str], RunResult], out_dir: str | Path
                 ) -> dict[str, list[Path] | OutputError]:  # fmt: skip
    """The paper's figures of each scenario's runs (``outcomes``: (scenario, controller)
    → run), into ``out_dir/figures``; {} when matplotlib is not installed. They need
    only the exact runs, so ``reproduce`` draws them while its range sweeps finish."""
    drawn: dict[str, list[Path] | OutputError] = {}
    if not figures.figures_available():
        return drawn
    for scenario in PAPER_SCENARIOS:
        runs = {c: o.trajectory for (s, c), o in outcomes.items() if s == scenario}
        if runs:
            try:
                drawn[scenario] = figures.draw_scenario_figures(scenario, runs,
                                                                Path(out_dir) / "figures")
            except OutputError as exc:  # the report is still written, saying so
                drawn[scenario] = exc
    return drawn


def write_report(
    reproduction: Reproduction, out_dir: str | Path, *, rrd_path: Path | None = None,
    drawn: DrawnFigures | None = None,
) -> Path:
    """Write ``out_dir/report.md`` (and the figures, when matplotlib is installed).

    ``drawn``: the figures `draw_figures` already made of these runs; None: drawn here."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    any_outcome = next(iter(reproduction.outcomes.values()))
    lines = [
        "# qcar_mj: reproduction of the paper's Tables 1 and 2",
        "",
        f"The paper: {CITATION}.",
        "",
        f"qcar_mj {__version__}, MuJoCo {mujoco.__version__}, Python "
        f"{platform.python_version()}, {datetime.datetime.now(datetime.UTC):%Y-%m-%d %H:%M} UTC.",
        "",
        "## What was run",
        "",
        "- Plant: `models/quarter_car.xml`, parameters of Sun, Gao & Kaynak (2013) — the "
        'paper prints none ("same as reference [32]"), so they are our documented choice: '
        + ", ".join(f"{k} = {v:g}" for k, v in any_outcome.plant_params.flat_dict().items())
        + " (SI). The `-uncertain` scenarios use a plant m_s = 700 kg with every controller "
        "still designed for 600 kg.",
        "- Road of scenarios 1-2: the bump of eq. (23) with height 0.1 m, length 5 m at "
        "45 km/h — the paper prints eq. (23) without these values: our choice.",
        "- Delay (scenarios 2, 3): h(t) = 15 + 10 sin(πt) ms, a stated choice: the paper's "
        "Figure 6 gives no numbers. Controllers use the true h(t) as their estimate ĥ.",
        f"- MuJoCo RK4 at 1 ms, controllers at 1 kHz; **windows {reproduction.window_s:g} s in "
        "every scenario** (justified below"
        + (f"; the {reproduction.short_window_s:g} s figures are kept as a second table"
           if reproduction.short_window_s else "")
        + "). Integrals of the trapezoidal rule over the samples; ITSE/ITAE weight t from the "
        "run's start.",
        "- The paper's controller exactly as eq. (5), (9), (11) print it, gains k_1..k_4 = 1. "
        "H∞ state feedback (standing in for the paper's ref. [35], which is a delay-dependent "
        "design; `hinf` is delay-free, `hinf-delay` below models the delay), LQR and skyhook "
        "are designed on the linearised model; "
        "nothing is tuned to the paper's numbers. The H∞ design's γ = 1.05 γ_opt is a "
        "convention, not a tuned value, but the scenario-2 verdict depends on it: the ranges "
        "below vary it.",
        "",
        *(f"- Note: {n}" for n in reproduction.notes),
        "",
        "## Why 10 s windows",
        "",
        "For e ≥ 0 on [0, T]: IAE² ≤ T·ISE (Cauchy-Schwarz), ITSE ≤ T·ISE and ITAE ≤ T·IAE, "
        "so the paper's own Tables 1-2 bound its window from below. Per printed row (s):",
        "",
        "| table | controller | scenario | IAE²/ISE | ITSE/ISE | ITAE/IAE | T ≥ |",
        "|---|---|---|---|---|---|---|",
        *(f"| {b['deflection']} | {b['controller']} | {b['scenario']} | {b['IAE²/ISE']:.3g} | "
          f"{b['ITSE/ISE']:.3g} | {b['ITAE/IAE']:.3g} | {b['bound_s']:.3g} |"
          for b in window_bounds()),
        "",
        "The H∞ rows need T ≥ 8.1 s (scenario 1, IAE²/ISE) and ≥ 7.45 s (scenario 2, "
        "ITSE/ISE): 5 s windows cannot have produced them. (The SMC rows, identical in "
        "scenarios 1 and 2, allow shorter windows; scenario 3's rows need about 8-10 s.) "
        "10 s is thus the shortest round window consistent with every row; it remains our "
        "choice.",
        "",
    ]
    hinf = next((o.controller_object for (s, c), o in reproduction.outcomes.items() if c == "hinf"),
                None)
    if isinstance(hinf, HInfinityController):
        lines += ["## The H∞ baseline", "", *_hinf_lines(hinf.describe()), ""]
    lines += _hinf_delay_lines(reproduction)
    lines += [
        f"## Tables 1 and 2 ({reproduction.window_s:g} s windows)",
        "",
        "Each cell: ours / the paper's printed value (the paper has no LQR, skyhook, passive "
        "or uncertain rows). `status`, the run's verdict: kept stability; growing = the "
        "peak deflection of the run's last fifth exceeds "
        f"{GROWTH_RATIO_LIMIT:g}× that of the fifth before; unbounded = the deflection "
        f"passed {PLAUSIBLE_TRAVEL_LIMIT_M:g} m (a loose bound for \"went off to "
        "infinity\", not the 0.08 m stroke of the H∞ design); diverged = stopped by the "
        "divergence bound (thresholds our choice).",
        "",
        format_tables(reproduction),
        "",
        "Ours divided by the paper's:",
        "",
        *ratio_table(reproduction),
        "",
    ]
    if reproduction.short_metrics:
        lines += [f"### The same runs over [0, {reproduction.short_window_s:g}] s", "",
                  *_short_lines(reproduction), ""]
    lines += [
        "## The paper's claims",
        "",
        "Verdict on the documented design, whether it flips within the ranges of our "
        "choices (H∞ γ/γ_opt ∈ {1.01, 1.05, 1.1, 1.2, 1.5}, design b_f ∈ {0, 1000} N s/m, "
        "plant m_s ∈ {600, 650, 700} kg; windows 10 s and 5 s; for the delay claim the noise "
        "floor and a constant known delay; z_4 sign), and the range itself.",
        "",
        format_claims(reproduction.claims),
        "",
    ]
    if reproduction.ranges is not None:
        lines += _range_lines(reproduction)
    if reproduction.z4_claims:
        lines += [
            "## Both z_4 signs",
            "",
            "Eq. (5) prints z_4 = x_4 − α_2 + z_u/m_u; the proof (eq. (7)-(8)) needs "
            "− z_u/m_u. The claims with the sliding-mode controller built each way (every "
            "other run the same):",
            "",
            format_claims_side_by_side({"printed (+1)": reproduction.claims,
                                        "as the proof needs (−1)": reproduction.z4_claims}),
            "",
        ]
        plus = reproduction.tables()["suspension"]
        minus = {s: o.metrics for s, o in reproduction.variants.get("z4_zu_sign -1", {}).items()}
        if minus:
            lines += ["Suspension ISE of the sliding-mode controller, +1 / −1: " + ", ".join(
                f"{s} {plus[s]['smc']['ise']:.4g} / {m.ise_suspension:.4g}"
                for s, m in minus.items()) + " m²s.", ""]  # fmt: skip
    if reproduction.set_b_claims:
        lines += [
            "## A second parameter set",
            "",
            f"Set B: {rng.PARAMETER_SET_B_SOURCE}: "
            + ", ".join(f"{k} = {v:g}" for k, v in rng.PARAMETER_SET_B.items())
            + " (SI), plant and every controller's nominal model alike, the same roads, "
            "delay and gains. Verdicts side by side (set B from the batch engine, no "
            "Lyapunov audit):",
            "",
            format_claims_side_by_side({"set A (documented)": reproduction.claims,
                                        "set B": reproduction.set_b_claims}),
            "",
            *(f"- set B, `{c.key}`: {c.evidence}" for c in reproduction.set_b_claims),
            "",
        ]
    lines += ["## Scenario 3 and the linear tyre", "", *unilateral_tyre_lines(reproduction), ""]
    lines += [
        "## Lyapunov audit of the sliding-mode controller",
        "",
        "The stability proof needs k_i > w_i, the bounds of the lumped terms ω_i of eq. (8); "
        "here ω_i are computed from the true plant signals of each run. What fails is the "
        "proof's condition (14), which is sufficient, not necessary; whether V converges is "
        "measured separately.",
        "",
    ]
    for scenario, result in reproduction.audits.items():
        body = result.format_markdown().split("\n", 1)[1]  # drop its own heading
        lines += [f"### {scenario}", body, ""]
    if reproduction.variant_audits:
        lines += [
            "### Variants: the sign the proof needs, and boundary layers",
            "",
            "Boundary layer φ (sgn replaced by sat(z/φ), φ in m and m/s for all four z_i; "
            f"φ ∈ {{{', '.join(f'{p:g}' for p in BOUNDARY_LAYERS)}}}, our choice): a "
            "continuous law, which can converge only asymptotically, not in finite time. "
            "Condition (14) fails in every variant; V converges where the table says so.",
            "",
            "| variant | scenario | (14) | max abs ω_2 | max abs ω_4 | final V | V < 1e-6 from | "
            "residual max abs z_s (mm) |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for label, audits in reproduction.variant_audits.items():
            for s, a in audits.items():
                settle = "never" if a.settle_time_s is None else f"{a.settle_time_s:.3g} s"
                lines.append(
                    f"| {label} | {s} | {'holds' if a.condition_14_holds else 'fails'} | "
                    f"{a.checks[1].max_abs:.3g} | {a.checks[3].max_abs:.3g} | "
                    f"{float(a.V[-1]):.3g} | {settle} | {1e3 * a.residual_zs_amplitude_m:.3g} |"
                )
        lines.append("")
    lines += ["## Figures", ""]
    failures: list[str] = []
    if figures.figures_available():
        if drawn is None:
            drawn = draw_figures(reproduction.outcomes, out_dir)
        for scenario, paths in drawn.items():
            if isinstance(paths, OutputError):
                failures.append(str(paths))
                lines += [f"(the figures of {scenario} could not be written: {paths})", ""]
                continue
            for path in paths:
                lines.append(f"![{path.stem}](figures/{path.name})")
            lines.append("")
    else:
        lines += [
            "matplotlib is not installed, so no figures were drawn. Install the optional "
            'extra and run again: `pip install "qcar_mj[plots]"` (or `pip install matplotlib`).',
            "",
        ]
    if rrd_path is not None:
        lines += [
            "## Recording",
            "",
            f"Every run is in `{rrd_path.name}` (open with `qcar-mj view {rrd_path.name}`).",
            "",
        ]
    report = write_text(out_dir / "report.md", "\n".join(lines), "report")
    if failures:
        more = f" (and {len(failures) - 1} more scenarios)" if len(failures) > 1 else ""
        raise OutputError(f"{failures[0]}{more}; {report} was written")
    return report


def _short_lines(reproduction: Reproduction) -> list[str]:
    """The short window's table, ours / the paper's, and its claims' verdicts."""
    lines = short_window_table(reproduction)
    lines += ["", "Claims on the short window: " + "; ".join(
        f"`{c.key}` {c.verdict}" for c in reproduction.short_claims) + "."]  # fmt: skip
    return lines


def _range_lines(reproduction: Reproduction) -> list[str]:
    """The verdict ranges: the H∞ variants (delay margins in ms), the delay's effect on
    the sliding-mode controller (%) and each controller's spread under uncertainty."""
    runs = reproduction.ranges
    scenarios = [s for s in reproduction.scenarios if not s.endswith(UNCERTAIN_SUFFIX)]
    table = reproduction.hinf_variant_rows()
    lines = [
        "## Verdict ranges",
        "",
        f"Batch engine (`qcar_mj.studies.ranges`), {runs.settings.duration_s:g} s runs; every "
        "sweep's table is in `sweeps/` beside this report.",
        "",
        "### The H∞ design and the plant mass",
        "",
        "The sliding-mode runs are those of the same plant m_s. Delay margin: the largest "
        "constant input delay the design's linear loop tolerates (scenario 2's delay peaks "
        "at 25 ms).",
        "",
        "| γ/γ_opt | design b_f (N s/m) | plant m_s (kg) | delay margin (ms) | H∞ in scenario 2 | "
        "smc lower errors | H∞ unstable, smc not | less effort (RMS and peak) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in table:
        margin = "—" if r["delay_margin_s"] is None else f"{1e3 * r['delay_margin_s']:.3g}"
        v = r["verdicts"]
        lines.append(
            f"| {r['gamma_ratio']:g} | {r['design_b_f']:g} | {r['plant_m_s']:g} | {margin} | "
            f"{r['hinf_scenario2']} ({r['hinf_scenario2_growth']:.3g}) | "
            f"{r['smc_wins']} of {r['comparisons']} ({v['smc_lower_errors_than_hinf']}) | "
            f"{v['hinf_unstable_under_delay']} | {v['smc_less_control_effort']} |"
        )
    effect = delay_effect(runs)
    keys = list(next(iter(effect["noise_floor"].values())))
    lines += [
        "",
        "### The delay's effect on the sliding-mode controller (scenario 1)",
        "",
        "Relative change of each criterion against the same run without delay: first the "
        "noise floor (changes that are not a delay), then a constant delay that the "
        f"controller knows. The claim's tolerance is {100 * UNCHANGED_RELATIVE_TOLERANCE:g} %.",
        "",
        "| change | " + " | ".join(keys) + " |",
        "|---|" + "---|" * len(keys),
    ]
    for label, values in effect["noise_floor"].items():
        lines.append(f"| {label} | " + " | ".join(f"{100 * values[k]:.2g} %" for k in keys) + " |")
    for h, values in effect["constant_delay"].items():
        lines.append(f"| constant delay {1e3 * h:g} ms | "
                     + " | ".join(f"{100 * values[k]:.3g} %" for k in keys) + " |")
    lines += [
        "",
        "### Model uncertainty: the spread of each controller",
        "",
        "Plants over the grid of m_s × spring (k_s1, k_n1) × damper (b_e, b_c) "
        f"(m_s ∈ {sorted({*runs.settings.uncertain_m_s, *runs.settings.plant_m_s})} kg, "
        f"scales {list(runs.settings.uncertain_scales)}); every controller keeps its nominal "
        "model. Relative spread = (max − min)/median; kept = runs that kept stability.",
        "",
        "| scenario | controller | kept | " + " | ".join(rng.SPREAD_METRICS) + " |",
        "|---|---|---|" + "---|" * len(rng.SPREAD_METRICS),
    ]
    for s in scenarios:
        spread = rng.spread_table(runs.uncertain[s], CONTROLLERS)
        for c, entry in spread.items():
            lines.append(f"| {s} | {c} | {entry['kept_stability']}/{entry['runs']} | " + " | ".join(
                f"{100 * entry[m]['relative_spread']:.3g} % ({entry[m]['min']:.3g}–"
                f"{entry[m]['max']:.3g})" for m in rng.SPREAD_METRICS) + " |")  # fmt: skip
    lines.append("")
    return lines


def _hinf_lines(settings: dict) -> list[str]:
    """The H∞ design as a list: gain K (with its units), γ, delay margin (ms), closed-loop
    poles (1/s) and the output normalisation."""
    design = settings.get("design", {})
    gain = settings["K"]
    units = design.get("K_units", {})
    lines = [
        f"Method: {design.get('method', 'given gain')}, on x = [z_s − z_u, z_u − z_r, ż_s, ż_u] "
        "with ż_r as the disturbance (after Du & Zhang 2007, the paper's ref. [35]).",
        "",
        "- gain K: "
        + ", ".join(f"{k} {v:.5g} {units.get(k, '')}".rstrip() for k, v in gain.items()),
    ]
    if "gamma_optimal" in design:
        lines.append(
            f"- γ: optimal {design['gamma_optimal']:.4g}, design {design['gamma_design']:.4g}, "
            f"achieved (closed-loop H∞ norm) {design['gamma_achieved']:.4g}"
        )
    margin = design.get("delay_margin")
    if margin:
        lines.append(
            f"- largest constant input delay the linear closed loop tolerates: "
            f"{1e3 * margin['delay_s']:.2f} ms (phase margin "
            f"{', '.join(f'{p:.1f}°' for p in margin['phase_margins_deg'])} at "
            f"{', '.join(f'{w:.1f}' for w in margin['crossovers_rad_s'])} rad/s); the "
            "scenarios' delay reaches 25 ms"
        )
    poles = design.get("closed_loop_poles")
    if poles:
        lines.append("- closed-loop poles (1/s): " + ", ".join(
            f"{re:.3g}{im:+.3g}j" for re, im in np.asarray(poles, dtype=float)))  # fmt: skip
    limits = design.get("limits")
    if limits:
        lines.append("- output normalisation: " + ", ".join(
            f"{k} {v:.4g}" for k, v in limits.items() if v is not None))  # fmt: skip
    return lines

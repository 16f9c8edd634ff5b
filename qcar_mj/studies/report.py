"""The reproduction report: ``DIR/report.md`` with tables, claims, audit and figures."""

from __future__ import annotations

import datetime
import platform
from pathlib import Path

import mujoco
import numpy as np

import qcar_mj
from qcar_mj.controllers.hinf import HInfinityController
from qcar_mj.errors import OutputError
from qcar_mj.outputs import write_text
from qcar_mj.scenarios import PAPER_SCENARIOS
from qcar_mj.studies import figures
from qcar_mj.studies.reproduce import (
    CRITERIA,
    DEFLECTIONS,
    PAPER_TABLES,
    Reproduction,
    format_claims,
    format_tables,
)


def ratio_lines(reproduction: Reproduction) -> list[str]:
    """Ours divided by the paper's, per table cell the paper prints."""
    tables = reproduction.tables()
    lines = [
        "| table | controller | scenario | ISE | ITSE | IAE | ITAE |",
        "|---|---|---|---|---|---|---|",
    ]
    for deflection in DEFLECTIONS:
        for (controller, scenario), paper in PAPER_TABLES[deflection].items():
            if scenario not in tables[deflection] or controller not in tables[deflection][scenario]:
                continue
            ours = tables[deflection][scenario][controller]
            cells = " | ".join(f"{ours[c] / p:.3g}×" for c, p in zip(CRITERIA, paper, strict=True))
            number = 1 if deflection == "suspension" else 2
            lines.append(f"| {number} ({deflection}) | {controller} | {scenario} | {cells} |")
    return lines


def write_report(
    reproduction: Reproduction, out_dir: str | Path, *, rrd_path: Path | None = None
) -> Path:
    """Write ``out_dir/report.md`` (and the figures, when matplotlib is installed)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    any_outcome = next(iter(reproduction.outcomes.values()))
    lines = [
        "# qcar_mj: reproduction of the paper's Tables 1 and 2",
        "",
        f"qcar_mj {qcar_mj.__version__}, MuJoCo {mujoco.__version__}, Python "
        f"{platform.python_version()}, {datetime.datetime.now(datetime.UTC):%Y-%m-%d %H:%M} UTC.",
        "",
        "## What was run",
        "",
        "- Plant: `models/quarter_car.xml`, parameters of Sun, Gao & Kaynak (2013) — the "
        'paper prints none ("same as reference [32]"): '
        + ", ".join(f"{k} = {v:g}" for k, v in any_outcome.plant_params.flat_dict().items())
        + " (SI). The `-uncertain` scenarios use a plant m_s = 700 kg with every controller "
        "still designed for 600 kg.",
        "- Delay (scenarios 2, 3): h(t) = 15 + 10 sin(πt) ms, a stated choice: the paper's "
        "Figure 6 gives no numbers. Controllers use the true h(t) as their estimate ĥ.",
        "- MuJoCo RK4 at 1 ms, controllers at 1 kHz; windows 5 s (scenarios 1, 2) and 10 s "
        "(scenario 3). Integrals of the trapezoidal rule over the samples; ITSE/ITAE weight "
        "t from the run's start.",
        "- The paper's controller exactly as eq. (5), (9), (11) print it, gains k_1..k_4 = 1. "
        "H∞ state feedback (standing in for the paper's ref. [35]), LQR and skyhook are "
        "designed on the linearised model; nothing is tuned to the paper's numbers.",
        "",
    ]
    hinf = next((o.controller for (s, c), o in reproduction.outcomes.items() if c == "hinf"), None)
    if isinstance(hinf, HInfinityController):
        lines += ["## The H∞ baseline", "", *_hinf_lines(hinf.describe()), ""]
    lines += [
        "## Tables 1 and 2",
        "",
        "Each cell: ours / the paper's printed value (the paper has no LQR, skyhook, passive "
        "or uncertain rows). `status`: ok = kept stability, growing = the peak deflection "
        "of the run's last fifth exceeds 1.2× that of the fifth before, unbounded = the "
        "deflection passed 0.5 m, diverged = stopped by the divergence bound.",
        "",
        format_tables(reproduction),
        "",
        "Ours divided by the paper's:",
        "",
        *ratio_lines(reproduction),
        "",
        "## The paper's claims",
        "",
        format_claims(reproduction.claims),
        "",
        "## Lyapunov audit of the sliding-mode controller",
        "",
        "The stability proof needs k_i > w_i, the bounds of the lumped terms ω_i of eq. (8); "
        "here ω_i are computed from the true plant signals of each run.",
        "",
    ]
    for scenario, result in reproduction.audits.items():
        body = result.format_markdown().split("\n", 1)[1]  # drop its own heading
        lines += [f"### {scenario}", body, ""]
    lines += ["## Figures", ""]
    failures: list[str] = []
    if figures.figures_available():
        for scenario in PAPER_SCENARIOS:
            runs = {c: o.trajectory for (s, c), o in reproduction.outcomes.items() if s == scenario}
            if not runs:
                continue
            try:
                paths = figures.draw_scenario_figures(scenario, runs, out_dir / "figures")
            except OutputError as exc:  # the report is still written, saying so
                failures.append(str(exc))
                lines += [f"(the figures of {scenario} could not be written: {exc})", ""]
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


def _hinf_lines(settings: dict) -> list[str]:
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

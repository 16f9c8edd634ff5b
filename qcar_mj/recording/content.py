"""The text of a recording: one markdown document per view.

Documents are written narrow enough to read without scrolling sideways in a half-width
view: the metrics of several runs are transposed (one row per metric, with its unit, one
column per run, so the run's name stays in the header), and long explanations are lists,
not table cells.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from typing import Any

import mujoco
import numpy as np
import rerun as rr

from qcar_mj.version import __version__

__all__ = [
    "context_markdown",
    "format_value",
    "metrics_markdown",
    "validation_markdown",
    "window_phrase",
]

#: Metadata sections in the order the context document shows them.
_CONTEXT_SECTIONS = (
    ("params", "Vehicle parameters"),
    ("geometry", "Corner positions"),
    ("road", "Road"),
    ("delay", "Actuator delay"),
    ("controller", "Controller"),
    ("disturbance", "Disturbance F_l"),
    ("settings", "Simulation settings"),
    ("initial_state", "Initial state (deviations from the static equilibrium)"),
)
_VERSION_KEYS = ("qcar_mj_version", "mujoco_version")


def window_phrase(metrics: Sequence[Mapping[str, Any]]) -> str:
    """The metrics window for a heading, from each run's ``duration_s`` (s): ", 10 s
    window", ", windows 5-10 s" when the runs differ, or "" when none says."""
    lengths = sorted({float(m["duration_s"]) for m in metrics
                      if isinstance(m.get("duration_s"), int | float)
                      and math.isfinite(m["duration_s"])})  # fmt: skip
    if not lengths:
        return ""
    if len(lengths) == 1:
        return f", {lengths[0]:g} s window"
    return f", windows {lengths[0]:g}–{lengths[-1]:g} s"


def format_value(value: Any) -> str:
    """A value for a document: 4 significant digits for numbers, JSON for structures."""
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, int | np.integer):
        return str(int(value))
    if isinstance(value, float | np.floating):
        value = float(value)
        return f"{value:.4g}" if math.isfinite(value) else str(value)
    if isinstance(value, str):
        return value
    try:
        return json.dumps(value, default=str)
    except (TypeError, ValueError):
        return str(value)


def context_markdown(
    run_path: str, metadata: Mapping[str, Any], scenario_text: str | None = None
) -> str:
    """The run's static context: versions, model, parameters, road, delay, controller,
    disturbance, settings, any other metadata, and the scenario file."""
    lines = [f"# Run `{run_path}`", "", "## Versions", ""]
    lines.append(f"- qcar_mj {metadata.get('qcar_mj_version', __version__)}")
    lines.append(f"- MuJoCo {metadata.get('mujoco_version', mujoco.__version__)}")
    lines.append(f"- rerun-sdk {rr.__version__}")
    shown = {*_VERSION_KEYS, *(key for key, _ in _CONTEXT_SECTIONS)}
    model_keys = [
        key for key in ("model", "corners", "dofs", "integrator", "timestep_s") if key in metadata
    ]
    if model_keys:
        lines += ["", "## Model", ""]
        lines += [f"- {key}: `{format_value(metadata[key])}`" for key in model_keys]
        shown.update(model_keys)
    for key, title in _CONTEXT_SECTIONS:
        if key in metadata:
            lines += ["", f"## {title}", "", *_key_value_table(metadata[key])]
    others = {key: value for key, value in metadata.items() if key not in shown}
    if others:
        lines += ["", "## Other", "", *_key_value_table(others)]
    if scenario_text is not None:
        lines += ["", "## Scenario file", "", "```toml", scenario_text.rstrip("\n"), "```"]
    return "\n".join(lines) + "\n"


def metrics_markdown(
    title: str,
    metrics_by_run: Mapping[str, Mapping[str, Any]],
    unit_of: Any,
    note: str | None = None,
) -> str:
    """One row per metric (with its unit), one column per run: the run names stay in the
    header however many metrics there are. ``unit_of(key)`` gives a metric's unit;
    ``note``, a paragraph between the heading and the table."""
    names: list[str] = []
    for metrics in metrics_by_run.values():
        names += [name for name in metrics if name not in names]
    runs = list(metrics_by_run)
    lines = [f"# {title}", ""] + ([note, ""] if note else []) + [
        "| metric (unit) | " + " | ".join(runs) + " |",
        "|---|" + "---:|" * len(runs),
    ]
    for name in names:
        try:
            unit = unit_of(name)
        except (KeyError, ValueError):
            unit = ""
        cells = [format_value(metrics_by_run[run].get(name, "–")) for run in runs]
        lines.append(f"| {name} ({unit}) | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def validation_markdown(results: Sequence[Any], frequency: Sequence[Any] = ()) -> str:
    """Every number ``qcar-mj validate`` prints, with the thresholds the cases pass by:
    the table of the `qcar_mj.reference.validate.CaseResult` s and linearisation results
    (`qcar_mj.reference.validate.format_table`), the frequency-domain cases
    (`qcar_mj.reference.frequency_cases`), and what each case tests."""
    from qcar_mj.reference.validate import format_table

    lines = [
        "# MuJoCo against the SciPy references",
        "",
        "Largest |MuJoCo − reference| at the default timestep over the samples (m; for "
        "several corners the largest over them, the chassis coordinates beside), the "
        "observed order of convergence over the timesteps (≥ its minimum), the larger z "
        "error at each timestep. A case passes when its larger z error at the default "
        "timestep is within its tolerance and its order is at least the minimum.",
        "",
        format_table(results),
    ]
    if frequency:
        lines += [
            "",
            "## Frequency-domain cases",
            "",
            "| case | max relative error | tolerance | passed | s |",
            "|---|---|---|---|---|",
            *(
                f"| {c.name} | {c.max_relative_error:.2e} | {c.tolerance:g} | "
                f"{'yes' if c.passed else '**NO**'} | {c.elapsed_s:.1f} |"
                for c in frequency
            ),
        ]
    lines += ["", "## The cases", ""]
    lines += [f"- **{r.name}**: {r.description}" for r in results]
    return "\n".join(lines) + "\n"


def _key_value_table(value: Any) -> list[str]:
    if not isinstance(value, Mapping):
        return [f"`{format_value(value)}`"]
    rows = [f"| {key} | {format_value(item)} |" for key, item in value.items()]
    return ["| key | value |", "|---|---|", *rows]

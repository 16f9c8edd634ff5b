"""``DIR/sweep.md``: what a sweep ran, its verdicts, maps, distributions and sensitivities.

Sections, as the sweep's axes allow:

- verdicts per controller (kept stability, growing, unbounded, diverged, stopped:
  `qcar_mj.analysis.verdict`);
- a **stability map** over the grid axes of ``[sweep] map`` (one axis: a strip per
  controller and the largest value up to which every run kept stability; two axes: a
  heatmap per controller and, for each value of the first axis, that margin along the
  second), with ``figures/stability_map.png`` and, for one axis, the metrics against it
  (``figures/metrics_vs_axis.png``);
- for random samples, **distributions** of the sweep's metrics per controller (median,
  5 % and 95 % quantiles, ``figures/distributions.png``, box plots);
- a **sensitivity** table: Spearman's rank correlation of every numeric axis with every
  metric, per controller, over the runs that kept stability.

Figures need matplotlib (the ``plots`` extra); without it the report says so.
"""

from __future__ import annotations

import datetime
import math
import platform
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from qcar_mj.analysis.metrics import metric_unit
from qcar_mj.analysis.verdict import (
    DIVERGED,
    GROWING,
    KEPT_STABILITY,
    STOPPED,
    UNBOUNDED,
    VERDICTS,
)
from qcar_mj.studies.figures import figures_available
from qcar_mj.version import __version__

__all__ = ["FIGURES", "MIN_RUNS_FOR_CORRELATION", "REPORT", "VERDICT_COLOURS", "write_sweep_report"]

#: The report's file name in the sweep's folder.
REPORT = "sweep.md"
#: Verdict colours and order in the figures and tables.
VERDICT_COLOURS = {KEPT_STABILITY: "#2e7d32", GROWING: "#f9a825", UNBOUNDED: "#c62828",
                   DIVERGED: "#212121", STOPPED: "#9e9e9e"}  # fmt: skip
#: Fewest runs per controller for a rank correlation to be shown.
MIN_RUNS_FOR_CORRELATION = 8
FIGURES = "figures"


def _fmt(value: Any) -> str:
    """A cell: floats with 4 significant digits."""
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def _numeric(rows: Sequence[Mapping[str, Any]], key: str) -> bool:
    """Whether every row's ``key`` is a number (bools are not)."""
    return all(isinstance(r.get(key), int | float) and not isinstance(r.get(key), bool)
               for r in rows)  # fmt: skip


def _by_controller(rows, controllers):
    """controller -> its rows."""
    return {c: [r for r in rows if r["controller"] == c] for c in controllers}


def _axis_values(rows: Sequence[Mapping[str, Any]], key: str) -> list[Any]:
    """The values of an axis: sorted when they are numbers, else in plan order (a text
    such as a vehicle model's name, or a table written as its JSON text)."""
    values = list(dict.fromkeys(r[key] for r in rows))
    return sorted(values) if _numeric(rows, key) else values


def _positions(values: Sequence[Any]) -> np.ndarray:
    """Where a figure draws an axis's values: the numbers themselves, or 0, 1, 2, ... for
    values that are not numbers (labelled with the values)."""
    if all(isinstance(v, int | float) and not isinstance(v, bool) for v in values):
        return np.asarray(values, dtype=float)
    return np.arange(len(values), dtype=float)


def _label_ticks(axis, which: str, values: Sequence[Any]) -> None:
    """Label the positions of values that are not numbers with the values (shortened)."""
    if _positions(values).tolist() == list(values):
        return
    labels = [str(v) if len(str(v)) <= 24 else f"{str(v)[:22]}…" for v in values]
    getattr(axis, f"set_{which}ticks")(np.arange(len(values)), labels, fontsize=7)


def _margin(rows: Sequence[Mapping[str, Any]], key: str) -> Any:
    """The largest value of ``key`` up to which every run kept stability (None: not even
    the smallest), in the order of `_axis_values`."""
    values = _axis_values(rows, key)
    best = None
    for value in values:
        if all(r["verdict"] == KEPT_STABILITY for r in rows if r[key] == value):
            best = value
        else:
            break
    return best


def write_sweep_report(plan, rows: Sequence[Mapping[str, Any]], out_dir: Path, result) -> Path:
    """Write ``out_dir/sweep.md`` (and the figures, when matplotlib is installed)."""
    spec = plan.spec
    rows = sorted(rows, key=lambda r: r["run"])
    controllers = plan.controllers
    groups = _by_controller(rows, controllers)
    now = datetime.datetime.now(datetime.UTC)
    lines = [
        f"# Sweep `{spec.name}`",
        "",
        spec.description,
        "",
        f"qcar_mj {__version__}, MuJoCo {mujoco.__version__}, Python "
        f"{platform.python_version()}, {now:%Y-%m-%d %H:%M} UTC. Sweep file `{spec.source}`, "
        f"base scenario `{spec.base}`.",
        "",
        "## What was run",
        "",
        f"- {len(plan.runs)} runs: controllers {', '.join(controllers)}"
        + "".join(f"; grid {', '.join(g.keys)} ({len(g.values)} points)" for g in spec.grid)
        + (f"; {spec.samples} random samples ({spec.method}, seed {spec.seed}) of "
           f"{', '.join(a.key for a in spec.random_axes)}" if spec.random_axes else "")
        + ".",
        f"- Fixed changes to the base scenario: {dict(spec.fixed) or 'none'}.",
        f"- {result.completed} completed ({result.diverged} of them diverged), "
        f"{result.failed} failed, {result.resumed} taken from an earlier run of this sweep"
        + (", **interrupted**" if result.interrupted else "") + ".",
        f"- {result.elapsed_s:.1f} s wall, {result.cpu_s:.1f} s CPU (this process and the "
        f"runs' batches in the workers), {result.workers} workers, executor "
        f"`{result.executor}`.",
        "- Engine: the batch engine (`qcar_mj.sim.batch`): runs as replicas of the vehicle "
        "file, the delayed force over each step as the force linear in time with its exact "
        "impulse and first moment, damper kinks stepped across; its agreement with the "
        "exact single-car driver is measured in the README.",
        "- Results: `results.parquet` / `results.csv`, one row per run "
        "(`pandas.read_parquet(\"results.parquet\")`).",
        "",
        "## Verdicts",
        "",
        "| controller | " + " | ".join(VERDICTS) + " |",
        "|---|" + "---:|" * len(VERDICTS),
    ]  # fmt: skip
    for c in controllers:
        counts = [sum(1 for r in groups[c] if r["verdict"] == v) for v in VERDICTS]
        lines.append(f"| {c} | " + " | ".join(str(n) for n in counts) + " |")
    figures = figures_available()
    drawn: list[str] = []
    if figures:
        (out_dir / FIGURES).mkdir(exist_ok=True)
    if spec.map_axes:
        lines += ["", "## Stability map", ""]
        if len(spec.map_axes) == 1:
            key = spec.map_axes[0]
            lines += [f"Largest `{key}` up to which every run kept stability:", "",
                      "| controller | margin | first value that did not |", "|---|---:|---:|"]
            for c in controllers:
                margin = _margin(groups[c], key)
                order = _axis_values(groups[c], key)
                after = 0 if margin is None else order.index(margin) + 1
                later = [v for v in order[after:]
                         if any(r[key] == v and r["verdict"] != KEPT_STABILITY
                                for r in groups[c])]  # fmt: skip
                failed_at = (f"{_fmt(later[0])} ({_verdict_at(groups[c], key, later[0])})"
                             if later else "—")  # fmt: skip
                shown = _fmt(margin) if margin is not None else "—"
                lines.append(f"| {c} | {shown} | {failed_at} |")
        else:
            first, second = spec.map_axes
            values = _axis_values(rows, first)
            lines += [f"Largest `{second}` up to which every run kept stability, per `{first}`:",
                      "", "| controller | " + " | ".join(_fmt(v) for v in values) + " |",
                      "|---|" + "---:|" * len(values)]  # fmt: skip
            for c in controllers:
                cells = []
                for v in values:
                    margin = _margin([r for r in groups[c] if r[first] == v], second)
                    cells.append(_fmt(margin) if margin is not None else "—")
                lines.append(f"| {c} | " + " | ".join(cells) + " |")
        if figures and rows:  # (a sweep stopped before its first batch has no rows to draw)
            drawn += _stability_figure(spec, groups, out_dir)
            if len(spec.map_axes) == 1:
                drawn += _metrics_figure(spec, groups, out_dir)
    if spec.random_axes:
        lines += ["", "## Distributions (runs that kept stability)", "",
                  "| controller | metric | unit | median | 5 % | 95 % | min | max |",
                  "|---|---|---|---:|---:|---:|---:|---:|"]  # fmt: skip
        for c in controllers:
            stable = [r for r in groups[c] if r["verdict"] == KEPT_STABILITY]
            for m in spec.metrics:
                values = np.array([r[m] for r in stable if r.get(m) is not None], dtype=float)
                if values.size == 0:
                    continue
                q = np.quantile(values, [0.5, 0.05, 0.95])
                lines.append(f"| {c} | {m} | {_unit(m)} | {q[0]:.4g} | {q[1]:.4g} | {q[2]:.4g} | "
                             f"{values.min():.4g} | {values.max():.4g} |")  # fmt: skip
        if figures and rows:
            drawn += _distribution_figure(spec, groups, out_dir)
    numeric_axes = [k for k in spec.axis_keys if _numeric(rows, k)
                    and len({r[k] for r in rows}) > 1]  # fmt: skip
    if numeric_axes:
        lines += _sensitivity(spec, groups, numeric_axes)
    if drawn:
        lines += ["", "## Figures", ""] + [f"![{name}]({FIGURES}/{name})" for name in drawn]
    elif not figures:
        lines += ["", "Figures need matplotlib: `pip install \"qcar_mj[plots]\"`."]
    path = out_dir / REPORT
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def _verdict_at(rows, key, value) -> str:
    """The verdicts other than kept stability of the rows with ``key`` == ``value``."""
    verdicts = sorted({r["verdict"] for r in rows if r[key] == value} - {KEPT_STABILITY})
    return ", ".join(verdicts)


def _unit(metric: str) -> str:
    """The metric's unit (`qcar_mj.analysis.metrics.metric_unit`), or "" if unknown."""
    try:
        return metric_unit(metric)
    except ValueError:
        return ""


def _sensitivity(spec, groups, axes: Sequence[str]) -> list[str]:
    """The sensitivity section: Spearman's rank correlation (dimensionless, -1..1) of
    each numeric axis with each metric, per controller."""
    lines = ["", "## Sensitivity", "",
             "Spearman's rank correlation of each axis with each metric, per controller, over "
             "the runs that kept stability (— : fewer than "
             f"{MIN_RUNS_FOR_CORRELATION} such runs, or a constant):", "",
             "| controller | axis | " + " | ".join(spec.metrics) + " |",
             "|---|---|" + "---:|" * len(spec.metrics)]  # fmt: skip
    from scipy import stats  # here: 0.7 s of import that most reports do not need

    for c, rows in groups.items():
        stable = [r for r in rows if r["verdict"] == KEPT_STABILITY]
        for axis in axes:
            cells = []
            for m in spec.metrics:
                x = np.array([r[axis] for r in stable], dtype=float)
                y = np.array([r.get(m, math.nan) for r in stable], dtype=float)
                ok = np.isfinite(x) & np.isfinite(y)
                if ok.sum() < MIN_RUNS_FOR_CORRELATION or np.ptp(x[ok]) == 0 or np.ptp(y[ok]) == 0:
                    cells.append("—")
                else:
                    cells.append(f"{stats.spearmanr(x[ok], y[ok]).statistic:+.2f}")
            lines.append(f"| {c} | {axis} | " + " | ".join(cells) + " |")
    return lines


def _pyplot():
    """matplotlib's pyplot on the Agg backend (the optional extra "plots": imported only
    when figures are drawn, after `figures_available` said it is there)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _stability_figure(spec, groups, out_dir: Path) -> list[str]:
    """``figures/stability_map.png``: the verdicts over the map's one or two axes."""
    plt = _pyplot()
    from matplotlib.colors import ListedColormap  # the optional extra, as in _pyplot

    cmap = ListedColormap([VERDICT_COLOURS[v] for v in VERDICTS])
    code = {v: i for i, v in enumerate(VERDICTS)}
    controllers = list(groups)
    if len(spec.map_axes) == 1:
        key = spec.map_axes[0]
        values = _axis_values([r for rows in groups.values() for r in rows], key)
        grid = np.full((len(controllers), len(values)), np.nan)
        for i, c in enumerate(controllers):
            for r in groups[c]:
                grid[i, values.index(r[key])] = code[r["verdict"]]
        fig, ax = plt.subplots(figsize=(9, 0.5 * len(controllers) + 1.6))
        edges = _edges(_positions(values))
        ax.pcolormesh(edges, np.arange(len(controllers) + 1), grid, cmap=cmap, vmin=-0.5,
                      vmax=len(VERDICTS) - 0.5)  # fmt: skip
        ax.set_yticks(np.arange(len(controllers)) + 0.5, controllers)
        _label_ticks(ax, "x", values)
        ax.set_xlabel(key)
    else:
        first, second = spec.map_axes
        every = [r for rows in groups.values() for r in rows]
        xs, ys = _axis_values(every, first), _axis_values(every, second)
        fig, axes = plt.subplots(1, len(controllers), figsize=(3.2 * len(controllers), 3.4),
                                 sharey=True, squeeze=False)  # fmt: skip
        for ax, c in zip(axes[0], controllers, strict=True):
            grid = np.full((len(ys), len(xs)), np.nan)
            for r in groups[c]:
                grid[ys.index(r[second]), xs.index(r[first])] = code[r["verdict"]]
            ax.pcolormesh(_edges(_positions(xs)), _edges(_positions(ys)), grid, cmap=cmap,
                          vmin=-0.5, vmax=len(VERDICTS) - 0.5)  # fmt: skip
            _label_ticks(ax, "x", xs)
            _label_ticks(ax, "y", ys)
            ax.set_title(c)
            ax.set_xlabel(first)
        axes[0][0].set_ylabel(second)
    handles = [plt.Rectangle((0, 0), 1, 1, color=VERDICT_COLOURS[v]) for v in VERDICTS]
    fig.legend(handles, VERDICTS, loc="lower center", ncol=len(VERDICTS), frameon=False)
    fig.suptitle(f"{spec.name}: stability")
    fig.tight_layout(rect=(0, 0.08, 1, 0.95))
    name = "stability_map.png"
    fig.savefig(out_dir / FIGURES / name, dpi=110)
    plt.close(fig)
    return [name]


def _edges(values: np.ndarray) -> np.ndarray:
    """Cell edges around sorted values (midpoints; ±0.5 around a single value)."""
    v = np.asarray(values, dtype=float)
    if v.size == 1:
        return np.array([v[0] - 0.5, v[0] + 0.5])
    mids = (v[1:] + v[:-1]) / 2
    return np.concatenate([[v[0] - (mids[0] - v[0])], mids, [v[-1] + (v[-1] - mids[-1])]])


def _metrics_figure(spec, groups, out_dir: Path) -> list[str]:
    """``figures/metrics_vs_axis.png``: each metric against the one map axis."""
    plt = _pyplot()
    key = spec.map_axes[0]
    values = _axis_values([r for rows in groups.values() for r in rows], key)
    where = dict(zip(values, _positions(values).tolist(), strict=True))
    fig, axes = plt.subplots(1, len(spec.metrics), figsize=(3.6 * len(spec.metrics), 3.2),
                             squeeze=False)  # fmt: skip
    for ax, m in zip(axes[0], spec.metrics, strict=True):
        shown: list[float] = []
        for c, rows in groups.items():
            pts = sorted((where[r[key]], r.get(m)) for r in rows if r.get(m) is not None
                         and r["verdict"] != "failed")  # fmt: skip
            if pts:
                ax.plot([p[0] for p in pts], [p[1] for p in pts], marker=".", label=c)
                shown += [p[1] for p in pts]
        _log_if_positive(ax, shown)
        _label_ticks(ax, "x", values)
        ax.set_xlabel(key)
        ax.set_title(f"{m} ({_unit(m)})", fontsize=9)
    if axes[0][0].get_legend_handles_labels()[0]:
        axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    name = "metrics_vs_axis.png"
    fig.savefig(out_dir / FIGURES / name, dpi=110)
    plt.close(fig)
    return [name]


def _log_if_positive(ax, values: Sequence[float]) -> None:
    """A log scale when every finite value drawn is > 0 (a metric that is 0, such as the
    passive car's force, stays linear: matplotlib would warn and draw nothing)."""
    finite = [v for v in values if math.isfinite(v)]
    if finite and min(finite) > 0:
        ax.set_yscale("log")


def _distribution_figure(spec, groups, out_dir: Path) -> list[str]:
    """``figures/distributions.png``: box plots of each metric per controller."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, len(spec.metrics), figsize=(3.6 * len(spec.metrics), 3.4),
                             squeeze=False)  # fmt: skip
    controllers = list(groups)
    for ax, m in zip(axes[0], spec.metrics, strict=True):
        data = [[r[m] for r in groups[c] if r["verdict"] == KEPT_STABILITY and r.get(m) is not None]
                for c in controllers]  # fmt: skip
        ax.boxplot([d if d else [np.nan] for d in data], tick_labels=controllers, showfliers=True,
                   flierprops={"markersize": 2})  # fmt: skip
        _log_if_positive(ax, [v for d in data for v in d])
        ax.set_title(f"{m} ({_unit(m)})", fontsize=9)
        ax.tick_params(axis="x", labelrotation=45, labelsize=8)
    fig.suptitle(f"{spec.name}: runs that kept stability")
    fig.tight_layout()
    name = "distributions.png"
    fig.savefig(out_dir / FIGURES / name, dpi=110)
    plt.close(fig)
    return [name]

"""PNG figures matching the paper's Figures 2-5, 7-10 and 11-14 (optional extra ``plots``).

For each scenario: suspension deflection, tyre deflection, sprung acceleration and
control force against time, every controller on one axis. Needs matplotlib
(``pip install "qcar_mj[plots]"``); without it `figures_available` is False and the
report says how to get them.
"""

from __future__ import annotations

import importlib.util
from collections.abc import Mapping
from pathlib import Path

from qcar_mj.analysis.trajectory import Trajectory
from qcar_mj.outputs import atomic_output
from qcar_mj.progress import task

__all__ = [
    "PANELS",
    "PAPER_FIGURES",
    "draw_scenario_figures",
    "figures_available",
]

#: The paper's figure numbers per scenario, in the order of `PANELS`.
PAPER_FIGURES = {"paper-1": (2, 3, 4, 5), "paper-2": (7, 8, 9, 10), "paper-3": (11, 12, 13, 14)}
#: (file stem, title, y label, signal of a trajectory)
PANELS = (
    ("suspension_deflection", "Suspension deflection", "z_s − z_u (m)",
     lambda tr: tr.suspension_deflection_m),
    ("tyre_deflection", "Tyre deflection", "z_u − z_r (m)", lambda tr: tr.tyre_deflection_m),
    ("sprung_acceleration", "Sprung-mass acceleration", "z̈_s (m/s²)", lambda tr: tr.zs_ddot),
    ("control_force", "Control force applied", "u_applied (N)", lambda tr: tr.u_applied),
)  # fmt: skip


def figures_available() -> bool:
    """True if matplotlib is installed."""
    return importlib.util.find_spec("matplotlib") is not None


def draw_scenario_figures(
    scenario: str, runs: Mapping[str, Trajectory], out_dir: str | Path
) -> list[Path]:
    """Write one PNG per panel for ``scenario``; ``runs`` maps controller -> trajectory.

    Returns the written paths (named ``figNN_<panel>_<scenario>.png`` with the paper's
    figure number where there is one).
    """
    # the optional extra "plots": imported only here, once figures_available() said so
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    numbers = PAPER_FIGURES.get(scenario, (None,) * len(PANELS))
    written = []
    # a line per figure: matplotlib holds the GIL while it draws (no heartbeat then)
    drawing = task(f"the figures of {scenario}", len(PANELS), "figures")
    for number, (stem, title, ylabel, signal) in zip(numbers, PANELS, strict=True):
        fig, ax = plt.subplots(figsize=(7.0, 3.6), dpi=110)
        for controller, trajectory in runs.items():
            label = controller if trajectory.completed else f"{controller} (diverged)"
            ax.plot(trajectory.t, signal(trajectory), label=label, linewidth=1.1)
        prefix = f"fig{number:02d}_" if number is not None else ""
        paper = f" (paper Fig. {number})" if number is not None else ""
        ax.set_title(f"{title}, {scenario}{paper}")
        ax.set_xlabel("t (s)")
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="best")
        fig.tight_layout()
        path = out_dir / f"{prefix}{stem}_{scenario}.png"
        try:
            with atomic_output(path, "figure") as temporary:
                fig.savefig(temporary, format="png")
        finally:
            plt.close(fig)
        written.append(path)
        drawing.advance()
    drawing.close()
    return written

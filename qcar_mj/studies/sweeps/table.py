"""The results table of a sweep: one row per run, written as Parquet and CSV, read back
to resume.

A row has the `LEAD_COLUMNS` (the run's key, its controller, sample, status and verdict,
the divergence's time in s and quantity, the growth ratio (dimensionless), the largest
suspension travel in m, ...), then one column per swept key (the scenario file's units),
then the metrics (the units of `qcar_mj.analysis.metrics.metric_unit`). Both files are
written through a temporary file after every batch, so a table on disk is always whole.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as pq

from qcar_mj.analysis.verdict import KEPT_STABILITY, STOPPED
from qcar_mj.errors import InputError
from qcar_mj.outputs import atomic_output
from qcar_mj.studies.sweeps.plan import PlannedRun, SweepPlan
from qcar_mj.version import __version__

__all__ = [
    "LEAD_COLUMNS",
    "RESULTS_CSV",
    "RESULTS_PARQUET",
    "read_rows",
    "result_row",
    "write_table",
]

RESULTS_PARQUET = "results.parquet"
RESULTS_CSV = "results.csv"
#: The columns every row has, in order, before the axes and the metrics.
LEAD_COLUMNS = (
    "run", "run_id", "sweep", "controller", "sample", "status", "verdict", "kept_stability",
    "diverged", "diverged_at_s", "diverged_quantity", "growth_ratio", "max_travel_m",
    "samples", "failed", "error", "qcar_mj_version",
)  # fmt: skip


def result_row(plan: SweepPlan, run: PlannedRun, result: Mapping[str, Any] | None,
               error: str = "") -> dict[str, Any]:  # fmt: skip
    """The table row of one run.

    Parameters
    ----------
    plan
        the sweep's plan (its name and axis keys).
    run
        the planned run (its index, key, controller, sample and axis values; a
        mapping or list value is written as its JSON text).
    result
        what `qcar_mj.studies.sweeps.executor.run_job` returned for the run, or
        None for a run that failed (its batch raised or its worker died).
    error
        why it failed (``result`` None).
    """
    row: dict[str, Any] = {
        "run": run.index, "run_id": run.run_id, "sweep": plan.spec.name,
        "controller": run.controller, "sample": run.sample,
        "qcar_mj_version": __version__,
    }
    for key in plan.spec.axis_keys:
        value = run.axis_values.get(key)
        row[key] = json.dumps(value, sort_keys=True) if isinstance(value, dict | list) else value
    if result is None:
        row.update(status=f"failed: {error}", verdict=STOPPED, kept_stability=False,
                   diverged=False, diverged_at_s=None, diverged_quantity="",
                   growth_ratio=math.nan, max_travel_m=math.nan, samples=0, failed=True,
                   error=error)  # fmt: skip
        return row
    row.update({k: v for k, v in result.items() if k not in ("metrics", "worker_cpu_s")})
    row.update(kept_stability=result["verdict"] == KEPT_STABILITY, failed=False, error="")
    row.update(result["metrics"])
    return row


def _columns(plan: SweepPlan, rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """`LEAD_COLUMNS`, the axes, then every other key of the rows in first-seen order."""
    axis = list(plan.spec.axis_keys)
    seen = dict.fromkeys([*LEAD_COLUMNS, *axis])
    for row in rows:
        for key in row:
            seen.setdefault(key, None)
    return list(seen)


def write_table(plan: SweepPlan, rows: Sequence[Mapping[str, Any]], out_dir: Path) -> None:
    """Write the rows (sorted by run) as Parquet and CSV, each through a temporary file."""
    ordered = sorted(rows, key=lambda r: r["run"])
    columns = _columns(plan, ordered)
    table = pa.table({c: [r.get(c) for r in ordered] for c in columns})
    for name, write in ((RESULTS_PARQUET, lambda t, p: pq.write_table(t, p)),
                        (RESULTS_CSV, lambda t, p: pacsv.write_csv(t, p))):  # fmt: skip
        with atomic_output(out_dir / name, "results table") as temporary:
            write(table, temporary)


def read_rows(out_dir: Path) -> list[dict[str, Any]]:
    """The rows of a folder's results table (empty if there is none)."""
    path = out_dir / RESULTS_PARQUET
    if not path.is_file():
        return []
    try:
        return pq.read_table(path).to_pylist()
    except Exception as exc:  # a truncated or foreign file: say which, do not guess
        raise InputError(f"{path}: cannot read the results table: {exc}") from None

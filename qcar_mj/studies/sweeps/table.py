"""The results table of a sweep: one row per run, written as Parquet and CSV, read back
to resume.

A row has the `LEAD_COLUMNS` (the run's key, its controller, sample, status and verdict,
the divergence's time in s and quantity, the growth ratio (dimensionless), the largest
suspension travel in m, ...), then one column per swept key (the scenario file's units),
then the metrics (the units of `qcar_mj.analysis.metrics.metric_unit`). Both files are
written through a temporary file after every batch, so a table on disk is always whole.

The Parquet file carries a **stamp** in its metadata (`STAMP_KEY`: the table's schema
number, the sweep's name and hash, its number of runs, the package version), and a
resume reads only a table whose stamp says this sweep, this schema and this version
wrote it (`read_rows`): anything else (a foreign Parquet file, another sweep's table, a
table whose row count exceeds its stamp, columns of the wrong types) is refused by name,
before its rows are read, and left as it is.
"""

from __future__ import annotations

import json
import math
import os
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
from qcar_mj.studies.sweeps.spec import MAX_AXES, MAX_RUNS_LIMIT
from qcar_mj.version import __version__

__all__ = [
    "LEAD_COLUMNS",
    "RESULTS_CSV",
    "RESULTS_PARQUET",
    "SCHEMA",
    "STAMP_KEY",
    "read_rows",
    "read_stamp",
    "result_row",
    "table_stamp",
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
#: The Parquet metadata key of the stamp (JSON: `table_stamp`).
STAMP_KEY = b"qcar_mj.sweep"
#: The number of the table's layout (`LEAD_COLUMNS` and their types), in the stamp.
SCHEMA = 1
#: The most metric columns a table may have beside the lead and axis columns (a full
#: car has 89 metrics; our choice, against a footer of millions of columns).
_MAX_OTHER_COLUMNS = 1000
#: The kind each lead column must have ("null": a column whose every value is missing).
_LEAD_KINDS = {
    "run": "integer", "run_id": "text", "sweep": "text", "controller": "text",
    "sample": "integer", "status": "text", "verdict": "text", "kept_stability": "boolean",
    "diverged": "boolean", "diverged_at_s": "number", "diverged_quantity": "text",
    "growth_ratio": "number", "max_travel_m": "number", "samples": "integer",
    "failed": "boolean", "error": "text", "qcar_mj_version": "text",
}  # fmt: skip


def table_stamp(plan: SweepPlan) -> dict[str, Any]:
    """The stamp of the plan's table: ``schema`` (`SCHEMA`), ``sweep`` (its name),
    ``sweep_hash`` (`SweepPlan.digest`), ``runs`` (in the plan) and ``qcar_mj`` (the
    package version)."""
    return {"schema": SCHEMA, "sweep": plan.spec.name, "sweep_hash": plan.digest,
            "runs": len(plan.runs), "qcar_mj": __version__}  # fmt: skip


def _kind_ok(kind: str, arrow_type: pa.DataType) -> bool:
    """Whether a column of ``arrow_type`` holds values of ``kind``."""
    if pa.types.is_null(arrow_type):
        return True
    if kind == "integer":
        return pa.types.is_integer(arrow_type)
    if kind == "number":
        return pa.types.is_integer(arrow_type) or pa.types.is_floating(arrow_type)
    if kind == "boolean":
        return pa.types.is_boolean(arrow_type)
    if kind == "text":
        return pa.types.is_string(arrow_type) or pa.types.is_large_string(arrow_type)
    # "scalar": an axis column (a number, a text, true/false)
    return (pa.types.is_integer(arrow_type) or pa.types.is_floating(arrow_type)
            or pa.types.is_boolean(arrow_type) or pa.types.is_string(arrow_type)
            or pa.types.is_large_string(arrow_type))  # fmt: skip


def read_stamp(path: Path) -> tuple[dict[str, Any], pq.ParquetFile]:
    """The stamp of a results table and the opened file, reading only its footer.

    Raises
    ------
    InputError
        ``path`` is not a regular file, not Parquet, or carries no valid stamp
        of `SCHEMA`; the message names the file.
    """
    named = f"results table {str(path)!r}"
    refuse = "; move it away or choose another --out"
    if not path.is_file():
        raise InputError(f"{named} is not a regular file{refuse}")
    try:
        handle = pq.ParquetFile(path)
        metadata = handle.schema_arrow.metadata or {}
    except Exception as exc:  # a truncated or foreign file: say which, do not guess
        reason = str(exc).strip() or type(exc).__name__
        raise InputError(f"{named}: cannot read it as Parquet ({reason}){refuse}") from None
    try:
        stamp = json.loads(metadata[STAMP_KEY])
    except (KeyError, ValueError):
        raise InputError(f"{named} was not written by qcar-mj sweep (no valid stamp in its "
                         f"metadata){refuse}") from None  # fmt: skip
    if not isinstance(stamp, dict) or stamp.get("schema") != SCHEMA:
        schema = stamp.get("schema") if isinstance(stamp, dict) else None
        raise InputError(f"{named} has table schema {schema!r}, not {SCHEMA}{refuse}")
    runs = stamp.get("runs")
    if isinstance(runs, bool) or not isinstance(runs, int) or not 0 <= runs <= MAX_RUNS_LIMIT:
        raise InputError(f"{named}: its stamp's run count {runs!r} is not from 0 to "
                         f"{MAX_RUNS_LIMIT}{refuse}")  # fmt: skip
    return stamp, handle


def _check_columns(named: str, schema: pa.Schema, axis_keys: Sequence[str]) -> None:
    """Refuse a table whose columns are not those `write_table` writes (names, kinds)."""
    refuse = "; move it away or choose another --out"
    names = schema.names
    missing = [c for c in LEAD_COLUMNS if c not in names]
    if missing:
        raise InputError(f"{named} has no column '{missing[0]}'{refuse}")
    if len(names) > len(LEAD_COLUMNS) + MAX_AXES + _MAX_OTHER_COLUMNS:
        raise InputError(f"{named} has {len(names)} columns, more than a sweep writes{refuse}")
    if len(set(names)) != len(names):
        raise InputError(f"{named} has two columns of one name{refuse}")
    for field in schema:
        kind = _LEAD_KINDS.get(field.name, "scalar" if field.name in axis_keys else "number")
        if kind == "number" and pa.types.is_boolean(field.type):
            continue  # a metric that is true/false
        if not _kind_ok(kind, field.type):
            raise InputError(f"{named}: column '{field.name}' holds {field.type}, not a "
                             f"{kind}{refuse}")  # fmt: skip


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
    stamped = table.replace_schema_metadata({STAMP_KEY: json.dumps(table_stamp(plan))})
    for name, write in ((RESULTS_PARQUET, lambda t, p: pq.write_table(t, p)),
                        (RESULTS_CSV, lambda t, p: pacsv.write_csv(t, p))):  # fmt: skip
        with atomic_output(out_dir / name, "results table") as temporary:
            write(stamped, temporary)


def read_rows(out_dir: Path, plan: SweepPlan | None = None) -> list[dict[str, Any]]:
    """The rows of a folder's results table (empty if there is none).

    Parameters
    ----------
    out_dir
        the sweep's folder.
    plan
        the plan that is to resume from the table: the stamp must then name its
        sweep, and the row count must be within the stamp's (read from the footer,
        before any row is); None (reading back a table just written): any sweep.

    Raises
    ------
    InputError
        a table this package's sweep did not write (`read_stamp`), another
        sweep's, another version's, or one whose rows or columns are not what
        `write_table` writes; the message names the file.
    """
    path = out_dir / RESULTS_PARQUET
    if not os.path.lexists(path):
        return []
    stamp, handle = read_stamp(path)
    named = f"results table {str(path)!r}"
    refuse = "; move it away or choose another --out"
    if plan is not None and stamp.get("sweep") != plan.spec.name:
        raise InputError(f"{named} holds the rows of sweep {stamp.get('sweep')!r}, not "
                         f"{plan.spec.name!r}{refuse}")  # fmt: skip
    if stamp.get("qcar_mj") != __version__:
        raise InputError(f"{named} was written by qcar_mj {stamp.get('qcar_mj')!r}, not "
                         f"{__version__} (its rows would not be reused){refuse}")  # fmt: skip
    rows = handle.metadata.num_rows
    if rows > stamp["runs"]:
        raise InputError(f"{named} has {rows} rows, more than the {stamp['runs']} runs its "
                         f"stamp says{refuse}")  # fmt: skip
    schema = handle.schema_arrow
    _check_columns(named, schema, plan.spec.axis_keys if plan is not None else schema.names)
    try:
        return handle.read().to_pylist()
    except Exception as exc:  # a truncated or foreign file: say which, do not guess
        reason = str(exc).strip() or type(exc).__name__
        raise InputError(f"{named}: cannot read its rows ({reason}){refuse}") from None

"""Sweeps and Monte Carlo: many resolved scenarios, run by the batch engine, one row each.

A sweep file (TOML, `qcar_mj.studies.sweeps.spec`) names a base scenario and axes over any
of its keys; every combination is a fully resolved scenario, built and checked as
``qcar-mj run`` builds it, before any run starts (`qcar_mj.studies.sweeps.plan`). The runs
go, in batches of replicas (`qcar_mj.sim.batch`), to a pool of workers
(`concurrent.futures` processes by default, or threads, or Dask:
`qcar_mj.studies.sweeps.executor`), and every finished run is a row of
``DIR/results.parquet`` and ``DIR/results.csv`` (`qcar_mj.studies.sweeps.table`), written
atomically after every batch; ``DIR/sweep.md`` says what the sweep found
(`qcar_mj.studies.sweeps.report`). A run that diverges is a row (its status says when and
which quantity); a batch whose worker dies is retried once and otherwise recorded as
failed rows. Re-running the same sweep into the same folder resumes: rows are keyed by a
hash of the resolved scenario, the controller and the package version, and the runs
already in the table are not run again.

    >>> from qcar_mj.studies.sweeps import load_sweep, plan_sweep, run_sweep
    >>> result = run_sweep(plan_sweep(load_sweep("delay-margin")), "out")  # doctest: +SKIP
"""

from qcar_mj.studies.sweeps.executor import (
    BatchJob,
    SweepResult,
    WorkersCannotStart,
    batch_jobs,
    refuse_in_starting_worker,
    run_job,
    run_sweep,
    worker_context,
)
from qcar_mj.studies.sweeps.plan import (
    PlannedRun,
    SweepPlan,
    plan_sweep,
    run_description,
    run_id_of,
)
from qcar_mj.studies.sweeps.report import write_sweep_report
from qcar_mj.studies.sweeps.spec import (
    BATCH_SIZE_RUNS,
    GridAxis,
    RandomAxis,
    SweepSpec,
    bundled_sweeps,
    bundled_sweeps_dir,
    load_sweep,
    parse_sweep,
)
from qcar_mj.studies.sweeps.table import (
    LEAD_COLUMNS,
    RESULTS_CSV,
    RESULTS_PARQUET,
    read_rows,
    write_table,
)

__all__ = [
    "BATCH_SIZE_RUNS",
    "LEAD_COLUMNS",
    "RESULTS_CSV",
    "RESULTS_PARQUET",
    "BatchJob",
    "GridAxis",
    "PlannedRun",
    "RandomAxis",
    "SweepPlan",
    "SweepResult",
    "SweepSpec",
    "WorkersCannotStart",
    "batch_jobs",
    "bundled_sweeps",
    "bundled_sweeps_dir",
    "load_sweep",
    "parse_sweep",
    "plan_sweep",
    "read_rows",
    "refuse_in_starting_worker",
    "run_description",
    "run_id_of",
    "run_job",
    "run_sweep",
    "worker_context",
    "write_sweep_report",
    "write_table",
]

"""Running a sweep's plan: batches of replicas on a pool of workers, with retries,
signals and resume.

`run_sweep` runs the plan's runs not yet in the output folder's table. The runs go, in
batches of replicas (`qcar_mj.sim.batch`), to a pool of workers (`concurrent.futures`
processes by default, or threads, or Dask), and every finished run is a row of the
results table (`qcar_mj.studies.sweeps.table`), written after every batch. A run that
diverges is a row (its status says when and which quantity); a batch whose worker dies
is retried once and otherwise recorded as failed rows. Ctrl-C or SIGTERM stops the
workers and keeps the rows already written.

Before the folder is touched, the executor is checked (`check_executor`: its name or
address, `MAX_WORKERS`) and started (a Dask scheduler reached), the table already there
read (only if its stamp says this sweep wrote it: `qcar_mj.studies.sweeps.table`) and the
folder's lock taken (`qcar_mj.studies.sweeps.lock`), so a refused sweep leaves nothing
behind. A pool never has more workers than batches to run, and a worker process ends when
the sweep's process ends (it waits on a pidfd of it), so a sweep killed with SIGKILL
leaves no worker behind (nor the fork server and resource tracker, which end with them).
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import dataclasses
import ipaddress
import json
import logging
import math
import multiprocessing
import os
import signal
import sys
import threading
import time
import urllib.parse
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from qcar_mj import interrupts
from qcar_mj.errors import InputError
from qcar_mj.progress import active, reporting, task
from qcar_mj.sim.batch import BatchRun, run_batch
from qcar_mj.studies.sweeps.lock import LOCK, folder_lock
from qcar_mj.studies.sweeps.plan import PlannedRun, SweepPlan
from qcar_mj.studies.sweeps.report import REPORT, write_sweep_report
from qcar_mj.studies.sweeps.table import (
    RESULTS_CSV,
    RESULTS_PARQUET,
    read_rows,
    result_row,
    write_table,
)

__all__ = [
    "BATCH_ATTEMPTS",
    "DASK_CONNECT_TIMEOUT_S",
    "EXECUTORS",
    "MAX_BATCH_DOFS",
    "MAX_WORKERS",
    "POLL_S",
    "WORKER_PRELOAD",
    "BatchJob",
    "ExecutorLost",
    "SweepResult",
    "WorkersCannotStart",
    "batch_jobs",
    "check_executor",
    "check_workers",
    "refuse_in_starting_worker",
    "run_job",
    "run_sweep",
    "worker_context",
]

#: A batch model holds at most this many dofs (MuJoCo allocates per model; 4000 full cars,
#: 28 000 dofs, failed to allocate on the project's machine).
MAX_BATCH_DOFS = 4000
#: A failed batch is tried this many times in all.
BATCH_ATTEMPTS = 2
#: How often the pool is polled while waiting (s): Ctrl-C is seen within this.
POLL_S = 0.5
#: The most workers a sweep may ask for (our choice: a local pool of processes takes
#: about 23 MB each, and a pool never starts more workers than it has batches anyway).
MAX_WORKERS = 256
#: How long a Dask scheduler is waited for before the sweep is refused (s; our choice).
DASK_CONNECT_TIMEOUT_S = 30.0
#: The executors by name (besides ``dask://HOST:PORT`` and ``tcp://HOST:PORT``).
EXECUTORS = ("process", "thread", "serial", "dask-local")
#: The longest host name of a scheduler address (DNS: 253 characters).
_MAX_HOST_CHARS = 253
_EXECUTOR_HELP = "process, thread, serial, dask-local or dask://HOST:PORT"


@dataclasses.dataclass(frozen=True, eq=False)
class BatchJob:
    """What a worker receives: the model and the runs (picklable)."""

    number: int
    model: str
    indices: tuple[int, ...]
    runs: tuple  # of qcar_mj.sim.batch.BatchRun


#: Modules a worker needs, imported once by the fork server its workers are forked from.
WORKER_PRELOAD = ["qcar_mj.studies.sweeps.executor", "qcar_mj.sim.batch"]


def worker_context():
    """The multiprocessing context of the process pool: a fork server that has imported
    qcar_mj (and loaded numba's cached code) once, so a worker (and a pool rebuilt after
    a worker died) starts in milliseconds; on platforms without fork servers, spawn."""
    try:
        context = multiprocessing.get_context("forkserver")
    except ValueError:
        return multiprocessing.get_context("spawn")
    context.set_forkserver_preload(WORKER_PRELOAD)
    return context


def check_workers(workers: Any) -> int:
    """``workers`` if it is an integer from 1 to `MAX_WORKERS`.

    Raises
    ------
    InputError
        naming ``--workers`` and the bound.
    """
    if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= MAX_WORKERS:
        raise InputError(f"--workers must be an integer from 1 to {MAX_WORKERS}, got {workers!r}")
    return workers


def check_executor(spec: str | Callable[[], cf.Executor]) -> str | Callable[[], cf.Executor]:
    """``spec`` if it names an executor (`EXECUTORS`) or a Dask scheduler's address
    ``dask://HOST:PORT`` / ``tcp://HOST:PORT`` (a host name of at most 253 characters, or
    an IPv4 or bracketed IPv6 address, and a port from 1 to 65535); a callable passes.
    Nothing is started or reached here.

    Raises
    ------
    InputError
        naming ``--executor``, the value and what is allowed.
    """
    if callable(spec):
        return spec
    shown = repr(spec)
    if not isinstance(spec, str):
        raise InputError(f"--executor: {shown} is not a name ({_EXECUTOR_HELP})")
    if spec in EXECUTORS:
        return spec
    if not spec.startswith(("dask://", "tcp://")):
        raise InputError(f"--executor: unknown executor {shown} ({_EXECUTOR_HELP})")
    if len(spec) > _MAX_HOST_CHARS + 20 or any(ord(c) < 0x21 or ord(c) == 0x7F for c in spec):
        raise InputError(f"--executor: {spec[:60]!r}... is not an address dask://HOST:PORT (at "
                         f"most {_MAX_HOST_CHARS} characters of host, no spaces or control "
                         "characters)")  # fmt: skip
    try:
        parts = urllib.parse.urlsplit(spec)
        host, port = parts.hostname, parts.port
    except ValueError as exc:  # "Invalid IPv6 URL", "Port out of range", a port not a number
        raise InputError(f"--executor {shown}: not an address dask://HOST:PORT ({exc})") from None
    if not host or port is None or parts.path or parts.query or parts.fragment or parts.username:
        raise InputError(f"--executor {shown}: an address needs a host and a port and nothing "
                         "else: dask://HOST:PORT")  # fmt: skip
    if port == 0:
        raise InputError(f"--executor {shown}: the port must be from 1 to 65535")
    if "[" in parts.netloc:
        try:
            ipaddress.IPv6Address(host)
        except ValueError:
            raise InputError(f"--executor {shown}: {host!r} is not an IPv6 address") from None
    elif len(host) > _MAX_HOST_CHARS or not all(
            0 < len(label) <= 63 and label.replace("-", "").replace("_", "").isalnum()
            and label.isascii() for label in host.split(".")):  # fmt: skip
        raise InputError(f"--executor {shown}: {host[:60]!r} is not a host name (labels of "
                         f"1-63 letters, digits or '-', at most {_MAX_HOST_CHARS} characters)")
    return spec


def _die_with(sweep_pid: int) -> None:  # pragma: no cover - runs in the workers
    """End this worker when the sweep's process ``sweep_pid`` ends, however it ends.

    A worker is the child of the fork server, not of the sweep, and the fork server waits
    for its workers: so neither notices a sweep killed with SIGKILL. A daemon thread waits
    on a pidfd of the sweep's process (Linux; elsewhere it polls every second) and ends
    the worker at once when it is gone."""

    def gone() -> bool:
        try:
            os.kill(sweep_pid, 0)
        except ProcessLookupError:
            return True
        except PermissionError:
            return False
        return False

    def watch() -> None:
        try:
            fd = os.pidfd_open(sweep_pid)
        except (AttributeError, OSError):
            fd = None
        if fd is not None:
            import select

            select.select([fd], [], [])  # readable once the process has ended
        else:
            while not gone():
                time.sleep(1.0)
        os._exit(1)

    if gone():
        os._exit(1)
    threading.Thread(target=watch, name="qcar-mj-sweep-watch", daemon=True).start()


def _worker_init(sweep_pid: int, started) -> None:  # pragma: no cover - runs in the workers
    """Workers leave Ctrl-C to the parent, which stops them, and end with the sweep; each
    counts itself in ``started`` (a shared integer) once it is up."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _die_with(sweep_pid)
    with started.get_lock():
        started.value += 1


def run_job(job: BatchJob) -> list[dict[str, Any]]:
    """Run one batch (in a worker): one result mapping per run, in the job's order."""
    cpu0 = time.process_time()
    outcomes = run_batch(job.model, list(job.runs))
    cpu = (time.process_time() - cpu0) / max(1, len(outcomes))  # the worker's CPU, per run
    return [{
        "status": o.status, "verdict": o.verdict.word, "diverged": o.diverged,
        "diverged_at_s": o.diverged_at_s,
        "diverged_quantity": o.diverged_quantity or "", "growth_ratio": o.growth_ratio,
        "max_travel_m": o.max_travel_m, "samples": o.samples, "metrics": o.metrics.as_dict(),
        "worker_cpu_s": cpu,
    } for o in outcomes]  # fmt: skip


def batch_jobs(plan: SweepPlan, todo: Sequence[PlannedRun], batch_size: int,
          workers: int) -> list[BatchJob]:  # fmt: skip
    """Runs grouped by what a batch must share, in plan order, cut into batches."""
    groups: dict[tuple, list[PlannedRun]] = {}
    for run in todo:
        s = run.scenario.settings
        key = (run.scenario.model, run.controller, s.duration_s, s.control_rate_hz, s.timestep_s,
               s.integrator)  # fmt: skip
        groups.setdefault(key, []).append(run)
    interned: dict[str, object] = {}

    def intern(obj: Any) -> Any:  # one object per distinct road or profile: smaller pickles
        key = f"{type(obj).__name__}:{json.dumps(obj.describe(), sort_keys=True, default=repr)}"
        return interned.setdefault(key, obj)

    jobs: list[BatchJob] = []
    for (model, *_), runs in groups.items():
        n_dofs = len(runs[0].scenario.model_params.dofs) + runs[0].scenario.model_params.n_corners
        size = max(1, min(batch_size, MAX_BATCH_DOFS // n_dofs,
                          math.ceil(len(runs) / max(1, workers))))  # fmt: skip
        for start in range(0, len(runs), size):
            chunk = runs[start : start + size]
            batch_runs = []
            for run in chunk:
                sc = run.scenario
                roads = sc.corner_roads()
                batch_runs.append(BatchRun(
                    params=sc.model_params.replace(**sc.plant_overrides),
                    roads=dataclasses.replace(roads, roads=tuple(intern(r) for r in roads.roads)),
                    delays=tuple(intern(p) for p in sc.delays), controller=run.built,
                    settings=sc.settings, disturbance=sc.disturbance,
                    metrics_window_s=sc.metrics_window_s, initial_state=sc.initial_state,
                ))  # fmt: skip
            jobs.append(BatchJob(len(jobs), model, tuple(r.index for r in chunk),
                                 tuple(batch_runs)))  # fmt: skip
    return jobs


class ExecutorLost(RuntimeError):
    """The executor went away mid-sweep (a Dask scheduler that stopped): the rows of the
    batches that finished are in the table; running the sweep again resumes."""


class WorkersCannotStart(RuntimeError):
    """The pool's worker processes die as they start, before any of them is up (each
    pool rebuilt for it died the same way): nothing of the sweep ran."""


#: How many pools may break before any batch has returned before the sweep stops.
START_FAILURES = 2

_MAIN_GUARD = (
    "Python's multiprocessing imports the main script again in every worker process, "
    "and this script calls the sweep when it is imported. Put the call under "
    "`if __name__ == \"__main__\":` (see examples/small_sweep.py), or pass "
    "executor=\"serial\" or \"thread\""
)


def refuse_in_starting_worker() -> None:
    """Raise `WorkersCannotStart` if this process is a multiprocessing worker still
    importing its parent's main script: a sweep started there would start workers of its
    own, for ever. (Its traceback is what that worker prints as it dies.)"""
    if getattr(multiprocessing.current_process(), "_inheriting", False):
        raise WorkersCannotStart(f"a sweep was started while a worker imported the main "
                                 f"script: {_MAIN_GUARD}")  # fmt: skip


def _start_failure_message(breaks: int) -> str:
    main = sys.modules.get("__main__")
    script = (getattr(main, "__spec__", None) is None
              and getattr(main, "__file__", None) is not None)  # fmt: skip
    why = (f"the main script is {main.__file__}, run as a file: {_MAIN_GUARD}" if script
           else "see the workers' tracebacks above")  # fmt: skip
    return (f"the sweep's worker processes died as they started, {breaks} pools in a row, "
            f"before any batch ran; {why}")


class _Pool:
    """A pool of workers behind one interface: submit, wait for the next result, stop."""

    def __init__(self, spec: str | Callable[[], cf.Executor], workers: int) -> None:
        """``spec``: as `run_sweep`'s ``executor``; ``workers``: processes or threads."""
        self.spec, self.workers = spec, workers
        self.client = self.cluster = None
        self.executor: cf.Executor | None = None
        self.kind = "callable" if callable(spec) else str(spec)
        self.started = None  # a process pool's count of workers that came up
        self._start()

    def _start(self) -> None:
        """Start the executor, the local Dask cluster or the client of a remote one."""
        spec = self.spec
        if callable(spec):
            self.executor = spec()
        elif spec == "process":
            context = worker_context()
            self.started = context.Value("i", 0)
            self.executor = cf.ProcessPoolExecutor(
                max_workers=self.workers, mp_context=context, initializer=_worker_init,
                initargs=(os.getpid(), self.started),
            )  # fmt: skip
        elif spec == "thread":
            self.executor = cf.ThreadPoolExecutor(max_workers=self.workers)
        elif spec == "serial":
            self.executor = None
        elif spec == "dask-local" or spec.startswith("dask://") or spec.startswith("tcp://"):
            try:
                # the optional extra "dask": imported only when asked for (not installed
                # by default, and 0.5-1.6 s to import where it is)
                from distributed import Client, LocalCluster
            except ImportError:
                raise InputError("--executor dask needs the extra: pip install "
                                 '"qcar_mj[dask]"') from None  # fmt: skip
            # distributed logs its own errors (a lost scheduler, retries) with tracebacks
            # on stderr; the sweep reports them itself, in one line
            for handler in logging.getLogger("distributed").handlers:  # (its loggers' own)
                handler.setLevel(logging.CRITICAL + 1)
            if spec == "dask-local":
                # its HTTP server on a free port (":0"): on its default 8787, taken by another
                # cluster, distributed warns on stderr and moves anyway
                self.cluster = LocalCluster(n_workers=self.workers, threads_per_worker=1,
                                            processes=True, dashboard_address=":0")  # fmt: skip
                self.client = Client(self.cluster)
            else:
                address = spec.replace("dask://", "tcp://", 1)
                try:
                    self.client = Client(address, timeout=DASK_CONNECT_TIMEOUT_S)
                except (OSError, ValueError) as exc:  # (TimeoutError is an OSError)
                    reason = " ".join(str(exc).split()) or type(exc).__name__
                    raise InputError(f"--executor {spec!r}: cannot reach the Dask scheduler "
                                     f"within {DASK_CONNECT_TIMEOUT_S:g} s: {reason}") from None
        else:
            check_executor(spec)  # (raises: an unknown name)

    @property
    def restartable(self) -> bool:
        """Whether `restart` can replace a broken pool (a process pool or a callable)."""
        return self.kind == "process" or callable(self.spec)

    @property
    def none_started(self) -> bool:
        """Whether this process pool's workers all died before they were up (the main
        script's guard missing); False for other pools."""
        return self.started is not None and self.started.value == 0

    def restart(self) -> None:
        """A fresh pool after a worker died (a broken process pool takes all its futures)."""
        self.stop(kill=True)
        self._start()

    @property
    def window(self) -> int:
        """How many jobs to keep submitted at once (the rest wait in the parent)."""
        return 1 if self.executor is None and self.client is None else 2 * self.workers

    def submit(self, job: BatchJob):
        """Submit one job; a future of its `run_job` result."""
        if self.client is not None:
            return self.client.submit(run_job, job, pure=False)
        if self.executor is None:
            future: cf.Future = cf.Future()
            future.job = job  # run when waited for, so rows are written as they come
            return future
        return self.executor.submit(run_job, job)

    def wait(self, futures: Sequence) -> list:
        """The futures done within `POLL_S` (maybe none)."""
        if self.executor is None and self.client is None:
            future = futures[0]
            try:
                future.set_result(run_job(future.job))
            except Exception as exc:  # the serial pool records it like the others
                future.set_exception(exc)
            return [future]
        if self.client is not None:
            from distributed import wait  # the optional extra, as in _start

            try:
                done, _ = wait(list(futures), timeout=POLL_S, return_when="FIRST_COMPLETED")
            except TimeoutError:
                return []
            except cf.CancelledError as exc:  # the scheduler went away: every future with it
                reason = " ".join(str(exc).split()[:12]) or type(exc).__name__
                raise ExecutorLost(f"--executor {self.spec!r}: the Dask scheduler went away "
                                   f"({reason} ...)") from None  # fmt: skip
            return list(done)
        done, _ = cf.wait(list(futures), timeout=POLL_S, return_when=cf.FIRST_COMPLETED)
        return list(done)

    def stop(self, kill: bool = False) -> None:
        """Shut the pool down; ``kill``: cancel what waits and end the workers now."""
        if self.client is not None:
            self.client.close()
            if self.cluster is not None:
                self.cluster.close()
            self.client = self.cluster = None
        if self.executor is not None:
            if kill and isinstance(self.executor, cf.ProcessPoolExecutor):
                processes = list(getattr(self.executor, "_processes", {}).values())
                self.executor.shutdown(wait=False, cancel_futures=True)
                for process in processes:  # the workers this pool started, by handle
                    if process.is_alive():
                        process.terminate()
                for process in processes:
                    process.join(timeout=5)
            else:
                self.executor.shutdown(wait=not kill, cancel_futures=kill)
            self.executor = None


@dataclasses.dataclass(frozen=True)
class SweepResult:
    """What a sweep gave (the rows are in ``table``).

    Attributes
    ----------
    name
        the sweep's name.
    runs
        runs in the plan.
    completed
        rows of runs that ran to their end or diverged (not failed).
    diverged
        of those, the runs stopped by the divergence bound.
    failed
        rows of runs whose batch failed (twice) or whose worker died.
    resumed
        rows kept from an earlier run of the sweep into the same folder.
    stale_dropped
        rows of that earlier table that are not in this plan (dropped).
    interrupted
        a Ctrl-C or SIGTERM stopped the sweep.
    table, csv, report
        the files written (``results.parquet``, ``results.csv``,
        ``sweep.md``).
    elapsed_s
        wall time (s).
    cpu_s
        this process's and the workers' CPU time spent on the runs (s).
    workers
        the pool's workers.
    executor
        the executor's name (``"callable"`` for a callable).
    """

    name: str
    runs: int
    completed: int
    diverged: int
    failed: int
    resumed: int
    stale_dropped: int
    interrupted: bool
    table: Path
    csv: Path
    report: Path
    elapsed_s: float
    cpu_s: float
    workers: int
    executor: str

    def as_json(self) -> dict[str, Any]:
        """The ``qcar-mj sweep --json`` object (``runs``, ``failed``, ``table``, ...)."""
        return {
            "sweep": self.name, "runs": self.runs, "completed": self.completed,
            "diverged": self.diverged, "failed": self.failed, "resumed": self.resumed,
            "stale_rows_dropped": self.stale_dropped, "interrupted": self.interrupted,
            "table": str(self.table), "csv": str(self.csv), "report": str(self.report),
            "elapsed_s": self.elapsed_s, "cpu_s": self.cpu_s, "workers": self.workers,
            "executor": self.executor,
        }  # fmt: skip


@contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
    """SIGTERM raises KeyboardInterrupt in the main thread, so finished rows are kept
    (unless a handler is already installed, e.g. the CLI's, which does the same)."""
    if (threading.current_thread() is not threading.main_thread()
            or signal.getsignal(signal.SIGTERM) not in (signal.SIG_DFL, None)):
        yield
        return

    def handler(signum, frame):  # pragma: no cover - exercised by a subprocess test
        interrupts.note(signum)  # kept should the exception be swallowed
        raise KeyboardInterrupt("terminated")

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _cpu_s() -> float:
    """User and system CPU time of this process and its finished children (s)."""
    import resource  # POSIX only: here, so the module imports where it is missing

    own = resource.getrusage(resource.RUSAGE_SELF)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def run_sweep(
    plan: SweepPlan,
    out_dir: str | Path,
    *,
    workers: int | None = None,
    executor: str | Callable[[], cf.Executor] = "process",
    batch_size: int | None = None,
    progress: bool = False,
    report: bool = True,
    on_start: Callable[[], None] | None = None,
) -> SweepResult:
    """Run the plan's runs not yet in ``out_dir``'s table, writing rows as batches finish.

    Parameters
    ----------
    plan
        from `plan_sweep`.
    out_dir
        the folder of ``results.parquet``, ``results.csv`` and ``sweep.md``.
    workers
        worker processes (threads); default one per core.
    executor
        ``"process"`` (concurrent.futures), ``"thread"``, ``"serial"``,
        ``"dask-local"`` or ``"dask://HOST:PORT"``, or a callable returning a
        `concurrent.futures.Executor`.
    batch_size
        runs per batch (default the sweep's).
    progress
        show the progress on stderr (`qcar_mj.progress`) even when no command's
        reporter is active; under one (``qcar-mj sweep``, the range sweeps of
        ``qcar-mj reproduce``) it is always shown, as its reporter says.
    report
        write ``sweep.md`` and its figures.
    on_start
        called once the sweep is accepted (its executor started, its folder's
        table read and its lock taken), before the first row is written.

    A Ctrl-C or SIGTERM stops the workers and keeps every row already written; the
    result then says ``interrupted`` (and the caller exits 130).
    """
    refuse_in_starting_worker()
    started, cpu0 = time.perf_counter(), _cpu_s()
    out = Path(out_dir)
    executor = check_executor(executor)
    workers = check_workers(workers or os.cpu_count() or 1)
    batch_size = batch_size or plan.spec.batch_size
    rows, kept, stale = _resumed(plan, out)  # read-only: a table we did not write is refused
    jobs = batch_jobs(plan, [r for r in plan.runs if r.run_id not in rows], batch_size, workers)
    created = _missing_folders(out)  # made below; removed again if the sweep is refused
    interrupted = False
    pool_workers = workers
    worker_cpu = [0.0]
    with _sigterm_as_interrupt(), contextlib.ExitStack() as held:
        try:
            interrupts.raise_if_pending()  # (a signal during planning, its exception lost)
            with contextlib.ExitStack() as running:
                pool = None
                if jobs:  # started (a Dask scheduler reached) before the folder is touched
                    pool = running.enter_context(_started(executor, min(workers, len(jobs))))
                    pool_workers = pool.workers
                out.mkdir(parents=True, exist_ok=True)
                try:
                    held.enter_context(folder_lock(out, plan.spec.name, plan.digest))
                    seen = set(rows)
                    rows, kept, stale = _resumed(plan, out)  # again, the folder now ours
                except InputError:
                    _remove_empty(created)  # a refused sweep leaves nothing behind
                    raise
                todo = [run for run in plan.runs if run.run_id not in rows]
                if set(rows) != seen:  # a twin sweep wrote rows meanwhile
                    jobs = batch_jobs(plan, todo, batch_size, workers)
                if on_start is not None:
                    on_start()
                write_table(plan, list(rows.values()), out)  # the kept rows, stale dropped
                if progress and active() is None:
                    running.enter_context(reporting())
                if todo:
                    bar = task(f"sweep {plan.spec.name}", total=len(todo), unit="runs")
                    running.callback(bar.close)
                    if pool is None:
                        pool = running.enter_context(_started(executor, min(workers, len(jobs))))
                    _drive(plan, pool, jobs, rows, out, bar, worker_cpu)
        except WorkersCannotStart:
            if not (out / RESULTS_PARQUET).is_file():  # nothing ran: nothing left behind
                _remove_empty(created)
            raise
        except ExecutorLost as exc:
            done = sum(1 for r in rows.values() if not r.get("failed"))
            raise ExecutorLost(f"{exc}; the {done} finished runs are in "
                               f"{out / RESULTS_PARQUET}: run the sweep again to resume") from None
        except KeyboardInterrupt:
            interrupted = True
            if not (out / RESULTS_PARQUET).is_file():  # stopped before anything was made
                _remove_empty(created)
                raise
        write_table(plan, list(rows.values()), out)
        own = _cpu_s() - cpu0
        if isinstance(executor, str) and executor in ("serial", "thread"):
            worker_cpu[0] = 0.0  # the runs' CPU is this process's own
        return _finish(plan, rows, kept, stale, interrupted, out, started, own + worker_cpu[0],
                       pool_workers, executor, report)


def _resumed(plan: SweepPlan, out: Path) -> tuple[dict[str, dict[str, Any]], dict, int]:
    """The rows of ``out``'s table this plan keeps (by run id, in the plan's order), those
    rows as read, and how many rows of the table are not in the plan (stale)."""
    by_id = {run.run_id: run for run in plan.runs}
    existing = read_rows(out, plan) if os.path.isdir(out) else []
    kept = {r["run_id"]: r for r in existing if r.get("run_id") in by_id and not r.get("failed")}
    stale = sum(1 for r in existing if r.get("run_id") not in by_id)
    rows: dict[str, dict[str, Any]] = {}
    for run_id, row in kept.items():
        row = dict(row)
        row["run"] = by_id[run_id].index  # the plan's order, should the file have moved
        rows[run_id] = row
    return rows, kept, stale


@contextmanager
def _started(executor: str | Callable[[], cf.Executor], workers: int) -> Iterator[_Pool]:
    """A started `_Pool`, stopped (its workers ended) when the block ends."""
    pool = _Pool(executor, workers)
    try:
        yield pool
    finally:
        pool.stop(kill=True)


def _missing_folders(folder: Path) -> list[Path]:
    """``folder`` and its ancestors that do not exist yet, innermost first."""
    missing = []
    while not os.path.lexists(folder) and folder != folder.parent:
        missing.append(folder)
        folder = folder.parent
    return missing


def _remove_empty(folders: Sequence[Path]) -> None:
    """Remove the folders this sweep made (innermost first) with what it put there (its
    lock file), as long as nothing else is in them."""
    if folders:
        with contextlib.suppress(OSError):
            (folders[0] / LOCK).unlink()
    for folder in folders:
        try:
            folder.rmdir()
        except OSError:
            return


def _finish(plan, rows, kept, stale, interrupted, out, started, cpu_s, workers, executor,
            report) -> SweepResult:  # fmt: skip
    """The `SweepResult` of the rows, and ``sweep.md`` written when ``report``."""
    elapsed = time.perf_counter() - started
    result_rows = list(rows.values())
    result = SweepResult(
        name=plan.spec.name, runs=len(plan.runs),
        completed=sum(1 for r in result_rows if not r["failed"]),
        diverged=sum(1 for r in result_rows if r.get("diverged")),
        failed=sum(1 for r in result_rows if r["failed"]), resumed=len(kept),
        stale_dropped=stale, interrupted=interrupted, table=out / RESULTS_PARQUET,
        csv=out / RESULTS_CSV, report=out / REPORT, elapsed_s=elapsed,
        cpu_s=cpu_s, workers=workers,
        executor=executor if isinstance(executor, str) else "callable",
    )  # fmt: skip
    if report:
        try:
            # matplotlib holds the GIL while it draws: a line before, not a heartbeat during
            with task(f"writing {out / REPORT} and its figures"):
                write_sweep_report(plan, result_rows, out, result)
        except KeyboardInterrupt:  # the rows are written; the report is what stopped
            result = dataclasses.replace(result, interrupted=True)
    return result


def _drive(plan: SweepPlan, pool: _Pool, jobs: Sequence[BatchJob],
           rows: dict[str, dict[str, Any]], out: Path, bar,
           worker_cpu: list[float]) -> None:  # fmt: skip
    """Submit the jobs, collect results, retry a failed batch once, write after each.

    A worker that dies breaks a process pool: every job it holds fails with it. The pool
    is rebuilt; the jobs it was running become suspects and run again one at a time,
    alone in the pool, so a job that breaks it alone is the one whose worker died: it
    is retried once and then recorded as failed rows, and the others are not blamed.
    """
    attempts = {job.number: 0 for job in jobs}
    queue: list[BatchJob] = list(jobs)
    suspects: list[BatchJob] = []
    pending: dict[Any, BatchJob] = {}
    running: dict[int, bool] = {}
    returned = False  # a batch has come back from a worker
    breaks_before_any = 0  # pools broken before that, with none of their workers up

    def submit(job: BatchJob) -> None:  # counted as an attempt unless refused
        attempts[job.number] += 1
        try:
            pending[pool.submit(job)] = job
        except BrokenProcessPool as exc:
            # a worker died since the last wait: the pool refuses new jobs at once. This
            # one never ran (not an attempt); it is handled with the jobs the pool lost.
            attempts[job.number] -= 1
            refused: cf.Future = cf.Future()
            refused.set_exception(exc)
            pending[refused] = job

    def fail(job: BatchJob, error: str) -> None:  # its runs become failed rows
        for index in job.indices:
            run = plan.runs[index]
            rows[run.run_id] = result_row(plan, run, None, error)
        if bar is not None:
            bar.advance(len(job.indices))

    while queue or suspects or pending:
        interrupts.raise_if_pending()  # a signal whose exception was swallowed (numba's cache)
        if suspects:
            if not pending:
                submit(suspects.pop(0))
        else:
            while queue and len(pending) < pool.window:
                submit(queue.pop(0))
        for future, job in pending.items():
            state = getattr(future, "running", None)
            running[job.number] = bool(state()) if callable(state) else True
        alone = len(pending) == 1
        broken: list[BatchJob] = []
        for future in pool.wait(list(pending)):
            job = pending.pop(future)
            try:
                results = future.result()
            except BrokenProcessPool:
                broken.append(job)
                continue
            except Exception as exc:  # the batch raised, or a Dask worker died
                if attempts[job.number] < BATCH_ATTEMPTS:
                    queue.append(job)
                else:
                    fail(job, f"{type(exc).__name__}: {exc}")
                    write_table(plan, list(rows.values()), out)
                continue
            returned = True
            for index, result in zip(job.indices, results, strict=True):
                run = plan.runs[index]
                rows[run.run_id] = result_row(plan, run, result)
                worker_cpu[0] += result["worker_cpu_s"]
            if bar is not None:
                bar.advance(len(job.indices))
            write_table(plan, list(rows.values()), out)
        if not broken:
            continue
        if not returned and pool.none_started:  # (a batch that kills its worker is not this)
            breaks_before_any += 1
            if breaks_before_any >= START_FAILURES:
                raise WorkersCannotStart(_start_failure_message(breaks_before_any))
        lost = broken + list(pending.values())
        pending.clear()
        if pool.restartable:
            pool.restart()
        for job in lost:
            if not pool.restartable:
                fail(job, "a worker died (the pool broke)")
            elif alone and job in broken:  # it broke the pool on its own
                if attempts[job.number] < BATCH_ATTEMPTS:
                    suspects.insert(0, job)
                else:
                    fail(job, "a worker died running this batch, twice")
            else:
                attempts[job.number] -= 1  # not attributed: it ran beside the culprit
                (suspects if running.get(job.number, True) else queue).append(job)
        write_table(plan, list(rows.values()), out)

"""Hostile inputs to ``qcar-mj sweep`` (issue 19): sizes, names that become paths,
executors and workers, results tables that this package did not write, a folder another
sweep holds, messages with control characters; then sweeps that are valid and must run.

Every rejected case meets the contract of `test_hostile_inputs` (`expect_rejected`: exit
2, one line starting ``qcar-mj: error:`` that names the input, no traceback, nothing on
stdout, no file or folder created), run in-process under its timeout and memory guard. A
case that writes a results folder first (a foreign table, a held lock) checks in
addition that what was there is left byte for byte.
"""

from __future__ import annotations

import contextlib
import fcntl
import io
import json
import os
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from test_hostile_inputs import _guard, expect_rejected, invoke, mutate, toml_dumps  # noqa: F401

from qcar_mj.cli import main
from qcar_mj.studies.sweeps import executor as executor_module
from qcar_mj.studies.sweeps import load_sweep, plan_sweep, run_sweep
from qcar_mj.studies.sweeps.lock import LOCK
from qcar_mj.studies.sweeps.spec import MAX_AXES, MAX_RUNS, MAX_RUNS_LIMIT
from qcar_mj.studies.sweeps.table import STAMP_KEY, table_stamp

#: A valid sweep every case changes in one place: two runs of 0.05 s, passive.
SWEEP: dict[str, Any] = {
    "sweep": {"name": "hs", "base": "paper-1", "controllers": ["passive"]},
    "set": {"sim.duration_s": 0.05},
    "grid": [{"key": "vehicle.m_s", "values": [550.0, 650.0]}],
}
#: A base scenario whose delay is 0 (for axes relative to a base value of 0).
ZERO_DELAY_BASE = '[sim]\nduration_s = 0.05\n[delay]\ntype = "constant"\ndelay_s = 0.0\n'


def _write(table: dict[str, Any], name: str = "sweep.toml") -> str:
    Path(name).write_text(toml_dumps(table), encoding="utf-8")
    return name


def _grid(*sizes: int) -> list[dict[str, Any]]:
    keys = [f"controller.options.passive.k{i}" for i in range(len(sizes))]
    return [
        {"key": k, "values": [float(v) for v in range(n)]} for k, n in zip(keys, sizes, strict=True)
    ]


def _random(samples: Any, axes: int = 1, method: str = "independent") -> dict[str, Any]:
    return {
        "samples": samples,
        "seed": 1,
        "method": method,
        "axis": [{"key": f"vehicle.x{i}", "low": 1.0, "high": 2.0} for i in range(axes)],
    }


def _axes_keys(n: int) -> list[dict[str, Any]]:
    return [{"key": f"controller.options.passive.k{i}", "values": [1.0]} for i in range(n)]


# --------------------------------------------------------------------------------------
# The sweep file: sizes, names, keys (refused before anything is planned or written).

SPEC_CASES = [
    # sizes: counted from the file's numbers before any run (or list) is made
    ("grid 3 x 1000", {"grid": _grid(1000, 1000, 1000)}, ["max_runs", "1,000,000,000"]),
    ("grid 10 x 1000", {"grid": _grid(*[1000] * 10)}, ["max_runs"]),
    ("grid 1e4 x 1e5 samples", {"grid": _grid(10_000), "random": _random(100_000)}, ["max_runs"]),
    ("one over max_runs", {"grid": _grid(MAX_RUNS + 1)}, ["max_runs", str(MAX_RUNS)]),
    (
        "range num 1e9",
        {"grid": [{"key": "vehicle.m_s", "range": {"start": 0.0, "stop": 1.0, "num": 10**9}}]},
        ["num", "max_runs"],
    ),
    (
        "range num 1e18",
        {"grid": [{"key": "vehicle.m_s", "range": {"start": 0.0, "stop": 1.0, "num": 10**18}}]},
        ["num", "max_runs"],
    ),
    (
        "range num float",
        {"grid": [{"key": "vehicle.m_s", "range": {"start": 0.0, "stop": 1.0, "num": 1e9}}]},
        ["num"],
    ),
    (
        "range step 1e-12",
        {"grid": [{"key": "vehicle.m_s", "range": {"start": 0.0, "stop": 1.0, "step": 1e-12}}]},
        ["step", "max_runs"],
    ),
    (
        "range step to inf",
        {
            "grid": [
                {"key": "vehicle.m_s", "range": {"start": -1e308, "stop": 1e308, "step": 1e-300}}
            ]
        },
        ["step", "max_runs"],
    ),
    (
        "range step 0",
        {"grid": [{"key": "vehicle.m_s", "range": {"start": 0.0, "stop": 1.0, "step": 0.0}}]},
        ["step"],
    ),
    ("samples 1e9", {"random": _random(10**9)}, ["samples", "max_runs"]),
    ("samples 1e30", {"random": _random(10**30)}, ["samples"]),
    ("samples float", {"random": _random(1e30)}, ["samples"]),
    (
        "sobol 21202 axes",
        {"grid": [], "random": _random(4, 21_202, "sobol")},
        ["random.axis", str(MAX_AXES)],
    ),
    ("1001 grid axes", {"grid": _axes_keys(MAX_AXES + 1)}, ["grid", str(MAX_AXES)]),
    (
        "samples x controllers",
        {
            "grid": [],
            "sweep.controllers": ["passive", "skyhook"],
            "random": _random(MAX_RUNS // 2 + 1),
        },
        ["max_runs", "2 controllers"],
    ),
    ("max_runs small", {"sweep.max_runs": 1}, ["max_runs", "= 1"]),
    ("max_runs 0", {"sweep.max_runs": 0}, ["max_runs"]),
    ("max_runs negative", {"sweep.max_runs": -5}, ["max_runs"]),
    (
        "max_runs over the limit",
        {"sweep.max_runs": MAX_RUNS_LIMIT + 1},
        ["max_runs", str(MAX_RUNS_LIMIT)],
    ),
    ("max_runs float", {"sweep.max_runs": 1e6}, ["max_runs"]),
    ("max_runs bool", {"sweep.max_runs": True}, ["max_runs"]),
    ("max_runs text", {"sweep.max_runs": "many"}, ["max_runs"]),
    # names that become paths (the default folder qcar_mj_sweep_<name>)
    ("name escapes", {"sweep.name": "x/../../../escape"}, ["[sweep] name", "escape"]),
    ("name dot dot", {"sweep.name": ".."}, ["[sweep] name"]),
    ("name dot", {"sweep.name": "."}, ["[sweep] name"]),
    ("name absolute", {"sweep.name": "/tmp/abs"}, ["[sweep] name"]),
    ("name backslash", {"sweep.name": "a\\b"}, ["[sweep] name"]),
    ("name newline", {"sweep.name": "car\n"}, ["[sweep] name", "\\n"]),
    ("name escape char", {"sweep.name": "a\x1b[31m"}, ["[sweep] name"]),
    ("name empty", {"sweep.name": ""}, ["[sweep] name"]),
    ("name NUL", {"sweep.name": "a\x00b"}, ["[sweep] name"]),
    ("name blank", {"sweep.name": "   "}, ["[sweep] name"]),
    ("name too long", {"sweep.name": "n" * 201}, ["[sweep] name", "200"]),
    ("name not text", {"sweep.name": 5}, ["[sweep] name"]),
    # metrics, axes
    ("metrics empty", {"sweep.metrics": []}, ["[sweep] metrics"]),
    ("metrics of another car", {"sweep.metrics": ["itae_suspension_fl"]}, ["itae_suspension_fl"]),
]


@pytest.mark.parametrize(("label", "changes", "names"), SPEC_CASES, ids=[c[0] for c in SPEC_CASES])
def test_a_bad_sweep_file_is_refused_before_any_work(label, changes, names, capsys):
    path = _write(mutate(SWEEP, changes))
    expect_rejected(["sweep", path], [*names], capsys, outside=["../escape", "../../escape"])


PLAN_CASES = [
    (
        "duplicate point",
        {"grid": [{"key": "vehicle.m_s", "values": [550.0, 550.0]}]},
        ["vehicle.m_s", "550.0", "same run"],
    ),
    (
        "duplicate pair",
        {
            "grid": [
                {"keys": ["vehicle.m_s", "vehicle.m_u"], "values": [[550.0, 40.0], [550.0, 40.0]]}
            ]
        },
        ["vehicle.m_s", "vehicle.m_u", "same run"],
    ),
    (
        "duplicate tyre",
        {"grid": [{"key": "vehicle.tyre", "values": ["linear", "linear"]}]},
        ["vehicle.tyre", "'linear'", "same run"],
    ),
    ("mixed kinds", {"grid": [{"key": "road.seed", "values": [1, "one"]}]}, ["road.seed"]),
    (
        "log-uniform around 0",
        {
            "sweep.base": "zero.toml",
            "grid": [],
            "random": {
                "samples": 2,
                "axis": [{"key": "delay.delay_s", "distribution": "log-uniform", "relative": 0.2}],
            },
        },
        ["delay.delay_s", "log-uniform", "> 0"],
    ),
    (
        "normal around 0",
        {
            "sweep.base": "zero.toml",
            "grid": [],
            "random": {
                "samples": 2,
                "axis": [{"key": "delay.delay_s", "distribution": "normal", "relative": 0.2}],
            },
        },
        ["delay.delay_s", "no width"],
    ),
    (
        "uniform around 0",
        {
            "sweep.base": "zero.toml",
            "grid": [],
            "random": {"samples": 2, "axis": [{"key": "delay.delay_s", "relative": 0.2}]},
        },
        ["delay.delay_s", "no width"],
    ),
    (
        "log-uniform around a negative",
        {
            "sweep.base": "zero.toml",
            "grid": [],
            "random": {
                "samples": 2,
                "axis": [
                    {"key": "initial.heave_m", "distribution": "log-uniform", "relative": 0.2}
                ],
            },
        },
        ["initial.heave_m"],
    ),
]


@pytest.mark.parametrize(("label", "changes", "names"), PLAN_CASES, ids=[c[0] for c in PLAN_CASES])
def test_a_sweep_that_plans_no_valid_runs_is_refused(label, changes, names, capsys):
    Path("zero.toml").write_text(ZERO_DELAY_BASE + "[initial]\nheave_m = -0.01\n")
    path = _write(mutate(SWEEP, changes))
    expect_rejected(["sweep", path], names, capsys)


# --------------------------------------------------------------------------------------
# Options: --out, --workers, --executor.

LONG_HOST = "h" * 300
OPTION_CASES = [
    (["--out", ""], ["--out"]),
    (["--out", "   "], ["--out"]),
    (["--out", "a\nfile/out"], ["--out", "\\n"]),  # under a file, not a folder
    (["--workers", "0"], ["--workers"]),
    (["--workers", "-3"], ["--workers"]),
    (["--workers", "257"], ["--workers", "256"]),
    (["--workers", "100000"], ["--workers", "256"]),
    (["--workers", "1" + "0" * 30], ["--workers"]),
    (["--workers", "1e30"], ["--workers"]),
    (["--workers", "two"], ["--workers"]),
    (["--executor", "carrier-pigeon"], ["--executor", "carrier-pigeon"]),
    (["--executor", ""], ["--executor", "''"]),
    (["--executor", "Process"], ["--executor"]),
    (["--executor", "dask://"], ["--executor", "dask://"]),
    (["--executor", "tcp://"], ["--executor", "tcp://"]),
    (["--executor", "dask://host"], ["--executor", "port"]),
    (["--executor", "dask://host:notaport"], ["--executor", "notaport"]),
    (["--executor", "dask://host:0"], ["--executor", "port"]),
    (["--executor", "dask://host:70000"], ["--executor", "70000"]),
    (["--executor", "dask://[::1"], ["--executor", "[::1"]),
    (["--executor", "dask://[::zz]:8786"], ["--executor", "IPv6"]),
    (["--executor", f"dask://{LONG_HOST}:8786"], ["--executor", "253"]),
    (["--executor", f"dask://{'a' * 64}.example:8786"], ["--executor", "host name"]),
    (["--executor", "dask://a..b:8786"], ["--executor", "host name"]),
    (["--executor", "dask://host:8786/path"], ["--executor", "nothing else"]),
    (["--executor", "dask://user@host:8786"], ["--executor", "nothing else"]),
    (["--executor", "dask://ho st:8786"], ["--executor"]),
    (["--executor", "dask://host\n:8786"], ["--executor", "\\n"]),
    (["--executor", "dask://hôst:8786"], ["--executor", "host name"]),
    (["--batch-size", "0"], ["--batch-size"]),
]


@pytest.mark.parametrize(("options", "names"), OPTION_CASES,
                         ids=[" ".join(c[0])[:50] for c in OPTION_CASES])  # fmt: skip
def test_a_bad_option_is_refused_before_any_work(options, names, capsys):
    Path("a\nfile").write_text("")
    path = _write(SWEEP)
    expect_rejected(["sweep", path, *options], names, capsys)


def test_a_sweep_file_path_with_a_newline_is_one_line(capsys):
    expect_rejected(["sweep", "no\nsuch.toml"], ["\\n"], capsys)
    Path("bad\nname.toml").write_text("[sweep\n")
    expect_rejected(["sweep", "bad\nname.toml"], ["\\n"], capsys)


def test_an_unreachable_scheduler_leaves_nothing_behind(capsys, monkeypatch):
    pytest.importorskip("distributed")
    import socket

    with socket.socket() as probe:  # a port nothing listens on
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    monkeypatch.setattr(executor_module, "DASK_CONNECT_TIMEOUT_S", 1.0)
    path = _write(SWEEP)
    expect_rejected(["sweep", path, "--out", "out", "--executor", f"tcp://127.0.0.1:{port}"],
                    ["--executor", "cannot reach"], capsys)  # fmt: skip


# --------------------------------------------------------------------------------------
# Results tables the sweep did not write, and folders another sweep holds: refused by
# name, before any row is read, and left as they were.


def _stamped(plan, columns: dict[str, Any], stamp: dict[str, Any] | None = None) -> pa.Table:
    table = pa.table(columns)
    return table.replace_schema_metadata(
        {STAMP_KEY: json.dumps(stamp if stamp is not None else table_stamp(plan))}
    )


def _lead(plan, **changes) -> dict[str, Any]:
    """The lead columns of one valid row of ``plan``'s first run, with ``changes``."""
    run = plan.runs[0]
    row = {"run": [0], "run_id": [run.run_id], "sweep": [plan.spec.name], "controller": ["passive"],
           "sample": pa.nulls(1, pa.int64()), "status": ["completed"], "verdict": ["ok"],
           "kept_stability": [True], "diverged": [False], "diverged_at_s": pa.nulls(1),
           "diverged_quantity": [""], "growth_ratio": [1.0], "max_travel_m": [0.01],
           "samples": [51], "failed": [False], "error": [""], "qcar_mj_version": ["x"],
           "vehicle.m_s": [550.0], "rms_control": [0.0]}  # fmt: skip
    row.update(changes)
    return {k: v for k, v in row.items() if v is not None}


def _table_cases():
    """(label, writer(folder, plan), names): what ``out/results.parquet`` is made of."""

    def foreign(folder, plan):
        pq.write_table(pa.table({"a": [1, 2, 3]}), folder / "results.parquet")

    def foreign_with_our_columns(folder, plan):
        pq.write_table(pa.table(_lead(plan)), folder / "results.parquet")

    def many_rows(folder, plan):  # 12 M rows, about 25 kB on disk
        pq.write_table(pa.table({"run": pa.nulls(12_000_000, pa.int64())}),
                       folder / "results.parquet")  # fmt: skip

    def many_rows_forged(folder, plan):
        stamp = {**table_stamp(plan), "runs": 12_000_000}
        pq.write_table(_stamped(plan, {"run": pa.nulls(12_000_000, pa.int64())}, stamp),
                       folder / "results.parquet")  # fmt: skip

    def more_rows_than_stamped(folder, plan):
        stamp = {**table_stamp(plan), "runs": 1}
        pq.write_table(_stamped(plan, {"run": list(range(5))}, stamp), folder / "results.parquet")

    def a_folder(folder, plan):
        (folder / "results.parquet").mkdir()
        (folder / "results.parquet" / "part-0.parquet").write_bytes(b"PAR1")

    def a_fifo(folder, plan):
        os.mkfifo(folder / "results.parquet")

    def a_device(folder, plan):
        (folder / "results.parquet").symlink_to("/dev/zero")

    def empty(folder, plan):
        (folder / "results.parquet").write_bytes(b"")

    def garbage(folder, plan):
        (folder / "results.parquet").write_bytes(b"PAR1" + b"\0" * 100 + b"PAR1")

    def truncated(folder, plan):
        pq.write_table(_stamped(plan, _lead(plan)), folder / "t.parquet")
        data = (folder / "t.parquet").read_bytes()
        (folder / "t.parquet").unlink()
        (folder / "results.parquet").write_bytes(data[: len(data) // 2])

    def metric_as_text(folder, plan):
        pq.write_table(_stamped(plan, _lead(plan, rms_control=["0.5"])), folder / "results.parquet")

    def run_id_as_lists(folder, plan):
        pq.write_table(_stamped(plan, _lead(plan, run_id=[["a", "b"]])),
                       folder / "results.parquet")  # fmt: skip

    def failed_as_text(folder, plan):
        pq.write_table(_stamped(plan, _lead(plan, failed=["no"])), folder / "results.parquet")

    def axis_as_struct(folder, plan):
        pq.write_table(_stamped(plan, _lead(plan, **{"vehicle.m_s": [{"a": 1}]})),
                       folder / "results.parquet")  # fmt: skip

    def missing_column(folder, plan):
        pq.write_table(_stamped(plan, _lead(plan, failed=None)), folder / "results.parquet")

    def another_sweep(folder, plan):
        stamp = {**table_stamp(plan), "sweep": "someone-else"}
        pq.write_table(_stamped(plan, _lead(plan), stamp), folder / "results.parquet")

    def another_version(folder, plan):
        stamp = {**table_stamp(plan), "qcar_mj": "0.0.1"}
        pq.write_table(_stamped(plan, _lead(plan), stamp), folder / "results.parquet")

    def another_schema(folder, plan):
        stamp = {**table_stamp(plan), "schema": 99}
        pq.write_table(_stamped(plan, _lead(plan), stamp), folder / "results.parquet")

    def stamp_not_json(folder, plan):
        table = pa.table(_lead(plan)).replace_schema_metadata({STAMP_KEY: b"{not json"})
        pq.write_table(table, folder / "results.parquet")

    def stamp_a_list(folder, plan):
        table = pa.table(_lead(plan)).replace_schema_metadata({STAMP_KEY: b"[1, 2]"})
        pq.write_table(table, folder / "results.parquet")

    def stamp_runs_text(folder, plan):
        stamp = {**table_stamp(plan), "runs": "many"}
        pq.write_table(_stamped(plan, _lead(plan), stamp), folder / "results.parquet")

    def held_by_another_sweep(folder, plan):
        lock = open(folder / LOCK, "w")  # held until the case ends
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        lock.write(json.dumps({"sweep": "other", "sweep_hash": "0" * 20, "pid": 1}))
        lock.flush()
        return lock

    def held_by_an_edited_twin(folder, plan):
        lock = open(folder / LOCK, "w")  # held until the case ends
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        lock.write(json.dumps({"sweep": plan.spec.name, "sweep_hash": "1" * 20, "pid": 1}))
        lock.flush()
        return lock

    table_named = ["results.parquet"]
    return [
        ("foreign parquet", foreign, [*table_named, "stamp"]),
        ("foreign with our columns", foreign_with_our_columns, [*table_named, "stamp"]),
        ("12 M rows, no stamp", many_rows, [*table_named, "stamp"]),
        ("12 M rows, forged stamp", many_rows_forged, [*table_named, str(MAX_RUNS_LIMIT)]),
        ("more rows than stamped", more_rows_than_stamped, [*table_named, "5 rows"]),
        ("a folder", a_folder, [*table_named, "not a regular file"]),
        ("a fifo", a_fifo, [*table_named, "not a regular file"]),
        ("a device", a_device, [*table_named, "not a regular file"]),
        ("empty", empty, [*table_named, "Parquet"]),
        ("garbage", garbage, [*table_named, "Parquet"]),
        ("truncated", truncated, [*table_named, "Parquet"]),
        ("metric as text", metric_as_text, [*table_named, "rms_control"]),
        ("run_id as lists", run_id_as_lists, [*table_named, "run_id"]),
        ("failed as text", failed_as_text, [*table_named, "failed"]),
        ("axis as a struct", axis_as_struct, [*table_named, "vehicle.m_s"]),
        ("a lead column missing", missing_column, [*table_named, "failed"]),
        ("another sweep's", another_sweep, [*table_named, "someone-else"]),
        ("another version's", another_version, [*table_named, "0.0.1"]),
        ("another schema", another_schema, [*table_named, "99"]),
        ("stamp not JSON", stamp_not_json, [*table_named, "stamp"]),
        ("stamp a list", stamp_a_list, [*table_named, "schema"]),
        ("stamp runs text", stamp_runs_text, [*table_named, "run count"]),
        ("held by another sweep", held_by_another_sweep, ["--out", "'other'", "in use"]),
        ("held by an edited twin", held_by_an_edited_twin, ["--out", "'hs'", "in use"]),
    ]


TABLE_CASES = _table_cases()


def _snapshot(folder: Path) -> dict[str, bytes | str]:
    found: dict[str, bytes | str] = {}
    for path in sorted(folder.rglob("*")):
        if path.is_symlink() or not path.exists():
            found[str(path)] = "link"
        elif path.is_fifo():
            found[str(path)] = "fifo"
        elif path.is_dir():
            found[str(path)] = "dir"
        else:
            found[str(path)] = path.read_bytes()
    return found


@pytest.mark.parametrize(("label", "writer", "names"), TABLE_CASES,
                         ids=[c[0] for c in TABLE_CASES])  # fmt: skip
def test_a_results_table_it_did_not_write_is_refused_and_kept(label, writer, names, capsys):
    path = _write(SWEEP)
    plan = plan_sweep(load_sweep(path))
    out = Path("out")
    out.mkdir()
    holder = writer(out, plan)
    before = _snapshot(out)
    try:
        expect_rejected(["sweep", path, "--out", "out", "--executor", "serial"], names, capsys)
    finally:
        if holder is not None:
            holder.close()
    assert _snapshot(out) == before  # nothing overwritten, nothing added


# --------------------------------------------------------------------------------------
# Valid sweeps that must run.


def _run(argv: list[str], capsys, timeout_s: int = 20) -> tuple[int, dict[str, Any], str]:
    code, out, err = invoke(argv, capsys, timeout_s)
    assert "Traceback" not in err, err
    return code, (json.loads(out) if out.strip() else {}), err


VALID = [
    (
        "delay tables",
        {
            "grid": [
                {
                    "key": "delay",
                    "values": [{"type": "constant", "delay_s": 0.01}, {"type": "none"}],
                }
            ]
        },
        2,
    ),
    (
        "vehicle models",
        {"grid": [{"key": "vehicle.model", "values": ["quarter_car", "full_car"]}]},
        2,
    ),
    ("tyre laws", {"grid": [{"key": "vehicle.tyre", "values": ["linear", "unilateral"]}]}, 2),
    ("full-bump defaults", {"sweep.base": "full-bump", "grid": []}, 1),
    (
        "half car grid",
        {"sweep.base": "half-bump", "grid": [{"key": "vehicle.m_s", "values": [550.0, 650.0]}]},
        2,
    ),
    ("name with spaces and umlauts", {"sweep.name": "Straße 1 (test)"}, 2),
    (
        "max_runs raised",
        {
            "sweep.max_runs": MAX_RUNS + 1,
            "grid": [{"key": "vehicle.m_s", "range": {"start": 500.0, "stop": 700.0, "num": 3}}],
        },
        3,
    ),
]


@pytest.fixture(scope="module", autouse=True)
def _batch_compiled(tmp_path_factory):
    """Run a few of the valid sweeps once before the cases, outside their timeouts: on a
    cold numba cache the first batch compiles the batch engine, which the per-case
    timeout (there to catch hangs) must not count."""
    root = tmp_path_factory.mktemp("batch-compile")
    previous = Path.cwd()
    os.chdir(root)
    try:
        for label, changes, _ in VALID:
            if label not in ("tyre laws", "full-bump defaults", "half car grid"):
                continue
            path = _write(mutate(SWEEP, changes))
            out, err = io.StringIO(), io.StringIO()
            with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
                code = main(["sweep", path, "--out", label.replace(" ", "-"),
                             "--executor", "serial", "--json", "--quiet"])  # fmt: skip
            assert code == 0, f"{label}: exit {code}; {err.getvalue()[-500:]}"
    finally:
        os.chdir(previous)


@pytest.mark.parametrize(("label", "changes", "runs"), VALID, ids=[c[0] for c in VALID])
def test_a_valid_sweep_runs(label, changes, runs, capsys):
    path = _write(mutate(SWEEP, changes))
    code, result, err = _run(["sweep", path, "--out", "out", "--executor", "serial", "--json"],
                             capsys)  # fmt: skip
    assert code == 0, err
    assert (result["runs"], result["completed"], result["failed"]) == (runs, runs, 0)
    assert (Path("out") / "sweep.md").is_file()
    assert not [line for line in err.splitlines() if "Warning" in line], err


def test_default_metrics_follow_the_corners(tmp_path):
    quarter = plan_sweep(load_sweep(_write(SWEEP, "q.toml")))
    full = plan_sweep(load_sweep(_write(mutate(SWEEP, {"sweep.base": "full-bump"}), "f.toml")))
    both = plan_sweep(
        load_sweep(
            _write(
                mutate(
                    SWEEP,
                    {"grid": [{"key": "vehicle.model", "values": ["quarter_car", "full_car"]}]},
                ),
                "b.toml",
            )
        )
    )
    assert quarter.spec.metrics == ("itae_suspension", "rms_sprung_acc", "max_suspension_travel",
                                    "rms_control")  # fmt: skip
    assert full.spec.metrics == ("itae_suspension_fl", "rms_sprung_acc_fl",
                                 "max_suspension_travel_fl", "rms_control_fl")  # fmt: skip
    assert both.spec.metrics == quarter.spec.metrics + full.spec.metrics


def test_the_tyre_law_is_part_of_the_run_id(tmp_path):
    linear = plan_sweep(load_sweep(_write(SWEEP, "l.toml")))
    unilateral = plan_sweep(
        load_sweep(
            _write(
                mutate(SWEEP, {"set": {"sim.duration_s": 0.05, "vehicle.tyre": "unilateral"}}),
                "u.toml",
            )
        )
    )
    assert not {r.run_id for r in linear.runs} & {r.run_id for r in unilateral.runs}


@pytest.mark.parametrize("executor", ["serial", "thread", "process", "dask-local"])
def test_the_unilateral_tyre_runs_on_every_executor(executor, capsys):
    if executor == "dask-local":
        pytest.importorskip("distributed")
    path = _write(mutate(SWEEP, {"set": {"sim.duration_s": 0.05, "vehicle.tyre": "unilateral"}}))
    code, result, err = _run(
        ["sweep", path, "--out", "out", "--executor", executor, "--workers", "2", "--json"],
        capsys,
        timeout_s=150,
    )  # (a Dask cluster starts and its workers load numba: 25-60 s)
    assert code == 0 and (result["completed"], result["failed"]) == (2, 0), err
    assert result["workers"] <= 2


@pytest.mark.parametrize("executor", ["serial", "thread"])
def test_a_failing_batch_is_failed_rows_on_every_executor(executor, capsys, monkeypatch):
    def broken(model, runs):
        raise RuntimeError("a batch that fails")

    monkeypatch.setattr(executor_module, "run_batch", broken)
    path = _write(SWEEP)
    code, result, err = _run(["sweep", path, "--out", "out", "--executor", executor, "--json"],
                             capsys)  # fmt: skip
    assert code == 1, err
    assert (result["failed"], result["completed"]) == (2, 0)
    rows = pq.read_table("out/results.parquet").to_pylist()
    assert all(r["error"] == "RuntimeError: a batch that fails" for r in rows)


def test_a_pool_has_no_more_workers_than_batches(capsys):
    path = _write(SWEEP)  # two runs
    code, result, err = _run(["sweep", path, "--out", "out", "--executor", "thread",
                              "--workers", "256", "--json"], capsys)  # fmt: skip
    assert code == 0, err
    assert result["workers"] == 2


def test_the_table_carries_its_stamp_and_a_resume_reads_it(capsys):
    path = _write(SWEEP)
    assert _run(["sweep", path, "--out", "out", "--executor", "serial", "--json"], capsys)[0] == 0
    plan = plan_sweep(load_sweep(path))
    stamp = json.loads(pq.read_schema("out/results.parquet").metadata[STAMP_KEY])
    assert stamp == table_stamp(plan)
    assert stamp["sweep"] == "hs" and stamp["runs"] == 2 and len(stamp["sweep_hash"]) == 20
    code, result, _ = _run(["sweep", path, "--out", "out", "--executor", "serial", "--json"],
                           capsys)  # fmt: skip
    assert code == 0 and result["resumed"] == 2
    # an edited sweep of the same name still resumes what it shares
    edited = _write(mutate(SWEEP, {"grid": [{"key": "vehicle.m_s", "values": [550.0, 600.0]}]}))
    code, result, _ = _run(["sweep", edited, "--out", "out", "--executor", "serial", "--json"],
                           capsys)  # fmt: skip
    assert code == 0 and (result["resumed"], result["stale_rows_dropped"]) == (1, 1)


def test_the_same_sweep_beside_itself_goes_on(capsys):
    path = _write(SWEEP)
    plan = plan_sweep(load_sweep(path))
    out = Path("out")
    out.mkdir()
    with open(out / LOCK, "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        lock.write(json.dumps({"sweep": "hs", "sweep_hash": plan.digest, "pid": 1}))
        lock.flush()
        result = run_sweep(plan, out, executor="serial", report=False)
    assert (result.completed, result.failed) == (2, 0)


def test_a_refused_sweep_in_a_new_folder_leaves_no_folder(monkeypatch):
    """The lock refuses after the folders were made: they go again, and only they."""
    path = _write(SWEEP)
    plan = plan_sweep(load_sweep(path))

    def refuse(*args):
        raise executor_module.InputError("--out: held")

    monkeypatch.setattr(executor_module, "folder_lock", refuse)
    with pytest.raises(executor_module.InputError):
        run_sweep(plan, Path("new") / "deeper" / "out", executor="serial", report=False)
    assert not Path("new").exists()
    Path("kept").mkdir()
    with pytest.raises(executor_module.InputError):
        run_sweep(plan, Path("kept") / "out", executor="serial", report=False)
    assert Path("kept").is_dir() and not (Path("kept") / "out").exists()

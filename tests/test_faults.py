"""Faults while a command runs (issue #9): a full disk, an unwritable folder, SIGINT and
SIGTERM mid-run, two processes writing the same outputs, a recording whose writer
stops. Each must end in a clear line and the documented exit status, keep what could be
kept (the printed results, the partial trajectory, a recording with its footer), and
leave no half-written file under an output's name.

A full disk is a small tmpfs where the test may mount one (root on Linux), else a
stand-in: the output's temporary file is a symlink to ``/dev/full``, whose every write
fails with ENOSPC.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import numpy as np
import pytest
from rrd_contents import read_columns, rerun_verify, status

from qcar_mj import outputs
from qcar_mj.analysis.trajectory import Trajectory
from qcar_mj.cli import EXIT_FAILED, EXIT_INTERRUPTED, EXIT_TERMINATED, EXIT_USAGE, main
from qcar_mj.errors import OutputError
from qcar_mj.recording import sinks
from qcar_mj.recording import stream as st

SHORT = '[sim]\nduration_s = 0.5\n[road]\ntype = "bump"\nheight_m = 0.05\n'
#: Long enough to be stopped part-way by a signal, whatever the machine's load.
LONG = "[sim]\nduration_s = 120.0\n"


def _scenario(folder: Path, text: str = SHORT, name: str = "short.toml") -> Path:
    path = folder / name
    path.write_text(text)
    return path


def _stderr_lines(capsys) -> list[str]:
    return [line for line in capsys.readouterr().err.splitlines() if line.strip()]


def _leftovers(folder: Path) -> list[str]:
    return [p.name for p in folder.iterdir() if p.name.startswith(outputs.TEMPORARY_PREFIX)]


@pytest.fixture
def full_folder(tmp_path, monkeypatch):
    """A folder on a full file system: a 64 KiB tmpfs, or the /dev/full stand-in."""
    folder = tmp_path / "full"
    folder.mkdir()
    mounted = False
    if sys.platform.startswith("linux") and os.geteuid() == 0:
        mounted = subprocess.run(
            ["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(folder)],
            capture_output=True,
        ).returncode == 0
    if mounted:
        (folder / "filler").write_bytes(b"\0" * 60_000)  # leave almost nothing free
    else:
        if not Path("/dev/full").exists():
            pytest.skip("neither a tmpfs mount nor /dev/full is available")

        def to_dev_full(path: Path) -> Path:
            link = path.with_name(f"{outputs.TEMPORARY_PREFIX}{uuid.uuid4().hex}-{path.name}")
            link.symlink_to("/dev/full")
            return link

        monkeypatch.setattr(outputs, "temporary_path", to_dev_full)
        monkeypatch.setattr(sinks, "temporary_path", to_dev_full)
    yield folder
    if mounted:
        subprocess.run(["umount", "-l", str(folder)], check=False)


def test_a_full_disk_under_the_recording_keeps_the_run(tmp_path, full_folder, capsys):
    npz = tmp_path / "kept.npz"
    code = main(["run", str(_scenario(tmp_path)), "--json", "--save", str(npz),
                 "--rrd", str(full_folder / "run.rrd")])  # fmt: skip
    assert code == EXIT_FAILED
    report = json.loads(capsys.readouterr().out)  # the results were printed
    assert report["status"] == "completed"
    assert len(Trajectory.load(npz)) == 501  # and the trajectory saved
    assert not (full_folder / "run.rrd").exists()
    assert not _leftovers(full_folder)


def test_a_full_disk_under_the_trajectory_keeps_the_results(tmp_path, full_folder, capsys):
    npz = full_folder / "run.npz"
    code = main(["run", str(_scenario(tmp_path)), "--json", "--save", str(npz)])
    assert code == EXIT_FAILED
    captured = capsys.readouterr()
    assert json.loads(captured.out)["status"] == "completed"
    lines = [line for line in captured.err.splitlines() if line.strip()]
    assert lines[-1] == f"qcar-mj: trajectory file {npz} not written: no space left on the device"
    assert "Traceback" not in captured.err
    assert not npz.exists() and not _leftovers(full_folder)  # no truncated .npz


def test_a_full_disk_under_the_report_keeps_the_tables(tmp_path, full_folder, monkeypatch,
                                                       capsys):
    from rrd_contents import document

    from qcar_mj.studies import report as report_module

    monkeypatch.setattr(report_module.figures, "figures_available", lambda: False)
    real_write = report_module.write_text  # the report alone lands on the full disk
    monkeypatch.setattr(report_module, "write_text",
                        lambda path, text, what: real_write(full_folder / path.name, text, what))
    out = tmp_path / "rep"
    assert _reproduce_short(out, monkeypatch) == EXIT_FAILED
    captured = capsys.readouterr()
    assert set(json.loads(captured.out)["tables"]) == {"suspension", "tyre"}  # printed first
    assert captured.err.splitlines()[-1] == (
        f"qcar-mj: report {full_folder / 'report.md'} not written: no space left on the device"
    )
    assert "Table 1" in document(read_columns(out / "paper.rrd"), "/summary/tables")
    assert not (full_folder / "report.md").exists() and not _leftovers(full_folder)


def _reproduce_short(out: Path, monkeypatch) -> int:
    """``qcar-mj reproduce`` of the paper's scenarios for 0.5 s with smc and hinf and
    no range sweeps, variants or tyre runs (what is tested is where the
    outputs go, not the study: the whole study takes minutes)."""
    import dataclasses

    from qcar_mj.scenarios import PAPER_SCENARIOS
    from qcar_mj.studies import reproduce as reproduce_module

    real_reproduce, real_load = reproduce_module.reproduce, reproduce_module.load_scenario

    def short(name):
        scenario = real_load(name)
        settings = dataclasses.replace(scenario.settings, duration_s=0.5)
        return dataclasses.replace(scenario, settings=settings, metrics_window_s=None)

    monkeypatch.setattr(reproduce_module, "load_scenario", short)
    monkeypatch.setattr(reproduce_module, "reproduce", lambda **kw: real_reproduce(
        PAPER_SCENARIOS, ("smc", "hinf"), uncertain=False, variants=False, tyres=False,
        hinf_variants=("hinf",), **{**kw, "ranges_dir": None}))  # fmt: skip
    return main(["reproduce", "--out", str(out), "--json"])


def test_an_unwritable_folder_is_refused_before_the_run(tmp_path, monkeypatch, capsys):
    folder = tmp_path / "locked"
    folder.mkdir()
    folder.chmod(0o500)
    if os.access(folder, os.W_OK):  # root ignores the mode: stand in for the refusal
        real = outputs.tempfile.mkstemp

        def refuse(*args, **kwargs):
            if Path(kwargs.get("dir", "")) == folder:
                raise PermissionError(13, "Permission denied")
            return real(*args, **kwargs)

        monkeypatch.setattr(outputs.tempfile, "mkstemp", refuse)
    for option, name in (("--save", "x.npz"), ("--rrd", "x.rrd")):
        code = main(["run", str(_scenario(tmp_path)), option, str(folder / name)])
        assert code == EXIT_USAGE
        (line,) = _stderr_lines(capsys)  # one line, and no "running ..." before it
        assert line.startswith(f"qcar-mj: error: {option}: the folder of the ")
        assert str(folder) in line and line.endswith("Permission denied")
    folder.chmod(0o700)


def test_a_recording_whose_writer_stops_does_not_stop_the_run(tmp_path, monkeypatch):
    from qcar_mj.controllers import PassiveController
    from qcar_mj.inputs.roads import BumpRoad
    from qcar_mj.sim.settings import SimSettings
    from qcar_mj.sim.simulate import simulate
    from qcar_mj.vehicle.model import load_vehicle

    rec = st.Recording(tmp_path / "stopped.rrd")
    calls = {"n": 0}

    def flush(timeout_sec=None):
        assert timeout_sec is not None  # every flush has a timeout
        calls["n"] += 1
        if calls["n"] > 2:
            raise RuntimeError("File-writer thread shut down prematurely")

    monkeypatch.setattr(rec.rerun_stream, "flush", flush)
    with rec.stream("run", send_interval_s=0.0) as run:
        trajectory = simulate(load_vehicle(), BumpRoad(), PassiveController(),
                              settings=SimSettings(duration_s=0.5, control_rate_hz=250.0),
                              on_block=run.on_block, block_size=10)  # fmt: skip
    assert len(trajectory) == 126  # the run went on
    assert rec.failure is not None and "not written" in rec.failure
    with pytest.raises(OutputError, match=r"stopped\.rrd not written"):
        rec.close()
    assert not (tmp_path / "stopped.rrd").exists() and not _leftovers(tmp_path)


# -- signals --------------------------------------------------------------------------------


def _start(tmp_path: Path, *options: str) -> subprocess.Popen:
    scenario = _scenario(tmp_path, LONG, "long.toml")
    return subprocess.Popen(
        [sys.executable, "-m", "qcar_mj.cli", "run", str(scenario), *options],
        cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip


def _wait_until_running(process: subprocess.Popen, rrd: Path) -> None:
    """Until the run has written to its recording (it is stepping), or 60 s."""
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline and process.poll() is None:
        partial = list(rrd.parent.glob(f"{outputs.TEMPORARY_PREFIX}*{rrd.name}"))
        if partial and partial[0].stat().st_size > 200_000:
            return
        time.sleep(0.1)
    raise AssertionError("the run did not start")


@pytest.mark.parametrize(
    ("signum", "code", "says"),
    [(signal.SIGINT, EXIT_INTERRUPTED, "qcar-mj: interrupted at t = "),
     (signal.SIGTERM, EXIT_TERMINATED, "qcar-mj: terminated (SIGTERM): interrupted at t = ")],
    ids=["SIGINT", "SIGTERM"],
)  # fmt: skip
def test_a_signal_mid_run_keeps_the_partial_run(tmp_path, signum, code, says):
    npz, rrd = tmp_path / "partial.npz", tmp_path / "partial.rrd"
    with _killed_at_exit(_start(tmp_path, "--save", str(npz), "--rrd", str(rrd))) as process:
        _wait_until_running(process, rrd)
        process.send_signal(signum)
        _, err = process.communicate(timeout=60)
    assert process.returncode == code, err
    assert "Traceback" not in err
    assert err.splitlines()[-1].startswith(says)
    partial = Trajectory.load(npz)
    assert 0.0 < partial.t[-1] < 120.0 and partial.status.startswith("interrupted at t =")
    result = rerun_verify(rrd)  # closed with its footer
    assert result.returncode == 0, result.stdout + result.stderr
    text, level = status(read_columns(rrd), "/runs/long/smc")[-1]
    assert text.startswith("stopped: interrupted at t =") and level == "ERROR"
    assert not _leftovers(tmp_path)


def test_an_interrupt_before_the_run_says_so(tmp_path, monkeypatch, capsys):
    import qcar_mj.cli as cli

    def interrupted(_):
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "_load_scenario", interrupted)
    assert main(["run", "paper-1"]) == EXIT_INTERRUPTED
    assert _stderr_lines(capsys) == ["qcar-mj: interrupted"]


# -- two writers ------------------------------------------------------------------------------


def test_two_processes_writing_the_same_outputs_do_not_corrupt_them(tmp_path):
    scenario = _scenario(tmp_path, SHORT.replace("0.5", "2.0"))
    npz, rrd = tmp_path / "same.npz", tmp_path / "same.rrd"
    command = [sys.executable, "-m", "qcar_mj.cli", "run", str(scenario), "--json",
               "--save", str(npz), "--rrd", str(rrd)]  # fmt: skip
    processes = [subprocess.Popen(command, cwd=tmp_path, stdout=subprocess.PIPE,
                                  stderr=subprocess.PIPE, text=True) for _ in range(2)]  # fmt: skip
    results = [p.communicate(timeout=120) for p in processes]
    assert [p.returncode for p in processes] == [0, 0], results
    # each wrote its own temporary files and renamed them whole: the last one wins
    reports = [json.loads(out) for out, _ in results]
    assert reports[0]["metrics"] == reports[1]["metrics"]
    saved = Trajectory.load(npz)
    assert len(saved) == 2001 and np.all(np.isfinite(saved.zs))
    assert rerun_verify(rrd).returncode == 0
    assert status(read_columns(rrd), "/runs/short/smc")[-1][0].startswith("kept stability (")
    assert not _leftovers(tmp_path)


# -- the live viewer ------------------------------------------------------------------------


def test_spawn_streams_the_run_to_the_viewer(tmp_path, monkeypatch):
    from qcar_mj.recording import viewer

    spawned = {}
    monkeypatch.setenv("DISPLAY", ":0")  # a display, so that the viewer is started
    monkeypatch.setattr(viewer, "viewer_executable", lambda: "/bin/true")
    monkeypatch.setattr(viewer.rr, "spawn", lambda **kw: spawned.update(kw))
    live = tmp_path / "live.rrd"  # the viewer's connection, as a file the test can read
    monkeypatch.setattr(sinks.rr, "GrpcSink", lambda *a, **k: sinks.rr.FileSink(live))
    assert main(["run", str(_scenario(tmp_path)), "--spawn"]) == 0
    assert isinstance(spawned["recording"], sinks.rr.RecordingStream)
    assert status(read_columns(live), "/runs/short/smc")[-1][0].startswith("kept stability (")


def test_spawn_without_a_viewer_is_one_line(tmp_path, monkeypatch, capsys):
    from qcar_mj.recording import viewer

    monkeypatch.setattr(viewer, "viewer_executable", lambda: None)
    assert main(["run", str(_scenario(tmp_path)), "--spawn"]) == EXIT_FAILED
    (line,) = _stderr_lines(capsys)[-1:]
    assert line.startswith("qcar-mj: ") and "rerun" in line.lower()
    assert len([x for x in _stderr_lines(capsys)]) == 0


# -- sweeps (issue 19) ---------------------------------------------------------------------------

#: A sweep of four runs in batches of one, each long enough (5 s simulated, about 2 s of
#: work here; our choice) for a signal to land mid-batch.
SWEEP = """
[sweep]
name = "{name}"
base = "paper-1"
controllers = ["passive"]
batch_size = 1

[set]
"sim.duration_s" = {duration}

[[grid]]
key = "vehicle.m_s"
values = {values}
"""
MASSES = "[550.0, 600.0, 650.0, 700.0]"


def _sweep_file(folder: Path, name: str = "faults", duration: float = 5.0,
                values: str = MASSES) -> Path:  # fmt: skip
    path = folder / f"{name}.toml"
    path.write_text(SWEEP.format(name=name, duration=duration, values=values))
    return path


@contextlib.contextmanager
def _killed_at_exit(process: subprocess.Popen):
    """``process`` for the ``with`` block, killed at its end if it still runs: a failing
    test leaves no child behind."""
    try:
        yield process
    finally:
        with contextlib.suppress(ProcessLookupError):
            process.kill()


def _start_sweep(path: Path, out: Path, *options: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "qcar_mj.cli", "sweep", str(path), "--out", str(out), "--json",
         *options],
        cwd=path.parent, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip


def _rows(out: Path) -> int:
    import pyarrow.parquet as pq

    try:
        return pq.ParquetFile(out / "results.parquet").metadata.num_rows
    except (OSError, ValueError):
        return -1


def _wait_for_rows(process: subprocess.Popen, out: Path, rows: int, timeout_s: float = 180):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and process.poll() is None:
        if _rows(out) >= rows:
            return
        time.sleep(0.05)
    raise AssertionError(f"the sweep did not write {rows} rows: {process.poll()}")


def _descendants(pid: int) -> set[int]:
    """Every process below ``pid`` now (from /proc)."""
    parents: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            with contextlib.suppress(OSError, IndexError, ValueError):
                stat = (entry / "stat").read_text()
                ppid = int(stat.rsplit(")", 1)[1].split()[1])
                parents.setdefault(ppid, []).append(int(entry.name))
    found, todo = set(), [pid]
    while todo:
        for child in parents.get(todo.pop(), []):
            found.add(child)
            todo.append(child)
    return found


def _alive(pids: set[int]) -> set[int]:
    alive = set()
    for pid in pids:
        with contextlib.suppress(OSError):
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
            if state != "Z":
                alive.add(pid)
    return alive


def _reference(tmp_path: Path, path: Path):
    from qcar_mj.studies.sweeps import load_sweep, plan_sweep, run_sweep

    reference = tmp_path / "reference"
    run_sweep(plan_sweep(load_sweep(path)), reference, executor="serial", report=False)
    return _table(reference)


def _table(out: Path):
    import pyarrow.parquet as pq

    return pq.read_table(out / "results.parquet").drop_columns([]).to_pylist()


def _same_rows(a: list[dict], b: list[dict]) -> bool:
    """Rows equal value for value, NaN equal to NaN (bit for bit for floats)."""
    if len(a) != len(b):
        return False
    for x, y in zip(a, b, strict=True):
        if x.keys() != y.keys():
            return False
        for key in x:
            u, v = x[key], y[key]
            if isinstance(u, float) and isinstance(v, float):
                if np.float64(u).view(np.int64) != np.float64(v).view(np.int64):
                    return False
            elif u != v:
                return False
    return True


def _no_helper_left_and_resumed_exactly(helpers: set[int], tmp_path: Path, path: Path,
                                        out: Path, kept: int) -> None:  # fmt: skip
    """Within 15 s no process of ``helpers`` is alive; the sweep resumed on the serial
    executor keeps the ``kept`` rows, runs the rest and gives the rows of a run never
    stopped, bit for bit."""
    from qcar_mj.studies.sweeps import load_sweep, plan_sweep, run_sweep

    deadline = time.monotonic() + 15
    while _alive(helpers) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not _alive(helpers), f"left behind: {_alive(helpers)}"
    result = run_sweep(plan_sweep(load_sweep(path)), out, executor="serial", report=False)
    assert (result.resumed, result.completed, result.failed) == (kept, 4, 0)
    assert _same_rows(_table(out), _reference(tmp_path, path))  # as if never stopped


def _signal_mid_batch(tmp_path: Path, signum: int):
    """A 4-run sweep on two workers sent ``signum`` once its first row is in the table:
    (sweep file, out folder, the process, its descendants just before the signal, its
    stdout, its stderr)."""
    path, out = _sweep_file(tmp_path), tmp_path / "out"
    with _killed_at_exit(_start_sweep(path, out, "--workers", "2")) as process:
        _wait_for_rows(process, out, 1)
        helpers = _descendants(process.pid)
        process.send_signal(signum)
        stdout, err = process.communicate(timeout=60)
    return path, out, process, helpers, stdout, err


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_a_sweep_killed_mid_batch_leaves_no_process_and_resumes_exactly(tmp_path):
    path, out, _, helpers, _, _ = _signal_mid_batch(tmp_path, signal.SIGKILL)  # no handler
    assert len(helpers) >= 3, helpers  # workers, fork server, resource tracker
    kept = _rows(out)
    assert 1 <= kept < 4
    _no_helper_left_and_resumed_exactly(helpers, tmp_path, path, out, kept)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_sigterm_mid_batch_keeps_the_rows_ends_the_workers_and_resumes_exactly(tmp_path):
    path, out, process, helpers, stdout, err = _signal_mid_batch(tmp_path, signal.SIGTERM)
    assert process.returncode == EXIT_TERMINATED, err
    assert "Traceback" not in err
    assert err.splitlines()[-1] == ("qcar-mj: terminated (SIGTERM); the finished runs are in the "
                                    "table")  # fmt: skip
    result = json.loads(stdout)
    assert result["interrupted"] and result["completed"] == _rows(out) >= 1
    _no_helper_left_and_resumed_exactly(helpers - {process.pid}, tmp_path, path, out,
                                        result["completed"])  # fmt: skip


def test_sigterm_before_the_first_batch_ends_gives_143_and_a_report(tmp_path):
    # one run long enough (about 1 s of stepping) that the signal comes inside its batch
    path, out = _sweep_file(tmp_path, duration=600.0, values="[600.0]"), tmp_path / "out"
    with _killed_at_exit(_start_sweep(path, out, "--executor", "serial")) as process:
        _wait_for_rows(process, out, 0)  # the (empty) table is written before the first batch
        time.sleep(0.5)
        process.send_signal(signal.SIGTERM)
        stdout, err = process.communicate(timeout=60)
    assert process.returncode == EXIT_TERMINATED, err
    assert "Traceback" not in err and "Error" not in err, err
    result = json.loads(stdout)
    assert result["interrupted"] and result["completed"] == 0 and _rows(out) == 0
    assert "**interrupted**" in (out / "sweep.md").read_text()


def test_a_different_sweep_into_a_busy_folder_is_refused_naming_the_first(tmp_path, capsys):
    first, out = _sweep_file(tmp_path, duration=10.0), tmp_path / "out"
    with _killed_at_exit(_start_sweep(first, out, "--executor", "serial")) as process:
        _wait_for_rows(process, out, 0)
        # the same name, other values: another plan (its stamp's name agrees; the lock not)
        edited = tmp_path / "edited"
        edited.mkdir()
        second = _sweep_file(edited, values="[800.0, 900.0]")
        assert main(["sweep", str(second), "--out", str(out), "--executor", "serial"]) == EXIT_USAGE
        lines = _stderr_lines(capsys)
        assert len(lines) == 1 and "in use by sweep 'faults'" in lines[0], lines
        # another name: refused by the table's stamp, naming the first
        other = _sweep_file(tmp_path, name="other", values="[800.0]")
        assert main(["sweep", str(other), "--out", str(out), "--executor", "serial"]) == EXIT_USAGE
        lines = _stderr_lines(capsys)
        assert len(lines) == 1 and "'faults'" in lines[0] and "'other'" in lines[0], lines
        process.send_signal(signal.SIGTERM)
        _, err = process.communicate(timeout=120)
    assert process.returncode == EXIT_TERMINATED, err
    import pyarrow.parquet as pq

    names = {r["sweep"] for r in pq.read_table(out / "results.parquet").to_pylist()}
    assert names <= {"faults"}  # nothing of the refused sweeps


def test_a_full_disk_under_the_results_table_is_one_line(tmp_path, full_folder, capsys):
    path, out = _sweep_file(tmp_path, duration=0.05, values="[600.0]"), full_folder / "out"
    code = main(["sweep", str(path), "--out", str(out), "--executor", "serial"])
    lines = _stderr_lines(capsys)
    assert code == EXIT_FAILED, lines
    assert lines[-1] == (f"qcar-mj: results table {out / 'results.parquet'} not written: no "
                         "space left on the device")  # fmt: skip
    assert not any("Traceback" in line for line in lines)
    assert not (out / "results.parquet").exists() and not _leftovers(out)


def _free_port() -> int:
    import socket

    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def test_a_dask_scheduler_that_goes_away_mid_sweep_keeps_the_rows(tmp_path):
    pytest.importorskip("distributed")
    from qcar_mj.studies.sweeps import load_sweep, plan_sweep, run_sweep

    dask = Path(sys.executable).with_name("dask")
    if not dask.exists():
        pytest.skip("the dask command is not installed beside this Python")
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "cwd": tmp_path}
    scheduler = subprocess.Popen([str(dask), "scheduler", "--port", str(port),
                                  "--no-dashboard"], **quiet)  # fmt: skip
    worker = process = None
    try:
        worker = subprocess.Popen([str(dask), "worker", address, "--nthreads", "1",
                                   "--nworkers", "1", "--no-dashboard"], **quiet)  # fmt: skip
        path, out = _sweep_file(tmp_path), tmp_path / "out"
        process = _start_sweep(path, out, "--executor", address, "--workers", "1")
        _wait_for_rows(process, out, 1)
        scheduler.kill()
        _, err = process.communicate(timeout=90)
        assert process.returncode == EXIT_FAILED, err
        assert "Traceback" not in err, err
        last = err.strip().splitlines()[-1]
        assert last.startswith(f"qcar-mj: --executor '{address}': the Dask scheduler went away")
        kept = _rows(out)
        assert 1 <= kept < 4 and f"the {kept} finished runs are in" in last, last
    finally:
        for child in (process, worker, scheduler):
            if child is not None:
                with contextlib.suppress(ProcessLookupError):
                    child.kill()
                child.wait(timeout=30)
    result = run_sweep(plan_sweep(load_sweep(path)), out, executor="serial", report=False)
    assert (result.resumed, result.completed) == (kept, 4)
    assert _same_rows(_table(out), _reference(tmp_path, path))


def test_a_signal_whose_exception_was_swallowed_still_stops_the_run():
    """A Ctrl-C noted by the handler but whose KeyboardInterrupt was lost (raised inside
    an object's __del__ during garbage collection) stops the run at its next block."""
    from qcar_mj import interrupts
    from qcar_mj.experiment import run_scenario
    from qcar_mj.scenarios import load_scenario
    from qcar_mj.sim.simulate import SimulationInterrupted

    interrupts.note(signal.SIGINT)
    try:
        with pytest.raises(SimulationInterrupted, match="interrupted at t = "):
            run_scenario(load_scenario("paper-1"), "passive")
    finally:
        interrupts.clear()

"""qcar-mj sweep: bad inputs exit 2 before any work, rows and the JSON contract, results
bit-identical whatever the executor, workers and batch size, resume, interruption, and a
worker that dies."""

import concurrent.futures as cf
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from qcar_mj.cli import main
from qcar_mj.studies.sweeps import batch_jobs, load_sweep, plan_sweep, run_sweep, worker_context

#: A small sweep: the paper's bump with a constant delay, 1 s (our choice, to be quick),
#: H∞ (whose force bound is lowered so the longest delay diverges) and passive.
SMALL = """
[sweep]
name = "small"
base = "paper-1"
controllers = ["hinf", "passive"]
batch_size = 2

[set]
"delay.type" = "constant"
"sim.duration_s" = 1.0
"sim.max_force_N" = 3000.0

[[grid]]
key = "delay.delay_s"
values = [0.0, 0.005, 0.01, 0.025]

[[grid]]
key = "vehicle.m_s"
values = [550.0, 650.0]
"""


def _write(tmp_path: Path, text: str, name: str = "sweep.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def _table(folder: Path):
    return pq.read_table(folder / "results.parquet")


def _identical(a, b) -> bool:
    """Two results tables with the same columns and the same values bit for bit (NaN
    included, which pyarrow's own equality does not count as equal)."""
    if a.schema != b.schema:
        return False
    for name in a.column_names:
        x, y = a.column(name).to_numpy(zero_copy_only=False), b.column(name).to_numpy(
            zero_copy_only=False)  # fmt: skip
        if x.dtype.kind == "f":
            if not np.array_equal(x.view(np.int64), y.view(np.int64)):
                return False
        elif x.tolist() != y.tolist():
            return False
    return True


BAD = [
    ("vehicle.m_ss", 'key = "vehicle.m_ss"\nvalues = [500.0]', "m_ss"),
    ("impossible value", 'key = "vehicle.m_s"\nvalues = [-5.0]', "m_s"),
    ("not a scenario table", 'key = "vehical.m_s"\nvalues = [500.0]', "vehical.m_s"),
    ("bad delay key", 'key = "delay.delay_ms"\nvalues = [0.01]', "delay_ms"),
    ("bad range", 'key = "vehicle.m_s"\nrange = {start = 500.0, stop = 700.0}', "num"),
    ("unknown grid key", 'key = "vehicle.m_s"\nvalues = [500.0]\nstep = 1', "step"),
]


@pytest.mark.parametrize(("label", "grid", "named"), BAD, ids=[b[0] for b in BAD])
def test_a_bad_axis_exits_2_naming_it_before_any_work(tmp_path, capsys, label, grid, named):
    text = f'[sweep]\nbase = "paper-1"\n\n[[grid]]\n{grid}\n'
    out = tmp_path / "out"
    code = main(["sweep", str(_write(tmp_path, text)), "--out", str(out), "--json"])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1 and err.startswith("qcar-mj: error: sweep.toml")
    assert named in err
    assert not out.exists()  # no work done, no folder made


@pytest.mark.parametrize("base_text, named", [
    ("a = " + "[" * 5000 + "]" * 5000 + "\n", "nested too deeply"),  # the parser's recursion
    ("name = 1\n", "name"),  # a base scenario is checked as `run` checks it
    (b"\xff\xfe".decode("latin-1"), "UTF-8"),
])  # fmt: skip
def test_a_bad_base_scenario_exits_2_naming_it(tmp_path, capsys, base_text, named):
    (tmp_path / "base.toml").write_bytes(base_text.encode("latin-1"))
    text = '[sweep]\nbase = "base.toml"\n[[grid]]\nkey = "vehicle.m_s"\nvalues = [600.0]\n'
    code = main(["sweep", str(_write(tmp_path, text)), "--out", str(tmp_path / "o")])
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and line.startswith("qcar-mj: error: ") and named in line, line
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(("text", "named"), [
    ('[sweep]\nbase = "paper-1"\ncontrollers = ["smc", "fuzzy"]\n', "fuzzy"),
    ('[sweep]\nbase = "paper-99"\n', "paper-99"),
    ('[sweep]\nbase = "paper-1"\nspeed = 3\n', "speed"),
    ('[sweep]\nbase = "paper-1"\n[extra]\n', "extra"),
    ('[sweep]\nbase = "paper-1"\n[random]\nsamples = 4\n[[random.axis]]\nkey = "vehicle.m_s"\n'
     'distribution = "cauchy"\nlow = 1.0\nhigh = 2.0\n', "cauchy"),
    ('[sweep]\nbase = "paper-1"\nmap = ["vehicle.m_s"]\n', "map"),
    ('[sweep]\nbase = "paper-1"\n[set]\n"controller.options.smc.k9" = 1.0\n', "k9"),
    ('[sweep]\nbase = "paper-1"\nmetrics = ["itae_suspension_fl"]\n', "itae_suspension_fl"),
])  # fmt: skip
def test_a_bad_sweep_file_exits_2_naming_the_input(tmp_path, capsys, text, named):
    code = main(["sweep", str(_write(tmp_path, text)), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and named in err and len(err.splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_an_unknown_bundled_sweep_and_a_bad_executor(tmp_path, capsys):
    assert main(["sweep", "no-such-sweep"]) == 2
    assert "no-such-sweep" in capsys.readouterr().err
    code = main(["sweep", str(_write(tmp_path, SMALL)), "--out", str(tmp_path / "o"),
                 "--executor", "carrier-pigeon"])  # fmt: skip
    assert code == 2 and "carrier-pigeon" in capsys.readouterr().err


def test_rows_files_and_the_json_contract(tmp_path, capsys):
    out = tmp_path / "out"
    code = main(["sweep", str(_write(tmp_path, SMALL)), "--out", str(out), "--json",
                 "--executor", "serial"])  # fmt: skip
    result = json.loads(capsys.readouterr().out)
    assert code == 0
    assert result["runs"] == 16 and result["failed"] == 0
    assert Path(result["table"]) == out / "results.parquet"
    for name in ("results.parquet", "results.csv", "sweep.md"):
        assert (out / name).is_file()
    import pandas as pd

    frame = pd.read_parquet(out / "results.parquet")  # the README's one line
    assert len(frame) == 16 and list(frame["run"]) == list(range(16))
    assert set(frame["controller"]) == {"hinf", "passive"}
    assert {"delay.delay_s", "vehicle.m_s", "itae_suspension", "rms_control", "verdict",
            "status", "run_id"} <= set(frame.columns)  # fmt: skip
    diverged = frame[frame["diverged"]]
    assert len(diverged) >= 1 and (diverged["controller"] == "hinf").all()
    assert diverged["status"].str.contains(": controller output u = ").all()
    assert (diverged["verdict"] == "diverged").all()
    assert not frame[frame["controller"] == "passive"]["diverged"].any()
    assert len(pd.read_csv(out / "results.csv")) == 16
    report = (out / "sweep.md").read_text()
    assert "## Verdicts" in report and "## Stability map" in report


def _dask_available() -> bool:
    try:
        import distributed  # noqa: F401
    except ImportError:
        return False
    return True


def test_results_are_bit_identical_whatever_the_executor_workers_and_batch_size(tmp_path):
    plan = plan_sweep(load_sweep(_write(tmp_path, SMALL)))
    runs = [("serial", 1, 1), ("serial", 1, 16), ("process", 2, 3), ("thread", 2, 5)]
    if _dask_available():
        runs.append(("dask-local", 2, 2))
    tables = []
    for i, (executor, workers, batch) in enumerate(runs):
        result = run_sweep(plan, tmp_path / f"r{i}", workers=workers, executor=executor,
                           batch_size=batch, report=False)  # fmt: skip
        errors = {r["error"] for r in _table(tmp_path / f"r{i}").to_pylist() if r["failed"]}
        assert result.failed == 0 and result.completed == 16, (executor, errors)
        tables.append(_table(tmp_path / f"r{i}"))
    for table, how in zip(tables[1:], runs[1:], strict=True):
        assert _identical(table, tables[0]), how
    if not _dask_available():
        pytest.skip("the Dask run needs the 'dask' extra (distributed is not installed)")


def test_a_rerun_resumes_and_an_edited_sweep_reruns_only_the_new_runs(tmp_path):
    path = _write(tmp_path, SMALL)
    out = tmp_path / "out"
    full = run_sweep(plan_sweep(load_sweep(path)), out, executor="serial", report=False)
    reference = _table(out)
    # drop some rows, as if the run had stopped: the rerun does only those
    pq.write_table(reference.slice(0, 5), out / "results.parquet")
    again = run_sweep(plan_sweep(load_sweep(path)), out, executor="serial", report=False)
    assert (again.resumed, again.completed, full.resumed) == (5, 16, 0)
    assert _identical(_table(out), reference)
    # one more grid value, one removed: the old rows are reused, the stale ones dropped
    edited = SMALL.replace("[0.0, 0.005, 0.01, 0.025]", "[0.005, 0.01, 0.025, 0.03]")
    plan = plan_sweep(load_sweep(_write(tmp_path, edited)))
    third = run_sweep(plan, out, executor="serial", report=False)
    assert (third.resumed, third.stale_dropped, third.completed) == (12, 4, 16)
    table = _table(out).to_pylist()
    assert sorted({r["delay.delay_s"] for r in table}) == [0.005, 0.01, 0.025, 0.03]


def _die_on(marker: str, number: int, fn, job):
    """Worker side: die (as if killed) the first time batch ``number`` arrives."""
    if job.number == number and not os.path.exists(marker):
        Path(marker).touch()
        os._exit(3)
    return fn(job)


def _always_die(number: int, fn, job):
    if job.number == number:
        os._exit(3)
    return fn(job)


class _DyingPool(cf.ProcessPoolExecutor):
    def __init__(self, wrapper, *args):
        super().__init__(max_workers=2, mp_context=worker_context())
        self.wrapper, self.args = wrapper, args

    def submit(self, fn, job):
        return super().submit(self.wrapper, *self.args, fn, job)


def test_a_worker_that_dies_loses_only_its_batch(tmp_path):
    plan = plan_sweep(load_sweep(_write(tmp_path, SMALL)))
    marker = str(tmp_path / "died-once")
    once = run_sweep(plan, tmp_path / "once", executor=lambda: _DyingPool(_die_on, marker, 1),
                     report=False)  # fmt: skip
    assert os.path.exists(marker)  # a worker did die
    assert (once.completed, once.failed) == (16, 0)
    reference = run_sweep(plan, tmp_path / "ref", executor="serial", report=False)
    assert reference.failed == 0
    assert _identical(_table(tmp_path / "once"), _table(tmp_path / "ref"))
    always = run_sweep(plan, tmp_path / "always", executor=lambda: _DyingPool(_always_die, 1),
                       report=False)  # fmt: skip
    rows = _table(tmp_path / "always").to_pylist()
    failed = [r for r in rows if r["failed"]]
    assert always.failed == len(failed) == 2  # batch 1 held two runs
    assert all("worker died" in r["error"] for r in failed)
    (job,) = [j for j in batch_jobs(plan, plan.runs, 2, 2) if j.number == 1]
    assert {r["run"] for r in failed} == set(job.indices)
    assert len(rows) == 16 and all(r["verdict"] != "failed" for r in rows if not r["failed"])


def test_sigterm_keeps_the_finished_rows_and_a_rerun_completes(tmp_path):
    slow = SMALL.replace('"sim.duration_s" = 1.0', '"sim.duration_s" = 30.0').replace(
        "batch_size = 2", "batch_size = 1").replace("[550.0, 650.0]", "[600.0]")
    path = _write(tmp_path, slow)
    out = tmp_path / "out"
    command = [sys.executable, "-m", "qcar_mj.cli", "sweep", str(path), "--out", str(out),
               "--executor", "serial", "--json"]  # fmt: skip
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               cwd=tmp_path)  # fmt: skip
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        if (out / "results.parquet").is_file() and _table(out).num_rows >= 2:
            break
        time.sleep(0.2)
    process.send_signal(signal.SIGTERM)
    stdout, _ = process.communicate(timeout=120)
    assert process.returncode == 143  # SIGTERM, as for every command
    result = json.loads(stdout)
    assert result["interrupted"] and 2 <= result["completed"] < 8
    rows = _table(out).to_pylist()
    assert len(rows) == result["completed"] and not any(r["failed"] for r in rows)
    finished = run_sweep(plan_sweep(load_sweep(path)), out, executor="serial", report=False)
    assert finished.resumed == len(rows) and finished.completed == 8


def test_random_axes_are_reproducible_and_within_their_bounds(tmp_path):
    base = ('[sweep]\nbase = "paper-1"\ncontrollers = ["passive"]\n[set]\n"sim.duration_s" = 0.1\n'
            '[random]\nsamples = 16\nseed = 3\nmethod = "{method}"\n'
            '[[random.axis]]\nkey = "vehicle.k_s1"\nrelative = 0.2\n'
            '[[random.axis]]\nkey = "vehicle.b_e"\ndistribution = "log-uniform"\n'
            'low = 1000.0\nhigh = 4000.0\n'
            '[[random.axis]]\nkey = "vehicle.m_s"\ndistribution = "normal"\nmean = 600.0\n'
            'std = 20.0\n')  # fmt: skip
    values = {}
    for method in ("independent", "latin-hypercube", "sobol"):
        path = _write(tmp_path, base.format(method=method), f"{method}.toml")
        plan = plan_sweep(load_sweep(path))
        k = np.array([r.axis_values["vehicle.k_s1"] for r in plan.runs])
        b = np.array([r.axis_values["vehicle.b_e"] for r in plan.runs])
        assert len(plan.runs) == 16
        assert k.min() >= 18_000.0 * 0.8 and k.max() <= 18_000.0 * 1.2
        assert b.min() >= 1000.0 and b.max() <= 4000.0
        again = plan_sweep(load_sweep(tmp_path / f"{method}.toml"))
        assert [r.run_id for r in again.runs] == [r.run_id for r in plan.runs]
        values[method] = k
    if "latin-hypercube" in values:  # one sample in each sixteenth of the range
        bins = np.floor((values["latin-hypercube"] - 14_400.0) / (7_200.0 / 16)).astype(int)
        assert sorted(bins.tolist()) == list(range(16))
    assert not np.array_equal(values["independent"], values["sobol"])


_SCRIPT = '''import qcar_mj as qm
SWEEP = {"sweep": {"name": "tiny", "base": "paper-1", "controllers": ["lqr"]},
         "set": {"sim.duration_s": 0.2},
         "grid": [{"key": "vehicle.m_s", "values": [500.0, 600.0, 700.0]}]}
GUARD
    table = qm.sweep(SWEEP, OUT, workers=2, batch_size=1)
    print("rows", len(table), "failed", table.attrs["sweep"]["failed"])
'''


@pytest.mark.parametrize("guarded", [False, True])
def test_a_script_without_the_main_guard_is_told_so_at_once(tmp_path, guarded):
    # multiprocessing imports the main script again in every worker: unguarded, each
    # worker started the sweep again and died, and a 5000-run sweep ended after 490 s
    # with every run failed. Now the workers refuse at once and the sweep stops, naming
    # the guard; guarded, the same script runs.
    text = _SCRIPT.replace("OUT", repr(str(tmp_path / "out")))
    text = text.replace("GUARD\n", 'if __name__ == "__main__":\n' if guarded else "if True:\n")
    script = tmp_path / "script.py"
    script.write_text(text)
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                          cwd=tmp_path, timeout=120)  # fmt: skip
    if guarded:
        assert done.returncode == 0, done.stderr[-2000:]
        assert "rows 3 failed 0" in done.stdout
    else:
        assert done.returncode != 0
        last = done.stderr.strip().splitlines()[-1]
        assert last.startswith("qcar_mj.studies.sweeps.executor.WorkersCannotStart")
        assert 'if __name__ == "__main__":' in last and str(script) in last

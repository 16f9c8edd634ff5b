"""The command line: contracts of run --json/--save/--rrd, and errors of use (exit 2)."""

import json
import subprocess
import sys

import numpy as np
import pytest
from rerun.chunk import RrdReader

from qcar_mj.analysis.metrics import CONTRACT_METRIC_KEYS
from qcar_mj.analysis.trajectory import CONTRACT_ARRAYS
from qcar_mj.cli import main

SHORT_SCENARIO = """
name = "short"
[road]
type = "bump"
[delay]
type = "constant"
delay_s = 0.01
[controller]
name = "smc"
[sim]
duration_s = 1.0
control_rate_hz = 500.0
"""


@pytest.fixture
def short(tmp_path):
    path = tmp_path / "short.toml"
    path.write_text(SHORT_SCENARIO)
    return path


def test_run_json_save_and_rrd(short, tmp_path, capsys):
    npz, rrd = tmp_path / "out" / "run.npz", tmp_path / "out" / "run.rrd"
    npz.parent.mkdir()
    code = main(["run", str(short), "--controller", "lqr", "--json", "--save", str(npz),
                 "--rrd", str(rrd)])  # fmt: skip
    assert code == 0
    report = json.loads(capsys.readouterr().out)
    assert report["scenario"] == "short" and report["controller"] == "lqr"
    assert set(CONTRACT_METRIC_KEYS) <= set(report["metrics"])
    assert report["status"] == "completed" and report["diverged"] is False
    with np.load(npz) as data:
        assert {data[name].shape for name in CONTRACT_ARRAYS} == {(501,)}
        assert np.all(data["delay"] == 0.01)
        # the saved metrics are those of the saved arrays
        deflection = data["zs"] - data["zu"]
        ise = float(np.sum(0.5 * (deflection[1:] ** 2 + deflection[:-1] ** 2) * np.diff(data["t"])))
    assert report["metrics"]["ise_suspension"] == pytest.approx(ise, rel=1e-12)
    reader = RrdReader(rrd)
    (store,) = reader.recordings()
    paths = {chunk.entity_path for chunk in reader.stream(store=store).to_chunks()}
    assert {"/runs/short/lqr/suspension_deflection", "/runs/short/lqr/metrics"} <= paths


def test_run_uses_the_scenario_controller_by_default(short, capsys):
    assert main(["run", str(short), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["controller"] == "smc"


def test_a_divergent_run_reports_and_keeps_the_partial_data(tmp_path, capsys):
    path = tmp_path / "unstable.toml"
    path.write_text(SHORT_SCENARIO + "\n[controller.options.hinf]\ngain = [5e7, 0, 0, 0]\n"
                    .replace("[controller.options.hinf]", "[controller.options.hinf]"))  # fmt: skip
    text = path.read_text().replace('[controller]\nname = "smc"',
                                    '[controller]\nname = "hinf"')  # fmt: skip
    path.write_text(text)
    npz = tmp_path / "partial.npz"
    code = main(["run", str(path), "--json", "--save", str(npz)])
    captured = capsys.readouterr()
    assert code == 1
    report = json.loads(captured.out)
    assert report["diverged"] is True and "diverged at t =" in report["status"]
    assert "diverged" in captured.err
    with np.load(npz) as data:
        assert 0 < len(data["t"]) < 501 and np.all(np.isfinite(data["zs"]))


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["run", "paper-9"], "unknown scenario 'paper-9'"),
        (["run", "missing.toml"], "scenario file not found"),
        (["run", "paper-1", "--controller", "pid"], "unknown controller 'pid'"),
        (["run", "paper-1", "--save", "out.csv"], "must end in .npz"),
        (["run", "paper-1", "--rrd", "out.txt"], "must end in .rrd"),
        (["view", "missing.rrd"], "recording not found"),
        (["run", "paper-1", "--rrd", "x.rrd", "--exaggerate", "0"], "--exaggerate must be"),
        (["validate", "--rrd", "x.rrd", "--exaggerate", "nan"], "--exaggerate must be"),
    ],
)
def test_errors_of_use_exit_2_with_one_line(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and err.count("\n") == 0 and "Traceback" not in err


def test_bad_scenario_key_exits_2_from_the_console_script(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("[vehicle]\nm_s = 0\n")
    result = subprocess.run([sys.executable, "-m", "qcar_mj.cli", "run", str(path)],
                            capture_output=True, text=True)  # fmt: skip
    assert result.returncode == 2
    assert "'m_s' must be > 0" in result.stderr and "Traceback" not in result.stderr


def test_view_reports_a_viewer_that_cannot_start(tmp_path, capsys, monkeypatch):
    from qcar_mj.recording import Recording, viewer

    rrd = tmp_path / "x.rrd"
    with Recording(rrd):
        pass
    monkeypatch.setattr(viewer, "viewer_executable", lambda: None)
    assert main(["view", str(rrd)]) == 1
    assert "was not found" in capsys.readouterr().err
    monkeypatch.setattr(viewer, "viewer_executable", lambda: "/bin/false")
    assert main(["view", str(rrd)]) == 1
    assert "exited with status 1" in capsys.readouterr().err


def test_run_json_carries_the_verdict_and_the_metrics_units(capsys):
    """A completed run that loses stability exits 0 with its verdict printed and in --json
    (growing: H∞ under scenario 2's delay); the units name every metric."""
    assert main(["run", "paper-2", "--controller", "hinf", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["verdict"] == "growing" and report["diverged"] is False
    assert report["verdict_figure"].startswith("late/earlier peak deflection ratio ")
    assert report["growth_ratio"] > 1.2
    assert set(report["metrics_units"]) == set(report["metrics"])
    assert report["metrics_units"]["ise_suspension"] == "m^2 s"
    assert report["metrics_units"]["max_control"] == "N"
    assert main(["run", "paper-2", "--controller", "hinf"]) == 0
    out = capsys.readouterr().out
    assert "verdict: growing (late/earlier peak deflection ratio " in out


def test_a_run_that_keeps_stability_says_so(capsys):
    assert main(["run", "paper-1", "--controller", "lqr", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["verdict"] == "kept stability" and report["status"] == "completed"


def test_a_single_run_states_why_its_numbers_differ_from_reproduce(tmp_path, capsys):
    """paper-1 lasts 5 s, reproduce's tables 10 s (issue 18): one sentence, the same in the
    text output, --json (``duration_note``, a key added; none renamed), the recording's
    metrics document and its status; none for a run of reproduce's window or a scenario
    reproduce does not tabulate."""
    from rrd_contents import document, read_columns, status

    from qcar_mj.scenarios import load_scenario
    from qcar_mj.studies.reproduce import WINDOW_S, with_duration
    from qcar_mj.studies.run_window import duration_note

    note = duration_note(load_scenario("paper-1"))
    assert note is not None and "lasts 5 s" in note and f"for {WINDOW_S:g} s" in note
    assert duration_note(with_duration(load_scenario("paper-1"), WINDOW_S)) is None
    assert duration_note(load_scenario("paper-3")) is None  # 10 s: reproduce's window
    assert duration_note(load_scenario("full-bump")) is None  # not in the tables

    rrd = tmp_path / "p1.rrd"
    assert main(["run", "paper-1", "--json", "--rrd", str(rrd)]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["duration_note"] == note and report["duration_s"] == 5.0
    columns = read_columns(rrd)
    assert note in document(columns, "/runs/paper-1/smc/metrics")
    entries = status(columns, "/runs/paper-1/smc")
    assert (f"note: {note}", "INFO") in entries
    assert entries[-1][0].startswith("kept stability")  # how it ended stays last
    assert main(["run", "paper-1"]) == 0
    assert f"note: {note}\n" in capsys.readouterr().out

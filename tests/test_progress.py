"""Never silent (issue 17): `qcar_mj.progress` and the commands' progress on stderr."""

import io
import json
import re
import subprocess
import sys
import time

import pytest

from qcar_mj import progress

_LINE = re.compile(r"qcar-mj: (still )?(?P<what>.+?): (?P<done>\d+)/(?P<total>\d+) ")


def test_plain_lines_say_what_done_total_and_eta():
    out = io.StringIO()
    with progress.reporting(stream=out, tty=False):
        with progress.task("runs", 4, "runs") as task:
            for _ in range(4):
                task.advance()
    lines = out.getvalue().splitlines()
    assert lines[0] == "qcar-mj: runs: 0/4 runs (0 %), 0 s, ETA ?"
    assert lines[-1].startswith("qcar-mj: runs: 4/4 runs (100 %)")
    assert "ETA 0 s" in lines[-1]
    assert len(lines) == 2  # updates within the interval are not written; the end is


def test_the_heartbeat_speaks_through_a_long_single_step():
    out = io.StringIO()
    reporter = progress.Reporter(out, tty=False, interval_s=0.3)
    with reporter.task("one long step", 1, "steps"):
        time.sleep(1.2)
    reporter.close()
    still = [line for line in out.getvalue().splitlines() if "still one long step" in line]
    assert 2 <= len(still) <= 5
    assert all("0/1 steps" in line for line in still)


def test_quiet_and_no_reporter_write_nothing(capsys):
    out = io.StringIO()
    with progress.reporting(quiet=True, stream=out, tty=False):
        with progress.task("runs", 2) as task:
            task.advance(2)
        progress.line("a line of the command's own")
    assert out.getvalue() == ""
    with progress.task("outside any command", 3) as task:  # the API, the tests
        task.advance()
    progress.line("nothing")
    assert capsys.readouterr().err == ""


def test_a_bar_on_a_terminal():
    class Terminal(io.StringIO):
        def isatty(self) -> bool:
            return True

    out = Terminal()
    with progress.reporting(stream=out):
        with progress.task("sine runs", 3, "runs") as task:
            task.advance(3)
    assert "sine runs" in out.getvalue() and "3/3" in out.getvalue()


def _qcar(*argv: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "qcar_mj.cli", *argv], capture_output=True,
                          text=True, timeout=600)  # fmt: skip


@pytest.fixture(scope="module")
def short_scenario(tmp_path_factory):
    path = tmp_path_factory.mktemp("progress") / "short.toml"
    path.write_text('[sim]\nduration_s = 1.0\n[controller]\nname = "passive"\n', encoding="utf-8")
    return str(path)


def test_a_run_piped_shows_progress_lines_and_json_stays_clean(short_scenario):
    done = _qcar("run", short_scenario, "--json")
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["controller"] == "passive"  # stdout: one JSON object
    lines = [m for m in map(_LINE.match, done.stderr.splitlines()) if m]
    assert lines and lines[-1]["done"] == lines[-1]["total"]
    assert "simulating" in lines[-1]["what"] and "\r" not in done.stderr


def test_quiet_silences_the_progress(short_scenario):
    done = _qcar("run", short_scenario, "--quiet")
    assert done.returncode == 0, done.stderr
    assert done.stderr == ""
    assert "verdict:" in done.stdout

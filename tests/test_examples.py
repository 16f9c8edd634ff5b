"""The scripts in examples/ run as written and print what they say they compute."""

import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def _run(name: str, tmp_path: Path) -> str:
    done = subprocess.run([sys.executable, str(EXAMPLES / name)], cwd=tmp_path,
                          capture_output=True, text=True, timeout=600)  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    assert "Traceback" not in done.stderr
    return done.stdout


def test_every_example_is_tested():
    assert {p.name for p in EXAMPLES.glob("*.py")} == {
        "hybrid_hook.py", "full_car_iso_road.py", "small_sweep.py", "vehicle_from_python.py"}


def test_a_controller_of_your_own(tmp_path):
    out = _run("hybrid_hook.py", tmp_path)
    lines = {line.split()[0]: line for line in out.splitlines()}
    assert set(lines) == {"hybrid-hook", "skyhook", "passive"}
    assert all("kept stability" in line for line in lines.values())


def test_a_full_car_on_an_iso_road(tmp_path):
    out = _run("full_car_iso_road.py", tmp_path)
    assert out.count("ISO 2631 a_v") == 3 and "roll" in out and "u_fl" in out


def test_a_small_sweep_into_pandas(tmp_path):
    out = _run("small_sweep.py", tmp_path)
    assert "12 runs, 0 failed" in out and "delay.delay_s" in out
    assert out.count("kept stability") + out.count("growing") >= 2


def test_a_vehicle_built_from_python(tmp_path):
    out = _run("vehicle_from_python.py", tmp_path)
    assert "m_s=850.0" in out and out.count("ISE suspension") == 2


@pytest.mark.parametrize("name", ["hybrid_hook.py"])
def test_the_example_controller_runs_from_the_command_line(tmp_path, name):
    done = subprocess.run([sys.executable, "-m", "qcar_mj.cli", "run", "paper-1", "--controller",
                           f"{EXAMPLES / name}:HybridHook", "--json"], cwd=tmp_path,
                          capture_output=True, text=True, timeout=600)  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert '"controller": "hybrid-hook"' in done.stdout and '"verdict": "kept stability"' in (
        done.stdout)  # fmt: skip

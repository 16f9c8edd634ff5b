"""Start-up budget (issue 17): the CLI module, ``--help`` and an error of use load nothing heavy.

Not a timed test: it lists the modules a fresh interpreter has loaded. numba, MuJoCo,
SciPy's optimize and signal, Rerun, pandas, matplotlib and the simulator cost about 2 s
of import together on the project's machine; ``qcar-mj --help`` must take ≤ 0.5 s and an
error of use ≤ 1 s, so none of them may be imported on those paths.
"""

import json
import subprocess
import sys

import pytest

#: Modules (and their submodules) that the light paths must not load.
HEAVY = (
    "numba", "mujoco", "scipy.optimize", "scipy.signal", "scipy.linalg", "rerun", "pandas",
    "matplotlib", "pyarrow", "qcar_mj.sim", "qcar_mj.scenarios", "qcar_mj.studies",
    "qcar_mj.controllers.registry", "qcar_mj.vehicle",
)  # fmt: skip

_REPORT = "import sys, json; print(json.dumps(sorted(sys.modules)), file=sys.__stdout__)"


def _heavy(modules: list[str]) -> list[str]:
    return [m for m in modules if any(m == h or m.startswith(h + ".") for h in HEAVY)]


def _loaded_after(code: str) -> list[str]:
    out = subprocess.run([sys.executable, "-c", f"{code}\n{_REPORT}"], capture_output=True,
                         text=True, timeout=120)  # fmt: skip
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_importing_the_cli_loads_nothing_heavy():
    loaded = _loaded_after("import qcar_mj.cli")
    assert "qcar_mj.cli" in loaded
    assert _heavy(loaded) == []


@pytest.mark.parametrize("argv", [["--help"], ["run", "--help"], ["sweep", "--help"]])
def test_help_loads_nothing_heavy(argv):
    code = (f"import qcar_mj.cli\ntry:\n    qcar_mj.cli.main({argv!r})\n"
            "except SystemExit:\n    pass")  # fmt: skip
    assert _heavy(_loaded_after(code)) == []


@pytest.mark.parametrize(
    "text",
    ["bogus = = 1", "x = 1", "[controller]\nname = 'nope'", "[controller]\nfoo = 1"],
)
def test_a_bad_scenario_is_rejected_before_the_heavy_imports(tmp_path, text):
    bad = tmp_path / "bad.toml"
    bad.write_text(text + "\n", encoding="utf-8")
    code = (f"import qcar_mj.cli\nstatus = qcar_mj.cli.main(['run', {str(bad)!r}])\n"
            "assert status == 2")  # fmt: skip
    assert _heavy(_loaded_after(code)) == []


def test_the_guard_sees_a_heavy_import():
    """The check has teeth: a module that pulls numba in is caught."""
    assert "numba" in _heavy(_loaded_after("import qcar_mj.cli, qcar_mj.controllers.laws"))


@pytest.mark.parametrize("command", ["sweep", "decay"])
def test_a_file_that_is_not_toml_is_rejected_before_the_heavy_imports(tmp_path, command):
    bad = tmp_path / "bad.toml"
    bad.write_text("bogus = = 1\n", encoding="utf-8")
    code = (f"import qcar_mj.cli\nstatus = qcar_mj.cli.main([{command!r}, {str(bad)!r}])\n"
            "assert status == 2")  # fmt: skip
    assert _heavy(_loaded_after(code)) == []

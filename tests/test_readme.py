"""What the README states that the code decides: the controllers' table is the
registry's, the allowed ranges are `qcar_mj.physical_ranges`', and the Python API example
runs as written."""

import re
import subprocess
import sys
from pathlib import Path

from qcar_mj.controllers.registry import entries

README = Path(__file__).resolve().parent.parent / "README.md"


def _section(title: str) -> str:
    text = README.read_text(encoding="utf-8")
    start = text.index(f"\n## {title}\n")
    end = text.find("\n## ", start + 1)
    return text[start:end]


def test_the_controllers_table_is_the_registry():
    text = README.read_text(encoding="utf-8")
    table = text.split("<!-- controllers table: from the registry (tests/test_readme.py) -->")[1]
    table = table.split("<!-- end of the controllers table -->")[0]
    rows = [line for line in table.strip().splitlines()[2:]]
    expected = []
    for e in entries():
        law = "yes" if e.law is not None else f"no: {e.no_law_reason}"
        options = ", ".join(f"`{o}`" for o in e.option_names) or "—"
        expected.append(f"| `{e.name}` | {e.description} | {law} | {options} |")
    assert rows == expected, "\n".join(expected)


def test_the_python_api_example_runs_as_written(tmp_path):
    code = re.search(r"```python\n(.*?)```", _section("Python API"), re.S).group(1)
    assert len(code.strip().splitlines()) <= 15
    done = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                          text=True, timeout=600)  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    assert "smc      kept stability" in done.stdout and "hinf     growing" in done.stdout
    assert "ITAE" in done.stdout and "u_applied" in done.stdout


def test_the_ranges_tables_are_the_physical_ranges():
    from qcar_mj.physical_ranges import RANGES

    text = README.read_text(encoding="utf-8")
    start = "<!-- ranges table: from qcar_mj/physical_ranges.py (tests/test_readme.py) -->"
    table = text.split(start)[1].split("<!-- end of the ranges table -->")[0]
    rows = table.strip().splitlines()[2:]
    expected = [f"| `{k}` | {r.low:g} | {r.high:g} | {r.unit} | {r.why} |"
                for k, r in RANGES.items()]  # fmt: skip
    assert rows == expected, "\n".join(expected)
    parameters = _section("Parameters")
    for key in ("m_s", "m_u", "k_s1", "k_n1", "b_e", "b_c", "k_f", "b_f"):
        row = next(line for line in parameters.splitlines() if line.startswith(f"| `{key}` |"))
        assert row.endswith(f" {RANGES[key].text()} |"), row

"""The API reference builds from the docstrings with pdoc, and any pdoc warning fails it."""

import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parent.parent / "scripts" / "build_api_docs.py"


def _python(code: str, tmp_path: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                          text=True, timeout=600)  # fmt: skip


def test_the_reference_builds_with_warnings_as_errors(tmp_path):
    done = subprocess.run([sys.executable, str(SCRIPT), "--out", str(tmp_path / "api")],
                          cwd=tmp_path, capture_output=True, text=True, timeout=600)  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    api = (tmp_path / "api" / "qcar_mj" / "api.html").read_text()
    # numpydoc sections rendered as such, units kept, for the names of DESIGN.md
    for heading in ("Parameters", "Returns", "Raises"):
        assert f">{heading}</h6>" in api
    assert 'id="run"' in api and 'id="load_vehicle"' in api and "verdict" in api
    pages = {p.relative_to(tmp_path / "api").as_posix() for p in (tmp_path / "api").rglob("*.html")}
    assert {"qcar_mj.html", "qcar_mj/sim/periods.html", "qcar_mj/studies/sweeps/plan.html",
            "qcar_mj/controllers/laws.html"} <= pages


def test_a_warning_fails_the_build(tmp_path):
    # a name in __all__ that the module does not have: pdoc warns, the build must fail
    # (one module built: the whole reference is the test above)
    code = f"""
import importlib.util, qcar_mj.api
qcar_mj.api.__all__ = [*qcar_mj.api.__all__, "no_such_function"]
spec = importlib.util.spec_from_file_location("build_api_docs", {str(SCRIPT)!r})
docs = importlib.util.module_from_spec(spec); spec.loader.exec_module(docs)
try:
    docs.build_api_docs(__import__("pathlib").Path("api"), ["qcar_mj.api"])
except docs.DocsWarning as error:
    print("refused:", error)
"""
    done = _python(code, tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "refused: pdoc warned" in done.stdout and "no_such_function" in done.stdout

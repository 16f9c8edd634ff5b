"""qcar_mj.numba_cache: one compiled-code cache per version of the sources."""

import ast
import shutil
from pathlib import Path

from qcar_mj import numba_cache
from qcar_mj.numba_cache import PACKAGE_DIR, PackageLocator, dependency_closure, sources_digest


def _imports_numba_cache(path: Path) -> bool:
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.module == "qcar_mj" and any(
                a.name == "numba_cache" for a in node.names):  # fmt: skip
            return True
        if isinstance(node, ast.Import) and any(
                a.name == "qcar_mj.numba_cache" for a in node.names):  # fmt: skip
            return True
    return False


def test_every_cached_module_uses_the_package_locator():
    compiled = [p for p in numba_cache.compiled_modules() if p.name != "numba_cache.py"]
    assert len(compiled) >= 10
    missing = [str(p.relative_to(PACKAGE_DIR)) for p in compiled if not _imports_numba_cache(p)]
    assert not missing, f"import qcar_mj.numba_cache before compiling in {missing}"


def test_a_compiled_function_is_cached_under_the_sources_digest():
    from qcar_mj.sim.periods import run_periods

    locator = run_periods._cache._impl.locator
    assert isinstance(locator, PackageLocator)
    expected = numba_cache.cache_root() / "numba" / sources_digest() / "sim"
    assert Path(locator.get_cache_path()) == expected
    assert locator.get_source_stamp() == sources_digest()


def test_the_closure_follows_imports_across_files():
    closure = {p.relative_to(PACKAGE_DIR).as_posix() for p in dependency_closure()}
    # the driver inlines the laws and the queues; the constants of inputs/delay.py are
    # frozen into the ring's code
    assert {"sim/periods.py", "controllers/laws.py", "inputs/delay_queue.py",
            "inputs/delay.py", "vehicle/params.py"} <= closure  # fmt: skip
    assert "studies/report.py" not in closure and "cli.py" not in closure


def _copy(tmp_path: Path, name: str) -> Path:
    target = tmp_path / name / "qcar_mj"
    shutil.copytree(PACKAGE_DIR, target, ignore=shutil.ignore_patterns("__pycache__"))
    return target


def test_the_digest_is_the_same_wherever_the_sources_are(tmp_path):
    one, two = _copy(tmp_path, "one"), _copy(tmp_path, "two")
    assert sources_digest(one) == sources_digest(two) == sources_digest(PACKAGE_DIR)


def test_the_digest_changes_with_any_dependency_and_only_with_them(tmp_path):
    copy = _copy(tmp_path, "copy")
    before = sources_digest(copy)
    report = copy / "studies" / "report.py"
    report.write_text(report.read_text() + "\n# not compiled\n")
    assert sources_digest.__wrapped__(copy) == before
    delay = copy / "inputs" / "delay.py"  # not compiled itself; its constants are
    delay.write_text(delay.read_text() + "\nSOMETHING = 1.0\n")
    assert sources_digest.__wrapped__(copy) != before


def _ast_imports(path: Path) -> set[Path]:
    """The qcar_mj modules ``path`` imports, read by `ast` (the reference)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        names = []
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module] + [f"{node.module}.{alias.name}" for alias in node.names]
        for name in names:
            parts = name.split(".")
            if parts[0] == "qcar_mj" and len(parts) > 1:
                for candidate in (PACKAGE_DIR.joinpath(*parts[1:]).with_suffix(".py"),
                                  PACKAGE_DIR.joinpath(*parts[1:], "__init__.py")):  # fmt: skip
                    if candidate.is_file():
                        found.add(candidate)
    return found


def test_the_import_scanner_misses_no_import_of_any_module():
    # the regular expressions may count more (a docstring's example), never fewer
    for path in sorted(PACKAGE_DIR.rglob("*.py")):
        missed = _ast_imports(path) - numba_cache._imported(path, PACKAGE_DIR)
        assert not missed, (path, missed)


def test_the_import_scanner_reads_every_form_of_import():
    source = '''
import qcar_mj.inputs.delay, numpy as np
from qcar_mj.sim import (
    periods,  # the driver
    stepping as s,
)
from qcar_mj.controllers import \\
    laws
def f():
    from qcar_mj.inputs.roads import RoadTable
'''
    assert numba_cache._imported_names(source) >= {
        "qcar_mj.inputs.delay", "qcar_mj.sim.periods", "qcar_mj.sim.stepping",
        "qcar_mj.controllers.laws", "qcar_mj.inputs.roads"}  # fmt: skip
    assert "numpy" not in numba_cache._imported_names(source)

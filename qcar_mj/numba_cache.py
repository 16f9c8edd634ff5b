"""Where numba keeps qcar_mj's compiled code: one cache per version of the sources, not
per place of installation.

numba's default cache lives in each module's ``__pycache__``, so a fresh install, an
editable reinstall or a second clone compiles everything again (about 100 s of CPU for
`qcar-mj reproduce`), and its freshness is judged file by file: a compiled function
whose callee in another file changed loads stale code. `PackageLocator` instead keeps
the cache of every compiled qcar_mj function under

    $QCAR_MJ_CACHE_DIR, or $NUMBA_CACHE_DIR/qcar_mj, or $XDG_CACHE_HOME/qcar_mj,
    or ~/.cache/qcar_mj; then /numba/<sources digest>/<subpackage>/

where the digest (`sources_digest`) is a SHA-256 of the compiled modules and of every
qcar_mj module they import, transitively (read from their ``import`` statements, so a
constant or a function from another file is covered), with the numba, llvmlite,
NumPy, MuJoCo and Python versions. The same sources installed anywhere on this machine
share one cache; any change to them gets a new folder. A folder is a few MB; old ones
may be deleted at any time. Where the folder cannot be written, numba's own locators are
used as before.

Every module that compiles with ``cache=True`` imports this module first (a test
checks), which puts `PackageLocator` first in numba's list of locators.
"""

from __future__ import annotations

import functools
import hashlib
import os
import re
import sys
from pathlib import Path

from numba.core import caching

__all__ = ["PackageLocator", "cache_root", "compiled_modules", "sources_digest"]

PACKAGE_DIR = Path(__file__).resolve().parent
#: What marks a module as compiled with a cache (its source contains it).
_COMPILED_MARKER = "cache=True"


def cache_root() -> Path:
    """The folder that holds every version's cache (module docstring)."""
    explicit = os.environ.get("QCAR_MJ_CACHE_DIR")
    if explicit:
        return Path(explicit)
    if os.environ.get("NUMBA_CACHE_DIR"):  # numba's own setting, honoured
        return Path(os.environ["NUMBA_CACHE_DIR"]) / "qcar_mj"
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "qcar_mj"


def compiled_modules(package_dir: Path = PACKAGE_DIR) -> tuple[Path, ...]:
    """The package's modules that compile code with numba's cache, sorted."""
    return tuple(sorted(path for path in package_dir.rglob("*.py")
                        if _COMPILED_MARKER in path.read_text(encoding="utf-8")))  # fmt: skip


#: ``from qcar_mj[.x] import a, b`` (the names possibly in parentheses over lines) and
#: ``import qcar_mj.x[, ...]``, indented or not; read by regular expression, not by
#: `ast` (parsing the 50 files of the closure took 0.8 s of every command that steps).
_FROM_IMPORT = re.compile(r"^[ \t]*from[ \t]+(qcar_mj(?:\.\w+)*)[ \t]+import[ \t]+"
                          r"(\([^)]*\)|[^\n]*)", re.M)  # fmt: skip
_IMPORT = re.compile(r"^[ \t]*import[ \t]+([^\n]*)", re.M)
_NAME = re.compile(r"[A-Za-z_]\w*")


def _imported_names(source: str) -> set[str]:
    """Every dotted name an ``import`` statement of ``source`` may bring in from qcar_mj.

    A superset of what the statements import (a name in a docstring that looks like an
    import statement, an ``as`` alias, a comment in parentheses are counted too): an
    extra name only adds a file to the digest, a missing one would load stale code."""
    source = re.sub(r"\\\n", " ", source)  # a statement continued with a backslash
    names: set[str] = set()
    for module, imported in _FROM_IMPORT.findall(source):
        names.add(module)
        names.update(f"{module}.{name}" for name in _NAME.findall(imported))
    for statement in _IMPORT.findall(source):
        names.update(part.split()[0] for part in statement.split(",") if part.split())
    return {n for n in names if n == "qcar_mj" or n.startswith("qcar_mj.")}


def _imported(path: Path, package_dir: Path) -> set[Path]:
    """The qcar_mj modules ``path`` imports (any ``import`` statement in it)."""
    found: set[Path] = set()
    for name in _imported_names(path.read_text(encoding="utf-8")):
        parts = name.split(".")[1:]
        for candidate in (package_dir.joinpath(*parts).with_suffix(".py"),
                          package_dir.joinpath(*parts, "__init__.py")):  # fmt: skip
            if parts and candidate.is_file():
                found.add(candidate)
    return found


def dependency_closure(package_dir: Path = PACKAGE_DIR) -> tuple[Path, ...]:
    """The compiled modules and every qcar_mj module they import, transitively, sorted."""
    todo, seen = list(compiled_modules(package_dir)), set()
    while todo:
        path = todo.pop()
        if path not in seen:
            seen.add(path)
            todo.extend(_imported(path, package_dir) - seen)
    return tuple(sorted(seen))


@functools.cache
def sources_digest(package_dir: Path = PACKAGE_DIR) -> str:
    """SHA-256 (hex, 24 characters) of `dependency_closure`'s sources (by their paths
    inside the package, so not by where it is installed) and the versions of the
    compiler and the libraries the compiled code is bound to."""
    import llvmlite
    import mujoco
    import numba
    import numpy

    digest = hashlib.sha256()
    versions = (sys.version, numba.__version__, llvmlite.__version__, numpy.__version__,
                mujoco.__version__)  # fmt: skip
    digest.update(repr(versions).encode())
    for path in dependency_closure(package_dir):
        digest.update(path.relative_to(package_dir).as_posix().encode() + b"\0")
        digest.update(path.read_bytes() + b"\0")
    return digest.hexdigest()[:24]


class PackageLocator(caching._SourceFileBackedLocatorMixin, caching._CacheLocator):
    """numba's cache locator for qcar_mj's functions (module docstring)."""

    def __init__(self, py_func, py_file: str) -> None:
        self._py_file = py_file
        self._lineno = py_func.__code__.co_firstlineno
        relative = Path(py_file).resolve().relative_to(PACKAGE_DIR)
        self._cache_path = str(cache_root() / "numba" / sources_digest() / relative.parent)

    def get_cache_path(self) -> str:
        return self._cache_path

    def get_source_stamp(self) -> str:
        return sources_digest()

    @classmethod
    def from_function(cls, py_func, py_file: str):
        try:
            Path(py_file).resolve().relative_to(PACKAGE_DIR)
        except ValueError:
            return None  # not ours: numba's own locators
        return super().from_function(py_func, py_file)


if PackageLocator not in caching.CacheImpl._locator_classes:
    caching.CacheImpl._locator_classes.insert(0, PackageLocator)

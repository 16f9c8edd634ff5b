"""A scenario file read and its tables checked, before anything heavy is imported.

`qcar_mj.scenarios` parses a scenario completely, and that needs MuJoCo (the model file),
numba (the road and delay kernels) and SciPy: about 2 s of import on the project's
machine. An error of use should not wait for it: `precheck_scenario` reads the file
(bundled name or path, UTF-8 TOML) and checks what needs no model: the file is not
empty, its tables are known, and the ``[controller]`` table's keys and name
(`qcar_mj.controllers.catalog`). `qcar_mj.scenarios.load_scenario` goes through the
same two functions, so the messages are the same whichever finds the error first.
"""

from __future__ import annotations

from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any

from qcar_mj.checks import check_keys, subtable
from qcar_mj.controllers.catalog import CONTROLLER_NAMES, is_file_reference
from qcar_mj.errors import InputError
from qcar_mj.inputs.files import bundled_or_path, read_toml

__all__ = [
    "CONTROLLER_KEYS",
    "TABLES",
    "bundled_dir",
    "bundled_scenarios",
    "check_tables",
    "precheck_scenario",
    "read_scenario_file",
]

#: The top-level keys and tables of a scenario file.
TABLES = {"name", "description", "vehicle", "road", "delay", "controller", "sim", "initial"}
#: The keys of its ``[controller]`` table.
CONTROLLER_KEYS = {"name", "delay_estimate", "nominal", "options"}


def bundled_dir() -> Path:
    """The folder of the bundled scenario files."""
    return Path(str(resources.files("qcar_mj") / "data" / "scenarios"))


def bundled_scenarios() -> tuple[str, ...]:
    """The bundled scenarios' names, sorted."""
    return tuple(sorted(p.stem for p in bundled_dir().glob("*.toml")))


def read_scenario_file(name_or_path: str | Path) -> tuple[Path, dict[str, Any], str]:
    """The file of a bundled scenario name or a path: its path, its table and its text.

    Raises
    ------
    InputError
        an unknown name, or a file that cannot be read as UTF-8 TOML.
    """
    path = bundled_or_path(name_or_path, ".toml", bundled_dir(), "scenario", bundled_scenarios)
    table, text = read_toml(path, "scenario file")
    return path, table, text


def check_tables(table: Mapping[str, Any]) -> None:
    """The checks of a scenario's table that need no model (module docstring).

    Raises
    ------
    InputError
        an empty scenario, an unknown table or key, an unknown controller name.
    """
    if not table:
        raise InputError(
            "the scenario is empty: it needs at least one table, e.g. [road] or [sim] "
            "(the bundled paper-1 is a complete example)"
        )
    check_keys("scenario", table, TABLES)
    controller = subtable(table, "controller")
    check_keys("[controller]", controller, CONTROLLER_KEYS)
    name = controller.get("name", "smc")
    if not isinstance(name, str) or not (name in CONTROLLER_NAMES or is_file_reference(name)):
        raise InputError(
            f"[controller] name: unknown controller {name!r} "
            f"(allowed: {', '.join(CONTROLLER_NAMES)}, or a class of your own as "
            "FILE.py:ClassName)"
        )


def precheck_scenario(name_or_path: str | Path) -> Path:
    """Read a scenario and run `check_tables` on it, with the messages of
    `qcar_mj.scenarios.load_scenario`; its path.

    Raises
    ------
    InputError
        as `read_scenario_file` and `check_tables` (prefixed by the file's name).
    """
    path, table, _ = read_scenario_file(name_or_path)
    try:
        check_tables(table)
    except InputError as exc:
        raise InputError(f"{path.name}: {exc}") from None
    return path

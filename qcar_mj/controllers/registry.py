"""Controllers by name: the entries each controller module registers, and a user's own.

Each controller module holds one `qcar_mj.controllers.entry.ControllerEntry` (``ENTRY``):
its class, its options, its compiled law (or why it has none) and one line of
description. This module collects them (`BUILTIN`), builds a controller by name
(`make_controller`), finds a built controller's compiled law (`law_of`) and loads a
controller class of the user's own from a Python file (`controller_from_file`, the
``FILE.py:ClassName`` form of ``--controller`` and of a scenario's ``[controller]
name``). `register` adds an entry at run time (from Python).

The names, in the order every list shows them: ``passive``, ``smc``, ``hinf``,
``hinf-delay``, ``lqr``, ``skyhook`` (`CONTROLLER_NAMES`); their options are `OPTIONS`.
Only ``smc`` and ``hinf-delay`` use the delay estimate; the other linear baselines and
skyhook are designed without delay (their designs report their delay margins).
"""

from __future__ import annotations

import importlib
import importlib.util
import inspect
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from qcar_mj.controllers.base import Controller
from qcar_mj.controllers.catalog import (
    CONTROLLER_NAMES,
    FILE_SEPARATOR,
    LISTINGS,
    is_file_reference,
)
from qcar_mj.controllers.entry import ControllerEntry
from qcar_mj.controllers.laws import LawParams
from qcar_mj.errors import InputError
from qcar_mj.inputs.delay import DelayProfile
from qcar_mj.vehicle.params import QuarterCarParams, VehicleParams, as_vehicle

__all__ = [
    "BUILTIN",
    "CONTROLLER_NAMES",
    "FILE_SEPARATOR",
    "OPTIONS",
    "controller_from_file",
    "entries",
    "entry",
    "is_file_reference",
    "law_of",
    "make_controller",
    "register",
]

#: The controllers qcar_mj ships, in the order every list shows them.
#: (`qcar_mj.controllers.catalog` lists them: their names, modules and descriptions.)
BUILTIN: tuple[ControllerEntry, ...] = tuple(
    importlib.import_module(item.module).ENTRY for item in LISTINGS
)
_ENTRIES: dict[str, ControllerEntry] = {e.name: e for e in BUILTIN}
if tuple(_ENTRIES) != CONTROLLER_NAMES:  # pragma: no cover - a module's ENTRY misnamed
    raise RuntimeError(f"controller entries {tuple(_ENTRIES)} differ from the catalog's "
                       f"{CONTROLLER_NAMES}")  # fmt: skip
#: Allowed options by bundled controller name.
OPTIONS: Mapping[str, tuple[str, ...]] = {e.name: e.option_names for e in BUILTIN}
#: What a controller class must have (`qcar_mj.controllers.base.Controller`).
PROTOCOL = ("name", "internal_names", "reset", "__call__", "internals", "describe")


def register(entry: ControllerEntry) -> None:
    """Add a controller under ``entry.name`` (a name already taken is an error)."""
    if entry.name in _ENTRIES:
        raise InputError(f"a controller named '{entry.name}' is registered already")
    _ENTRIES[entry.name] = entry


def entries() -> tuple[ControllerEntry, ...]:
    """Every registered controller, the bundled ones first."""
    return tuple(_ENTRIES.values())


def entry(name: str) -> ControllerEntry:
    """The registered controller ``name``.

    Raises
    ------
    InputError
        an unknown name (the message lists the known ones).
    """
    found = _ENTRIES.get(name)
    if found is None:
        raise InputError(f"unknown controller '{name}' (allowed: {', '.join(_ENTRIES)}, or "
                         f"a class of your own as FILE.py{FILE_SEPARATOR}ClassName)")  # fmt: skip
    return found


def make_controller(
    name: str,
    nominal: VehicleParams | QuarterCarParams,
    delay_estimate: DelayProfile | Sequence[DelayProfile],
    options: Mapping[str, Any] | None = None,
) -> Controller:
    """A controller by ``name`` from its nominal parameters and delay estimate.

    Parameters
    ----------
    name
        a registered name (`CONTROLLER_NAMES`), or ``FILE.py:ClassName`` for a
        class of the user's own (`controller_from_file`).
    nominal
        the controller's nominal vehicle (not necessarily the plant's); a
        `QuarterCarParams` is the one-corner vehicle.
    delay_estimate
        the controller's delay estimate ĥ, one for every corner or one per
        corner.
    options
        the controller's options (its entry's; a user class gets them as
        keyword arguments).

    Raises
    ------
    InputError
        an unknown name, an unknown option or a bad value, naming it.
    """
    nominal = as_vehicle(nominal)
    options = dict(options or {})
    if is_file_reference(name):
        return controller_from_file(name, nominal, delay_estimate, options)
    found = entry(name)
    found.check_options(options)
    try:
        return found.build(nominal, delay_estimate, options)
    except InputError:
        raise
    except ValueError as exc:
        raise InputError(f"controller '{name}': {exc}") from None


def law_of(controller: object, n_corners: int, n_dofs: int) -> LawParams | None:
    """The compiled law of a built controller, or None: it then runs through Python.

    Only a controller of exactly a registered class has its entry's law: a subclass may
    change the law (its own ``__call__``).
    """
    for candidate in _ENTRIES.values():
        if type(controller) is candidate.cls and candidate.law is not None:
            return candidate.law(controller, n_corners, n_dofs)
    return None


def controller_from_file(
    reference: str,
    nominal: VehicleParams,
    delay_estimate: DelayProfile | Sequence[DelayProfile],
    options: Mapping[str, Any] | None = None,
    base_dir: Path | None = None,
) -> Controller:
    """A controller of the user's own: ``path/to/file.py:ClassName``.

    The class is constructed with the keyword arguments its ``__init__`` names among
    ``nominal`` (the controller's nominal `VehicleParams`) and ``delay_estimate`` (its
    delay estimate), plus ``options`` as keyword arguments; the instance must follow
    the `qcar_mj.controllers.base.Controller` protocol (`PROTOCOL`). Such a controller
    runs in the single-run driver through Python; sweeps refuse it. A relative path is
    taken from ``base_dir`` (a scenario file's folder) or the working directory.

    Raises
    ------
    InputError
        a missing or unreadable file, a file that fails to import (its error
        in one line), no such class, a constructor that refuses the arguments, or an
        object that does not follow the protocol, naming what is wrong.
    """
    file_name, _, class_name = reference.rpartition(FILE_SEPARATOR)
    path = Path(file_name)
    if not path.is_absolute() and base_dir is not None:
        path = base_dir / path
    where = f"controller '{reference}'"
    if not path.is_file():
        raise InputError(f"{where}: file not found: {path}")
    module_name = f"qcar_mj_user_controller_{abs(hash(path.resolve()))}"
    spec = importlib.util.spec_from_file_location(module_name, path)
    if spec is None or spec.loader is None:
        raise InputError(f"{where}: cannot import {path}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[module_name] = module
    try:
        spec.loader.exec_module(module)
    except Exception as exc:  # the user's file: any error is the user's, reported in one line
        sys.modules.pop(module_name, None)
        raise InputError(f"{where}: importing {path.name} failed: "
                         f"{type(exc).__name__}: {exc}") from None  # fmt: skip
    cls = getattr(module, class_name, None)
    if not inspect.isclass(cls):
        have = sorted(n for n, v in vars(module).items()
                      if inspect.isclass(v) and v.__module__ == module_name)  # fmt: skip
        raise InputError(f"{where}: {path.name} has no class '{class_name}' "
                         f"(classes there: {', '.join(have) or 'none'})")  # fmt: skip
    kwargs: dict[str, Any] = dict(options or {})
    try:
        parameters = inspect.signature(cls).parameters
    except (TypeError, ValueError):
        parameters = {}
    for key, value in (("nominal", nominal), ("delay_estimate", delay_estimate)):
        if key in parameters:
            kwargs.setdefault(key, value)
    try:
        controller = cls(**kwargs)
    except TypeError as exc:
        raise InputError(f"{where}: {class_name}(...) refused its arguments "
                         f"({', '.join(kwargs) or 'none'}): {exc}") from None  # fmt: skip
    except (InputError, ValueError) as exc:
        raise InputError(f"{where}: {exc}") from None
    missing = [attribute for attribute in PROTOCOL if not hasattr(controller, attribute)]
    if missing:
        raise InputError(f"{where}: {class_name} does not follow the controller protocol "
                         f"(qcar_mj.controllers.Controller): it has no {', '.join(missing)}")
    if not isinstance(controller.name, str) or not controller.name:
        raise InputError(f"{where}: {class_name}.name must be a non-empty string")
    return controller

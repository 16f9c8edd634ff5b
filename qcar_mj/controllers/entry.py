"""What a controller registers: its class, its options, its compiled law, one line of text.

Each controller module defines one `ControllerEntry` (``ENTRY``) beside its class, and
`qcar_mj.controllers.registry` collects them: the registry, ``qcar-mj run --help`` and
its choices, scenario files, sweeps (which refuse a controller without a compiled law,
saying why) and the README's controller table all read these entries, so a controller
is described in one place. The helpers below check option values and name the option in
their message.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from qcar_mj.controllers.base import Controller
from qcar_mj.controllers.laws import LawParams
from qcar_mj.errors import InputError

__all__ = [
    "ControllerEntry",
    "Option",
    "option_number",
    "option_numbers",
    "option_rows",
]


@dataclasses.dataclass(frozen=True)
class Option:
    """One option of a controller: its name, unit and what it does (for the README and
    the help)."""

    name: str
    unit: str
    description: str


@dataclasses.dataclass(frozen=True)
class ControllerEntry:
    """A controller as the registry knows it.

    Attributes
    ----------
    name
        the name scenario files and ``--controller`` use.
    description
        one line: what the law is.
    cls
        the controller class (`qcar_mj.controllers.base.Controller` protocol).
    options
        the options a ``[controller.options.<name>]`` table may give.
    build
        (nominal, delay estimate(s), options) -> the controller; checks the options
        and raises `InputError` naming a bad one.
    law
        (controller, n corners, n dofs) -> its compiled law, or None where it has none
        (this controller as built cannot run on the compiled law: e.g. an SMC with a
        reference signal in Python).
    no_law_reason
        why the class has no compiled law at all (``law`` is then None):
        it runs in the single-run driver through Python, and sweeps refuse it.
    """

    name: str
    description: str
    cls: type
    options: tuple[Option, ...]
    build: Callable[[Any, Any, Mapping[str, Any]], Controller]
    law: Callable[[Any, int, int], LawParams | None] | None = None
    no_law_reason: str | None = None

    def __post_init__(self) -> None:
        if (self.law is None) == (self.no_law_reason is None):
            raise ValueError(f"controller entry '{self.name}': give a law or the reason it has "
                             "none, not both or neither")  # fmt: skip

    @property
    def option_names(self) -> tuple[str, ...]:
        return tuple(o.name for o in self.options)

    def check_options(self, options: Mapping[str, Any]) -> None:
        """Raise `InputError` for an option this controller does not have."""
        for key in options:
            if key not in self.option_names:
                raise InputError(
                    f"controller '{self.name}': unknown option '{key}' "
                    f"(allowed: {', '.join(self.option_names) or 'none'})"
                )


def option_number(name: str, key: str, value: Any) -> float:
    """A finite number (not a bool) as an option ``key`` of controller ``name``."""
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise InputError(
            f"controller '{name}': option '{key}' must be a finite number, got {value!r}"
        )
    return float(value)


def option_numbers(name: str, key: str, value: Any, count: int | None = None) -> list[float]:
    """A list of finite numbers (of ``count`` of them, if given)."""
    if isinstance(value, str | bytes | Mapping) or not hasattr(value, "__iter__"):
        raise InputError(
            f"controller '{name}': option '{key}' must be a list of numbers, got {value!r}"
        )
    out = [option_number(name, f"{key}[{i}]", v) for i, v in enumerate(value)]
    if count is not None and len(out) != count:
        raise InputError(
            f"controller '{name}': option '{key}' needs {count} numbers, got {len(out)}"
        )
    return out


def option_rows(name: str, key: str, value: Any, count: int) -> list[Sequence[Any]]:
    """A list of ``count`` rows (one per corner), each checked by the caller."""
    if isinstance(value, str | bytes | Mapping) or not hasattr(value, "__iter__"):
        raise InputError(
            f"controller '{name}': option '{key}' must be a list of {count} lists of numbers, "
            f"got {value!r}"
        )
    rows = list(value)
    if len(rows) != count:
        raise InputError(
            f"controller '{name}': option '{key}' needs {count} rows (one per corner), "
            f"got {len(rows)}"
        )
    return rows

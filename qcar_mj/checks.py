"""Checks of user-given numbers, shared by the configurable objects (roads, delays).

Each returns the value as a Python float or raises `InputError` with a message
``"<owner>: <name> must be ..."`` naming the object and field at fault.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from qcar_mj.errors import InputError

__all__ = [
    "boolean",
    "check_keys",
    "choice",
    "finite",
    "integer",
    "nonnegative",
    "positive",
    "subtable",
    "text",
]


def finite(owner: str, name: str, value: object) -> float:
    """A finite real number (bools and strings are refused, not converted)."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise InputError(f"{owner}: {name} must be a number, got {value!r}")
    number = float(value)
    if not math.isfinite(number):
        raise InputError(f"{owner}: {name} must be finite, got {value!r}")
    return number


def positive(owner: str, name: str, value: object) -> float:
    """A finite number > 0."""
    number = finite(owner, name, value)
    if number <= 0.0:
        raise InputError(f"{owner}: {name} must be > 0, got {number!r}")
    return number


def nonnegative(owner: str, name: str, value: object) -> float:
    """A finite number >= 0."""
    number = finite(owner, name, value)
    if number < 0.0:
        raise InputError(f"{owner}: {name} must be >= 0, got {number!r}")
    return number


def integer(owner: str, name: str, value: object) -> int:
    """An integer (a bool or a float with an integral value is refused)."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise InputError(f"{owner}: {name} must be an integer, got {value!r}")
    return int(value)


def boolean(owner: str, name: str, value: object) -> bool:
    """true or false (a string such as "no" or a number is refused, not converted)."""
    if not isinstance(value, bool | np.bool_):
        raise InputError(f"{owner}: {name} must be true or false, got {value!r}")
    return bool(value)


def text(owner: str, name: str, value: object, *, non_empty: bool = False) -> str:
    """A string (a table, list or number is refused)."""
    if not isinstance(value, str):
        raise InputError(f"{owner}: {name} must be a string, got {value!r}")
    if non_empty and not value.strip():
        raise InputError(f"{owner}: {name} must not be empty")
    return value


def choice(owner: str, name: str, value: object, allowed: tuple[str, ...]) -> str:
    """One of ``allowed`` (case-sensitive)."""
    if not isinstance(value, str) or value not in allowed:
        raise InputError(
            f"{owner}: unknown {name} {value!r} (allowed: {', '.join(allowed)})"
        )
    return value


def subtable(table: Mapping[str, Any], key: str) -> Mapping[str, Any]:
    """``table[key]`` (empty when absent), which must be a TOML table ``[key]``."""
    value = table.get(key, {})
    if not isinstance(value, Mapping):
        raise InputError(f"[{key}] must be a table")
    return value


def check_keys(where: str, table: Mapping[str, Any], allowed: set[str]) -> None:
    """``table`` is a table whose keys are all in ``allowed`` (an error names the first
    other key and lists the allowed ones)."""
    if not isinstance(table, Mapping):
        raise InputError(f"{where} must be a table")
    for key in table:
        if key not in allowed:
            raise InputError(
                f"{where}: unknown key '{key}' (allowed: {', '.join(sorted(allowed))})"
            )

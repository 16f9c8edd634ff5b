"""Roads from a scenario's ``[road]`` table.

:func:`road_from_config` builds a road from a TOML ``[road]`` table. The key ``type``
selects the road; the other keys, by type (defaults in brackets, no bracket = required):

``type = "flat"``
    no other keys. z_r = 0.
``type = "bump"``  (eq. (23): z_r = H/2 (1 - cos(2π V (t - t0) / L)) for 0 <= t - t0 <= L/V)
    ``height_m`` [0.1], ``length_m`` [5.0], speed [45 km/h], ``start_s`` [0.0].
``type = "sine"``  (eq. (24): z_r = A sin(2π f t + φ))
    ``amplitude_m`` [0.2], ``frequency_hz`` [3.0], ``phase_rad`` [0.0].
``type = "step"``  (quintic C2 smoothed step from 0 to H over [t0, t0 + T])
    ``height_m``, ``start_s``, ``rise_time_s``.
``type = "csv"``  (measured profile, distance x = V t, a piecewise cubic in distance)
    ``path`` (relative paths are resolved against ``base_dir``), speed,
    ``interpolation`` ["pchip": monotone, never beyond its neighbouring samples; or
    "spline": the clamped C2 cubic spline, which may overshoot; `qcar_mj.inputs.measured`].
``type = "iso8608"``  (ISO 8608 random road, sum of sinusoids)
    ``road_class`` ("A" … "H"), speed, ``seed``, ``n_min_cycles_per_m`` [0.011],
    ``n_max_cycles_per_m`` [2.83], ``n_components`` [1000], ``fade_in_s`` [0.0].

"speed" is either ``speed_m_per_s`` or ``speed_km_per_h`` (exactly one of them where it
is required; at most one where it has a default). Numbers may be TOML integers or
floats; ``seed`` and ``n_components`` must be integers. An unknown ``type``, an unknown or
missing key, a value of the wrong type, NaN/inf or a non-physical value raises
:class:`qcar_mj.errors.InputError` (a ``ValueError``) with a message naming the key, e.g.
``road: unknown key 'hieght_m' for type 'bump' (allowed: ...)``.

Tracks (:func:`tracks_from_config`, what a scenario's ``[road]`` is for any vehicle; see
`qcar_mj.inputs.tracks`): a table with ``type`` is one profile on both tracks; a ``csv``
file with three columns ``distance_m,left_m,right_m`` gives the left and the right track;
otherwise ``[road.left]`` and ``[road.right]`` are two tables of the kind above (e.g. the
paper's bump on the left track only: ``[road.left] type = "bump"`` with
``[road.right] type = "flat"``; two independent ISO 8608 tracks: two ``iso8608`` tables
with different seeds). A trailing axle meets the profile wheelbase / speed later; roads
defined in time (``sine``, ``step``) take the speed for that from ``speed_m_per_s`` or
``speed_km_per_h`` beside ``type`` (or beside ``left`` and ``right``).
"""
from __future__ import annotations

import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from qcar_mj.errors import InputError
from qcar_mj.inputs.iso8608 import IsoRoad
from qcar_mj.inputs.measured import INTERPOLATION_PCHIP, INTERPOLATIONS, MeasuredRoad
from qcar_mj.inputs.roads import (
    KM_PER_H_IN_M_PER_S,
    BumpRoad,
    FlatRoad,
    Road,
    SineRoad,
    SmoothStepRoad,
)
from qcar_mj.inputs.tracks import Tracks
from qcar_mj.physical_ranges import check_range

__all__ = ["road_from_config", "tracks_from_config"]

_NUMBER = "number"
_INTEGER = "integer"
_STRING = "string"
_SPEED = "speed"  # speed_m_per_s or speed_km_per_h, converted to speed_m_per_s

# For each type: the road class, its keys with their kinds, and the required keys (the
# others default to the dataclass defaults).
_CONFIG_KEYS: dict[str, tuple[type[Road], dict[str, str], tuple[str, ...]]] = {
    "flat": (FlatRoad, {}, ()),
    "bump": (
        BumpRoad,
        {"height_m": _NUMBER, "length_m": _NUMBER, "speed_m_per_s": _SPEED, "start_s": _NUMBER},
        (),
    ),
    "sine": (
        SineRoad,
        {"amplitude_m": _NUMBER, "frequency_hz": _NUMBER, "phase_rad": _NUMBER},
        (),
    ),
    "step": (
        SmoothStepRoad,
        {"height_m": _NUMBER, "start_s": _NUMBER, "rise_time_s": _NUMBER},
        ("height_m", "start_s", "rise_time_s"),
    ),
    "csv": (
        MeasuredRoad,
        {"path": _STRING, "speed_m_per_s": _SPEED, "interpolation": _STRING},
        ("path", "speed_m_per_s"),
    ),
    "iso8608": (
        IsoRoad,
        {
            "road_class": _STRING,
            "speed_m_per_s": _SPEED,
            "seed": _INTEGER,
            "n_min_cycles_per_m": _NUMBER,
            "n_max_cycles_per_m": _NUMBER,
            "n_components": _INTEGER,
            "fade_in_s": _NUMBER,
        },
        ("road_class", "speed_m_per_s", "seed"),
    ),
}
_SPEED_KEYS = ("speed_m_per_s", "speed_km_per_h")


def _config_number(road_type: str, key: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InputError(
            f"road: key '{key}' for type '{road_type}' must be a number, got {value!r}"
        )
    if not math.isfinite(value):
        raise InputError(f"road: key '{key}' for type '{road_type}' must be finite, got {value!r}")
    return float(value)


def _config_value(road_type: str, key: str, kind: str, value: object) -> object:
    where = f"road: key '{key}' for type '{road_type}'"
    if kind == _STRING:
        if not isinstance(value, str):
            raise InputError(f"{where} must be a string, got {value!r}")
        return value
    if kind == _INTEGER:
        if isinstance(value, bool) or not isinstance(value, int):
            raise InputError(f"{where} must be an integer, got {value!r}")
        return value
    return _config_number(road_type, key, value)


def road_from_config(
    table: Mapping[str, Any], base_dir: str | os.PathLike[str] | None = None
) -> Road:
    """Build a road from a scenario's ``[road]`` table (the keys are in the module doc).

    Parameters
    ----------
      table: the ``[road]`` table, e.g. ``{"type": "bump", "speed_km_per_h": 45}``.
      base_dir: directory against which a relative ``path`` of a ``csv`` road is
        resolved (normally the scenario file's directory); the working directory if None.

    Raises
    ------
      InputError: (a ``ValueError``) unknown type, unknown / missing / duplicated key,
        a value of the wrong type, NaN/inf or a non-physical value; the message names
        the key.
    """
    (road,) = _roads_from_config(table, base_dir, max_tracks=1)
    return road


def _roads_from_config(
    table: Mapping[str, Any], base_dir: str | os.PathLike[str] | None, max_tracks: int
) -> tuple[Road, ...]:
    """One road, or for a CSV file with up to ``max_tracks`` height columns one per column."""
    if not isinstance(table, Mapping):
        raise InputError(f"road: expected a table, got {type(table).__name__}")
    if "type" not in table:
        raise InputError(f"road: missing key 'type' (one of: {', '.join(_CONFIG_KEYS)})")
    road_type = table["type"]
    if not isinstance(road_type, str) or road_type not in _CONFIG_KEYS:
        raise InputError(
            f"road: unknown type {road_type!r} for key 'type' (one of: {', '.join(_CONFIG_KEYS)})"
        )
    cls, kinds, required = _CONFIG_KEYS[road_type]
    allowed = [k for k in kinds if kinds[k] != _SPEED]
    if _SPEED in kinds.values():
        allowed += list(_SPEED_KEYS)

    kwargs: dict[str, Any] = {}
    for key, value in table.items():
        if key == "type":
            continue
        if key not in allowed:
            raise InputError(
                f"road: unknown key {key!r} for type '{road_type}' "
                f"(allowed: {', '.join(allowed) if allowed else 'none'})"
            )
        if key in _SPEED_KEYS:
            speed = _config_number(road_type, key, value)
            if "speed_m_per_s" in kwargs:
                raise InputError(
                    f"road: give only one of 'speed_m_per_s' and 'speed_km_per_h' "
                    f"for type '{road_type}'"
                )
            if speed <= 0.0:
                raise InputError(
                    f"road: key '{key}' for type '{road_type}' must be > 0, got {value!r}"
                )
            if key == "speed_km_per_h":
                speed *= KM_PER_H_IN_M_PER_S
            kwargs["speed_m_per_s"] = _ranged_speed(f"road: key '{key}' for type '{road_type}'",
                                                    key, speed)  # fmt: skip
        else:
            kwargs[key] = _config_value(road_type, key, kinds[key], value)

    for key in required:
        if key not in kwargs:
            missing = "speed_m_per_s' or 'speed_km_per_h" if key == "speed_m_per_s" else key
            raise InputError(f"road: missing key '{missing}' for type '{road_type}'")

    try:
        if cls is MeasuredRoad:
            if not kwargs["path"].strip():
                raise InputError("key 'path' for type 'csv' must not be empty")
            path = Path(kwargs["path"])
            if not path.is_absolute() and base_dir is not None:
                path = Path(base_dir) / path
            interpolation = kwargs.get("interpolation", INTERPOLATION_PCHIP)
            if interpolation not in INTERPOLATIONS:
                raise InputError(
                    f"key 'interpolation' for type 'csv' must be one of "
                    f"{', '.join(repr(i) for i in INTERPOLATIONS)}, got {interpolation!r}"
                )
            if max_tracks == 1:
                return (MeasuredRoad.from_csv(path, kwargs["speed_m_per_s"], interpolation),)
            return MeasuredRoad.tracks_from_csv(
                path, kwargs["speed_m_per_s"], interpolation=interpolation
            )
        return (cls(**kwargs),)
    except ValueError as exc:
        raise InputError(f"road: {exc}") from None


#: Road types defined in time, which need a speed only for the wheelbase delay.
_TIME_DOMAIN_TYPES = ("flat", "sine", "step")


def _track_speed(table: Mapping[str, Any], where: str) -> float | None:
    given = [k for k in _SPEED_KEYS if k in table]
    if len(given) > 1:
        raise InputError(f"{where}: give only one of 'speed_m_per_s' and 'speed_km_per_h'")
    if not given:
        return None
    key = given[0]
    speed = table[key]
    if isinstance(speed, bool) or not isinstance(speed, int | float) or not (
        math.isfinite(speed) and speed > 0
    ):
        raise InputError(f"{where}: '{key}' must be a number > 0, got {speed!r}")
    speed_m_per_s = float(speed) * (KM_PER_H_IN_M_PER_S if key == "speed_km_per_h" else 1.0)
    return _ranged_speed(f"{where}: '{key}'", key, speed_m_per_s)


def _ranged_speed(name: str, key: str, speed_m_per_s: float) -> float:
    """A speed within its physical range (`qcar_mj.physical_ranges`), named as given."""
    return check_range(name + (" (in m/s)" if key == "speed_km_per_h" else ""), speed_m_per_s,
                       "road.speed_m_per_s")  # fmt: skip


def _time_domain_speed(
    table: Mapping[str, Any], where: str
) -> tuple[Mapping[str, Any], float | None]:
    """(the table without its speed keys, the speed in m/s) for a road defined in time
    (``flat``, ``sine``, ``step``): its speed only delays a trailing axle, so it may be
    given beside ``type``; other tables are returned as they are, with None."""
    road_type = table.get("type") if isinstance(table, Mapping) else None
    if not (isinstance(road_type, str) and road_type in _TIME_DOMAIN_TYPES):
        return table, None
    speed = _track_speed(table, f"{where}: type '{road_type}'")
    return {k: v for k, v in table.items() if k not in _SPEED_KEYS}, speed


def tracks_from_config(
    table: Mapping[str, Any], base_dir: str | os.PathLike[str] | None = None
) -> Tracks:
    """The left and right tracks of a scenario's ``[road]`` table (module docstring).

    Raises
    ------
      InputError: a bad table, key or value; the message names it.
    """
    if not isinstance(table, Mapping):
        raise InputError(f"road: expected a table, got {type(table).__name__}")
    if "left" in table or "right" in table:
        allowed = {"left", "right", *_SPEED_KEYS}
        for key in table:
            if key not in allowed:
                raise InputError(
                    f"road: unknown key {key!r} beside 'left' and 'right' "
                    f"(allowed: {', '.join(sorted(allowed))})"
                )
        for side in ("left", "right"):
            if not isinstance(table.get(side), Mapping):
                raise InputError(f"road: '{side}' must be a table like [road.{side}]")
        speeds = {"[road]": _track_speed(table, "road")}
        sides = {}
        for side in ("left", "right"):
            where = f"[road.{side}]"
            side_table, speeds[where] = _time_domain_speed(table[side], where)
            try:
                sides[side] = road_from_config(side_table, base_dir)
            except InputError as exc:
                raise InputError(f"{where} {exc}") from None
        given = {where: v for where, v in speeds.items() if v is not None}
        if len(set(given.values())) > 1:
            raise InputError(
                "road: the speeds of the time-domain tracks differ ("
                + ", ".join(f"{where} {v:g} m/s" for where, v in given.items())
                + "): give one, beside 'type' or beside 'left' and 'right'"
            )
        return Tracks(sides["left"], sides["right"], next(iter(given.values()), None))
    table, speed = _time_domain_speed(table, "road")
    roads = _roads_from_config(table, base_dir, max_tracks=2)
    return Tracks(roads[0], roads[1] if len(roads) == 2 else None, speed)

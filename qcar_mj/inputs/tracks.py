"""The road under every corner: left and right tracks, the rear axle on the front's road.

A road profile (`qcar_mj.inputs.roads.Road`) is a height z_r(t) under a wheel that
reaches the profile's start at t = 0. A vehicle has a left and a right track (the same
profile on both by default); a corner on the left (y > 0) runs on the left track, one on
the right (y < 0) on the right track, and a corner on the centre line (y = 0, the quarter
and half car) on the left one, which is then the only track. The front-most axle is at
the profile's reference position; a corner a distance Δx behind it meets every feature
Δx / V later, exactly (`ShiftedRoad`, whose breakpoints are shifted with it, so the
driver still lands a step on each). The speed V is the road's own (``speed_m_per_s`` of a
bump, ISO 8608 or CSV road) or, for a road defined in time (sine, step), the
``speed_m_per_s`` given for the tracks.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any, ClassVar, Protocol

import numpy as np
import numpy.typing as npt

from qcar_mj.errors import InputError
from qcar_mj.inputs.road_kernel import KIND_PYTHON, RoadRow
from qcar_mj.inputs.roads import FlatRoad, Road

__all__ = [
    "CENTRE_LINE_TOL_M",
    "CornerPosition",
    "CornerRoads",
    "ShiftedRoad",
    "Tracks",
    "corner_roads",
    "unique_roads",
]

#: Corners closer than this to the centre line (m) are on it.
CENTRE_LINE_TOL_M = 1e-9


class CornerPosition(Protocol):
    """A corner's name and strut position (m; x forward, y left of the centre of mass)."""

    name: str
    x_m: float
    y_m: float


@dataclasses.dataclass(frozen=True)
class ShiftedRoad(Road):
    """The profile ``road`` reached ``lag_s`` later: z_r(t) = road(t - lag_s) (m, m/s)."""

    road: Road
    lag_s: float

    type_name: ClassVar[str] = "shifted"

    def __post_init__(self) -> None:
        if not (isinstance(self.lag_s, int | float) and math.isfinite(self.lag_s)):
            raise InputError(f"ShiftedRoad: lag_s must be a finite number, got {self.lag_s!r}")

    def table_row(self, time_range_s: tuple[float, float] = (0.0, 0.0)) -> RoadRow:
        """The base road's row with the lag (s); a road shifted twice is a Python row (its
        lags subtracted one after the other, as ``__call__`` does)."""
        if isinstance(self.road, ShiftedRoad):
            return RoadRow(KIND_PYTHON, python=self.__call__)
        t_lo, t_hi = time_range_s
        row = self.road.table_row((t_lo - self.lag_s, t_hi - self.lag_s))
        return dataclasses.replace(row, lag_s=self.lag_s)

    def __call__(self, t_s: float) -> tuple[float, float]:
        return self.road(t_s - self.lag_s)

    def profile(self, t_s: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        return self.road.profile(np.asarray(t_s, dtype=float) - self.lag_s)

    @property
    def breakpoints_s(self) -> tuple[float, ...]:
        return tuple(b + self.lag_s for b in self.road.breakpoints_s)

    def describe(self) -> dict[str, Any]:
        return {"type": self.type_name, "lag_s": self.lag_s, "road": self.road.describe()}


@dataclasses.dataclass(frozen=True, eq=False)
class Tracks:
    """The left and right track profiles and the speed at which they are driven.

    Attributes
    ----------
    left
        the left track (also the only track of a vehicle on its centre line).
    right
        the right track; None for the same profile as the left.
    speed_m_per_s
        V for the wheelbase delay of roads defined in time; None takes the
        left road's own ``speed_m_per_s``.
    """

    left: Road
    right: Road | None = None
    speed_m_per_s: float | None = None

    def __post_init__(self) -> None:
        if self.speed_m_per_s is not None and not (
            isinstance(self.speed_m_per_s, int | float) and self.speed_m_per_s > 0
            and math.isfinite(self.speed_m_per_s)
        ):  # fmt: skip
            raise InputError(f"road: speed_m_per_s must be > 0, got {self.speed_m_per_s!r}")

    @property
    def separate(self) -> bool:
        """True if the right track is its own profile."""
        return self.right is not None

    def speed_for(self, road: Road) -> float | None:
        """The speed (m/s) at which ``road`` is driven, or None if unknown."""
        if self.speed_m_per_s is not None:
            return float(self.speed_m_per_s)
        return getattr(road, "speed_m_per_s", None)

    def describe(self) -> dict[str, Any]:
        out: dict[str, Any] = {"left": self.left.describe()}
        out["right"] = self.right.describe() if self.right is not None else "same as left"
        if self.speed_m_per_s is not None:
            out["speed_m_per_s"] = self.speed_m_per_s
        return out


@dataclasses.dataclass(frozen=True, eq=False)
class CornerRoads:
    """The road under each corner, in corner order (`corner_roads`)."""

    corners: tuple[str, ...]
    roads: tuple[Road, ...]
    tracks: Tracks

    @property
    def breakpoints_s(self) -> tuple[float, ...]:
        """Sorted breakpoints of every corner's road (s)."""
        return tuple(sorted({b for road in self.roads for b in road.breakpoints_s}))

    def profile(self, t_s: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """(z_r, ż_r) at times ``t_s`` (shape (n,)), each of shape (n, C) (m, m/s)."""
        columns = [road.profile(t_s) for road in self.roads]
        return (np.column_stack([c[0] for c in columns]),
                np.column_stack([c[1] for c in columns]))  # fmt: skip

    def describe(self) -> dict[str, Any]:
        return {
            **self.tracks.describe(),
            "corners": {c: r.describe() for c, r in zip(self.corners, self.roads, strict=True)},
        }


def corner_roads(tracks: Tracks | Road, corners: Sequence[CornerPosition]) -> CornerRoads:
    """The road under each of ``corners`` (e.g. ``VehicleParams.corners``; module docstring).

    Raises
    ------
    InputError
        separate tracks for a vehicle on its centre line, or a trailing axle
        on a road with no known speed.
    """
    if isinstance(tracks, Road):
        tracks = Tracks(tracks)
    on_centre = [abs(c.y_m) <= CENTRE_LINE_TOL_M for c in corners]
    if tracks.separate and all(on_centre):
        raise InputError(
            "road: separate left and right tracks need a vehicle with left and right corners"
        )
    x_front = max(c.x_m for c in corners)
    roads = []
    for corner, centre in zip(corners, on_centre, strict=True):
        base = tracks.left if (centre or corner.y_m > 0 or tracks.right is None) else tracks.right
        lag = 0.0
        if x_front - corner.x_m > 0.0 and not isinstance(base, FlatRoad):
            speed = tracks.speed_for(base)
            if speed is None:
                raise InputError(
                    f"road: corner '{corner.name}' trails the front axle by "
                    f"{x_front - corner.x_m:g} m, and a '{base.type_name}' road has no speed: "
                    "give speed_m_per_s (or speed_km_per_h) in [road]"
                )
            lag = (x_front - corner.x_m) / speed
        roads.append(ShiftedRoad(base, lag) if lag > 0.0 else base)
    return CornerRoads(tuple(c.name for c in corners), tuple(roads), tracks)


def unique_roads(roads: Sequence[Road]) -> tuple[tuple[Road, ...], tuple[int, ...]]:
    """The distinct road objects of ``roads`` and the index of each corner's in them."""
    distinct: list[Road] = []
    index = []
    for road in roads:
        for i, seen in enumerate(distinct):
            if seen is road:
                index.append(i)
                break
        else:
            index.append(len(distinct))
            distinct.append(road)
    return tuple(distinct), tuple(index)

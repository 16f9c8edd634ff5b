"""Road profiles z_r(t) in metres as functions of time, with exact time derivatives.

Every road is a frozen dataclass derived from :class:`Road` and offers

``road(t_s) -> (z_r_m, z_r_dot_m_per_s)``
    the value at one time (Python floats in, Python floats out);
``road.profile(t_s) -> (z_r_m, z_r_dot_m_per_s)``
    the same over an array of times (outputs have the shape of ``t_s``);
``road.table_row(time_range_s)``
    the road as a row of the compiled road table (`qcar_mj.inputs.road_kernel`), which
    every simulation path evaluates (the callbacks at every Runge–Kutta stage, the
    drivers, the batch engine). ``road(t)`` and ``road.profile(t)`` evaluate that same
    row, so there is one implementation of each road's formula (except the ISO 8608
    road's: its ``road(t)`` is the exact sum of sinusoids, its row a table within 1e-10 m
    of it over ``time_range_s``, `qcar_mj.inputs.iso8608`);
``road.breakpoints_s``
    the times (s) at which the piecewise definition of the road changes, so that z_r or
    one of its low derivatives is not smooth there (bump start and end, table ends, ...);
    the simulation driver lands a step exactly on each. Empty for smooth roads;
``road.describe()``
    a JSON-able ``dict`` of the parameters, ``{"type": ..., <field>: <value>, ...}``. For
    every road but ``csv`` it round-trips: ``road_from_config(road.describe()) == road``.

The roads are :class:`FlatRoad`, :class:`BumpRoad` (the paper's eq. (23)),
:class:`SineRoad` (eq. (24)), :class:`SmoothStepRoad`, :class:`MeasuredRoad` (a table of
distance and height driven at constant speed) and :class:`IsoRoad` (an ISO 8608 random
road by harmonic superposition).

A road of the user's own is a subclass that defines ``__call__`` (and, optionally, a
vectorised ``profile``) in Python: the compiled paths call it through a C function
pointer (`qcar_mj.inputs.python_functions`).

Every error of use (a bad parameter, a bad CSV file, a bad ``[road]`` table) raises
:class:`qcar_mj.errors.InputError`, a subclass of ``ValueError``. The ISO 8608 road is in
`qcar_mj.inputs.iso8608`, the measured one in `qcar_mj.inputs.measured`, and the
``[road]`` table of a scenario is read by `qcar_mj.inputs.road_config`.
"""

from __future__ import annotations

import abc
import dataclasses
import math
from typing import Any, ClassVar

import numpy as np
import numpy.typing as npt

from qcar_mj.checks import finite, nonnegative, positive
from qcar_mj.inputs.road_kernel import (
    KIND_BUMP,
    KIND_FLAT,
    KIND_PYTHON,
    KIND_SINE,
    KIND_STEP,
    RoadRow,
    RoadTable,
    evaluate,
    evaluate_times,
    road_rows,
)
from qcar_mj.physical_ranges import check_range

__all__ = [
    "KM_PER_H_IN_M_PER_S",
    "TWO_PI",
    "BumpRoad",
    "FlatRoad",
    "Road",
    "SineRoad",
    "SmoothStepRoad",
    "as_times",
    "check_road_ranges",
    "set_derived",
]

# --------------------------------------------------------------------------- constants

#: 1 km/h in m/s (exact, by definition of the units: 1000 m / 3600 s).
KM_PER_H_IN_M_PER_S = 1000.0 / 3600.0

#: Paper, eq. (23) and the text of scenario 1: bump height H (m), length L (m), speed V.
PAPER_BUMP_HEIGHT_M = 0.1
PAPER_BUMP_LENGTH_M = 5.0
PAPER_BUMP_SPEED_KM_PER_H = 45.0

#: Paper, eq. (24): z_r = 0.2 sin(6π t), i.e. A = 0.2 m and f = 3 Hz.
PAPER_SINE_AMPLITUDE_M = 0.2
PAPER_SINE_FREQUENCY_HZ = 3.0

#: 2π, the radians of one cycle.
TWO_PI = 2.0 * math.pi

# ------------------------------------------------------------------------ helpers


def set_derived(obj: object, name: str, value: object) -> None:
    """Assign a (normalised or derived) attribute of a frozen dataclass."""
    object.__setattr__(obj, name, value)


def check_road_ranges(road: object, names: tuple[str, ...]) -> None:
    """Each of the road's fields ``names`` within its physical range (``road.<name>`` of
    `qcar_mj.physical_ranges`, our choice), or `InputError` naming it."""
    owner = type(road).__name__
    for name in names:
        check_range(f"{owner}: {name}", float(getattr(road, name)), f"road.{name}")


def as_times(t_s: npt.ArrayLike) -> np.ndarray:
    """Times (s) as a float array."""
    return np.asarray(t_s, dtype=float)


# ------------------------------------------------------------------------- base class


class Road(abc.ABC):
    """A road height z_r(t) (m) under the wheel, with its exact time derivative (m/s).

    Subclasses are frozen dataclasses. ``type_name`` is the ``type`` key of the road in a
    scenario's ``[road]`` table and in :meth:`describe`. The bundled roads define
    :meth:`compiled_row`; a road written in Python defines ``__call__`` instead (module
    docstring).
    """

    type_name: ClassVar[str]

    def compiled_row(self, time_range_s: tuple[float, float]) -> RoadRow | None:
        """The road as a compiled row (`qcar_mj.inputs.road_kernel`), or None for a road
        written in Python. ``time_range_s`` (s) bounds the times a table (an ISO 8608
        road's) must cover."""
        return None

    def table_row(self, time_range_s: tuple[float, float] = (0.0, 0.0)) -> RoadRow:
        """The road's row of a compiled road table: its compiled row, or a Python row
        that calls ``__call__``."""
        row = self.compiled_row(time_range_s)
        return row if row is not None else RoadRow(KIND_PYTHON, python=self.__call__)

    def _own_table(self) -> RoadTable:
        """This road alone as a compiled table (made once, kept with the road)."""
        table = self.__dict__.get("_road_table")
        if table is None:
            if self.compiled_row((0.0, 0.0)) is None:
                raise NotImplementedError(
                    f"{type(self).__name__}: a road written in Python defines __call__"
                )
            table = road_rows([self]).table
            set_derived(self, "_road_table", table)
        return table

    def __call__(self, t_s: float) -> tuple[float, float]:
        """Return (z_r in m, ż_r in m/s) at the scalar time ``t_s`` (s), as Python floats."""
        return evaluate(float(t_s), 0, self._own_table())

    def profile(self, t_s: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Return (z_r in m, ż_r in m/s) at the times ``t_s`` (s); both have its shape."""
        t = as_times(t_s)
        flat = np.ascontiguousarray(t.reshape(-1))
        z, zd = np.empty_like(flat), np.empty_like(flat)
        if self.compiled_row((0.0, 0.0)) is None:  # a Python road: its own calls
            for i, ti in enumerate(flat.tolist()):
                z[i], zd[i] = self(ti)
        else:
            evaluate_times(flat, 0, self._own_table(), z, zd)
        return z.reshape(t.shape), zd.reshape(t.shape)

    @property
    def breakpoints_s(self) -> tuple[float, ...]:
        """Sorted times (s) at which the road's piecewise definition changes."""
        return ()

    def describe(self) -> dict[str, Any]:
        """JSON-able parameters: ``{"type": type_name, <field>: <value>, ...}`` (a road
        of the user's own that is not a dataclass: its type and class)."""
        out: dict[str, Any] = {"type": getattr(self, "type_name", type(self).__name__)}
        if not dataclasses.is_dataclass(self):
            out["class"] = f"{type(self).__module__}.{type(self).__qualname__}"
            return out
        for f in dataclasses.fields(self):
            if f.init:
                out[f.name] = getattr(self, f.name)
        return out


# ------------------------------------------------------------------------------ roads


@dataclasses.dataclass(frozen=True)
class FlatRoad(Road):
    """A flat road, z_r = 0 m at all times."""

    type_name: ClassVar[str] = "flat"

    def compiled_row(self, time_range_s: tuple[float, float]) -> RoadRow:
        return RoadRow(KIND_FLAT)

@dataclasses.dataclass(frozen=True)
class BumpRoad(Road):
    """A single cosine bump, the paper's eq. (23), starting at ``start_s``.

    z_r(t) = H/2 (1 - cos(2π V (t - t0) / L)) for 0 <= t - t0 <= L/V, else 0;
    ż_r(t) = H/2 (2π V / L) sin(2π V (t - t0) / L) inside, else 0.

    z_r and ż_r are continuous; z̈_r jumps at the breakpoints t0 and t0 + L/V.

    Attributes
    ----------
      height_m: bump height H (m), >= 0.
      length_m: bump length L along the road (m), > 0.
      speed_m_per_s: vehicle speed V (m/s), > 0. Default 45 km/h as in the paper.
      start_s: time t0 (s) at which the wheel reaches the bump.
    """

    height_m: float = PAPER_BUMP_HEIGHT_M
    length_m: float = PAPER_BUMP_LENGTH_M
    speed_m_per_s: float = PAPER_BUMP_SPEED_KM_PER_H * KM_PER_H_IN_M_PER_S
    start_s: float = 0.0
    _omega_rad_per_s: float = dataclasses.field(init=False, repr=False, compare=False)
    _end_s: float = dataclasses.field(init=False, repr=False, compare=False)

    type_name: ClassVar[str] = "bump"

    def __post_init__(self) -> None:
        owner = type(self).__name__
        set_derived(self, "height_m", nonnegative(owner, "height_m", self.height_m))
        set_derived(self, "length_m", positive(owner, "length_m", self.length_m))
        set_derived(self, "speed_m_per_s", positive(owner, "speed_m_per_s", self.speed_m_per_s))
        set_derived(self, "start_s", finite(owner, "start_s", self.start_s))
        check_road_ranges(self, ("height_m", "length_m", "speed_m_per_s", "start_s"))
        set_derived(self, "_omega_rad_per_s", TWO_PI * self.speed_m_per_s / self.length_m)
        set_derived(self, "_end_s", self.start_s + self.duration_s)

    @property
    def duration_s(self) -> float:
        """Time L / V (s) the wheel takes to cross the bump."""
        return self.length_m / self.speed_m_per_s

    @property
    def breakpoints_s(self) -> tuple[float, ...]:
        return (self.start_s, self._end_s)

    def compiled_row(self, time_range_s: tuple[float, float]) -> RoadRow:
        return RoadRow(KIND_BUMP, (self.start_s, self._end_s, self._omega_rad_per_s,
                                   0.5 * self.height_m))  # fmt: skip

@dataclasses.dataclass(frozen=True)
class SineRoad(Road):
    """A sinusoidal road, z_r(t) = A sin(2π f t + φ); the paper's eq. (24) by default.

    ż_r(t) = 2π f A cos(2π f t + φ). Smooth: no breakpoints.

    Attributes
    ----------
      amplitude_m: A (m), >= 0. Default 0.2 m (eq. (24)).
      frequency_hz: f (Hz), > 0. Default 3 Hz (eq. (24): sin(6π t)).
      phase_rad: φ (rad).
    """

    amplitude_m: float = PAPER_SINE_AMPLITUDE_M
    frequency_hz: float = PAPER_SINE_FREQUENCY_HZ
    phase_rad: float = 0.0
    _omega_rad_per_s: float = dataclasses.field(init=False, repr=False, compare=False)

    type_name: ClassVar[str] = "sine"

    def __post_init__(self) -> None:
        owner = type(self).__name__
        set_derived(self, "amplitude_m", nonnegative(owner, "amplitude_m", self.amplitude_m))
        set_derived(self, "frequency_hz", positive(owner, "frequency_hz", self.frequency_hz))
        set_derived(self, "phase_rad", finite(owner, "phase_rad", self.phase_rad))
        check_road_ranges(self, ("amplitude_m", "frequency_hz", "phase_rad"))
        set_derived(self, "_omega_rad_per_s", TWO_PI * self.frequency_hz)

    def compiled_row(self, time_range_s: tuple[float, float]) -> RoadRow:
        return RoadRow(KIND_SINE, (self.amplitude_m, self._omega_rad_per_s, self.phase_rad,
                                   self.amplitude_m * self._omega_rad_per_s))  # fmt: skip

@dataclasses.dataclass(frozen=True)
class SmoothStepRoad(Road):
    """A step of height H smoothed by the quintic smootherstep over [t0, t0 + T].

    With s = clip((t - t0) / T, 0, 1):
    z_r(t) = H (10 s³ - 15 s⁴ + 6 s⁵),  ż_r(t) = (H / T) 30 s² (1 - s)².

    z_r, ż_r and z̈_r are continuous (C2); the third derivative jumps at the breakpoints
    t0 and t0 + T. With T = 0 the road is a true step, z_r = H for t >= t0, and ż_r = 0
    everywhere (the impulse at t0 is not represented); the only breakpoint is t0.

    Attributes
    ----------
      height_m: step height H (m); negative for a step down.
      start_s: time t0 (s) at which the rise starts.
      rise_time_s: rise time T (s), >= 0.
    """

    height_m: float
    start_s: float
    rise_time_s: float
    _end_s: float = dataclasses.field(init=False, repr=False, compare=False)

    type_name: ClassVar[str] = "step"

    def __post_init__(self) -> None:
        owner = type(self).__name__
        set_derived(self, "height_m", finite(owner, "height_m", self.height_m))
        set_derived(self, "start_s", finite(owner, "start_s", self.start_s))
        set_derived(self, "rise_time_s", nonnegative(owner, "rise_time_s", self.rise_time_s))
        check_road_ranges(self, ("height_m", "start_s", "rise_time_s"))
        set_derived(self, "_end_s", self.start_s + self.rise_time_s)

    @property
    def breakpoints_s(self) -> tuple[float, ...]:
        if self.rise_time_s == 0.0:
            return (self.start_s,)
        return (self.start_s, self._end_s)

    def compiled_row(self, time_range_s: tuple[float, float]) -> RoadRow:
        return RoadRow(KIND_STEP, (self.height_m, self.start_s, self._end_s, self.rise_time_s))

"""A measured road profile: a table of distance and height driven at constant speed.

Interpolant (issue 19): by default ``"pchip"``, the monotone piecewise cubic of Fritsch &
Carlson (1980) as scipy's `PchipInterpolator` computes its node slopes, with the slopes
at the first and last point set to zero. On every interval it stays between the two
samples it joins (a zero end slope keeps that property), so a measured profile never
shows a bump or a dip it does not have: a sharp -30 mm pothole stays within [-30, 0] mm,
where the C2 spline rings to -33.0 ... +3.2 mm. It is C1: z_r and ż_r are continuous, z̈_r
jumps at the knots. ``"spline"`` is the clamped C2 cubic spline (scipy's
``CubicSpline(bc_type="clamped")``), a smoothing choice the user asks for by name. Both are
piecewise cubics with the same coefficient layout, so the compiled road kernel evaluates
either with the same code (`qcar_mj.inputs.road_kernel.KIND_CSV`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import os
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from scipy.interpolate import CubicHermiteSpline, CubicSpline, PchipInterpolator

from qcar_mj.checks import positive
from qcar_mj.errors import InputError
from qcar_mj.inputs.files import MAX_CSV_BYTES, read_text, shown
from qcar_mj.inputs.road_kernel import KIND_CSV, RoadRow
from qcar_mj.inputs.roads import Road, set_derived

__all__ = [
    "INTERPOLATIONS",
    "INTERPOLATION_PCHIP",
    "INTERPOLATION_SPLINE",
    "MAX_CSV_ROWS",
    "MAX_DISTANCE_M",
    "MAX_HEIGHT_M",
    "MEASURED_MIN_ROWS",
    "MIN_KNOT_STEP_S",
    "MeasuredRoad",
]

#: A measured table needs this many rows (a cubic spline has four coefficients per piece).
MEASURED_MIN_ROWS = 4
#: Columns of a measured-profile CSV: distance (m), height (m).
_CSV_COLUMNS = 2
#: The interpolants of a measured table (module docstring); the first is the default.
INTERPOLATION_PCHIP = "pchip"
INTERPOLATION_SPLINE = "spline"
INTERPOLATIONS = (INTERPOLATION_PCHIP, INTERPOLATION_SPLINE)
#: Most lines of a CSV profile (our choice): a million rows is 50 km at 5 cm spacing.
#: Counted before anything is parsed; a table of that size was measured to read in 7 s
#: and 0.3 GB on the project's 2-core machine while other tests ran (numpy parses a
#: plain table, about 2 µs per number there; the row-by-row parser that names a bad
#: line, used only when the table is not plain, is several times slower).
MAX_CSV_ROWS = 1_000_000
#: Knots of a "pchip" profile are breakpoints only if every two are at least this far
#: apart in time (s, our choice: the bundled timestep); a finer table is stepped across.
MIN_KNOT_STEP_S = 1e-3
#: Largest |distance| of a measured profile (m, our choice): 10,000 km.
MAX_DISTANCE_M = 1e7
#: Largest |height| of a measured profile (m, our choice): a road is not 100 m high; the
#: bound keeps the interpolant's arithmetic far from overflow.
MAX_HEIGHT_M = 100.0


def _content_lines(text: str) -> list[tuple[int, str]]:
    """(line number, stripped line) of every line that is not blank or a ``#`` comment."""
    return [(n, line) for n, raw in enumerate(text.splitlines(), start=1)
            if (line := raw.strip()) and not line.startswith("#")]  # fmt: skip


def _parse_fast(text: str, columns: tuple[int, ...]) -> np.ndarray | None:
    """The table (rows, columns) of a CSV text parsed by numpy without a Python loop over
    its lines, or None for anything but a plain table (comments, blank lines, ``\\r``, a
    ragged row, a cell that is not a number, a value out of range, a distance that does
    not increase): `_parse_rows` then reads it, and finds and names a bad line."""
    body = text.strip()
    if not body or "#" in body or "\r" in body:
        return None
    first, _, rest = body.partition("\n")
    if not _all_numbers(first):
        body = rest  # the header
    raw = np.frombuffer(body.encode("utf-8"), dtype=np.uint8)  # "," and "\n" are 1 byte
    newlines = np.flatnonzero(raw == ord("\n"))
    commas_per_line = np.bincount(
        np.searchsorted(newlines, np.flatnonzero(raw == ord(","))), minlength=newlines.size + 1
    )
    width = int(commas_per_line[0]) + 1
    if width not in columns or np.any(commas_per_line != width - 1):
        return None
    try:
        values = np.fromstring(body.replace("\n", ","), dtype=float, sep=",")
    except ValueError:  # a cell that is not a number
        return None
    if values.size != commas_per_line.size * width:
        return None
    table = values.reshape(-1, width)
    bounds = np.array([MAX_DISTANCE_M] + [MAX_HEIGHT_M] * (width - 1))
    if not np.all(np.abs(table) <= bounds) or np.any(np.diff(table[:, 0]) <= 0.0):
        return None  # NaN fails the first test too
    return table


def _all_numbers(line: str) -> bool:
    try:
        [float(c) for c in line.split(",")]
    except ValueError:
        return False
    return True


def _parse_rows(file: Path, text: str, columns: tuple[int, ...]) -> np.ndarray:
    """The table of a CSV text parsed row by row, raising `InputError` at the first bad
    line (the rules of `MeasuredRoad.from_csv`)."""
    distance: list[float] = []
    heights: list[list[float]] = []
    width: int | None = None
    first_content_line = True
    expected = " or ".join(str(c) for c in columns)
    for line_no, line in _content_lines(text):
        cells = [c.strip() for c in line.split(",")]
        is_header = first_content_line
        first_content_line = False
        try:
            values = [float(c) for c in cells]
        except ValueError:
            if is_header:
                continue
            raise InputError(
                f"{shown(file)}: line {line_no}: not a number in {shown(line)!r}"
            ) from None
        if len(values) not in columns or (width is not None and len(values) != width):
            raise InputError(
                f"{shown(file)}: line {line_no}: expected {width or expected} "
                f"comma-separated columns (distance_m, height_m"
                f"{', ...' if len(columns) > 1 else ''}), got {len(values)}"
            )
        width = len(values)
        _check_cells(file, line_no, values)
        if distance and values[0] <= distance[-1]:
            raise InputError(
                f"{shown(file)}: line {line_no}: distance must be strictly increasing "
                f"({values[0]!r} after {distance[-1]!r})"
            )
        distance.append(values[0])
        heights.append(values[1:])
    if not distance:
        raise InputError(f"{shown(file)}: need at least {MEASURED_MIN_ROWS} data rows, got 0")
    return np.column_stack([distance, heights])


def _check_cells(file: Path, line_no: int, values: list[float]) -> None:
    """Every value of a CSV row finite and within its column's range, else `InputError`
    naming the file, the line, the column and the range."""
    for column, value in enumerate(values):
        name = "distance_m" if column == 0 else ("height_m" if len(values) == 2 else
                                                  ("left_m", "right_m")[column - 1])  # fmt: skip
        bound = MAX_DISTANCE_M if column == 0 else MAX_HEIGHT_M
        if not (math.isfinite(value) and abs(value) <= bound):
            raise InputError(
                f"{shown(file)}: line {line_no}: column {column + 1} ({name}) is {value!r}; "
                f"allowed: a finite number of metres in [{-bound:g}, {bound:g}]"
            )


def _interpolant(x: np.ndarray, h: np.ndarray, interpolation: str):
    """The piecewise cubic through (x, h) (m): a scipy ``PPoly`` (module docstring)."""
    if interpolation == INTERPOLATION_SPLINE:
        return CubicSpline(x, h, bc_type="clamped")
    slopes = PchipInterpolator(x, h)(x, 1)
    slopes[0] = slopes[-1] = 0.0  # held ends; a smaller slope keeps the piece monotone
    return CubicHermiteSpline(x, h, slopes)


@dataclasses.dataclass(frozen=True, eq=False)
class MeasuredRoad(Road):
    """A measured profile h(x), driven at constant speed V from distance x = 0 at t = 0.

    The wheel is at distance x = V t (m). Between the first and the last table point,
    z_r(t) = h(V t) with h the table's interpolant (``interpolation``, module docstring:
    the monotone ``"pchip"`` by default, the clamped C2 ``"spline"`` on request), and
    ż_r(t) = V h'(V t), the exact derivative of that interpolant. Before the first point
    and after the last one the end heights are held (ż_r = 0). Both interpolants have a
    zero slope at the ends, so z_r and ż_r are continuous there; z̈_r jumps, and the two
    end times x_first / V and x_last / V are the breakpoints.

    Attributes
    ----------
      distance_m: distances x_i (m), shape (n,), strictly increasing, n >= 4,
        |x_i| <= `MAX_DISTANCE_M`.
      height_m: heights h_i (m), shape (n,), |h_i| <= `MAX_HEIGHT_M`.
      speed_m_per_s: vehicle speed V (m/s), > 0.
      source: where the table came from, for provenance (``from_csv`` stores the
        absolute path of the file); or None.
      interpolation: ``"pchip"`` (default) or ``"spline"`` (`INTERPOLATIONS`).

    The arrays are stored as read-only float64 copies. Equality is identity (arrays).
    """

    distance_m: np.ndarray
    height_m: np.ndarray
    speed_m_per_s: float
    source: str | None = None
    interpolation: str = INTERPOLATION_PCHIP
    _knots_m: tuple[float, ...] = dataclasses.field(init=False, repr=False)
    _coeff_array: np.ndarray = dataclasses.field(init=False, repr=False)
    _end_heights_m: tuple[float, float] = dataclasses.field(init=False, repr=False)
    _breakpoints_s: tuple[float, ...] = dataclasses.field(init=False, repr=False)

    type_name: ClassVar[str] = "csv"

    def __post_init__(self) -> None:
        owner = type(self).__name__
        x = np.array(self.distance_m, dtype=float)
        h = np.array(self.height_m, dtype=float)
        if x.ndim != 1 or h.ndim != 1:
            raise InputError(f"{owner}: distance_m and height_m must be 1-D arrays")
        if x.shape != h.shape:
            raise InputError(
                f"{owner}: distance_m and height_m must have the same length, "
                f"got {x.size} and {h.size}"
            )
        if x.size < MEASURED_MIN_ROWS:
            raise InputError(f"{owner}: need at least {MEASURED_MIN_ROWS} points, got {x.size}")
        if self.interpolation not in INTERPOLATIONS:
            raise InputError(
                f"{owner}: interpolation must be one of {', '.join(INTERPOLATIONS)}, "
                f"got {self.interpolation!r}"
            )
        for name, arr, bound in (("distance_m", x, MAX_DISTANCE_M), ("height_m", h, MAX_HEIGHT_M)):
            if not np.all(np.isfinite(arr)):
                bad = int(np.flatnonzero(~np.isfinite(arr))[0])
                raise InputError(f"{owner}: {name}[{bad}] is not finite ({float(arr[bad])!r})")
            if np.any(np.abs(arr) > bound):
                bad = int(np.flatnonzero(np.abs(arr) > bound)[0])
                raise InputError(
                    f"{owner}: {name}[{bad}] = {float(arr[bad])!r} is outside the allowed range "
                    f"[{-bound:g}, {bound:g}] m"
                )
        steps = np.diff(x)
        if np.any(steps <= 0.0):
            bad = int(np.flatnonzero(steps <= 0.0)[0]) + 1
            raise InputError(
                f"{owner}: distance_m must be strictly increasing, but "
                f"distance_m[{bad}] = {float(x[bad])!r} <= "
                f"distance_m[{bad - 1}] = {float(x[bad - 1])!r}"
            )
        set_derived(self, "speed_m_per_s", positive(owner, "speed_m_per_s", self.speed_m_per_s))
        if self.source is not None:
            set_derived(self, "source", str(self.source))
        x.setflags(write=False)
        h.setflags(write=False)
        set_derived(self, "distance_m", x)
        set_derived(self, "height_m", h)
        with np.errstate(all="ignore"):  # overflow shows as a non-finite coefficient
            piecewise = _interpolant(x, h, self.interpolation)
            # Rows of c: coefficients of dx³, dx², dx, 1 on each interval, dx = x - x_i.
            coeff_array = np.ascontiguousarray(piecewise.c, dtype=float)
        if not np.all(np.isfinite(coeff_array)):
            bad = int(np.flatnonzero(~np.all(np.isfinite(coeff_array), axis=0))[0])
            raise InputError(
                f"{owner}: the {self.interpolation} interpolant overflows between "
                f"distance_m[{bad}] = {float(x[bad])!r} and "
                f"distance_m[{bad + 1}] = {float(x[bad + 1])!r} "
                "(points too close for their height difference)"
            )
        coeff_array.setflags(write=False)
        set_derived(self, "_coeff_array", coeff_array)
        set_derived(self, "_knots_m", tuple(x.tolist()))
        set_derived(self, "_end_heights_m", (float(h[0]), float(h[-1])))
        knots = x
        if self.interpolation == INTERPOLATION_SPLINE or (
            float(np.min(np.diff(x))) < MIN_KNOT_STEP_S * self.speed_m_per_s
        ):
            knots = x[[0, -1]]
        set_derived(self, "_breakpoints_s", tuple((knots / self.speed_m_per_s).tolist()))

    @classmethod
    def from_csv(
        cls,
        path: str | os.PathLike[str],
        speed_m_per_s: float,
        interpolation: str = INTERPOLATION_PCHIP,
    ) -> MeasuredRoad:
        """Read a two-column CSV table ``distance_m,height_m`` (metres).

        One header line is allowed (a first line that is not two numbers); blank lines
        and lines starting with ``#`` are skipped. Raises ``InputError`` naming the file
        (and line) for a missing file, more than `MAX_CSV_ROWS` lines, a wrong column
        count, a non-numeric or non-finite value, a value outside its range
        (`MAX_DISTANCE_M`, `MAX_HEIGHT_M`: the message names the column and the range),
        a distance that does not strictly increase, or fewer than 4 rows.
        """
        (road,) = cls.tracks_from_csv(path, speed_m_per_s, (_CSV_COLUMNS,), interpolation)
        return road

    @classmethod
    def tracks_from_csv(
        cls,
        path: str | os.PathLike[str],
        speed_m_per_s: float,
        columns: tuple[int, ...] = (_CSV_COLUMNS, _CSV_COLUMNS + 1),
        interpolation: str = INTERPOLATION_PCHIP,
    ) -> tuple[MeasuredRoad, ...]:
        """Read ``distance_m,height_m`` (one track) or ``distance_m,left_m,right_m`` (two).

        Returns one road per height column, in column order. Rules and errors as
        `from_csv`; every row must have the same number of columns.
        """
        file = Path(path)
        text = read_text(file, "road profile file", MAX_CSV_BYTES)
        lines = text.count("\n") + 1
        if lines > MAX_CSV_ROWS:  # counted before any line is parsed
            raise InputError(
                f"{shown(file)}: {lines} lines, more than the {MAX_CSV_ROWS} a road profile "
                "file may have (rows, header and comments)"
            )
        table = _parse_fast(text, columns)
        if table is None:  # a problem somewhere: the row-by-row parser names its line
            table = _parse_rows(file, text, columns)
        distance, heights = table[:, 0], table[:, 1:]
        width = table.shape[1]
        if len(distance) < MEASURED_MIN_ROWS:
            raise InputError(
                f"{shown(file)}: need at least {MEASURED_MIN_ROWS} data rows, got {len(distance)}"
            )
        try:
            return tuple(
                cls(distance, heights[:, j], speed_m_per_s,
                    source=str(file.absolute()) + ("" if width == 2 else f"#column{j + 2}"),
                    interpolation=interpolation)
                for j in range(heights.shape[1])
            )  # fmt: skip
        except ValueError as exc:
            raise InputError(f"{shown(file)}: {exc}") from None

    @property
    def breakpoints_s(self) -> tuple[float, ...]:
        """The end times x_first / V, x_last / V (s) and, for ``"pchip"``, every knot's
        time too: z̈_r jumps there, and the single-run stepper ends a step at each
        breakpoint (as at a damper kink), which keeps RK4's order (module docstring).
        Not where two knots are less than `MIN_KNOT_STEP_S` apart in time: such a table
        is finer than the steps, which then step across its knots."""
        return self._breakpoints_s

    def compiled_row(self, time_range_s: tuple[float, float]) -> RoadRow:
        knots = np.asarray(self._knots_m, dtype=float)
        data = np.concatenate([knots, self._coeff_array.reshape(-1)])
        first, last = self._end_heights_m
        return RoadRow(KIND_CSV, (self.speed_m_per_s, first, last), data, knots.size)

    def describe(self) -> dict[str, Any]:
        """Provenance: path, speed, table size and range, and the table's SHA-256.

        ``table_sha256`` is the SHA-256 of the float64 little-endian bytes of
        ``distance_m`` followed by those of ``height_m``. (Not a ``[road]`` table: the
        provenance keys are not accepted by :func:`road_from_config`.)
        """
        digest = hashlib.sha256()
        digest.update(self.distance_m.astype("<f8").tobytes())
        digest.update(self.height_m.astype("<f8").tobytes())
        return {
            "type": self.type_name,
            "path": self.source,
            "speed_m_per_s": self.speed_m_per_s,
            "n_points": int(self.distance_m.size),
            "distance_first_m": float(self.distance_m[0]),
            "distance_last_m": float(self.distance_m[-1]),
            "table_sha256": digest.hexdigest(),
        }

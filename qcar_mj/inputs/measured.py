"""A measured road profile: a table of distance and height driven at constant speed."""

from __future__ import annotations

import dataclasses
import hashlib
import math
import os
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from scipy.interpolate import CubicSpline

from qcar_mj.checks import positive
from qcar_mj.errors import InputError
from qcar_mj.inputs.files import MAX_CSV_BYTES, read_text
from qcar_mj.inputs.road_kernel import KIND_CSV, RoadRow
from qcar_mj.inputs.roads import Road, set_derived

__all__ = ["MEASURED_MIN_ROWS", "MeasuredRoad"]

#: A measured table needs this many rows (a cubic spline has four coefficients per piece).
MEASURED_MIN_ROWS = 4
#: Columns of a measured-profile CSV: distance (m), height (m).
_CSV_COLUMNS = 2



@dataclasses.dataclass(frozen=True, eq=False)
class MeasuredRoad(Road):
    """A measured profile h(x), driven at constant speed V from distance x = 0 at t = 0.

    The wheel is at distance x = V t (m). Between the first and the last table point,
    z_r(t) = h(V t) with h the clamped C2 cubic spline through the points (first
    derivative zero at both ends, ``scipy.interpolate.CubicSpline(bc_type="clamped")``),
    and ż_r(t) = V h'(V t), the exact derivative of that interpolant. Before the first
    point and after the last one the end heights are held (ż_r = 0). With the clamped
    ends z_r and ż_r are continuous there; z̈_r jumps, and the two end times
    x_first / V and x_last / V are the breakpoints.

    Attributes
    ----------
      distance_m: distances x_i (m), shape (n,), strictly increasing, n >= 4.
      height_m: heights h_i (m), shape (n,).
      speed_m_per_s: vehicle speed V (m/s), > 0.
      source: where the table came from, for provenance (``from_csv`` stores the
        absolute path of the file); or None.

    The arrays are stored as read-only float64 copies. Equality is identity (arrays).
    """

    distance_m: np.ndarray
    height_m: np.ndarray
    speed_m_per_s: float
    source: str | None = None
    _knots_m: tuple[float, ...] = dataclasses.field(init=False, repr=False)
    _coeff_array: np.ndarray = dataclasses.field(init=False, repr=False)
    _end_heights_m: tuple[float, float] = dataclasses.field(init=False, repr=False)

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
        for name, arr in (("distance_m", x), ("height_m", h)):
            if not np.all(np.isfinite(arr)):
                bad = int(np.flatnonzero(~np.isfinite(arr))[0])
                raise InputError(f"{owner}: {name}[{bad}] is not finite ({arr[bad]!r})")
        steps = np.diff(x)
        if np.any(steps <= 0.0):
            bad = int(np.flatnonzero(steps <= 0.0)[0]) + 1
            raise InputError(
                f"{owner}: distance_m must be strictly increasing, but "
                f"distance_m[{bad}] = {x[bad]!r} <= distance_m[{bad - 1}] = {x[bad - 1]!r}"
            )
        set_derived(self, "speed_m_per_s", positive(owner, "speed_m_per_s", self.speed_m_per_s))
        if self.source is not None:
            set_derived(self, "source", str(self.source))
        x.setflags(write=False)
        h.setflags(write=False)
        set_derived(self, "distance_m", x)
        set_derived(self, "height_m", h)
        spline = CubicSpline(x, h, bc_type="clamped")
        # Rows of c: coefficients of dx³, dx², dx, 1 on each interval, dx = x - x_i.
        coeff_array = np.ascontiguousarray(spline.c, dtype=float)
        coeff_array.setflags(write=False)
        set_derived(self, "_coeff_array", coeff_array)
        set_derived(self, "_knots_m", tuple(x.tolist()))
        set_derived(self, "_end_heights_m", (float(h[0]), float(h[-1])))

    @classmethod
    def from_csv(cls, path: str | os.PathLike[str], speed_m_per_s: float) -> MeasuredRoad:
        """Read a two-column CSV table ``distance_m,height_m`` (metres).

        One header line is allowed (a first line that is not two numbers); blank lines
        and lines starting with ``#`` are skipped. Raises ``InputError`` naming the file
        (and line) for a missing file, a wrong column count, a non-numeric or non-finite
        value, a distance that does not strictly increase, or fewer than 4 rows.
        """
        (road,) = cls.tracks_from_csv(path, speed_m_per_s, columns=(_CSV_COLUMNS,))
        return road

    @classmethod
    def tracks_from_csv(
        cls,
        path: str | os.PathLike[str],
        speed_m_per_s: float,
        columns: tuple[int, ...] = (_CSV_COLUMNS, _CSV_COLUMNS + 1),
    ) -> tuple[MeasuredRoad, ...]:
        """Read ``distance_m,height_m`` (one track) or ``distance_m,left_m,right_m`` (two).

        Returns one road per height column, in column order. Rules and errors as
        `from_csv`; every row must have the same number of columns.
        """
        file = Path(path)
        text = read_text(file, "road profile file", MAX_CSV_BYTES)
        distance: list[float] = []
        heights: list[list[float]] = []
        width: int | None = None
        first_content_line = True
        expected = " or ".join(str(c) for c in columns)
        for line_no, raw in enumerate(text.splitlines(), start=1):
            line = raw.strip()
            if not line or line.startswith("#"):
                continue
            cells = [c.strip() for c in line.split(",")]
            is_header = first_content_line
            first_content_line = False
            try:
                values = [float(c) for c in cells]
            except ValueError:
                if is_header:
                    continue
                raise InputError(f"{file}: line {line_no}: not a number in {line!r}") from None
            if len(values) not in columns or (width is not None and len(values) != width):
                raise InputError(
                    f"{file}: line {line_no}: expected {width or expected} comma-separated "
                    f"columns (distance_m, height_m{', ...' if len(columns) > 1 else ''}), "
                    f"got {len(values)}"
                )
            width = len(values)
            if not all(math.isfinite(v) for v in values):
                raise InputError(f"{file}: line {line_no}: non-finite value (NaN or inf)")
            if distance and values[0] <= distance[-1]:
                raise InputError(
                    f"{file}: line {line_no}: distance must be strictly increasing "
                    f"({values[0]!r} after {distance[-1]!r})"
                )
            distance.append(values[0])
            heights.append(values[1:])
        if len(distance) < MEASURED_MIN_ROWS:
            raise InputError(
                f"{file}: need at least {MEASURED_MIN_ROWS} data rows, got {len(distance)}"
            )
        try:
            return tuple(
                cls(distance, [row[j] for row in heights], speed_m_per_s,
                    source=str(file.absolute()) + ("" if width == 2 else f"#column{j + 2}"))
                for j in range(len(heights[0]))
            )  # fmt: skip
        except ValueError as exc:
            raise InputError(f"{file}: {exc}") from None

    @property
    def breakpoints_s(self) -> tuple[float, ...]:
        return (
            self._knots_m[0] / self.speed_m_per_s,
            self._knots_m[-1] / self.speed_m_per_s,
        )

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

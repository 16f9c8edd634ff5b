"""Road evaluation, compiled once: a table of road rows and `evaluate`.

Every path evaluates a road through this module: a road's own ``__call__`` and
``profile`` (`qcar_mj.inputs.roads`), the MuJoCo passive callback at every integrator
stage, the single-run driver at every control instant, the stepper's tyre events and the
batch engine. A road is one row of a `RoadTable`: a kind code, a time lag (a trailing
axle's `qcar_mj.inputs.tracks.ShiftedRoad`), up to eight parameters and, for the
table-driven kinds, a slice of one shared array ``heap``:

=================  ==========================================================  ========
kind               parameters (floats[1:])                                     heap
=================  ==========================================================  ========
``KIND_FLAT``      —                                                           —
``KIND_BUMP``      start t0 (s), end (s), ω = 2π V / L (rad/s), H / 2 (m)      —
``KIND_SINE``      A (m), ω (rad/s), φ (rad), A ω (m/s)                        —
``KIND_STEP``      H (m), start (s), end (s), rise time T (s)                  —
``KIND_CSV``       V (m/s), first height (m), last height (m)                  knots, then the
                                                                               spline's c3, c2,
                                                                               c1, c0 per piece
``KIND_ISO_TABLE`` V (m/s), fade-in (s), first node's index m0, spacing Δx (m) heights, then
                                                                               slopes at nodes
                                                                               m0 … m0 + n - 1
``KIND_PYTHON``    — (ints[3]: the address of a `PythonFunction`)              —
=================  ==========================================================  ========

The arithmetic of each kind is the road's definition (the formulas in the road classes'
docstrings); ``KIND_PYTHON`` calls a road written in Python through its C function
pointer (`qcar_mj.inputs.python_functions`, the one documented way Python enters the
compiled paths).

An ISO table's node m lies at distance m Δx and the interval of a distance x is found
from x / Δx alone (not from the table's first node), so two tables of one road covering
different spans give the same values bit for bit where both are defined; outside its
span a table gives NaN (`qcar_mj.inputs.iso8608` for the error bound).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from typing import NamedTuple, Protocol

import numba
import numpy as np

from qcar_mj import numba_cache  # noqa: F401  (numba's cache locator, before any @njit)
from qcar_mj.inputs.python_functions import PythonErrors, PythonFunction, call_python
from qcar_mj.inputs.search import bisect_right

__all__ = [
    "KIND_BUMP",
    "KIND_CSV",
    "KIND_FLAT",
    "KIND_ISO_TABLE",
    "KIND_PYTHON",
    "KIND_SINE",
    "KIND_STEP",
    "ROAD_FLOAT_WIDTH",
    "ROAD_INT_WIDTH",
    "RoadRow",
    "RoadTable",
    "Roads",
    "TabulatedRoad",
    "evaluate",
    "evaluate_all",
    "evaluate_shared",
    "evaluate_times",
    "road_rows",
    "run_span_s",
    "smootherstep",
    "smootherstep_times",
]

#: Kind codes of a road row.
KIND_FLAT, KIND_BUMP, KIND_SINE, KIND_STEP, KIND_CSV, KIND_ISO_TABLE, KIND_PYTHON = range(7)
#: Columns of the integer part of a row: kind, heap offset, heap length (nodes), the
#: address of a Python road's C function (0 for the compiled kinds).
ROAD_INT_WIDTH = 4
#: Columns of the float part of a row: lag (s), then up to 8 parameters.
ROAD_FLOAT_WIDTH = 9


class RoadTable(NamedTuple):
    """Rows of roads for compiled code (module docstring).

    Attributes
    ----------
    ints
        (R, `ROAD_INT_WIDTH`) int64: kind, offset into ``heap``, node count, address.
    floats
        (R, `ROAD_FLOAT_WIDTH`) float64: lag (s) and the kind's parameters.
    heap
        float64 data of the table-driven roads.
    """

    ints: np.ndarray
    floats: np.ndarray
    heap: np.ndarray


@dataclasses.dataclass(frozen=True)
class RoadRow:
    """One road as a row: its kind, parameters (floats[1:]), heap data and lag (s).

    ``count`` is the number of nodes the kind reads from ``data`` (knots of a measured
    road, nodes of an ISO table); ``python`` is, for ``KIND_PYTHON``, the road's scalar
    function t -> (z_r m, ż_r m/s).
    """

    kind: int
    params: tuple[float, ...] = ()
    data: np.ndarray | None = None
    count: int = 0
    lag_s: float = 0.0
    python: Callable[[float], tuple[float, float]] | None = None


class TabulatedRoad(Protocol):
    """What `road_rows` asks of a road: its row (`qcar_mj.inputs.roads.Road.table_row`)."""

    def table_row(self, time_range_s: tuple[float, float]) -> RoadRow: ...


@dataclasses.dataclass(frozen=True, eq=False)
class Roads:
    """A `RoadTable` with the Python functions its ``KIND_PYTHON`` rows call (kept alive
    with it) and the errors they raised (`qcar_mj.inputs.python_functions.PythonErrors`)."""

    table: RoadTable
    functions: tuple[PythonFunction, ...]
    errors: PythonErrors

    def __len__(self) -> int:
        return self.table.ints.shape[0]

    @property
    def has_python(self) -> bool:
        """Some row calls a road written in Python."""
        return bool(self.functions)


def _python_scalar(road: Callable[[float], tuple[float, float]]) -> Callable[[float, int], float]:
    """``road`` as f(t, which): which 0 the height, 1 the rate; one call of ``road`` per t."""
    last: list = [math.nan, 0.0, 0.0]

    def value(t: float, which: int) -> float:
        if t != last[0]:
            z, zd = road(t)
            last[:] = [t, float(z), float(zd)]
        return last[1 + which]

    return value


def road_rows(
    roads: Sequence[TabulatedRoad],
    time_range_s: tuple[float, float] = (0.0, 0.0),
    *,
    errors: PythonErrors | None = None,
) -> Roads:
    """The rows of ``roads`` (one per road, in order; module docstring).

    Parameters
    ----------
    roads
        the roads, e.g. the distinct roads under a vehicle's corners.
    time_range_s
        (first, last) time (s) at which any road is evaluated: a table of an
        ISO 8608 road covers the distance driven in it (`run_span_s`).
    errors
        where exceptions of Python roads are recorded (a new one by default).
    """
    errors = errors if errors is not None else PythonErrors()
    ints = np.zeros((len(roads), ROAD_INT_WIDTH), dtype=np.int64)
    floats = np.zeros((len(roads), ROAD_FLOAT_WIDTH))
    heap: list[np.ndarray] = []
    size = 0
    functions = []
    for i, road in enumerate(roads):
        row = road.table_row(time_range_s)
        ints[i, 0] = row.kind
        floats[i, 0] = row.lag_s
        floats[i, 1 : 1 + len(row.params)] = row.params
        if row.data is not None:
            ints[i, 1], ints[i, 2] = size, row.count
            flat = np.ascontiguousarray(row.data, dtype=float).reshape(-1)
            heap.append(flat)
            size += flat.size
        if row.kind == KIND_PYTHON:
            function = PythonFunction(_python_scalar(row.python), errors)
            functions.append(function)
            ints[i, 3] = function.address
    data = np.concatenate(heap) if heap else np.zeros(1)
    table = RoadTable(ints, floats, np.ascontiguousarray(data))
    return Roads(table, tuple(functions), errors)


def run_span_s(duration_s: float, control_period_s: float) -> tuple[float, float]:
    """The times (s) a run's roads are tabulated for: [-T_c, duration + T_c], one control
    period T_c (s) beyond each end of the run (single runs and batches alike)."""
    return -control_period_s, duration_s + control_period_s


# smootherstep is called, not inlined (numba's inline="always"): only a step road uses it,
# and a copy in each of evaluate's callers was compiled again (README, Speed)
@numba.njit(cache=True)
def smootherstep(s: float) -> tuple[float, float]:
    """Quintic smootherstep S(s) = 10 s³ - 15 s⁴ + 6 s⁵ and dS/ds = 30 s² (1 - s)²."""
    s2 = s * s
    return s2 * s * (10.0 + s * (-15.0 + 6.0 * s)), 30.0 * s2 * (1.0 - s) * (1.0 - s)


@numba.njit(cache=True)
def smootherstep_times(s: np.ndarray, value: np.ndarray, slope: np.ndarray) -> None:
    """`smootherstep` of every element of ``s`` (n,) into ``value`` and ``slope`` (n,)."""
    for i in range(s.size):
        value[i], slope[i] = smootherstep(s[i])


@numba.njit(cache=True, inline="always")
def evaluate(t_s: float, r: int, table: RoadTable) -> tuple[float, float]:
    """(z_r in m, ż_r in m/s) of row ``r`` at ``t_s`` (s) (module docstring)."""
    kind = table.ints[r, 0]
    p = table.floats[r]
    heap = table.heap
    t = t_s - p[0]
    if kind == KIND_FLAT:
        return 0.0, 0.0
    if kind == KIND_BUMP:
        start, end, omega, half_h = p[1], p[2], p[3], p[4]
        if t < start or t > end:
            return 0.0, 0.0
        phase = omega * (t - start)
        return half_h * (1.0 - math.cos(phase)), half_h * omega * math.sin(phase)
    if kind == KIND_SINE:
        phase = p[2] * t + p[3]
        return p[1] * math.sin(phase), p[4] * math.cos(phase)
    if kind == KIND_STEP:
        height, start, end, rise = p[1], p[2], p[3], p[4]
        if t < start:
            return 0.0, 0.0
        if t >= end:
            return height, 0.0
        value, slope = smootherstep((t - start) / rise)
        return height * value, height * slope / rise
    if kind == KIND_PYTHON:
        address = table.ints[r, 3]
        return call_python(address, t, 0), call_python(address, t, 1)
    offset, count = table.ints[r, 1], table.ints[r, 2]
    if kind == KIND_CSV:
        speed = p[1]
        x = speed * t
        if x <= heap[offset]:
            return p[2], 0.0
        if x >= heap[offset + count - 1]:
            return p[3], 0.0
        i = bisect_right(heap, offset, offset + count, x) - offset - 1
        pieces = count - 1
        base = offset + count
        c3 = heap[base + i]
        c2 = heap[base + pieces + i]
        c1 = heap[base + 2 * pieces + i]
        c0 = heap[base + 3 * pieces + i]
        dx = x - heap[offset + i]
        z = ((c3 * dx + c2) * dx + c1) * dx + c0
        dz_dx = (3.0 * c3 * dx + 2.0 * c2) * dx + c1
        return z, speed * dz_dx
    # KIND_ISO_TABLE: cubic Hermite interpolation of heights and slopes at the nodes
    speed, fade, first, spacing = p[1], p[2], p[3], p[4]
    if fade > 0.0 and t <= 0.0:
        return 0.0, 0.0
    g = speed * t / spacing
    k = math.floor(g)
    s = g - k
    i = int(k - first)
    if i < 0 or i > count - 2:
        return math.nan, math.nan
    z0, z1 = heap[offset + i], heap[offset + i + 1]
    m0, m1 = heap[offset + count + i] * spacing, heap[offset + count + i + 1] * spacing
    s2 = s * s
    s3 = s2 * s
    z = (2.0 * s3 - 3.0 * s2 + 1.0) * z0 + (s3 - 2.0 * s2 + s) * m0 + (
        -2.0 * s3 + 3.0 * s2
    ) * z1 + (s3 - s2) * m1
    dz_ds = (6.0 * s2 - 6.0 * s) * z0 + (3.0 * s2 - 4.0 * s + 1.0) * m0 + (
        -6.0 * s2 + 6.0 * s
    ) * z1 + (3.0 * s2 - 2.0 * s) * m1
    zd = speed * dz_ds / spacing
    if fade > 0.0 and t < fade:
        w, dw_ds = smootherstep(t / fade)
        return w * z, dw_ds / fade * z + w * zd
    return z, zd


@numba.njit(cache=True)
def evaluate_all(t_s: float, table: RoadTable, out: np.ndarray) -> None:
    """(z_r, ż_r) of every row at ``t_s`` into ``out`` (R, 2) (m, m/s)."""
    for r in range(table.ints.shape[0]):
        z, zd = evaluate(t_s, r, table)
        out[r, 0] = z
        out[r, 1] = zd


@numba.njit(cache=True, inline="always")
def evaluate_shared(t_s: float, r: int, table: RoadTable, out: np.ndarray) -> tuple[float, float]:
    """`evaluate` of row ``r`` through `evaluate_all` (every row into ``out`` (R, 2)), for
    callers off the per-stage path: the drivers have compiled `evaluate_all` already, and
    each inlined `evaluate` was the road kernel compiled once more (0.8 s of a first run)."""
    evaluate_all(t_s, table, out)
    return out[r, 0], out[r, 1]


@numba.njit(cache=True)
def evaluate_times(times_s: np.ndarray, r: int, table: RoadTable,
                   z: np.ndarray, zd: np.ndarray) -> None:  # fmt: skip
    """(z_r, ż_r) of row ``r`` at every time of ``times_s`` (n,) into ``z``, ``zd`` (n,)
    (`evaluate_shared`; `Road.profile`'s tables have one row)."""
    out = np.empty((table.ints.shape[0], 2))
    for i in range(times_s.size):
        z[i], zd[i] = evaluate_shared(times_s[i], r, table, out)

"""Roads as arrays for compiled code: one row of numbers per road, and the ISO 8608 table.

The compiled plant (`qcar_mj.vehicle.compiled`) evaluates the road under every corner at
every integrator stage without calling Python. `road_rows` turns `Road` objects into rows
of a table (`RoadTable`): a kind code, a time lag (a trailing axle's `ShiftedRoad`) and
the road's parameters, plus one shared array (``heap``) for the data of table-driven
roads. `evaluate` (numba) gives (z_r, ż_r) of one row at one time.

Exactness. For the flat, bump, sine, step and measured (CSV) roads, `evaluate` performs
the same floating-point operations in the same order as the road's own ``__call__``, so
the compiled plant sees the very same numbers (tests check it bit for bit). The ISO 8608
road is the exception: its sum of ``n_components`` sinusoids (1000 by default, about
20-30 µs per evaluation) is replaced by a **table** (`iso_table`): the sum on a uniform
distance grid of at most `ISO_TABLE_MAX_SPACING_M`, computed exactly (to rounding) by an
inverse FFT of the component amplitudes and phases, with its exact slope dz/dx from a
second inverse FFT, and cubic Hermite interpolation between the nodes. Hermite
interpolation of a band-limited signal errs by about (k Δx)^4 / 384 of each component's
amplitude (k its wavenumber); on the default band and grid this is below 1e-9 m (tests
measure it against the exact sum). Only the batch engine uses the table: the exact
single-car path keeps the sum.

Any other road type (a user's `Road` subclass) has no row: `road_rows` raises
`UnsupportedRoadError` naming it, and callers fall back to Python or refuse the run.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numba
import numpy as np

from qcar_mj.errors import InputError
from qcar_mj.inputs.iso8608 import IsoRoad
from qcar_mj.inputs.measured import MeasuredRoad
from qcar_mj.inputs.roads import BumpRoad, FlatRoad, Road, SineRoad, SmoothStepRoad
from qcar_mj.inputs.tracks import ShiftedRoad

__all__ = [
    "ISO_TABLE_MAX_SPACING_M",
    "KIND_BUMP",
    "KIND_CSV",
    "KIND_FLAT",
    "KIND_ISO_TABLE",
    "KIND_SINE",
    "KIND_STEP",
    "RoadTable",
    "UnsupportedRoadError",
    "check_compilable",
    "evaluate",
    "iso_table",
    "road_rows",
]

#: Kind codes of a road row.
KIND_FLAT, KIND_BUMP, KIND_SINE, KIND_STEP, KIND_CSV, KIND_ISO_TABLE = range(6)
#: Columns of the integer part of a row: kind, heap offset, heap length (nodes).
ROAD_INT_WIDTH = 3
#: Columns of the float part of a row: lag (s), then up to 8 parameters.
ROAD_FLOAT_WIDTH = 9
#: The ISO table's largest node spacing (m): our choice, a 5 mm grid as the issue measured;
#: with cubic Hermite interpolation the error stays below 1e-9 m on the default band.
ISO_TABLE_MAX_SPACING_M = 0.005
#: Extra nodes kept beyond each end of the distance range an ISO table must cover.
ISO_TABLE_MARGIN_NODES = 4


class UnsupportedRoadError(InputError):
    """A road type the compiled plant cannot evaluate."""


@dataclasses.dataclass(frozen=True, eq=False)
class RoadTable:
    """Rows of roads for compiled code (module docstring).

    Attributes:
        ints: (R, `ROAD_INT_WIDTH`) int64: kind, offset into ``heap``, node count.
        floats: (R, `ROAD_FLOAT_WIDTH`) float64: lag (s) and the kind's parameters.
        heap: float64 data of the table-driven roads (CSV knots and coefficients, ISO
            nodes).
    """

    ints: np.ndarray
    floats: np.ndarray
    heap: np.ndarray

    def __len__(self) -> int:
        return self.ints.shape[0]


def _iso_coefficients(road: IsoRoad) -> tuple[np.ndarray, float, float]:
    """Complex amplitudes c_j = A_j e^{i φ_j}, the bin width Δn and the first frequency."""
    n = road.spatial_frequencies_cycles_per_m
    dn = (road.n_max_cycles_per_m - road.n_min_cycles_per_m) / road.n_components
    return road.amplitudes_m * np.exp(1j * road.phases_rad), dn, float(n[0])


def iso_table(road: IsoRoad, x_min_m: float, x_max_m: float) -> tuple[float, float, np.ndarray]:
    """Heights and slopes of an ISO 8608 road on a uniform distance grid covering a range.

    With n_j = n_0 + j Δn, z(x) = Re[e^{i 2π n_0 x} S(x)], S(x) = Σ c_j e^{i 2π j Δn x}
    periodic in x with period P = 1/Δn. On the grid x_m = m P / M (M a power of two, at
    least the number of components and fine enough for `ISO_TABLE_MAX_SPACING_M`),
    S(x_m) = M ifft(c)_m and S'(x_m) = M ifft(i 2π j Δn c_j)_m exactly (to rounding), and
    z, dz/dx follow at every node m of the range (S taken at m mod M).

    Returns:
        (x0_m, dx_m, nodes): the first node's distance (m), the spacing (m) and an array
        (2, n) of heights z (m) and slopes dz/dx (m/m) at the nodes.
    """
    c, dn, n0 = _iso_coefficients(road)
    period_m = 1.0 / dn
    size = 1
    while size < road.n_components or period_m / size > ISO_TABLE_MAX_SPACING_M:
        size *= 2
    dx = period_m / size
    padded = np.zeros(size, dtype=complex)
    padded[: c.size] = c
    s = np.fft.ifft(padded) * size
    j = np.arange(c.size)
    padded_slope = np.zeros(size, dtype=complex)
    padded_slope[: c.size] = 2j * math.pi * j * dn * c
    s_slope = np.fft.ifft(padded_slope) * size
    first = math.floor(x_min_m / dx) - ISO_TABLE_MARGIN_NODES
    last = math.ceil(x_max_m / dx) + ISO_TABLE_MARGIN_NODES
    m = np.arange(first, last + 1)
    x = m * dx
    # e^{i 2π n0 x} with the phase reduced exactly in cycles before the 2π.
    cycles = np.mod(n0 * dx * m.astype(float), 1.0)
    carrier = np.exp(2j * math.pi * cycles)
    index = np.mod(m, size)
    height = (carrier * s[index]).real
    slope = (carrier * (2j * math.pi * n0 * s[index] + s_slope[index])).real
    return float(x[0]), dx, np.vstack([height, slope])


def _base_row(road: Road, heap: list[np.ndarray], heap_size: list[int],
              time_range_s: tuple[float, float]) -> tuple[list[int], list[float]]:  # fmt: skip
    """(ints without lag, parameters) of a road that is not shifted."""
    if isinstance(road, FlatRoad):
        return [KIND_FLAT, 0, 0], []
    if isinstance(road, BumpRoad):
        return [KIND_BUMP, 0, 0], [
            road.start_s, road._end_s, road._omega_rad_per_s, 0.5 * road.height_m,
        ]  # fmt: skip
    if isinstance(road, SineRoad):
        return [KIND_SINE, 0, 0], [
            road.amplitude_m, road._omega_rad_per_s, road.phase_rad,
            road.amplitude_m * road._omega_rad_per_s,
        ]  # fmt: skip
    if isinstance(road, SmoothStepRoad):
        return [KIND_STEP, 0, 0], [
            road.height_m, road.start_s, road._end_s, road.rise_time_s,
        ]  # fmt: skip
    if isinstance(road, MeasuredRoad):
        knots = np.asarray(road._knots_m, dtype=float)
        data = np.concatenate([knots, road._coeff_array.reshape(-1)])
        offset = heap_size[0]
        heap.append(data)
        heap_size[0] += data.size
        first, last = road._end_heights_m
        return [KIND_CSV, offset, knots.size], [road.speed_m_per_s, first, last]
    if isinstance(road, IsoRoad):
        t_lo, t_hi = time_range_s
        v = road.speed_m_per_s
        x0, dx, nodes = iso_table(road, min(0.0, v * t_lo), max(0.0, v * t_hi))
        offset = heap_size[0]
        heap.append(nodes.reshape(-1))
        heap_size[0] += nodes.size
        return [KIND_ISO_TABLE, offset, nodes.shape[1]], [v, road.fade_in_s, x0, dx]
    raise UnsupportedRoadError(
        f"road type '{getattr(road, 'type_name', type(road).__name__)}' has no compiled "
        "form (supported: flat, bump, sine, step, csv, iso8608)"
    )


def check_compilable(roads: Sequence[Road]) -> None:
    """Raise `UnsupportedRoadError` for a road `road_rows` cannot tabulate (cheap: no
    tables are built)."""
    supported = (FlatRoad, BumpRoad, SineRoad, SmoothStepRoad, MeasuredRoad, IsoRoad)
    for road in roads:
        base = road.road if isinstance(road, ShiftedRoad) else road
        if isinstance(base, ShiftedRoad) or not isinstance(base, supported):
            raise UnsupportedRoadError(
                f"road type '{getattr(base, 'type_name', type(base).__name__)}' has no compiled "
                "form (supported: flat, bump, sine, step, csv, iso8608)"
            )


def road_rows(
    roads: Sequence[Road],
    time_range_s: tuple[float, float] = (0.0, 0.0),
    *,
    allow_iso_table: bool = True,
) -> RoadTable:
    """The rows of ``roads`` (one per road, in order; a `ShiftedRoad` keeps its lag).

    Args:
        roads: the roads, e.g. the distinct roads under a batch's corners.
        time_range_s: (first, last) time (s) at which any road is evaluated: the ISO
            tables cover the distances driven in it (a shifted road's lag included).
        allow_iso_table: False refuses ISO 8608 roads (`UnsupportedRoadError`), for
            callers that must reproduce the exact sum.

    Raises:
        UnsupportedRoadError: a road without a compiled form.
    """
    ints = np.zeros((len(roads), ROAD_INT_WIDTH), dtype=np.int64)
    floats = np.zeros((len(roads), ROAD_FLOAT_WIDTH))
    heap: list[np.ndarray] = []
    heap_size = [0]
    for i, road in enumerate(roads):
        lag, base = 0.0, road
        if isinstance(road, ShiftedRoad):
            lag, base = road.lag_s, road.road
            if isinstance(base, ShiftedRoad):  # lags applied one after the other round
                raise UnsupportedRoadError("a road shifted twice has no compiled form")
        if isinstance(base, IsoRoad) and not allow_iso_table:
            raise UnsupportedRoadError(
                "the ISO 8608 road's exact sum of sinusoids has no compiled form "
                "(only its table, which the exact single-car path does not use)"
            )
        t_lo, t_hi = time_range_s
        row, params = _base_row(base, heap, heap_size, (t_lo - lag, t_hi - lag))
        ints[i] = row
        floats[i, 0] = lag
        floats[i, 1 : 1 + len(params)] = params
    data = np.concatenate(heap) if heap else np.zeros(1)
    return RoadTable(ints, floats, np.ascontiguousarray(data))


@numba.njit(cache=True, inline="always")
def _smootherstep(s: float) -> tuple[float, float]:
    s2 = s * s
    return s2 * s * (10.0 + s * (-15.0 + 6.0 * s)), 30.0 * s2 * (1.0 - s) * (1.0 - s)


@numba.njit(cache=True)
def evaluate(
    t_s: float, kind: int, offset: int, count: int, p: np.ndarray, heap: np.ndarray
) -> tuple[float, float]:
    """(z_r in m, ż_r in m/s) of one road row at ``t_s`` (s); ``p`` is the float row.

    The same operations as the roads' ``__call__`` (module docstring), the ISO 8608
    road by its table.
    """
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
        value, slope = _smootherstep((t - start) / rise)
        return height * value, height * slope / rise
    if kind == KIND_CSV:
        speed = p[1]
        x = speed * t
        if x <= heap[offset]:
            return p[2], 0.0
        if x >= heap[offset + count - 1]:
            return p[3], 0.0
        # bisect_right(knots, x) - 1
        lo, hi = 0, count
        while lo < hi:
            mid = (lo + hi) // 2
            if x < heap[offset + mid]:
                hi = mid
            else:
                lo = mid + 1
        i = lo - 1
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
    # KIND_ISO_TABLE
    speed, fade, x0, spacing = p[1], p[2], p[3], p[4]
    if fade > 0.0 and t <= 0.0:
        return 0.0, 0.0
    u = (speed * t - x0) / spacing
    i = math.floor(u)
    if i < 0:
        i = 0
    elif i > count - 2:
        i = count - 2
    s = u - i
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
        w, dw_ds = _smootherstep(t / fade)
        return w * z, dw_ds / fade * z + w * zd
    return z, zd


@numba.njit(cache=True)
def evaluate_all(
    t_s: float, ints: np.ndarray, floats: np.ndarray, heap: np.ndarray, out: np.ndarray
) -> None:
    """(z_r, ż_r) of every row at ``t_s`` into ``out`` (R, 2)."""
    for r in range(ints.shape[0]):
        z, zd = evaluate(t_s, ints[r, 0], ints[r, 1], ints[r, 2], floats[r], heap)
        out[r, 0] = z
        out[r, 1] = zd

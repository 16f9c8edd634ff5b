"""Delay profiles evaluated once, compiled: a table of profile rows, h(t) and arrival times.

Every path reads the actuator delay h(t) through this module: a profile's own methods
(`qcar_mj.inputs.delay`), the delay queue (`qcar_mj.inputs.delay_queue`, read by the
MuJoCo control callback at every integrator stage and by the single-run driver), and the
batch engine's ring buffer (`qcar_mj.inputs.delay_ring`). A profile is one row of a
`DelayTable`:

================  =========================================  ===========================
kind              floats                                     heap
================  =========================================  ===========================
``DELAY_NONE``    —                                          —
``DELAY_CONST``   h (s)                                      —
``DELAY_SINE``    mean (s), amplitude (s), ω (rad/s), φ      —
``DELAY_STEPS``   —                                          times (s), then delays (s)
``DELAY_PYTHON``  — (ints[3]: a `PythonFunction`'s address)  t0, then the breakpoints (s)
================  =========================================  ===========================

``DELAY_PYTHON`` calls a profile written in Python (a `qcar_mj.inputs.delay.CallableDelay`
or a subclass of `DelayProfile`) through its C function pointer
(`qcar_mj.inputs.python_functions`): ``which`` 0 gives h(t), 1 the left limit h(t⁻),
2 the rate dh/dt.

`arrival` solves s - h(s) = t_push on a continuous piece (lo, hi]: in closed form where h
is constant there, else by Newton's method safeguarded by bisection, converged to
`ARRIVAL_TOL_S` plus a few ulp of s.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import NamedTuple, Protocol

import numba
import numpy as np

from qcar_mj import numba_cache  # noqa: F401  (numba's cache locator, before any @njit)
from qcar_mj.inputs.python_functions import PythonErrors, PythonFunction, call_python
from qcar_mj.inputs.search import bisect_left, bisect_right

__all__ = [
    "ARRIVAL_TOL_S",
    "DELAY_CONSTANT",
    "DELAY_FLOAT_WIDTH",
    "DELAY_NONE",
    "DELAY_PYTHON",
    "DELAY_SINUSOIDAL",
    "DELAY_STEPS",
    "DelayRow",
    "DelayTable",
    "Delays",
    "arrival",
    "delay_rate",
    "delay_rows",
    "delay_value",
    "delay_value_called",
    "delay_values",
]

DELAY_NONE, DELAY_CONSTANT, DELAY_SINUSOIDAL, DELAY_STEPS, DELAY_PYTHON = range(5)
#: Columns of the integer part of a row: kind, heap offset, heap count, Python address.
DELAY_INT_WIDTH = 4
#: Float columns of a delay row: constant: value; sinusoidal: mean, amplitude, ω, phase.
DELAY_FLOAT_WIDTH = 4
#: Absolute tolerance (s) of the arrival-time solve, plus a few ulp of the time itself.
ARRIVAL_TOL_S = 1e-15
#: Most Newton/bisection iterations of one arrival-time solve.
ARRIVAL_MAX_ITERATIONS = 200


class DelayTable(NamedTuple):
    """Rows of delay profiles (module docstring): ``ints`` (P, 4) kind, heap offset, heap
    count, Python address; ``floats`` (P, `DELAY_FLOAT_WIDTH`); ``heap`` the step
    profiles' times then delays, a Python profile's breakpoints."""

    ints: np.ndarray
    floats: np.ndarray
    heap: np.ndarray


@dataclasses.dataclass(frozen=True)
class DelayRow:
    """One profile as a row: its kind, parameters and heap data (module docstring).

    ``python`` is, for ``DELAY_PYTHON``, the profile itself (its ``delay_s``,
    ``left_delay_s`` and ``rate`` are called).
    """

    kind: int
    params: tuple[float, ...] = ()
    data: tuple[float, ...] = ()
    python: object = None


class TabulatedDelay(Protocol):
    def table_row(self) -> DelayRow: ...


@dataclasses.dataclass(frozen=True, eq=False)
class Delays:
    """A `DelayTable` with the Python functions its rows call (kept alive with it) and
    the errors they raised."""

    table: DelayTable
    functions: tuple[PythonFunction, ...]
    errors: PythonErrors

    @property
    def has_python(self) -> bool:
        return bool(self.functions)


def _python_scalar(profile) -> object:
    def value(t: float, which: int) -> float:
        if which == 0:
            return profile.delay_s(t)
        if which == 1:
            return profile.left_delay_s(t)
        return profile.rate(t)

    return value


def delay_rows(profiles: Sequence[TabulatedDelay], errors: PythonErrors | None = None) -> Delays:
    """One row per profile, in order (each profile's ``table_row``)."""
    errors = errors if errors is not None else PythonErrors()
    ints = np.zeros((len(profiles), DELAY_INT_WIDTH), dtype=np.int64)
    floats = np.zeros((len(profiles), DELAY_FLOAT_WIDTH))
    heap: list[float] = []
    functions = []
    for i, profile in enumerate(profiles):
        row = profile.table_row()
        ints[i, 0] = row.kind
        floats[i, : len(row.params)] = row.params
        if row.data:
            ints[i, 1] = len(heap)
            ints[i, 2] = len(row.data) if row.kind == DELAY_PYTHON else len(row.data) // 2
            heap.extend(row.data)
        if row.kind == DELAY_PYTHON:
            function = PythonFunction(_python_scalar(row.python), errors)
            functions.append(function)
            ints[i, 3] = function.address
    table = DelayTable(ints, floats, np.array(heap or [0.0]))
    return Delays(table, tuple(functions), errors)


@numba.njit(cache=True, inline="always")
def delay_value(t: float, e: int, table: DelayTable, left: bool) -> float:
    """h(t) (s) of row ``e``, or its left limit h(t⁻) with ``left`` (they differ at a
    breakpoint of a step profile only)."""
    kind = table.ints[e, 0]
    p = table.floats[e]
    if kind == DELAY_NONE:
        return 0.0
    if kind == DELAY_CONSTANT:
        return p[0]
    if kind == DELAY_SINUSOIDAL:
        return p[0] + p[1] * math.sin(p[2] * t + p[3])
    if kind == DELAY_PYTHON:
        return call_python(table.ints[e, 3], t, 1 if left else 0)
    heap = table.heap
    offset, count = table.ints[e, 1], table.ints[e, 2]
    if left:
        i = bisect_left(heap, offset, offset + count, t) - offset - 1
    else:
        i = bisect_right(heap, offset, offset + count, t) - offset - 1
    return heap[offset + count + (i if i > 0 else 0)]


# The callers once per control period or fewer (the driver's period loop, the queue's jump
# search, arrival's Newton iterations) call this one, not an inlined copy each: every
# copy was compiled again (README, Speed: 3 s of a first run's compiling), and the call
# costs nothing measurable there. The per-stage callers (the control callback, the
# batch's ring) keep delay_value inlined: called there, runs were 5-13 % slower. Callers
# pass ``left`` as np.bool_(...), not a literal: numba compiles a called function once
# per literal value (False and True were two compiles of it).
@numba.njit(cache=True)
def delay_value_called(t: float, e: int, table: DelayTable, left: bool) -> float:
    """`delay_value`, behind a call (above)."""
    return delay_value(t, e, table, left)


@numba.njit(cache=True, inline="always")
def delay_rate(t: float, e: int, table: DelayTable) -> float:
    """dh/dt (1) of row ``e`` at ``t`` (s); 0 between a step profile's breakpoints."""
    kind = table.ints[e, 0]
    p = table.floats[e]
    if kind == DELAY_SINUSOIDAL:
        w = p[2]
        return p[1] * w * math.cos(w * t + p[3])
    if kind == DELAY_PYTHON:
        return call_python(table.ints[e, 3], t, 2)
    return 0.0


@numba.njit(cache=True)
def delay_values(ts: np.ndarray, e: int, table: DelayTable, which: int) -> np.ndarray:
    """`delay_value` (``which`` 0: h(t); 1: h(t⁻)) or `delay_rate` (2) of row ``e`` at
    each instant of ``ts`` (s), shape of ``ts``: the same kernels, one call for an array
    (h through `delay_value_called`, which the drivers have compiled already)."""
    out = np.empty(ts.size)
    left = np.bool_(which == 1)
    for i in range(ts.size):
        if which == 2:
            out[i] = delay_rate(ts[i], e, table)
        else:
            out[i] = delay_value_called(ts[i], e, table, left)
    return out


@numba.njit(cache=True)
def arrival(t_push: float, lo: float, hi: float, e: int, table: DelayTable) -> float:
    """The s in (lo, hi] with s - h(s) = t_push on a piece without breakpoints; NaN if
    the read time is already past t_push at lo or still before it at hi (module
    docstring)."""
    kind = table.ints[e, 0]
    if not hi > lo:
        return math.nan
    if kind == DELAY_NONE:
        return t_push if lo < t_push <= hi else math.nan
    if kind == DELAY_CONSTANT or kind == DELAY_STEPS:  # h is constant on (lo, hi]
        s = t_push + delay_value_called(0.5 * (lo + hi), e, table, np.bool_(False))
        return s if lo < s <= hi else math.nan
    g_lo = lo - delay_value_called(lo, e, table, np.bool_(False)) - t_push
    if g_lo >= 0.0:
        return math.nan
    g_hi = hi - delay_value_called(hi, e, table, np.bool_(True)) - t_push
    if g_hi < 0.0:
        return math.nan
    if g_hi == 0.0:
        return hi
    a, b = lo, hi  # g(a) < 0 <= g(b)
    s = lo + (hi - lo) * (-g_lo / (g_hi - g_lo))
    for _ in range(ARRIVAL_MAX_ITERATIONS):
        g = s - delay_value_called(s, e, table, np.bool_(False)) - t_push
        if g == 0.0:
            return s
        if g < 0.0:
            a = s
        else:
            b = s
        tol = ARRIVAL_TOL_S + 4.0 * np.spacing(abs(s))
        if b - a <= tol:
            break
        step = g / (1.0 - delay_rate(s, e, table))
        s_new = s - step
        if not a < s_new < b:
            s_new = 0.5 * (a + b)
        elif abs(step) <= tol:
            return s_new  # converged: the last Newton step lands within tol of the root
        s = s_new
    return b

"""Delay profiles and delayed-actuator queues as arrays, for compiled (numba) code.

`delay_rows` turns `DelayProfile` objects into rows (`DelayTable`); the numba functions
below evaluate h(t) with the operations of the profiles' own methods, and run one queue
per corner (of every replica of a batch) on shared push instants:

- `queue_push` appends u_k (N) at t_k for every corner; `antiderivative` differences
  give ∫_{t-w}^{t} u dv (N s) as `qcar_mj.inputs.delay_queue.DelayedActuator.integral`
  computes it (without its pruning: the arrays hold the whole run);
- `start_index` names the command applied just after an instant, what the exact
  driver's first RK4 stage sees (`DelayedActuator.applied_at_stage` at the step start);
- `force_pieces` cuts a step [a, b] into the pieces where the applied force
  u(s - h(s)) is constant (they end where a push arrives, found as the profile's arrival
  time, or where a step profile's delay jumps), from which the force's exact moments
  ∫ F ds and ∫ (b - s) F ds over the step follow, and `linear_force` gives the force
  linear in time with the same two moments, which the batch engine
  (`qcar_mj.sim.batch`) applies over the step instead of splitting it at the jumps.

Kinds: none, constant, sinusoidal, steps (the TOML ``[delay]`` types). A `CallableDelay`
has no row (`UnsupportedDelayError`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numba
import numpy as np

from qcar_mj.errors import InputError
from qcar_mj.inputs.delay import (
    STAGE_TIME_TOL_S,
    ConstantDelay,
    DelayProfile,
    NoDelay,
    SinusoidalDelay,
    StepDelay,
)

__all__ = [
    "DELAY_CONSTANT",
    "DELAY_NONE",
    "DELAY_SINUSOIDAL",
    "DELAY_STEPS",
    "DelayTable",
    "UnsupportedDelayError",
    "delay_rows",
]

DELAY_NONE, DELAY_CONSTANT, DELAY_SINUSOIDAL, DELAY_STEPS = range(4)
#: Float columns of a delay row: constant: value; sinusoidal: mean, amplitude, ω, phase.
DELAY_FLOAT_WIDTH = 4
#: Relative and absolute tolerance of the arrival-time solve: that of
#: `DelayProfile.arrival_time_s` (1e-15 s plus a few ulp of the time).
ARRIVAL_TOL_S = 1e-15
_ARRIVAL_MAX_ITER = 200


class UnsupportedDelayError(InputError):
    """A delay profile without an array form."""


@dataclasses.dataclass(frozen=True, eq=False)
class DelayTable:
    """Rows of delay profiles: ``ints`` (P, 3) kind, heap offset, breakpoint count;
    ``floats`` (P, `DELAY_FLOAT_WIDTH`); ``heap`` the step profiles' times then delays."""

    ints: np.ndarray
    floats: np.ndarray
    heap: np.ndarray


def delay_rows(profiles: Sequence[DelayProfile]) -> DelayTable:
    """One row per profile, in order.

    Raises:
        UnsupportedDelayError: a profile type without an array form.
    """
    ints = np.zeros((len(profiles), 3), dtype=np.int64)
    floats = np.zeros((len(profiles), DELAY_FLOAT_WIDTH))
    heap: list[float] = []
    for i, p in enumerate(profiles):
        if isinstance(p, NoDelay):
            ints[i, 0] = DELAY_NONE
        elif isinstance(p, ConstantDelay):
            ints[i, 0] = DELAY_CONSTANT
            floats[i, 0] = p.value_s
        elif isinstance(p, SinusoidalDelay):
            ints[i, 0] = DELAY_SINUSOIDAL
            floats[i] = (p.mean_s, p.amplitude_s, p._omega_rad_s, p.phase_rad)
        elif isinstance(p, StepDelay):
            ints[i] = (DELAY_STEPS, len(heap), len(p.times_s))
            heap.extend(p.times_s)
            heap.extend(p.delays_s)
        else:
            raise UnsupportedDelayError(
                f"delay profile {type(p).__name__} has no array form "
                "(supported: none, constant, sinusoidal, steps)"
            )
    return DelayTable(ints, floats, np.array(heap or [0.0]))


# ----------------------------------------------------------------------------- profiles


@numba.njit(cache=True, inline="always")
def _bisect_right(a: np.ndarray, lo: int, hi: int, x: float) -> int:
    while lo < hi:
        mid = (lo + hi) // 2
        if x < a[mid]:
            hi = mid
        else:
            lo = mid + 1
    return lo


@numba.njit(cache=True, inline="always")
def _bisect_left(a: np.ndarray, lo: int, hi: int, x: float) -> int:
    while lo < hi:
        mid = (lo + hi) // 2
        if a[mid] < x:
            lo = mid + 1
        else:
            hi = mid
    return lo


@numba.njit(cache=True)
def delay_value(t: float, kind: int, offset: int, count: int, p: np.ndarray,
                heap: np.ndarray, left: bool) -> float:  # fmt: skip
    """h(t) (s), or its left limit h(t⁻) with ``left`` (step profiles only differ)."""
    if kind == DELAY_NONE:
        return 0.0
    if kind == DELAY_CONSTANT:
        return p[0]
    if kind == DELAY_SINUSOIDAL:
        return p[0] + p[1] * math.sin(p[2] * t + p[3])
    if left:
        i = _bisect_left(heap, offset, offset + count, t) - offset - 1
    else:
        i = _bisect_right(heap, offset, offset + count, t) - offset - 1
    return heap[offset + count + (i if i > 0 else 0)]


@numba.njit(cache=True)
def _delay_rate(t: float, kind: int, p: np.ndarray) -> float:
    if kind == DELAY_SINUSOIDAL:
        w = p[2]
        return p[1] * w * math.cos(w * t + p[3])
    return 0.0


@numba.njit(cache=True)
def _arrival(t_push: float, lo: float, hi: float, kind: int, offset: int, count: int,
             p: np.ndarray, heap: np.ndarray) -> float:  # fmt: skip
    """The s in (lo, hi] with s - h(s) = t_push (a continuous piece); NaN if none.

    `DelayProfile.arrival_time_s`: Newton safeguarded by bisection.
    """
    if kind == DELAY_NONE:
        return t_push if lo < t_push <= hi else math.nan
    if kind == DELAY_CONSTANT or kind == DELAY_STEPS:
        s = t_push + delay_value(0.5 * (lo + hi), kind, offset, count, p, heap, False)
        return s if lo < s <= hi else math.nan
    g_lo = lo - delay_value(lo, kind, offset, count, p, heap, False) - t_push
    if g_lo >= 0.0:
        return math.nan
    g_hi = hi - delay_value(hi, kind, offset, count, p, heap, True) - t_push
    if g_hi < 0.0:
        return math.nan
    if g_hi == 0.0:
        return hi
    a, b = lo, hi
    s = lo + (hi - lo) * (-g_lo / (g_hi - g_lo))
    for _ in range(_ARRIVAL_MAX_ITER):
        g = s - delay_value(s, kind, offset, count, p, heap, False) - t_push
        if g == 0.0:
            return s
        if g < 0.0:
            a = s
        else:
            b = s
        tol = ARRIVAL_TOL_S + 4.0 * np.spacing(abs(s))
        if b - a <= tol:
            break
        step = g / (1.0 - _delay_rate(s, kind, p))
        s_new = s - step
        if not a < s_new < b:
            s_new = 0.5 * (a + b)
        elif abs(step) <= tol:
            return s_new
        s = s_new
    return b


# ----------------------------------------------------------------------------- queues
#
# Queues share their push instants, t_j = j T (the control period T; j * T exactly as the
# driver computes the instant), and keep the commands in ring buffers ``values`` (L, K)
# and ``cumulative`` (L, K): row j mod L holds push j of each of the K queues (one per
# corner of every replica), L a power of two larger than the history any read needs
# (`ring_length`). Everything that depends only on a profile and the instants (where a
# read time falls, arrival times) is computed once per profile row and applied to every
# queue with that profile.

#: Most pieces of constant applied force one step may hold (arrivals plus delay jumps).
MAX_PIECES = 64
#: Pushes kept beyond the longest delay (a margin for the read at t + tol and the stage
#: before the next push).
RING_MARGIN_PUSHES = 4


def ring_length(longest_read_s: float, period_s: float) -> int:
    """Ring rows for reads up to ``longest_read_s`` back at push period ``period_s``."""
    rows = math.ceil(longest_read_s / period_s) + RING_MARGIN_PUSHES
    return 1 << max(2, (rows - 1).bit_length())


@numba.njit(cache=True)
def queue_push(k: int, period: float, u: np.ndarray, values: np.ndarray,
               cumulative: np.ndarray) -> None:  # fmt: skip
    """Push u (K,) at instant k (time k T) into every queue.

    The cumulative row holds ∫_{t_0}^{t_k} u_q dv, as `DelayedActuator.push` keeps it.
    """
    mask = values.shape[0] - 1
    row = k & mask
    prev = (k - 1) & mask
    t = k * period
    for q in range(values.shape[1]):
        if k == 0:
            cumulative[row, q] = 0.0
        else:
            cumulative[row, q] = cumulative[prev, q] + values[prev, q] * (t - (k - 1) * period)
        values[row, q] = u[q]


@numba.njit(cache=True)
def last_at_or_before(n: int, x: float, period: float, ring: int) -> int:
    """The latest push j < n with j T <= x (-1 if none): bisect_right(t[:n], x) - 1.

    Raises:
        ValueError: the push is older than the ring keeps.
    """
    if n == 0 or x < 0.0:
        return -1
    j = math.floor(x / period)
    if j > n - 1:
        j = n - 1
    while j + 1 <= n - 1 and (j + 1) * period <= x:
        j += 1
    while j >= 0 and j * period > x:
        j -= 1
    if j >= 0 and n - 1 - j >= ring:
        raise ValueError("delay queue: a read older than the ring buffer keeps")
    return j


@numba.njit(cache=True, inline="always")
def antiderivative(q: int, n: int, i: int, x: float, period: float, values: np.ndarray,
                   cumulative: np.ndarray) -> float:  # fmt: skip
    """∫_{t_0}^{x} u_q dv with i = `last_at_or_before`(n, x) (initial command 0)."""
    if n == 0:
        return 0.0 * x
    if i < 0:
        return 0.0 * (x - 0.0 * period)
    row = i & (values.shape[0] - 1)
    return cumulative[row, q] + values[row, q] * (x - i * period)


@numba.njit(cache=True)
def start_index(n: int, a: float, kind: int, offset: int, count: int, p: np.ndarray,
                heap: np.ndarray, period: float, ring: int) -> int:  # fmt: skip
    """Index of the command applied just after ``a`` (-1: the initial command):
    `DelayedActuator.applied_at_stage(a, a)`."""
    t = a + STAGE_TIME_TOL_S
    read = t - delay_value(t, kind, offset, count, p, heap, False)
    return last_at_or_before(n, read, period, ring)


@numba.njit(cache=True)
def force_pieces(n: int, a: float, b: float, kind: int, offset: int, count: int,
                 p: np.ndarray, heap: np.ndarray, period: float, ring: int,
                 index: np.ndarray, w0: np.ndarray, w1: np.ndarray) -> int:  # fmt: skip
    """The pieces of the applied force u(s - h(s)) on [a, b] (s): how many.

    Piece i applies command ``index[i]`` (-1: the initial command) for ``w0[i]`` seconds
    and contributes ``w1[i]`` s² per newton to ∫ (b - s) F ds. The pieces end where a
    push arrives (the profile's arrival time of the push instant) or where a step
    profile's delay jumps.
    """
    m = 0
    lo = a
    bp = _bisect_right(heap, offset + 1, offset + count, a) if kind == DELAY_STEPS else 0
    while True:
        hi = b
        if kind == DELAY_STEPS and bp < offset + count and heap[bp] < b:
            hi = heap[bp]
        r0 = lo - delay_value(lo, kind, offset, count, p, heap, False)
        r1 = hi - delay_value(hi, kind, offset, count, p, heap, True)
        i0 = last_at_or_before(n, r0, period, ring) + 1
        i1 = last_at_or_before(n, r1, period, ring) + 1
        current = i0 - 1
        s_prev = lo
        for i in range(i0, i1 + 1):
            if i < i1:
                t_push = i * period
                s = _arrival(t_push, lo, hi, kind, offset, count, p, heap)
                if s != s:  # not found: numerically at an end of the piece
                    s = hi if t_push >= r1 else lo
                s = min(max(s, s_prev), hi)
            else:
                s = hi
            if m >= index.shape[0]:
                raise ValueError("force_pieces: more pieces in one step than MAX_PIECES")
            index[m] = current
            w0[m] = s - s_prev
            w1[m] = ((b - s_prev) * (b - s_prev) - (b - s) * (b - s)) / 2.0
            m += 1
            current = i
            s_prev = s
        if hi >= b:
            break
        lo = hi
        bp += 1
    return m


@numba.njit(cache=True)
def linear_force(i0_moment: float, i1_moment: float, h: float) -> tuple[float, float]:
    """(α, β) of the force α + β τ on τ in [0, h] with the same two moments.

    ∫ (α + β τ) dτ = I0 and ∫ (h - τ)(α + β τ) dτ = I1 give β = (6 h I0 - 12 I1) / h³,
    α = I0 / h - β h / 2. RK4 integrates a force linear in time exactly, so a step with
    this force has the exact impulse and the exact first moment of the delayed force:
    velocity and position change as under the staircase, up to the coupling through the
    springs within the step (third order in h).
    """
    beta = (6.0 * h * i0_moment - 12.0 * i1_moment) / (h * h * h)
    return i0_moment / h - beta * h / 2.0, beta

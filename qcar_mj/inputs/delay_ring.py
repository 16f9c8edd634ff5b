"""The batch engine's delay queues: ring buffers on shared push instants, the force over a
step as its exact moments. A different algorithm from `qcar_mj.inputs.delay_queue`, on
purpose.

The exact single-car driver ends physics steps at every jump of the delayed force; a
batch steps every replica with the same step and cannot. Its queues therefore differ
from the exact queue in two ways, both tested against it (tests/test_batch.py,
tests/test_delay.py):

- storage: queues share their push instants, t_j = j T (the control period T; j * T
  exactly as the driver computes the instant), and keep the commands in ring buffers
  ``values`` (L, K) and ``cumulative`` (L, K): row j mod L holds push j of each of the K
  queues (one per corner of every replica), L a power of two larger than the history
  any read needs (`ring_length`), so memory does not grow with the run and nothing is
  ever pruned or shifted. Everything that depends only on a profile and the instants
  (where a read time falls, arrival times) is computed once per profile row and applied
  to every queue with that profile;
- reading: `force_pieces` cuts a step [a, b] into the pieces where the applied force
  u(s - h(s)) is constant (they end where a push arrives, found as the profile's
  arrival time of `qcar_mj.inputs.delay_kernel.arrival`, or where a step profile's delay
  jumps), from which the force's exact moments ∫ F ds and ∫ (b - s) F ds over the step
  follow, and `linear_force` gives the force linear in time with the same two moments,
  which the batch engine (`qcar_mj.sim.batch`) applies over the step instead of
  splitting it at the jumps. `start_index` names the command applied just after an
  instant, what the exact driver's first RK4 stage sees.

The delay profiles are those of `qcar_mj.inputs.delay_kernel` (a profile written in
Python has none here: the batch engine refuses it).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from qcar_mj import numba_cache  # noqa: F401  (numba's cache locator, before any @njit)
from qcar_mj.inputs.delay import STAGE_TIME_TOL_S
from qcar_mj.inputs.delay_kernel import DELAY_STEPS, DelayTable, arrival, delay_value
from qcar_mj.inputs.search import bisect_right

__all__ = [
    "MAX_PIECES",
    "RING_MARGIN_PUSHES",
    "antiderivative",
    "force_pieces",
    "last_at_or_before",
    "linear_force",
    "ring_length",
    "ring_push",
    "start_index",
]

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
def ring_push(k: int, period: float, u: np.ndarray, values: np.ndarray,
              cumulative: np.ndarray) -> None:  # fmt: skip
    """Push u (K,) at instant k (time k T) into every queue.

    The cumulative row holds ∫_{t_0}^{t_k} u_q dv, as `qcar_mj.inputs.delay_queue` keeps it.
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

    Raises
    ------
    ValueError
        the push is older than the ring keeps.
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
def start_index(n: int, a: float, e: int, delays: DelayTable, period: float,
                ring: int) -> int:  # fmt: skip
    """Index of the command applied just after ``a`` (-1: the initial command), as the
    exact queue's `qcar_mj.inputs.delay_queue.applied_at_stage` at a step start."""
    t = a + STAGE_TIME_TOL_S
    read = t - delay_value(t, e, delays, False)
    return last_at_or_before(n, read, period, ring)


@numba.njit(cache=True)
def force_pieces(n: int, a: float, b: float, e: int, delays: DelayTable, period: float,
                 ring: int, index: np.ndarray, w0: np.ndarray,
                 w1: np.ndarray) -> int:  # fmt: skip
    """The pieces of the applied force u(s - h(s)) on [a, b] (s): how many.

    Piece i applies command ``index[i]`` (-1: the initial command) for ``w0[i]`` seconds
    and contributes ``w1[i]`` s² per newton to ∫ (b - s) F ds. The pieces end where a
    push arrives (the profile's arrival time of the push instant) or where a step
    profile's delay jumps.
    """
    kind, offset, count = delays.ints[e, 0], delays.ints[e, 1], delays.ints[e, 2]
    heap = delays.heap
    m = 0
    lo = a
    bp = bisect_right(heap, offset + 1, offset + count, a) if kind == DELAY_STEPS else 0
    while True:
        hi = b
        if kind == DELAY_STEPS and bp < offset + count and heap[bp] < b:
            hi = heap[bp]
        r0 = lo - delay_value(lo, e, delays, False)
        r1 = hi - delay_value(hi, e, delays, True)
        i0 = last_at_or_before(n, r0, period, ring) + 1
        i1 = last_at_or_before(n, r1, period, ring) + 1
        current = i0 - 1
        s_prev = lo
        for i in range(i0, i1 + 1):
            if i < i1:
                t_push = i * period
                s = arrival(t_push, lo, hi, e, delays)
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

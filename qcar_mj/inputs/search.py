"""Bisection on sorted arrays, compiled: the one implementation every table lookup uses.

`bisect_right` and `bisect_left` are Python's `bisect.bisect_right` / `bisect_left` on
``a[lo:hi]`` (the same index for the same input, NaN included: a NaN ``x`` goes right),
as numba functions inlined where they are called: the measured road's knots
(`qcar_mj.inputs.roads`), a step delay's breakpoints (`qcar_mj.inputs.delay`), the delay
queue's push instants (`qcar_mj.inputs.delay_queue`) and the driver's event instants
(`qcar_mj.sim.periods`). `sort_in_place` sorts the few event instants of one control
period (the driver's and the queue's) where they are.
"""

from __future__ import annotations

import numba
import numpy as np

from qcar_mj import numba_cache  # noqa: F401  (numba's cache locator, before any @njit)

__all__ = ["bisect_left", "bisect_right", "sort_in_place"]


@numba.njit(cache=True, inline="always")
def bisect_right(a: np.ndarray, lo: int, hi: int, x: float) -> int:
    """The index i in [lo, hi] with a[lo:i] <= x < a[i:hi] (a sorted)."""
    while lo < hi:
        mid = (lo + hi) // 2
        if x < a[mid]:
            hi = mid
        else:
            lo = mid + 1
    return lo


@numba.njit(cache=True, inline="always")
def bisect_left(a: np.ndarray, lo: int, hi: int, x: float) -> int:
    """The index i in [lo, hi] with a[lo:i] < x <= a[i:hi] (a sorted)."""
    while lo < hi:
        mid = (lo + hi) // 2
        if a[mid] < x:
            lo = mid + 1
        else:
            hi = mid
    return lo


@numba.njit(cache=True)
def sort_in_place(a: np.ndarray, lo: int, hi: int) -> None:
    """Sort ``a[lo:hi]`` ascending in place by insertion (no NaN in it): the few event
    instants of one period, where ``np.sort`` would compile numba's whole quicksort."""
    for i in range(lo + 1, hi):
        x = a[i]
        j = i - 1
        while j >= lo and a[j] > x:
            a[j + 1] = a[j]
            j -= 1
        a[j + 1] = x

"""Designs made once per process: the same design asked for again is a copy of the first.

An H∞ or LQR design is a pure function of its nominal vehicle, limits and options (frozen,
hashable dataclasses and numbers) and costs 0.05-0.4 s (Riccati solves, a γ bisection, a
delay margin). `qcar-mj reproduce` asks for the same ones many times: every run of a
sweep builds its controller while the plan is checked, the exact runs build one per
scenario, the margin table one per (γ/γ_opt, b_f). `remembered` keeps the last
`DESIGNS_KEPT` results of a design function by its arguments and hands out deep copies
(a caller may change its copy's arrays): the same numbers as designing again, bit for bit.
"""

from __future__ import annotations

import copy
import functools
from collections.abc import Callable
from typing import TypeVar

__all__ = ["DESIGNS_KEPT", "remembered"]

#: Designs kept per design function (our choice: reproduce makes ~30 distinct ones).
DESIGNS_KEPT = 128

T = TypeVar("T")


def remembered(design: Callable[..., T]) -> Callable[..., T]:
    """``design`` with its results kept by its (hashable) arguments; each call returns a
    deep copy of the kept result. Unhashable arguments design anew every time."""
    kept = functools.lru_cache(maxsize=DESIGNS_KEPT)(design)

    @functools.wraps(design)
    def wrapper(*args, **kwargs):
        try:
            result = kept(*args, **kwargs)
        except TypeError as exc:  # an unhashable argument (a list of limits, ...)
            if "unhashable" not in str(exc):
                raise
            return design(*args, **kwargs)
        return copy.deepcopy(result)

    wrapper.cache_clear = kept.cache_clear  # type: ignore[attr-defined]
    wrapper.cache_info = kept.cache_info  # type: ignore[attr-defined]
    return wrapper

"""The y ranges a study's views share: taken from the runs that kept stability.

A study compares the controllers of one scenario on the same axes (`layout.study_blueprint`).
Each series' values are tracked per run as they are sent (`DataRanges.widen`); a group's
y range of a series is the union over its runs marked stable (`RunLayout.stable`),
rounded out to 1, 2 or 5 × 10^k so that the viewer labels its axis at round values
(`nice_ceiling`). A diverging run therefore does not flatten the others; it is left out
of the shared views and shown in views of its own, whose y range is the union over the
group's unstable runs, rounded out the same way. Values are in the recorded unit of the
series (mm, m/s², N, ...: the `layout.Series` factor already applied).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from qcar_mj.recording.layout import RunLayout

__all__ = ["DataRanges", "nice_ceiling"]


class DataRanges:
    """The (lo, hi) of every (run, series entity) sent so far, in the recorded unit."""

    def __init__(self) -> None:
        self._ranges: dict[tuple[str, str], tuple[float, float]] = {}

    def widen(self, run_path: str, entity: str, values: np.ndarray) -> None:
        """Grow a run's range of one series by ``values`` (any shape; NaN and infinities
        are left out, and an array without finite values changes nothing)."""
        finite = values[np.isfinite(values)]
        if not finite.size:
            return
        lo, hi = float(finite.min()), float(finite.max())
        old = self._ranges.get((run_path, entity))
        if old is not None:
            lo, hi = min(lo, old[0]), max(hi, old[1])
        self._ranges[(run_path, entity)] = (lo, hi)

    def group_y_ranges(
        self, runs: Mapping[str, RunLayout], stable: bool = True
    ) -> dict[tuple[str, str], tuple[float, float]]:
        """(group, series entity) -> the y range of the group's stable runs (or, with
        ``stable=False``, of its unstable runs: their own scale), rounded out to 1, 2 or
        5 × 10^k (the viewer labels its axis at round values).

        Parameters
        ----------
        runs
            run path -> layout (its ``group`` and ``stable``); runs not in it are
            left out.
        stable
            the runs that kept stability, or those that did not.
        """
        out: dict[tuple[str, str], tuple[float, float]] = {}
        for (run_path, entity), (lo, hi) in self._ranges.items():
            layout = runs.get(run_path)
            if layout is None or layout.stable != stable:
                continue
            key = (layout.group, entity)
            if key in out:
                lo, hi = min(lo, out[key][0]), max(hi, out[key][1])
            out[key] = (lo, hi)
        return {key: (-nice_ceiling(-lo), nice_ceiling(hi)) for key, (lo, hi) in out.items()}


def nice_ceiling(value: float) -> float:
    """The smallest 1, 2 or 5 × 10^k at or above ``value`` (0 stays 0; negatives go
    towards 0: -nice_ceiling(-lo) is a lower bound)."""
    if value <= 0.0:
        return 0.0 if value == 0.0 else -_nice_floor(-value)
    k = math.floor(math.log10(value))
    for m in (1.0, 2.0, 5.0, 10.0):
        if m * 10.0**k >= value * (1.0 - 1e-12):
            return m * 10.0**k
    return 10.0 ** (k + 1)


def _nice_floor(value: float) -> float:
    """The largest 1, 2 or 5 × 10^k at or below ``value`` > 0."""
    k = math.floor(math.log10(value))
    for m in (5.0, 2.0, 1.0):
        if m * 10.0**k <= value * (1.0 + 1e-12):
            return m * 10.0**k
    return 10.0 ** (k - 1)

"""The y ranges of the plots: wide enough for the data, and labelled by the viewer.

The viewer (Rerun 0.41, egui_plot) draws its y grid at multiples of 10^k and writes a
value only on grid lines about 20 px apart or more, faint below 30 px (egui_plot's y-axis
label spacing 20–30 px; seen at 1600 × 1000, issue #18): an axis whose data span 120 mm
on a plot of 190 px shows a lone "0" (lines every 10 mm are 16 px apart, and of those
every 100 mm only 0 is in the range). `labelled_range` therefore picks the
finest step 10^k for which a range holding the data and two of its multiples has those
lines `MIN_LABEL_SPACING_PX` apart on the plot's height, with `EDGE_MARGIN` at the ends
so that no label is clipped: every axis then shows at least two round values.

The data ranges come from the values as they are sent (`DataRanges.widen`, in the
recorded unit of the series: mm, m/s², N, ...: the `layout.Series` factor already
applied). A study compares the controllers of one scenario on the same axes
(`layout.study_blueprint`): a group's range of a series is the union over its runs marked
stable (`RunLayout.stable`), so a diverging run does not flatten the others; the views of
the unstable runs take the union over the group's unstable runs.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Protocol

import numpy as np

__all__ = [
    "EDGE_MARGIN",
    "MIN_LABEL_SPACING_PX",
    "DataRanges",
    "GroupedRun",
    "labelled_range",
    "union",
]


class GroupedRun(Protocol):
    """What `DataRanges.group_y_ranges` reads of a run's layout (`layout.RunLayout`; a
    protocol, so that this module, which layout imports, does not import layout)."""

    group: str
    stable: bool


#: Y grid lines this far apart on screen (px) are labelled by the viewer at full
#: contrast (egui_plot fades the labels in from 20 px to 30 px).
MIN_LABEL_SPACING_PX = 30.0
#: Our choice: each end of a range lies this fraction of the labelled span beyond the
#: outermost labelled line (a label on the plot's very edge is clipped or left out).
EDGE_MARGIN = 0.08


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

    def run_ranges(self, run_path: str) -> dict[str, tuple[float, float]]:
        """series entity -> the data range of one run."""
        return {entity: r for (path, entity), r in self._ranges.items() if path == run_path}

    def group_y_ranges(
        self, runs: Mapping[str, GroupedRun], stable: bool = True
    ) -> dict[tuple[str, str], tuple[float, float]]:
        """(group, series entity) -> the data range of the group's stable runs (or, with
        ``stable=False``, of its unstable runs: their own scale).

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
        return out


def union(ranges: Iterable[tuple[float, float] | None]) -> tuple[float, float] | None:
    """The smallest range holding every given one (None: none given)."""
    given = [r for r in ranges if r is not None]
    if not given:
        return None
    return min(r[0] for r in given), max(r[1] for r in given)


def labelled_range(lo: float, hi: float, plot_height_px: float) -> tuple[float, float]:
    """A y range holding ``lo`` .. ``hi`` whose axis the viewer labels (module docstring).

    For steps 10^k from fine to coarse: the tightest range that holds the data and two
    multiples of the step (those in the data, else the nearest outside), widened by
    `EDGE_MARGIN` of its span at each end; the first whose step lines are at least
    `MIN_LABEL_SPACING_PX` apart on ``plot_height_px`` is the answer.

    Parameters
    ----------
    lo, hi
        the data's range (finite, ``lo <= hi``), in the plot's unit; a constant
        (``lo == hi``) is shown on ``lo ± max(|lo|, 1)``.
    plot_height_px
        the plot's height on screen (px).

    Raises
    ------
    ValueError
        a range that is not finite or has ``lo > hi``.
    """
    if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
        raise ValueError(f"bad data range {lo!r} .. {hi!r}")
    if hi - lo <= 1e-12 * max(abs(lo), abs(hi)):
        half = max(abs(lo), 1.0)
        lo, hi = lo - half, hi + half
    k = math.floor(math.log10(hi - lo)) - 1
    while True:
        step = 10.0**k
        first = math.ceil(lo / step - 1e-9)  # the multiples of the step in the data
        last = math.floor(hi / step + 1e-9)
        bottom, top = lo, hi
        if last - first < 1:  # fewer than two: add the nearest outside
            below, above = step * math.floor(lo / step + 1e-9), step * math.ceil(hi / step - 1e-9)
            if last == first:  # one inside: the next one on the nearer side
                below, above = step * (first - 1), step * (last + 1)
                if lo - below <= above - hi:
                    above = hi
                else:
                    below = lo
            bottom, top = min(lo, below), max(hi, above)
        span = (top - bottom) * (1.0 + 2.0 * EDGE_MARGIN)
        if plot_height_px * step / span >= MIN_LABEL_SPACING_PX:
            margin = EDGE_MARGIN * (top - bottom)
            return bottom - margin, top + margin
        k += 1

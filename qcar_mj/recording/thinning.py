"""Long runs thinned for logging: min/max envelopes per time bucket.

A run of 600 s at 1 kHz would put 600 000 points per column into every plot: the file
grows to hundreds of MB and the viewer slows down, and no screen shows more than a few
thousand points across. A run longer than `THIN_ABOVE_SAMPLES` samples is therefore
logged thinned, by this rule (our choice): the run's duration is cut into
`MAX_BUCKETS_PER_RUN` buckets of equal width (`bucket_width_s`); in each bucket, for each
series entity, only the samples at which one of its columns reaches its minimum or its
maximum over the bucket are kept (`envelope_indices`), in time order, and every sample
that is not finite. Each plotted line then keeps every extremum of the run (peaks,
travel limits, the bump) and at most 2 × columns samples per bucket; between them it is
drawn straight. The 3D scene keeps its own frame rate, and the trajectory saved with
``--save`` and every metric keep every sample.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "MAX_BUCKETS_PER_RUN",
    "THIN_ABOVE_SAMPLES",
    "bucket_width_s",
    "envelope_indices",
]

#: Our choice: runs of more samples than this are logged thinned (a 20 s full car at
#: 1 kHz, 20 001 samples, is; the paper's 10 s scenarios at 1 kHz are not).
THIN_ABOVE_SAMPLES = 12_000
#: Our choice: the buckets of a thinned run (≤ 2 samples per column each: ~4000 points
#: per line, a few per pixel of a plot 1600 px wide).
MAX_BUCKETS_PER_RUN = 2000


def bucket_width_s(duration_s: float, sample_rate_hz: float) -> float | None:
    """The bucket width (s) of a run of ``duration_s`` sampled at ``sample_rate_hz``, or
    None when it is not thinned (`THIN_ABOVE_SAMPLES` samples or fewer, or unknown)."""
    if not (math.isfinite(duration_s) and math.isfinite(sample_rate_hz)):
        return None
    if duration_s <= 0.0 or duration_s * sample_rate_hz + 1 <= THIN_ABOVE_SAMPLES:
        return None
    return duration_s / MAX_BUCKETS_PER_RUN


def envelope_indices(t_s: np.ndarray, values: np.ndarray, width_s: float) -> np.ndarray:
    """The samples kept of one series: for each bucket ``floor(t / width_s)`` and each
    column, the first sample at its minimum and the first at its maximum, and every
    sample that is not finite; sorted, without repeats.

    Parameters
    ----------
    t_s
        sample times (s), shape (n,), non-decreasing.
    values
        the series, shape (n,) or (n, C).
    width_s
        the bucket width (s), > 0.
    """
    n = len(t_s)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    table = np.asarray(values, dtype=float).reshape(n, -1)
    bucket = np.floor(np.asarray(t_s, dtype=float) / width_s + 1e-9).astype(np.int64)
    starts = np.flatnonzero(np.diff(bucket, prepend=bucket[0] - 1))
    counts = np.diff(np.append(starts, n))
    position = np.arange(n)
    kept = [np.flatnonzero(~np.isfinite(table).all(axis=1))]
    for column in table.T:
        for reduce in (np.fmin, np.fmax):  # NaN-ignoring extrema
            extreme = np.repeat(reduce.reduceat(column, starts), counts)
            first = np.minimum.reduceat(np.where(column == extreme, position, n), starts)
            kept.append(first[first < n])
    return np.unique(np.concatenate(kept))

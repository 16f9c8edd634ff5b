"""Integral error criteria and statistics of one sampled signal over a time window.

Every function takes sampled signals: ``t`` (s), shape (n,), strictly increasing,
uniformly or non-uniformly spaced, and a signal of the same shape (n,); each returns one
float. These are the paper's criteria (Tables 1 and 2: ISE, ITSE, IAE, ITAE) and the
RMS and peak that `qcar_mj.analysis.metrics` gathers for a run and
`qcar_mj.analysis.iso2631` takes of a frequency-weighted signal. Nothing here depends on
MuJoCo.

Integration and windows
-----------------------
Integrals are the **trapezoidal rule** on the samples (`numpy.trapezoid`), over a window
[t_start_s, t_end_s] that defaults to the whole record. The sampled signal is read as its
linear interpolant: a window edge that falls between two samples gets the interpolated
value of the signal there, and the integrand (e², t·e², ...) is then evaluated at the
samples and the two edges. A window reaching beyond the record is **clipped** to the
record, so a divergent or otherwise partial run (which ends at its last good instant) is
measured over what exists; `window_duration_s` is the length actually used. A window
that does not overlap the record at all gives NaN for every criterion (duration 0).

Time weighting
--------------
The paper (Tables 1 and 2) does not say where the weight t of ITSE and ITAE is measured
from. Here it is absolute simulation time, t − ``time_origin_s`` with the origin at
0 s by default: the paper's scenarios, and every qcar_mj run, start at t = 0, so this is
the time since the start of the run, also when a later window is chosen.

NaN
---
A NaN in the data is not an error: it propagates, and the criteria it touches are NaN.
(`numpy.max` propagates NaN, so peaks are NaN too.) A run that diverged is cut before
its values become non-finite, so this arises only with hand-made data.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "iae",
    "ise",
    "itae",
    "itse",
    "peak",
    "rms",
    "window_duration_s",
    "window_samples",
]


# --------------------------------------------------------------------------- windows


def window_samples(
    t: np.ndarray, x: np.ndarray, t_start_s: float | None, t_end_s: float | None
) -> tuple[np.ndarray, np.ndarray]:
    """The samples of ``x`` in the clipped window, with interpolated edge values.

    Parameters
    ----------
    t
        sample instants (s), shape (n,), strictly increasing.
    x
        the signal at ``t`` (any unit), shape (n,).
    t_start_s, t_end_s
        the window (s); None means the record's own start or end.

    Returns ``(t_w, x_w)``, both shape (m,): m = 0 if the window misses the record,
    m = 1 if it touches it in one instant, else the edges and the samples between them.

    Raises
    ------
    ValueError
        ``t`` not 1-D or not strictly increasing, ``x`` of another shape, or
        an empty window (``t_start_s >= t_end_s``).
    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    if t.ndim != 1:
        raise ValueError(f"t must be 1-D, got shape {t.shape}")
    if x.shape != t.shape:
        raise ValueError(f"signal has shape {x.shape}, t has shape {t.shape}")
    if t.size > 1 and not np.all(np.diff(t) > 0.0):
        raise ValueError("t must be strictly increasing")
    if t_start_s is not None and t_end_s is not None and not t_start_s < t_end_s:
        raise ValueError(f"empty window: t_start_s={t_start_s} >= t_end_s={t_end_s}")
    if t.size == 0:
        return t, x
    lo = t[0] if t_start_s is None else max(float(t_start_s), t[0])
    hi = t[-1] if t_end_s is None else min(float(t_end_s), t[-1])
    if lo > hi:
        return t[:0], x[:0]
    inside = (t > lo) & (t < hi)
    edges = [lo] if lo == hi else [lo, hi]
    t_w = np.concatenate(([lo], t[inside], [hi])) if lo < hi else np.array([lo])
    x_edges = np.interp(edges, t, x)
    x_w = np.concatenate(([x_edges[0]], x[inside], [x_edges[-1]])) if lo < hi else x_edges
    return t_w, x_w


def _trapezoid(t_w: np.ndarray, f_w: np.ndarray) -> float:
    """∫ f dt by the trapezoidal rule; NaN for an empty window."""
    if t_w.size == 0:
        return math.nan
    return float(np.trapezoid(f_w, t_w))


def window_duration_s(t: np.ndarray, t_start_s: float | None, t_end_s: float | None) -> float:
    """The length (s) of the window clipped to the record ``t`` (s), shape (n,); 0 if the
    window misses the record."""
    t_w, _ = window_samples(t, t, t_start_s, t_end_s)
    return float(t_w[-1] - t_w[0]) if t_w.size else 0.0


# --------------------------------------------------------------------------- integral criteria


def ise(
    t: np.ndarray, e: np.ndarray, *, t_start_s: float | None = None, t_end_s: float | None = None
) -> float:
    """Integral of squared error, ∫ e² dt over the window (unit of e² times s).

    Parameters
    ----------
    t
        sample instants (s), shape (n,), strictly increasing.
    e
        error signal at ``t``, shape (n,).
    t_start_s, t_end_s
        the window (s); None means the record's own start or end.
    """
    t_w, e_w = window_samples(t, e, t_start_s, t_end_s)
    return _trapezoid(t_w, e_w**2)


def itse(
    t: np.ndarray,
    e: np.ndarray,
    *,
    t_start_s: float | None = None,
    t_end_s: float | None = None,
    time_origin_s: float = 0.0,
) -> float:
    """Integral of time-weighted squared error, ∫ (t − t0) e² dt (unit of e² times s²).

    The weight is measured from ``time_origin_s`` (t0, default 0 s: the start of a run),
    not from the window start. Arguments as `ise`.
    """
    t_w, e_w = window_samples(t, e, t_start_s, t_end_s)
    return _trapezoid(t_w, (t_w - time_origin_s) * e_w**2)


def iae(
    t: np.ndarray, e: np.ndarray, *, t_start_s: float | None = None, t_end_s: float | None = None
) -> float:
    """Integral of absolute error, ∫ |e| dt (unit of e times s). Arguments as `ise`."""
    t_w, e_w = window_samples(t, e, t_start_s, t_end_s)
    return _trapezoid(t_w, np.abs(e_w))


def itae(
    t: np.ndarray,
    e: np.ndarray,
    *,
    t_start_s: float | None = None,
    t_end_s: float | None = None,
    time_origin_s: float = 0.0,
) -> float:
    """Integral of time-weighted absolute error, ∫ (t − t0) |e| dt (unit of e times s²).

    Weight from ``time_origin_s`` as in `itse`. Arguments as `ise`.
    """
    t_w, e_w = window_samples(t, e, t_start_s, t_end_s)
    return _trapezoid(t_w, (t_w - time_origin_s) * np.abs(e_w))


def rms(
    t: np.ndarray, x: np.ndarray, *, t_start_s: float | None = None, t_end_s: float | None = None
) -> float:
    """Time root-mean-square, sqrt(∫ x² dt / (t_end − t_start)) (unit of x).

    Trapezoidal, so correct for non-uniform sampling. NaN if the clipped window has no
    length. Arguments as `ise`.
    """
    t_w, x_w = window_samples(t, x, t_start_s, t_end_s)
    if t_w.size < 2:
        return math.nan
    return math.sqrt(_trapezoid(t_w, x_w**2) / (t_w[-1] - t_w[0]))


def peak(
    t: np.ndarray, x: np.ndarray, *, t_start_s: float | None = None, t_end_s: float | None = None
) -> float:
    """Peak magnitude max |x| over the samples in the window (unit of x); NaN if empty.

    Interpolated window edges never exceed their neighbouring samples, so this is also
    the peak of the linear interpolant. Arguments as `ise`.
    """
    _, x_w = window_samples(t, x, t_start_s, t_end_s)
    if x_w.size == 0:
        return math.nan
    return float(np.max(np.abs(x_w)))

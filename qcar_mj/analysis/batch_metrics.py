"""The metrics of `qcar_mj.analysis.metrics.compute_metrics`, accumulated while a run steps.

`compute_metrics` spends about 40 ms per 5 s run, almost all of it in
`scipy.signal.lsim`'s Python loop for the ISO 2631-1 weighting, and needs the whole
trajectory in memory: a Monte Carlo sweep of 5000 runs would spend minutes there, and a
batch of 1000 runs would hold a quarter of a gigabyte of samples. Here the same metrics,
with the same keys and definitions, are **accumulated sample by sample** (numba, one
accumulator row per run, `accumulate` at every control instant, `finish` at the end):

- the window [t_start, t_end] is clipped to the record as `compute_metrics` clips it
  (its end is the last sample reached when the run stops early), its edges take the
  linearly interpolated value between the neighbouring samples, and every integral is
  the trapezoidal rule over the window's points;
- ISE, ITSE, IAE, ITAE (weight t from 0), RMS (√(∫x² / window length)) and peaks (max |x|
  over the window's points, edges included; NaN propagates);
- the W_k and W_e filters run over the whole record from rest at its first sample, with
  the matrices of ``lsim(..., interp=True)`` (the exact response to the linear
  interpolant of the samples), and their output's RMS is taken over the window;
- the tyre load ratio (k_f (z_u - z_r) + b_f (ż_u - ż_r)) / W per corner (W the static tyre load),
  and the airborne indicator (ratio > 1; NaN stays NaN) whose ∫ over the window's length
  is ``airborne_time_fraction``; a unilateral tyre's load ratio is that of the force it
  passes on, min(F, W) / W;
- the growth ratio's two peaks (`qcar_mj.analysis.verdict.growth_ratio`: max over
  corners of |z_s - z_u| over the last fifth of the samples and over the fifth before).

The only differences from `compute_metrics` are of rounding: the trapezoids are summed in
order (numpy sums them pairwise) and the filter's matrices are multiplied in numba's
order (a test holds every metric within 1e-12 relative of `compute_metrics`).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numba
import numpy as np

from qcar_mj import numba_cache  # noqa: F401  (numba's cache locator, before any @njit)
from qcar_mj.analysis.hold_filter import discretised
from qcar_mj.analysis.iso2631 import (
    COMFORT_K_RX_M_PER_RAD,
    COMFORT_K_RY_M_PER_RAD,
    COMFORT_K_Z,
    W_E,
    W_K,
    FrequencyWeighting,
)
from qcar_mj.analysis.iso2631 import weighting_matrices as analog_weighting
from qcar_mj.analysis.metrics import (
    CHASSIS_CONTRACT_METRIC_KEYS,
    CHASSIS_EXTRA_METRIC_KEYS,
    CORNER_METRIC_KEYS,
    Metrics,
    is_quarter_car,
    metric_keys,
)

if TYPE_CHECKING:
    from qcar_mj.vehicle.params import VehicleParams

__all__ = [
    "CORNER_SIGNALS",
    "MetricLayout",
    "accumulate",
    "finish",
    "growth_ratio_from_row",
    "metrics_from_row",
    "metrics_of_trajectory",
    "tyre_rows",
    "weighting_matrices",
]

# Per-corner signals accumulated: suspension deflection, tyre deflection, sprung
# acceleration at the strut, applied force, command, W_k-weighted sprung acceleration,
# tyre load ratio, airborne indicator. Per chassis dof: its acceleration and the weighted
# acceleration.
S_SUSPENSION, S_TYRE, S_ACC, S_APPLIED, S_COMMAND, S_WEIGHTED, S_LOAD, S_AIRBORNE = range(8)
CORNER_SIGNALS = 8
D_ACC, D_WEIGHTED = 0, 1
DOF_SIGNALS = 2
# Fields of a signal block: previous sample, last window point, ∫x², ∫t x², ∫|x|,
# ∫t|x|, peak |x|, a NaN seen.
F_PREV, F_LAST, F_SQ, F_TSQ, F_ABS, F_TABS, F_PEAK, F_NAN = range(8)
SIGNAL_WIDTH = 8
# Header of an accumulator row.
(H_PHASE, H_T_PREV, H_T_FIRST, H_T_LAST, H_LO, H_HI, H_SAMPLES, H_PEAK_BEFORE,
 H_PEAK_LAST) = range(9)  # fmt: skip
HEADER_WIDTH = 9
#: Window phases: before its start, inside, past its end.
PHASE_BEFORE, PHASE_INSIDE, PHASE_DONE = 0, 1, 2
#: The weighting filters' largest state (W_k: 8 states, W_e: 6).
FILTER_STATES = 8


class MetricLayout:
    """Offsets in an accumulator row of a vehicle with ``n_corners`` and ``n_dofs``
    chassis dofs (``n_dofs`` = 0 for a quarter car, which has no chassis metrics)."""

    def __init__(self, n_corners: int, n_dofs: int) -> None:
        self.n_corners, self.n_dofs = n_corners, n_dofs
        self.signals = HEADER_WIDTH
        self.filters = self.signals + SIGNAL_WIDTH * (CORNER_SIGNALS * n_corners
                                                       + DOF_SIGNALS * n_dofs)  # fmt: skip
        self.width = self.filters + FILTER_STATES * (n_corners + n_dofs)

    def new_rows(self, n_runs: int, window: Sequence[tuple[float | None, float | None] | None]
                 ) -> np.ndarray:  # fmt: skip
        """Fresh accumulator rows, one per run, with each run's window (None: all)."""
        rows = np.zeros((n_runs, self.width))
        for r, w in enumerate(window):
            lo, hi = (None, None) if w is None else w
            rows[r, H_LO] = math.nan if lo is None else float(lo)
            rows[r, H_HI] = math.nan if hi is None else float(hi)
        return rows


@functools.lru_cache(maxsize=16)
def _discretised(weighting: FrequencyWeighting, dt: float) -> tuple[np.ndarray, ...]:
    """(Ad, Bd0, Bd1, C, D) of ``lsim`` with ``interp=True`` for a step dt (s), padded to
    `FILTER_STATES` states."""
    A, B, C, D = analog_weighting(weighting)
    n_states = A.shape[0]
    ad, bd0, bd1 = discretised(A, B, dt)  # lsim's, as the single-run metrics filter
    Ad = np.zeros((FILTER_STATES, FILTER_STATES))
    Ad[:n_states, :n_states] = ad
    Bd1 = np.zeros(FILTER_STATES)
    Bd1[:n_states] = bd1[0]
    Bd0 = np.zeros(FILTER_STATES)
    Bd0[:n_states] = bd0[0]
    Cw = np.zeros(FILTER_STATES)
    Cw[:n_states] = C[0]
    return Ad, Bd0, Bd1, Cw, np.array([float(D[0, 0]), float(n_states)])


def weighting_matrices(dt: float) -> tuple[np.ndarray, np.ndarray]:
    """The W_k and W_e filters for a sample step dt (s): (matrices (2, 8, 8), vectors
    (2, 4, 8): Bd0, Bd1, C, [D, n_states, 0 ...])."""
    mats = np.zeros((2, FILTER_STATES, FILTER_STATES))
    vecs = np.zeros((2, 4, FILTER_STATES))
    for i, weighting in enumerate((W_K, W_E)):
        Ad, Bd0, Bd1, Cw, extra = _discretised(weighting, dt)
        mats[i] = Ad
        vecs[i, 0], vecs[i, 1], vecs[i, 2] = Bd0, Bd1, Cw
        vecs[i, 3, :2] = extra
    return mats, vecs


@numba.njit(cache=True, inline="always")
def _filter(row, f0, which, k, x_prev, x, mats, vecs, new):
    """Advance a weighting filter by one sample; return its output.

    new[j] = sum_i state[i] Ad[i, j] + x_prev Bd0[j] + x Bd1[j], each sum in the order
    of i, as ``lsim``'s row-vector recursion; the state is held in eight scalars so that
    the eight sums advance together (W_e's six states are padded with zeros, which add
    nothing). ``new`` is unused scratch, kept for the signature.
    """
    M = mats[which]
    V = vecs[which]
    s0, s1, s2, s3 = row[f0], row[f0 + 1], row[f0 + 2], row[f0 + 3]
    s4, s5, s6, s7 = row[f0 + 4], row[f0 + 5], row[f0 + 6], row[f0 + 7]
    if k > 0:
        n0 = s0 * M[0, 0] + s1 * M[1, 0] + s2 * M[2, 0] + s3 * M[3, 0] + s4 * M[4, 0] + s5 * M[
            5, 0] + s6 * M[6, 0] + s7 * M[7, 0]  # fmt: skip
        n1 = s0 * M[0, 1] + s1 * M[1, 1] + s2 * M[2, 1] + s3 * M[3, 1] + s4 * M[4, 1] + s5 * M[
            5, 1] + s6 * M[6, 1] + s7 * M[7, 1]  # fmt: skip
        n2 = s0 * M[0, 2] + s1 * M[1, 2] + s2 * M[2, 2] + s3 * M[3, 2] + s4 * M[4, 2] + s5 * M[
            5, 2] + s6 * M[6, 2] + s7 * M[7, 2]  # fmt: skip
        n3 = s0 * M[0, 3] + s1 * M[1, 3] + s2 * M[2, 3] + s3 * M[3, 3] + s4 * M[4, 3] + s5 * M[
            5, 3] + s6 * M[6, 3] + s7 * M[7, 3]  # fmt: skip
        n4 = s0 * M[0, 4] + s1 * M[1, 4] + s2 * M[2, 4] + s3 * M[3, 4] + s4 * M[4, 4] + s5 * M[
            5, 4] + s6 * M[6, 4] + s7 * M[7, 4]  # fmt: skip
        n5 = s0 * M[0, 5] + s1 * M[1, 5] + s2 * M[2, 5] + s3 * M[3, 5] + s4 * M[4, 5] + s5 * M[
            5, 5] + s6 * M[6, 5] + s7 * M[7, 5]  # fmt: skip
        n6 = s0 * M[0, 6] + s1 * M[1, 6] + s2 * M[2, 6] + s3 * M[3, 6] + s4 * M[4, 6] + s5 * M[
            5, 6] + s6 * M[6, 6] + s7 * M[7, 6]  # fmt: skip
        n7 = s0 * M[0, 7] + s1 * M[1, 7] + s2 * M[2, 7] + s3 * M[3, 7] + s4 * M[4, 7] + s5 * M[
            5, 7] + s6 * M[6, 7] + s7 * M[7, 7]  # fmt: skip
        s0 = n0 + x_prev * V[0, 0] + x * V[1, 0]
        s1 = n1 + x_prev * V[0, 1] + x * V[1, 1]
        s2 = n2 + x_prev * V[0, 2] + x * V[1, 2]
        s3 = n3 + x_prev * V[0, 3] + x * V[1, 3]
        s4 = n4 + x_prev * V[0, 4] + x * V[1, 4]
        s5 = n5 + x_prev * V[0, 5] + x * V[1, 5]
        s6 = n6 + x_prev * V[0, 6] + x * V[1, 6]
        s7 = n7 + x_prev * V[0, 7] + x * V[1, 7]
        row[f0], row[f0 + 1], row[f0 + 2], row[f0 + 3] = s0, s1, s2, s3
        row[f0 + 4], row[f0 + 5], row[f0 + 6], row[f0 + 7] = s4, s5, s6, s7
    C = V[2]
    y = s0 * C[0] + s1 * C[1] + s2 * C[2] + s3 * C[3] + s4 * C[4] + s5 * C[5] + s6 * C[6] + s7 * C[
        7]  # fmt: skip
    return y + x * V[3, 0]


@numba.njit(cache=True, inline="always")
def _interpolated(t_prev, x_prev, t, x, at):
    """np.interp(at, [t_prev, t], [x_prev, x]) for t_prev < at <= t."""
    if at == t:
        return x
    slope = (x - x_prev) / (t - t_prev)
    return slope * (at - t_prev) + x_prev


@numba.njit(cache=True, inline="always")
def _first_point(row, o, x):
    row[o + F_LAST] = x
    if x != x:
        row[o + F_NAN] = 1.0
    row[o + F_PEAK] = abs(x)


@numba.njit(cache=True, inline="always")
def _next_point(row, o, t_last, t, x, full):
    x_last = row[o + F_LAST]
    dt = t - t_last
    row[o + F_SQ] += dt * (x * x + x_last * x_last) / 2.0
    if full:
        row[o + F_TSQ] += dt * (t * (x * x) + t_last * (x_last * x_last)) / 2.0
        row[o + F_ABS] += dt * (abs(x) + abs(x_last)) / 2.0
        row[o + F_TABS] += dt * (t * abs(x) + t_last * abs(x_last)) / 2.0
    if x != x:
        row[o + F_NAN] = 1.0
    elif abs(x) > row[o + F_PEAK]:
        row[o + F_PEAK] = abs(x)
    row[o + F_LAST] = x


@numba.njit(cache=True)
def accumulate(row: np.ndarray, k: int, t: float, n_total: int, n_corners: int, n_dofs: int,
               corner_values: np.ndarray, dof_values: np.ndarray, tyre: np.ndarray,
               mats: np.ndarray, vecs: np.ndarray, scratch: np.ndarray) -> None:  # fmt: skip
    """Add sample k (time t) of one run to its accumulator ``row``.

    Parameters
    ----------
    n_total
        the number of samples of a complete run (for the growth windows).
    corner_values
        (C, 6) suspension deflection, tyre deflection, sprung
        acceleration, applied force, command, tyre deflection rate.
    dof_values
        (D,) chassis accelerations (unused for a quarter car, D = 0).
    tyre
        (C, 3) per corner: the static tyre load W (N,
        `VehicleParams.static_tyre_loads_N`), k_f (N/m), b_f (N s/m).
    scratch
        at least `FILTER_STATES` + `CORNER_SIGNALS` C + 2 D floats of work space.
    """
    sig0 = HEADER_WIDTH
    filt0 = sig0 + SIGNAL_WIDTH * (CORNER_SIGNALS * n_corners + DOF_SIGNALS * n_dofs)
    n_signals = CORNER_SIGNALS * n_corners + DOF_SIGNALS * n_dofs
    new = scratch[:FILTER_STATES]
    x = scratch[FILTER_STATES : FILTER_STATES + n_signals]
    for c in range(n_corners):
        b = CORNER_SIGNALS * c
        for i in range(5):
            x[b + i] = corner_values[c, i]
        o = sig0 + SIGNAL_WIDTH * (b + S_ACC)
        x[b + S_WEIGHTED] = _filter(row, filt0 + FILTER_STATES * c, 0, k, row[o + F_PREV],
                                    corner_values[c, 2], mats, vecs, new)  # fmt: skip
        load = (tyre[c, 1] * corner_values[c, 1] + tyre[c, 2] * corner_values[c, 5]) / tyre[c, 0]
        # a unilateral tyre passes min(F, W) on: its load ratio is that of the clipped force
        x[b + S_LOAD] = 1.0 if tyre[c, 3] != 0.0 and load > 1.0 else load
        x[b + S_AIRBORNE] = load if load != load else (1.0 if load > 1.0 else 0.0)
    for j in range(n_dofs):
        b = CORNER_SIGNALS * n_corners + DOF_SIGNALS * j
        x[b + D_ACC] = dof_values[j]
        o = sig0 + SIGNAL_WIDTH * (b + D_ACC)
        which = 0 if j == 0 else 1
        x[b + D_WEIGHTED] = _filter(row, filt0 + FILTER_STATES * (n_corners + j), which, k,
                                    row[o + F_PREV], dof_values[j], mats, vecs, new)  # fmt: skip
    # growth windows (over samples, whatever the metrics window)
    fifth = n_total // 5
    worst = 0.0
    for c in range(n_corners):
        v = abs(corner_values[c, 0])
        if v > worst or v != v:
            worst = v
    if n_total - 2 * fifth <= k < n_total - fifth:
        if worst > row[H_PEAK_BEFORE] or worst != worst:
            row[H_PEAK_BEFORE] = worst
    elif k >= n_total - fifth:
        if worst > row[H_PEAK_LAST] or worst != worst:
            row[H_PEAK_LAST] = worst
    # the window: which points this sample adds
    lo, hi = row[H_LO], row[H_HI]
    lo_eff = 0.0 if lo != lo else max(lo, 0.0)  # the record starts at t = 0
    phase = int(row[H_PHASE])
    t_prev = row[H_T_PREV]
    start_at = math.nan  # a first point (time), from the previous and this sample
    add_current = False
    end_at = math.nan
    if phase == PHASE_BEFORE and t >= lo_eff and not (hi == hi and hi < lo_eff):
        start_at = lo_eff
        if t > lo_eff:
            if hi != hi or t < hi:
                add_current = True
            else:
                end_at = hi
        elif hi == hi and t >= hi:
            end_at = math.nan  # a window of one instant
            phase = PHASE_DONE
    elif phase == PHASE_INSIDE:
        if hi != hi or t < hi:
            add_current = True
        else:
            end_at = hi
    if start_at == start_at:
        for i in range(n_signals):
            o = sig0 + SIGNAL_WIDTH * i
            _first_point(row, o, _interpolated(t_prev, row[o + F_PREV], t, x[i], start_at)
                         if start_at < t else x[i])  # fmt: skip
        row[H_T_FIRST] = start_at
        row[H_T_LAST] = start_at
        if phase != PHASE_DONE:
            phase = PHASE_INSIDE
    if add_current or end_at == end_at:
        at = t if add_current else end_at
        t_last = row[H_T_LAST]
        for i in range(n_signals):
            o = sig0 + SIGNAL_WIDTH * i
            value = x[i] if add_current else _interpolated(t_prev, row[o + F_PREV], t, x[i], at)
            kind = i % CORNER_SIGNALS if i < CORNER_SIGNALS * n_corners else -1
            full = kind == S_SUSPENSION or kind == S_TYRE or kind == S_AIRBORNE
            _next_point(row, o, t_last, at, value, full)
        row[H_T_LAST] = at
        if end_at == end_at:
            phase = PHASE_DONE
    for i in range(n_signals):
        row[sig0 + SIGNAL_WIDTH * i + F_PREV] = x[i]
    row[H_PHASE] = phase
    row[H_T_PREV] = t
    row[H_SAMPLES] = k + 1


@numba.njit(cache=True, inline="always")
def _peak(row, o):
    return math.nan if row[o + F_NAN] != 0.0 else row[o + F_PEAK]


@numba.njit(cache=True, inline="always")
def _rms(row, o, length):
    if not length > 0.0:
        return math.nan
    return math.sqrt(row[o + F_SQ] / length)


@numba.njit(cache=True)
def finish(row: np.ndarray, n_corners: int, n_dofs: int, out_corner: np.ndarray,
           out_chassis: np.ndarray) -> float:  # fmt: skip
    """The (C, 18) corner metrics (`CORNER_METRIC_KEYS` order) and (D, 3) chassis metrics
    (RMS, peak, weighted RMS) of an accumulator row; returns the window length (s)."""
    sig0 = HEADER_WIDTH
    phase = int(row[H_PHASE])
    if phase == PHASE_BEFORE:  # the window never started: empty
        for c in range(out_corner.shape[0]):
            for i in range(out_corner.shape[1]):
                out_corner[c, i] = math.nan
        for j in range(out_chassis.shape[0]):
            for i in range(3):
                out_chassis[j, i] = math.nan
        return 0.0
    length = row[H_T_LAST] - row[H_T_FIRST]
    for c in range(n_corners):
        base = sig0 + SIGNAL_WIDTH * CORNER_SIGNALS * c
        o = base + SIGNAL_WIDTH * S_SUSPENSION
        out = out_corner[c]
        out[0], out[1], out[2], out[3] = row[o + F_SQ], row[o + F_TSQ], row[o + F_ABS], row[
            o + F_TABS]  # fmt: skip
        out[9] = _peak(row, o)
        o = base + SIGNAL_WIDTH * S_TYRE
        out[4], out[5], out[6], out[7] = row[o + F_SQ], row[o + F_TSQ], row[o + F_ABS], row[
            o + F_TABS]  # fmt: skip
        o = base + SIGNAL_WIDTH * S_ACC
        out[8], out[12] = _rms(row, o, length), _peak(row, o)
        o = base + SIGNAL_WIDTH * S_APPLIED
        out[10], out[11] = _rms(row, o, length), _peak(row, o)
        out[13] = _rms(row, base + SIGNAL_WIDTH * S_WEIGHTED, length)
        out[14] = _peak(row, base + SIGNAL_WIDTH * S_LOAD)
        o = base + SIGNAL_WIDTH * S_COMMAND
        out[15], out[16] = _rms(row, o, length), _peak(row, o)
        o = base + SIGNAL_WIDTH * S_AIRBORNE
        out[17] = row[o + F_ABS] / length if length > 0.0 else math.nan
    for j in range(n_dofs):
        base = sig0 + SIGNAL_WIDTH * (CORNER_SIGNALS * n_corners + DOF_SIGNALS * j)
        out_chassis[j, 0] = _rms(row, base + SIGNAL_WIDTH * D_ACC, length)
        out_chassis[j, 1] = _peak(row, base + SIGNAL_WIDTH * D_ACC)
        out_chassis[j, 2] = _rms(row, base + SIGNAL_WIDTH * D_WEIGHTED, length)
    return length


_CORNER_INDEX = {key: i for i, key in enumerate(CORNER_METRIC_KEYS)}


def metrics_from_row(row: np.ndarray, corners: Sequence[str], dofs: Sequence[str]) -> Metrics:
    """The `Metrics` of one accumulator row (keys and order of `compute_metrics`)."""
    n_c = len(corners)
    quarter = is_quarter_car(corners, dofs)
    n_d = 0 if quarter else len(dofs)
    out_corner = np.full((n_c, len(CORNER_METRIC_KEYS)), math.nan)
    out_chassis = np.full((max(n_d, 1), 3), math.nan)
    duration = finish(row, n_c, n_d, out_corner, out_chassis)
    values: dict[str, float] = {}
    for c, corner in enumerate(corners):
        suffix = "" if n_c == 1 else f"_{corner}"
        for key, i in _CORNER_INDEX.items():
            values[f"{key}{suffix}"] = float(out_corner[c, i])
    if not quarter:
        weighted = {}
        for j, dof in enumerate(dofs):
            (rms_key,) = CHASSIS_CONTRACT_METRIC_KEYS[dof]
            peak_key, weighted_key = CHASSIS_EXTRA_METRIC_KEYS[dof]
            values[rms_key] = float(out_chassis[j, 0])
            values[peak_key] = float(out_chassis[j, 1])
            values[weighted_key] = weighted[dof] = float(out_chassis[j, 2])
        terms = [COMFORT_K_Z * weighted["heave"]]
        if "pitch" in weighted:
            terms.append(COMFORT_K_RY_M_PER_RAD * weighted["pitch"])
        if "roll" in weighted:
            terms.append(COMFORT_K_RX_M_PER_RAD * weighted["roll"])
        values["rms_weighted_acc"] = math.sqrt(sum(term**2 for term in terms))
    values["duration_s"] = float(duration)
    keys = metric_keys(corners, dofs)
    return Metrics(tuple((key, values[key]) for key in keys), corners=tuple(corners),
                   dofs=tuple(dofs))  # fmt: skip


def growth_ratio_from_row(row: np.ndarray, diverged: bool) -> float:
    """`qcar_mj.analysis.verdict.growth_ratio` from the accumulated peaks."""
    if diverged or row[H_SAMPLES] < 10:
        return math.inf
    last, before = row[H_PEAK_LAST], row[H_PEAK_BEFORE]
    return float(last / before) if before > 0 else (math.inf if last > 0 else 0.0)


def metrics_of_trajectory(trajectory, params, window=None) -> tuple[Metrics, float]:
    """The accumulated metrics and growth ratio of a recorded `Trajectory` (for checks
    against `compute_metrics` and `qcar_mj.analysis.verdict.growth_ratio`).

    Parameters
    ----------
    trajectory
        a run of the exact driver (uniformly sampled from t = 0).
    params
        the plant's `VehicleParams` (for the tyre load).
    window
        the metrics window, as for `compute_metrics`.

    Returns
    -------
    tuple[Metrics, float]
        The `Metrics` (units `metric_unit`) and the growth ratio (dimensionless).
    """
    corners, dofs = trajectory.corners, trajectory.dofs
    n_c = len(corners)
    n_d = 0 if is_quarter_car(corners, dofs) else len(dofs)
    t = trajectory.t
    dt = float(t[1] - t[0]) if t.size > 1 else 1.0
    mats, vecs = weighting_matrices(dt)
    row = MetricLayout(n_c, n_d).new_rows(1, [window])[0]
    tyre = tyre_rows(params)
    values = np.stack([trajectory.suspension_deflection_m, trajectory.tyre_deflection_m,
                       trajectory.zs_ddot, trajectory.u_applied, trajectory.u,
                       trajectory.zu_dot - trajectory.zr_dot], axis=-1)  # fmt: skip
    dof_values = trajectory.q_ddot if n_d else np.zeros((t.size, 1))
    scratch = np.zeros(FILTER_STATES + 16 + CORNER_SIGNALS * n_c + DOF_SIGNALS * n_d)
    n_total = t.size if trajectory.status == "completed" else -1
    for k in range(t.size):
        accumulate(row, k, float(t[k]), n_total, n_c, n_d, np.ascontiguousarray(values[k]),
                   np.ascontiguousarray(dof_values[k]), tyre, mats, vecs, scratch)  # fmt: skip
    diverged = trajectory.status != "completed"
    return metrics_from_row(row, corners, dofs), growth_ratio_from_row(row, diverged)


def tyre_rows(params: VehicleParams) -> np.ndarray:
    """The accumulators' ``tyre`` rows of a vehicle, (C, 4): W (N), k_f (N/m), b_f (N s/m),
    unilateral (1) or linear (0); W the plant's static tyre load
    (`VehicleParams.static_tyre_loads_N`)."""
    loads = params.static_tyre_loads_N()
    unilateral = 1.0 if params.tyre == "unilateral" else 0.0
    return np.array([[w, c.k_f, c.b_f, unilateral]
                     for w, c in zip(loads, params.corners, strict=True)])  # fmt: skip

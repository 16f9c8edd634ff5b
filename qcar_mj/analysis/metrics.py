"""Performance metrics of a run: integral error criteria, ride comfort and road holding.

Every function takes sampled signals: ``t`` (s), shape (n,), strictly increasing,
uniformly or non-uniformly spaced, and a signal of the same shape. Nothing here depends
on MuJoCo; `compute_metrics` gathers the lot from a `Trajectory`, for every corner of the
vehicle and, for a vehicle with more than one corner, for the chassis.

Keys and units
--------------
Per corner (suspension deflection d = z_s − z_u, tyre deflection z_u − z_r, m):
ISE/ITSE/IAE/ITAE of both deflections, ``max_suspension_travel`` (peak |d|), sprung
acceleration at the corner (``rms_sprung_acc``, ``peak_sprung_acc``,
``rms_sprung_acc_wk``), ``peak_tyre_load_ratio``, applied force (``rms_control``,
``max_control``), command (``rms_control_command``, ``max_control_command``) and
``airborne_time_fraction`` (the tyre section below). The
**suffix rule** is that of `VehicleParams.flat_dict`: bare keys for a one-corner vehicle
(the quarter car: exactly `CONTRACT_METRIC_KEYS` then `EXTRA_METRIC_KEYS`, in that order),
else ``<key>_<corner>`` (``ise_suspension_fl``, ``max_suspension_travel_rr``). A vehicle
with more than one corner adds, for each chassis dof it has (heave, pitch, roll),
``rms_<dof>_acc``, ``peak_<dof>_acc`` and ``rms_<dof>_acc_wk`` (heave, W_k) or
``rms_<dof>_acc_we`` (pitch, roll, W_e), and ``rms_weighted_acc``, the combined value of
`combined_weighted_rms`. `metric_keys` gives the order, `metric_unit` the unit of any
key (`METRIC_UNITS` holds them without corner suffix): heave and corner accelerations in
m/s^2, pitch and roll accelerations in rad/s^2, ``rms_weighted_acc`` in m/s^2.

Integration and windows
-----------------------
Integrals are the **trapezoidal rule** on the samples (`numpy.trapezoid`), over a window
[t_start_s, t_end_s] that defaults to the whole record. The sampled signal is read as its
linear interpolant: a window edge that falls between two samples gets the interpolated
value of the signal there, and the integrand (e², t·e², ...) is then evaluated at the
samples and the two edges. A window reaching beyond the record is **clipped** to the
record, so a divergent or otherwise partial run (which ends at its last good instant) is
measured over what exists; ``duration_s`` is the length actually used. A window
that does not overlap the record at all gives NaN for every metric (duration 0). Every
metric is taken over the window; the frequency-weighted ones filter the whole record
from its start (the filter's true history) and take the RMS of the output over the
window.

Time weighting
--------------
The paper (Tables 1 and 2) does not say where the weight t of ITSE and ITAE is measured
from. Here it is absolute simulation time, t − ``time_origin_s`` with the origin at
0 s by default: the paper's scenarios, and every qcar_mj run, start at t = 0, so this is
the time since the start of the run, also when a later window is chosen.

NaN
---
A NaN in the data is not an error: it propagates, and the metrics it touches are NaN.
(`numpy.max` propagates NaN, so peaks are NaN too.) A run that diverged is cut before
its values become non-finite, so this arises only with hand-made data.

ISO 2631-1 frequency weightings W_k and W_e
-------------------------------------------
`weighting_system` builds the analog weighting filters of ISO 2631-1:1997, Annex A,
H = H_h·H_l·H_t·H_s (band-limiting high-pass and low-pass, acceleration-velocity
transition, upward step) from the constants of its Table A.2 (`FrequencyWeighting`), as
a cascade of second-order state-space sections (better conditioned than one polynomial).
`W_K` is the vertical weighting (8 states), applied to the heave and to the sprung
acceleration at each corner; `W_E` the rotational weighting (no upward step, 6 states),
applied to the pitch and roll accelerations. The chassis signals are those of the body's
centre of mass, not of a seat: qcar_mj models no seat.

A filter is applied to samples with `scipy.signal.lsim` and linear interpolation of the
input (first-order hold, the matrix exponential of the augmented system): the exact
response of the analog filter to the linear interpolant of the samples, with no
frequency warping (unlike the bilinear transform). lsim needs equal steps; a
non-uniformly sampled record is first resampled by linear interpolation onto the uniform
grid with the median step spanning the record, and the filtered signal is interpolated
back onto the original instants. The only error is that of reading the samples as
piecewise linear: a sine of frequency f sampled with step T is weighted by
(sin(π f T)/(π f T))² ≈ 1 − (π f T)²/3 too little, 0.05 % at 12.5 Hz and 0.8 % at 50 Hz
for the default 1 kHz control rate. The filter starts at rest at the first sample; the
slowest mode of both W_k and W_e is the 0.4 Hz band-limiting high-pass, which decays with
time constant 2 Q1/ω1 ≈ 0.56 s, so a start-up transient (from a signal that does not
start at rest) is below 1e-3 of its size after about 4 s. A run that starts at
equilibrium starts the filter correctly at rest.

Combined weighted acceleration
------------------------------
``rms_weighted_acc`` = sqrt((k_z a_w,z)² + (k_ry a_w,pitch)² + (k_rx a_w,roll)²) (m/s^2),
the root-sum-of-squares of the weighted RMS values with the ISO 2631-1 multiplying
factors for comfort at the seat surface (`COMFORT_K_Z`, `COMFORT_K_RY_M_PER_RAD`,
`COMFORT_K_RX_M_PER_RAD`; a_w,z the W_k-weighted heave, the others W_e-weighted, rad/s^2).
The rotational factors are taken from ISO 2631-1:1997, 8.2.2 / Table 1, **as commonly
quoted**: we could not confirm them against the text of the standard itself. A vehicle
without pitch or roll has no such term.

Tyre load
---------
The coordinates are deviations from static equilibrium (gravity is off in the MJCF), so
F_t + F_b = k_f (z_u − z_r) + b_f (ż_u − ż_r) is the *dynamic* tyre force of a corner,
positive when the tyre is extended (unloaded). `peak_tyre_load_ratio` is max |F_t + F_b|
over the corner's static tyre load W, the plant's (`VehicleParams.static_tyre_loads_N`:
the tyre forces at rest under gravity; (s + m_u) g on a left-right symmetric car, s the
corner's static share of the sprung mass; (m_s + m_u) g for a quarter car), the same W
at which the unilateral tyre lifts off. A value above 1 in extension means a
real wheel would leave the ground; the paper's linear tyre cannot, it pulls the wheel
down in tension instead, so the simulated motion past that point is that of a glued tyre.

With the unilateral tyre (``VehicleParams.tyre = "unilateral"``, read from ``params`` or
else ``trajectory.metadata["tyre"]``) the tyre passes min(F_t + F_b, W) on, so its
`peak_tyre_load_ratio` is max |min(F_t + F_b, W)| / W (at most 1 in extension). For
either tyre, ``airborne_time_fraction`` is the share of the window during which
F_t + F_b > W, i.e. the total contact force W − (F_t + F_b) is negative (the linear
tyre pulls the wheel down: a real wheel would be airborne) or zero with the wheel above
its contact (the unilateral tyre: it is airborne): the integral over the window of the
linear interpolant of the sampled indicator (1 airborne, 0 not), over the window's
length; it is resolved to about one sample per lift-off and touch-down.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator, Mapping, Sequence
from typing import Any

import numpy as np
from scipy import signal

from qcar_mj.analysis.trajectory import Trajectory
from qcar_mj.errors import InputError

#: Standard acceleration of gravity g_n (m/s^2): 3rd CGPM (1901), ISO 80000-3.
STANDARD_GRAVITY_M_PER_S2 = 9.80665

# ISO 2631-1:1997 Annex A, Table A.2, weighting W_k (also ISO 8041-1:2017, Table B.1).
#: Band-limiting high-pass corner f1 (Hz) and quality factor Q1 (2nd-order Butterworth).
WK_F1_HZ = 0.4
WK_Q1 = 1.0 / math.sqrt(2.0)
#: Band-limiting low-pass corner f2 (Hz) and quality factor Q2 (2nd-order Butterworth).
WK_F2_HZ = 100.0
WK_Q2 = 1.0 / math.sqrt(2.0)
#: Acceleration-velocity transition: zero f3 (Hz), pole pair f4 (Hz), Q4.
WK_F3_HZ = 12.5
WK_F4_HZ = 12.5
WK_Q4 = 0.63
#: Upward step: zero pair f5 (Hz), Q5; pole pair f6 (Hz), Q6 (gain (f5/f6)^2 ≈ 0.5 below
#: the step, 1 above it).
WK_F5_HZ = 2.37
WK_Q5 = 0.91
WK_F6_HZ = 3.35
WK_Q6 = 0.91

# ISO 2631-1:1997 Annex A, Table A.2, weighting W_e (rotational vibration, seat surface);
# the same values are the W_e master parameters of ISO 8041-1:2017 in public
# implementations. W_e has no upward step.
#: Band-limiting high-pass corner f1 (Hz) and Q1 (2nd-order Butterworth).
WE_F1_HZ = 0.4
WE_Q1 = 1.0 / math.sqrt(2.0)
#: Band-limiting low-pass corner f2 (Hz) and Q2 (2nd-order Butterworth).
WE_F2_HZ = 100.0
WE_Q2 = 1.0 / math.sqrt(2.0)
#: Acceleration-velocity transition: zero f3 (Hz), pole pair f4 (Hz), Q4.
WE_F3_HZ = 1.0
WE_F4_HZ = 1.0
WE_Q4 = 0.63

# ISO 2631-1:1997, 8.2.2 / Table 1: multiplying factors k for comfort, seated person,
# seat surface. The rotational ones as commonly quoted (not confirmed against the text).
#: Vertical translation z (dimensionless).
COMFORT_K_Z = 1.0
#: Rotation about x, roll (m/rad): turns a rad/s^2 value into an m/s^2 one.
COMFORT_K_RX_M_PER_RAD = 0.63
#: Rotation about y, pitch (m/rad).
COMFORT_K_RY_M_PER_RAD = 0.40

#: The metric keys of the DESIGN.md contract (``qcar-mj run --json``) for a quarter car,
#: in order; for several corners each is per corner, with the corner as suffix.
CONTRACT_METRIC_KEYS = (
    "ise_suspension", "itse_suspension", "iae_suspension", "itae_suspension",
    "ise_tyre", "itse_tyre", "iae_tyre", "itae_tyre",
    "rms_sprung_acc", "max_suspension_travel", "rms_control", "max_control",
)  # fmt: skip
#: Further per-corner metrics qcar_mj reports, in order.
CORNER_EXTRA_METRIC_KEYS = (
    "peak_sprung_acc", "rms_sprung_acc_wk", "peak_tyre_load_ratio",
    "rms_control_command", "max_control_command", "airborne_time_fraction",
)  # fmt: skip
#: Every per-corner metric (bare keys), in order.
CORNER_METRIC_KEYS = CONTRACT_METRIC_KEYS + CORNER_EXTRA_METRIC_KEYS
#: Further metrics of a quarter car, in order (the per-corner ones, then the duration).
EXTRA_METRIC_KEYS = (*CORNER_EXTRA_METRIC_KEYS, "duration_s")
#: Chassis metrics of the DESIGN.md contract, by dof (for a vehicle with several corners),
#: and the combined weighted acceleration after them.
CHASSIS_CONTRACT_METRIC_KEYS = {
    "heave": ("rms_heave_acc",), "pitch": ("rms_pitch_acc",), "roll": ("rms_roll_acc",),
}  # fmt: skip
#: Further chassis metrics, by dof.
CHASSIS_EXTRA_METRIC_KEYS = {
    "heave": ("peak_heave_acc", "rms_heave_acc_wk"),
    "pitch": ("peak_pitch_acc", "rms_pitch_acc_we"),
    "roll": ("peak_roll_acc", "rms_roll_acc_we"),
}
#: Unit of each metric, by key without corner suffix (SI; "-" for a ratio).
METRIC_UNITS: dict[str, str] = {
    "ise_suspension": "m^2 s",
    "itse_suspension": "m^2 s^2",
    "iae_suspension": "m s",
    "itae_suspension": "m s^2",
    "ise_tyre": "m^2 s",
    "itse_tyre": "m^2 s^2",
    "iae_tyre": "m s",
    "itae_tyre": "m s^2",
    "rms_sprung_acc": "m/s^2",
    "max_suspension_travel": "m",
    "rms_control": "N",
    "max_control": "N",
    "peak_sprung_acc": "m/s^2",
    "rms_sprung_acc_wk": "m/s^2",
    "peak_tyre_load_ratio": "-",
    "rms_control_command": "N",
    "max_control_command": "N",
    "airborne_time_fraction": "-",
    "duration_s": "s",
    "rms_heave_acc": "m/s^2",
    "peak_heave_acc": "m/s^2",
    "rms_heave_acc_wk": "m/s^2",
    "rms_pitch_acc": "rad/s^2",
    "peak_pitch_acc": "rad/s^2",
    "rms_pitch_acc_we": "rad/s^2",
    "rms_roll_acc": "rad/s^2",
    "peak_roll_acc": "rad/s^2",
    "rms_roll_acc_we": "rad/s^2",
    "rms_weighted_acc": "m/s^2",
}

_TYRE_PARAMETER_KEYS = ("m_s", "m_u", "k_f", "b_f")
#: Corner keys longest first, so that a suffixed key finds its own base.
_CORNER_KEYS_LONGEST_FIRST = tuple(sorted(CORNER_METRIC_KEYS, key=len, reverse=True))


def is_quarter_car(corners: Sequence[str], dofs: Sequence[str]) -> bool:
    """One corner and heave only: bare per-corner keys and no chassis keys."""
    return len(corners) == 1 and tuple(dofs) == ("heave",)


def metric_keys(corners: Sequence[str], dofs: Sequence[str] = ("heave",)) -> tuple[str, ...]:
    """Every key `compute_metrics` returns for these corners and chassis dofs, in order.

    A quarter car: `CONTRACT_METRIC_KEYS` then `EXTRA_METRIC_KEYS`. Otherwise: each
    contract corner key for every corner (``ise_suspension_fl``, ``ise_suspension_fr``,
    ...), the contract chassis keys of the dofs and ``rms_weighted_acc``, each further
    corner key for every corner, the further chassis keys, ``duration_s``.
    """
    if is_quarter_car(corners, dofs):
        return CONTRACT_METRIC_KEYS + EXTRA_METRIC_KEYS
    keys = [f"{key}{_suffix(corners, c)}" for key in CONTRACT_METRIC_KEYS for c in corners]
    keys += [key for dof in dofs for key in CHASSIS_CONTRACT_METRIC_KEYS[dof]]
    keys.append("rms_weighted_acc")
    keys += [f"{key}{_suffix(corners, c)}" for key in CORNER_EXTRA_METRIC_KEYS for c in corners]
    keys += [key for dof in dofs for key in CHASSIS_EXTRA_METRIC_KEYS[dof]]
    keys.append("duration_s")
    if len(set(keys)) != len(keys):
        raise InputError(f"corner names {list(corners)} make two metric keys the same")
    return tuple(keys)


def metric_unit(key: str) -> str:
    """The unit of a metric key, with or without a corner suffix (``max_control_rr``: N).

    Raises:
        ValueError: not a metric key.
    """
    if key in METRIC_UNITS:
        return METRIC_UNITS[key]
    for base in _CORNER_KEYS_LONGEST_FIRST:
        if key.startswith(f"{base}_") and key[len(base) + 1 :].isidentifier():
            return METRIC_UNITS[base]
    raise ValueError(f"unknown metric '{key}' (known: {', '.join(METRIC_UNITS)})")


def _suffix(corners: Sequence[str], corner: str) -> str:
    """The suffix rule of `VehicleParams.flat_dict`: none for one corner, else _<corner>."""
    return "" if len(corners) == 1 else f"_{corner}"


# --------------------------------------------------------------------------- windows


def _window(
    t: np.ndarray, x: np.ndarray, t_start_s: float | None, t_end_s: float | None
) -> tuple[np.ndarray, np.ndarray]:
    """The samples of ``x`` in the clipped window, with interpolated edge values.

    Returns ``(t_w, x_w)``, both shape (m,): m = 0 if the window misses the record,
    m = 1 if it touches it in one instant, else the edges and the samples between them.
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


# --------------------------------------------------------------------------- integral criteria


def ise(
    t: np.ndarray, e: np.ndarray, *, t_start_s: float | None = None, t_end_s: float | None = None
) -> float:
    """Integral of squared error, ∫ e² dt over the window (unit of e² times s).

    Args:
        t: sample instants (s), shape (n,), strictly increasing.
        e: error signal at ``t``, shape (n,).
        t_start_s, t_end_s: the window (s); None means the record's own start or end.
    """
    t_w, e_w = _window(t, e, t_start_s, t_end_s)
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
    t_w, e_w = _window(t, e, t_start_s, t_end_s)
    return _trapezoid(t_w, (t_w - time_origin_s) * e_w**2)


def iae(
    t: np.ndarray, e: np.ndarray, *, t_start_s: float | None = None, t_end_s: float | None = None
) -> float:
    """Integral of absolute error, ∫ |e| dt (unit of e times s). Arguments as `ise`."""
    t_w, e_w = _window(t, e, t_start_s, t_end_s)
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
    t_w, e_w = _window(t, e, t_start_s, t_end_s)
    return _trapezoid(t_w, (t_w - time_origin_s) * np.abs(e_w))


def rms(
    t: np.ndarray, x: np.ndarray, *, t_start_s: float | None = None, t_end_s: float | None = None
) -> float:
    """Time root-mean-square, sqrt(∫ x² dt / (t_end − t_start)) (unit of x).

    Trapezoidal, so correct for non-uniform sampling. NaN if the clipped window has no
    length. Arguments as `ise`.
    """
    t_w, x_w = _window(t, x, t_start_s, t_end_s)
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
    _, x_w = _window(t, x, t_start_s, t_end_s)
    if x_w.size == 0:
        return math.nan
    return float(np.max(np.abs(x_w)))


# --------------------------------------------------------------------------- ISO 2631-1 weightings


@dataclasses.dataclass(frozen=True)
class FrequencyWeighting:
    """The constants of one ISO 2631-1:1997 Annex A frequency weighting (Table A.2).

    Frequencies in Hz, quality factors dimensionless. H_h (f1, Q1) and H_l (f2, Q2) are
    the band limits, H_t (f3, f4, Q4) the acceleration-velocity transition, H_s (f5, Q5,
    f6, Q6) the upward step, absent when ``f5_hz`` is None (then Q5, f6, Q6 must be too).
    """

    name: str
    f1_hz: float
    q1: float
    f2_hz: float
    q2: float
    f3_hz: float
    f4_hz: float
    q4: float
    f5_hz: float | None = None
    q5: float | None = None
    f6_hz: float | None = None
    q6: float | None = None

    def __post_init__(self) -> None:
        step = (self.f5_hz, self.q5, self.f6_hz, self.q6)
        if any(v is None for v in step) and not all(v is None for v in step):
            raise ValueError(f"weighting {self.name}: give all of f5, Q5, f6, Q6 or none")

    @property
    def has_upward_step(self) -> bool:
        return self.f5_hz is not None


#: ISO 2631-1 W_k: vertical whole-body vibration (the ``WK_*`` constants).
W_K = FrequencyWeighting(
    "W_k", WK_F1_HZ, WK_Q1, WK_F2_HZ, WK_Q2, WK_F3_HZ, WK_F4_HZ, WK_Q4,
    WK_F5_HZ, WK_Q5, WK_F6_HZ, WK_Q6,
)  # fmt: skip
#: ISO 2631-1 W_e: rotational vibration, seat surface (the ``WE_*`` constants).
W_E = FrequencyWeighting(
    "W_e", WE_F1_HZ, WE_Q1, WE_F2_HZ, WE_Q2, WE_F3_HZ, WE_F4_HZ, WE_Q4,
)  # fmt: skip


def _omega(frequency_hz: float) -> float:
    return 2.0 * math.pi * frequency_hz


def _sections(weighting: FrequencyWeighting) -> list[tuple[list[float], list[float]]]:
    """The factors of a weighting as (numerator, denominator) in descending powers of s."""
    w = weighting
    w1, w2, w3, w4 = map(_omega, (w.f1_hz, w.f2_hz, w.f3_hz, w.f4_hz))
    sections = [
        # H_h = s² / (s² + ω1 s/Q1 + ω1²)
        ([1.0, 0.0, 0.0], [1.0, w1 / w.q1, w1**2]),
        # H_l = ω2² / (s² + ω2 s/Q2 + ω2²)
        ([w2**2], [1.0, w2 / w.q2, w2**2]),
        # H_t = (1 + s/ω3) / (1 + s/(Q4 ω4) + s²/ω4²), scaled to a monic denominator
        ([w4**2 / w3, w4**2], [1.0, w4 / w.q4, w4**2]),
    ]
    if w.has_upward_step:
        w5, w6 = _omega(w.f5_hz), _omega(w.f6_hz)
        # H_s = (s² + ω5 s/Q5 + ω5²) / (s² + ω6 s/Q6 + ω6²), i.e. (ω5/ω6)² times the
        # standard's (1 + s/(Q5 ω5) + s²/ω5²) / (1 + s/(Q6 ω6) + s²/ω6²)
        sections.append(([1.0, w5 / w.q5, w5**2], [1.0, w6 / w.q6, w6**2]))
    return sections


def weighting_system(weighting: FrequencyWeighting) -> signal.StateSpace:
    """An analog ISO 2631-1 weighting filter as a SISO `scipy.signal.StateSpace`.

    Its second-order sections (`FrequencyWeighting`) in series, two states each (8 for
    W_k, 6 for W_e). Input and output in the same unit (m/s^2 or rad/s^2).
    """
    a = np.zeros((0, 0))
    b = np.zeros((0, 1))
    c = np.zeros((1, 0))
    d = np.ones((1, 1))
    for num, den in _sections(weighting):
        a2, b2, c2, d2 = signal.tf2ss(num, den)
        # Series connection: the section's input is the cascade's output so far.
        a = np.block([[a, np.zeros((a.shape[0], a2.shape[1]))], [b2 @ c, a2]])
        b = np.vstack([b, b2 @ d])
        c = np.hstack([d2 @ c, c2])
        d = d2 @ d
    return signal.StateSpace(a, b, c, d)


def weighting_frequency_response(
    weighting: FrequencyWeighting, frequency_hz: float | np.ndarray
) -> np.ndarray:
    """Complex frequency response H(j 2π f) of `weighting_system` (dimensionless).

    Args:
        weighting: `W_K`, `W_E` or other constants.
        frequency_hz: frequencies f (Hz), any shape.

    Returns:
        Complex array of the shape of ``frequency_hz``.
    """
    system = weighting_system(weighting)
    f = np.asarray(frequency_hz, dtype=float)
    identity = np.eye(system.A.shape[0])
    out = np.empty(f.shape, dtype=complex)
    for index, f_hz in np.ndenumerate(f):
        s = 1j * _omega(float(f_hz))
        x = np.linalg.solve(s * identity - system.A, system.B)
        out[index] = (system.C @ x + system.D)[0, 0]
    return out


def _is_uniform(t: np.ndarray) -> bool:
    """The equal-spacing test `scipy.signal.lsim` applies."""
    steps = np.diff(t)
    return bool(np.allclose(steps, steps[0]))


def weighted_signal(weighting: FrequencyWeighting, t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """The frequency-weighted signal, shape (n,), at the instants ``t`` (unit of x).

    The analog filter, at rest at ``t[0]``, driven by the linear interpolant of the
    samples (`scipy.signal.lsim`, first-order hold; non-uniform records resampled, see
    the module docstring).

    Args:
        weighting: `W_K`, `W_E` or other constants.
        t: sample instants (s), shape (n,), strictly increasing.
        x: the unweighted acceleration at ``t`` (m/s^2 or rad/s^2), shape (n,).
    """
    t = np.asarray(t, dtype=float)
    a = np.asarray(x, dtype=float)
    _window(t, a, None, None)  # validates shapes and ordering
    if t.size < 2:
        return np.zeros_like(a)
    system = weighting_system(weighting)
    if _is_uniform(t):
        _, a_w, _ = signal.lsim(system, a, t - t[0], interp=True)
        return np.asarray(a_w, dtype=float)
    span_s = t[-1] - t[0]
    n_grid = math.ceil(span_s / float(np.median(np.diff(t)))) + 1
    grid = np.linspace(0.0, span_s, n_grid)
    _, a_w_grid, _ = signal.lsim(system, np.interp(grid, t - t[0], a), grid, interp=True)
    return np.interp(t - t[0], grid, a_w_grid)


def weighted_rms(
    weighting: FrequencyWeighting,
    t: np.ndarray,
    x: np.ndarray,
    *,
    t_start_s: float | None = None,
    t_end_s: float | None = None,
) -> float:
    """ISO 2631-1 frequency-weighted RMS a_w over the window (unit of x).

    The whole record is filtered from its start (so the window sees the filter's true
    history), then `rms` is taken over the window. Arguments as `weighted_signal` and
    `ise`.
    """
    return rms(t, weighted_signal(weighting, t, x), t_start_s=t_start_s, t_end_s=t_end_s)


def wk_weighting_system() -> signal.StateSpace:
    """The analog ISO 2631-1 W_k filter (8 states; m/s^2 in and out): `weighting_system`
    of `W_K` (band-limiting high-pass H_h and low-pass H_l, acceleration-velocity
    transition H_t, upward step H_s; constants ``WK_*`` of ISO 2631-1:1997, Table A.2)."""
    return weighting_system(W_K)


def we_weighting_system() -> signal.StateSpace:
    """The analog ISO 2631-1 W_e filter (6 states; rad/s^2 in and out): `weighting_system`
    of `W_E` (H_h, H_l, H_t, no upward step; constants ``WE_*``, Table A.2)."""
    return weighting_system(W_E)


def wk_frequency_response(frequency_hz: float | np.ndarray) -> np.ndarray:
    """W_k(j 2π f) (dimensionless), shape of ``frequency_hz`` (Hz); its magnitude is the
    factor of ISO 2631-1 Table 3 (e.g. ≈ 0.482 at 1 Hz, ≈ 1.054 at 6.3 Hz)."""
    return weighting_frequency_response(W_K, frequency_hz)


def we_frequency_response(frequency_hz: float | np.ndarray) -> np.ndarray:
    """W_e(j 2π f) (dimensionless), shape of ``frequency_hz`` (Hz); magnitude ≈ 0.862 at
    0.5 Hz, 0.880 at 1 Hz, 0.512 at 2 Hz, 0.253 at 4 Hz (about 1/f above 1 Hz)."""
    return weighting_frequency_response(W_E, frequency_hz)


def wk_weighted_acceleration(t: np.ndarray, acceleration_m_per_s2: np.ndarray) -> np.ndarray:
    """The W_k-weighted acceleration a_w(t) (m/s^2), shape (n,): `weighted_signal` of
    `W_K`. ``t`` (s) and the acceleration (m/s^2) have shape (n,)."""
    return weighted_signal(W_K, t, acceleration_m_per_s2)


def wk_weighted_rms(
    t: np.ndarray,
    acceleration_m_per_s2: np.ndarray,
    *,
    t_start_s: float | None = None,
    t_end_s: float | None = None,
) -> float:
    """ISO 2631-1 W_k-weighted RMS acceleration a_w (m/s^2) over the window
    (`weighted_rms` of `W_K`)."""
    return weighted_rms(W_K, t, acceleration_m_per_s2, t_start_s=t_start_s, t_end_s=t_end_s)


def we_weighted_rms(
    t: np.ndarray,
    acceleration_rad_per_s2: np.ndarray,
    *,
    t_start_s: float | None = None,
    t_end_s: float | None = None,
) -> float:
    """ISO 2631-1 W_e-weighted RMS angular acceleration (rad/s^2) over the window
    (`weighted_rms` of `W_E`)."""
    return weighted_rms(W_E, t, acceleration_rad_per_s2, t_start_s=t_start_s, t_end_s=t_end_s)


def combined_weighted_rms(
    heave_m_per_s2: float,
    pitch_rad_per_s2: float | None = None,
    roll_rad_per_s2: float | None = None,
) -> float:
    """sqrt((k_z a_w,z)² + (k_ry a_w,pitch)² + (k_rx a_w,roll)²) (m/s^2).

    Args:
        heave_m_per_s2: W_k-weighted RMS heave acceleration a_w,z (m/s^2).
        pitch_rad_per_s2, roll_rad_per_s2: W_e-weighted RMS pitch and roll accelerations
            (rad/s^2); None for a vehicle without that dof (no term).

    The factors are `COMFORT_K_Z`, `COMFORT_K_RY_M_PER_RAD` (pitch, about y) and
    `COMFORT_K_RX_M_PER_RAD` (roll, about x), ISO 2631-1:1997, 8.2.2 / Table 1, the
    rotational ones as commonly quoted (not confirmed against the standard's text).
    """
    terms = [COMFORT_K_Z * heave_m_per_s2]
    if pitch_rad_per_s2 is not None:
        terms.append(COMFORT_K_RY_M_PER_RAD * pitch_rad_per_s2)
    if roll_rad_per_s2 is not None:
        terms.append(COMFORT_K_RX_M_PER_RAD * roll_rad_per_s2)
    return math.sqrt(sum(term**2 for term in terms))


#: Per chassis dof: the weighting and the suffix of its weighted-RMS key.
_CHASSIS_WEIGHTING = {"heave": (W_K, "wk"), "pitch": (W_E, "we"), "roll": (W_E, "we")}


# --------------------------------------------------------------------------- tyre load


def _mapping_tyre_parameters(source: Any) -> dict[str, float]:
    """k_f, b_f and the static load W = (m_s + m_u) g of one corner's parameters."""
    mapping = source.as_dict() if hasattr(source, "as_dict") else source
    try:
        p = {key: float(mapping[key]) for key in _TYRE_PARAMETER_KEYS}
    except KeyError as missing:
        raise InputError(f"plant parameters lack {missing.args[0]!r}") from None
    return {"k_f": p["k_f"], "b_f": p["b_f"],
            "static_load_N": (p["m_s"] + p["m_u"]) * STANDARD_GRAVITY_M_PER_S2}  # fmt: skip


def _tyre_parameters(trajectory: Trajectory, params: Any) -> list[dict[str, float]]:
    """Per corner of ``trajectory``: k_f (N/m), b_f (N s/m) and the static tyre load W
    (N): from a `VehicleParams` its `static_tyre_loads_N` (the plant's), otherwise
    (m_s + m_u) g with m_s the corner's static sprung share."""
    source = params if params is not None else trajectory.metadata.get("params")
    corners = trajectory.corners
    if source is None:
        raise InputError(
            "the tyre load needs the plant parameters: the trajectory has no "
            "metadata['params']; pass params="
        )
    if hasattr(source, "quarter_car"):  # a VehicleParams: each corner's quarter car
        if tuple(source.corner_names) != corners:
            raise InputError(
                f"the parameters' corners {list(source.corner_names)} are not the "
                f"trajectory's {list(corners)}"
            )
        loads = source.static_tyre_loads_N()
        return [{"k_f": c.k_f, "b_f": c.b_f, "static_load_N": float(w)}
                for c, w in zip(source.corners, loads, strict=True)]  # fmt: skip
    if isinstance(source, Sequence) and not isinstance(source, str):
        if len(source) != len(corners):
            raise InputError(f"{len(source)} sets of corner parameters for {len(corners)} corners")
        return [_mapping_tyre_parameters(p) for p in source]
    if len(corners) != 1:
        raise InputError(
            f"the tyre load of {len(corners)} corners needs params= a VehicleParams (the "
            "static corner loads need the geometry) or one parameter set per corner"
        )
    return [_mapping_tyre_parameters(source)]


def tyre_load_ratio(trajectory: Trajectory, params: Any = None) -> np.ndarray:
    """Signed dynamic tyre load over static load per corner, (F_t + F_b) / W.

    F_t = k_f (z_u − z_r), F_b = b_f (ż_u − ż_r) (N), positive when the tyre unloads;
    W the static tyre load (N): `VehicleParams.static_tyre_loads_N`, the plant's, or
    (m_s + m_u) g for one corner's parameters (g = `STANDARD_GRAVITY_M_PER_S2`; m_s for a
    quarter car). A value above 1 means a real
    wheel would lift off (the model's linear tyre holds it in tension instead).

    Args:
        trajectory: the run.
        params: the *plant's* parameters: a `VehicleParams` with the trajectory's
            corners; for one corner also a `QuarterCarParams` or a mapping with ``m_s``,
            ``m_u``, ``k_f``, ``b_f``; or a sequence of those, one per corner, each
            ``m_s`` the corner's static sprung share. None reads
            ``trajectory.metadata["params"]`` (one corner only).

    Returns:
        Shape (n, C), dimensionless, corners in the trajectory's order.

    Raises:
        InputError: no parameters given or found, one of the four missing, or parameters
            that do not fit the trajectory's corners.
    """
    out = np.empty_like(trajectory.zu)
    for i, p in enumerate(_tyre_parameters(trajectory, params)):
        force_n = p["k_f"] * trajectory.tyre_deflection_m[:, i] + p["b_f"] * (
            trajectory.zu_dot[:, i] - trajectory.zr_dot[:, i]
        )
        out[:, i] = force_n / p["static_load_N"]
    return out


def airborne_indicator(signed_ratio: np.ndarray) -> np.ndarray:
    """1 where the dynamic tyre force exceeds the static load (signed ratio > 1: the
    wheel is, or with the linear tyre would be, off the road), else 0; NaN stays NaN."""
    ratio = np.asarray(signed_ratio, dtype=float)
    return np.where(np.isnan(ratio), np.nan, (ratio > 1.0).astype(float))


def _tyre_law(trajectory: Trajectory, params: Any) -> str:
    """The plant's tyre law: ``params.tyre`` if it has one, else the trajectory's."""
    law = getattr(params, "tyre", None)
    return law if law is not None else str(trajectory.metadata.get("tyre", "linear"))


# --------------------------------------------------------------------------- the summary


@dataclasses.dataclass(frozen=True)
class Metrics:
    """The metrics of one run over one window: key -> value, in `metric_keys` order.

    Units by `metric_unit`. Suspension deflection is z_s − z_u, tyre deflection
    z_u − z_r (m); "control" is the force the actuator applied (``u_applied``),
    "control_command" the controller output ``u``. Criteria are those of the paper's
    Tables 1 and 2; the rest are usual ride (ISO 2631-1) and road-holding measures.

    A metric reads as an attribute (``metrics.rms_control``, ``metrics.ise_suspension_fl``)
    or by key (``metrics["rms_weighted_acc"]``); `as_dict` gives them all in order.

    Attributes:
        values: (key, value) pairs, in order; a mapping is accepted and converted.
        corners, dofs: the vehicle's corners and chassis dofs.
    """

    values: tuple[tuple[str, float], ...]
    corners: tuple[str, ...] = ("fl",)
    dofs: tuple[str, ...] = ("heave",)

    def __post_init__(self) -> None:
        items = self.values.items() if isinstance(self.values, Mapping) else self.values
        pairs = tuple((str(key), float(value)) for key, value in items)
        by_key = dict(pairs)
        if len(by_key) != len(pairs):
            raise ValueError("a metric key is given twice")
        object.__setattr__(self, "values", pairs)
        object.__setattr__(self, "corners", tuple(self.corners))
        object.__setattr__(self, "dofs", tuple(self.dofs))
        object.__setattr__(self, "_by_key", by_key)  # not a field: a lookup table

    def __getattr__(self, name: str) -> float:
        # Called only when normal lookup fails: a metric key, or a true AttributeError.
        by_key = self.__dict__.get("_by_key")
        if by_key is not None and name in by_key:
            return by_key[name]
        raise AttributeError(f"'{type(self).__name__}' object has no metric or attribute '{name}'")

    def __getitem__(self, key: str) -> float:
        return self._by_key[key]

    def __contains__(self, key: object) -> bool:
        return key in self._by_key

    def __iter__(self) -> Iterator[str]:
        return iter(self._by_key)

    def __len__(self) -> int:
        return len(self.values)

    def as_dict(self) -> dict[str, float]:
        """Every metric by key, in `metric_keys` order (a quarter car: `CONTRACT_METRIC_KEYS`
        then `EXTRA_METRIC_KEYS`)."""
        return dict(self.values)

    def replace(self, **changes: float) -> Metrics:
        """A copy with the metrics ``changes`` (by key) set, in the same order.

        Raises:
            KeyError: a key this `Metrics` does not have.
        """
        unknown = [key for key in changes if key not in self._by_key]
        if unknown:
            raise KeyError(f"no metric '{unknown[0]}'")
        values = tuple((key, changes.get(key, value)) for key, value in self.values)
        return dataclasses.replace(self, values=values)

    def corner(self, corner: str) -> dict[str, float]:
        """The per-corner metrics of one corner, by bare key (`CORNER_METRIC_KEYS`)."""
        if corner not in self.corners:
            raise KeyError(f"no corner '{corner}' (corners: {', '.join(self.corners)})")
        suffix = _suffix(self.corners, corner)
        return {key: self._by_key[f"{key}{suffix}"] for key in CORNER_METRIC_KEYS}


def _window_duration_s(t: np.ndarray, t_start_s: float | None, t_end_s: float | None) -> float:
    t_w, _ = _window(t, t, t_start_s, t_end_s)
    return float(t_w[-1] - t_w[0]) if t_w.size else 0.0


def _corner_metrics(
    t: np.ndarray,
    trajectory: Trajectory,
    tyre_ratio: np.ndarray,
    index: int,
    span: dict[str, float | None],
    time_origin_s: float,
    unilateral: bool = False,
    duration_s: float = math.nan,
) -> dict[str, float]:
    """The per-corner metrics of column ``index``, by bare key (`CORNER_METRIC_KEYS`)."""
    suspension = trajectory.suspension_deflection_m[:, index]
    tyre = trajectory.tyre_deflection_m[:, index]
    sprung_acc = trajectory.zs_ddot[:, index]
    applied = trajectory.u_applied[:, index]
    command = trajectory.u[:, index]
    ratio = tyre_ratio[:, index]
    # the unilateral tyre passes min(F, W) on: its load ratio is that of the clipped force
    transmitted = np.where(ratio > 1.0, 1.0, ratio) if unilateral else ratio
    airborne = iae(t, airborne_indicator(ratio), **span)
    return {
        "ise_suspension": ise(t, suspension, **span),
        "itse_suspension": itse(t, suspension, **span, time_origin_s=time_origin_s),
        "iae_suspension": iae(t, suspension, **span),
        "itae_suspension": itae(t, suspension, **span, time_origin_s=time_origin_s),
        "ise_tyre": ise(t, tyre, **span),
        "itse_tyre": itse(t, tyre, **span, time_origin_s=time_origin_s),
        "iae_tyre": iae(t, tyre, **span),
        "itae_tyre": itae(t, tyre, **span, time_origin_s=time_origin_s),
        "rms_sprung_acc": rms(t, sprung_acc, **span),
        "max_suspension_travel": peak(t, suspension, **span),
        "rms_control": rms(t, applied, **span),
        "max_control": peak(t, applied, **span),
        "peak_sprung_acc": peak(t, sprung_acc, **span),
        "rms_sprung_acc_wk": wk_weighted_rms(t, sprung_acc, **span),
        "peak_tyre_load_ratio": peak(t, transmitted, **span),
        "rms_control_command": rms(t, command, **span),
        "max_control_command": peak(t, command, **span),
        "airborne_time_fraction": airborne / duration_s if duration_s > 0.0 else math.nan,
    }


def _chassis_metrics(
    t: np.ndarray, trajectory: Trajectory, span: dict[str, float | None]
) -> dict[str, float]:
    """RMS, peak and weighted RMS of each chassis acceleration, and the combined value."""
    out: dict[str, float] = {}
    weighted: dict[str, float] = {}
    for dof in trajectory.dofs:
        acceleration = trajectory.chassis(f"{dof}_ddot")
        weighting, tag = _CHASSIS_WEIGHTING[dof]
        out[f"rms_{dof}_acc"] = rms(t, acceleration, **span)
        out[f"peak_{dof}_acc"] = peak(t, acceleration, **span)
        weighted[dof] = out[f"rms_{dof}_acc_{tag}"] = weighted_rms(
            weighting, t, acceleration, **span
        )
    out["rms_weighted_acc"] = combined_weighted_rms(
        weighted["heave"], weighted.get("pitch"), weighted.get("roll")
    )
    return out


def compute_metrics(
    trajectory: Trajectory,
    params: Any = None,
    window: tuple[float | None, float | None] | None = None,
    *,
    time_origin_s: float = 0.0,
) -> Metrics:
    """All metrics of ``trajectory`` over ``window``: per corner, and of the chassis for
    a vehicle with more than one corner (keys `metric_keys`, units `metric_unit`).

    Args:
        trajectory: the run; a partial one (``status`` not ``"completed"``) is measured
            over the instants it has.
        params: the plant's parameters for the tyre load (see `tyre_load_ratio`); None
            reads ``trajectory.metadata["params"]`` (one corner only).
        window: ``(t_start_s, t_end_s)`` (s), either None for the record's own end;
            None for the whole run. Clipped to the record.
        time_origin_s: origin of the weight t in ITSE and ITAE (s).

    Raises:
        InputError: no or unfitting plant parameters (see `tyre_load_ratio`).
        ValueError: an empty window (t_start_s >= t_end_s).
    """
    t_start_s, t_end_s = (None, None) if window is None else window
    span = {"t_start_s": t_start_s, "t_end_s": t_end_s}
    t = trajectory.t
    corners, dofs = trajectory.corners, trajectory.dofs
    keys = metric_keys(corners, dofs)
    tyre_ratio = tyre_load_ratio(trajectory, params)
    unilateral = _tyre_law(trajectory, params) == "unilateral"
    duration = _window_duration_s(t, t_start_s, t_end_s)
    values: dict[str, float] = {}
    for index, corner in enumerate(corners):
        suffix = _suffix(corners, corner)
        for key, value in _corner_metrics(
            t, trajectory, tyre_ratio, index, span, time_origin_s, unilateral, duration
        ).items():
            values[f"{key}{suffix}"] = value
    if not is_quarter_car(corners, dofs):
        values.update(_chassis_metrics(t, trajectory, span))
    values["duration_s"] = duration
    return Metrics(tuple((key, values[key]) for key in keys), corners=corners, dofs=dofs)


def format_metrics_table(rows: Mapping[str, Metrics], keys: Sequence[str] | None = None) -> str:
    """A Markdown table: one row per run (the mapping's keys), one column per metric.

    Args:
        rows: label -> `Metrics`, in the order to print.
        keys: metric keys to show, in order; None shows every key of the rows (in
            `Metrics.as_dict` order, first row first). A row without a key shows "–".

    Returns:
        The table, header with units (`metric_unit`), values to 4 significant figures,
        ending in a newline.

    Raises:
        ValueError: a key no row has.
    """
    tables = [metrics.as_dict() for metrics in rows.values()]
    known = list(dict.fromkeys(key for values in tables for key in values))
    keys = known if keys is None else list(keys)
    unknown = [key for key in keys if key not in known]
    if unknown:
        raise ValueError(f"unknown metric '{unknown[0]}' (known: {', '.join(known)})")
    lines = [
        "| run | " + " | ".join(f"{key} ({metric_unit(key)})" for key in keys) + " |",
        "|---|" + "---:|" * len(keys),
    ]
    for label, values in zip(rows, tables, strict=True):
        cells = (f"{values[k]:.4g}" if k in values else "–" for k in keys)
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"

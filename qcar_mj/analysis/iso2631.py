"""ISO 2631-1 frequency weightings W_k and W_e, and the weighted accelerations of a run.

`weighting_system` builds the analog weighting filters of ISO 2631-1:1997, Annex A,
H = H_h·H_l·H_t·H_s (band-limiting high-pass and low-pass, acceleration-velocity
transition, upward step) from the constants of its Table A.2 (`FrequencyWeighting`), as
a cascade of second-order state-space sections (better conditioned than one polynomial).
`W_K` is the vertical weighting (8 states), applied to the heave and to the sprung
acceleration at each corner; `W_E` the rotational weighting (no upward step, 6 states),
applied to the pitch and roll accelerations. The chassis signals are those of the body's
centre of mass, not of a seat: qcar_mj models no seat. Frequencies are in Hz, quality
factors dimensionless; a filter's input and output have the same unit (m/s^2 or
rad/s^2); signals are sampled at ``t`` (s), shape (n,), like `qcar_mj.analysis.criteria`.

Applying a filter
-----------------
A filter is applied to samples as `scipy.signal.lsim` applies it, with linear
interpolation of the input (first-order hold, the matrix exponential of the augmented
system; `qcar_mj.analysis.hold_filter` gives lsim's numbers bit for bit without its
Python loop, and neither needs ``scipy.signal``): the exact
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
equilibrium starts the filter correctly at rest. A weighted RMS filters the whole record
from its start (the filter's true history) and takes the RMS of the output over the
window (`qcar_mj.analysis.criteria.rms`).

Combined weighted acceleration
------------------------------
`combined_weighted_rms` = sqrt((k_z a_w,z)² + (k_ry a_w,pitch)² + (k_rx a_w,roll)²)
(m/s^2), the root-sum-of-squares of the weighted RMS values with the ISO 2631-1
multiplying factors for comfort at the seat surface (`COMFORT_K_Z`,
`COMFORT_K_RY_M_PER_RAD`, `COMFORT_K_RX_M_PER_RAD`; a_w,z the W_k-weighted heave, the
others W_e-weighted, rad/s^2). The rotational factors are taken from ISO 2631-1:1997,
8.2.2 / Table 1, **as commonly quoted**: we could not confirm them against the text of
the standard itself. A vehicle without pitch or roll has no such term.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import math
from typing import TYPE_CHECKING

import numpy as np

from qcar_mj.analysis.criteria import rms, window_samples
from qcar_mj.analysis.hold_filter import lsim_hold

if TYPE_CHECKING:
    from scipy import signal

__all__ = [
    "COMFORT_K_RX_M_PER_RAD",
    "COMFORT_K_RY_M_PER_RAD",
    "COMFORT_K_Z",
    "WE_F1_HZ",
    "WE_F2_HZ",
    "WE_F3_HZ",
    "WE_F4_HZ",
    "WE_Q1",
    "WE_Q2",
    "WE_Q4",
    "WK_F1_HZ",
    "WK_F2_HZ",
    "WK_F3_HZ",
    "WK_F4_HZ",
    "WK_F5_HZ",
    "WK_F6_HZ",
    "WK_Q1",
    "WK_Q2",
    "WK_Q4",
    "WK_Q5",
    "WK_Q6",
    "W_E",
    "W_K",
    "FrequencyWeighting",
    "combined_weighted_rms",
    "we_frequency_response",
    "we_weighted_rms",
    "we_weighting_system",
    "weighted_rms",
    "weighted_signal",
    "weighting_frequency_response",
    "weighting_matrices",
    "weighting_system",
    "wk_frequency_response",
    "wk_weighted_acceleration",
    "wk_weighted_rms",
    "wk_weighting_system",
]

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


def _section_matrices(num: list[float], den: list[float]) -> tuple[np.ndarray, ...]:
    """(A, B, C, D) of one section, ``scipy.signal.tf2ss``'s controller canonical form
    with its arithmetic (for a monic denominator of degree ≥ 1 and a numerator no longer
    than it, as `_sections` gives): the same numbers without importing ``scipy.signal``."""
    den_a = np.asarray(den, dtype=float)
    if den_a[0] != 1.0 or len(num) > len(den):
        raise ValueError(f"section {num}/{den}: need a monic denominator, a proper fraction")
    K = len(den_a)
    row = np.asarray([num], dtype=float)
    row = np.hstack((np.zeros((1, K - row.shape[1])), row))  # padded as tf2ss pads
    A = np.r_[-np.array([den_a[1:]]), np.eye(K - 2, K - 1)]
    B = np.eye(K - 1, 1)
    C = row[:, 1:] - np.outer(row[:, 0], den_a[1:])
    D = np.atleast_2d(row[:, 0]).reshape((C.shape[0], B.shape[1]))
    return A, B, C, D


@functools.cache
def weighting_matrices(weighting: FrequencyWeighting) -> tuple[np.ndarray, ...]:
    """(A, B, C, D) of `weighting_system`, shapes (s, s), (s, 1), (1, s), (1, 1): its
    second-order sections (`FrequencyWeighting`) in series, two states each (8 for W_k, 6
    for W_e). Input and output in the same unit (m/s^2 or rad/s^2). Read-only arrays."""
    a = np.zeros((0, 0))
    b = np.zeros((0, 1))
    c = np.zeros((1, 0))
    d = np.ones((1, 1))
    for num, den in _sections(weighting):
        a2, b2, c2, d2 = _section_matrices(num, den)
        # Series connection: the section's input is the cascade's output so far.
        a = np.block([[a, np.zeros((a.shape[0], a2.shape[1]))], [b2 @ c, a2]])
        b = np.vstack([b, b2 @ d])
        c = np.hstack([d2 @ c, c2])
        d = d2 @ d
    for matrix in (a, b, c, d):
        matrix.flags.writeable = False
    return a, b, c, d


def weighting_system(weighting: FrequencyWeighting) -> signal.StateSpace:
    """An analog ISO 2631-1 weighting filter as a SISO `scipy.signal.StateSpace` (its
    matrices `weighting_matrices`; imports ``scipy.signal``, which the metrics do not)."""
    from scipy import signal

    return signal.StateSpace(*(np.array(m) for m in weighting_matrices(weighting)))


def weighting_frequency_response(
    weighting: FrequencyWeighting, frequency_hz: float | np.ndarray
) -> np.ndarray:
    """Complex frequency response H(j 2π f) of `weighting_system` (dimensionless).

    Parameters
    ----------
    weighting
        `W_K`, `W_E` or other constants.
    frequency_hz
        frequencies f (Hz), any shape.

    Returns
    -------
    np.ndarray
        Complex array of the shape of ``frequency_hz``.
    """
    A, B, C, D = weighting_matrices(weighting)
    f = np.asarray(frequency_hz, dtype=float)
    identity = np.eye(A.shape[0])
    out = np.empty(f.shape, dtype=complex)
    for index, f_hz in np.ndenumerate(f):
        s = 1j * _omega(float(f_hz))
        x = np.linalg.solve(s * identity - A, B)
        out[index] = (C @ x + D)[0, 0]
    return out


def _is_uniform(t: np.ndarray) -> bool:
    """The equal-spacing test `scipy.signal.lsim` applies."""
    steps = np.diff(t)
    return bool(np.allclose(steps, steps[0]))


def weighted_signal(weighting: FrequencyWeighting, t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """The frequency-weighted signal, shape (n,), at the instants ``t`` (unit of x).

    The analog filter, at rest at ``t[0]``, driven by the linear interpolant of the
    samples (`scipy.signal.lsim`, first-order hold; non-uniform records resampled, see
    the module docstring). Fewer than two samples give zeros.

    Parameters
    ----------
    weighting
        `W_K`, `W_E` or other constants.
    t
        sample instants (s), shape (n,), strictly increasing.
    x
        the unweighted acceleration at ``t`` (m/s^2 or rad/s^2), shape (n,).
    """
    t = np.asarray(t, dtype=float)
    a = np.asarray(x, dtype=float)
    window_samples(t, a, None, None)  # validates shapes and ordering
    if t.size < 2:
        return np.zeros_like(a)
    key = (weighting, t.size, _digest(t), _digest(a))
    if key not in _RECENT:
        if len(_RECENT) >= RECENT_SIGNALS:
            del _RECENT[next(iter(_RECENT))]  # the oldest
        _RECENT[key] = _filtered(weighting, t, a)
    return _RECENT[key].copy()


#: How many weighted signals are kept, by a 256-bit digest of their inputs' bytes: the
#: metrics of one record over two windows (`qcar_mj.studies.reproduce` takes its 45 runs'
#: 10 s metrics, then their 5 s ones) filter it once (about 1 ms for 10 s at 1 kHz
#: compiled, 53 ms by lsim's loop). Our choice: 64 (80 kB each for 10 s at 1 kHz).
RECENT_SIGNALS = 64
_RECENT: dict[tuple, np.ndarray] = {}


def _digest(values: np.ndarray) -> bytes:
    """BLAKE2b-256 of the array's bytes (C order, float64)."""
    return hashlib.blake2b(np.ascontiguousarray(values).tobytes(), digest_size=32).digest()


def _filtered(weighting: FrequencyWeighting, t: np.ndarray, a: np.ndarray) -> np.ndarray:
    """`weighted_signal`'s filter run (``t``, ``a`` checked, two samples or more)."""
    system = weighting_matrices(weighting)
    if _is_uniform(t):
        return lsim_hold(system, a, t - t[0])
    span_s = t[-1] - t[0]
    n_grid = math.ceil(span_s / float(np.median(np.diff(t)))) + 1
    grid = np.linspace(0.0, span_s, n_grid)
    a_w_grid = lsim_hold(system, np.interp(grid, t - t[0], a), grid)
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

    Parameters
    ----------
    heave_m_per_s2
        W_k-weighted RMS heave acceleration a_w,z (m/s^2).
    pitch_rad_per_s2, roll_rad_per_s2
        W_e-weighted RMS pitch and roll accelerations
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

"""Free decay: the modes of a vehicle identified from a run released from a displacement.

A free-decay run (flat road, no actuator force, no disturbance, an ``[initial]``
displacement or velocity: the bundled ``quarter-free-decay``, ``full-free-decay-heave``,
``full-free-decay-roll``) of a linear vehicle is a sum of damped exponentials,

    y_c(t) = Σ_i B_ic e^{λ_i t}        (every coordinate c shares the eigenvalues λ_i),

and `identify_free_decay` finds the λ_i from the sampled chassis and wheel coordinates
by the **matrix pencil method** in its SVD (total least squares) form: Y. Hua and T. K.
Sarkar, "Matrix pencil method for estimating parameters of exponentially damped/undamped
sinusoids in noise", IEEE Trans. Acoustics, Speech, and Signal Processing 38(5), 814-824,
1990; T. K. Sarkar and O. Pereira, "Using the matrix pencil method to estimate the
parameters of a sum of complex exponentials", IEEE Antennas and Propagation Magazine
37(1), 48-55, 1995. With several coordinates the Hankel matrices of all of them are
stacked (the multi-channel form: every row is a window of one coordinate, all share the
poles), which is what the Eigensystem Realization Algorithm does with a free response
(Juang and Pappa, J. Guidance 8(5), 1985). Steps:

1. the record from ``start_s`` to ``end_s`` is taken every ``step`` samples so that its
   rate is about ``sample_rate_hz`` (no anti-alias filter: a simulated free decay has
   nothing above its highest mode; the pencil is ill-conditioned when the poles crowd at
   z = 1, i.e. when a mode is sampled far more finely than needed);
2. each coordinate is divided by its RMS (metres and radians weigh alike) and one that
   never moves is left out;
3. the stacked Hankel matrix H (windows of L + 1 = N/2 + 1 samples, Hua and Sarkar's
   recommended pencil parameter range N/3..N/2) is factored H = U Σ Vᵀ; the **number of
   eigenvalues** M is the count of singular values above ``rank_tolerance`` × the
   largest (or ``order`` when given). A linear vehicle with D chassis dofs and C wheels
   has 2 (D + C) eigenvalues and its record has exactly that rank (those its release
   excites); a nonlinear one has no rank gap, and M stops at `OVERSPECIFICATION` × 2 (D +
   C): the over-specified model of Hua and Sarkar's noisy case, whose spare eigenvalues
   take the distortion (harmonics with small ``energy_share``) instead of bending the
   physical modes;
4. the eigenvalues z_i of V₁⁺ V₂ (V₁, V₂: the M leading right singular vectors without
   their last, first row) are the sampled poles, λ_i = ln z_i / Δt;
5. the amplitudes B solve the Vandermonde least-squares problem, and the relative RMS
   misfit of the fit is kept (``residual``).

Each mode (a complex pair once, or a real eigenvalue) is reported as natural frequency
|λ|/2π, damped frequency Im λ/2π and damping ratio -Re λ/|λ|: the definitions of the
analytic modes (`analytic_eigenvalues`, the eigenvalues of
`qcar_mj.controllers.linear_model.linear_vehicle` (params).A), which
`compare_with_eigenvalues` pairs them with.

Assumptions. The method is exact for a linear vehicle (RK4's sampled map is linear too:
its eigenvalues differ from e^{λ h} by O((λh)^5) per step, ~1e-7 relative for the
wheel hop at h = 1 ms), which the tests show to 1e-7. The bundled vehicles are not
linear: the piecewise damper (b_e in extension, b_c in compression) is homogeneous of
degree one, so its free decay scales with the amplitude and the identified modes do not
depend on it, but its response is not a sum of exponentials: the fit is an approximation
(``residual`` 1e-3..3e-2 instead of 1e-14) whose damping ratios lie between those of the
linear models with b_c and with b_e at every corner, depending on which half-cycles
dominate (a release upward starts in compression); the cubic spring (k_n1 = 1000 N/m^3)
changes the stiffness by 3 k_n1 d² = 7.5 N/m at d = 5 cm, 4e-4 of k_s1, and makes the
modes depend on the amplitude only at that level. A mode the release barely excites (the
wheel hop of a heave release of the nonlinear car) is identified poorly: its
``energy_share`` says so. Harmonics of the nonlinear response can take eigenvalue slots:
spurious modes, also with small shares.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from qcar_mj.analysis.modes import analytic_modes
from qcar_mj.analysis.trajectory import Trajectory
from qcar_mj.errors import InputError
from qcar_mj.vehicle.params import VehicleParams

__all__ = [
    "DEFAULT_MIN_ENERGY_SHARE",
    "DEFAULT_RANK_TOLERANCE",
    "DEFAULT_SAMPLE_RATE_HZ",
    "OVERSPECIFICATION",
    "DecayMode",
    "FreeDecay",
    "ModeComparison",
    "analytic_eigenvalues",
    "compare_with_eigenvalues",
    "decay_coordinates",
    "identify_free_decay",
]

#: The rate the record is taken at (Hz): our choice, 7.6 samples per period of the
#: fastest bundled mode (wheel hop 13.2 Hz), Nyquist 50 Hz.
DEFAULT_SAMPLE_RATE_HZ = 100.0
#: Singular values below this times the largest count as no mode (our choice): a
#: simulated linear decay has its rank gap at 1e-15..1e-12, far below; the nonlinear
#: vehicle's distortion has no gap and the count stops at 2 (D + C).
DEFAULT_RANK_TOLERANCE = 1e-6
#: The eigenvalue count is at most this many times 2 (D + C) (our choice). A linear
#: vehicle's record has exactly 2 (D + C) (its rank gap decides, far below the cap); the
#: nonlinear vehicle's is not a sum of exponentials, and a model of only 2 (D + C) bends
#: its physical modes to fit the distortion (the bundled quarter car's wheel hop at
#: 8.34 Hz instead of 9.42), while the spare eigenvalues take the harmonics (shares
#: 1e-4..1e-8) and leave the physical modes at 9.415 Hz (measured; README free decay).
OVERSPECIFICATION = 4
#: `compare_with_eigenvalues` leaves modes with a smaller energy share unpaired (our
#: choice): the harmonics and drifts of a nonlinear decay, 1e-4..1e-8 in the bundled
#: runs, against 2e-2 and more for every physical mode a release excites there.
DEFAULT_MIN_ENERGY_SHARE = 1e-3
#: |Im z| below this (relative to |z|) makes an eigenvalue real.
_REAL_RTOL = 1e-12


@dataclasses.dataclass(frozen=True)
class DecayMode:
    """One identified mode (a complex-conjugate pair of eigenvalues, or a real one).

    Attributes
    ----------
    frequency_hz
        natural frequency |λ|/2π (Hz).
    damped_frequency_hz
        Im λ/2π (Hz; 0 for a real eigenvalue).
    damping_ratio
        -Re λ/|λ| (1 for a real, decaying eigenvalue).
    eigenvalue_per_s
        λ (1/s), the one with Im λ >= 0.
    coordinate
        the coordinate it was found in most: where its amplitude is largest, an angle
        counted as the displacement it gives at the farthest corner (pitch × max |x|,
        roll × max |y| of the run's corner geometry).
    amplitudes
        coordinate -> amplitude of the mode at ``start_s`` (m or rad, the
        coordinate's unit; a pair counts both eigenvalues).
    energy_share
        its share of the fitted signal's energy (coordinates divided by their RMS,
        cross terms between modes left out): small for spurious or barely excited modes.
    """

    frequency_hz: float
    damped_frequency_hz: float
    damping_ratio: float
    eigenvalue_per_s: complex
    coordinate: str
    amplitudes: Mapping[str, float]
    energy_share: float

    def as_json(self) -> dict[str, Any]:
        """A JSON-able mapping (the eigenvalue as ``[re, im]``)."""
        return {
            "frequency_hz": self.frequency_hz,
            "damped_frequency_hz": self.damped_frequency_hz,
            "damping_ratio": self.damping_ratio,
            "eigenvalue_per_s": [self.eigenvalue_per_s.real, self.eigenvalue_per_s.imag],
            "coordinate": self.coordinate,
            "amplitudes": dict(self.amplitudes),
            "energy_share": self.energy_share,
        }


@dataclasses.dataclass(frozen=True)
class FreeDecay:
    """The modes identified from a free-decay record (`identify_free_decay`).

    Attributes
    ----------
    modes
        the modes, by frequency.
    coordinates
        the coordinates used (those that moved), e.g. ``("heave", "zu")`` or
        ``("heave", "pitch", "zu_fl", ...)``.
    sample_rate_hz
        the rate the record was taken at (Hz).
    start_s, end_s
        the part of the run used (s).
    order
        the number of eigenvalues fitted (a complex pair counts two).
    singular_values
        the stacked Hankel matrix's singular values relative to the largest
        (the first 2 (D + C) + 4 of them).
    residual
        relative RMS misfit of the fitted sum of exponentials (1e-14 for a linear
        vehicle; larger where the vehicle is not linear).
    """

    modes: tuple[DecayMode, ...]
    coordinates: tuple[str, ...]
    sample_rate_hz: float
    start_s: float
    end_s: float
    order: int
    singular_values: tuple[float, ...]
    residual: float

    def as_json(self) -> dict[str, Any]:
        """A JSON-able mapping of every field."""
        out = dataclasses.asdict(self)
        out["modes"] = [m.as_json() for m in self.modes]
        out["coordinates"] = list(self.coordinates)
        out["singular_values"] = list(self.singular_values)
        return out


@dataclasses.dataclass(frozen=True)
class ModeComparison:
    """An identified mode beside its analytic eigenvalue (`compare_with_eigenvalues`).

    Attributes
    ----------
    mode
        the identified mode.
    analytic_frequency_hz, analytic_damping_ratio
        |λ|/2π (Hz) and -Re λ/|λ| of the analytic eigenvalue paired with it (NaN
        when there was none left to pair).
    frequency_relative_difference, damping_relative_difference
        (identified - analytic) / analytic.
    """

    mode: DecayMode
    analytic_frequency_hz: float
    analytic_damping_ratio: float
    frequency_relative_difference: float
    damping_relative_difference: float

    def as_json(self) -> dict[str, Any]:
        """The mode's mapping with the analytic values and the differences."""
        return {
            **self.mode.as_json(),
            "analytic_frequency_hz": self.analytic_frequency_hz,
            "analytic_damping_ratio": self.analytic_damping_ratio,
            "frequency_relative_difference": self.frequency_relative_difference,
            "damping_relative_difference": self.damping_relative_difference,
        }


def decay_coordinates(trajectory: Trajectory) -> tuple[tuple[str, ...], np.ndarray]:
    """The coordinates a free decay is identified from: the chassis dofs (``heave``,
    ``pitch``, ``roll``: those the vehicle has) and each wheel (``zu``, or ``zu_<corner>``
    for several corners).

    Returns
    -------
    tuple[tuple[str, ...], numpy.ndarray]
        Their names and values, shape (n, D + C) (m, rad).
    """
    corners = tuple(trajectory.corners)
    names = (*trajectory.dofs, *(["zu"] if len(corners) == 1 else [f"zu_{c}" for c in corners]))
    q = trajectory.q if trajectory.q is not None else trajectory.zs
    values = np.hstack([np.asarray(q, dtype=float).reshape(len(trajectory.t), -1),
                        np.asarray(trajectory.zu, dtype=float).reshape(len(trajectory.t), -1)])
    return names, values


def _check_free(trajectory: Trajectory) -> None:
    """A free decay: the road flat, no actuator force, no disturbance."""
    for name, what in (("zr", "the road moves"), ("u_applied", "the actuator applies a force"),
                       ("disturbance", "a disturbance acts")):  # fmt: skip
        values = np.asarray(getattr(trajectory, name))
        if values.size and np.any(values != 0.0):
            raise InputError(f"free decay: not a free decay: {what} ({name} is not zero); run "
                             "it on a flat road with the passive controller and no disturbance")


def _metres_per_unit(names: Sequence[str], trajectory: Trajectory) -> np.ndarray:
    """Per coordinate, metres per unit: 1 for heave and the wheels, the farthest
    corner's |x| for pitch and |y| for roll (the run's ``geometry`` metadata; 1 without)."""
    geometry = trajectory.metadata.get("geometry", {})
    reach = {"pitch": max((abs(g["x_m"]) for g in geometry.values()), default=1.0),
             "roll": max((abs(g["y_m"]) for g in geometry.values()), default=1.0)}  # fmt: skip
    return np.array([reach.get(n, 1.0) or 1.0 for n in names])


def identify_free_decay(
    run: Trajectory | Any,
    *,
    coordinates: Sequence[str] | None = None,
    start_s: float = 0.0,
    end_s: float | None = None,
    sample_rate_hz: float = DEFAULT_SAMPLE_RATE_HZ,
    order: int | None = None,
    rank_tolerance: float = DEFAULT_RANK_TOLERANCE,
) -> FreeDecay:
    """The modes of a free-decay run by the matrix pencil method (module docstring).

    Parameters
    ----------
    run
        a `Trajectory`, or a result with one (``qm.run(...)``'s `RunResult`).
    coordinates
        the coordinates to use (`decay_coordinates`' names); default all.
    start_s, end_s
        the part of the run to use (s); default all of it.
    sample_rate_hz
        the rate to take the record at (Hz); the run's own rate if lower.
    order
        the number of eigenvalues to fit (a complex pair counts two); default from
        the singular values (module docstring, step 3).
    rank_tolerance
        singular values below this times the largest count as no mode.

    Returns
    -------
    FreeDecay
        The identified modes, by frequency, and the quality of the fit.

    Raises
    ------
    InputError
        not a free decay (a road, an actuator force or a disturbance), a batch
        result without a trajectory, an unknown coordinate, too short a record, or
        nothing that moves.
    """
    trajectory = run if isinstance(run, Trajectory) else getattr(run, "trajectory", None)
    if not isinstance(trajectory, Trajectory):
        raise InputError("free decay: needs a run with its trajectory (a batch result keeps "
                         "none: run it alone)")  # fmt: skip
    _check_free(trajectory)
    names, values = decay_coordinates(trajectory)
    if coordinates is not None:
        unknown = [c for c in coordinates if c not in names]
        if unknown or not coordinates:
            raise InputError(f"free decay: unknown coordinate {unknown[0] if unknown else '[]'!r} "
                             f"(the run has: {', '.join(names)})")  # fmt: skip
        pick = [names.index(c) for c in coordinates]
        names, values = tuple(coordinates), values[:, pick]
    t = np.asarray(trajectory.t)
    if len(t) < 2:
        raise InputError("free decay: the run has fewer than two samples")
    dt_run = float(t[1] - t[0])
    end = float(t[-1]) if end_s is None else float(end_s)
    if not (sample_rate_hz > 0 and t[0] <= start_s < end <= t[-1] + 1e-12):
        raise InputError(f"free decay: need 0 < sample_rate_hz and {t[0]:g} <= start_s < "
                         f"end_s <= {t[-1]:g} s, got {sample_rate_hz!r}, {start_s!r}, "
                         f"{end_s!r}")  # fmt: skip
    step = max(1, round(1.0 / (sample_rate_hz * dt_run)))
    window = (t >= start_s - 1e-12) & (t <= end + 1e-12)
    y = values[window][::step]
    dt = dt_run * step
    scale = np.sqrt(np.mean(y**2, axis=0))
    moving = scale > 0.0
    if not np.any(moving):
        raise InputError("free decay: no coordinate moves (give the scenario an [initial] "
                         "displacement or velocity)")  # fmt: skip
    names = tuple(n for n, m in zip(names, moving, strict=True) if m)
    y, scale = y[:, moving], scale[moving]
    yn = y / scale
    n_samples = yn.shape[0]
    max_order = 2 * (len(trajectory.dofs) + len(trajectory.corners))
    pencil = n_samples // 2  # L
    if n_samples - pencil < 2 or pencil < 2:
        raise InputError(f"free decay: {n_samples} samples are too few")
    hankel = np.concatenate([np.lib.stride_tricks.sliding_window_view(yn[:, c], pencil + 1)
                             for c in range(yn.shape[1])])  # fmt: skip
    _, sigma, vh = np.linalg.svd(hankel, full_matrices=False)
    relative = sigma / sigma[0]
    if order is None:
        order = min(OVERSPECIFICATION * max_order, pencil - 1,
                    int(np.sum(relative > rank_tolerance)))
    elif not (isinstance(order, int) and 1 <= order <= min(pencil, len(sigma))):
        raise InputError(f"free decay: order must be an integer 1..{min(pencil, len(sigma))}, "
                         f"got {order!r}")  # fmt: skip
    v = vh[:order].T
    z = np.linalg.eigvals(np.linalg.pinv(v[:-1]) @ v[1:]).astype(complex)
    vandermonde = z[None, :] ** np.arange(n_samples)[:, None]
    amplitudes, *_ = np.linalg.lstsq(vandermonde, yn.astype(complex), rcond=None)
    fit = (vandermonde @ amplitudes).real
    residual = float(np.linalg.norm(yn - fit) / np.linalg.norm(yn))
    energy = np.sum(np.abs(vandermonde) ** 2, axis=0)[:, None] * np.abs(amplitudes) ** 2
    energy = energy.sum(axis=1)
    total = float(energy.sum())
    metres = _metres_per_unit(names, trajectory)
    modes = []
    for i, zi in enumerate(z):
        real = abs(zi.imag) <= _REAL_RTOL * abs(zi)
        if not real and zi.imag < 0:
            continue
        lam = complex(np.log(zi)) / dt
        if real:
            lam = complex(lam.real, 0.0)
        pair = 1.0 if real else 2.0
        amp = pair * np.abs(amplitudes[i]) * scale
        share = pair * float(energy[i]) / total if total > 0 else 0.0
        modulus = abs(lam)
        modes.append(DecayMode(
            frequency_hz=modulus / (2 * np.pi), damped_frequency_hz=abs(lam.imag) / (2 * np.pi),
            damping_ratio=-lam.real / modulus if modulus > 0 else float("nan"),
            eigenvalue_per_s=lam, coordinate=names[int(np.argmax(amp * metres))],
            amplitudes={n: float(a) for n, a in zip(names, amp, strict=True)},
            energy_share=share,
        ))  # fmt: skip
    modes.sort(key=lambda m: m.frequency_hz)
    shown = max_order + 4
    return FreeDecay(
        modes=tuple(modes), coordinates=names, sample_rate_hz=1.0 / dt,
        start_s=float(t[window][0]), end_s=float(t[window][::step][-1]),
        order=int(order), singular_values=tuple(float(s) for s in relative[:shown]),
        residual=residual,
    )  # fmt: skip


def analytic_eigenvalues(params: VehicleParams) -> np.ndarray:
    """The eigenvalues of the analytic modes (`qcar_mj.analysis.modes.analytic_modes`,
    one per mode, Im λ >= 0; 1/s), by |λ|: those of
    `qcar_mj.controllers.linear_model.linear_vehicle` (params).A, whose damper is the
    mean slope (b_e + b_c)/2 and whose spring is k_s1 (k_n1 drops out at equilibrium)."""
    poles = np.array([mode.eigenvalue for mode in analytic_modes(params)], dtype=complex)
    return poles[np.argsort(np.abs(poles))]


def compare_with_eigenvalues(decay: FreeDecay, eigenvalues: np.ndarray | Sequence[complex], *,
                             min_energy_share: float = DEFAULT_MIN_ENERGY_SHARE,
                             ) -> tuple[ModeComparison, ...]:  # fmt: skip
    """Pair each identified mode with one analytic eigenvalue.

    The modes pick in order of their energy share, the largest first, each the nearest
    analytic eigenvalue not yet taken (relative distance |λ_identified - λ_analytic| /
    |λ_analytic|), and keep it only if no other unpaired mode is nearer to it (mutual
    nearest): a strongly excited mode is never displaced by a spurious one, and a mode
    with no eigenvalue of its own (the damper's jacking drift, a harmonic) stays
    unpaired. Modes below ``min_energy_share``, and those left unpaired, get NaN;
    eigenvalues the release did not excite stay unpaired.

    Parameters
    ----------
    decay
        the identified modes.
    eigenvalues
        the analytic eigenvalues (1/s); those with Im λ < 0 are ignored
        (`analytic_eigenvalues` gives them for a `VehicleParams`).
    min_energy_share
        modes with a smaller share are not paired.

    Returns
    -------
    tuple[ModeComparison, ...]
        One per identified mode, in the order of ``decay.modes``.
    """
    lam = np.asarray(eigenvalues, dtype=complex)
    lam = lam[lam.imag >= 0.0]
    paired: dict[int, complex] = {}
    free = list(lam)
    eligible = [i for i, m in enumerate(decay.modes) if m.energy_share >= min_energy_share]
    for i in sorted(eligible, key=lambda i: -decay.modes[i].energy_share):
        if not free:
            break
        mode = decay.modes[i]
        distance = [abs(mode.eigenvalue_per_s - e) / abs(e) for e in free]
        j = int(np.argmin(distance))
        # mutual: no other eligible mode still unpaired is nearer to that eigenvalue
        others = [abs(decay.modes[k].eigenvalue_per_s - free[j]) / abs(free[j])
                  for k in eligible if k != i and k not in paired]  # fmt: skip
        if others and min(others) < distance[j]:
            continue
        paired[i] = complex(free.pop(j))
    out = []
    nan = float("nan")
    for i, mode in enumerate(decay.modes):
        if i in paired:
            e = paired[i]
            f_a, z_a = abs(e) / (2 * np.pi), -e.real / abs(e)
            df = (mode.frequency_hz - f_a) / f_a
            dz = (mode.damping_ratio - z_a) / z_a if z_a != 0 else nan
        else:
            f_a = z_a = df = dz = nan
        out.append(ModeComparison(mode, f_a, z_a, df, dz))
    return tuple(out)


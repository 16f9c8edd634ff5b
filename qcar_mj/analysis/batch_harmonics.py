"""Harmonic sums accumulated while a batch runs: the steady-state sine fit without a trajectory.

A measured frequency response (`qcar_mj.studies.response`) fits each output over a window
of its run's control instants by least squares,

    y(t_k) ≈ a + b cos ω t_k + c sin ω t_k,        k_lo <= k < k_hi,

which needs only the sums Σ y, Σ y cos ω t_k, Σ y sin ω t_k (and Σ y² for the residual):
the regressors' Gram matrix depends on ω and the window only, and is formed afterwards
(`fit_harmonic`). So the batch engine keeps, per replica, one row of four sums per
signal (`HARMONIC_FIELDS`), filled by `accumulate_harmonics` at every control instant of
the replica's window inside the compiled loop: memory (R, S, 4) whatever the run's length,
and nothing else in the loop changes (the batch's metrics are the same bit for bit with
or without it). Recording the signals instead would hold R × S × samples values
(120 replicas × 14 signals × 20 000 samples = 270 MB for a full car sweep); the sums hold
a few kB. With ω = 0 the same sums give a window's mean and mean square
(`qcar_mj.analysis.spectral_ride`'s batch means).

Signals per replica, in this order (S = 4 C + D; C corners, D chassis dofs):

- per corner: the suspension deflection z_s - z_u (m), the tyre deflection z_u - z_r (m),
  the sprung acceleration at the strut (m/s^2), the dynamic tyre load k_f (z_u - z_r) +
  b_f (ż_u - ż_r) (N, the decrease of the contact force from its static value, the sign
  of the package's tyre load ratio; a unilateral tyre's clipped at its static load W,
  the most it can shed);
- per chassis dof: its acceleration (m/s^2, rad/s^2).
"""

from __future__ import annotations

import dataclasses
import math

import numba
import numpy as np

from qcar_mj import numba_cache  # noqa: F401  (numba's cache locator, before any @njit)

__all__ = [
    "CORNER_HARMONIC_SIGNALS",
    "HARMONIC_FIELDS",
    "HarmonicFit",
    "accumulate_harmonics",
    "fit_harmonic",
    "harmonic_signal_names",
    "new_harmonic_sums",
]

#: Per-corner signals: deflection, tyre deflection, sprung acceleration, dynamic tyre load.
CORNER_HARMONIC_SIGNALS = 4
#: Fields per signal: Σ y, Σ y cos ω t, Σ y sin ω t, Σ y².
HARMONIC_FIELDS = 4


def harmonic_signal_names(corners: tuple[str, ...], dofs: tuple[str, ...]) -> tuple[str, ...]:
    """The accumulated signals' names (module docstring), S = 4 C + D."""
    names = []
    for c in corners:
        names += [f"suspension_deflection_{c}", f"tyre_deflection_{c}", f"sprung_acc_{c}",
                  f"dynamic_tyre_load_{c}"]  # fmt: skip
    names += [f"{d}_acc" for d in dofs]
    return tuple(names)


def new_harmonic_sums(n_rep: int, n_corners: int, n_dofs: int) -> np.ndarray:
    """Zeroed sums (R, 4 C + D, `HARMONIC_FIELDS`)."""
    return np.zeros((n_rep, CORNER_HARMONIC_SIGNALS * n_corners + n_dofs, HARMONIC_FIELDS))


@numba.njit(cache=True, nogil=True)
def accumulate_harmonics(sums: np.ndarray, spec: np.ndarray, k: int, t: float,
                         corner_values: np.ndarray, tyre: np.ndarray,
                         dof_acc: np.ndarray) -> None:  # fmt: skip
    """Add control instant k (time t, s) to one replica's ``sums`` (S, 4) if k is inside
    its window; ``spec`` = (ω (rad/s), k_lo, k_hi); ``corner_values`` (C, 6) as the batch
    metrics read them (deflection, tyre deflection, sprung acceleration, applied force,
    command, tyre deflection rate), ``tyre`` (C, 4) W, k_f, b_f, unilateral, ``dof_acc``
    (D,)."""
    if k < spec[1] or k >= spec[2]:
        return
    cos_t = math.cos(spec[0] * t)
    sin_t = math.sin(spec[0] * t)
    n_corners = corner_values.shape[0]
    for c in range(n_corners):
        load = tyre[c, 1] * corner_values[c, 1] + tyre[c, 2] * corner_values[c, 5]
        if tyre[c, 3] != 0.0 and load > tyre[c, 0]:
            load = tyre[c, 0]
        i = CORNER_HARMONIC_SIGNALS * c
        _add(sums, i, corner_values[c, 0], cos_t, sin_t)
        _add(sums, i + 1, corner_values[c, 1], cos_t, sin_t)
        _add(sums, i + 2, corner_values[c, 2], cos_t, sin_t)
        _add(sums, i + 3, load, cos_t, sin_t)
    base = CORNER_HARMONIC_SIGNALS * n_corners
    for j in range(dof_acc.shape[0]):
        _add(sums, base + j, dof_acc[j], cos_t, sin_t)


@numba.njit(cache=True, nogil=True, inline="always")
def _add(sums: np.ndarray, i: int, y: float, cos_t: float, sin_t: float) -> None:
    sums[i, 0] += y
    sums[i, 1] += y * cos_t
    sums[i, 2] += y * sin_t
    sums[i, 3] += y * y


@dataclasses.dataclass(frozen=True)
class HarmonicFit:
    """The least-squares fit of one signal (module docstring).

    Attributes
    ----------
    mean
        a (signal units).
    phasor
        Y = b - j c, so that the fitted harmonic is Re(Y e^{jωt}) (signal units).
    residual_rms
        RMS of y - fit over the window (signal units), from Σ y² - θᵀ(sums): its
        rounding floor is about 1e-8 of the signal's RMS.
    samples
        the window's sample count.
    """

    mean: float
    phasor: complex
    residual_rms: float
    samples: int


def fit_harmonic(sums: np.ndarray, omega_rad_per_s: float, k_lo: int, k_hi: int,
                 period_s: float) -> HarmonicFit:  # fmt: skip
    """The fit of one signal from its four sums (`HARMONIC_FIELDS`) over the control
    instants k_lo <= k < k_hi of period ``period_s`` (the Gram matrix is formed here, so
    the window need not hold a whole number of periods)."""
    t = np.arange(k_lo, k_hi) * period_s
    basis = np.stack([np.ones_like(t), np.cos(omega_rad_per_s * t), np.sin(omega_rad_per_s * t)])
    gram = basis @ basis.T
    rhs = np.asarray(sums[:3], dtype=float)
    theta = np.linalg.solve(gram, rhs)
    n = len(t)
    rss = float(sums[3] - theta @ rhs)
    return HarmonicFit(float(theta[0]), complex(theta[1], -theta[2]),
                       math.sqrt(max(rss, 0.0) / n), n)  # fmt: skip

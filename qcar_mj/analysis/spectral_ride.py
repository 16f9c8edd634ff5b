"""Spectral ride: RMS on an ISO 8608 road predicted from |H|², beside a long MuJoCo run.

Prediction (linear model, `qcar_mj.analysis.frequency_response`, with the controller's
zero-order hold at the control rate). At speed V an ISO 8608
road of displacement PSD G_d(n) (m³, one-sided, `qcar_mj.inputs.iso8608`) has the temporal
PSD S(f) = G_d(f / V) / V (m²/Hz), and an output's RMS is

    σ = sqrt(∫ |H(f)|² S(f) df)        over the synthesis band [n_min V, n_max V]

(the trapezoidal rule on `PREDICTION_POINTS` log-spaced frequencies). **Tracks.** The
bundled ISO scenario drives the left and right tracks with two independent profiles
(seeds 1 and 2, no coherence model); we assume the same: for a vehicle with left and
right corners the two tracks are independent with the same class, so
σ² = ∫ (|H_left|² + |H_right|²) S df (``road_left``, ``road_right``, each with its rear
axle Δx / V later, which is the same profile and so fully coherent with the front); a
quarter or half car has one track (``road``). The synthesised road is a finite sum of
sinusoids (`IsoRoad`): its own spectrum is a set of lines, and the long-run RMS of a
linear vehicle on it is exactly sqrt(Σ_i |H(f_i)|² A_i² / 2) (per track), which
``predicted_lines`` gives; it differs from the integral by the midpoint rule's error
(about 0.3 % in RMS on the default band).

Measurement. One long run on MuJoCo (the batch engine, the package's force laws, the
scenario's controller and delay) on `IsoRoad` tracks (seeds `ISO_SEEDS`, fade-in
`FADE_IN_S`), whose window after `SETTLE_S` is cut into `N_BATCHES` equal batches; each
batch is a replica of the same run with its own metrics window and harmonic window
(ω = 0: the mean square, `qcar_mj.analysis.batch_harmonics`). The RMS is that of the
whole window, and its **sampling error** is estimated by batch means: the standard error
of the mean of the batches' mean squares, s / sqrt(B), propagated to the RMS as
se / (2 σ) (batches of `BATCH_S`, many times the slowest correlation time 1/(ζ ω_n)
≈ 0.6 s, so close to independent). RMS are about zero (as the package's metrics); the
weighted acceleration is the batch metrics' W_k-weighted RMS (its filter starts from rest
at t = 0).

**What the sampling error is, measured.** ``predicted_window`` is the linear steady state
on the synthesised road itself, Re Σ H(f_i) A_i e^{j(ω_i t + φ_i)}, its mean square taken
over the measured window's own control instants: no sampling error is left in the
comparison, and a linear-forces vehicle's measured RMS agrees with it to about 1e-5
(the full car with LQR to 2e-4, the sampled controller). Against it, the realisation's
own error (window against the ISO integral) was up to 2.6 % on a 120 s run (the full
car's heave under LQR), where the batch means said 0.46 %: the lines of the synthesised
road are Δn V = 0.056 Hz apart at 20 m/s, so their beats last 18 s, longer than a batch,
and the batches are not independent. The batch-means error is therefore a lower bound,
stated as such.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from qcar_mj.analysis.batch_harmonics import harmonic_signal_names
from qcar_mj.analysis.frequency_response import has_tracks, linear_gain, transmissibility
from qcar_mj.controllers.base import Controller
from qcar_mj.errors import InputError
from qcar_mj.inputs.delay import DelayProfile
from qcar_mj.inputs.iso8608 import (
    ISO8608_CLASS_G_D_N0_M3,
    IsoRoad,
    iso8608_displacement_psd_m3,
)
from qcar_mj.inputs.tracks import Tracks, corner_roads
from qcar_mj.sim.batch import BatchRun, run_batch_harmonics
from qcar_mj.sim.settings import SimSettings
from qcar_mj.vehicle.disturbance import NoDisturbance
from qcar_mj.vehicle.params import VehicleParams

__all__ = [
    "BATCH_S",
    "FADE_IN_S",
    "ISO_SEEDS",
    "N_BATCHES",
    "PREDICTION_POINTS",
    "SETTLE_S",
    "SpectralRide",
    "spectral_ride",
]

#: Log-spaced frequencies of the prediction's integral (our choice; converged to 1e-6).
PREDICTION_POINTS = 4000
#: Seeds of the left and right tracks (the bundled ISO scenario's, our choice).
ISO_SEEDS = (1, 2)
#: Fade-in of the road (s) and the time before the measured window (s), our choice.
FADE_IN_S = 1.0
SETTLE_S = 10.0
#: Batches and their length (s), our choice: 12 × 10 s.
N_BATCHES = 12
BATCH_S = 10.0


@dataclasses.dataclass(frozen=True, eq=False)
class SpectralRide:
    """Predicted and measured RMS per quantity.

    Attributes
    ----------
    rows
        one mapping per quantity: ``quantity``, ``unit``, ``predicted`` (the ISO
        integral; None without a linear form), ``predicted_lines`` (the synthesised
        road's lines), ``predicted_window`` (the linear steady state on the synthesised
        road over the measured window's own samples: no sampling error), ``measured``,
        ``standard_error`` (batch means: a lower bound, module docstring), ``ratio``
        (measured / predicted).
    meta
        class, speed, controller, tracks, durations.
    """

    rows: list[dict[str, Any]]
    meta: dict[str, Any]

    def as_json(self) -> dict[str, Any]:
        return {"spectral_ride": self.rows, **self.meta}

    def as_text(self) -> str:
        head = (f"spectral ride: ISO 8608 class {self.meta['iso_class']} at "
                f"{self.meta['speed_m_per_s'] * 3.6:g} km/h, {self.meta['controller']}, "
                f"tracks: {self.meta['tracks']}; measured {self.meta['measured_s']:g} s "
                f"({self.meta['batches']} batches)")  # fmt: skip
        lines = [head, f"{'quantity':28} {'unit':7} {'predicted':>11} {'lines':>11} "
                       f"{'window':>11} {'measured':>11} {'± se':>9} {'ratio':>7}"]  # fmt: skip
        for r in self.rows:
            def fmt(v, w=11):
                return f"{'-':>{w}}" if v is None else f"{v:{w}.5g}"
            lines.append(f"{r['quantity']:28} {r['unit']:7} {fmt(r['predicted'])} "
                         f"{fmt(r['predicted_lines'])} {fmt(r['predicted_window'])} "
                         f"{fmt(r['measured'])} "
                         f"{fmt(r['standard_error'], 9)} {fmt(r['ratio'], 7)}")  # fmt: skip
        return "\n".join(lines)


def _window_mean_square(H: np.ndarray, tracks: Sequence[IsoRoad], period_s: float,
                        k_lo: int, k_hi: int) -> np.ndarray:
    """The linear steady state's mean square over the measured window's own samples,
    y(t_k) = Re Σ_i c_i e^{jω_i t_k}, c_i = H(f_i) A_i e^{jφ_i} over the lines of every
    track (H: (tracks, outputs, lines)), per output: the prediction with no sampling
    error left. In closed form, mean y² = ½ Re Σ_il [c_i c_l S(ω_i + ω_l) + c_i c̄_l
    S(ω_i - ω_l)] with S(Δ) = (1/N) Σ_k e^{jΔ t_k}, a geometric series."""
    omega = np.concatenate([2.0 * math.pi * road.speed_m_per_s
                            * road.spatial_frequencies_cycles_per_m for road in tracks])
    c = np.concatenate([H[i] * (road.amplitudes_m * np.exp(1j * road.phases_rad))
                        for i, road in enumerate(tracks)], axis=1)  # (outputs, lines)
    n = k_hi - k_lo

    def mean_phasor(delta: np.ndarray) -> np.ndarray:
        step = np.exp(1j * delta * period_s)
        out = np.ones_like(step)
        moving = np.abs(delta) * period_s > 1e-12
        out[moving] = (np.exp(1j * delta[moving] * k_lo * period_s)
                       * (1.0 - step[moving] ** n) / (n * (1.0 - step[moving])))
        return out

    s_plus = mean_phasor(omega[:, None] + omega[None, :])
    s_minus = mean_phasor(omega[:, None] - omega[None, :])
    return np.array([0.5 * float(np.real(ci @ s_plus @ ci + ci @ s_minus @ ci.conj()))
                     for ci in c])  # fmt: skip


def _quantities(params) -> list[tuple[str, str, str]]:
    """(quantity, transmissibility output, unit)."""
    body = "zs_ddot" if params.n_corners == 1 else "heave_acc"
    out = [(f"{body}", body, "m/s^2"), (f"{body}_weighted", f"{body}_weighted", "m/s^2")]
    out += [(f"suspension_deflection_{c}", f"suspension_deflection_{c}", "m")
            for c in params.corner_names]  # fmt: skip
    out += [(f"dynamic_tyre_load_{c}", f"dynamic_tyre_load_{c}", "N")
            for c in params.corner_names]  # fmt: skip
    return out


def spectral_ride(
    model: str | Path,
    params: VehicleParams,
    controller: Controller,
    delays: Sequence[DelayProfile],
    settings: SimSettings,
    iso_class: str,
    speed_m_per_s: float,
    *,
    n_batches: int = N_BATCHES,
    batch_s: float = BATCH_S,
    scenario_name: str = "",
    prediction_params: VehicleParams | None = None,
) -> SpectralRide:
    """RMS predicted from the ISO spectrum and measured on MuJoCo (module docstring).

    `qcar_mj.studies.response.ride` calls this for a scenario (``qcar-mj response
    --iso-class``, ``qm.spectral_ride``).

    Parameters
    ----------
    model
        the model file (bundled name or MJCF path) the plant comes from.
    params
        the plant's parameters (the model's with the overrides).
    controller
        a built controller with a compiled law (the batch engine runs it); its linear
        form, if it has one, gives the prediction (None otherwise).
    delays
        the actuator delay of each corner (the prediction takes a constant one's value,
        0 for others).
    settings
        rates, timestep, integrator (the duration is this function's).
    iso_class
        ISO 8608 class ``A`` … ``H``.
    speed_m_per_s
        V (m/s).
    n_batches, batch_s
        the measured window: this many batches of this length (s).
    scenario_name
        names the runs.
    prediction_params
        the parameters of the linear prediction if not ``params`` (the validation
        tests break the prediction with it).

    Returns
    -------
    SpectralRide
        One row per quantity (body acceleration plain and W_k-weighted, suspension
        deflection and dynamic tyre load per corner).

    Raises
    ------
    InputError
        an unknown class, a speed <= 0, fewer than 2 batches, a diverged run.
    """
    iso_class = str(iso_class).upper()
    if iso_class not in ISO8608_CLASS_G_D_N0_M3:
        raise InputError(f"--iso-class: '{iso_class}' is not an ISO 8608 class (A … H)")
    speed = float(speed_m_per_s)
    if not (math.isfinite(speed) and speed > 0):
        raise InputError(f"speed must be > 0, got {speed_m_per_s!r}")
    if n_batches < 2 or not batch_s > 0:
        raise InputError("spectral ride: at least 2 batches of positive length")
    built = controller
    two_tracks = has_tracks(params)
    track_inputs = ("road_left", "road_right") if two_tracks else ("road",)
    left = IsoRoad(iso_class, speed, ISO_SEEDS[0], fade_in_s=FADE_IN_S)
    right = IsoRoad(iso_class, speed, ISO_SEEDS[1], fade_in_s=FADE_IN_S) if two_tracks else None
    quantities = _quantities(params)
    outputs = [q[1] for q in quantities]

    predicted = lines = window_ms = None
    try:
        K = linear_gain(built, params)
    except InputError:
        K = None
    linear = prediction_params if prediction_params is not None else params
    if K is not None:
        h = max(float(getattr(p, "value_s", 0.0)) for p in delays)
        f_lo, f_hi = left.n_min_cycles_per_m * speed, left.n_max_cycles_per_m * speed
        f = np.geomspace(f_lo, f_hi, PREDICTION_POINTS)
        psd = iso8608_displacement_psd_m3(iso_class, f / speed) / speed
        hold = settings.control_period_s
        resp = transmissibility(linear, f, gain=K, delay_s=h, inputs=track_inputs,
                                outputs=outputs, speed_m_per_s=speed,
                                control_period_s=hold)  # fmt: skip
        power = np.sum(np.abs(resp.H) ** 2, axis=0)  # (outputs, F), summed over tracks
        predicted = np.sqrt(np.trapezoid(power * psd, f, axis=1))
        f_lines = left.spatial_frequencies_cycles_per_m * speed
        resp_l = transmissibility(linear, f_lines, gain=K, delay_s=h, inputs=track_inputs,
                                  outputs=outputs, speed_m_per_s=speed,
                                  control_period_s=hold)  # fmt: skip
        line_power = np.abs(resp_l.H[0]) ** 2 @ (left.amplitudes_m ** 2 / 2.0)
        if two_tracks:
            line_power = line_power + np.abs(resp_l.H[1]) ** 2 @ (right.amplitudes_m ** 2 / 2.0)
        lines = np.sqrt(line_power)
        tracks_used = (left, right) if two_tracks else (left,)
        step = settings.control_period_s
        k_lo = round(SETTLE_S / step)
        window_ms = _window_mean_square(resp_l.H, tracks_used, step, k_lo,
                                        k_lo + n_batches * round(batch_s / step))

    # the long run: one replica per batch window
    period = settings.control_period_s
    duration = math.ceil((SETTLE_S + n_batches * batch_s) / period) * period
    run_settings = dataclasses.replace(settings, duration_s=duration)
    roads = corner_roads(Tracks(left, right, speed_m_per_s=speed), params.corners)
    runs, windows = [], []
    k_batch = round(batch_s / period)
    k0 = round(SETTLE_S / period)
    for b in range(n_batches):
        lo, hi = k0 + b * k_batch, k0 + (b + 1) * k_batch
        runs.append(BatchRun(params=params, roads=roads, delays=tuple(delays),
                             controller=built, settings=run_settings,
                             disturbance=NoDisturbance(),
                             metrics_window_s=(lo * period, (hi - 1) * period),
                             scenario=scenario_name))  # fmt: skip
        windows.append((0.0, lo, hi))
    results, sums = run_batch_harmonics(model, runs, np.array(windows))
    if any(r.diverged for r in results):
        raise InputError(f"spectral ride: the run diverged ({results[0].status})")
    signals = harmonic_signal_names(params.corner_names, params.dofs)
    body = "zs_ddot" if params.n_corners == 1 else "heave_acc"
    rows = []
    for q_i, (quantity, _out, unit) in enumerate(quantities):
        if quantity.endswith("_weighted"):
            key = "rms_sprung_acc_wk" if params.n_corners == 1 else "rms_heave_acc_wk"
            ms = np.array([r.metrics.as_dict()[key] ** 2 for r in results])
        else:
            signal = (f"sprung_acc_{params.corner_names[0]}" if quantity == body and
                      params.n_corners == 1 else ("heave_acc" if quantity == body
                                                  else quantity))  # fmt: skip
            i = signals.index(signal)
            ms = sums[:, i, 3] / k_batch
        rms = math.sqrt(float(np.mean(ms)))
        se = float(np.std(ms, ddof=1) / math.sqrt(n_batches)) / (2.0 * rms) if rms > 0 else 0.0
        pred = None if predicted is None else float(predicted[q_i])
        rows.append({
            "quantity": quantity, "unit": unit, "predicted": pred,
            "predicted_lines": None if lines is None else float(lines[q_i]),
            "predicted_window": None if window_ms is None else math.sqrt(window_ms[q_i]),
            "measured": rms, "standard_error": se,
            "ratio": None if pred is None or pred == 0 else rms / pred,
        })  # fmt: skip
    meta = {"iso_class": iso_class, "speed_m_per_s": speed, "controller": built.name,
            "tracks": "independent left and right" if two_tracks else "one",
            "measured_s": n_batches * batch_s, "batches": n_batches,
            "scenario": scenario_name, "model": str(model)}  # fmt: skip
    return SpectralRide(rows, meta)

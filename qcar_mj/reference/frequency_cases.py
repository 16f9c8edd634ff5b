"""Validation in the frequency domain: sine gains and spectral RMS, MuJoCo against |H|.

Three cases, after the trajectory cases of `qcar_mj.reference.cases` (``qcar-mj validate``
runs them last; their JSON has ``max_error_zs`` and ``max_error_zu`` null, ``order`` null,
and ``max_relative_error`` with its ``tolerance``):

- ``sine_gains_quarter_linear``: the bundled quarter car with linear forces (k_n1 = 0,
  b_c = b_e, linear tyre: the model whose linearisation is exact) on sine roads of 20 mm at
  0.5, 1, 1.5, 3, 8, 10, 15 Hz, measured on MuJoCo (`qcar_mj.studies.response`) against
  the analytic H(jω): the largest |H_mujoco - H| / |H| over z̈_s, the deflection and the
  dynamic tyre load must be <= `SINE_GAIN_RTOL` (an outside check found 4e-7);
- ``sine_gains_half_linear``: the same for the bundled half car (heave, pitch and both
  deflections) on one road at 20 m/s, the rear wheel Δx / V later. Its teeth
  (tests/test_frequency_response.py): an analytic model with a lever arm off by 5 cm, or
  without the wheelbase delay, fails it;
- ``spectral_rms_quarter_iso_c``: that linear quarter car on an ISO 8608 class C road at
  20 m/s: the measured RMS of z̈_s, the deflection and the tyre load over 120 s against
  the linear steady state on the same road over the same window (relative <=
  `SPECTRAL_WINDOW_RTOL`: no sampling error in this comparison) and against the
  synthesised road's line-spectrum prediction within `SPECTRAL_SIGMAS` batch-means
  standard errors (`qcar_mj.analysis.spectral_ride`). Its teeth (tests): a prediction
  with b_f = 0 fails it.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any

import numpy as np

from qcar_mj.analysis.frequency_response import transmissibility
from qcar_mj.scenarios import make_scenario
from qcar_mj.sim.settings import SimSettings
from qcar_mj.studies.response import frequency_response, ride
from qcar_mj.vehicle.model import load_vehicle

__all__ = [
    "SINE_GAIN_RTOL",
    "SPECTRAL_SIGMAS",
    "SPECTRAL_WINDOW_RTOL",
    "FrequencyCaseResult",
    "frequency_cases",
    "sine_gain_case",
    "spectral_case",
]

#: Sine gains: the issue's tolerance on |H_mujoco - H| / |H|.
SINE_GAIN_RTOL = 1e-5
#: Spectral RMS: the measured value within this many standard errors of the line-spectrum
#: prediction (our choice, ≈ 99.7 %) ...
SPECTRAL_SIGMAS = 3.0
#: ... and within this of the linear steady state over the same window (our choice; found
#: 1e-8 to 9e-8 for the linear quarter car).
SPECTRAL_WINDOW_RTOL = 1e-5
#: The sine cases' frequencies (Hz, the issue's) and amplitude (m, our choice).
SINE_FREQUENCIES_HZ = (0.5, 1.0, 1.5, 3.0, 8.0, 10.0, 15.0)
HALF_CAR_FREQUENCIES_HZ = (1.0, 3.0, 10.0)
SINE_AMPLITUDE_M = 0.02
#: RK4 at 1 ms, control at 1 kHz (the bundled scenarios').
CASE_SETTINGS = SimSettings(duration_s=5.0, control_rate_hz=1000.0, timestep_s=0.001,
                            integrator="rk4")  # fmt: skip
CASE_SPEED_M_PER_S = 20.0


@dataclasses.dataclass(frozen=True)
class FrequencyCaseResult:
    """One frequency-domain case: its largest error and whether it passed."""

    name: str
    description: str
    max_relative_error: float
    tolerance: float
    passed: bool
    elapsed_s: float
    details: dict[str, Any]

    def as_json(self) -> dict[str, Any]:
        return {"name": self.name, "description": self.description, "max_error_zs": None,
                "max_error_zu": None, "order": None, "passed": self.passed,
                "max_relative_error": self.max_relative_error, "tolerance": self.tolerance,
                "elapsed_s": self.elapsed_s, "details": self.details}  # fmt: skip


def _linear(model: str) -> dict[str, float]:
    p = load_vehicle(model).params
    out: dict[str, float] = {"k_n1": 0.0}
    for c in p.corners:
        key = "b_c" if p.n_corners == 1 else f"b_c_{c.name}"
        out[key] = c.b_e
    return out


def sine_gain_case(model: str = "quarter_car", *, lever_arm_error_m: float = 0.0,
                   drop_wheelbase_delay: bool = False) -> FrequencyCaseResult:  # fmt: skip
    """MuJoCo's sine gains against the analytic H (module docstring). The keywords break
    the analytic side, for the tests' teeth: move the first corner's strut by
    ``lever_arm_error_m`` (m) along x, or drop the rear axle's delay."""
    started = time.perf_counter()
    quarter = model == "quarter_car"
    outputs = (["zs_ddot", "suspension_deflection_fl", "dynamic_tyre_load_fl"] if quarter
               else ["heave_acc", "pitch_acc", "suspension_deflection_f",
                     "suspension_deflection_r"])  # fmt: skip
    freqs = SINE_FREQUENCIES_HZ if quarter else HALF_CAR_FREQUENCIES_HZ
    scenario = make_scenario(f"sine-{model}", vehicle=model, overrides=_linear(model),
                             controller="passive", settings=CASE_SETTINGS)  # fmt: skip
    measured = frequency_response(scenario, frequencies_hz=freqs, amplitudes_m=[SINE_AMPLITUDE_M],
                                  inputs=["road"], outputs=outputs, sources=["mujoco"],
                                  speed_m_per_s=CASE_SPEED_M_PER_S)  # fmt: skip
    params = scenario.model_params.replace(**scenario.plant_overrides)
    if lever_arm_error_m:
        first = params.corners[0]
        corners = (dataclasses.replace(first, x_m=first.x_m + lever_arm_error_m),
                   *params.corners[1:])  # fmt: skip
        params = dataclasses.replace(params, corners=corners)
    speed = 1e12 if drop_wheelbase_delay else CASE_SPEED_M_PER_S
    analytic = transmissibility(params, freqs, inputs=["road"], outputs=outputs,
                                speed_m_per_s=speed)  # fmt: skip
    worst = 0.0
    per_output: dict[str, float] = {}
    for row in measured.rows:
        f_i = freqs.index(row["frequency_hz"])
        h = analytic.H[0, outputs.index(row["output"]), f_i]
        m = row["gain"] * np.exp(1j * math.radians(row["phase_deg"]))
        err = float(abs(m - h) / abs(h))
        per_output[row["output"]] = max(per_output.get(row["output"], 0.0), err)
        worst = max(worst, err)
    if len(measured.rows) != len(freqs) * len(outputs):
        worst = math.inf
    name = "sine_gains_quarter_linear" if quarter else "sine_gains_half_linear"
    return FrequencyCaseResult(
        name, f"{model} with linear forces on 20 mm sine roads: MuJoCo's gain and phase "
        "against the analytic H(jω)", worst, SINE_GAIN_RTOL, worst <= SINE_GAIN_RTOL,
        time.perf_counter() - started, {"max_relative_error_per_output": per_output,
                                        "frequencies_hz": list(freqs)})  # fmt: skip


def spectral_case(*, prediction_overrides: dict[str, float] | None = None
                  ) -> FrequencyCaseResult:  # fmt: skip
    """The linear quarter car's RMS on an ISO class C road (module docstring): against the
    linear steady state over the same window (relative <= `SPECTRAL_WINDOW_RTOL`) and
    against the line-spectrum prediction within `SPECTRAL_SIGMAS` batch-means standard
    errors. ``prediction_overrides`` break the prediction's parameters (the tests' teeth)."""
    started = time.perf_counter()
    scenario = make_scenario("spectral-quarter", vehicle="quarter_car",
                             overrides=_linear("quarter_car"), controller="passive",
                             settings=CASE_SETTINGS)  # fmt: skip
    prediction = None
    if prediction_overrides:
        prediction = scenario.model_params.replace(**scenario.plant_overrides,
                                                   **prediction_overrides)  # fmt: skip
    result = ride(scenario, "C", CASE_SPEED_M_PER_S, prediction_params=prediction)
    worst_window = worst_sigmas = 0.0
    details = {}
    for row in result.rows:
        if row["quantity"].endswith("_weighted"):
            continue  # (the W_k filter starts from rest at t = 0: 2e-4 of start transient)
        window = abs(row["measured"] / row["predicted_window"] - 1.0)
        sigmas = abs(row["measured"] - row["predicted_lines"]) / row["standard_error"]
        details[row["quantity"]] = {"measured": row["measured"],
                                    "predicted_window": row["predicted_window"],
                                    "relative_to_window": window,
                                    "predicted_lines": row["predicted_lines"],
                                    "standard_error": row["standard_error"], "sigmas": sigmas}
        worst_window, worst_sigmas = max(worst_window, window), max(worst_sigmas, sigmas)
    passed = worst_window <= SPECTRAL_WINDOW_RTOL and worst_sigmas <= SPECTRAL_SIGMAS
    details["max_sigmas"] = worst_sigmas
    return FrequencyCaseResult(
        "spectral_rms_quarter_iso_c", "linear quarter car on ISO 8608 class C at 72 km/h, "
        "120 s on MuJoCo: RMS against the linear steady state over the same window "
        "(relative) and against sqrt(Σ |H|² A_i²/2) (in standard errors)", worst_window,
        SPECTRAL_WINDOW_RTOL, passed, time.perf_counter() - started, details,
    )  # fmt: skip


def frequency_cases() -> tuple[FrequencyCaseResult, ...]:
    """The three cases (module docstring)."""
    return (sine_gain_case("quarter_car"), sine_gain_case("half_car"), spectral_case())

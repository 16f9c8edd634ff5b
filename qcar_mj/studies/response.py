"""The frequency response of a scenario or a vehicle: analytic rows and sine roads on MuJoCo.

``qcar-mj response`` and `qcar_mj.api.response`. Analytic rows come from
`qcar_mj.analysis.frequency_response` (the scenario's plant, its controller's linear form,
a constant delay). Measured rows drive the MuJoCo model with a sine road
(`qcar_mj.inputs.roads.SineRoad`, z_r = A sin ωt on the driven track, the rear axle
Δx / V later) per frequency and amplitude, every run a replica of one batch
(`qcar_mj.sim.batch.run_batch_harmonics`), and fit the steady state.

**Fit criterion.** The sine road starts abruptly (z_r(0) = 0 but ż_r(0) = A ω, and a rear
wheel starts on a road already displaced), so the start is a transient, and the fit
waits for it to decay: the window starts after `SETTLE_TIME_CONSTANTS` time constants of
the slowest mode, 1 / min(-Re λ) over the closed-loop linear poles (the open-loop poles
for a controller without a linear form, such as the SMC), so the initial transient is
below e^{-18} ≈ 1.5e-8 of its size; it lasts at least `MIN_FIT_PERIODS` periods and at
least `MIN_FIT_S`, rounded up to whole periods, and ends with the run. Each output is
fitted by least squares to a + b cos ωt + c sin ωt over the window's control instants
(`qcar_mj.analysis.batch_harmonics`); the gain is |Y / Z| with Z = -j A the road's phasor
at the reference corner, and ``residual`` is the RMS of what the fit leaves over |Y| (the
higher harmonics of a nonlinear vehicle, any transient left, rounding). A replica that
diverges gives no rows.

Measured rows are for the road inputs only: the batch engine runs compiled controllers,
and an actuator input would need an open-loop force written in Python.
"""

from __future__ import annotations

import dataclasses
import math
import time
import tomllib
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from qcar_mj.analysis.batch_harmonics import fit_harmonic, harmonic_signal_names
from qcar_mj.analysis.frequency_response import (
    ROAD_INPUTS,
    linear_gain,
    output_units,
    selected_signals,
    transmissibility,
)
from qcar_mj.analysis.iso2631 import wk_frequency_response
from qcar_mj.analysis.spectral_ride import SpectralRide, spectral_ride
from qcar_mj.controllers.delay_margin import closed_loop_matrix
from qcar_mj.controllers.linear_form import static_feedback
from qcar_mj.controllers.linear_model import linear_vehicle
from qcar_mj.errors import InputError
from qcar_mj.experiment import build_controller
from qcar_mj.inputs.delay import ConstantDelay, NoDelay
from qcar_mj.inputs.roads import FlatRoad, SineRoad
from qcar_mj.inputs.tracks import Tracks, corner_roads
from qcar_mj.outputs import atomic_output
from qcar_mj.scenarios import Scenario, bundled_scenarios, load_scenario, make_scenario
from qcar_mj.sim.batch import BatchRun, run_batch_harmonics
from qcar_mj.vehicle.disturbance import NoDisturbance

__all__ = [
    "DEFAULT_AMPLITUDES_M",
    "DEFAULT_FREQUENCIES_HZ",
    "DEFAULT_SPEED_M_PER_S",
    "MIN_FIT_PERIODS",
    "MIN_FIT_S",
    "RUNS_PER_BATCH",
    "SETTLE_TIME_CONSTANTS",
    "SOURCES",
    "ResponseResult",
    "bode_figure",
    "fit_window",
    "frequency_response",
    "resolve_scenario",
    "ride",
    "write_response",
]

#: Road amplitudes (m), our choice: 5 mm (small signal, the cubic spring's term
#: k_n1 d³ is below 1e-4 of k_s1 d), 20 mm, and 50 mm, beyond the quarter car's static tyre
#: deflection (32 mm; 18 mm on the half and full cars): near wheel hop a unilateral tyre
#: lifts off there.
DEFAULT_AMPLITUDES_M = (0.005, 0.02, 0.05)
#: Frequencies (Hz), our choice: 40 log-spaced from 0.5 to 20 Hz (the body modes near
#: 1-2 Hz, wheel hop near 10-13 Hz, and above it).
DEFAULT_FREQUENCIES_HZ = tuple(np.geomspace(0.5, 20.0, 40).tolist())
#: The speed for the wheelbase delay when a scenario's road gives none (m/s), our choice:
#: 20 m/s (72 km/h), the bundled ISO scenario's.
DEFAULT_SPEED_M_PER_S = 20.0
#: The fit window starts after this many time constants of the slowest mode (our choice).
SETTLE_TIME_CONSTANTS = 18.0
#: ... and lasts at least this many periods and this long (s), our choice.
MIN_FIT_PERIODS = 4
MIN_FIT_S = 2.0
#: Settling is capped at this (s): a mode slower than that shows in the residual.
MAX_SETTLE_S = 60.0
#: Runs per batch: progress and Ctrl-C between batches (our choice).
RUNS_PER_BATCH = 40
#: The row sources.
SOURCES = ("analytic", "mujoco")


@dataclasses.dataclass(frozen=True, eq=False)
class ResponseResult:
    """The rows of a frequency response (`frequency_response`).

    Attributes
    ----------
    rows
        one mapping per (input, output, frequency, amplitude, source): ``input``,
        ``output``, ``frequency_hz``, ``amplitude_m`` (None for analytic rows),
        ``source``, ``gain`` (output units per input unit), ``phase_deg``, ``unit``,
        ``residual`` (measured rows: the fit's residual RMS over the harmonic's amplitude).
    notes
        what was assumed or left out (the delay used, inputs without measured rows).
    interrupted
        True if Ctrl-C stopped the measured sweep (the rows are those finished).
    elapsed_s, cpu_s
        wall and CPU time of the measured runs (s).
    """

    rows: list[dict[str, Any]]
    notes: list[str]
    interrupted: bool = False
    elapsed_s: float = 0.0
    cpu_s: float = 0.0

    def as_json(self) -> dict[str, Any]:
        """``{"rows": [...]}`` (DESIGN.md) with the notes and times."""
        return {"rows": self.rows, "notes": self.notes, "interrupted": self.interrupted,
                "elapsed_s": self.elapsed_s, "cpu_s": self.cpu_s}  # fmt: skip

    def to_pandas(self):  # -> pandas.DataFrame
        """The rows as a `pandas.DataFrame`."""
        import pandas as pd  # (about 0.5 s to import: only when asked for)

        return pd.DataFrame(self.rows)


def resolve_scenario(name_or_path: str | Path | Scenario) -> Scenario:
    """A scenario (bundled name, scenario TOML) or a vehicle (bundled name, vehicle TOML,
    MJCF) as a scenario: a vehicle gets the passive controller, no delay and a flat road.

    Raises
    ------
    InputError
        neither a scenario nor a vehicle (named).
    """
    if isinstance(name_or_path, Scenario):
        return name_or_path
    text = str(name_or_path)
    if text in bundled_scenarios():
        return load_scenario(text)
    path = Path(text)
    if path.suffix == ".toml" and path.is_file():
        try:
            content = tomllib.loads(path.read_text())
        except (OSError, tomllib.TOMLDecodeError) as exc:
            raise InputError(f"{text}: not a readable TOML file ({exc})") from None
        if "sim" in content or "road" in content or "controller" in content:
            return load_scenario(path)
    return make_scenario(f"response-{path.stem}", vehicle=text, controller="passive")


def _delay_for_analytic(scenario: Scenario, delay_s: float | None, notes: list[str]) -> float:
    if delay_s is not None:
        return float(delay_s)
    values = set()
    for profile in scenario.delays:
        if isinstance(profile, NoDelay):
            values.add(0.0)
        elif isinstance(profile, ConstantDelay):
            values.add(float(profile.value_s))
        else:
            t = np.linspace(0.0, scenario.settings.duration_s, 2001)
            mean = float(np.mean([profile.delay_s(x) for x in t]))
            notes.append(f"analytic rows: the time-varying delay is taken as its mean over "
                         f"the run, {mean:.6g} s (our approximation)")  # fmt: skip
            values.add(mean)
    if len(values) > 1:
        notes.append("analytic rows: corners with different delays take the largest")
    return max(values)


def _speed(scenario: Scenario, speed_m_per_s: float | None, notes: list[str]) -> float:
    if speed_m_per_s is not None:
        if not (math.isfinite(speed_m_per_s) and speed_m_per_s > 0):
            raise InputError(f"speed must be > 0, got {speed_m_per_s!r}")
        return float(speed_m_per_s)
    found = scenario.tracks.speed_for(scenario.tracks.left)
    if found is not None:
        return float(found)
    if len({c.x_m for c in scenario.model_params.corners}) > 1:
        notes.append(f"speed {DEFAULT_SPEED_M_PER_S:g} m/s for the wheelbase delay (our "
                     "default; the scenario's road gives none)")  # fmt: skip
    return DEFAULT_SPEED_M_PER_S


def _tracks(name: str, amplitude: float, frequency: float, speed: float) -> Tracks:
    sine = SineRoad(amplitude_m=amplitude, frequency_hz=frequency)
    if name == "road":
        return Tracks(sine, speed_m_per_s=speed)
    if name == "road_anti_phase":
        return Tracks(sine, SineRoad(amplitude_m=amplitude, frequency_hz=frequency,
                                     phase_rad=math.pi), speed_m_per_s=speed)  # fmt: skip
    if name == "road_left":
        return Tracks(sine, FlatRoad(), speed_m_per_s=speed)
    return Tracks(FlatRoad(), sine, speed_m_per_s=speed)


def _phase(z: complex) -> float:
    return float(np.degrees(np.angle(z)))


def frequency_response(
    scenario: Scenario | str | Path,
    controller: str | None = None,
    *,
    frequencies_hz: Sequence[float] | None = None,
    amplitudes_m: Sequence[float] | None = None,
    inputs: Sequence[str] | None = None,
    outputs: Sequence[str] | None = None,
    sources: Sequence[str] = SOURCES,
    speed_m_per_s: float | None = None,
    delay_s: float | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> ResponseResult:
    """Analytic and measured rows (module docstring; the Python side of ``qcar-mj response``).

    Parameters
    ----------
    scenario
        a scenario or vehicle (`resolve_scenario`).
    controller
        a registered name; None for the scenario's (a vehicle's: passive).
    frequencies_hz
        (F,) each > 0 and below half the control rate (Hz); default
        `DEFAULT_FREQUENCIES_HZ`.
    amplitudes_m
        road amplitudes of the measured rows, each > 0 (m); default
        `DEFAULT_AMPLITUDES_M`.
    inputs, outputs
        names (`qcar_mj.analysis.frequency_response.input_names`,
        ``output_names``); default all.
    sources
        ``analytic`` and/or ``mujoco``.
    speed_m_per_s
        V for the wheelbase delay; default the scenario road's, else
        `DEFAULT_SPEED_M_PER_S`.
    delay_s
        the analytic rows' constant delay (s); default the scenario's (a time-varying
        one: its mean, noted).
    progress
        called with (runs done, runs in all) after every measured batch.

    Returns
    -------
    ResponseResult
        The rows (analytic first), notes, times. Ctrl-C during the measured runs ends
        the sweep with the finished rows (``interrupted``).

    Raises
    ------
    InputError
        a frequency <= 0 or above half the control rate, an amplitude <= 0, an
        unknown input, output or source, a controller with no linear form for the
        analytic rows, a model with no corners.
    """
    scenario = resolve_scenario(scenario)
    params = scenario.model_params.replace(**scenario.plant_overrides)
    if params.n_corners < 1:
        raise InputError(f"{scenario.model}: the model has no corners")
    settings = scenario.settings
    nyquist = 0.5 * settings.control_rate_hz
    freqs = np.asarray(frequencies_hz if frequencies_hz is not None
                       else DEFAULT_FREQUENCIES_HZ, dtype=float)  # fmt: skip
    if freqs.size == 0:
        raise InputError("--freqs: give at least one frequency")
    for f in freqs:
        if not (math.isfinite(f) and 0.0 < f <= nyquist):
            raise InputError(f"--freqs: frequency {f:g} Hz must be > 0 and <= half the control "
                             f"rate ({nyquist:g} Hz)")  # fmt: skip
    amps = np.asarray(amplitudes_m if amplitudes_m is not None else DEFAULT_AMPLITUDES_M,
                      dtype=float)  # fmt: skip
    for a in amps:
        if not (math.isfinite(a) and a > 0.0):
            raise InputError(f"--amplitudes: amplitude {a:g} m must be > 0")
    for s in sources:
        if s not in SOURCES:
            raise InputError(f"source '{s}': one of {', '.join(SOURCES)}")
    inputs, outputs = selected_signals(params, inputs, outputs)
    name = controller or scenario.controller
    built = build_controller(scenario, name)
    notes: list[str] = []
    speed = _speed(scenario, speed_m_per_s, notes)
    model = linear_vehicle(params)
    rows: list[dict[str, Any]] = []
    K = None
    if "analytic" in sources:
        K = linear_gain(built, params)
        h = _delay_for_analytic(scenario, delay_s, notes)
        response = transmissibility(params, freqs, gain=K, delay_s=h, inputs=inputs,
                                    outputs=outputs, speed_m_per_s=speed,
                                    control_period_s=settings.control_period_s)  # fmt: skip
        for i_in, name_in in enumerate(inputs):
            for i_out, out in enumerate(outputs):
                for f_i, f in enumerate(freqs):
                    z = response.H[i_in, i_out, f_i]
                    rows.append(_row(name_in, out, f, None, "analytic", z, None))
    interrupted = False
    elapsed = cpu = 0.0
    measured_inputs = [i for i in inputs if i in ROAD_INPUTS]
    if "mujoco" in sources and measured_inputs:
        if len(measured_inputs) < len(inputs):
            notes.append("mujoco rows: road inputs only (an actuator input would need an "
                         "open-loop force written in Python, which the batch engine refuses)")
        try:
            K_settle = linear_gain(built, params)
        except InputError:
            K_settle = np.zeros((params.n_corners, model.n_states))
        A_cl = closed_loop_matrix(model.A, model.B_u, static_feedback(K_settle))
        sigma = float(np.min(-np.linalg.eigvals(A_cl).real))
        settle = MAX_SETTLE_S if sigma <= 0 else min(MAX_SETTLE_S, SETTLE_TIME_CONSTANTS / sigma)
        plan = [(i, f, a) for i in measured_inputs for f in sorted(freqs) for a in amps]
        t0, c0 = time.perf_counter(), time.process_time()
        try:
            for start in range(0, len(plan), RUNS_PER_BATCH):
                chunk = plan[start : start + RUNS_PER_BATCH]
                rows.extend(_measure(scenario, params, built, chunk, settle, speed, outputs))
                if progress is not None:
                    progress(min(start + RUNS_PER_BATCH, len(plan)), len(plan))
        except KeyboardInterrupt:
            interrupted = True
        elapsed, cpu = time.perf_counter() - t0, time.process_time() - c0
    return ResponseResult(rows, notes, interrupted, elapsed, cpu)


def _row(input_name: str, output: str, f: float, amplitude: float | None, source: str,
         z: complex, residual: float | None) -> dict[str, Any]:  # fmt: skip
    return {"input": input_name, "output": output, "frequency_hz": float(f),
            "amplitude_m": None if amplitude is None else float(amplitude), "source": source,
            "gain": float(abs(z)), "phase_deg": _phase(z),
            "unit": output_units(output, input_name), "residual": residual}  # fmt: skip


def fit_window(frequency_hz: float, settle_s: float, period_s: float) -> tuple[float, int]:
    """The fit window's length (s, whole periods) and its sample count."""
    cycles = max(MIN_FIT_PERIODS, math.ceil(MIN_FIT_S * frequency_hz - 1e-9))
    length = cycles / frequency_hz
    return length, round(length / period_s)


def _measure(scenario: Scenario, params, built, chunk, settle: float, speed: float,
             outputs: Sequence[str]) -> list[dict[str, Any]]:  # fmt: skip
    """One batch of sine runs; their rows."""
    settings = scenario.settings
    period = settings.control_period_s
    longest = max(fit_window(f, settle, period)[0] for _i, f, _a in chunk)
    duration = math.ceil((settle + longest) / period) * period
    run_settings = dataclasses.replace(settings, duration_s=duration)
    n_periods = run_settings.n_periods
    runs, windows = [], []
    for name, f, a in chunk:
        roads = corner_roads(_tracks(name, a, f, speed), params.corners)
        runs.append(BatchRun(params=params, roads=roads, delays=scenario.delays,
                             controller=built, settings=run_settings,
                             disturbance=NoDisturbance(), scenario=scenario.name))  # fmt: skip
        _length, samples = fit_window(f, settle, period)
        k_hi = n_periods + 1
        windows.append((2.0 * math.pi * f, k_hi - samples, k_hi))
    results, sums = run_batch_harmonics(scenario.model, runs, np.array(windows))
    signals = harmonic_signal_names(params.corner_names, params.dofs)
    rows = []
    quarter = params.n_corners == 1
    for r, ((name, f, a), result) in enumerate(zip(chunk, results, strict=True)):
        if result.diverged:
            continue
        omega, k_lo, k_hi = windows[r]
        fits = {s: fit_harmonic(sums[r, i], omega, int(k_lo), int(k_hi), period)
                for i, s in enumerate(signals)}  # fmt: skip
        ref = -1j * a  # z_r = A sin ωt at the reference corner (`reference_corner`)
        wk = complex(wk_frequency_response(f))
        for out in outputs:
            if quarter and out.startswith("zs_ddot"):
                fit = fits[f"sprung_acc_{params.corner_names[0]}"]
            elif out.endswith("_weighted"):
                fit = fits["heave_acc"]
            else:
                fit = fits[out]
            y = fit.phasor * (wk if out.endswith("_weighted") else 1.0)
            residual = fit.residual_rms / abs(fit.phasor) if fit.phasor != 0 else math.inf
            rows.append(_row(name, out, f, a, "mujoco", y / ref, residual))
    return rows


def write_response(result: ResponseResult, out_dir: str | Path) -> dict[str, Any]:
    """Write ``response.parquet``, ``response.csv`` (one row per row of ``result``, through
    a temporary file and a rename) and, with matplotlib (the ``plots`` extra), one Bode
    figure per input, ``bode_<input>.png``. Returns the paths written and a note if the
    figures were skipped."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    frame = result.to_pandas()
    written: dict[str, Any] = {}
    with atomic_output(out / "response.parquet", "response table") as tmp:
        frame.to_parquet(tmp, index=False)
    with atomic_output(out / "response.csv", "response table") as tmp:
        frame.to_csv(tmp, index=False)
    written["table"], written["csv"] = str(out / "response.parquet"), str(out / "response.csv")
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        written["figures"] = []
        written["figures_note"] = ("figures skipped: matplotlib is not installed "
                                   "(pip install 'qcar_mj[plots]')")  # fmt: skip
        return written
    figures = []
    for name_in in dict.fromkeys(r["input"] for r in result.rows):
        path = out / f"bode_{name_in}.png"
        bode_figure(result.rows, name_in, path, plt)
        figures.append(str(path))
    written["figures"] = figures
    return written


def _broken_at_wraps(
    frequencies_hz: Sequence[float], phases_deg: Sequence[float]
) -> tuple[np.ndarray, np.ndarray]:
    """The phase curve with a gap (NaN) wherever it wraps from ±180° to ∓180°, so the line
    is not drawn as a vertical bar across the plot; the rows keep the wrapped values."""
    f, phase = np.asarray(frequencies_hz, float), np.asarray(phases_deg, float)
    wraps = np.flatnonzero(np.abs(np.diff(phase)) > 180.0) + 1
    return np.insert(f, wraps, np.nan), np.insert(phase, wraps, np.nan)


def bode_figure(rows: Sequence[dict[str, Any]], input_name: str, path: Path, plt) -> Path:
    """Gain and phase of every output of one input: the analytic curve, the measured
    points per amplitude."""
    mine = [r for r in rows if r["input"] == input_name]
    outputs = list(dict.fromkeys(r["output"] for r in mine))
    n_cols = min(4, len(outputs))
    n_rows = math.ceil(len(outputs) / n_cols)
    fig, axes = plt.subplots(2 * n_rows, n_cols, figsize=(4.2 * n_cols, 4.6 * n_rows),
                             squeeze=False, sharex=True)  # fmt: skip
    for i, out in enumerate(outputs):
        gain_ax = axes[2 * (i // n_cols), i % n_cols]
        phase_ax = axes[2 * (i // n_cols) + 1, i % n_cols]
        analytic = sorted((r for r in mine if r["output"] == out and r["source"] == "analytic"),
                          key=lambda r: r["frequency_hz"])  # fmt: skip
        if analytic:
            f = [r["frequency_hz"] for r in analytic]
            gain_ax.loglog(f, [r["gain"] for r in analytic], "k-", lw=1.2, label="analytic")
            phase_ax.semilogx(*_broken_at_wraps(f, [r["phase_deg"] for r in analytic]),
                              "k-", lw=1.2)  # fmt: skip
        amplitudes = sorted({r["amplitude_m"] for r in mine if r["source"] == "mujoco"})
        for marker, a in zip("o^sdv<>", amplitudes, strict=False):
            pts = sorted((r for r in mine if r["output"] == out and r["amplitude_m"] == a),
                         key=lambda r: r["frequency_hz"])  # fmt: skip
            f = [r["frequency_hz"] for r in pts]
            gain_ax.loglog(f, [r["gain"] for r in pts], marker, ms=3.5, mfc="none",
                           label=f"MuJoCo {1000 * a:g} mm")  # fmt: skip
            phase_ax.semilogx(f, [r["phase_deg"] for r in pts], marker, ms=3.5, mfc="none")
        unit = next(r["unit"] for r in mine if r["output"] == out)
        gain_ax.set_title(out, fontsize=9)
        gain_ax.set_ylabel(f"gain ({unit})", fontsize=8)
        phase_ax.set_ylabel("phase (deg)", fontsize=8)
        phase_ax.set_xlabel("frequency (Hz)", fontsize=8)
        gain_ax.grid(True, which="both", alpha=0.3)
        phase_ax.grid(True, which="both", alpha=0.3)
        if i == 0:
            gain_ax.legend(fontsize=7)
    for j in range(len(outputs), n_rows * n_cols):
        axes[2 * (j // n_cols), j % n_cols].axis("off")
        axes[2 * (j // n_cols) + 1, j % n_cols].axis("off")
    fig.suptitle(f"input {input_name}", fontsize=10)
    fig.tight_layout()
    with atomic_output(path, "Bode figure") as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return path


def ride(scenario: Scenario | str | Path, iso_class: str, speed_m_per_s: float | None = None,
         *, controller: str | None = None, prediction_params=None) -> SpectralRide:  # fmt: skip
    """Spectral ride of a scenario or vehicle (``qcar-mj response --iso-class``):
    `qcar_mj.analysis.spectral_ride.spectral_ride` with its plant, controller (or
    ``controller``), delays and settings; V default `DEFAULT_SPEED_M_PER_S`."""
    scenario = resolve_scenario(scenario)
    params = scenario.model_params.replace(**scenario.plant_overrides)
    built = build_controller(scenario, controller or scenario.controller)
    speed = DEFAULT_SPEED_M_PER_S if speed_m_per_s is None else speed_m_per_s
    return spectral_ride(scenario.model, params, built, scenario.delays, scenario.settings,
                         iso_class, speed, scenario_name=scenario.name,
                         prediction_params=prediction_params)  # fmt: skip

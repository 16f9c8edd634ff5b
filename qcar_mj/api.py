"""The Python API: what ``qcar-mj`` does, as functions a researcher scripts.

``import qcar_mj as qm`` gives these names (the package's face re-exports them)::

    scenario = qm.load_scenario("paper-2")            # or a TOML path, or qm.make_scenario(...)
    result = qm.run(scenario, controller="smc")       # a registered name or your own object
    result.verdict                                    # kept stability, growing, ... (its figure)
    result.metrics["itae_suspension"]                 # m s^2; result.metrics_units
    result.to_pandas()                                # one row per control instant

Everything is in SI units (s, m, m/s, N, rad). Each function says which command it is
the Python side of.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from qcar_mj.analysis.free_decay import FreeDecay, identify_free_decay
from qcar_mj.analysis.modes import (
    CLOSED_LOOP_PADE_ORDER,
    DEFAULT_DELAY_S,
    ModalAnalysis,
    modal_analysis,
)
from qcar_mj.analysis.result import RunResult
from qcar_mj.analysis.spectral_ride import SpectralRide
from qcar_mj.analysis.trajectory import Trajectory
from qcar_mj.controllers.base import Controller
from qcar_mj.controllers.linear_form import linear_feedback
from qcar_mj.controllers.linear_model import linear_vehicle
from qcar_mj.controllers.registry import make_controller
from qcar_mj.errors import InputError
from qcar_mj.experiment import run_scenario
from qcar_mj.inputs.delay import ConstantDelay
from qcar_mj.reference.cases import ValidationCase
from qcar_mj.reference.frequency_cases import frequency_cases
from qcar_mj.reference.validate import CaseResult, run_validation
from qcar_mj.scenarios import Scenario, load_scenario
from qcar_mj.studies.response import ResponseResult, frequency_response, ride
from qcar_mj.studies.sweeps import (
    SweepSpec,
    load_sweep,
    parse_sweep,
    plan_sweep,
    refuse_in_starting_worker,
    run_sweep,
)
from qcar_mj.vehicle.description import VehicleDescription, load_description
from qcar_mj.vehicle.model import Vehicle, build_vehicle
from qcar_mj.vehicle.model import load_vehicle as load_model
from qcar_mj.vehicle.model_file import write_model

__all__ = [
    "build_model",
    "free_decay",
    "load_vehicle",
    "modes",
    "reproduce",
    "response",
    "run",
    "spectral_ride",
    "sweep",
    "validate",
]


def load_vehicle(
    name_or_path: str | Path = "quarter_car",
    overrides: Mapping[str, Any] | None = None,
    *,
    timestep_s: float | None = None,
    integrator: str | None = None,
) -> Vehicle:
    """A compiled vehicle: a bundled name (``quarter_car``, ``half_car``, ``full_car``),
    a vehicle description (``.toml``, `qcar_mj.vehicle.description`) or an MJCF file.

    Parameters
    ----------
    overrides
        parameter overrides (``m_s``, ``k_s1``, ``k_s1_fl``, ``tyre``, ...).
    timestep_s, integrator
        the physics timestep (s) and integrator to compile with
        (default the file's).

    Raises
    ------
    InputError
        an unknown name, a bad file, a bad override (named).
    """
    path = Path(name_or_path)
    if path.suffix == ".toml":
        description = load_description(path)
        params = description.params.replace(**dict(overrides or {}))
        return build_vehicle(description, params, timestep_s=timestep_s, integrator=integrator)
    return load_model(name_or_path, overrides, timestep_s=timestep_s, integrator=integrator)


def modes(
    model: str | Path | Vehicle = "quarter_car",
    controller: str | Controller | None = None,
    *,
    delay_s: float = DEFAULT_DELAY_S,
    pade_order: int = CLOSED_LOOP_PADE_ORDER,
) -> ModalAnalysis:
    """The vehicle's modes from the analytic model and MuJoCo's own linearisation
    (``qcar-mj modes``), and a linear controller's closed-loop modes.

    Parameters
    ----------
    model
        a bundled name, a vehicle TOML, an MJCF file, or a compiled `Vehicle`.
    controller
        None, a registered name with a linear form (``passive``, ``lqr``, ``hinf``,
        ``hinf-delay``, ``skyhook``; built from the model's own parameters as nominal,
        with a constant delay estimate ``delay_s``), or a built controller.
    delay_s
        the constant actuator delay of the delayed closed loop (s); default 15 ms,
        OUR CHOICE (the mean of the paper's h(t) = 15 + 10 sin(πt) ms); 0: none.
    pade_order
        the order of its Padé model per actuator.

    Returns
    -------
    ModalAnalysis
        ``.comparison`` (``.analytic``, ``.mujoco``, ``.pairs``), ``.modes`` (every
        `qcar_mj.analysis.modes.Mode`: ``natural_frequency_hz``, ``damped_frequency_hz``,
        ``damping_ratio``, ``shape``), ``.max_relative_difference``, ``.as_json()``.

    Raises
    ------
    InputError
        a bad model, a controller with no linear form, a delay < 0 (each named).
    """
    if not (isinstance(delay_s, int | float) and delay_s >= 0.0 and delay_s < float("inf")):
        raise InputError(f"delay_s must be a number of seconds >= 0, got {delay_s!r}")
    if isinstance(pade_order, bool) or not isinstance(pade_order, int) or pade_order < 1:
        raise InputError(f"pade_order must be an integer >= 1, got {pade_order!r}")
    vehicle = model if isinstance(model, Vehicle) else load_vehicle(model)
    if controller is None:
        return modal_analysis(vehicle)
    built = (make_controller(controller, vehicle.params, ConstantDelay(float(delay_s)))
             if isinstance(controller, str) else controller)  # fmt: skip
    feedback = linear_feedback(built, linear_vehicle(vehicle.params))
    return modal_analysis(vehicle, feedback, built.name, float(delay_s), pade_order)


def build_model(description: VehicleDescription | str | Path, path: str | Path, *,
                force: bool = False) -> Path:  # fmt: skip
    """Write the MJCF model of a vehicle description (``qcar-mj model build``).

    Parameters
    ----------
    description
        a `VehicleDescription` (built in Python) or a description file.
    path
        the ``.xml`` file to write; an existing file needs ``force``.

    Returns
    -------
    Path
        The path written.
    """
    if not isinstance(description, VehicleDescription):
        description = load_description(description)
    path = Path(path)
    if path.exists() and not force:
        raise InputError(f"{path} exists: give force=True to overwrite it")
    return write_model(description, path)


def run(
    scenario: Scenario | str | Path,
    controller: str | Controller | None = None,
    *,
    on_block: Callable[[Trajectory], None] | None = None,
    progress: Callable[[float], None] | None = None,
) -> RunResult:
    """One scenario with one controller (``qcar-mj run``).

    Parameters
    ----------
    scenario
        a `Scenario` (`load_scenario`, `qcar_mj.scenarios.make_scenario`), a
        bundled scenario name or a TOML path.
    controller
        a registered name (``"smc"``, ``"hinf"``, ...), ``"FILE.py:Class"``,
        a controller object (the `Controller` protocol), or None for the scenario's.
    on_block, progress
        streaming and progress hooks (`qcar_mj.sim.simulate`).

    Returns
    -------
    RunResult
        The `RunResult`: ``.metrics``, ``.verdict``, ``.trajectory``, ``.to_pandas()``. A
        run that diverges is a result (verdict ``diverged``), not an exception.
    """
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    return run_scenario(scenario, controller, on_block=on_block, progress=progress)


def free_decay(run_or_scenario: RunResult | Trajectory | Scenario | str | Path,
               **options: Any) -> FreeDecay:  # fmt: skip
    """The modes identified from a free-decay run (``qcar-mj decay``; the matrix pencil
    method of `qcar_mj.analysis.free_decay`).

    Parameters
    ----------
    run_or_scenario
        a run (`RunResult` or `Trajectory`), or a scenario (a `Scenario`, a bundled
        name such as ``"quarter-free-decay"`` or a TOML path) to run first.
    **options
        `qcar_mj.analysis.free_decay.identify_free_decay`'s keywords
        (``coordinates``, ``start_s``, ``end_s``, ``sample_rate_hz``, ``order``,
        ``rank_tolerance``).

    Returns
    -------
    FreeDecay
        The modes (``frequency_hz``, ``damping_ratio``, ``coordinate``, ...); pair them
        with the analytic eigenvalues by
        `qcar_mj.analysis.free_decay.compare_with_eigenvalues`.

    Raises
    ------
    InputError
        not a free decay (a road, an actuator force, a disturbance) or a bad option.
    """
    if isinstance(run_or_scenario, Scenario | str | Path):
        run_or_scenario = run(run_or_scenario)
    return identify_free_decay(run_or_scenario, **options)


def sweep(
    spec: str | Path | Mapping[str, Any] | SweepSpec,
    out_dir: str | Path | None = None,
    *,
    workers: int | None = None,
    executor: str = "process",
    batch_size: int | None = None,
    progress: bool = False,
):  # -> pandas.DataFrame
    """A sweep or Monte Carlo study (``qcar-mj sweep``): its results table.

    Parameters
    ----------
    spec
        a bundled sweep name, a sweep TOML path, a `SweepSpec`, or the content of
        a sweep file as a Python mapping (``{"sweep": {...}, "grid": [...]}``; a
        relative base scenario path is taken from the working directory).
    out_dir
        where the results go (``results.parquet``, ``.csv``, ``sweep.md``);
        default ``qcar_mj_sweep_<name>``. Finished runs found there are not redone.
    workers, executor, batch_size
        as the command's options.

    Returns
    -------
    object
        The results table as a `pandas.DataFrame`, one row per run (metrics, verdict,
        status, the axes' values); ``.attrs["sweep"]`` holds the summary (runs, failed,
        paths, times).

    Raises
    ------
    qcar_mj.studies.sweeps.WorkersCannotStart
        the worker processes die as they start: from a script, call this under
        ``if __name__ == "__main__":`` (every worker imports the main script again),
        or use ``executor="serial"`` or ``"thread"``.
    """
    import pandas as pd  # (pandas costs about 0.5 s to import: only when asked for)

    refuse_in_starting_worker()  # before planning: an unguarded script's worker
    if isinstance(spec, SweepSpec):
        loaded = spec
    elif isinstance(spec, Mapping):
        loaded = parse_sweep(spec, Path.cwd() / "sweep.toml")
    else:
        loaded = load_sweep(spec)
    out = Path(out_dir) if out_dir is not None else Path(f"qcar_mj_sweep_{loaded.name}")
    result = run_sweep(plan_sweep(loaded), out, workers=workers, executor=executor,
                       batch_size=batch_size, progress=progress)  # fmt: skip
    table = pd.read_parquet(result.table)
    table.attrs["sweep"] = result.as_json()
    return table


def validate(cases: Sequence[ValidationCase] | None = None,
             progress: Callable[[CaseResult], None] | None = None, *,
             frequency_domain: bool = True) -> tuple:  # fmt: skip
    """MuJoCo against the independent references (``qcar-mj validate``).

    Parameters
    ----------
    cases
        the cases to run; None for all of them: the trajectory cases and the
        linearisation cases (`qcar_mj.reference.cases`), and, with ``frequency_domain``,
        the sine-gain and spectral-RMS cases (`qcar_mj.reference.frequency_cases`), as
        the command runs them.
    progress
        called with each trajectory or linearisation case's result as it is done.

    Returns
    -------
    tuple
        One result per case, in the command's order: `CaseResult` (errors in m, the
        observed convergence order), `LinearisationResult` or `FrequencyCaseResult`
        (relative errors); each has ``name``, ``passed`` and ``as_json()``.
    """
    results = run_validation(cases, progress)
    if cases is None and frequency_domain:
        results = (*results, *frequency_cases())
    return results


def reproduce(out_dir: str | Path = "qcar_mj_reproduction", *, quick: bool = False,
              progress: Callable[[str, str, RunResult], None] | None = None):  # fmt: skip
    """The paper's Tables 1-2 and its claims (``qcar-mj reproduce`` without the
    recording): the `qcar_mj.studies.reproduce.Reproduction`; ``out_dir`` receives
    ``report.md`` and the range sweeps' tables. ``quick``: 2 s windows and the smallest
    grids, a smoke test whose numbers are not the study's."""
    from qcar_mj.studies.ranges import QUICK
    from qcar_mj.studies.report import write_report
    from qcar_mj.studies.reproduce import reproduce as run_study

    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputError(f"reproduce: {out} is not a folder")
    out.mkdir(parents=True, exist_ok=True)
    if quick:
        reproduction = run_study(progress=progress, window_s=2.0, short_window_s=1.0,
                                 ranges_dir=str(out / "sweeps"), range_settings=QUICK)  # fmt: skip
    else:
        reproduction = run_study(progress=progress, ranges_dir=str(out / "sweeps"))
    write_report(reproduction, out)
    return reproduction


def response(
    scenario: Scenario | str | Path,
    controller: str | None = None,
    *,
    frequencies_hz: Sequence[float] | None = None,
    amplitudes_m: Sequence[float] | None = None,
    inputs: Sequence[str] | None = None,
    outputs: Sequence[str] | None = None,
    sources: Sequence[str] = ("analytic", "mujoco"),
    speed_m_per_s: float | None = None,
    delay_s: float | None = None,
) -> ResponseResult:
    """Transmissibility, analytic and measured on MuJoCo (``qcar-mj response``).

    Parameters
    ----------
    scenario
        a `Scenario`, a bundled scenario or vehicle name, a scenario or vehicle
        TOML, or an MJCF file (a vehicle: passive, no delay).
    controller
        a registered name; None for the scenario's.
    frequencies_hz
        (F,) frequencies (Hz), each > 0 and <= half the control rate; default 40
        log-spaced from 0.5 to 20 Hz.
    amplitudes_m
        road amplitudes of the measured rows (m), each > 0; default 5, 20, 50 mm.
    inputs, outputs
        names (`qcar_mj.analysis.frequency_response`); default all.
    sources
        ``analytic`` and/or ``mujoco``.
    speed_m_per_s
        V for the wheelbase delay (m/s); default the scenario road's, else 20.
    delay_s
        the analytic rows' constant delay (s); default the scenario's.

    Returns
    -------
    ResponseResult
        ``.rows`` (each ``input``, ``output``, ``frequency_hz``, ``amplitude_m``,
        ``source``, ``gain``, ``phase_deg``, ``unit``, ``residual``), ``.to_pandas()``,
        ``.as_json()``.

    Raises
    ------
    InputError
        a bad frequency, amplitude, input, output or source; a controller with no
        linear form for the analytic rows (named).
    """
    return frequency_response(scenario, controller, frequencies_hz=frequencies_hz,
                              amplitudes_m=amplitudes_m, inputs=inputs, outputs=outputs,
                              sources=sources, speed_m_per_s=speed_m_per_s,
                              delay_s=delay_s)  # fmt: skip


def spectral_ride(scenario: Scenario | str | Path, iso_class: str = "C",
                  speed_m_per_s: float | None = None, *,
                  controller: str | None = None) -> SpectralRide:  # fmt: skip
    """Ride RMS on an ISO 8608 road, predicted from |H|² and measured on a long MuJoCo
    run with its batch-means standard error (``qcar-mj response --iso-class``).

    Parameters
    ----------
    scenario
        as for `response`.
    iso_class
        ``A`` … ``H``.
    speed_m_per_s
        V (m/s); default 20.
    controller
        a registered name; None for the scenario's.

    Returns
    -------
    SpectralRide
        ``.rows`` (``quantity``, ``unit``, ``predicted``, ``predicted_lines``,
        ``measured``, ``standard_error``, ``ratio``), ``.as_json()``, ``.as_text()``.

    Raises
    ------
    InputError
        an unknown class, a bad speed.
    """
    return ride(scenario, iso_class, speed_m_per_s, controller=controller)

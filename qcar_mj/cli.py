"""The command line: ``qcar-mj validate | run | decay | reproduce | sweep | response | view |
modes | model``.

Exit statuses (README "Errors and faults"): 0 done; 1 a run diverged, a validation case
failed, or an output could not be written (one line says which; whatever else could be
saved is saved); 2 an error of use (a missing file, a bad key, an impossible parameter,
an output that cannot be written): one line on stderr naming the input, before any work
starts, never a traceback; 130 Ctrl-C and 143 SIGTERM, after saving the partial run where
asked and closing the recording.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import math
import os
import signal
import sys
import threading
import time
import warnings
from collections.abc import Iterator, Sequence
from pathlib import Path

from qcar_mj import interrupts, progress
from qcar_mj.controllers.catalog import CONTROLLER_NAMES, LISTINGS
from qcar_mj.errors import (
    InputError,
    OutputError,
    QcarWarning,
    SimulationError,
    ViewerError,
    one_line,
)
from qcar_mj.inputs.files import read_toml, shown
from qcar_mj.outputs import MAX_NAME_BYTES, check_folder, check_output

# Start-up (issue 17): this module imports only the standard library and qcar_mj's light
# modules (`tests/test_startup.py` lists what it must not load). Each command imports what
# it runs inside its function: the simulator, the scenarios and the studies pull in numba,
# MuJoCo and SciPy (about 2 s of import measured on the project's 2-core machine, 1.8 s
# of `python -X importtime -c "import qcar_mj.cli"` before this was done), and numpy alone
# 0.1-0.6 s; `qcar-mj --help` and an error of use pay none of it.

__all__ = [
    "EXIT_FAILED",
    "EXIT_INTERRUPTED",
    "EXIT_OK",
    "EXIT_TERMINATED",
    "EXIT_USAGE",
    "MAX_EXAGGERATE",
    "STUDY_FRAME_RATE_HZ",
    "STUDY_SAMPLE_RATE_HZ",
    "Terminated",
    "build_parser",
    "main",
]

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130
EXIT_TERMINATED = 143
#: A study's recording keeps the samples on this grid (Hz): the viewer shows a 5 s run on
#: about a thousand pixels, so 1 kHz would only make the file large and slow to load.
STUDY_SAMPLE_RATE_HZ = 200.0
#: ... and its 3D scene this many frames per simulated second.
STUDY_FRAME_RATE_HZ = 25.0
#: Largest ``--exaggerate`` factor (our choice): a 0.1 m motion drawn 1000 times larger
#: is 100 m, far beyond any view; larger factors only overflow the drawing (1e308 wrote
#: inf into the recording).
MAX_EXAGGERATE = 1000.0


def _cmd_validate(args: argparse.Namespace) -> int:
    from qcar_mj.recording.scene import SceneGeometry
    from qcar_mj.reference.cases import default_cases
    from qcar_mj.reference.validate import format_table, run_validation
    from qcar_mj.vehicle.params import DOF_UNITS

    _check_output(args.rrd, "--rrd", "recording file", ".rrd")
    started = time.perf_counter()
    cases = default_cases()
    # rows of six lanes: each 3D view of the summary holds three cars of one row
    # (layout.VALIDATION_CARS_PER_VIEW).
    recording = _open_recording(
        args, "qcar-mj validate", layout="validation", scene=SceneGeometry()
    )

    def record(case, run, reference) -> None:
        from qcar_mj.inputs.tracks import CornerRoads, corner_roads
        from qcar_mj.reference.differences import validation_differences

        roads = case.road if isinstance(case.road, CornerRoads) else None
        if roads is None:
            positions = [_Position(c, *run.metadata["geometry"][c].values()) for c in run.corners]
            roads = corner_roads(case.road, positions)
        recording.record_trajectory(
            run, case.name, label=case.name.split("_", 1)[0], roads=roads,
            validation=validation_differences(run, reference),
        )  # fmt: skip

    def case_done(result) -> None:
        cases_task.advance(detail=result.name)
        if not args.json and result.max_error_zs is None:  # a linearisation case
            mark = "ok  " if result.passed else "FAIL"
            progress.line(f"  {mark} {result.name:<33} A relative "
                          f"{result.max_relative_error:.2e}  B "
                          f"{result.max_relative_error_B:.2e}  modes "
                          f"{result.max_relative_difference_modes:.2e}  "
                          f"({result.elapsed_s:.1f} s)")  # fmt: skip
        elif not args.json:
            mark = "ok  " if result.passed else "FAIL"
            chassis = "".join(
                f"{dof} {error:.2e} {DOF_UNITS[dof]}  "
                for dof, error in result.max_error_dofs.items()
                if len(result.dofs) > 1
            )
            progress.line(
                f"  {mark} {result.name:<33} z_s {result.max_error_zs:.2e} m  "
                f"z_u {result.max_error_zu:.2e} m  {chassis}"
                f"order {'—' if result.order is None else f'{result.order:.2f}'}  "
                f"({result.elapsed_s:.1f} s)"
            )

    if not args.json:
        progress.line(f"validating MuJoCo against the SciPy references, by decoupling and "
                      f"its linearisation: {len(cases)} cases")  # fmt: skip
    failures: list[str] = []
    cases_task = progress.task("validation cases", len(cases), "cases")
    try:
        results = run_validation(
            cases, progress=case_done, on_default_run=record if recording is not None else None
        )
        cases_task.close()
        from qcar_mj.reference.frequency_cases import frequency_cases

        with progress.task("the frequency-domain cases (sine gains, spectral RMS)"):
            frequency = frequency_cases()  # after the trajectory cases
        if recording is not None:  # every number printed below, in the recording too
            from qcar_mj.recording.content import validation_markdown

            recording.record_document("validation", validation_markdown(results, frequency))
    except BaseException as exc:
        _close_recording(recording, f"{type(exc).__name__}: {exc}")
        raise
    _close_recording(recording, None, failures)
    for case in frequency:
        if not args.json:
            progress.line(f"  {'ok  ' if case.passed else 'FAIL'} {case.name:<33} "
                          f"{case.max_relative_error:.2e} (tolerance {case.tolerance:g})  "
                          f"({case.elapsed_s:.1f} s)")  # fmt: skip
    passed = all(r.passed for r in results) and all(c.passed for c in frequency)
    if args.json:
        print(json.dumps({
            "cases": [r.as_json() for r in results] + [c.as_json() for c in frequency],
            "passed": passed,
            "elapsed_s": time.perf_counter() - started,
        }, indent=2))  # fmt: skip
    else:
        print(format_table(results))
        print(f"\n{'all cases passed' if passed else 'SOME CASES FAILED'} "
              f"in {time.perf_counter() - started:.1f} s")  # fmt: skip
    _report(failures)
    return EXIT_OK if passed and not failures else EXIT_FAILED


def _json_safe(value):
    """Plain JSON: NaN and infinities become null, numpy scalars and arrays plain lists."""
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    if hasattr(value, "tolist"):
        return _json_safe(value.tolist())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _print_json(obj) -> None:
    print(json.dumps(_json_safe(obj), indent=2, allow_nan=False))


def _cmd_run(args: argparse.Namespace) -> int:
    _precheck_scenario(args.scenario)  # an error of use found before the heavy imports
    from qcar_mj.analysis.metrics import metric_unit
    from qcar_mj.experiment import build_controller, run_scenario
    from qcar_mj.sim.simulate import SimulationInterrupted
    from qcar_mj.studies.run_window import duration_note

    save = _check_output(args.save, "--save", "trajectory file", ".npz")
    _check_output(args.rrd, "--rrd", "recording file", ".rrd")
    if args.controller is not None and not args.controller.strip():
        raise InputError(f"--controller: an empty name ({', '.join(CONTROLLER_NAMES)}, or "
                         "FILE.py:ClassName)")  # fmt: skip
    scenario = _load_scenario(args.scenario)
    try:
        controller = build_controller(scenario, args.controller)
    except InputError as exc:
        if args.controller is None:
            raise
        raise InputError(f"--controller {args.controller}: {exc}") from None
    run_path = f"{scenario.name}/{controller.name}"
    note = duration_note(scenario)  # why its numbers differ from reproduce's tables
    if not args.json:
        progress.line(f"running {scenario.name} with {controller.name} "
                      f"({scenario.settings.duration_s:g} s simulated)")  # fmt: skip
    recording = _open_recording(args, f"qcar-mj run {run_path}", layout="single")
    duration = scenario.settings.duration_s
    simulating = progress.task(f"simulating {run_path}", duration, "s simulated")

    def simulated(fraction: float) -> None:
        simulating.set(fraction * duration)

    failures: list[str] = []
    try:
        if recording is None:
            outcome = run_scenario(scenario, controller, progress=simulated)
        else:
            stream = recording.stream(run_path, label=controller.name,
                                      scenario_text=scenario.source_text,
                                      roads=scenario.corner_roads())  # fmt: skip
            with stream:
                outcome = run_scenario(
                    scenario, controller, on_block=stream.on_block, progress=simulated
                )
                # marks a run that lost stability
                stream.close(verdict=outcome.verdict, note=note)
                recording.record_metrics(run_path, outcome.metrics.as_dict(), note=note)
    except (SimulationError, SimulationInterrupted) as exc:
        # the partial run is kept where asked, and the recording closed with its footer
        if save is not None:
            with contextlib.suppress(OutputError):
                exc.trajectory.save(save)
                print(f"qcar-mj: partial run saved to {one_line(save)}", file=sys.stderr)
        _close_recording(recording, str(exc))
        raise
    except BaseException as exc:
        _close_recording(recording, f"{type(exc).__name__}: {exc}")
        raise
    simulating.close()
    _close_recording(recording, None, failures)
    # the results are printed before they are saved: a failing disk does not lose them
    if args.json:
        result = outcome.as_json()
        if note is not None:
            result["duration_note"] = note
        _print_json(result)
    else:
        for key, value in outcome.metrics.as_dict().items():
            print(f"  {key:<24} {value:12.5g}  {metric_unit(key)}")
        print(f"status: {outcome.status}")
        print(f"verdict: {outcome.verdict}")
        if note is not None:
            print(f"note: {note}")
    if save is not None:
        try:
            outcome.trajectory.save(save)
        except OutputError as exc:
            failures.append(str(exc))
    _report(failures)
    if outcome.diverged:  # stopped by the divergence bounds: the run could not go on
        print(f"qcar-mj: {scenario.name} with {outcome.controller}: {outcome.verdict}",
              file=sys.stderr)  # fmt: skip
        return EXIT_FAILED
    # a completed run exits 0 whatever its verdict: growing and unbounded are findings
    # of a test with thresholds of our choice (`qcar_mj.analysis.verdict`), not errors
    return EXIT_FAILED if failures else EXIT_OK


def _cmd_decay(args: argparse.Namespace) -> int:
    """``qcar-mj decay``: run a free-decay scenario, identify its modes, and pair them
    with the analytic linear model's eigenvalues."""
    _precheck_scenario(args.scenario)  # an error of use found before the heavy imports
    from qcar_mj.analysis.free_decay import (
        analytic_eigenvalues,
        compare_with_eigenvalues,
        identify_free_decay,
    )
    from qcar_mj.experiment import run_scenario

    scenario = _load_scenario(args.scenario)
    if scenario.initial_state.at_rest:
        raise InputError(f"{args.scenario}: a free decay needs an [initial] displacement or "
                         "velocity (the scenario starts at rest)")  # fmt: skip
    if not args.json:
        progress.line(f"running {scenario.name} ({scenario.settings.duration_s:g} s simulated)")
    outcome = run_scenario(scenario)
    if outcome.diverged:
        print(f"qcar-mj: {scenario.name}: {outcome.verdict}", file=sys.stderr)
        return EXIT_FAILED
    decay = identify_free_decay(outcome)
    rows = compare_with_eigenvalues(decay, analytic_eigenvalues(outcome.plant_params))
    if args.json:
        out = decay.as_json()
        out["modes"] = [row.as_json() for row in rows]
        _print_json({"scenario": scenario.name, "initial_state": outcome.as_json()["initial_state"],
                     **out})  # fmt: skip
        return EXIT_OK
    print(f"{scenario.name}: {decay.order} eigenvalues fitted to {', '.join(decay.coordinates)} "
          f"at {decay.sample_rate_hz:g} Hz, {decay.start_s:g}-{decay.end_s:g} s; relative "
          f"misfit {decay.residual:.2g}")  # fmt: skip
    print(f"  {'f_n (Hz)':>9} {'zeta':>7} {'in':>6} {'share':>7}   {'analytic f_n':>12} "
          f"{'zeta':>7}   {'d f_n':>9} {'d zeta':>9}")  # fmt: skip
    for row in rows:
        m = row.mode
        print(f"  {m.frequency_hz:9.4f} {m.damping_ratio:7.4f} {m.coordinate:>6} "
              f"{m.energy_share:7.1e}   {row.analytic_frequency_hz:12.4f} "
              f"{row.analytic_damping_ratio:7.4f}   {row.frequency_relative_difference:+9.2e} "
              f"{row.damping_relative_difference:+9.2e}")  # fmt: skip
    return EXIT_OK


def _precheck_scenario(name_or_path: str) -> None:
    """The checks of a scenario file that need no model (`qcar_mj.scenario_file`)."""
    from qcar_mj.scenario_file import precheck_scenario  # numpy: 0.1-0.6 s, not for --help

    precheck_scenario(name_or_path)


def _load_scenario(name_or_path: str):
    """`qcar_mj.scenarios.load_scenario` (MuJoCo, numba: imported by the commands that run)."""
    from qcar_mj.scenarios import load_scenario

    return load_scenario(name_or_path)


def _check_output(path: str | Path | None, option: str, what: str, suffix: str) -> Path | None:
    """An output path checked before any work (`qcar_mj.outputs.check_output`); the
    message names the option."""
    if path is None:
        return None
    try:
        return check_output(path, what, suffix)
    except InputError as exc:
        raise InputError(f"{option}: {exc}") from None


def _creatable_folder(folder: str, option: str) -> Path:
    """A folder that exists and is writable, or can be made (its nearest existing parent
    is a writable folder); nothing is created here."""
    path = Path(folder)
    if not str(folder).strip():
        raise InputError(f"{option}: an empty folder name")
    for part in path.parts:
        if len(part.encode()) > MAX_NAME_BYTES:
            raise InputError(f"{option}: the folder name '{shown(part)}' is too long "
                             f"(more than {MAX_NAME_BYTES} bytes)")  # fmt: skip
    existing = path
    while not os.path.lexists(existing) and existing != existing.parent:
        existing = existing.parent
    try:
        check_folder(existing, f"{option} folder" if existing == path else f"the parent of {path}")
    except InputError as exc:
        raise InputError(f"{option}: {exc}") from None
    return path


def _close_recording(recording, reason: str | None, failures: list[str] | None = None) -> None:
    """Close a recording (None: nothing to do); a file that could not be written goes to
    ``failures`` (or is dropped, when the run itself failed and says so)."""
    if recording is None or recording.closed:
        return
    try:
        recording.close(reason)
    except OutputError as exc:
        if failures is not None:
            failures.append(str(exc))
    if reason is not None and recording.failure is not None:
        print(f"qcar-mj: {one_line(recording.failure)}", file=sys.stderr)


def _report(failures: list[str]) -> None:
    for failure in failures:
        print(f"qcar-mj: {one_line(failure)}", file=sys.stderr)


@dataclasses.dataclass(frozen=True)
class _Position:
    """A corner's name and position (m), as `qcar_mj.inputs.tracks.corner_roads` takes."""

    name: str
    x_m: float
    y_m: float


def _check_exaggerate(factor: float | None) -> None:
    if factor is not None and not (math.isfinite(factor) and 0 < factor <= MAX_EXAGGERATE):
        raise InputError(
            f"--exaggerate must be a number > 0 and <= {MAX_EXAGGERATE:g}, got {factor}"
        )


def _open_recording(args: argparse.Namespace, name: str, layout: str, **kwargs):
    """The recording asked for by ``--rrd``/``--spawn``/``--exaggerate``, or None."""
    path = getattr(args, "rrd", None)
    if path is None and not args.spawn:
        return None
    from qcar_mj.recording.scene import SceneGeometry
    from qcar_mj.recording.stream import Recording

    scene = kwargs.pop("scene", SceneGeometry())
    if args.exaggerate is not None:
        scene = dataclasses.replace(scene, motion_scale=args.exaggerate)
    return Recording(path, spawn=args.spawn, recording_name=name, layout=layout, scene=scene,
                     **kwargs)  # fmt: skip


def _cmd_reproduce(args: argparse.Namespace) -> int:
    # the studies add 0.6-1.1 s to the import (measured): only the commands that run
    # them pay it, not `run` or `--help`
    from qcar_mj.recording.scene import SceneGeometry
    from qcar_mj.studies.report import draw_figures, write_report
    from qcar_mj.studies.report_text import (
        as_json,
        audit_markdown,
        claims_markdown,
        format_claims,
        format_tables,
        tables_markdown,
    )
    from qcar_mj.studies.reproduce import (
        CONTROLLERS,
        HINF_VARIANTS,
        available_hinf_variants,
        reproduce,
    )

    # everything checked before the folder is made: a bad input leaves nothing behind
    rrd_path = _check_output(args.rrd, "--rrd", "recording file", ".rrd")
    out_dir = _creatable_folder(args.out, "--out")
    out_dir.mkdir(parents=True, exist_ok=True)
    rrd_path = rrd_path or _check_output(out_dir / "paper.rrd", "--out", "recording file", ".rrd")
    args.rrd = str(rrd_path)
    started = time.perf_counter()
    recording = _open_recording(
        args, "qcar-mj reproduce", layout="study", sample_rate_hz=STUDY_SAMPLE_RATE_HZ,
        scene=SceneGeometry(frame_rate_hz=STUDY_FRAME_RATE_HZ),
    )  # fmt: skip
    streams = {}

    def on_run(scenario, controller: str):
        stream = recording.stream(
            f"{scenario.name}/{controller}", label=controller, group=scenario.name,
            scenario_text=scenario.source_text, roads=scenario.corner_roads(),
        )  # fmt: skip
        streams[(scenario.name, controller)] = stream
        return stream.on_block

    def run_done(scenario: str, controller: str, outcome) -> None:
        if (scenario, controller) not in streams:  # a variant run, not recorded
            elapsed = time.perf_counter() - started
            progress.line(f"  {scenario:<20} {controller:<24} {outcome.status[:50]}  "
                          f"({elapsed:.1f} s)")  # fmt: skip
            return
        # closed first: the verdict marks a run that lost stability, in its metrics too
        streams.pop((scenario, controller)).close(verdict=outcome.verdict)
        recording.record_metrics(f"{scenario}/{controller}", outcome.metrics.as_dict())
        progress.line(f"  {scenario:<20} {controller:<8} {outcome.status[:70]}  "
                      f"({time.perf_counter() - started:.1f} s)")  # fmt: skip

    controllers = [*CONTROLLERS, *(n for n in available_hinf_variants(HINF_VARIANTS)[0]
                                   if n not in CONTROLLERS)]  # fmt: skip
    from qcar_mj.background import fork_available

    beside = ("; the range sweeps beside them, in a forked process" if fork_available()
              else ", then the range sweeps")  # fmt: skip
    progress.line(f"reproducing Tables 1-2: 6 scenarios x {len(controllers)} controllers "
                  f"({', '.join(controllers)}), then the variants{beside}")
    drawn = {}  # the report's figures, drawn while the range sweeps finish

    def while_sweeping(outcomes) -> None:
        drawn.update(draw_figures(outcomes, out_dir))

    try:
        if args.quick:
            from qcar_mj.studies.ranges import QUICK  # a study, as above

            reproduction = reproduce(progress=run_done, on_run=on_run, window_s=2.0,
                                     short_window_s=1.0, ranges_dir=str(out_dir / "sweeps"),
                                     range_settings=QUICK,
                                     while_sweeping=while_sweeping)  # fmt: skip
        else:
            reproduction = reproduce(progress=run_done, on_run=on_run,
                                     ranges_dir=str(out_dir / "sweeps"),
                                     while_sweeping=while_sweeping)  # fmt: skip
    except BaseException as exc:
        reason = str(exc) if isinstance(exc, KeyboardInterrupt) else f"{type(exc).__name__}: {exc}"
        for stream in streams.values():
            stream.fail(reason or "interrupted")
        _close_recording(recording, reason or "interrupted")
        raise
    with progress.task("closing the recording"):
        recording.record_document("tables", tables_markdown(reproduction))
        recording.record_document("claims", claims_markdown(reproduction.claims))
        recording.record_document("lyapunov", audit_markdown(reproduction.audits))
        failures: list[str] = []
        _close_recording(recording, None, failures)
    report = out_dir / "report.md"
    elapsed = time.perf_counter() - started
    # printed first: a report that cannot be written does not lose the tables
    if args.json:
        with progress.task("the tables, claims and margins as JSON"):
            result = as_json(reproduction)
        result.update(report=str(report), rrd=str(rrd_path), elapsed_s=elapsed)
        _print_json(result)
    else:
        print(format_tables(reproduction))
        print()
        print(format_claims(reproduction.claims))
        print(f"\nreport: {report}\nrecording: {rrd_path}\n({elapsed:.1f} s)")
    try:
        with progress.task(f"writing {report}"):
            write_report(reproduction, out_dir, rrd_path=rrd_path, drawn=drawn)
    except OutputError as exc:
        failures.append(str(exc))
    _report(failures)
    return EXIT_FAILED if failures else EXIT_OK


def _cmd_sweep(args: argparse.Namespace) -> int:
    """``qcar-mj sweep``: plan (every combination resolved and checked), then run."""
    if args.batch_size is not None and args.batch_size < 1:
        raise InputError(f"--batch-size must be >= 1, got {args.batch_size}")
    if str(args.sweep).endswith(".toml"):  # its TOML read before the studies' 2-3 s of import
        read_toml(Path(args.sweep), "sweep file")
    from qcar_mj.studies.sweeps import load_sweep, plan_sweep, run_sweep  # as in reproduce
    from qcar_mj.studies.sweeps.executor import ExecutorLost, check_executor, check_workers

    if args.workers is not None:
        check_workers(args.workers)
    check_executor(args.executor)  # its name and address: before any file is read
    spec = load_sweep(args.sweep)
    out_dir = _creatable_folder(args.out if args.out is not None else spec.default_folder,
                                "--out")  # fmt: skip
    plan = plan_sweep(spec)

    def started() -> None:  # once the executor, the folder's table and its lock are checked
        if not args.json:
            progress.line(f"sweep {spec.name}: {len(plan.runs)} runs "
                          f"({', '.join(plan.controllers)}) into {out_dir}")  # fmt: skip

    try:
        result = run_sweep(
            plan, out_dir, workers=args.workers, executor=args.executor,
            batch_size=args.batch_size, on_start=started,  # its progress: the command's reporter
        )  # fmt: skip
    except ExecutorLost as exc:  # the finished rows are in the table
        print(f"qcar-mj: {one_line(str(exc))}", file=sys.stderr)
        return EXIT_FAILED
    if args.json:
        _print_json(result.as_json())
    else:
        print(f"{result.completed} of {result.runs} runs in the table ({result.diverged} "
              f"diverged, {result.failed} failed, {result.resumed} from before) in "
              f"{result.elapsed_s:.1f} s: {result.table}, {result.csv}, "
              f"{result.report}")  # fmt: skip
    if result.interrupted:
        terminated = _received["signal"] == signal.SIGTERM
        print(f"qcar-mj: {'terminated (SIGTERM)' if terminated else 'interrupted'}; the "
              "finished runs are in the table", file=sys.stderr)  # fmt: skip
        return EXIT_TERMINATED if terminated else EXIT_INTERRUPTED
    return EXIT_FAILED if result.failed else EXIT_OK


def _cmd_view(args: argparse.Namespace) -> int:
    from qcar_mj.recording.viewer import view

    view(args.file)  # checks the file first
    return EXIT_OK


def _cmd_model_build(args: argparse.Namespace) -> int:
    from qcar_mj.vehicle.description import load_description
    from qcar_mj.vehicle.model import load_vehicle
    from qcar_mj.vehicle.model_file import write_model

    out = _check_output(args.output, "--output", "model file", ".xml")
    if out.exists() and not args.force:
        raise InputError(f"{out} exists (use --force to overwrite it)")
    description = load_description(args.description)
    path = write_model(description, out)
    vehicle = load_vehicle(path)  # what was written loads and reads back
    print(f"wrote {path}: {description.name}, {', '.join(vehicle.params.dofs)}; corners "
          f"{', '.join(vehicle.corner_names)}", file=sys.stderr)  # fmt: skip
    return EXIT_OK


def _cmd_model_map(args: argparse.Namespace) -> int:
    from qcar_mj.vehicle.mapping import map_model

    out = _check_output(args.output, "--output", "model file", ".xml")
    if out.exists() and not args.force:
        raise InputError(f"{out} exists (use --force to overwrite it)")
    vehicle = map_model(args.model, args.mapping, out)
    print(f"wrote {one_line(out)}: {', '.join(vehicle.params.dofs)}; corners "
          f"{', '.join(vehicle.corner_names)}", file=sys.stderr)  # fmt: skip
    return EXIT_OK


def _cmd_model_show(args: argparse.Namespace) -> int:
    from qcar_mj.analysis.modes import analytic_modes
    from qcar_mj.vehicle.model import load_vehicle
    from qcar_mj.vehicle.params import parameter_unit

    vehicle = load_vehicle(args.model)
    p = vehicle.params
    shares = p.static_sprung_shares_kg()
    loads = p.static_tyre_loads_N()
    frequencies = [{"name": m.name, "natural_frequency_hz": m.natural_frequency_hz,
                    "damped_frequency_hz": m.damped_frequency_hz,
                    "damping_ratio": m.damping_ratio} for m in analytic_modes(p)]  # fmt: skip
    summary = {
        "model": str(vehicle.path),
        "dofs": list(p.dofs),
        "corners": {
            c.name: {"x_m": c.x_m, "y_m": c.y_m, "static_sprung_share_kg": float(s),
                     "static_tyre_load_N": float(w)}
            for c, s, w in zip(p.corners, shares, loads, strict=True)
        },
        "params": p.flat_dict(),
        "timestep_s": vehicle.timestep_s,
        "integrator": vehicle.integrator,
        "modes": frequencies,
    }
    if args.json:
        _print_json(summary)
        return EXIT_OK
    print(f"{vehicle.path}: {', '.join(p.dofs)}; timestep {vehicle.timestep_s:g} s, "
          f"{vehicle.integrator}")  # fmt: skip
    for key, value in p.flat_dict().items():
        print(f"  {key:<12} {value:12.6g}  {parameter_unit(key)}")
    for c, share, load in zip(p.corners, shares, loads, strict=True):
        print(f"  corner {c.name:<4} x {c.x_m:+.4g} m, y {c.y_m:+.4g} m, static share of "
              f"m_s {share:.5g} kg, static tyre load {load:.5g} N")  # fmt: skip
    print("  modes of the linearised model (qcar-mj modes compares them with MuJoCo's):")
    for m in frequencies:
        print(f"    {m['name']:<24} undamped {m['natural_frequency_hz']:7.4f} Hz, damped "
              f"{m['damped_frequency_hz']:7.4f} Hz, damping ratio {m['damping_ratio']:.4f}")
    return EXIT_OK


def _delay_option(delay_s: float | None) -> float | None:
    """``--delay-s`` of ``modes`` and ``response``: a constant delay in [0, 1] s."""
    if delay_s is not None and not (math.isfinite(delay_s) and 0.0 <= delay_s <= 1.0):
        raise InputError(f"--delay-s must be a number of seconds in [0, 1], got {delay_s}")
    return delay_s


def _cmd_modes(args: argparse.Namespace) -> int:
    from qcar_mj.api import modes

    if args.controller is not None and not args.controller.strip():
        raise InputError("--controller: an empty name")
    delay_s = _delay_option(args.delay_s)
    if args.controller is not None and args.controller not in CONTROLLER_NAMES:
        raise InputError(f"--controller: unknown controller '{args.controller}' (allowed: "
                         f"{', '.join(CONTROLLER_NAMES)})")  # fmt: skip
    try:
        result = modes(args.model, args.controller, delay_s=delay_s)
    except InputError as exc:
        if args.controller is None or args.model in str(exc):
            raise
        raise InputError(f"--controller {args.controller}: {exc}") from None
    if args.json:
        _print_json(result.as_json())
    else:
        print(result.format_text())
    return EXIT_OK


def _numbers(text: str | None, option: str) -> list[float] | None:
    """A comma- or space-separated list of numbers, or None."""
    if text is None:
        return None
    try:
        return [float(x) for x in text.replace(",", " ").split()]
    except ValueError:
        raise InputError(f"{option}: numbers separated by commas, got '{shown(text)}'") from None


def _cmd_response(args: argparse.Namespace) -> int:
    """``qcar-mj response``: analytic and measured transmissibility (and spectral ride)."""
    from qcar_mj.studies.response import frequency_response, ride, write_response

    out_dir = _creatable_folder(args.out, "--out") if args.out else None
    speed = None if args.speed_kmh is None else args.speed_kmh / 3.6
    sources = [s.strip() for s in args.sources.split(",") if s.strip()]
    bar = None

    def sine_runs(done: int, total: int) -> None:
        nonlocal bar
        if bar is None:
            bar = progress.task("sine runs on MuJoCo", total, "runs")
        bar.set(done)

    if args.iso_class is not None:
        with progress.task(f"spectral ride on an ISO 8608 class {args.iso_class} road"):
            spectral = ride(args.target, args.iso_class, speed, controller=args.controller)
        if args.json:
            _print_json(spectral.as_json())
        else:
            print(spectral.as_text())
        return EXIT_OK
    result = frequency_response(
        args.target, args.controller, frequencies_hz=_numbers(args.freqs, "--freqs"),
        amplitudes_m=_numbers(args.amplitudes, "--amplitudes"),
        inputs=args.inputs.split(",") if args.inputs else None,
        outputs=args.outputs.split(",") if args.outputs else None, sources=sources,
        speed_m_per_s=speed, delay_s=_delay_option(args.delay_s), progress=sine_runs,
    )  # fmt: skip
    if bar is not None:
        bar.close()
    written = write_response(result, out_dir) if out_dir is not None else {}
    if args.json:
        _print_json({**result.as_json(), **written})
    else:
        measured = [r for r in result.rows if r["source"] == "mujoco"]
        print(f"{len(result.rows)} rows ({len(measured)} measured on MuJoCo in "
              f"{result.elapsed_s:.1f} s wall, {result.cpu_s:.1f} s CPU)", file=sys.stderr)
        for note in result.notes + ([written["figures_note"]] if "figures_note" in written
                                    else []):  # fmt: skip
            print(f"  note: {note}", file=sys.stderr)
        if written:
            print(f"  wrote {written['table']}, {written['csv']}"
                  + "".join(f", {f}" for f in written.get("figures", [])), file=sys.stderr)
        print(f"{'input':16} {'output':28} {'f (Hz)':>8} {'A (mm)':>7} {'source':8} "
              f"{'gain':>12} {'phase':>8}")  # fmt: skip
        for r in result.rows:
            a = "" if r["amplitude_m"] is None else f"{1000 * r['amplitude_m']:g}"
            print(f"{r['input']:16} {r['output']:28} {r['frequency_hz']:8.3f} {a:>7} "
                  f"{r['source']:8} {r['gain']:12.6g} {r['phase_deg']:8.2f}")  # fmt: skip
    if result.interrupted:
        print("qcar-mj: interrupted; the finished rows are kept"
              + (" in the table" if written else ""), file=sys.stderr)
        return EXIT_INTERRUPTED
    return EXIT_OK


def _exaggerate_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--exaggerate", type=float, metavar="FACTOR",
        help="draw the 3D motion FACTOR times larger (default 1: true scale)",
    )  # fmt: skip


def _controllers_epilog() -> str:
    """The bundled controllers, one line each (`qcar_mj.controllers.catalog`)."""
    width = max(len(e.name) for e in LISTINGS)
    lines = [f"  {e.name:<{width}}  {e.description}" for e in LISTINGS]
    return ("controllers (--controller NAME):\n" + "\n".join(lines)
            + f"\n  {'FILE.py:Class':<{width}}  a class of your own in a Python file (the "
            "Controller protocol: see the README)")


def build_parser() -> argparse.ArgumentParser:
    """The ``qcar-mj`` argument parser with its subcommands."""
    parser = _Parser(
        prog="qcar-mj",
        description="The paper's nonlinear, delayed quarter car on MuJoCo.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    validate = sub.add_parser("validate", help="check MuJoCo against the SciPy reference and "
                              "its linearisation against the analytic model")  # fmt: skip
    validate.add_argument("--json", action="store_true", help="print one JSON object")
    validate.add_argument("--rrd", metavar="FILE", help="record each case at its default "
                          "timestep with its MuJoCo - SciPy difference")  # fmt: skip
    validate.add_argument("--spawn", action="store_true", help="stream to a live viewer")
    _exaggerate_option(validate)
    validate.set_defaults(func=_cmd_validate)

    run = sub.add_parser("run", help="run one scenario with one controller",
                         epilog=_controllers_epilog(),
                         formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    run.add_argument("scenario", help="a bundled scenario name (paper-1, ...) or a .toml path")
    run.add_argument("--controller", metavar="NAME", help="a controller listed below or "
                     "FILE.py:ClassName (default: the scenario's)")  # fmt: skip
    run.add_argument("--rrd", metavar="FILE", help="write a Rerun recording")
    run.add_argument("--spawn", action="store_true", help="stream to a live Rerun viewer")
    _exaggerate_option(run)
    run.add_argument("--save", metavar="FILE.npz", help="save the trajectory")
    run.add_argument("--json", action="store_true", help="print one JSON object")
    run.set_defaults(func=_cmd_run)

    decay = sub.add_parser("decay", help="identify the modes of a free-decay run and pair "
                           "them with the analytic eigenvalues")  # fmt: skip
    decay.add_argument("scenario", help="a scenario with an [initial] table, a flat road and "
                       "the passive controller (quarter-free-decay, ...), or a .toml path")
    decay.add_argument("--json", action="store_true", help="print one JSON object")
    decay.set_defaults(func=_cmd_decay)

    rep = sub.add_parser("reproduce", help="reproduce the paper's Tables 1-2 and check its claims")
    rep.add_argument("--out", default="qcar_mj_reproduction", metavar="DIR",
                     help="where report.md, figures and paper.rrd go")  # fmt: skip
    rep.add_argument("--rrd", metavar="FILE", help="recording path (default DIR/paper.rrd)")
    rep.add_argument("--spawn", action="store_true", help="also stream to a live viewer")
    _exaggerate_option(rep)
    rep.add_argument("--json", action="store_true", help="print one JSON object")
    rep.add_argument("--quick", action="store_true", help="smoke test of the machinery: 2 s "
                     "windows and the smallest range grids (numbers not comparable)")  # fmt: skip
    rep.set_defaults(func=_cmd_reproduce)

    sweep = sub.add_parser("sweep", help="run a sweep or Monte Carlo study (one row per run)")
    sweep.add_argument("sweep", help="a bundled sweep (delay-margin, mass-delay-map, "
                       "monte-carlo) or a sweep .toml path")  # fmt: skip
    sweep.add_argument("--out", metavar="DIR", help="results folder (default "
                       "qcar_mj_sweep_<name>); its finished runs are not redone")  # fmt: skip
    sweep.add_argument("--workers", type=int, metavar="N", help="worker processes "
                       "(default: one per core)")  # fmt: skip
    sweep.add_argument("--executor", default="process", metavar="SPEC", help="process "
                       "(default), thread, serial, dask-local or dask://HOST:PORT")  # fmt: skip
    sweep.add_argument("--batch-size", type=int, metavar="N", help="runs per batch "
                       "(default: the sweep's, else 250)")  # fmt: skip
    sweep.add_argument("--json", action="store_true", help="print one JSON object")
    sweep.set_defaults(func=_cmd_sweep)

    resp = sub.add_parser("response", help="transmissibility: analytic and sine roads on "
                          "MuJoCo (gain, phase); spectral ride with --iso-class")
    resp.add_argument("target", metavar="SCENARIO_OR_MODEL", help="a bundled scenario or "
                      "vehicle name, a scenario or vehicle .toml, or an MJCF file")
    resp.add_argument("--controller", metavar="NAME", help="a registered controller "
                      "(default the scenario's; a vehicle: passive)")
    resp.add_argument("--freqs", metavar="F,...", help="frequencies (Hz; default 40 from "
                      "0.5 to 20, log-spaced)")
    resp.add_argument("--amplitudes", metavar="A,...", help="road amplitudes of the MuJoCo "
                      "rows (m; default 0.005,0.02,0.05)")
    resp.add_argument("--inputs", metavar="NAME,...", help="road, road_anti_phase, "
                      "road_left, road_right, actuator, actuator_<corner> (default all)")
    resp.add_argument("--outputs", metavar="NAME,...", help="default all")
    resp.add_argument("--sources", default="analytic,mujoco", metavar="S,...",
                      help="analytic and/or mujoco (default both)")
    resp.add_argument("--speed-kmh", type=float, metavar="V", help="speed for the "
                      "wheelbase delay (and the ISO road; default the scenario's, else 72)")
    resp.add_argument("--delay-s", type=float, metavar="H", help="the analytic rows' "
                      "constant delay (default the scenario's)")
    resp.add_argument("--iso-class", metavar="C", help="spectral ride on an ISO 8608 road "
                      "of this class instead: RMS predicted and measured")
    resp.add_argument("--out", metavar="DIR", help="write response.parquet, response.csv "
                      "and Bode figures")
    resp.add_argument("--json", action="store_true", help="print one JSON object")
    resp.set_defaults(func=_cmd_response)

    view = sub.add_parser("view", help="open a saved .rrd recording in the Rerun viewer")
    view.add_argument("file")
    view.set_defaults(func=_cmd_view)

    modes = sub.add_parser("modes", help="natural frequencies, damping and shapes: the "
                           "analytic model against MuJoCo's own linearisation")  # fmt: skip
    modes.add_argument("model", help="a bundled vehicle (quarter_car, half_car, full_car), a "
                       "vehicle .toml or an MJCF .xml")  # fmt: skip
    modes.add_argument("--controller", metavar="NAME", help="add the closed-loop modes of a "
                       "linear controller (passive, lqr, hinf, hinf-delay, skyhook)")  # fmt: skip
    modes.add_argument("--delay-s", type=float, default=0.015, metavar="H",
                       help="constant actuator delay of the delayed closed loop, s (default "
                       "0.015, our choice: the mean of the paper's h(t) = 15 + 10 sin(pi t) "
                       "ms; 0: none)")  # fmt: skip
    modes.add_argument("--json", action="store_true", help="print one JSON object")
    modes.set_defaults(func=_cmd_modes)

    model = sub.add_parser("model", help="build or inspect vehicle models (MJCF)")
    model_sub = model.add_subparsers(dest="model_command", required=True)
    build = model_sub.add_parser("build", help="build an MJCF model from a vehicle description")
    build.add_argument("description", help="a vehicle description (.toml) or a bundled name")
    build.add_argument("-o", "--output", required=True, metavar="FILE.xml", help="the model file")
    build.add_argument("--force", action="store_true", help="overwrite an existing file")
    build.set_defaults(func=_cmd_model_build)
    mapped = model_sub.add_parser("map", help="rename your own MJCF car's elements to the "
                                  "corner convention by a mapping file (README: The model)")
    mapped.add_argument("model", help="your MJCF file")
    mapped.add_argument("mapping", help="the mapping (.toml): the name of each element")
    mapped.add_argument("-o", "--output", required=True, metavar="FILE.xml",
                        help="the model file to write (in the folder of MODEL)")
    mapped.add_argument("--force", action="store_true", help="overwrite an existing file")
    mapped.set_defaults(func=_cmd_model_map)  # fmt: skip
    show = model_sub.add_parser("show", help="the parameters a model file holds, its static "
                                "tyre loads and natural frequencies")  # fmt: skip
    show.add_argument("model", help="a bundled model name or an MJCF path")
    show.add_argument("--json", action="store_true", help="print one JSON object")
    show.set_defaults(func=_cmd_model_show)
    for command in [*sub.choices.values(), *model_sub.choices.values()]:
        if command is not model:
            command.add_argument("-q", "--quiet", action="store_true", help="no progress "
                                 "lines on stderr (results, warnings and errors still)")
    return parser


class _Parser(argparse.ArgumentParser):
    """argparse with its errors in one line (no usage block), exit status 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(EXIT_USAGE, f"qcar-mj: error: {one_line(message)} (see {self.prog} --help)\n")


class Terminated(KeyboardInterrupt):
    """SIGTERM, handled like Ctrl-C (the run stops, what it made is kept), exit 143."""


_received: dict[str, int | None] = {"signal": None}


def _on_sigterm(signum: int, frame) -> None:
    _received["signal"] = signum
    interrupts.note(signum)  # kept should the exception be swallowed (a ctypes callback)
    raise Terminated("terminated (SIGTERM)")


def _on_sigint(signum: int, frame) -> None:
    interrupts.note(signum)  # kept should the exception be swallowed (an object's __del__)
    raise KeyboardInterrupt


@contextlib.contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
    """SIGTERM (timeout, CI, docker stop) raises `Terminated` while the command runs; both
    it and Ctrl-C are noted (`qcar_mj.interrupts`) so a swallowed exception is not lost."""
    _received["signal"] = None
    interrupts.clear()
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
        previous_int = (signal.signal(signal.SIGINT, _on_sigint)
                        if signal.getsignal(signal.SIGINT) is signal.default_int_handler
                        else None)  # fmt: skip
        try:
            yield
        finally:
            signal.signal(signal.SIGTERM, previous)
            if previous_int is not None:
                signal.signal(signal.SIGINT, previous_int)
    else:  # signals reach only the main thread
        yield


@contextlib.contextmanager
def _our_warnings_as_lines() -> Iterator[None]:
    """A `QcarWarning` raised while the command runs is one line ``qcar-mj: warning:
    ...`` on stderr (no source path); other warnings are shown as Python shows them."""
    with warnings.catch_warnings():
        shown_by_python = warnings.showwarning

        def show(message, category, filename, lineno, file=None, line=None) -> None:
            if issubclass(category, QcarWarning):
                print(f"qcar-mj: warning: {message}", file=sys.stderr)
            else:
                shown_by_python(message, category, filename, lineno, file, line)

        warnings.showwarning = show
        warnings.simplefilter("always", QcarWarning)  # each is warned once by its owner
        yield


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``qcar-mj`` with ``argv`` (default ``sys.argv[1:]``); the exit status (module
    docstring)."""
    # Rerun's Rust side logs its own errors (a full disk, ...) on stderr; qcar-mj reports
    # them itself in one line. RUST_LOG set by the user still wins.
    os.environ.setdefault("RUST_LOG", "off")
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, or a usage error already printed in one line
        return exc.code if isinstance(exc.code, int) else EXIT_USAGE
    # every command reports what it does on stderr at least every 5 s (`qcar_mj.progress`)
    quiet = getattr(args, "quiet", False)
    command = " ".join(a for a in (args.command, getattr(args, "model_command", None)) if a)
    with (
        _sigterm_as_interrupt(),
        _our_warnings_as_lines(),
        progress.reporting(quiet=quiet) as reporter,
    ):
        try:
            _check_exaggerate(getattr(args, "exaggerate", None))  # before any work starts
            with reporter.task(f"qcar-mj {command}", announce=False):
                return args.func(args)
        except InputError as exc:
            print(f"qcar-mj: error: {one_line(exc)}", file=sys.stderr)
            return EXIT_USAGE
        except KeyboardInterrupt as exc:
            terminated = _received["signal"] == signal.SIGTERM or isinstance(exc, Terminated)
            text = str(exc) or "interrupted"
            if terminated and not isinstance(exc, Terminated):
                text = f"terminated (SIGTERM): {text}"
            print(f"qcar-mj: {one_line(text)}", file=sys.stderr)
            return EXIT_TERMINATED if terminated else EXIT_INTERRUPTED
        except (SimulationError, ViewerError, OutputError) as exc:
            print(f"qcar-mj: {one_line(exc)}", file=sys.stderr)
            return EXIT_FAILED


if __name__ == "__main__":
    sys.exit(main())

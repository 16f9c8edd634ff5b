"""The command line: ``qcar-mj validate | run | reproduce | sweep | view | model``.

Errors of use (a missing file, a bad key, an impossible parameter) exit with status 2
and a one-line message on stderr naming the bad input, without a traceback.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from qcar_mj.errors import InputError, ViewerError
from qcar_mj.scenarios import load_scenario
from qcar_mj.sim.simulate import SimulationError

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130


def _cmd_validate(args: argparse.Namespace) -> int:
    from qcar_mj.reference.validate import (
        default_cases,
        first_corner,
        format_table,
        run_validation,
    )
    from qcar_mj.vehicle.params import DOF_UNITS

    _check_suffix(args.rrd, ".rrd", "recording file")
    started = time.perf_counter()
    cases = default_cases()
    recording = _open_recording(args.rrd, args.spawn, "qcar-mj validate")

    def record(case, run, reference) -> None:
        from qcar_mj.recording.recording import validation_differences

        # The recording draws the first corner; its differences are those of that corner.
        recording.record_trajectory(
            run, f"validation/{case.name}",
            validation=validation_differences(run, first_corner(reference)),
        )  # fmt: skip

    def progress(result) -> None:
        if not args.json:
            mark = "ok  " if result.passed else "FAIL"
            chassis = "".join(
                f"{dof} {error:.2e} {DOF_UNITS[dof]}  "
                for dof, error in result.max_error_dofs.items()
                if len(result.dofs) > 1
            )
            print(
                f"  {mark} {result.name:<33} z_s {result.max_error_zs:.2e} m  "
                f"z_u {result.max_error_zu:.2e} m  {chassis}"
                f"order {'—' if result.order is None else f'{result.order:.2f}'}  "
                f"({result.elapsed_s:.1f} s)",
                file=sys.stderr,
                flush=True,
            )

    if not args.json:
        print(f"validating MuJoCo against the SciPy references and by decoupling: {len(cases)} "
              "cases", file=sys.stderr)  # fmt: skip
    try:
        results = run_validation(
            cases, progress=progress, on_default_run=record if recording is not None else None
        )
    finally:
        if recording is not None:
            recording.close()
    passed = all(r.passed for r in results)
    if args.json:
        print(json.dumps({
            "cases": [r.as_json() for r in results],
            "passed": passed,
            "elapsed_s": time.perf_counter() - started,
        }, indent=2))  # fmt: skip
    else:
        print(format_table(results))
        print(f"\n{'all cases passed' if passed else 'SOME CASES FAILED'} "
              f"in {time.perf_counter() - started:.1f} s")  # fmt: skip
    return EXIT_OK if passed else EXIT_FAILED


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
    from qcar_mj.analysis.metrics import metric_unit
    from qcar_mj.experiment import build_controller, run_scenario
    from qcar_mj.sim.simulate import SimulationError, SimulationInterrupted

    _check_suffix(args.save, ".npz", "trajectory file")
    _check_suffix(args.rrd, ".rrd", "recording file")
    scenario = load_scenario(args.scenario)
    controller = build_controller(scenario, args.controller)
    run_path = f"{scenario.name}/{controller.name}"
    if not args.json:
        print(f"running {scenario.name} with {controller.name} "
              f"({scenario.settings.duration_s:g} s simulated)", file=sys.stderr)  # fmt: skip
    recording = _open_recording(args.rrd, args.spawn, f"qcar-mj run {run_path}")
    progress = _progress_printer() if not args.json and sys.stderr.isatty() else None
    try:
        if recording is None:
            outcome = run_scenario(scenario, controller, progress=progress)
        else:
            with recording.stream(run_path, scenario_text=scenario.source_text) as stream:
                outcome = run_scenario(
                    scenario, controller, on_block=stream.on_block, progress=progress
                )
            recording.record_metrics(run_path, outcome.metrics.as_dict())
    except (SimulationError, SimulationInterrupted) as exc:
        if args.save:
            exc.trajectory.save(args.save)
            print(f"qcar-mj: partial run saved to {args.save}", file=sys.stderr)
        if recording is not None:
            recording.close(str(exc))
        raise
    finally:
        if recording is not None and not recording.closed:
            recording.close()
    if args.save:
        outcome.trajectory.save(args.save)
    if args.json:
        _print_json(outcome.as_json())
    else:
        for key, value in outcome.metrics.as_dict().items():
            print(f"  {key:<24} {value:12.5g}  {metric_unit(key)}")
        print(f"status: {outcome.status}")
    if outcome.diverged:
        print(f"qcar-mj: {outcome.status}", file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


def _progress_printer():
    """A progress callback that rewrites one stderr line: percent done and elapsed time."""
    started = time.perf_counter()

    def show(fraction: float) -> None:
        end = "\n" if fraction >= 1.0 else ""
        print(f"\r  {100 * fraction:5.1f} %  {time.perf_counter() - started:6.1f} s",
              end=end, file=sys.stderr, flush=True)  # fmt: skip

    return show


def _check_suffix(path: str | None, suffix: str, what: str) -> None:
    """Check an output path before the work, so a typo does not cost a run."""
    if path is not None and Path(path).suffix != suffix:
        raise InputError(f"{what} must end in {suffix}: {path}")


def _open_recording(path: str | None, spawn: bool, name: str):
    if path is None and not spawn:
        return None
    from qcar_mj.recording.recording import Recording

    return Recording(path, spawn=spawn, recording_name=name)


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from qcar_mj.studies.report import write_report
    from qcar_mj.studies.reproduce import (
        CONTROLLERS,
        as_json,
        format_claims,
        format_tables,
        reproduce,
    )

    _check_suffix(args.rrd, ".rrd", "recording file")
    out_dir = Path(args.out)
    rrd_path = Path(args.rrd) if args.rrd else out_dir / "paper.rrd"
    started = time.perf_counter()
    recording = _open_recording(str(rrd_path), args.spawn, "qcar-mj reproduce")
    streams = {}

    def on_run(scenario: str, controller: str):
        stream = recording.stream(f"{scenario}/{controller}")
        streams[(scenario, controller)] = stream
        return stream.on_block

    def progress(scenario: str, controller: str, outcome) -> None:
        if (scenario, controller) not in streams:  # a variant run, not recorded
            elapsed = time.perf_counter() - started
            print(f"  {scenario:<20} {controller:<24} {outcome.status[:50]}  ({elapsed:.1f} s)",
                  file=sys.stderr, flush=True)  # fmt: skip
            return
        streams.pop((scenario, controller)).close(outcome.status)
        recording.record_metrics(f"{scenario}/{controller}", outcome.metrics.as_dict())
        print(f"  {scenario:<20} {controller:<8} {outcome.status[:70]}  "
              f"({time.perf_counter() - started:.1f} s)", file=sys.stderr, flush=True)  # fmt: skip

    print(f"reproducing Tables 1-2: 6 scenarios x {len(CONTROLLERS)} controllers",
          file=sys.stderr)  # fmt: skip
    try:
        if args.quick:
            from qcar_mj.studies.ranges import QUICK

            reproduction = reproduce(progress=progress, on_run=on_run, window_s=2.0,
                                     short_window_s=1.0, ranges_dir=str(out_dir / "sweeps"),
                                     range_settings=QUICK)  # fmt: skip
        else:
            reproduction = reproduce(progress=progress, on_run=on_run,
                                     ranges_dir=str(out_dir / "sweeps"))  # fmt: skip
    except BaseException as exc:
        for stream in streams.values():
            stream.fail(f"{type(exc).__name__}: {exc}")
        recording.close(f"{type(exc).__name__}: {exc}")
        raise
    recording.close()
    report = write_report(reproduction, out_dir, rrd_path=rrd_path)
    elapsed = time.perf_counter() - started
    if args.json:
        result = as_json(reproduction)
        result.update(report=str(report), rrd=str(rrd_path), elapsed_s=elapsed)
        _print_json(result)
    else:
        print(format_tables(reproduction))
        print()
        print(format_claims(reproduction.claims))
        print(f"\nreport: {report}\nrecording: {rrd_path}\n({elapsed:.1f} s)")
    return EXIT_OK


def _cmd_sweep(args: argparse.Namespace) -> int:
    """``qcar-mj sweep``: plan (every combination resolved and checked), then run."""
    from qcar_mj.studies.sweep import load_sweep, plan_sweep, run_sweep

    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers must be >= 1, got {args.workers}")
    if args.batch_size is not None and args.batch_size < 1:
        raise InputError(f"--batch-size must be >= 1, got {args.batch_size}")
    spec = load_sweep(args.sweep)
    out_dir = Path(args.out) if args.out else Path(f"qcar_mj_sweep_{spec.name}")
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError(f"--out: not a folder: {out_dir}")
    plan = plan_sweep(spec)
    if not args.json:
        print(f"sweep {spec.name}: {len(plan.runs)} runs ({', '.join(plan.controllers)}) "
              f"into {out_dir}", file=sys.stderr)  # fmt: skip
    result = run_sweep(
        plan, out_dir, workers=args.workers, executor=args.executor,
        batch_size=args.batch_size, progress=not args.json and sys.stderr.isatty(),
    )  # fmt: skip
    if args.json:
        _print_json(result.as_json())
    else:
        print(f"{result.completed} of {result.runs} runs in the table ({result.diverged} "
              f"diverged, {result.failed} failed, {result.resumed} from before) in "
              f"{result.elapsed_s:.1f} s: {result.table}, {result.csv}, "
              f"{result.report}")  # fmt: skip
    if result.interrupted:
        print("qcar-mj: interrupted; the finished runs are in the table", file=sys.stderr)
        return EXIT_INTERRUPTED
    return EXIT_FAILED if result.failed else EXIT_OK


def _cmd_view(args: argparse.Namespace) -> int:
    from qcar_mj.recording.viewer import view

    path = Path(args.file)
    if not path.is_file():
        raise InputError(f"recording not found: {path}")
    view(path)
    return EXIT_OK


def _cmd_model_build(args: argparse.Namespace) -> int:
    from qcar_mj.vehicle.builder import write_model
    from qcar_mj.vehicle.description import load_description
    from qcar_mj.vehicle.model import load_vehicle

    _check_suffix(args.output, ".xml", "model file")
    description = load_description(args.description)
    out = Path(args.output)
    if out.exists() and not args.force:
        raise InputError(f"{out} exists (use --force to overwrite it)")
    if not out.parent.is_dir():
        raise InputError(f"output folder not found: {out.parent}")
    path = write_model(description, out)
    vehicle = load_vehicle(path)  # what was written loads and reads back
    print(f"wrote {path}: {description.name}, {', '.join(vehicle.params.dofs)}; corners "
          f"{', '.join(vehicle.corner_names)}", file=sys.stderr)  # fmt: skip
    return EXIT_OK


def _cmd_model_show(args: argparse.Namespace) -> int:
    from qcar_mj.vehicle.model import load_vehicle
    from qcar_mj.vehicle.params import parameter_unit

    vehicle = load_vehicle(args.model)
    p = vehicle.params
    shares = p.static_sprung_shares_kg()
    summary = {
        "model": str(vehicle.path),
        "dofs": list(p.dofs),
        "corners": {
            c.name: {"x_m": c.x_m, "y_m": c.y_m, "static_sprung_share_kg": float(s)}
            for c, s in zip(p.corners, shares, strict=True)
        },
        "params": p.flat_dict(),
        "timestep_s": vehicle.timestep_s,
        "integrator": vehicle.integrator,
    }
    if args.json:
        _print_json(summary)
        return EXIT_OK
    print(f"{vehicle.path}: {', '.join(p.dofs)}; timestep {vehicle.timestep_s:g} s, "
          f"{vehicle.integrator}")  # fmt: skip
    for key, value in p.flat_dict().items():
        print(f"  {key:<12} {value:12.6g}  {parameter_unit(key)}")
    for c, share in zip(p.corners, shares, strict=True):
        print(f"  corner {c.name:<4} x {c.x_m:+.4g} m, y {c.y_m:+.4g} m, static share of "
              f"m_s {share:.5g} kg")  # fmt: skip
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="qcar-mj",
        description="The paper's nonlinear, delayed quarter car on MuJoCo.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    validate = sub.add_parser("validate", help="check MuJoCo against the SciPy reference")
    validate.add_argument("--json", action="store_true", help="print one JSON object")
    validate.add_argument("--rrd", metavar="FILE", help="record each case at its default "
                          "timestep with its MuJoCo - SciPy difference")  # fmt: skip
    validate.add_argument("--spawn", action="store_true", help="stream to a live viewer")
    validate.set_defaults(func=_cmd_validate)

    run = sub.add_parser("run", help="run one scenario with one controller")
    run.add_argument("scenario", help="a bundled scenario name (paper-1, ...) or a .toml path")
    run.add_argument("--controller", help="smc, hinf, lqr, skyhook or passive "
                     "(default: the scenario's)")  # fmt: skip
    run.add_argument("--rrd", metavar="FILE", help="write a Rerun recording")
    run.add_argument("--spawn", action="store_true", help="stream to a live Rerun viewer")
    run.add_argument("--save", metavar="FILE.npz", help="save the trajectory")
    run.add_argument("--json", action="store_true", help="print one JSON object")
    run.set_defaults(func=_cmd_run)

    rep = sub.add_parser("reproduce", help="reproduce the paper's Tables 1-2 and check its claims")
    rep.add_argument("--out", default="qcar_mj_reproduction", metavar="DIR",
                     help="where report.md, figures and paper.rrd go")  # fmt: skip
    rep.add_argument("--rrd", metavar="FILE", help="recording path (default DIR/paper.rrd)")
    rep.add_argument("--spawn", action="store_true", help="also stream to a live viewer")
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

    view = sub.add_parser("view", help="open a saved .rrd recording in the Rerun viewer")
    view.add_argument("file")
    view.set_defaults(func=_cmd_view)

    model = sub.add_parser("model", help="build or inspect vehicle models (MJCF)")
    model_sub = model.add_subparsers(dest="model_command", required=True)
    build = model_sub.add_parser("build", help="build an MJCF model from a vehicle description")
    build.add_argument("description", help="a vehicle description (.toml) or a bundled name")
    build.add_argument("-o", "--output", required=True, metavar="FILE.xml", help="the model file")
    build.add_argument("--force", action="store_true", help="overwrite an existing file")
    build.set_defaults(func=_cmd_model_build)
    show = model_sub.add_parser("show", help="the parameters a model file holds")
    show.add_argument("model", help="a bundled model name or an MJCF path")
    show.add_argument("--json", action="store_true", help="print one JSON object")
    show.set_defaults(func=_cmd_model_show)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except InputError as exc:
        print(f"qcar-mj: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt as exc:
        print(f"qcar-mj: {exc or 'interrupted'}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except (SimulationError, ViewerError) as exc:
        print(f"qcar-mj: {exc}", file=sys.stderr)
        return EXIT_FAILED


if __name__ == "__main__":
    sys.exit(main())

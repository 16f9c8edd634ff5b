"""How fast and how exact the batch engine is: car-steps per second, the native-spring
floor, the Monte Carlo sweep's time, and the batch against the exact single-car driver.

    python scripts/bench_sweep.py [--cars 1000] [--repeats 3] [--skip-sweep] [--agreement]

1. **Batch speed**: N quarter cars (plant m_s spread over 500-700 kg, our choice) on the
   paper's scenario 2 (bump, h(t) = 15 + 10 sin(pi t) ms), closed loop with the
   sliding-mode controller, RK4 at 1 ms, 5 s: `qcar_mj.sim.batch.run_batch` end to end
   (model build, stepping, metrics), CPU and wall time, median of the repeats.
   **Native floor**: the same replicas of the vehicle file (drawing removed, tendons and
   motors kept) with MuJoCo's own springs and dampers on them (suspension tendon
   stiffness k_s1 + k_n1 d^3, damping the mean of b_e and b_c, tyre joint stiffness and
   damping), no callback, a flat road, a bare ``mj_step`` loop: what MuJoCo alone costs
   for these cars. The ratio is measured in the same run. **MuJoCo alone**: the batch's
   own model (`qcar_mj.sim.replicas.replica_model` of the same runs: no tendons or motors;
   springs, gravity and constraints off) stepped with no callback, so no force at all,
   twice: by ``mj_step`` (MuJoCo's RK4 pipeline, every stage evaluated four times), and
   as the batch steps it (`qcar_mj.sim.runge_kutta`: these replicas' position stage is
   constant, computed once, and every evaluation skips it). The second is the part of
   a car-step that is MuJoCo's, beside which our own share is measured; 1 M car-steps
   per CPU second is #17's target. (The native-spring replicas keep their tendons and
   motors, which cost MuJoCo about a third of a step: they are not this floor.)
2. **Monte Carlo**: ``qcar-mj sweep monte-carlo`` (1000 samples x 5 controllers x 5 s)
   into a temporary folder, wall and CPU time (this process's children).
3. **Agreement** (``--agreement``): every bundled scenario with every controller, run by
   the batch engine and by the exact driver (`qcar_mj.experiment.run_scenario`): the
   largest relative difference of any metric (a metric that is 0 in both counts 0), and
   whether the verdicts agree (`qcar_mj.analysis.verdict`).

Also: the same N cars as two batches in two threads (``run_batch(..., threads=2)``), the
wall time on this machine's two cores (and a check that the results are the same).

The machine has 2 cores and is shared (another engineer runs tests on it): figures vary
by 10-20 % from run to run; the ratios are measured side by side in one run.
"""

from __future__ import annotations

import argparse
import json
import math
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np

from qcar_mj.experiment import build_controller, run_scenario
from qcar_mj.scenarios import bundled_scenarios, load_scenario
from qcar_mj.sim.batch import BatchRun, run_batch
from qcar_mj.sim.replicas import replica_model
from qcar_mj.sim.runge_kutta import (
    STAGE_POS,
    new_work,
    position_stage_is_constant,
    rk4_step,
    step_arrays,
)
from qcar_mj.vehicle.model import resolve_model_path

MASS_RANGE_KG = (500.0, 700.0)
SWEEP_TARGET_S = 60.0


def _runs(n: int):
    scenario = load_scenario("paper-2")
    base = scenario.plant().params
    controller = build_controller(scenario, "smc")
    roads = scenario.corner_roads()
    masses = np.linspace(*MASS_RANGE_KG, n)
    return scenario, [BatchRun(base.replace(m_s=float(m)), roads, scenario.delays, controller,
                               scenario.settings) for m in masses]  # fmt: skip


def _native_model(n: int) -> mujoco.MjModel:
    """n replicas of the quarter car with MuJoCo's own springs and dampers."""
    path = resolve_model_path("quarter_car")
    source = mujoco.MjSpec.from_file(str(path))
    for kind in ("geoms", "sites", "lights"):
        for element in list(getattr(source, kind)):
            source.delete(element)
    root = mujoco.MjSpec()
    for name in ("timestep", "integrator", "gravity", "disableflags"):
        setattr(root.option, name, getattr(source.option, name))
    params = {k: float(source.numeric(f"fl_{k}").data[0])
              for k in ("k_s1", "k_n1", "b_e", "b_c", "k_f", "b_f")}  # fmt: skip
    for start in range(0, n, 32):
        group = mujoco.MjSpec()
        for name in ("timestep", "integrator", "gravity", "disableflags"):
            setattr(group.option, name, getattr(source.option, name))
        for k in range(min(32, n - start)):
            child = source.copy()
            tendon = child.tendon("suspension_fl")
            tendon.stiffness = [params["k_s1"], 0.0, params["k_n1"]]
            tendon.damping = [0.5 * (params["b_e"] + params["b_c"]), 0.0, 0.0]
            joint = child.joint("wheel_fl_z")
            joint.stiffness = [params["k_f"], 0.0, 0.0]
            joint.damping = [params["b_f"], 0.0, 0.0]
            group.attach(child, prefix=f"r{k}_", frame=group.worldbody.add_frame())
        root.attach(group, prefix=f"g{start}_", frame=root.worldbody.add_frame())
    return root.compile()


def _same(a: list, b: list) -> bool:
    """The same results, bit for bit (NaN metrics included)."""
    return json.dumps([r.as_json() for r in a]) == json.dumps([r.as_json() for r in b])


def _bare_steps(model: mujoco.MjModel, steps: int) -> tuple[float, float]:
    """(wall s, CPU s) of ``steps`` bare ``mj_step`` calls on ``model``, all cars moving."""
    data = mujoco.MjData(model)
    data.qvel[:] = 0.1
    wall0, cpu0 = time.perf_counter(), time.process_time()
    for _ in range(steps):
        mujoco.mj_step(model, data)
    return time.perf_counter() - wall0, time.process_time() - cpu0


def _bare_steps_skipping(model: mujoco.MjModel, steps: int) -> float:
    """CPU s of ``steps`` steps of ``model`` as the batch steps a model of slide joints
    (`qcar_mj.sim.runge_kutta`: the position stage once, then evaluations that skip it
    and `rk4_step`), no callback, all cars moving."""
    if not position_stage_is_constant(model):
        raise RuntimeError("the bench's replicas should have a constant position stage")
    data = mujoco.MjData(model)
    data.qvel[:] = 0.1
    work, arrays = new_work(model), step_arrays(data)
    h = float(model.opt.timestep)
    mujoco.mj_fwdPosition(model, data)
    cpu0 = time.process_time()
    for _ in range(steps):
        mujoco.mj_forwardSkip(model, data, STAGE_POS, 0)
        rk4_step(model._address, data._address, arrays, h, STAGE_POS, work)
    return time.process_time() - cpu0


def bench_batch(n: int, repeats: int) -> dict:
    scenario, runs = _runs(n)
    steps = scenario.settings.n_periods
    run_batch(scenario.model, runs[:2])  # compile and cache before timing
    native = _native_model(n)
    # MuJoCo's pipeline alone: the batch's own model, no callback, so no force (#17)
    stripped, _ = replica_model(scenario.model, [run.params for run in runs])
    ours, floor, bare, skipping, two = [], [], [], [], []
    for _ in range(repeats):
        wall0, cpu0 = time.perf_counter(), time.process_time()
        outcomes = run_batch(scenario.model, runs)
        ours.append((time.perf_counter() - wall0, time.process_time() - cpu0))
        floor.append(_bare_steps(native, steps))
        bare.append(_bare_steps(stripped, steps)[1])
        skipping.append(_bare_steps_skipping(stripped, steps))
        wall0, cpu0 = time.perf_counter(), time.process_time()
        threaded = run_batch(scenario.model, runs, threads=2)
        two.append((time.perf_counter() - wall0, time.process_time() - cpu0))
        assert _same(threaded, outcomes)  # the same results, bit for bit
    wall, cpu = statistics.median(w for w, _ in ours), statistics.median(c for _, c in ours)
    n_cpu = statistics.median(c for _, c in floor)
    ratios = [c / f for (_, c), (_, f) in zip(ours, floor, strict=True)]
    wall2 = statistics.median(w for w, _ in two)
    return {
        "cars": n, "steps": steps, "wall_s": wall, "cpu_s": cpu,
        "car_steps_per_s_cpu": n * steps / cpu, "car_steps_per_s_wall": n * steps / wall,
        "native_cpu_s": n_cpu, "native_car_steps_per_s_cpu": n * steps / n_cpu,
        "ratio_to_native_cpu": statistics.median(ratios),
        "mujoco_alone_car_steps_per_s_cpu": n * steps / statistics.median(bare),
        "ratio_to_mujoco_alone_cpu": statistics.median(
            c / m for (_, c), m in zip(ours, bare, strict=True)),
        "mujoco_alone_skipping_car_steps_per_s_cpu": n * steps / statistics.median(skipping),
        "ratio_to_mujoco_alone_skipping_cpu": statistics.median(
            c / m for (_, c), m in zip(ours, skipping, strict=True)),
        "two_threads_wall_s": wall2, "two_threads_car_steps_per_s_wall": n * steps / wall2,
        "two_threads_cpu_s": statistics.median(c for _, c in two),
        "diverged": sum(o.diverged for o in outcomes),
    }  # fmt: skip


def bench_sweep() -> dict:
    with tempfile.TemporaryDirectory() as folder:
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        wall0 = time.perf_counter()
        out = subprocess.run(
            [sys.executable, "-m", "qcar_mj.cli", "sweep", "monte-carlo", "--out",
             str(Path(folder) / "mc"), "--json"], capture_output=True, text=True, check=True,
        )  # fmt: skip
        wall = time.perf_counter() - wall0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
    result = json.loads(out.stdout)
    cpu = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    return {"runs": result["runs"], "failed": result["failed"], "diverged": result["diverged"],
            "wall_s": wall, "children_cpu_s": cpu, "sweep_elapsed_s": result["elapsed_s"],
            "sweep_cpu_s": result["cpu_s"], "workers": result["workers"]}  # fmt: skip


def _relative(a: float, b: float) -> float:
    if a == b or (math.isnan(a) and math.isnan(b)):
        return 0.0
    return abs(a - b) / abs(b) if b != 0 else math.inf


def agreement() -> list[dict]:
    rows = []
    for name in bundled_scenarios():
        scenario = load_scenario(name)
        plant = scenario.plant().params
        for controller in ("smc", "hinf", "lqr", "skyhook", "passive"):
            built = build_controller(scenario, controller)
            run = BatchRun(plant, scenario.corner_roads(), scenario.delays, built,
                           scenario.settings, scenario.disturbance, scenario.metrics_window_s,
                           initial_state=scenario.initial_state)
            (batch,) = run_batch(scenario.model, [run])
            single = run_scenario(scenario, built)
            a, b = batch.metrics.as_dict(), single.metrics.as_dict()
            worst = max(b, key=lambda k: _relative(a[k], b[k]))
            rows.append({
                "scenario": name, "controller": controller,
                "max_relative_difference": _relative(a[worst], b[worst]), "metric": worst,
                "verdict_single": single.verdict.word,
                "verdict_batch": batch.verdict.word,
            })  # fmt: skip
            print(f"  {name:20s} {controller:8s} {rows[-1]['max_relative_difference']:.2e} "
                  f"({worst}) {rows[-1]['verdict_single']}/{rows[-1]['verdict_batch']}",
                  file=sys.stderr, flush=True)  # fmt: skip
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cars", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--skip-sweep", action="store_true")
    parser.add_argument("--agreement", action="store_true")
    args = parser.parse_args()
    for name in ("cars", "repeats"):
        if getattr(args, name) < 1:
            parser.error(f"--{name} must be at least 1, not {getattr(args, name)}")
    out: dict = {"batch": bench_batch(args.cars, args.repeats)}
    b = out["batch"]
    print(f"batch, {b['cars']} quarter cars, SMC, h(t), RK4 1 ms, {b['steps']} steps (median of "
          f"{args.repeats}): {b['car_steps_per_s_cpu'] / 1e6:.3f} M car-steps per CPU second, "
          f"{b['car_steps_per_s_wall'] / 1e6:.3f} M per wall second; native springs "
          f"{b['native_car_steps_per_s_cpu'] / 1e6:.3f} M per CPU second; ratio "
          f"{b['ratio_to_native_cpu']:.2f}x; MuJoCo alone (the batch's model, no callback) "
          f"{b['mujoco_alone_car_steps_per_s_cpu'] / 1e6:.3f} M per CPU second (ours "
          f"{b['ratio_to_mujoco_alone_cpu']:.2f}x that), stepped as the batch steps it "
          f"(position stage once) {b['mujoco_alone_skipping_car_steps_per_s_cpu'] / 1e6:.3f} M "
          f"(ours {b['ratio_to_mujoco_alone_skipping_cpu']:.2f}x that); two threads: "
          f"{b['two_threads_car_steps_per_s_wall'] / 1e6:.3f} M per wall second "
          f"({b['two_threads_wall_s']:.2f} s wall, "
          f"{b['two_threads_cpu_s']:.2f} s CPU)")  # fmt: skip
    if not args.skip_sweep:
        out["monte_carlo"] = s = bench_sweep()
        print(f"monte-carlo sweep: {s['runs']} runs in {s['wall_s']:.1f} s wall for the command "
              f"({s['sweep_elapsed_s']:.1f} s running the batches after planning; "
              f"{s['sweep_cpu_s']:.1f} s CPU, {s['workers']} workers; target < "
              f"{SWEEP_TARGET_S:g} s)")  # fmt: skip
    if args.agreement:
        out["agreement"] = rows = agreement()
        print("\n| scenario | controller | largest relative metric difference | metric | "
              "verdict single / batch |\n|---|---|---:|---|---|")  # fmt: skip
        for r in rows:
            print(f"| {r['scenario']} | {r['controller']} | {r['max_relative_difference']:.1e} | "
                  f"{r['metric']} | {r['verdict_single']} / {r['verdict_batch']} |")  # fmt: skip
        worst = max(rows, key=lambda r: r["max_relative_difference"])
        print(f"\nlargest: {worst['max_relative_difference']:.2e} ({worst['scenario']}, "
              f"{worst['controller']}, {worst['metric']}); verdicts agree: "
              f"{all(r['verdict_single'] == r['verdict_batch'] for r in rows)}")  # fmt: skip
    print(json.dumps(out, indent=1), file=sys.stderr)


if __name__ == "__main__":
    main()

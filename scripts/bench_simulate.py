"""How fast one run is: CPU per control period, against a bare ``mj_step`` loop.

Runs 10 s of simulated time at 1 kHz control and 1 ms RK4 steps for several vehicles,
controllers and delay settings, repeats each, and prints medians: wall and CPU time, the
real-time factor, the CPU per control period, and that over the CPU per step of a bare
``mj_step`` loop on the same vehicle model (no callbacks, no controller), measured in
the same run. Each case runs the one driver twice: with the controller's compiled law,
and with the same controller as a Python subclass (no compiled law: the driver calls
its ``__call__`` through a C function pointer once per control period, the way a
controller of the user's own runs; the same numbers bit for bit), so the cost of a
controller in Python is measured side by side. ``--profile`` prints a cProfile summary
of one run (paper-2, SMC) both ways. The machine has 2 cores and is shared: figures vary
by 10-20 % from run to run.

``--cases TEXT`` (repeatable) runs only the cases whose label contains one of the texts.

    python scripts/bench_simulate.py [--repeats 5] [--profile] [--cases TEXT ...]
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import statistics
import time

import mujoco
import numpy as np

from qcar_mj.controllers.registry import make_controller
from qcar_mj.inputs.delay import NoDelay, SinusoidalDelay
from qcar_mj.inputs.iso8608 import IsoRoad
from qcar_mj.inputs.measured import MeasuredRoad
from qcar_mj.inputs.roads import BumpRoad, FlatRoad
from qcar_mj.inputs.tracks import Tracks
from qcar_mj.sim.settings import SimSettings
from qcar_mj.sim.simulate import simulate
from qcar_mj.vehicle.model import load_vehicle

DURATION_S = 10.0
FIGURE6_DELAY = SinusoidalDelay(mean_s=0.015, amplitude_s=0.010, frequency_hz=0.5)
ONE_SIDED = Tracks(BumpRoad(), FlatRoad())
BARE_STEPS = 10_000
#: The measured-road case's table: our choice, 4001 points every 5 cm over 200 m (the
#: distance driven in 10 s at 20 m/s), the heights of the ISO 8608 C road of the ISO case
#: at those distances, driven at 20 m/s (a clamped cubic spline, 4000 pieces).
CSV_SPEED_M_PER_S = 20.0
CSV_POINTS = 4001
CSV_SPACING_M = 0.05


def measured_road() -> MeasuredRoad:
    """The CSV-road case's profile (`CSV_POINTS` points of an ISO C road, see above)."""
    x = CSV_SPACING_M * np.arange(CSV_POINTS)
    heights, _ = IsoRoad("C", 1.0, seed=1).profile(x)  # at 1 m/s, t = x
    return MeasuredRoad(x, heights, CSV_SPEED_M_PER_S)


def bare_step_us(model_name: str) -> float:
    """CPU per bare RK4 ``mj_step`` of the model (µs), no callbacks."""
    vehicle = load_vehicle(model_name, timestep_s=1e-3, integrator="rk4")
    data = mujoco.MjData(vehicle.model)
    cpu0 = time.process_time()
    for _ in range(BARE_STEPS):
        mujoco.mj_step(vehicle.model, data)
    return 1e6 * (time.process_time() - cpu0) / BARE_STEPS


def _in_python(controller):
    """The controller as a subclass of its class: no compiled law, its ``__call__`` runs."""
    twin = type(f"Python{type(controller).__name__}", (type(controller),), {})
    other = twin.__new__(twin)
    other.__dict__.update(controller.__dict__)
    return other


def _run(model, name, road, delay, settings, mode):
    vehicle = load_vehicle(model)
    controller = make_controller(name, vehicle.params, delay)
    if mode == "python":
        controller = _in_python(controller)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    simulate(vehicle, road, controller, delay=delay, settings=settings)
    return time.perf_counter() - wall0, time.process_time() - cpu0


def profile(mode: str) -> str:
    """cProfile of paper-2 (bump, h(t)) with the SMC, top functions by own time."""
    settings = SimSettings(duration_s=5.0, control_rate_hz=1000.0, timestep_s=1e-3)
    vehicle = load_vehicle("quarter_car")
    controller = make_controller("smc", vehicle.params, FIGURE6_DELAY)
    if mode == "python":
        controller = _in_python(controller)
    profiler = cProfile.Profile()
    profiler.enable()
    simulate(vehicle, BumpRoad(), controller, delay=FIGURE6_DELAY, settings=settings)
    profiler.disable()
    out = io.StringIO()
    pstats.Stats(profiler, stream=out).sort_stats("tottime").print_stats(8)
    return out.getvalue()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--profile", action="store_true")
    parser.add_argument("--cases", action="append", default=None,
                        help="only the cases whose label contains this (repeatable)")
    args = parser.parse_args()
    settings = SimSettings(duration_s=DURATION_S, control_rate_hz=1000.0, timestep_s=1e-3)
    unsplit = SimSettings(duration_s=DURATION_S, control_rate_hz=1000.0, timestep_s=1e-3,
                          split_at_jumps=False)  # fmt: skip
    cases = [
        ("quarter car, passive, bump", "quarter_car", "passive", BumpRoad(), NoDelay(), settings),
        ("quarter car, smc, bump", "quarter_car", "smc", BumpRoad(), NoDelay(), settings),
        ("quarter car, smc, bump, h(t) of Fig. 6", "quarter_car", "smc", BumpRoad(),
         FIGURE6_DELAY, settings),
        ("quarter car, smc, bump, h(t), no splitting", "quarter_car", "smc", BumpRoad(),
         FIGURE6_DELAY, unsplit),
        ("quarter car, lqr, bump, h(t)", "quarter_car", "lqr", BumpRoad(), FIGURE6_DELAY,
         settings),
        ("quarter car, lqr, ISO 8608 C, h(t)", "quarter_car", "lqr", IsoRoad("C", 20.0, seed=1),
         FIGURE6_DELAY, settings),
        ("quarter car, lqr, measured (CSV) road, h(t)", "quarter_car", "lqr", measured_road(),
         FIGURE6_DELAY, settings),
        ("half car, smc, bump", "half_car", "smc", BumpRoad(), NoDelay(), settings),
        ("full car, passive, one-sided bump", "full_car", "passive", ONE_SIDED, NoDelay(),
         settings),
        ("full car, smc, one-sided bump", "full_car", "smc", ONE_SIDED, NoDelay(), settings),
        ("full car, smc, one-sided bump, h(t) of Fig. 6", "full_car", "smc", ONE_SIDED,
         FIGURE6_DELAY, settings),
    ]  # fmt: skip
    if args.cases:
        cases = [case for case in cases if any(part in case[0] for part in args.cases)]
    bare = {m: statistics.median(bare_step_us(m) for _ in range(args.repeats))
            for m in ("quarter_car", "half_car", "full_car")}  # fmt: skip
    print(f"{DURATION_S:g} s simulated, 1 kHz control, RK4 1 ms; median of {args.repeats}. Bare "
          "mj_step (no callbacks): " + ", ".join(f"{m} {us:.2f} µs" for m, us in bare.items())
          + "\n")  # fmt: skip
    print("| case | wall (s) | CPU (s) | real-time factor | µs per control period | × bare "
          "mj_step | controller in Python: µs per period | × bare |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|")
    for label, model, name, road, delay, case_settings in cases:
        fast, slow = [], []
        for _ in range(args.repeats):
            fast.append(_run(model, name, road, delay, case_settings, "compiled"))
            slow.append(_run(model, name, road, delay, case_settings, "python"))
        wall = statistics.median(w for w, _ in fast)
        cpu = statistics.median(c for _, c in fast)
        cpu_python = statistics.median(c for _, c in slow)
        periods = case_settings.n_periods
        per, per_python = 1e6 * cpu / periods, 1e6 * cpu_python / periods
        print(f"| {label} | {wall:.3f} | {cpu:.3f} | {DURATION_S / wall:.1f}× | {per:.1f} | "
              f"{per / bare[model]:.2f}× | {per_python:.1f} | "
              f"{per_python / bare[model]:.1f}× |")  # fmt: skip
    if args.profile:
        for mode in ("python", "compiled"):
            print(f"\nprofile, paper-2 SMC 5 s, controller law {mode}:\n{profile(mode)}")


if __name__ == "__main__":
    main()

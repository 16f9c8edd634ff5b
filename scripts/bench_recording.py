"""What recording to Rerun adds to a run's time (issue #4: less than 20 %).

A 10 s run at 1 kHz control (the bundled quarter car, the paper's bump, the passive
controller, RK4 at the model's 1 ms step) is timed three ways, interleaved, several times:

- ``run``: `qcar_mj.sim.simulate.simulate` alone;
- ``run + record_trajectory``: the run, then `Recording.record_trajectory` into a new
  ``.rrd`` file (opening and closing the file included);
- ``run + streaming``: the run with ``on_block`` streaming each block of samples into a
  new ``.rrd`` file (`Recording.stream`, default send interval).

It prints a markdown table: the medians (and minima) of the wall time, the overhead of
the median against the run alone, the time spent inside the recording calls themselves
(opening, ``record_trajectory`` or every ``on_block``, closing: less noisy than a
difference of two wall times on a busy machine), and the file size. Usage::

    python scripts/bench_recording.py [--repeats N] [--block-size N]
"""

from __future__ import annotations

import argparse
import gc
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from qcar_mj.controllers import PassiveController
from qcar_mj.inputs.roads import BumpRoad
from qcar_mj.recording import Recording
from qcar_mj.sim.settings import SimSettings
from qcar_mj.sim.simulate import simulate
from qcar_mj.vehicle.model import load_vehicle

#: The run of the issue: 10 s at 1 kHz control.
DURATION_S = 10.0
CONTROL_RATE_HZ = 1000.0
#: Default repetitions (medians are reported) and streaming block size (samples).
DEFAULT_REPEATS = 7
DEFAULT_BLOCK_SIZE = 1000
#: The issue's limit on the overhead of recording.
TARGET_OVERHEAD = 0.20


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=DEFAULT_REPEATS)
    parser.add_argument("--block-size", type=int, default=DEFAULT_BLOCK_SIZE)
    args = parser.parse_args()

    vehicle = load_vehicle()
    road = BumpRoad()
    settings = SimSettings(duration_s=DURATION_S, control_rate_hz=CONTROL_RATE_HZ)

    def run(on_block=None):
        return simulate(vehicle, road, PassiveController(), settings=settings,
                        on_block=on_block, block_size=args.block_size)  # fmt: skip

    with tempfile.TemporaryDirectory() as tmp:
        post_path, stream_path = Path(tmp, "post_hoc.rrd"), Path(tmp, "streamed.rrd")

        def alone() -> float:
            run()
            return 0.0

        def post_hoc() -> float:
            trajectory = run()
            start = time.perf_counter()
            with Recording(post_path) as rec:
                rec.record_trajectory(trajectory, "bump/passive")
            return time.perf_counter() - start

        def streamed() -> float:
            spent = 0.0
            start = time.perf_counter()
            rec = Recording(stream_path)
            run_stream = rec.stream("bump/passive")
            spent += time.perf_counter() - start

            def on_block(block) -> None:
                nonlocal spent
                start = time.perf_counter()
                run_stream.on_block(block)
                spent += time.perf_counter() - start

            run(on_block)
            start = time.perf_counter()
            run_stream.close()
            rec.close()
            return spent + time.perf_counter() - start

        cases: dict[str, Callable[[], float]] = {
            "run": alone,
            "run + record_trajectory": post_hoc,
            "run + streaming (on_block)": streamed,
        }
        run()  # warm-up: imports, caches
        walls: dict[str, list[float]] = {name: [] for name in cases}
        inside: dict[str, list[float]] = {name: [] for name in cases}
        for _ in range(args.repeats):
            for name, case in cases.items():
                gc.collect()
                start = time.perf_counter()
                inside[name].append(case())
                walls[name].append(time.perf_counter() - start)
        sizes = {"run + record_trajectory": post_path.stat().st_size,
                 "run + streaming (on_block)": stream_path.stat().st_size}  # fmt: skip

    n_samples = settings.n_periods + 1
    base = statistics.median(walls["run"])
    print(f"{DURATION_S:g} s run at {CONTROL_RATE_HZ:g} Hz control ({n_samples} samples), "
          f"median of {args.repeats}, simulate block_size {args.block_size}\n")  # fmt: skip
    print("| case | wall median (s) | wall min (s) | wall overhead | "
          "recording calls (s) | recording / run | file |")  # fmt: skip
    print("|---|---|---|---|---|---|---|")
    worst = 0.0
    for name in cases:
        median = statistics.median(walls[name])
        if name == "run":
            print(f"| {name} | {median:.3f} | {min(walls[name]):.3f} | | | | |")
            continue
        overhead = median / base - 1.0
        own = statistics.median(inside[name])
        worst = max(worst, overhead)
        print(f"| {name} | {median:.3f} | {min(walls[name]):.3f} | {overhead * 100.0:+.1f} % | "
              f"{own:.3f} | {own / base * 100.0:.1f} % | {sizes[name] / 1e6:.2f} MB |")  # fmt: skip
    verdict = "meets" if worst < TARGET_OVERHEAD else "MISSES"
    print(f"\nworst wall overhead {worst * 100.0:.1f} %: {verdict} the "
          f"{TARGET_OVERHEAD:.0%} target")  # fmt: skip


if __name__ == "__main__":
    main()

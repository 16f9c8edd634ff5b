"""The half- and full-car scenarios with every controller: the README's results table.

Runs ``half-bump``, ``full-bump``, ``full-one-sided-bump`` and ``full-iso-c`` with smc,
hinf, lqr, skyhook and passive and prints one Markdown row per run: the chassis
accelerations (RMS), the ISO 2631-1 combined weighted RMS, the largest suspension travel
and tyre load ratio over the corners, the largest RMS actuator force over the corners,
the status, and the wall time of the run.

    python scripts/vehicle_table.py [--scenarios half-bump full-bump ...]
"""

from __future__ import annotations

import argparse
import time

from qcar_mj.experiment import run_scenario
from qcar_mj.scenarios import load_scenario
from qcar_mj.studies.reproduce import CONTROLLERS

SCENARIOS = ("half-bump", "full-bump", "full-one-sided-bump", "full-iso-c")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", nargs="+", default=list(SCENARIOS))
    parser.add_argument("--controllers", nargs="+", default=list(CONTROLLERS))
    args = parser.parse_args()
    print("| scenario | controller | RMS heave acc (m/s²) | RMS pitch acc (rad/s²) | "
          "RMS roll acc (rad/s²) | ISO 2631 a_v (m/s²) | max travel (m) | "
          "max tyre load ratio | max RMS force (N) | status | run (s) |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for name in args.scenarios:
        scenario = load_scenario(name)
        corners = scenario.model_params.corner_names
        for controller in args.controllers:
            started = time.perf_counter()
            outcome = run_scenario(scenario, controller)
            elapsed = time.perf_counter() - started
            m = outcome.metrics.as_dict()
            worst = {
                key: max(m[f"{key}_{c}"] for c in corners)
                for key in ("max_suspension_travel", "peak_tyre_load_ratio", "rms_control")
            }
            roll = f"{m['rms_roll_acc']:.3g}" if "rms_roll_acc" in m else "—"
            print(
                f"| {name} | {controller} | {m['rms_heave_acc']:.3g} | {m['rms_pitch_acc']:.3g} | "
                f"{roll} | {m['rms_weighted_acc']:.3g} | {worst['max_suspension_travel']:.3g} | "
                f"{worst['peak_tyre_load_ratio']:.3g} | {worst['rms_control']:.4g} | "
                f"{outcome.verdict.word} | {elapsed:.1f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()

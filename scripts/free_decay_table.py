"""The free-decay tables of docs/free_decay.md: identified vs analytic modes, and the
amplitude dependence of the bundled (nonlinear) quarter car.

    python scripts/free_decay_table.py

Runs the bundled free-decay scenarios as they are and with linear forces (k_n1 = 0,
b_e = b_c = their mean, the analytic model's slope), identifies their modes
(`qcar_mj.analysis.free_decay`) and prints Markdown tables.
"""

from __future__ import annotations

import dataclasses

import numpy as np

import qcar_mj as qm
from qcar_mj.analysis.free_decay import (
    analytic_eigenvalues,
    compare_with_eigenvalues,
    identify_free_decay,
)

SCENARIOS = ("quarter-free-decay", "quarter-free-decay-wheel", "full-free-decay-heave",
             "full-free-decay-roll")  # fmt: skip
#: Releases of the amplitude table (m): our choice, 1 mm to 10 cm, up and down.
RELEASES_M = (0.001, 0.01, 0.05, 0.10, -0.05)


def linear_overrides(params) -> dict[str, float]:
    out = {"k_n1": 0.0}
    for c in params.corners:
        tag = "" if params.n_corners == 1 else f"_{c.name}"
        out[f"b_e{tag}"] = out[f"b_c{tag}"] = 0.5 * (c.b_e + c.b_c)
    return out


def rows(scenario) -> list[str]:
    result = qm.run(scenario)
    decay = identify_free_decay(result)
    out = []
    for row in compare_with_eigenvalues(decay, analytic_eigenvalues(result.plant_params)):
        if np.isnan(row.analytic_frequency_hz):
            continue
        m = row.mode
        out.append(f"| {m.coordinate} | {row.analytic_frequency_hz:.4f} | "
                   f"{row.analytic_damping_ratio:.4f} | {m.frequency_hz:.4f} | "
                   f"{m.damping_ratio:.4f} | {row.frequency_relative_difference:+.1e} | "
                   f"{row.damping_relative_difference:+.1e} | {m.energy_share:.1e} |")  # fmt: skip
    unpaired = sum(np.isnan(r.analytic_frequency_hz) for r in
                   compare_with_eigenvalues(decay, analytic_eigenvalues(result.plant_params)))
    out.append(f"| (order {decay.order}, misfit {decay.residual:.1e}, {unpaired} unpaired) "
               "| | | | | | | |")
    return out


def main() -> None:
    header = ("| in | analytic f_n (Hz) | analytic ζ | identified f_n (Hz) | identified ζ | "
              "Δf/f | Δζ/ζ | energy share |\n|---|---:|---:|---:|---:|---:|---:|---:|")
    for linear in (True, False):
        print(f"\n### {'Linear forces (k_n1 = 0, b_e = b_c = mean)' if linear else 'Bundled'}\n")
        for name in SCENARIOS:
            scenario = qm.load_scenario(name)
            if linear:
                overrides = {**scenario.plant_overrides,
                             **linear_overrides(scenario.model_params)}  # fmt: skip
                scenario = dataclasses.replace(scenario, plant_overrides=overrides)
            print(f"\n`{name}`{' (linear forces)' if linear else ''}\n\n{header}")
            print("\n".join(rows(scenario)))
    print("\n### Amplitude (bundled quarter car, heave release)\n")
    print("| release (m) | body f_n (Hz) | body ζ | wheel f_n (Hz) | wheel ζ | misfit |")
    print("|---:|---:|---:|---:|---:|---:|")
    base = qm.load_scenario("quarter-free-decay")
    for release in RELEASES_M:
        scenario = qm.make_scenario("amp", controller="passive", settings=base.settings,
                                    initial={"heave_m": release})  # fmt: skip
        result = qm.run(scenario)
        decay = identify_free_decay(result)
        paired = [r.mode for r in compare_with_eigenvalues(
            decay, analytic_eigenvalues(result.plant_params))
            if not np.isnan(r.analytic_frequency_hz)]  # fmt: skip
        body, wheel = sorted(paired, key=lambda m: m.frequency_hz)
        print(f"| {release:+.3f} | {body.frequency_hz:.5f} | {body.damping_ratio:.5f} | "
              f"{wheel.frequency_hz:.4f} | {wheel.damping_ratio:.4f} | "
              f"{decay.residual:.1e} |")  # fmt: skip


if __name__ == "__main__":
    main()

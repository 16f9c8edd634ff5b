"""Delay margins of the H∞ designs over the choices that decide them (issue 11, item 2).

The verdict "H∞ loses stability under scenario 2's delay" depends on the design's
suboptimality γ/γ_opt, on the tyre damping b_f the design model assumes, and on the
plant's sprung mass. `hinf_delay_margin` designs the H∞ gain on a nominal vehicle with
the given b_f (every corner) and returns the delay margin of that gain on the linearised
*plant* with the given m_s (the plant keeps its own b_f and every other coefficient):
the constant delay, the same on every actuator, below which the linear loop is stable.
``h_max_s > 0`` does the same for the delay-aware design of `hinf_delay` (Padé model of
h_max, dynamic law). `hinf_margin_table` tabulates it over the issue's ranges.

These are linear, constant-delay margins: a margin below a scenario's peak delay predicts
the nonlinear run's instability well (paper-2: 13.5 ms < 25 ms, and the run grows), but
the time-varying delay and the nonlinear springs are not in them.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable

from qcar_mj.controllers.delay_margin import delay_margin, dynamic_delay_margin
from qcar_mj.controllers.hinf import design_hinf
from qcar_mj.controllers.hinf_delay import PADE_ORDER, design_hinf_delay
from qcar_mj.controllers.linear_model import DesignLimits, linear_vehicle
from qcar_mj.vehicle.params import QuarterCarParams, VehicleParams, as_vehicle

__all__ = [
    "ISSUE_DESIGN_B_F_N_S_PER_M",
    "ISSUE_PLANT_M_S_KG",
    "ISSUE_SUBOPTIMALITIES",
    "HInfMarginCase",
    "hinf_delay_margin",
    "hinf_margin_table",
]

#: The ranges of issue 11, item 2 (γ/γ_opt; design b_f in N s/m; plant m_s in kg).
ISSUE_SUBOPTIMALITIES = (1.01, 1.05, 1.1, 1.2, 1.5)
ISSUE_DESIGN_B_F_N_S_PER_M = (0.0, 1000.0)
ISSUE_PLANT_M_S_KG = (600.0, 650.0, 700.0)


@dataclasses.dataclass(frozen=True)
class HInfMarginCase:
    """One design's delay margin on one plant (SI).

    Attributes
    ----------
    suboptimality
        design γ / γ_opt.
    design_b_f_N_s_per_m
        tyre damping in the design model (N s/m).
    plant_m_s_kg
        sprung mass of the plant the margin is computed on (kg).
    h_max_s
        the delay the design models (s); 0 for the delay-free ``hinf``.
    gamma_optimal, gamma_design
        of the design (s/m).
    delay_margin_s
        τ_max on the plant (s; ``math.inf`` without crossover, 0 if
        unstable without delay).
    critical_rad_s
        the crossover that sets it (rad/s), or None.
    stable_without_delay
        whether the undelayed linear loop on the plant is stable.
    """

    suboptimality: float
    design_b_f_N_s_per_m: float
    plant_m_s_kg: float
    h_max_s: float
    gamma_optimal: float
    gamma_design: float
    delay_margin_s: float
    critical_rad_s: float | None
    stable_without_delay: bool

    def as_dict(self) -> dict:
        """JSON-able (an infinite margin as None)."""
        out = dataclasses.asdict(self)
        if not math.isfinite(self.delay_margin_s):
            out["delay_margin_s"] = None
        return out


def _with_tyre_damping(vehicle: VehicleParams, b_f: float) -> VehicleParams:
    corners = tuple(dataclasses.replace(c, b_f=float(b_f)) for c in vehicle.corners)
    return dataclasses.replace(vehicle, corners=corners)


def _design(nominal: VehicleParams, suboptimality: float, h_max_s: float, pade_order: int,
            limits: DesignLimits | None):  # fmt: skip
    if h_max_s == 0.0:
        return design_hinf(nominal, limits, suboptimality)
    return design_hinf_delay(nominal, h_max_s, limits, suboptimality, pade_order)


def _margin_on(design, plant: VehicleParams, gamma_opt: float, gamma: float, key: tuple
               ) -> HInfMarginCase:  # fmt: skip
    model = linear_vehicle(plant)
    if hasattr(design, "controller"):
        margin = dynamic_delay_margin(model.A, model.B_u, design.controller)
    else:
        margin = delay_margin(model.A, model.B_u, design.K)
    return HInfMarginCase(*key, gamma_opt, gamma, margin.delay_s, margin.critical_rad_s,
                          margin.stable_without_delay)  # fmt: skip


def hinf_delay_margin(
    suboptimality: float,
    design_b_f_N_s_per_m: float,
    plant_m_s_kg: float,
    base: VehicleParams | QuarterCarParams | None = None,
    h_max_s: float = 0.0,
    pade_order: int = PADE_ORDER,
    limits: DesignLimits | None = None,
) -> HInfMarginCase:
    """The delay margin (s) of the H∞ design at ``suboptimality`` × γ_opt on ``base``
    with tyre damping ``design_b_f_N_s_per_m`` (N s/m), on the plant ``base`` with sprung
    mass ``plant_m_s_kg`` (kg) (module docstring). ``base`` defaults to the quarter car
    (`QuarterCarParams()`, the paper scenarios' vehicle: 600 kg, b_f = 1000 N s/m);
    ``h_max_s > 0`` (s) takes the delay-aware design of `hinf_delay` instead."""
    vehicle = as_vehicle(base if base is not None else QuarterCarParams())
    nominal = _with_tyre_damping(vehicle, design_b_f_N_s_per_m)
    design = _design(nominal, suboptimality, h_max_s, pade_order, limits)
    plant = dataclasses.replace(vehicle, m_s=float(plant_m_s_kg))
    key = (float(suboptimality), float(design_b_f_N_s_per_m), float(plant_m_s_kg),
           float(h_max_s))  # fmt: skip
    return _margin_on(design, plant, design.gamma_optimal, design.gamma_design, key)


def hinf_margin_table(
    suboptimalities: Iterable[float] = ISSUE_SUBOPTIMALITIES,
    design_b_f_N_s_per_m: Iterable[float] = ISSUE_DESIGN_B_F_N_S_PER_M,
    plant_m_s_kg: Iterable[float] = ISSUE_PLANT_M_S_KG,
    base: VehicleParams | QuarterCarParams | None = None,
    h_max_s: float = 0.0,
    pade_order: int = PADE_ORDER,
    limits: DesignLimits | None = None,
) -> tuple[HInfMarginCase, ...]:
    """`hinf_delay_margin` over every combination (suboptimality outermost, then design
    b_f, then plant m_s), one design per (suboptimality, b_f)."""
    vehicle = as_vehicle(base if base is not None else QuarterCarParams())
    masses = tuple(float(m) for m in plant_m_s_kg)
    rows = []
    for ratio in suboptimalities:
        for b_f in design_b_f_N_s_per_m:
            design = _design(_with_tyre_damping(vehicle, b_f), ratio, h_max_s, pade_order,
                             limits)  # fmt: skip
            for m_s in masses:
                plant = dataclasses.replace(vehicle, m_s=m_s)
                key = (float(ratio), float(b_f), m_s, float(h_max_s))
                rows.append(_margin_on(design, plant, design.gamma_optimal,
                                       design.gamma_design, key))  # fmt: skip
    return tuple(rows)

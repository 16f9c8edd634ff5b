"""Active skyhook damping, u = -c_sky ż_s - c_gnd ż_u (optional groundhook term).

Method (Karnopp, Crosby & Harwood, "Vibration control using semi-active force
generators", J. Eng. Industry 96(2), 1974). A damper to an inertial "sky" on the sprung
mass alone makes its transmissibility that of x'' + 2ζω_n x' + ω_n^2 x = ω_n^2 z_r,
which for ζ = 1/√2 is the maximally flat (Butterworth) second-order response: no
resonant amplification and the fastest roll-off. The sprung ("body") mode of the
quarter car has the ride rate k_ride = k_s1 k_f / (k_s1 + k_f) (spring and tyre in
series), so

    c_sky = 2 ζ sqrt(k_ride m_s),   ζ = `SKYHOOK_DAMPING_RATIO` = 1/√2,

from the controller's nominal parameters (the linear spring k_s1; the cubic term is
zero at equilibrium). The groundhook gain c_gnd on the wheel velocity is 0 by default.
The passive damper stays in the plant; the actuator adds the skyhook force on top.

Per corner. On a vehicle with several corners each corner gets its own c_sky from its
quarter-car equivalent (static share of the sprung mass, `VehicleParams.quarter_car`)
and acts on the body's vertical velocity at its strut: u_i = -c_sky,i ż_s,i.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from qcar_mj.controllers.base import CommandHistory, Measurement
from qcar_mj.controllers.catalog import described
from qcar_mj.controllers.entry import ControllerEntry, Option, option_number
from qcar_mj.controllers.laws import LAW_SKYHOOK, LawParams, vehicle_law
from qcar_mj.errors import InputError
from qcar_mj.physical_ranges import check_range
from qcar_mj.vehicle.params import QuarterCarParams, VehicleParams, as_vehicle

__all__ = [
    "ENTRY",
    "SKYHOOK_DAMPING_RATIO",
    "SkyhookController",
    "ride_rate_N_per_m",
    "skyhook_coefficient_N_s_per_m",
]

#: Skyhook damping ratio of the sprung mode: 1/√2, the maximally flat transmissibility
#: (Karnopp et al. 1974; a Butterworth second-order response).
SKYHOOK_DAMPING_RATIO = 1.0 / math.sqrt(2.0)


def ride_rate_N_per_m(params: QuarterCarParams) -> float:
    """Suspension and tyre springs in series, k_s1 k_f / (k_s1 + k_f) (N/m)."""
    return params.k_s1 * params.k_f / (params.k_s1 + params.k_f)


def skyhook_coefficient_N_s_per_m(
    params: QuarterCarParams, damping_ratio: float = SKYHOOK_DAMPING_RATIO
) -> float:
    """c_sky = 2 ζ sqrt(k_ride m_s) (N s/m)."""
    return 2.0 * damping_ratio * math.sqrt(ride_rate_N_per_m(params) * params.m_s)


class SkyhookController:
    """u_i = -c_sky,i ż_s,i - c_gnd,i ż_u,i (N) per corner, gains in N s/m.

    Build with `SkyhookController.from_params` to derive c_sky from nominal parameters.

    Parameters
    ----------
    c_sky_N_s_per_m
        one gain for every corner or one per corner.
    c_ground_N_s_per_m
        the same for the groundhook gain (default 0).
    """

    name = "skyhook"
    internal_names: tuple[str, ...] = ()

    def __init__(
        self,
        c_sky_N_s_per_m: float | Sequence[float],
        c_ground_N_s_per_m: float | Sequence[float] = 0.0,
    ) -> None:
        self.c_sky_N_s_per_m = _gains("c_sky_N_s_per_m", c_sky_N_s_per_m)
        self.c_ground_N_s_per_m = _gains("c_ground_N_s_per_m", c_ground_N_s_per_m)

    @classmethod
    def from_params(
        cls,
        nominal: VehicleParams | QuarterCarParams,
        damping_ratio: float = SKYHOOK_DAMPING_RATIO,
        c_ground_N_s_per_m: float = 0.0,
    ) -> SkyhookController:
        """c_sky per corner from the nominal parameters at ``damping_ratio``."""
        nominal = as_vehicle(nominal)
        gains = [
            skyhook_coefficient_N_s_per_m(nominal.quarter_car(i), damping_ratio)
            for i in range(nominal.n_corners)
        ]
        return cls(gains, c_ground_N_s_per_m)

    def reset(self) -> None:
        pass

    def law(self, n_corners: int, n_dofs: int) -> LawParams:
        """The compiled law (``LAW_SKYHOOK``, `qcar_mj.controllers.laws`)."""
        law = LawParams.empty(LAW_SKYHOOK, n_corners, n_dofs, self.name)
        law.corner[:, 0] = np.broadcast_to(self.c_sky_N_s_per_m, (n_corners,))
        law.corner[:, 1] = np.broadcast_to(self.c_ground_N_s_per_m, (n_corners,))
        return law

    def __call__(self, measurement: Measurement, history: CommandHistory) -> np.ndarray:
        m = measurement
        n = m.zs.size
        return vehicle_law(LAW_SKYHOOK, self.law(n, 1).corner, m.zs, m.zs_dot, m.zu, m.zu_dot,
                           m.zr, m.q_dot, np.zeros(n), 0.0, 0.0, np.zeros((n, 0)),
                           np.zeros((0, n)), np.zeros((0, n)))  # fmt: skip

    def internals(self) -> np.ndarray:
        return np.zeros((0, self.c_sky_N_s_per_m.size))

    def describe(self) -> dict:
        def plain(gains: np.ndarray) -> float | list[float]:
            return float(gains[0]) if gains.size == 1 else gains.tolist()

        return {
            "name": self.name,
            "c_sky_N_s_per_m": plain(self.c_sky_N_s_per_m),
            "c_ground_N_s_per_m": plain(self.c_ground_N_s_per_m),
        }


def _gains(name: str, value: float | Sequence[float]) -> np.ndarray:
    values = [value] if isinstance(value, int | float) else list(value)
    for v in values:
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise ValueError(f"SkyhookController: {name} must be a number, got {v!r}")
        if not (math.isfinite(v) and v >= 0.0):
            raise ValueError(f"SkyhookController: {name} must be finite and >= 0, got {v!r}")
    return np.array(values, dtype=float)


def build(nominal: VehicleParams, delay_estimate: object,
          options: Mapping[str, Any]) -> SkyhookController:  # fmt: skip
    """The ``skyhook`` of a scenario: c_sky given or derived at the damping ratio."""
    name = "skyhook"
    ground = _ranged(name, "c_ground_N_s_per_m", options.get("c_ground_N_s_per_m", 0.0))
    if "c_sky_N_s_per_m" in options:
        if "damping_ratio" in options:
            raise InputError(
                "controller 'skyhook': give 'c_sky_N_s_per_m' or 'damping_ratio', not both"
            )
        return SkyhookController(_ranged(name, "c_sky_N_s_per_m", options["c_sky_N_s_per_m"]),
                                 ground)  # fmt: skip
    ratio = option_number(name, "damping_ratio", options.get("damping_ratio",
                                                             SKYHOOK_DAMPING_RATIO))
    if ratio < 0.0:
        raise InputError(f"controller 'skyhook': option 'damping_ratio' must be >= 0, got {ratio}")
    ratio = _ranged(name, "damping_ratio", ratio)
    return SkyhookController.from_params(nominal, ratio, ground)


def _ranged(name: str, key: str, value: Any) -> float:
    """An option ``key`` within its physical range (`qcar_mj.physical_ranges`, our choice)."""
    number = option_number(name, key, value)
    return check_range(f"controller '{name}': option '{key}'", number, f"options.{key}")


ENTRY = ControllerEntry(
    name="skyhook",
    description=described("skyhook"),
    cls=SkyhookController,
    options=(
        Option("c_sky_N_s_per_m", "N s/m", "the skyhook gain, instead of the derived one"),
        Option("damping_ratio", "1", "the body mode's damping ratio c_sky is derived for "
               "(default 1/√2)"),
        Option("c_ground_N_s_per_m", "N s/m", "the groundhook gain on ż_u (default 0)"),
    ),
    build=build,
    law=lambda controller, n_corners, n_dofs: controller.law(n_corners, n_dofs),
)

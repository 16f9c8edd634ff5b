"""The force laws of the paper's eq. (1), and the bounded disturbance F_l.

All forces in newtons. Deflection ``d = z_s - z_u`` (m), positive in extension; its rate
``d' = z_s' - z_u'`` (m/s). These are the scalar, obviously-correct definitions: the
MuJoCo callback (`qcar_mj.vehicle.plant`) inlines the same expressions on its hot path and the
tests check the two against each other and against hand-computed values.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping

from qcar_mj.errors import InputError


def spring_force_N(deflection_m: float, k_s1: float, k_n1: float) -> float:
    """Cubic suspension spring F_s = k_s1 d + k_n1 d^3 (N), restoring along d."""
    return k_s1 * deflection_m + k_n1 * deflection_m**3


def damper_force_N(deflection_rate_m_per_s: float, b_e: float, b_c: float) -> float:
    """Piecewise-linear damper F_d = b_e d' if d' > 0 (extension), else b_c d' (N)."""
    coefficient = b_e if deflection_rate_m_per_s > 0.0 else b_c
    return coefficient * deflection_rate_m_per_s


def tyre_spring_force_N(z_u_m: float, z_r_m: float, k_f: float) -> float:
    """Tyre spring F_t = k_f (z_u - z_r) (N); the linear tyre of the paper (it may pull)."""
    return k_f * (z_u_m - z_r_m)


def tyre_damper_force_N(z_u_dot_m_per_s: float, z_r_dot_m_per_s: float, b_f: float) -> float:
    """Tyre damping F_b = b_f (z_u' - z_r') (N)."""
    return b_f * (z_u_dot_m_per_s - z_r_dot_m_per_s)


def unilateral_tyre_force_N(
    dynamic_force_N: float, static_load_N: float
) -> float:
    """The dynamic tyre force a unilateral tyre passes on, min(F, W) (N).

    ``dynamic_force_N`` is F = F_t + F_b = k_f (z_u - z_r) + b_f (z_u' - z_r') of the
    linear tyre (positive when the tyre extends beyond its static deflection: it then
    pulls the wheel down with F), ``static_load_N`` the static load W > 0 the tyre
    carries at equilibrium (`qcar_mj.vehicle.params.VehicleParams.static_tyre_loads_N`).
    The total contact force W - F may not become a pull: it is max(0, W - F), so the
    dynamic part acting on the wheel (-F for the linear tyre) is -min(F, W). Where
    F >= W the wheel is airborne and the tyre passes W on: the dynamic force exactly
    cancels the static load, the road pushes no more. The law is continuous in F (a
    kink at F = W), so the drivers end a step at lift-off and touch-down as at a
    damper kink (`qcar_mj.sim.stepping`).
    """
    return dynamic_force_N if dynamic_force_N < static_load_N else static_load_N


def tyre_contact_force_N(dynamic_force_N: float, static_load_N: float) -> float:
    """The total upward contact force of a unilateral tyre, max(0, W - F) (N)."""
    return static_load_N - unilateral_tyre_force_N(dynamic_force_N, static_load_N)


# --- the bounded disturbance F_l on the sprung mass (eq. (1), |F_l| <= d) ---------------


@dataclasses.dataclass(frozen=True)
class NoDisturbance:
    """F_l = 0 (the default)."""

    bound_N: float = 0.0

    def __call__(self, t_s: float, deflection_rate_m_per_s: float) -> float:
        return 0.0

    def describe(self) -> dict:
        return {"type": "none"}


@dataclasses.dataclass(frozen=True)
class SinusoidalDisturbance:
    """A bounded signal F_l = A sin(2 pi f t + phi) (N); bound A."""

    amplitude_N: float
    frequency_hz: float
    phase_rad: float = 0.0

    def __post_init__(self) -> None:
        _check_finite(self, ("amplitude_N", "frequency_hz", "phase_rad"))
        if self.amplitude_N < 0.0:
            raise InputError(f"disturbance: amplitude_N must be >= 0, got {self.amplitude_N}")
        if self.frequency_hz < 0.0:
            raise InputError(f"disturbance: frequency_hz must be >= 0, got {self.frequency_hz}")

    @property
    def bound_N(self) -> float:
        return abs(self.amplitude_N)

    def __call__(self, t_s: float, deflection_rate_m_per_s: float) -> float:
        return self.amplitude_N * math.sin(2.0 * math.pi * self.frequency_hz * t_s + self.phase_rad)

    def describe(self) -> dict:
        return {"type": "sinusoidal", **dataclasses.asdict(self)}


@dataclasses.dataclass(frozen=True)
class CoulombFriction:
    """Coulomb-like strut friction F_l = -F_c tanh(d' / v_s) (N), bound F_c.

    The paper calls F_l "the friction force of the suspension components" and puts it on
    the sprung mass only (eq. (1)); this follows it. ``smoothing_velocity_m_per_s`` v_s
    replaces sgn by tanh so the force is smooth and the integrators keep their order.
    """

    force_N: float
    smoothing_velocity_m_per_s: float = 0.01

    def __post_init__(self) -> None:
        _check_finite(self, ("force_N", "smoothing_velocity_m_per_s"))
        if self.force_N < 0.0:
            raise InputError(f"disturbance: force_N must be >= 0, got {self.force_N}")
        if self.smoothing_velocity_m_per_s <= 0.0:
            raise InputError(
                "disturbance: smoothing_velocity_m_per_s must be > 0, "
                f"got {self.smoothing_velocity_m_per_s}"
            )

    @property
    def bound_N(self) -> float:
        return self.force_N

    def __call__(self, t_s: float, deflection_rate_m_per_s: float) -> float:
        return -self.force_N * math.tanh(deflection_rate_m_per_s / self.smoothing_velocity_m_per_s)

    def describe(self) -> dict:
        return {"type": "coulomb", **dataclasses.asdict(self)}


Disturbance = NoDisturbance | SinusoidalDisturbance | CoulombFriction

_DISTURBANCE_TYPES = {
    "none": (NoDisturbance, ()),
    "sinusoidal": (SinusoidalDisturbance, ("amplitude_N", "frequency_hz", "phase_rad")),
    "coulomb": (CoulombFriction, ("force_N", "smoothing_velocity_m_per_s")),
}


def disturbance_from_config(table: dict | None) -> Disturbance:
    """Build F_l from a TOML table ``{type = "none" | "sinusoidal" | "coulomb", ...}``."""
    if not table:
        return NoDisturbance()
    if not isinstance(table, Mapping):
        raise InputError(f"disturbance: expected a table, got {table!r}")
    table = dict(table)
    kind = table.pop("type", None)
    if not isinstance(kind, str) or kind not in _DISTURBANCE_TYPES:
        raise InputError(
            f"disturbance: unknown type {kind!r} (allowed: {', '.join(_DISTURBANCE_TYPES)})"
        )
    cls, allowed = _DISTURBANCE_TYPES[kind]
    for key in table:
        if key not in allowed:
            raise InputError(
                f"disturbance: unknown key '{key}' for type '{kind}' "
                f"(allowed: {', '.join(allowed) or 'none'})"
            )
    try:
        return cls(**table)
    except TypeError as exc:
        raise InputError(f"disturbance: {exc}") from None


def _check_finite(obj: object, names: tuple[str, ...]) -> None:
    for name in names:
        value = getattr(obj, name)
        if (
            isinstance(value, bool)
            or not isinstance(value, int | float)
            or not math.isfinite(value)
        ):
            raise InputError(f"disturbance: {name} must be a finite number, got {value!r}")

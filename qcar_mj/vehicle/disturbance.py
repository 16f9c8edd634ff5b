"""The bounded disturbance F_l on the sprung mass of eq. (1), |F_l| <= d: its parameters.

The law itself is compiled once (`qcar_mj.vehicle.laws.disturbance_force_N`); each
disturbance here is its parameters, its row for the compiled tables (``row()``: kind and
three parameters), its description, and ``F_l(t, d')`` by that same law:

- `NoDisturbance`: F_l = 0 (the default);
- `SinusoidalDisturbance`: F_l = A sin(2π f t + φ) (N), bound A;
- `CoulombFriction`: F_l = -F_c tanh(d' / v_s) (N), bound F_c: the paper calls F_l "the
  friction force of the suspension components" and puts it on the sprung mass only
  (eq. (1)); v_s replaces sgn by tanh so the force is smooth and the integrators keep
  their order.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping

from qcar_mj.errors import InputError
from qcar_mj.physical_ranges import check_range
from qcar_mj.vehicle.laws import (
    DISTURBANCE_COULOMB,
    DISTURBANCE_NONE,
    DISTURBANCE_SINUSOIDAL,
    disturbance_force_N,
)

__all__ = [
    "CoulombFriction",
    "Disturbance",
    "DisturbanceBase",
    "NoDisturbance",
    "SinusoidalDisturbance",
    "disturbance_from_config",
]


class DisturbanceBase:
    """F_l(t, d') (N) by the compiled law, from the subclass's ``row()``."""

    def row(self) -> tuple[int, tuple[float, float, float]]:
        raise NotImplementedError

    def __call__(self, t_s: float, deflection_rate_m_per_s: float) -> float:
        kind, (p0, p1, p2) = self.row()
        return disturbance_force_N(kind, p0, p1, p2, float(t_s), float(deflection_rate_m_per_s))


@dataclasses.dataclass(frozen=True)
class NoDisturbance(DisturbanceBase):
    """F_l = 0 (the default)."""

    bound_N: float = 0.0

    def row(self) -> tuple[int, tuple[float, float, float]]:
        return DISTURBANCE_NONE, (0.0, 0.0, 0.0)

    def describe(self) -> dict:
        return {"type": "none"}


@dataclasses.dataclass(frozen=True)
class SinusoidalDisturbance(DisturbanceBase):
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
        _check_ranges(self, ("amplitude_N", "frequency_hz", "phase_rad"))

    @property
    def bound_N(self) -> float:
        return abs(self.amplitude_N)

    def row(self) -> tuple[int, tuple[float, float, float]]:
        return DISTURBANCE_SINUSOIDAL, (self.amplitude_N, self.frequency_hz, self.phase_rad)

    def describe(self) -> dict:
        return {"type": "sinusoidal", **dataclasses.asdict(self)}


@dataclasses.dataclass(frozen=True)
class CoulombFriction(DisturbanceBase):
    """Coulomb-like strut friction F_l = -F_c tanh(d' / v_s) (N), bound F_c (module
    docstring); ``smoothing_velocity_m_per_s`` is v_s."""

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
        _check_ranges(self, ("force_N", "smoothing_velocity_m_per_s"))

    @property
    def bound_N(self) -> float:
        return self.force_N

    def row(self) -> tuple[int, tuple[float, float, float]]:
        return DISTURBANCE_COULOMB, (self.force_N, self.smoothing_velocity_m_per_s, 0.0)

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


def _check_ranges(obj: object, names: tuple[str, ...]) -> None:
    """Each field within its physical range (`qcar_mj.physical_ranges`, our choice)."""
    for name in names:
        check_range(f"disturbance: {name}", float(getattr(obj, name)), f"disturbance.{name}")

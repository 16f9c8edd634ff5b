"""How to run: the settings of a simulation and its initial state (SI units)."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from qcar_mj.checks import boolean, choice, finite, integer, positive, text
from qcar_mj.errors import InputError
from qcar_mj.physical_ranges import check_range
from qcar_mj.vehicle.model import INTEGRATORS
from qcar_mj.vehicle.params import DOF_UNITS

__all__ = [
    "CHASSIS_DOFS",
    "MAX_SAMPLES",
    "MAX_STEPS",
    "InitialState",
    "SimSettings",
    "initial_keys",
]

#: Every chassis coordinate a vehicle may have, in `VehicleParams.dofs` order.
CHASSIS_DOFS = ("heave", "pitch", "roll")

#: The largest run accepted by default (`SimSettings.max_samples`, ``max_steps``): 1000 s
#: at 1 kHz control (≈ 150 MB of trajectory for a quarter car, 4× for a full car) and
#: 10⁴ s of 1 ms physics steps.
MAX_SAMPLES = 1_000_001
MAX_STEPS = 10_000_000


@dataclasses.dataclass(frozen=True)
class SimSettings:
    """How to run (SI units).

    Attributes
    ----------
    duration_s
        end time; a whole number of control periods.
    control_rate_hz
        controller calls per second (the output is held in between).
    timestep_s
        longest physics step; None keeps the model file's.
    integrator
        ``"rk4"``, ``"euler"``, ``"implicit"``, ``"implicitfast"``; None
        keeps the file's.
    split_at_jumps
        split steps at force, road and delay discontinuities.
    locate_damper_kinks
        end a step where the suspension's relative velocity crosses
        zero and the damper switches between b_e and b_c (`qcar_mj.sim.stepping`).
    locate_tyre_events
        with a unilateral tyre (``VehicleParams.tyre``), end a step
        where a wheel lifts off or touches down (the kink of its contact force).
    force_limit_N
        actuator force limit |u| <= limit applied before the delay
        queue (None: unlimited).
    max_displacement_m, max_velocity_m_per_s
        divergence bounds on |z_s|, |z_u| and
        |z_s'|, |z_u'|; a quarter car beyond them is not a suspension any more.
    max_force_N
        divergence bound on the controller output |u|; MuJoCo itself
        replaces a ctrl above 1e10 by zero with only a warning, which would hide it.
    max_samples, max_steps
        the largest run accepted, in samples (control periods
        + 1) and in physics steps (duration / timestep, before any splitting); a run
        beyond them is refused before it starts (raise them to allow it).
    """

    duration_s: float = 5.0
    control_rate_hz: float = 1000.0
    timestep_s: float | None = None
    integrator: str | None = None
    split_at_jumps: bool = True
    locate_damper_kinks: bool = True
    locate_tyre_events: bool = True
    force_limit_N: float | None = None
    max_displacement_m: float = 10.0
    max_velocity_m_per_s: float = 1000.0
    max_force_N: float = 1e9
    max_samples: int = MAX_SAMPLES
    max_steps: int = MAX_STEPS

    def __post_init__(self) -> None:
        for name in (
            "duration_s", "control_rate_hz", "max_displacement_m", "max_velocity_m_per_s",
            "max_force_N",
        ):  # fmt: skip
            positive("sim", name, getattr(self, name))
        for name in ("timestep_s", "force_limit_N"):
            if getattr(self, name) is not None:
                positive("sim", name, getattr(self, name))
        for name in ("split_at_jumps", "locate_damper_kinks", "locate_tyre_events"):
            boolean("sim", name, getattr(self, name))
        for name in ("max_samples", "max_steps"):
            if integer("sim", name, getattr(self, name)) < 1:
                raise InputError(f"sim: {name} must be >= 1, got {getattr(self, name)!r}")
        if self.integrator is not None:
            choice("sim", "integrator", text("sim", "integrator", self.integrator).lower(),
                   tuple(INTEGRATORS))  # fmt: skip
        periods = self.duration_s * self.control_rate_hz
        if periods + 1 > self.max_samples:
            raise InputError(
                f"sim: duration_s × control_rate_hz = {self.duration_s:g} s × "
                f"{self.control_rate_hz:g} Hz is {periods + 1:.3g} samples, more than "
                f"max_samples = {self.max_samples} (raise [sim] max_samples to allow it)"
            )
        if abs(periods - round(periods)) > 1e-6 * max(1.0, periods):
            raise InputError(
                f"sim: duration_s = {self.duration_s} is not a whole number of control "
                f"periods (1/control_rate_hz = 1/{self.control_rate_hz} s)"
            )
        if self.timestep_s is not None:
            self.check_steps(self.timestep_s)
        for name in ("duration_s", "control_rate_hz", "timestep_s", "force_limit_N"):
            if getattr(self, name) is not None:  # physical ranges (our choice)
                check_range(f"sim: {name}", float(getattr(self, name)), f"sim.{name}")

    def check_steps(self, timestep_s: float) -> None:
        """Refuse a run of more than ``max_steps`` physics steps of ``timestep_s`` (s).

        Raises
        ------
        InputError
            naming duration_s, timestep_s and max_steps.
        """
        steps = self.duration_s / timestep_s
        if steps > self.max_steps:
            raise InputError(
                f"sim: duration_s / timestep_s = {self.duration_s:g} s / {timestep_s:g} s is "
                f"{steps:.3g} physics steps, more than max_steps = {self.max_steps} "
                "(raise [sim] max_steps to allow it)"
            )

    @property
    def control_period_s(self) -> float:
        return 1.0 / self.control_rate_hz

    @property
    def n_periods(self) -> int:
        return round(self.duration_s * self.control_rate_hz)


def _rate_unit(unit: str) -> str:
    return f"{unit}_per_s"


def initial_keys(dofs: Sequence[str], corners: Sequence[str]) -> tuple[str, ...]:
    """The flat keys of an ``[initial]`` table for a vehicle with these chassis ``dofs``
    and ``corners`` (`InitialState.from_table`), in a fixed order: per chassis dof
    ``<dof>_<unit>`` and ``<dof>_dot_<unit>_per_s`` (``heave_m``, ``pitch_dot_rad_per_s``),
    then ``zu_m``, ``zu_dot_m_per_s`` (every wheel) and per corner ``zu_<corner>_m``,
    ``zu_dot_<corner>_m_per_s``."""
    keys = []
    for dof in dofs:
        unit = DOF_UNITS[dof]
        keys += [f"{dof}_{unit}", f"{dof}_dot_{_rate_unit(unit)}"]
    keys += ["zu_m", "zu_dot_m_per_s"]
    for corner in corners:
        keys += [f"zu_{corner}_m", f"zu_dot_{corner}_m_per_s"]
    return tuple(keys)


@dataclasses.dataclass(frozen=True)
class InitialState:
    """Initial deviations from the static equilibrium (SI); zero by default.

    ``q``, ``q_dot``: chassis coordinates (heave m, pitch rad, roll rad: the vehicle's
    dofs), ``zu``, ``zu_dot``: each corner's wheel (m, m/s). ``zs``, ``zs_dot`` are a
    quarter car's heave and its rate, for short (they set ``q[0]``, ``q_dot[0]``).

    In a scenario file this is the ``[initial]`` table (`from_table`, README "Scenario
    files")::

        [initial]
        heave_m = 0.05                # chassis: <dof>_<unit>, heave_m pitch_rad roll_rad
        pitch_dot_rad_per_s = 0.1     # ... and rates <dof>_dot_<unit>_per_s
        zu_m = 0.01                   # every wheel (m), zu_dot_m_per_s (m/s)
        zu_fl_m = -0.01               # one wheel: zu_<corner>_m, zu_dot_<corner>_m_per_s
        [initial.rr]                  # ... or one corner's wheel in a table
        zu_dot_m_per_s = 0.2

    A per-corner value wins over the every-wheel one for its corner.
    """

    zs: float = 0.0
    zs_dot: float = 0.0
    zu: float | Sequence[float] = 0.0
    zu_dot: float | Sequence[float] = 0.0
    q: Sequence[float] | None = None
    q_dot: Sequence[float] | None = None

    def arrays(self, n_dofs: int, n_corners: int) -> tuple[np.ndarray, ...]:
        """(q (D,), q_dot (D,), zu (C,), zu_dot (C,)).

        Raises
        ------
        InputError
            a value of the wrong count, or not finite.
        """
        q = np.zeros(n_dofs) if self.q is None else np.asarray(self.q, dtype=float)
        q_dot = np.zeros(n_dofs) if self.q_dot is None else np.asarray(self.q_dot, dtype=float)
        if self.q is None:
            q[0] = self.zs
        if self.q_dot is None:
            q_dot[0] = self.zs_dot
        if q.shape != (n_dofs,) or q_dot.shape != (n_dofs,):
            raise InputError(f"initial state: q and q_dot need {n_dofs} values")
        try:
            zu = np.broadcast_to(np.asarray(self.zu, dtype=float), (n_corners,)).copy()
            zu_dot = np.broadcast_to(np.asarray(self.zu_dot, dtype=float), (n_corners,)).copy()
        except ValueError:
            raise InputError(f"initial state: zu and zu_dot need 1 or {n_corners} values") from None
        for name, values in (("q", q), ("q_dot", q_dot), ("zu", zu), ("zu_dot", zu_dot)):
            if not np.all(np.isfinite(values)):
                raise InputError(f"initial state: {name} must be finite, got {values.tolist()}")
        return q, q_dot, zu, zu_dot

    @property
    def at_rest(self) -> bool:
        """Every deviation is zero (the vehicle starts at its static equilibrium)."""
        values = (self.zs, self.zs_dot, self.zu, self.zu_dot,
                  0.0 if self.q is None else self.q, 0.0 if self.q_dot is None else self.q_dot)
        return all(not np.any(np.asarray(v, dtype=float)) for v in values)

    def describe(self, dofs: Sequence[str], corners: Sequence[str]) -> dict[str, float]:
        """The state as ``[initial]`` keys (`initial_keys`), every coordinate of the
        vehicle written out: per-corner wheel keys for several corners, ``zu_m`` and
        ``zu_dot_m_per_s`` for one."""
        q, q_dot, zu, zu_dot = self.arrays(len(dofs), len(corners))
        out: dict[str, float] = {}
        for j, dof in enumerate(dofs):
            unit = DOF_UNITS[dof]
            out[f"{dof}_{unit}"] = float(q[j])
            out[f"{dof}_dot_{_rate_unit(unit)}"] = float(q_dot[j])
        for i, corner in enumerate(corners):
            tag = "" if len(corners) == 1 else f"_{corner}"
            out[f"zu{tag}_m"] = float(zu[i])
            out[f"zu_dot{tag}_m_per_s"] = float(zu_dot[i])
        return out

    @classmethod
    def from_table(cls, table: Mapping[str, Any], dofs: Sequence[str],
                   corners: Sequence[str], where: str = "[initial]") -> InitialState:  # fmt: skip
        """The ``[initial]`` table of a scenario file (class docstring) for a vehicle
        with chassis ``dofs`` and ``corners``.

        Raises
        ------
        InputError
            naming the key: an unknown key, a coordinate or corner the vehicle does not
            have, a value that is not a finite number, a corner table that is not a table.
        """
        if not isinstance(table, Mapping):
            raise InputError(f"{where} must be a table")
        flat: dict[str, Any] = {}
        for key, value in table.items():
            if isinstance(value, Mapping):
                if key not in corners:
                    raise InputError(f"{where}: '{key}' is a table but not a corner "
                                     f"(corners: {', '.join(corners)})")  # fmt: skip
                for inner, number in value.items():
                    if inner not in ("zu_m", "zu_dot_m_per_s"):
                        raise InputError(f"{where}.{key}: unknown key '{inner}' (allowed: "
                                         "zu_dot_m_per_s, zu_m)")  # fmt: skip
                    flat[inner.replace("zu", f"zu_{key}", 1)] = (f"{where}.{key}", inner, number)
            else:
                flat[key] = (where, key, value)
        allowed = initial_keys(dofs, corners)
        for key, (owner, name, _) in flat.items():
            if key in allowed:
                continue
            missing = next((d for d in CHASSIS_DOFS if d not in dofs and key in
                            initial_keys((d,), ())), None)  # fmt: skip
            if missing is not None:
                raise InputError(f"{owner}: {name}: the vehicle has no {missing} (its chassis "
                                 f"coordinates: {', '.join(dofs)})")  # fmt: skip
            raise InputError(f"{owner}: unknown key '{name}' (allowed: {', '.join(allowed)}; "
                             f"corners: {', '.join(corners)})")  # fmt: skip
        values = {key: _initial_value(owner, name, value) for key, (owner, name, value)
                  in flat.items()}  # fmt: skip
        q = [values.get(f"{d}_{DOF_UNITS[d]}", 0.0) for d in dofs]
        q_dot = [values.get(f"{d}_dot_{_rate_unit(DOF_UNITS[d])}", 0.0) for d in dofs]
        zu = [values.get(f"zu_{c}_m", values.get("zu_m", 0.0)) for c in corners]
        zu_dot = [values.get(f"zu_dot_{c}_m_per_s", values.get("zu_dot_m_per_s", 0.0))
                  for c in corners]  # fmt: skip
        return cls(q=tuple(q), q_dot=tuple(q_dot), zu=tuple(zu), zu_dot=tuple(zu_dot))


def _initial_value(owner: str, name: str, value: object) -> float:
    """A finite number of an ``[initial]`` key within the range of its unit (a
    displacement, an angle, or their rates: `qcar_mj.physical_ranges`)."""
    number = finite(owner, name, value)
    unit = next(u for u in ("rad_per_s", "m_per_s", "rad", "m") if name.endswith(f"_{u}"))
    return check_range(f"{owner}: {name}", number, f"initial.{unit}")

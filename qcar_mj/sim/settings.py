"""How to run: the settings of a simulation and its initial state (SI units)."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from qcar_mj.checks import boolean, choice, integer, positive, text
from qcar_mj.errors import InputError
from qcar_mj.vehicle.model import INTEGRATORS

__all__ = ["MAX_SAMPLES", "MAX_STEPS", "InitialState", "SimSettings"]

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
                f"periods (1/{self.control_rate_hz} s)"
            )
        if self.timestep_s is not None:
            self.check_steps(self.timestep_s)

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


@dataclasses.dataclass(frozen=True)
class InitialState:
    """Initial deviations from equilibrium (SI); zero by default.

    ``q``, ``q_dot``: chassis coordinates (heave m, pitch rad, roll rad: the vehicle's
    dofs), ``zu``, ``zu_dot``: each corner's wheel (m, m/s). ``zs``, ``zs_dot`` are a
    quarter car's heave and its rate, for short (they set ``q[0]``, ``q_dot[0]``).
    """

    zs: float = 0.0
    zs_dot: float = 0.0
    zu: float | Sequence[float] = 0.0
    zu_dot: float | Sequence[float] = 0.0
    q: Sequence[float] | None = None
    q_dot: Sequence[float] | None = None

    def arrays(self, n_dofs: int, n_corners: int) -> tuple[np.ndarray, ...]:
        """(q (D,), q_dot (D,), zu (C,), zu_dot (C,))."""
        q = np.zeros(n_dofs) if self.q is None else np.asarray(self.q, dtype=float)
        q_dot = np.zeros(n_dofs) if self.q_dot is None else np.asarray(self.q_dot, dtype=float)
        if self.q is None:
            q[0] = self.zs
        if self.q_dot is None:
            q_dot[0] = self.zs_dot
        zu = np.broadcast_to(np.asarray(self.zu, dtype=float), (n_corners,)).copy()
        zu_dot = np.broadcast_to(np.asarray(self.zu_dot, dtype=float), (n_corners,)).copy()
        if q.shape != (n_dofs,) or q_dot.shape != (n_dofs,):
            raise InputError(f"initial state: q and q_dot need {n_dofs} values")
        return q, q_dot, zu, zu_dot

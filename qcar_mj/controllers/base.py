"""The controller protocol, for a vehicle with N corners.

A controller is built from its own nominal parameters and its own delay estimates (never
the plant's: model uncertainty is the difference between the two), and is called once
per control instant with the whole vehicle's measured state. It returns one force per
corner; each is held (zero-order hold) until the next instant and reaches its actuator
through that corner's delayed-actuator queue. A quarter car is the one-corner case: the
arrays below have shape (1,).
"""

from __future__ import annotations

import dataclasses
from typing import Protocol, runtime_checkable

import numpy as np

__all__ = [
    "CommandHistory",
    "Controller",
    "Measurement",
]


@dataclasses.dataclass(frozen=True, slots=True)
class Measurement:
    """The measured state at one control instant (SI: s, m, m/s, rad, rad/s).

    Per-corner arrays have shape (C,), in the vehicle's corner order: ``zs`` is the
    sprung body's vertical displacement at the corner's strut (z - x θ + y φ), ``zu`` the
    wheel's, ``zr`` the road height under the wheel (baselines that feed back tyre
    deflection assume it measured). ``q`` and ``q_dot`` (shape (D,)) are the chassis
    coordinates in the order of the vehicle's dofs (heave m, pitch rad, roll rad).
    """

    t_s: float
    zs: np.ndarray
    zs_dot: np.ndarray
    zu: np.ndarray
    zu_dot: np.ndarray
    zr: np.ndarray
    zr_dot: np.ndarray
    q: np.ndarray
    q_dot: np.ndarray

    @classmethod
    def quarter_car(
        cls, t_s: float, zs: float, zs_dot: float, zu: float, zu_dot: float, zr: float,
        zr_dot: float,
    ) -> Measurement:
        """A one-corner, heave-only measurement from scalars (arrays of shape (1,))."""
        one = [np.array([v], dtype=float) for v in (zs, zs_dot, zu, zu_dot, zr, zr_dot)]
        return cls(float(t_s), *one, q=one[0].copy(), q_dot=one[1].copy())


class CommandHistory(Protocol):
    """What a controller may read of its own past output (the delay queues)."""

    def integral(self, t_s: float, windows_s: np.ndarray) -> np.ndarray:
        """Integral of each corner's commanded force over [t - window_i, t] (N s), (C,)."""
        ...


@runtime_checkable
class Controller(Protocol):
    """One control law for a vehicle.

    Attributes
    ----------
    name
        short identifier (``"passive"``, ``"smc"``, ``"hinf"``, ...).
    internal_names
        names of the internal signals the law exposes each instant
        (e.g. sliding variables), each one value per corner; empty if none.
    internal_units
        their units, in the same order (optional: a law without it has
        its internals recorded without units).
    history_needed_s
        how far back (s) the law reads its own output through the
        `CommandHistory` (optional, default 0): the delay queues keep at least that.
    """

    name: str
    internal_names: tuple[str, ...]

    def reset(self) -> None:
        """Forget any state from a previous run."""
        ...

    def __call__(self, measurement: Measurement, history: CommandHistory) -> np.ndarray:
        """The force command u (N) of each corner at ``measurement.t_s``, shape (C,)."""
        ...

    def internals(self) -> np.ndarray:
        """Values of ``internal_names`` at the latest call, shape (len(names), C)."""
        ...

    def describe(self) -> dict:
        """JSON-able settings, for provenance."""
        ...

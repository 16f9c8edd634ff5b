"""Time-varying actuator delay profiles h(t) (s), with declared bounds, and their config.

The actuator of eq. (4) applies u_h(t) = u(t - h(t)); this module holds the delay
profiles h(t) (the queue that applies them is `qcar_mj.inputs.delay_queue`). Commands
are held between control instants (zero-order hold, right-continuous)::

    u(t) = u_k  for t_k <= t < t_{k+1},      u(t) = initial_u_N  for t < t_0

and the actuator applies u_h(t) = u(t - h(t)) with the delay h(t) (s) of a
:class:`DelayProfile`. The read time t - h(t) is strictly increasing wherever h is smooth,
because every profile declares |dh/dt| <= max_rate < 1. :class:`StepDelay` is the
exception at its breakpoints: where h jumps *up*, the read time jumps *backwards* and
commands that were already applied are applied again.

Configuration. :func:`delay_from_config` reads a TOML ``[delay]`` table (shown here as
inline tables); times in seconds, frequency in hertz, phase in radians::

    delay = {type = "none"}                          # h = 0
    delay = {type = "constant", delay_s = 0.02}      # h = delay_s
    delay = {type = "sinusoidal", mean_s = 0.015, amplitude_s = 0.010, frequency_hz = 0.5}
    #   h = mean_s + amplitude_s * sin(2 pi frequency_hz t + phase_rad); optional
    #   phase_rad = 0.0; needs mean_s >= |amplitude_s| and 2 pi frequency_hz |amplitude_s| < 1
    delay = {type = "steps", times_s = [0, 1, 2], delays_s = [0.01, 0.02, 0.005]}
    #   delays_s[i] on [times_s[i], times_s[i+1]); delays_s[0] also before times_s[0]

Any other type or key is a ``ValueError`` naming it. ``profile.describe()`` returns these
keys plus the derived ``max_delay_s`` and ``max_rate``.
"""

import abc
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from qcar_mj.checks import finite, nonnegative
from qcar_mj.errors import InputError
from qcar_mj.inputs.delay_kernel import (
    DELAY_CONSTANT,
    DELAY_NONE,
    DELAY_PYTHON,
    DELAY_SINUSOIDAL,
    DELAY_STEPS,
    DelayRow,
    Delays,
    DelayTable,
    arrival,
    delay_rate,
    delay_rows,
    delay_value,
    delay_values,
)
from qcar_mj.physical_ranges import check_range

__all__ = [
    "STAGE_TIME_TOL_S",
    "CallableDelay",
    "ConstantDelay",
    "DelayBoundsError",
    "DelayProfile",
    "NoDelay",
    "SinusoidalDelay",
    "StepDelay",
    "delay_from_config",
]

#: Two instants closer than this (s) are the same instant for step splitting: a stage at
#: the step start reads at t + tol, later stages at t - tol, and :meth:`jump_times` drops
#: jumps within tol after ``lo_s`` and moves those within tol before ``hi_s`` onto it.
STAGE_TIME_TOL_S = 1e-12
#: Central-difference half step (s) for :class:`CallableDelay` without ``rate_fn``.
RATE_DIFF_STEP_S = 1e-6
#: Allowed excess of a finite-difference rate over the declared ``max_rate``.
RATE_DIFF_SLACK = 1e-6


class DelayBoundsError(ValueError):
    """A delay h(t) (or its rate) outside the bounds its profile declared."""


def _check_max_rate(owner: str, value: float) -> float:
    x = nonnegative(owner, "max_rate", value)
    if x >= 1.0:
        raise InputError(
            f"{owner}: max_rate must be < 1 (with |dh/dt| >= 1 the read time t - h(t) stops "
            f"increasing), got {x!r}"
        )
    return x


def _ranged(owner: str, name: str, value: float, key: str | None = None) -> float:
    """``value`` within the physical range of ``delay.<key>`` (`qcar_mj.physical_ranges`,
    our choice: 10 s at most for a delay), or `InputError` naming ``name``."""
    return check_range(f"{owner}: {name}", value, f"delay.{key or name}")


class DelayProfile(abc.ABC):
    """A delay h(t) >= 0 (s) with declared bounds; subclasses are frozen dataclasses.

    Attributes every profile has:
        max_delay_s: declared bound h_max on h(t) (s).
        max_rate: declared bound on |dh/dt| on smooth pieces (dimensionless, < 1).
        breakpoints_s: sorted times (s) where h itself jumps; empty if h is continuous.
            h is right-continuous there; :meth:`left_delay_s` gives the left limit.

    The bundled profiles are compiled rows (`qcar_mj.inputs.delay_kernel`) and their
    methods evaluate those rows, as every simulation path does. A profile written in
    Python (`CallableDelay`, or a subclass that defines ``delay_s`` and ``rate``) is
    called from the compiled paths through a C function pointer
    (`qcar_mj.inputs.python_functions`).
    """

    max_delay_s: float
    max_rate: float
    breakpoints_s: tuple[float, ...] = ()

    def compiled_row(self) -> DelayRow | None:
        """The profile as a compiled row, or None for a profile written in Python."""
        return None

    def table_row(self) -> DelayRow:
        """The profile's row of a compiled delay table: its compiled row, or a Python row
        that calls its methods (with its breakpoints)."""
        row = self.compiled_row()
        if row is not None:
            return row
        return DelayRow(DELAY_PYTHON, data=(0.0, *self.breakpoints_s), python=self)

    def _own_rows(self) -> Delays:
        """This profile alone as a compiled table (made once, kept with the profile)."""
        delays = self.__dict__.get("_delay_rows")
        if delays is None:
            delays = delay_rows([self])
            object.__setattr__(self, "_delay_rows", delays)
        return delays

    def _compiled_table(self) -> DelayTable:
        if self.compiled_row() is None:
            raise NotImplementedError(
                f"{type(self).__name__}: a delay profile written in Python defines delay_s "
                "and rate"
            )
        return self._own_rows().table

    def delay_s(self, t_s: float) -> float:
        """Delay h(t) (s) at time ``t_s`` (s); the right limit at a breakpoint."""
        return delay_value(float(t_s), 0, self._compiled_table(), False)

    def left_delay_s(self, t_s: float) -> float:
        """Left limit h(t⁻) (s); equal to :meth:`delay_s` for continuous profiles."""
        if self.compiled_row() is None:
            return self.delay_s(t_s)
        return delay_value(float(t_s), 0, self._compiled_table(), True)

    def rate(self, t_s: float) -> float:
        """Rate dh/dt (dimensionless) at ``t_s`` (s); 0 at a breakpoint of a step profile."""
        return delay_rate(float(t_s), 0, self._compiled_table())

    def delay_s_array(self, t_s: Sequence[float] | np.ndarray) -> np.ndarray:
        """`delay_s` (s) at each instant of ``t_s`` (s): one compiled call for a compiled
        profile (the same kernel, the same numbers), else one call per instant."""
        return self._at_each(t_s, 0, type(self).delay_s is DelayProfile.delay_s, self.delay_s)

    def rate_array(self, t_s: Sequence[float] | np.ndarray) -> np.ndarray:
        """`rate` (dimensionless) at each instant of ``t_s`` (s), as `delay_s_array`."""
        return self._at_each(t_s, 2, type(self).rate is DelayProfile.rate, self.rate)

    def _at_each(self, t_s, which: int, kernel: bool, method) -> np.ndarray:
        t = np.ascontiguousarray(t_s, dtype=float)
        if kernel and self.compiled_row() is not None:
            return delay_values(t.reshape(-1), 0, self._compiled_table(), which).reshape(t.shape)
        return np.array([method(float(v)) for v in t.reshape(-1)]).reshape(t.shape)

    @abc.abstractmethod
    def describe(self) -> dict[str, Any]:
        """JSON-able description: ``type``, the parameters, ``max_delay_s``, ``max_rate``."""

    def read_time_s(self, t_s: float) -> float:
        """Read time t - h(t) (s): the command instant the actuator applies at ``t_s``."""
        return t_s - self.delay_s(t_s)

    def arrival_time_s(self, t_push_s: float, lo_s: float, hi_s: float) -> float | None:
        """Instant s in (lo_s, hi_s] (s) at which the read time s - h(s) reaches ``t_push_s``.

        ``(lo_s, hi_s]`` must contain no breakpoint, so s - h(s) is continuous and strictly
        increasing there. Returns None if the read time is already >= ``t_push_s`` at
        ``lo_s`` or still < ``t_push_s`` at ``hi_s``
        (`qcar_mj.inputs.delay_kernel.arrival`: closed form where h is constant, else
        Newton safeguarded by bisection, converged to about 1e-15 s plus a few ulp of s).
        """
        delays = self._own_rows()
        s = arrival(float(t_push_s), float(lo_s), float(hi_s), 0, delays.table)
        delays.errors.raise_first()  # an exception of a profile written in Python
        return None if math.isnan(s) else s


@dataclass(frozen=True)
class NoDelay(DelayProfile):
    """h(t) = 0: the actuator applies the command as soon as it is pushed."""

    max_delay_s: float = field(default=0.0, init=False, repr=False, compare=False)
    max_rate: float = field(default=0.0, init=False, repr=False, compare=False)

    def compiled_row(self) -> DelayRow:
        return DelayRow(DELAY_NONE)

    def describe(self) -> dict[str, Any]:
        return {"type": "none", "max_delay_s": 0.0, "max_rate": 0.0}


@dataclass(frozen=True, init=False)
class ConstantDelay(DelayProfile):
    """h(t) = delay_s, constant (s). Constructed as ``ConstantDelay(delay_s)``.

    The value is stored as ``value_s`` because ``delay_s`` is the method h(t).
    """

    value_s: float
    max_rate: float = field(default=0.0, init=False, repr=False, compare=False)

    def __init__(self, delay_s: float) -> None:
        value = nonnegative("ConstantDelay", "delay_s", delay_s)
        object.__setattr__(self, "value_s", _ranged("ConstantDelay", "delay_s", value))

    @property
    def max_delay_s(self) -> float:
        return self.value_s

    def compiled_row(self) -> DelayRow:
        return DelayRow(DELAY_CONSTANT, (self.value_s,))

    def describe(self) -> dict[str, Any]:
        return {
            "type": "constant",
            "delay_s": self.value_s,
            "max_delay_s": self.value_s,
            "max_rate": 0.0,
        }


@dataclass(frozen=True)
class SinusoidalDelay(DelayProfile):
    """h(t) = mean_s + amplitude_s sin(2π frequency_hz t + phase_rad) (s).

    Requires mean_s - |amplitude_s| >= 0 and 2π frequency_hz |amplitude_s| < 1.
    max_delay_s = mean_s + |amplitude_s|, max_rate = 2π frequency_hz |amplitude_s|.
    """

    mean_s: float
    amplitude_s: float
    frequency_hz: float
    phase_rad: float = 0.0
    _omega_rad_s: float = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        owner = "SinusoidalDelay"
        mean = finite(owner, "mean_s", self.mean_s)
        amp = finite(owner, "amplitude_s", self.amplitude_s)
        freq = nonnegative(owner, "frequency_hz", self.frequency_hz)
        phase = finite(owner, "phase_rad", self.phase_rad)
        if mean - abs(amp) < 0.0:
            raise InputError(
                f"{owner}: mean_s - |amplitude_s| = {mean - abs(amp)!r} s must be >= 0 "
                "(the delay would become negative)"
            )
        for name, value in (("mean_s", mean), ("amplitude_s", amp), ("frequency_hz", freq),
                            ("phase_rad", phase)):  # fmt: skip
            _ranged(owner, name, value)
        omega = 2.0 * math.pi * freq
        if omega * abs(amp) >= 1.0:
            raise InputError(
                f"{owner}: rate bound 2*pi*frequency_hz*|amplitude_s| = {omega * abs(amp)!r} "
                "must be < 1 (reduce amplitude_s or frequency_hz)"
            )
        for name, value in (
            ("mean_s", mean),
            ("amplitude_s", amp),
            ("frequency_hz", freq),
            ("phase_rad", phase),
            ("_omega_rad_s", omega),
        ):
            object.__setattr__(self, name, value)

    @property
    def max_delay_s(self) -> float:
        return self.mean_s + abs(self.amplitude_s)

    @property
    def max_rate(self) -> float:
        return self._omega_rad_s * abs(self.amplitude_s)

    def compiled_row(self) -> DelayRow:
        return DelayRow(DELAY_SINUSOIDAL,
                        (self.mean_s, self.amplitude_s, self._omega_rad_s, self.phase_rad))

    def describe(self) -> dict[str, Any]:
        return {
            "type": "sinusoidal",
            "mean_s": self.mean_s,
            "amplitude_s": self.amplitude_s,
            "frequency_hz": self.frequency_hz,
            "phase_rad": self.phase_rad,
            "max_delay_s": self.max_delay_s,
            "max_rate": self.max_rate,
        }


@dataclass(frozen=True)
class StepDelay(DelayProfile):
    """Piecewise-constant h: ``delays_s[i]`` (s) on [times_s[i], times_s[i+1]).

    ``delays_s[0]`` also applies before ``times_s[0]``; ``times_s`` (s) must be strictly
    increasing. ``breakpoints_s = times_s[1:]``; the rate is 0 between them.

    Where h jumps up by Δ at a breakpoint the read time t - h(t) jumps back by Δ: the
    commands of the last Δ seconds are applied a second time. Where h jumps down by Δ the
    read time skips Δ forward and the commands in between are never applied.
    """

    times_s: tuple[float, ...]
    delays_s: tuple[float, ...]
    max_rate: float = field(default=0.0, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        owner = "StepDelay"
        if isinstance(self.times_s, str | bytes) or isinstance(self.delays_s, str | bytes):
            raise InputError(f"{owner}: times_s and delays_s must be sequences of numbers")
        times = tuple(finite(owner, f"times_s[{i}]", t) for i, t in enumerate(self.times_s))
        delays = tuple(nonnegative(owner, f"delays_s[{i}]", h) for i, h in enumerate(self.delays_s))
        for name, values in (("times_s", times), ("delays_s", delays)):
            for i, value in enumerate(values):
                _ranged(owner, f"{name}[{i}]", value, name)
        if not times:
            raise InputError(f"{owner}: times_s must not be empty")
        if len(times) != len(delays):
            raise InputError(
                f"{owner}: times_s and delays_s must have the same length, got "
                f"{len(times)} and {len(delays)}"
            )
        for i in range(1, len(times)):
            if not times[i] > times[i - 1]:
                raise InputError(
                    f"{owner}: times_s must be strictly increasing, got times_s[{i - 1}] = "
                    f"{times[i - 1]!r} and times_s[{i}] = {times[i]!r}"
                )
        object.__setattr__(self, "times_s", times)
        object.__setattr__(self, "delays_s", delays)

    @property
    def max_delay_s(self) -> float:
        return max(self.delays_s)

    @property
    def breakpoints_s(self) -> tuple[float, ...]:
        return self.times_s[1:]

    def compiled_row(self) -> DelayRow:
        return DelayRow(DELAY_STEPS, data=(*self.times_s, *self.delays_s))

    def describe(self) -> dict[str, Any]:
        return {
            "type": "steps",
            "times_s": list(self.times_s),
            "delays_s": list(self.delays_s),
            "max_delay_s": self.max_delay_s,
            "max_rate": 0.0,
        }


@dataclass(frozen=True)
class CallableDelay(DelayProfile):
    """A user delay ``fn(t_s) -> h`` (s), continuous, with declared bounds.

    Every evaluation checks 0 <= h(t) <= ``max_delay_s`` (and finite) and every rate
    evaluation checks |dh/dt| <= ``max_rate``; a violation raises
    :class:`DelayBoundsError` naming the time and the value, it is never clamped.
    Without ``rate_fn`` the rate is a central difference with half step
    ``RATE_DIFF_STEP_S`` (forward difference for t < that step), and the rate check allows
    ``RATE_DIFF_SLACK`` for its truncation error.
    """

    fn: Callable[[float], float]
    max_delay_s: float
    max_rate: float
    rate_fn: Callable[[float], float] | None = None

    def __post_init__(self) -> None:
        owner = "CallableDelay"
        if not callable(self.fn):
            raise InputError(f"{owner}: fn must be callable, got {self.fn!r}")
        if self.rate_fn is not None and not callable(self.rate_fn):
            raise InputError(f"{owner}: rate_fn must be callable or None, got {self.rate_fn!r}")
        object.__setattr__(self, "max_delay_s", nonnegative(owner, "max_delay_s", self.max_delay_s))
        object.__setattr__(self, "max_rate", _check_max_rate(owner, self.max_rate))

    def delay_s(self, t_s: float) -> float:
        h = float(self.fn(t_s))
        if not 0.0 <= h <= self.max_delay_s:  # also rejects NaN
            raise DelayBoundsError(
                f"CallableDelay: h(t = {t_s!r} s) = {h!r} s is outside the declared bounds "
                f"[0, max_delay_s = {self.max_delay_s!r}] s"
            )
        return h

    def left_delay_s(self, t_s: float) -> float:
        return self.delay_s(t_s)  # continuous

    def rate(self, t_s: float) -> float:
        if self.rate_fn is not None:
            r = float(self.rate_fn(t_s))
            slack = 0.0
        else:
            d = RATE_DIFF_STEP_S
            if t_s >= d:
                r = (self.delay_s(t_s + d) - self.delay_s(t_s - d)) / (2.0 * d)
            else:
                r = (self.delay_s(t_s + d) - self.delay_s(t_s)) / d
            slack = RATE_DIFF_SLACK
        if not abs(r) <= self.max_rate + slack:  # also rejects NaN
            raise DelayBoundsError(
                f"CallableDelay: dh/dt(t = {t_s!r} s) = {r!r} exceeds the declared "
                f"max_rate = {self.max_rate!r}"
            )
        return r

    def describe(self) -> dict[str, Any]:
        def name(f: Callable[[float], float] | None) -> str | None:
            return None if f is None else getattr(f, "__qualname__", repr(f))

        return {
            "type": "callable",
            "fn": name(self.fn),
            "rate_fn": name(self.rate_fn),
            "max_delay_s": self.max_delay_s,
            "max_rate": self.max_rate,
        }


# type -> (required keys, optional keys) of the [delay] table, besides "type".
_CONFIG_KEYS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "none": ((), ()),
    "constant": (("delay_s",), ()),
    "sinusoidal": (("mean_s", "amplitude_s", "frequency_hz"), ("phase_rad",)),
    "steps": (("times_s", "delays_s"), ()),
}


def _config_number(key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InputError(f"delay: key {key!r} must be a number, got {value!r}")
    if not math.isfinite(value):
        raise InputError(f"delay: key {key!r} must be finite, got {value!r}")
    return float(value)


def _config_numbers(key: str, value: Any) -> tuple[float, ...]:
    if isinstance(value, str | bytes | Mapping) or not isinstance(value, Sequence):
        raise InputError(f"delay: key {key!r} must be a list of numbers, got {value!r}")
    return tuple(_config_number(f"{key}[{i}]", v) for i, v in enumerate(value))


def delay_from_config(table: Mapping[str, Any]) -> DelayProfile:
    """Build a profile from a TOML ``[delay]`` table (keys in the module docstring).

    Raises
    ------
    ValueError
        missing ``type``, unknown type, unknown or missing key, a value of the
        wrong kind, or invalid parameters (the constructor's message).
    """
    if not isinstance(table, Mapping):
        raise InputError(f"delay: expected a table, got {table!r}")
    if "type" not in table:
        raise InputError(
            f"delay: missing key 'type' (allowed: {', '.join(map(repr, _CONFIG_KEYS))})"
        )
    kind = table["type"]
    if not isinstance(kind, str) or kind not in _CONFIG_KEYS:
        raise InputError(
            f"delay: unknown type {kind!r} (allowed: {', '.join(map(repr, _CONFIG_KEYS))})"
        )
    required, optional = _CONFIG_KEYS[kind]
    allowed = ("type", *required, *optional)
    for key in table:
        if key not in allowed:
            raise InputError(
                f"delay: unknown key {key!r} for type {kind!r} "
                f"(allowed: {', '.join(map(repr, allowed))})"
            )
    for key in required:
        if key not in table:
            raise InputError(f"delay: missing key {key!r} for type {kind!r}")
    if kind == "none":
        return NoDelay()
    if kind == "constant":
        return ConstantDelay(_config_number("delay_s", table["delay_s"]))
    if kind == "sinusoidal":
        return SinusoidalDelay(
            mean_s=_config_number("mean_s", table["mean_s"]),
            amplitude_s=_config_number("amplitude_s", table["amplitude_s"]),
            frequency_hz=_config_number("frequency_hz", table["frequency_hz"]),
            phase_rad=_config_number("phase_rad", table.get("phase_rad", 0.0)),
        )
    return StepDelay(
        times_s=_config_numbers("times_s", table["times_s"]),
        delays_s=_config_numbers("delays_s", table["delays_s"]),
    )

"""The paper's sliding-mode / backstepping controller, eq. (5), (9) and (11), as written.

Per corner. The paper's law is for a quarter car. On a vehicle with several corners it is
applied to each corner separately (decentralised), each corner treated as a quarter car
whose sprung mass is the corner's static share of the body (`VehicleParams.quarter_car`:
m_s b / (a + b) at the front of a half car). What this ignores: the body's pitch and roll
inertia make the sprung mass a corner feels in motion differ from its static share
(equal only at dynamic index i_pitch / (m_s a b) = 1), and a force at one corner moves
the others (the off-diagonal terms of J M^-1 Jᵀ, which `corner_coupling` reports). z_s,
ż_s are then the body's displacement and rate at that corner's strut, and each corner's
z_u integral is read from its own delay queue with its own delay estimate.

State of eq. (2): x_1 = z_s, x_2 = ż_s, x_3 = z_u, x_4 = ż_u (m, m/s; deviations from
static equilibrium), output y = x_1, reference y_d(t) with rate ẏ_d(t) (0 by default).
With the controller's own nominal masses m̂_s, m̂_u and delay estimate ĥ(t)::

    u_integral_Ns = ∫_{t-ĥ(t)}^{t} u(v) dv                          eq. (5), "z_u"
    z_1 = y - y_d                  α_1 = ẏ_d - k_1 sgn(z_1)          eq. (5), (11)
    z_2 = x_2 - α_1 + u_integral_Ns / m̂_s
    z_3 = x_3                      α_2 = -k_3 sgn(z_3)
    z_4 = x_4 - α_2 + u_integral_Ns / m̂_u
    u_1 = m̂_s (-z_1 - k_2 sgn(z_2))                                 eq. (11)
    u_2 = m̂_u ( z_3 + k_4 sgn(z_4))
    u   = u_1 + u_2                                                  eq. (9)
    V   = (z_1^2 + z_2^2 + z_3^2 + z_4^2) / 2                        eq. (6)

Symbol clash. The paper calls the integral of the command "z_u" in eq. (5), while z_u
is also the unsprung displacement of eq. (1) (here x_3). In code the integral is
``u_integral_Ns`` (N s; internal signal ``"u_integral"``) and z_u always means the
wheel's displacement. It is read from the delay queue, ``history.integral(t, ĥ(t))``,
over the zero-order-held past commands (the command about to be computed does not enter
it: the window ends at t).

Conventions and units.

- sgn(0) = 0 (so a car at rest at the reference gets u = 0).
- k_1, k_3 are velocities (m/s: α_1, α_2 are velocity targets), k_2, k_4 accelerations
  (m/s^2: u_1 / m̂_s, u_2 / m̂_u). The z_1 and z_3 terms of u_1, u_2 carry an implied unit
  gain of 1 s^-2. The paper's gains are k_1 = k_2 = k_3 = k_4 = 1, so u_1 switches by
  ±m̂_s k_2 (±600 N with the default 600 kg) and u_2 by ±m̂_u k_4 (±60 N) at every sign
  change of z_2, z_4: a relay. It does not chatter at the control rate: on the paper's
  scenarios it settles into a limit cycle of about 3 Hz in scenario 1 (α_1 switches
  about 6 times per second, 62 times in 10 s) and about 2 Hz in scenario 2 (40 times in
  10 s); the report's Lyapunov audit counts the switches of each run.
- Boundary layer (off by default): sgn(z_i) replaced by sat(z_i / φ_i), φ_i in the unit
  of z_i (m for z_1, z_3; m/s for z_2, z_4); one φ for all four or four values.
- ``z4_zu_sign`` (default +1, eq. (5) as printed). The paper's own derivation does not
  use eq. (5)'s z_4: its eq. (7) differentiates the z_u term of z_4 as
  -(1/m_u) ż_u and writes ż_3 = z_4 + α_2 + z_u/m_u, both of which hold for
  z_4 = x_4 - α_2 - z_u/m_u, and eq. (8)'s ω_3, ω_4 follow from that. The option -1
  implements that version (the physically natural one: commands still in flight will
  *decelerate* the wheel, because the actuator pushes it with -u). It does not matter
  without delay (z_u = 0). `qcar_mj.analysis.lyapunov.audit` reports the consequence.

The control law uses the measured velocities x_2 = ż_s and x_4 = ż_u
(``Measurement.zs_dot``, ``Measurement.zu_dot``) directly.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from qcar_mj.controllers.base import CommandHistory, Measurement
from qcar_mj.controllers.catalog import described
from qcar_mj.controllers.entry import ControllerEntry, Option, option_number, option_numbers
from qcar_mj.controllers.laws import (
    LAW_SMC,
    N_SMC_INTERNALS,
    SMC_K1,
    SMC_K4,
    SMC_LAYER,
    SMC_M_S,
    SMC_M_U,
    SMC_PHI1,
    SMC_SIGN,
    LawParams,
    vehicle_law,
)
from qcar_mj.errors import InputError
from qcar_mj.inputs.delay import ConstantDelay, DelayProfile
from qcar_mj.physical_ranges import check_range
from qcar_mj.vehicle.params import QuarterCarParams, VehicleParams, as_vehicle

__all__ = [
    "ENTRY",
    "GAIN_UNITS",
    "PAPER_GAINS",
    "Z_UNITS",
    "SlidingModeController",
    "SmcSettings",
    "corner_coupling",
    "zero_reference",
]

#: The paper's gains (section 4): k_1 = k_2 = k_3 = k_4 = 1.
PAPER_GAINS = (1.0, 1.0, 1.0, 1.0)
#: Units of k_1 .. k_4.
GAIN_UNITS = ("m/s", "m/s^2", "m/s", "m/s^2")
#: Units of z_1 .. z_4 (and of the boundary layers φ_1 .. φ_4).
Z_UNITS = ("m", "m/s", "m", "m/s")

Reference = Callable[[float], tuple[float, float]]


def zero_reference(t_s: float) -> tuple[float, float]:
    """y_d = 0, ẏ_d = 0: hold the body at its static equilibrium."""
    return 0.0, 0.0


@dataclasses.dataclass(frozen=True)
class SmcSettings:
    """Everything the law of eq. (11) needs besides the delay estimates and the reference.

    Attributes
    ----------
    m_s_kg, m_u_kg
        the controller's nominal masses m̂_s, m̂_u (kg), one per corner
        (a quarter car: one value each; more corners: each corner's static share of
        the sprung mass and its own unsprung mass).
    k1_m_per_s, k2_m_per_s2, k3_m_per_s, k4_m_per_s2
        the gains k_1 .. k_4.
    boundary_layer
        None (sgn), or φ_1 .. φ_4 in the units `Z_UNITS`.
    z4_zu_sign
        +1 (eq. (5) as printed) or -1 (the z_4 of eq. (7)-(8)).
    """

    m_s_kg: tuple[float, ...]
    m_u_kg: tuple[float, ...]
    k1_m_per_s: float = PAPER_GAINS[0]
    k2_m_per_s2: float = PAPER_GAINS[1]
    k3_m_per_s: float = PAPER_GAINS[2]
    k4_m_per_s2: float = PAPER_GAINS[3]
    boundary_layer: tuple[float, float, float, float] | None = None
    z4_zu_sign: float = 1.0

    def __post_init__(self) -> None:
        for name in ("m_s_kg", "m_u_kg"):
            values = getattr(self, name)
            values = (values,) if isinstance(values, int | float) else tuple(values)
            for i, value in enumerate(values):
                _check(f"{name}[{i}]", value, positive=True)
            object.__setattr__(self, name, tuple(float(v) for v in values))
        if len(self.m_s_kg) != len(self.m_u_kg) or not self.m_s_kg:
            raise ValueError("SmcSettings: m_s_kg and m_u_kg need one value per corner")
        for name in ("k1_m_per_s", "k2_m_per_s2", "k3_m_per_s", "k4_m_per_s2"):
            _check(name, getattr(self, name), positive=False)
        if self.boundary_layer is not None:
            layer = self.boundary_layer
            if isinstance(layer, int | float) and not isinstance(layer, bool):
                layer = (float(layer),) * 4
            layer = tuple(layer)
            if len(layer) != 4:
                raise ValueError(
                    f"SmcSettings: boundary_layer needs one or four values, got {layer!r}"
                )
            for i, phi in enumerate(layer):
                _check(f"boundary_layer[{i}]", phi, positive=True)
            object.__setattr__(self, "boundary_layer", tuple(float(p) for p in layer))
        if self.z4_zu_sign not in (1.0, -1.0):
            raise ValueError(f"SmcSettings: z4_zu_sign must be +1 or -1, got {self.z4_zu_sign!r}")
        object.__setattr__(self, "z4_zu_sign", float(self.z4_zu_sign))

    @property
    def gains(self) -> tuple[float, float, float, float]:
        """(k_1, k_2, k_3, k_4) in `GAIN_UNITS`."""
        return (self.k1_m_per_s, self.k2_m_per_s2, self.k3_m_per_s, self.k4_m_per_s2)

    def as_dict(self) -> dict:
        single = len(self.m_s_kg) == 1
        return {
            "m_s_kg": self.m_s_kg[0] if single else list(self.m_s_kg),
            "m_u_kg": self.m_u_kg[0] if single else list(self.m_u_kg),
            "k": list(self.gains),
            "k_units": list(GAIN_UNITS),
            "boundary_layer": list(self.boundary_layer) if self.boundary_layer else None,
            "boundary_layer_units": list(Z_UNITS),
            "z4_zu_sign": self.z4_zu_sign,
            "sgn_zero": 0.0,
        }


def _check(name: str, value: object, positive: bool) -> None:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(f"SmcSettings: {name} must be a finite number, got {value!r}")
    if positive and value <= 0.0:
        raise ValueError(f"SmcSettings: {name} must be > 0, got {value!r}")
    if not positive and value < 0.0:
        raise ValueError(f"SmcSettings: {name} must be >= 0, got {value!r}")


def corner_coupling(nominal: VehicleParams) -> dict:
    """What the decentralised law ignores, from the nominal model (JSON-able).

    ``effective_sprung_mass_kg``: 1 / (J M^-1 Jᵀ)_ii, the sprung mass corner i feels for
    a force at its own strut (the static share only at dynamic index 1);
    ``static_share_kg``: the share the law uses; ``cross_coupling``: (J M^-1 Jᵀ)_ij /
    (J M^-1 Jᵀ)_ii, how much a force at corner j accelerates corner i relative to corner
    i's own (0 for decoupled corners).
    """
    J = nominal.lever_arms()
    inverse_mass = np.diag([1.0 / nominal.inertia_of(d) for d in nominal.dofs])
    mobility = J @ inverse_mass @ J.T
    shares = nominal.static_sprung_shares_kg()
    return {
        "corners": list(nominal.corner_names),
        "static_share_kg": shares.tolist(),
        "effective_sprung_mass_kg": (1.0 / np.diag(mobility)).tolist(),
        "cross_coupling": (mobility / np.diag(mobility)[:, None]).tolist(),
    }


class SlidingModeController:
    """The paper's law, eq. (5), (9), (11) (module docstring), name ``"smc"``, per corner.

    Parameters
    ----------
    nominal
        the controller's nominal parameters: each corner's static share of m_s
        and its m_u are used.
    delay_estimate
        ĥ(t) for the integral window, one profile for every corner or one
        per corner (the caller passes the true profile for the paper's "known delay"
        reading, or e.g. a ConstantDelay estimate).
    k1, k2, k3, k4
        gains k_1 .. k_4 (`GAIN_UNITS`), the paper's 1 by default.
    boundary_layer
        None (sgn, the paper) or φ (one value or four, `Z_UNITS`).
    reference
        t -> (y_d, ẏ_d) in (m, m/s), the same for every corner; None for 0.
    z4_zu_sign
        +1 (eq. (5) as printed) or -1 (the z_4 of the paper's eq. (7)).

    Internal signals (``internal_names``, recorded per instant and corner): z1 .. z4
    (`Z_UNITS`), V (eq. (6), mixed units squared), u_integral (N s), u1, u2 (N), alpha1,
    alpha2 (m/s).
    """

    name = "smc"
    internal_names = ("z1", "z2", "z3", "z4", "V", "u_integral", "u1", "u2", "alpha1", "alpha2")
    #: Units of the internals (V adds m² and (m/s)², as eq. (6) does).
    internal_units = ("m", "m/s", "m", "m/s", "m² + (m/s)²", "N s", "N", "N", "m/s", "m/s")

    def __init__(
        self,
        nominal: VehicleParams | QuarterCarParams,
        delay_estimate: DelayProfile | Sequence[DelayProfile],
        *,
        k1: float = PAPER_GAINS[0],
        k2: float = PAPER_GAINS[1],
        k3: float = PAPER_GAINS[2],
        k4: float = PAPER_GAINS[3],
        boundary_layer: float | Sequence[float] | None = None,
        reference: Reference | None = None,
        z4_zu_sign: float = 1.0,
    ) -> None:
        nominal = as_vehicle(nominal)
        n = nominal.n_corners
        estimates = (
            (delay_estimate,) * n
            if isinstance(delay_estimate, DelayProfile)
            else tuple(delay_estimate)
        )
        if len(estimates) != n or not all(isinstance(e, DelayProfile) for e in estimates):
            raise ValueError(
                f"SlidingModeController: delay_estimate must be a DelayProfile or {n} of them, "
                f"got {delay_estimate!r}"
            )
        self.settings = SmcSettings(
            m_s_kg=tuple(nominal.static_sprung_shares_kg().tolist()),
            m_u_kg=tuple(c.m_u for c in nominal.corners),
            k1_m_per_s=k1,
            k2_m_per_s2=k2,
            k3_m_per_s=k3,
            k4_m_per_s2=k4,
            boundary_layer=boundary_layer,  # type: ignore[arg-type]  # normalised there
            z4_zu_sign=z4_zu_sign,
        )
        self.nominal = nominal
        self.delay_estimates = estimates
        self.reference: Reference = reference if reference is not None else zero_reference
        self._params: np.ndarray | None = None  # the law's rows, made at the first call
        self._latest = np.zeros((len(self.internal_names), n))

    @property
    def delay_estimate(self) -> DelayProfile:
        """The delay estimate of the first corner (all corners' for a shared profile)."""
        return self.delay_estimates[0]

    @property
    def history_needed_s(self) -> float:
        """How far back (s) the law reads its own output: the longest ĥ."""
        return max(e.max_delay_s for e in self.delay_estimates)

    def reset(self) -> None:
        self._latest = np.zeros_like(self._latest)

    def law_rows(self, n_corners: int) -> np.ndarray:
        """The law's per-corner parameters (C, `LAW_FLOAT_WIDTH`): m̂_s, m̂_u, the gains,
        the boundary layers and the z_4 sign (`qcar_mj.controllers.laws`)."""
        law = LawParams.empty(LAW_SMC, n_corners, 1, self.name)
        s = self.settings
        law.corner[:, SMC_M_S] = s.m_s_kg
        law.corner[:, SMC_M_U] = s.m_u_kg
        law.corner[:, SMC_K1 : SMC_K4 + 1] = s.gains
        if s.boundary_layer is not None:
            law.corner[:, SMC_PHI1 : SMC_PHI1 + 4] = s.boundary_layer
            law.corner[:, SMC_LAYER] = 1.0
        law.corner[:, SMC_SIGN] = s.z4_zu_sign
        return law.corner

    def law(self, n_corners: int, n_dofs: int) -> LawParams | None:
        """The compiled law (``LAW_SMC``); None with a reference other than zero (a Python
        function: the class's ``__call__`` then evaluates it and calls the same law)."""
        if self.reference is not zero_reference:
            return None
        law = LawParams.empty(LAW_SMC, n_corners, n_dofs, self.name)
        return dataclasses.replace(law, corner=self.law_rows(n_corners),
                                   estimates=tuple(self.delay_estimates))

    def __call__(self, measurement: Measurement, history: CommandHistory) -> np.ndarray:
        m = measurement
        t = m.t_s
        y_d, y_d_dot = self.reference(t)
        u_integral_Ns = np.asarray(
            history.integral(t, [e.delay_s(t) for e in self.delay_estimates]), dtype=float)
        if self._params is None or self._params.shape[0] != m.zs.size:
            self._params = self.law_rows(m.zs.size)
        internals = np.zeros((N_SMC_INTERNALS, m.zs.size))
        u = vehicle_law(LAW_SMC, self._params, m.zs, m.zs_dot, m.zu, m.zu_dot, m.zr, m.q_dot,
                        u_integral_Ns, float(y_d), float(y_d_dot), np.zeros((m.zs.size, 0)),
                        np.zeros((0, m.zs.size)), internals)  # fmt: skip
        self._latest = internals
        return u

    def internals(self) -> np.ndarray:
        return self._latest

    def describe(self) -> dict:
        shared = all(e is self.delay_estimates[0] for e in self.delay_estimates)
        out = {
            "name": self.name,
            "law": "paper eq. (5), (9), (11)"
            + ("" if self.nominal.n_corners == 1 else ", per corner (decentralised)"),
            **self.settings.as_dict(),
            "delay_estimate": self.delay_estimates[0].describe()
            if shared
            else [e.describe() for e in self.delay_estimates],
            "reference": getattr(self.reference, "__name__", repr(self.reference)),
        }
        if self.nominal.n_corners > 1:
            out["coupling_ignored"] = corner_coupling(self.nominal)
        return out


def build(nominal: VehicleParams, delay_estimate: DelayProfile | Sequence[DelayProfile],
          options: Mapping[str, Any]) -> SlidingModeController:  # fmt: skip
    """The ``smc`` of a scenario: the paper's gains unless given (`ENTRY`'s options)."""
    name = "smc"
    gains = {
        key: option_number(name, key, options.get(key, default))
        for key, default in zip(("k1", "k2", "k3", "k4"), PAPER_GAINS, strict=True)
    }
    layer: float | list[float] | None = None
    if "boundary_layer" in options:
        value = options["boundary_layer"]
        if isinstance(value, int | float) and not isinstance(value, bool):
            layer = option_number(name, "boundary_layer", value)
        else:
            layer = option_numbers(name, "boundary_layer", value, 4)
    if "delay_estimate_s" in options:
        estimate_s = option_number(name, "delay_estimate_s", options["delay_estimate_s"])
        if estimate_s < 0.0:
            raise InputError(
                f"controller 'smc': option 'delay_estimate_s' must be >= 0 s, got {estimate_s}"
            )
        check_range("controller 'smc': option 'delay_estimate_s'", estimate_s, "delay.delay_s")
        delay_estimate = ConstantDelay(estimate_s)
    sign = option_number(name, "z4_zu_sign", options.get("z4_zu_sign", 1.0))
    return SlidingModeController(
        nominal, delay_estimate, boundary_layer=layer, z4_zu_sign=sign, **gains
    )


ENTRY = ControllerEntry(
    name="smc",
    description=described("smc"),
    cls=SlidingModeController,
    options=(
        Option("k1", "m/s", "gain k_1 (the paper's 1)"),
        Option("k2", "m/s^2", "gain k_2 (the paper's 1)"),
        Option("k3", "m/s", "gain k_3 (the paper's 1)"),
        Option("k4", "m/s^2", "gain k_4 (the paper's 1)"),
        Option("boundary_layer", "m, m/s", "sat(z_i / φ_i) instead of sgn: one φ or four "
               "(off by default)"),
        Option("delay_estimate_s", "s", "a constant delay estimate ĥ instead of [controller] "
               "delay_estimate"),
        Option("z4_zu_sign", "1", "+1 as eq. (5) prints z_4, -1 as eq. (7) uses it"),
    ),
    build=build,
    law=lambda controller, n_corners, n_dofs: controller.law(n_corners, n_dofs),
)

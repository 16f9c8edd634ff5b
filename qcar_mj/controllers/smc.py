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
from collections.abc import Callable, Sequence

import numpy as np

from qcar_mj.controllers.base import CommandHistory, Measurement
from qcar_mj.inputs.delay import DelayProfile
from qcar_mj.vehicle.params import QuarterCarParams, VehicleParams, as_vehicle

#: The paper's gains (section 4): k_1 = k_2 = k_3 = k_4 = 1.
PAPER_GAINS = (1.0, 1.0, 1.0, 1.0)
#: Units of k_1 .. k_4.
GAIN_UNITS = ("m/s", "m/s^2", "m/s", "m/s^2")
#: Units of z_1 .. z_4 (and of the boundary layers φ_1 .. φ_4).
Z_UNITS = ("m", "m/s", "m", "m/s")

Reference = Callable[[float], tuple[float, float]]


def sgn(value: float | np.ndarray) -> float | np.ndarray:
    """Sign with sgn(0) = 0 (elementwise for arrays)."""
    if isinstance(value, np.ndarray):
        return np.sign(value)
    v = float(value)
    return float((v > 0.0) - (v < 0.0))


def sat(value: float | np.ndarray) -> float | np.ndarray:
    """Saturation: value clipped to [-1, 1] (elementwise for arrays)."""
    if isinstance(value, np.ndarray):
        return np.clip(value, -1.0, 1.0)
    return max(-1.0, min(1.0, value))


def zero_reference(t_s: float) -> tuple[float, float]:
    """y_d = 0, ẏ_d = 0: hold the body at its static equilibrium."""
    return 0.0, 0.0


@dataclasses.dataclass(frozen=True)
class SmcSettings:
    """Everything the law of eq. (11) needs besides the delay estimates and the reference.

    Attributes:
        m_s_kg, m_u_kg: the controller's nominal masses m̂_s, m̂_u (kg), one per corner
            (a quarter car: one value each; more corners: each corner's static share of
            the sprung mass and its own unsprung mass).
        k1_m_per_s, k2_m_per_s2, k3_m_per_s, k4_m_per_s2: the gains k_1 .. k_4.
        boundary_layer: None (sgn), or φ_1 .. φ_4 in the units `Z_UNITS`.
        z4_zu_sign: +1 (eq. (5) as printed) or -1 (the z_4 of eq. (7)-(8)).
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

    Args:
        nominal: the controller's nominal parameters: each corner's static share of m_s
            and its m_u are used.
        delay_estimate: ĥ(t) for the integral window, one profile for every corner or one
            per corner (the caller passes the true profile for the paper's "known delay"
            reading, or e.g. a ConstantDelay estimate).
        k1, k2, k3, k4: gains k_1 .. k_4 (`GAIN_UNITS`), the paper's 1 by default.
        boundary_layer: None (sgn, the paper) or φ (one value or four, `Z_UNITS`).
        reference: t -> (y_d, ẏ_d) in (m, m/s), the same for every corner; None for 0.
        z4_zu_sign: +1 (eq. (5) as printed) or -1 (the z_4 of the paper's eq. (7)).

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
        self._m_s = np.array(self.settings.m_s_kg)
        self._m_u = np.array(self.settings.m_u_kg)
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

    def _switch(self, i: int, z: np.ndarray) -> np.ndarray:
        layer = self.settings.boundary_layer
        return np.sign(z) if layer is None else np.clip(z / layer[i], -1.0, 1.0)

    def __call__(self, measurement: Measurement, history: CommandHistory) -> np.ndarray:
        s = self.settings
        m_s, m_u = self._m_s, self._m_u
        k1, k2, k3, k4 = s.gains
        t = measurement.t_s
        y_d, y_d_dot = self.reference(t)
        u_integral_Ns = history.integral(t, [e.delay_s(t) for e in self.delay_estimates])
        z1 = measurement.zs - y_d
        alpha1 = y_d_dot - k1 * self._switch(0, z1)
        z2 = measurement.zs_dot - alpha1 + u_integral_Ns / m_s
        z3 = measurement.zu
        alpha2 = -k3 * self._switch(2, z3)
        z4 = measurement.zu_dot - alpha2 + s.z4_zu_sign * u_integral_Ns / m_u
        u1 = m_s * (-z1 - k2 * self._switch(1, z2))
        u2 = m_u * (z3 + k4 * self._switch(3, z4))
        V = 0.5 * (z1 * z1 + z2 * z2 + z3 * z3 + z4 * z4)
        self._latest = np.array((z1, z2, z3, z4, V, u_integral_Ns, u1, u2, alpha1, alpha2))
        return u1 + u2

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

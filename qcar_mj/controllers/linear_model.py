"""The linearised vehicle (1..N corners) in state space, for designing the linear baselines.

One model for the quarter car (1 corner, heave), the half car (2 corners, heave and
pitch) and the full car (4 corners, heave, pitch and roll), built from `VehicleParams`.
With D chassis dofs q (`VehicleParams.dofs`), C corners, the lever arms J (C, D)
(z_s,i = (J q)_i) and its least-squares inverse J⁺ = (JᵀJ)⁻¹Jᵀ (D, C):

State, input, disturbance (SI; n = 2 (D + C) states: 4, 8, 14)::

    x = [p_q, p_t, v_q, v_u]
        p_q = J⁺ d = q - J⁺ z_u  (D,)  the suspension deflections d = J q - z_u fitted by a
                                       chassis pose: the chassis relative to the wheels
                                       (m, rad)
        p_t = z_u - z_r          (C,)  tyre deflections (m)
        v_q = q̇                  (D,)  chassis velocities (m/s, rad/s)
        v_u = ż_u                (C,)  wheel velocities (m/s)
    u  (C,)  actuator forces, +u_i on the chassis at strut i, -u_i on wheel i   (N)
    w = ż_r  (C,)  the road velocity under each corner, independent inputs      (m/s)

For a quarter car (J = [1]) this is exactly the state of Du & Zhang, J. Sound Vib. 301
(2007), the paper's ref. [35], x = [z_s - z_u, z_u - z_r, ż_s, ż_u], and the matrices
below are those of the quarter-car model this module had before it was generalised, so
the designs and their gains are the same numbers. The road enters as a velocity, so
z_r itself never appears and the model has no integrator.

Dynamics. Linearised about the static equilibrium (`VehicleParams.linearised`): the
cubic spring's slope 3 k_n1 d^2 is zero, so k_n1 drops out; the piecewise damper has no
derivative at d' = 0 and is replaced by the mean b = (b_e + b_c) / 2; the chassis mass
matrix is its value at rest M_q = diag(m_s, i_pitch, i_roll) cut to the dofs (the
angle-dependent inertia terms are of second order). With K_d = diag(k_s1) plus, per
anti-roll bar between corners l and r with track t, (k_arb / t²)(e_l - e_r)(e_l - e_r)ᵀ
(N/m), and B_d = diag(b)::

    d   = J p_q - P p_t              P = I - J J⁺ (the warp projector, 0 if J is square)
    ḋ   = J v_q - v_u
    f   = -K_d d - B_d ḋ + u         (the strut forces on the chassis, N; -f on the wheels)
    ṗ_q = v_q - J⁺ v_u,       M_q v̇_q = Jᵀ f
    ṗ_t = v_u - w,       diag(m_u) v̇_u = -f - diag(k_f) p_t - diag(b_f) (v_u - w)

i.e. ẋ = A x + B_u u + B_w w. The exact deflection is d = J p_q - P (p_t + z_r): the
term -P z_r, the road's **warp** (the part of the road heights under the corners that no
chassis pose follows), is left out of the design model. It is zero for one or two
corners (J square), and for a full car on identical left and right tracks (the warp of
a rectangle, z_fl - z_fr - z_rl + z_rr, vanishes). Keeping it would make z_r a state
(the integral of w), uncontrollable and on the imaginary axis, which no stabilising
design admits.

Outputs, y = C x + D u (3 C rows, per corner)::

    y = [z̈_s,  d,  p_t]        z̈_s = J v̇_q (m/s^2), d = J p_q - P p_t (m), p_t (m)

The sprung accelerations at the struts contain u (D = J M_q⁻¹ Jᵀ in those rows): an
acceleration objective is also a control-effort penalty, and the LQR and H∞ designs
carry the cross terms this gives. J M_q⁻¹ Jᵀ (C x C) has rank D, so with more corners
than chassis dofs (a full car) the accelerations leave the warp pattern of forces
(Jᵀ u = 0: no net force or moment on the chassis) unpenalised; the designs then need an
explicit control-effort output (`hinf` adds it automatically, `lqr` always has it).

Design limits. Both linear designs normalise each output by a limit (Bryson's rule:
a normalised output of 1 means "at the limit"), so the relative weights are physical
statements, not tuning knobs: `DesignLimits` below, one named constant per limit, the
same limits at every corner except the tyre limit (each corner's static tyre load over
its tyre stiffness) and the force scale (each corner's static sprung load).

Feedback. u = K x with K of shape (C, n), one row per corner; `StateFeedback` builds x
from a `Measurement` as p_q = J⁺ (zs - zu), p_t = zu - zr, v_q = q_dot, v_u = zu_dot.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import numpy as np
from scipy.linalg import null_space

from qcar_mj.controllers.base import CommandHistory, Measurement
from qcar_mj.controllers.entry import Option, option_number
from qcar_mj.controllers.laws import LAW_FEEDBACK, LAW_FLOAT_WIDTH, LawParams, vehicle_law
from qcar_mj.errors import InputError
from qcar_mj.physical_ranges import check_range
from qcar_mj.vehicle.params import DOF_UNITS, QuarterCarParams, VehicleParams, as_vehicle

__all__ = [
    "GAIN_UNITS",
    "ISO2631_EXTREMELY_UNCOMFORTABLE_M_PER_S2",
    "LIMIT_OPTIONS",
    "OUTPUT_NAMES",
    "OUTPUT_UNITS",
    "REGULARITY_RTOL",
    "STANDARD_GRAVITY_M_PER_S2",
    "STATE_NAMES",
    "STATE_UNITS",
    "SUSPENSION_TRAVEL_LIMIT_M",
    "DesignLimits",
    "LinearQuarterCar",
    "LinearVehicle",
    "OutputScales",
    "StateFeedback",
    "gain_summary",
    "is_regular",
    "limit_options",
    "limits_from_options",
    "linear_quarter_car",
    "linear_vehicle",
    "nominal_dict",
    "normalised_outputs",
    "ordered_product",
    "output_scales",
    "state_from_measurement",
    "state_vector",
    "static_sprung_load_N",
    "static_sprung_loads_N",
]

#: Standard gravity (m/s^2), CGPM 1901 / ISO 80000-3.
STANDARD_GRAVITY_M_PER_S2 = 9.80665

#: Reference sprung acceleration (m/s^2): ISO 2631-1:1997, Annex C, gives "greater than
#: 2 m/s^2: extremely uncomfortable" as the top band of its comfort scale.
ISO2631_EXTREMELY_UNCOMFORTABLE_M_PER_S2 = 2.0

#: Suspension travel limit (m): the hard stroke constraint |z_s - z_u| <= 0.08 m used
#: with this quarter-car parameter set in the constrained H∞ suspension literature
#: (Sun, Gao & Kaynak 2013, the source of qcar_mj's default parameters).
SUSPENSION_TRAVEL_LIMIT_M = 0.08

#: The quarter car's state names (the one-corner case of `LinearVehicle.state_names`).
STATE_NAMES = ("suspension_deflection", "tyre_deflection", "zs_dot", "zu_dot")
#: Units of a state-feedback gain K on those states (u = K x in N).
GAIN_UNITS = ("N/m", "N/m", "N s/m", "N s/m")
STATE_UNITS = ("m", "m", "m/s", "m/s")
OUTPUT_NAMES = ("sprung_acceleration", "suspension_deflection", "tyre_deflection")
OUTPUT_UNITS = ("m/s^2", "m", "m")

#: R = D_e' D_e counts as singular if its smallest eigenvalue is below this times its
#: largest (a structurally singular R is at rounding level, ~1e-16).
REGULARITY_RTOL = 1e-10

_RATE_UNITS = {"m": "m/s", "rad": "rad/s"}


@dataclasses.dataclass(frozen=True, eq=False)
class LinearVehicle:
    """ẋ = A x + B_u u + B_w w,  y = C x + D u  (state and outputs: module docstring).

    Attributes
    ----------
    A
        (n, n) state matrix (1/s, 1/s^2 blocks), n = 2 (D + C).
    B_u
        (n, C) force inputs (m/s^2 per N and rad/s^2 per N in the velocity rows).
    B_w
        (n, C) road-velocity inputs (dimensionless and 1/s blocks).
    C
        (3 C, n) outputs [z̈_s, d, z_u - z_r], each per corner.
    D
        (3 C, C) feedthrough of u to the outputs (only z̈_s: J M_q⁻¹ Jᵀ, 1/kg).
    J
        (C, D) lever arms (m/m, m/rad).
    J_pinv
        (D, C) their least-squares inverse (JᵀJ)⁻¹Jᵀ.
    P
        (C, C) I - J J⁺, the projector on the warp the chassis cannot follow.
    params
        the linearised vehicle the matrices were built from.
    """

    A: np.ndarray
    B_u: np.ndarray
    B_w: np.ndarray
    C: np.ndarray
    D: np.ndarray
    J: np.ndarray
    J_pinv: np.ndarray
    P: np.ndarray
    params: VehicleParams

    @property
    def poles(self) -> np.ndarray:
        """Open-loop eigenvalues of A (1/s), shape (n,)."""
        return np.linalg.eigvals(self.A)

    @property
    def n_corners(self) -> int:
        return self.J.shape[0]

    @property
    def n_dofs(self) -> int:
        return self.J.shape[1]

    @property
    def n_states(self) -> int:
        return self.A.shape[0]

    @property
    def corner_names(self) -> tuple[str, ...]:
        return self.params.corner_names

    @property
    def state_names(self) -> tuple[str, ...]:
        """`STATE_NAMES` for a quarter car, else ``deflection_<dof>``,
        ``tyre_deflection_<corner>``, ``<dof>_dot``, ``zu_dot_<corner>``."""
        if self.n_corners == 1:
            return STATE_NAMES
        dofs, corners = self.params.dofs, self.corner_names
        return (
            *(f"deflection_{d}" for d in dofs),
            *(f"tyre_deflection_{c}" for c in corners),
            *(f"{d}_dot" for d in dofs),
            *(f"zu_dot_{c}" for c in corners),
        )

    @property
    def state_units(self) -> tuple[str, ...]:
        dof_units = [DOF_UNITS[d] for d in self.params.dofs]
        wheels = ["m"] * self.n_corners
        return (*dof_units, *wheels, *(_RATE_UNITS[u] for u in dof_units), *["m/s"] * len(wheels))

    @property
    def gain_units(self) -> tuple[str, ...]:
        """Units of a gain on each state, u = K x in N (`GAIN_UNITS` for a quarter car)."""
        return tuple(
            "N s/" + unit.removesuffix("/s") if unit.endswith("/s") else "N/" + unit
            for unit in self.state_units
        )

    @property
    def output_names(self) -> tuple[str, ...]:
        if self.n_corners == 1:
            return OUTPUT_NAMES
        return tuple(f"{name}_{c}" for name in OUTPUT_NAMES for c in self.corner_names)

    def state(self, measurement: Measurement) -> np.ndarray:
        """x from a measurement (module docstring, "Feedback"), shape (n,)."""
        return state_from_measurement(measurement, self.J_pinv)

    def gain_dict(self, K: np.ndarray) -> dict:
        """K (C, n) by state name; for several corners one such mapping per corner."""
        K = np.asarray(K, dtype=float).reshape(self.n_corners, self.n_states)
        if self.n_corners == 1:
            return dict(zip(self.state_names, K[0].tolist(), strict=True))
        return {
            c: dict(zip(self.state_names, row.tolist(), strict=True))
            for c, row in zip(self.corner_names, K, strict=True)
        }


#: The name the one-corner model had; the class is the same for every vehicle.
LinearQuarterCar = LinearVehicle


def linear_vehicle(params: VehicleParams | QuarterCarParams) -> LinearVehicle:
    """The linearised model of ``params`` (which are linearised first; idempotent)."""
    p = as_vehicle(params).linearised()
    corners = p.corners
    n_c, n_d = p.n_corners, len(p.dofs)
    J = p.lever_arms()
    J_pinv = np.linalg.solve(J.T @ J, J.T)
    warp = null_space(J.T)  # orthonormal basis of the warp patterns, (C, C - D)
    P = warp @ warp.T
    k_d = np.diag([c.k_s1 for c in corners])
    for bar in p.anti_roll_bars:
        left, right = p.index(bar.left), p.index(bar.right)
        track = corners[left].y_m - corners[right].y_m
        e = np.zeros(n_c)
        e[left], e[right] = 1.0, -1.0
        k_d = k_d + bar.k_N_m_per_rad / track**2 * np.outer(e, e)
    b_d = np.diag([c.b_e for c in corners])  # b_e = b_c = the mean after linearised()
    k_f = np.diag([c.k_f for c in corners])
    b_f = np.diag([c.b_f for c in corners])
    m_q = np.array([p.inertia_of(d) for d in p.dofs])
    m_u = np.array([c.m_u for c in corners])
    eye_c = np.eye(n_c)

    # Strut forces f = F_x x + u, per state block [p_q, p_t, v_q, v_u] (N per unit).
    F_x = np.hstack([-k_d @ J, k_d @ P, -b_d @ J, b_d])
    wheel = -F_x
    wheel[:, n_d : n_d + n_c] -= k_f
    wheel[:, 2 * n_d + n_c :] -= b_f
    kinematics = np.zeros((n_d + n_c, 2 * (n_d + n_c)))
    kinematics[:n_d, n_d + n_c : 2 * n_d + n_c] = np.eye(n_d)
    kinematics[:n_d, 2 * n_d + n_c :] = -J_pinv
    kinematics[n_d:, 2 * n_d + n_c :] = eye_c
    A = np.vstack([kinematics, (J.T @ F_x) / m_q[:, None], wheel / m_u[:, None]])
    B_u = np.vstack([np.zeros((n_d + n_c, n_c)), J.T / m_q[:, None], -eye_c / m_u[:, None]])
    B_w = np.vstack([np.zeros((n_d, n_c)), -eye_c, np.zeros((n_d, n_c)), b_f / m_u[:, None]])
    chassis = slice(n_d + n_c, 2 * n_d + n_c)
    zeros = np.zeros((n_c, n_d + n_c))
    C = np.vstack(
        [
            J @ A[chassis],
            np.hstack([J, -P, zeros]),
            np.hstack([np.zeros((n_c, n_d)), eye_c, zeros]),
        ]
    )
    D = np.vstack([J @ B_u[chassis], np.zeros((2 * n_c, n_c))])
    return LinearVehicle(A=A, B_u=B_u, B_w=B_w, C=C, D=D, J=J, J_pinv=J_pinv, P=P, params=p)


def linear_quarter_car(params: QuarterCarParams | VehicleParams) -> LinearVehicle:
    """`linear_vehicle` of a quarter car (kept under its old name)."""
    return linear_vehicle(params)


def state_vector(zs: float, zs_dot: float, zu: float, zu_dot: float, zr: float) -> np.ndarray:
    """The quarter car's x = [z_s - z_u, z_u - z_r, ż_s, ż_u] (m, m, m/s, m/s), shape (4,)."""
    return np.array([zs - zu, zu - zr, zs_dot, zu_dot])


def ordered_product(matrix: np.ndarray, vector: np.ndarray) -> np.ndarray:
    """matrix @ vector with each row summed from its first term on, in order.

    numpy's matmul sums in an order of its own (BLAS kernels, which may differ between
    machines); this fixed order is the one the compiled drivers repeat, so both give the
    same numbers bit for bit. For one column it is the plain product.
    """
    rows, columns = matrix.tolist(), vector.tolist()
    out = []
    for row in rows:
        total = row[0] * columns[0]
        for a, b in zip(row[1:], columns[1:], strict=True):
            total += a * b
        out.append(total)
    return np.array(out)


def state_from_measurement(measurement: Measurement, J_pinv: np.ndarray) -> np.ndarray:
    """x = [J⁺ (zs - zu), zu - zr, q_dot, zu_dot] (module docstring), shape (2 (D + C),);
    J⁺ (zs - zu) by `ordered_product`."""
    m = measurement
    return np.concatenate([ordered_product(J_pinv, m.zs - m.zu), m.zu - m.zr, m.q_dot,
                           m.zu_dot])  # fmt: skip


@dataclasses.dataclass(frozen=True)
class DesignLimits:
    """Limits that normalise the design outputs (Bryson's rule), SI.

    Attributes
    ----------
    acceleration_m_per_s2
        sprung acceleration at which the ride is "extremely
        uncomfortable" (ISO 2631-1), at every strut.
    travel_m
        suspension stroke limit on |z_s - z_u|, at every corner.
    tyre_deflection_m
        tyre deflection at which the dynamic tyre load equals the
        static load and the wheel leaves the road; None derives it per corner,
        (static sprung share + m_u) g / k_f (for a quarter car (m_s + m_u) g / k_f).
    force_N
        actuator force scale of an explicit control-effort output, the same at
        every corner; None for the default: none for ``hinf`` unless it needs one
        (z̈_s already contains u), each corner's static sprung load
        (`static_sprung_loads_N`: a force that can carry the corner's sprung weight)
        for ``lqr`` and for a ``hinf`` that needs one.
    """

    acceleration_m_per_s2: float = ISO2631_EXTREMELY_UNCOMFORTABLE_M_PER_S2
    travel_m: float = SUSPENSION_TRAVEL_LIMIT_M
    tyre_deflection_m: float | None = None
    force_N: float | None = None

    def __post_init__(self) -> None:
        for name in ("acceleration_m_per_s2", "travel_m", "tyre_deflection_m", "force_N"):
            value = getattr(self, name)
            if value is None and name in ("tyre_deflection_m", "force_N"):
                continue
            if not (isinstance(value, int | float) and np.isfinite(value) and value > 0):
                raise ValueError(f"DesignLimits: {name} must be a positive number, got {value!r}")

    def tyre_limits_m(self, params: VehicleParams | QuarterCarParams) -> np.ndarray:
        """Tyre deflection limit of each corner (m), (C,): the given value or
        (static sprung share + m_u) g / k_f."""
        vehicle = as_vehicle(params)
        if self.tyre_deflection_m is not None:
            return np.full(vehicle.n_corners, float(self.tyre_deflection_m))
        shares = vehicle.static_sprung_shares_kg()
        return np.array(
            [
                (share + c.m_u) * STANDARD_GRAVITY_M_PER_S2 / c.k_f
                for share, c in zip(shares, vehicle.corners, strict=True)
            ]
        )

    def tyre_limit_m(self, params: QuarterCarParams | VehicleParams) -> float:
        """The tyre deflection limit of a one-corner vehicle (m)."""
        (value,) = self.tyre_limits_m(params)
        return float(value)


def static_sprung_loads_N(params: VehicleParams | QuarterCarParams) -> np.ndarray:
    """Each corner's static sprung load, its share of m_s times g (N), shape (C,)."""
    return as_vehicle(params).static_sprung_shares_kg() * STANDARD_GRAVITY_M_PER_S2


def static_sprung_load_N(params: QuarterCarParams | VehicleParams) -> float:
    """m_s g (N): the static load of the sprung mass on a one-corner vehicle."""
    (value,) = static_sprung_loads_N(params)
    return float(value)


@dataclasses.dataclass(frozen=True, eq=False)
class OutputScales:
    """The limit each normalised output is divided by, per corner (SI).

    Attributes
    ----------
    corner_names
        the corners, in order.
    acceleration_m_per_s2, travel_m, tyre_deflection_m
        (C,) each.
    force_N
        (C,) force scales of the control-effort outputs, or None for none.
    """

    corner_names: tuple[str, ...]
    acceleration_m_per_s2: np.ndarray
    travel_m: np.ndarray
    tyre_deflection_m: np.ndarray
    force_N: np.ndarray | None

    def vector(self) -> np.ndarray:
        """The divisors of the output rows [z̈_s, d, z_u - z_r, (u)], each per corner."""
        parts = [self.acceleration_m_per_s2, self.travel_m, self.tyre_deflection_m]
        return np.concatenate(parts)

    def as_dict(self) -> dict:
        """JSON-able: the acceleration and travel limits (the same at every corner) as
        numbers; the tyre and force limits as a number for a quarter car and as
        ``{corner: value}`` for several corners."""

        def per_corner(values: np.ndarray | None) -> float | dict | None:
            if values is None:
                return None
            if len(values) == 1:
                return float(values[0])
            return dict(zip(self.corner_names, values.tolist(), strict=True))

        return {
            "acceleration_m_per_s2": float(self.acceleration_m_per_s2[0]),
            "travel_m": float(self.travel_m[0]),
            "tyre_deflection_m": per_corner(self.tyre_deflection_m),
            "force_N": per_corner(self.force_N),
        }


def output_scales(model: LinearVehicle, limits: DesignLimits, effort: bool = False) -> OutputScales:
    """The per-corner divisors of `normalised_outputs`.

    The control-effort outputs are present if ``limits.force_N`` is set (that force at
    every corner) or if ``effort`` is true (then each corner's static sprung load unless
    ``limits.force_N`` is set).
    """
    n = model.n_corners
    force: np.ndarray | None = None
    if limits.force_N is not None:
        force = np.full(n, float(limits.force_N))
    elif effort:
        force = static_sprung_loads_N(model.params)
    return OutputScales(
        corner_names=model.corner_names,
        acceleration_m_per_s2=np.full(n, float(limits.acceleration_m_per_s2)),
        travel_m=np.full(n, float(limits.travel_m)),
        tyre_deflection_m=limits.tyre_limits_m(model.params),
        force_N=force,
    )


def normalised_outputs(
    model: LinearVehicle, limits: DesignLimits | OutputScales
) -> tuple[np.ndarray, np.ndarray]:
    """Performance outputs e = C_e x + D_e u, each divided by its limit.

    Rows, each per corner: z̈_s / a_lim, d / travel, (z_u - z_r) / tyre limit, and
    u / force if the scales have force outputs (`output_scales`; from `DesignLimits`:
    only if ``force_N`` is set). Returns (C_e, D_e) of shapes (3 C or 4 C, n),
    (3 C or 4 C, C).
    """
    scales = limits if isinstance(limits, OutputScales) else output_scales(model, limits)
    scale = scales.vector()
    C_e = model.C / scale[:, None]
    D_e = model.D / scale[:, None]
    if scales.force_N is not None:
        n_c = model.n_corners
        C_e = np.vstack([C_e, np.zeros((n_c, model.n_states))])
        D_e = np.vstack([D_e, np.diag(1.0 / scales.force_N)])
    return C_e, D_e


def is_regular(D_e: np.ndarray) -> bool:
    """Whether R = D_e' D_e is positive definite (`REGULARITY_RTOL`)."""
    eig = np.linalg.eigvalsh(D_e.T @ D_e)
    return bool(eig[0] > REGULARITY_RTOL * eig[-1])


def nominal_dict(nominal: VehicleParams | QuarterCarParams) -> dict:
    """The nominal parameters for ``describe()``: the flat keys of a quarter car, the
    description with geometry of a bigger vehicle."""
    vehicle = as_vehicle(nominal)
    return vehicle.flat_dict() if vehicle.n_corners == 1 else vehicle.as_dict()


class StateFeedback:
    """Base of the linear baselines: u = K x (N), x from the measurement by
    `state_from_measurement` (module docstring).

    Subclasses set ``name``, the gain ``K`` (shape (C, n), units
    `LinearVehicle.gain_units`) and ``J_pinv`` (D, C), and describe their design.
    """

    name = "state_feedback"
    internal_names: tuple[str, ...] = ()
    K: np.ndarray
    J_pinv: np.ndarray

    def reset(self) -> None:
        pass

    def __call__(self, measurement: Measurement, history: CommandHistory) -> np.ndarray:
        m = measurement
        return vehicle_law(LAW_FEEDBACK, np.zeros((m.zs.size, LAW_FLOAT_WIDTH)), m.zs, m.zs_dot,
                           m.zu, m.zu_dot, m.zr, m.q_dot, np.zeros(m.zs.size), 0.0, 0.0,
                           self._gain(), self._j_pinv(), np.zeros((0, m.zs.size)))  # fmt: skip

    def _gain(self) -> np.ndarray:
        return np.ascontiguousarray(self.K, dtype=float).reshape(self.K.shape[0], -1)

    def _j_pinv(self) -> np.ndarray:
        return np.ascontiguousarray(self.J_pinv, dtype=float)

    def law(self, n_corners: int, n_dofs: int) -> LawParams:
        """The compiled law: u = K x (`qcar_mj.controllers.laws`, ``LAW_FEEDBACK``)."""
        law = LawParams.empty(LAW_FEEDBACK, n_corners, n_dofs, self.name)
        return dataclasses.replace(law, gain=self._gain().reshape(n_corners, -1),
                                   j_pinv=self._j_pinv().reshape(n_dofs, n_corners))

    def internals(self) -> np.ndarray:
        return np.zeros((0, self.K.shape[0]))


#: The design-limit options of ``hinf``, ``hinf-delay`` and ``lqr``: option -> field of
#: `DesignLimits`, with its unit.
LIMIT_OPTIONS = {
    "acceleration_limit_m_per_s2": ("acceleration_m_per_s2", "m/s^2"),
    "travel_limit_m": ("travel_m", "m"),
    "tyre_deflection_limit_m": ("tyre_deflection_m", "m"),
    "force_ref_N": ("force_N", "N"),
}


def limit_options() -> tuple[Option, ...]:
    """The entries' descriptions of `LIMIT_OPTIONS`."""
    return tuple(Option(key, unit, f"design limit: {field.replace('_', ' ')} (normalises "
                        "that output)") for key, (field, unit) in LIMIT_OPTIONS.items())


def limits_from_options(name: str, options: Mapping[str, Any]) -> DesignLimits | None:
    """The `DesignLimits` the options give (None: the defaults); each > 0."""
    given = {}
    for key, (field, _unit) in LIMIT_OPTIONS.items():
        if key in options:
            value = option_number(name, key, options[key])
            if value <= 0.0:
                raise InputError(f"controller '{name}': option '{key}' must be > 0, got {value}")
            given[field] = check_range(f"controller '{name}': option '{key}'", value,
                                       f"options.{key}")  # fmt: skip
    if not given:
        return None
    try:
        return DesignLimits(**given)
    except ValueError as exc:
        raise InputError(f"controller '{name}': {exc}") from None


def gain_summary(
    method: str,
    K: np.ndarray,
    closed_loop_poles: np.ndarray,
    delay_margin: object,
    model: LinearVehicle,
    scales: OutputScales,
) -> dict:
    """The JSON-able part every state-feedback design reports (``delay_margin`` has
    ``as_dict()``)."""
    return {
        "method": method,
        "K": model.gain_dict(K),
        "K_units": dict(zip(model.state_names, model.gain_units, strict=True)),
        "closed_loop_poles": [[z.real, z.imag] for z in closed_loop_poles],
        "delay_margin": delay_margin.as_dict(),
        "limits": scales.as_dict(),
    }

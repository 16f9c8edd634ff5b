r"""The reference for half and full cars: the equations of motion derived by hand, in numpy.

Like `qcar_mj.reference.quarter_car`, this module shares no code with the MuJoCo path:
it never reads MuJoCo's mass matrix, bias forces or ``qfrc_*``, and it does not use
`qcar_mj.vehicle.plant` or `qcar_mj.vehicle.laws`. It shares with MuJoCo only the
definition of the scenario: the vehicle's parameters (`VehicleParams`), the road under
each corner, each corner's delay profile and the commands the controller issued. Any
`VehicleParams` works: 1..N corners and the chassis dofs heave, heave + pitch or
heave + pitch + roll.

The model (the conventions of `qcar_mj.vehicle.builder`)
---------------------------------------------------------
Generalised coordinates p = [z, θ, φ, z_u,1 .. z_u,C] (those of the chassis dofs the
vehicle has, then one wheel per corner; SI: m, rad, rad, m). The chassis joints are a
chain at the sprung centre of mass: a slide along the world z (heave), then a hinge about
y (pitch), then a hinge about the *pitched* body's x (roll): roll is nested inside
pitch, the body's orientation is R = R_y(θ) R_x(φ).

*Kinematics of the suspensions.* The suspension tendons define the sprung displacement
at corner i (strut at x_i, y_i from the centre of mass) linearly,

    z_s,i = z - x_i θ + y_i φ = J_i · q,     J_i = [1, -x_i, y_i] (cut to the dofs),

the deflection d_i = z_s,i - z_u,i and its rate ḋ_i = J_i · q̇ - ż_u,i. So the forces have
no angle dependence: a force f along suspension i does the virtual work f δd_i, i.e. the
generalised force J_iᵀ f on the chassis and -f on wheel i. (The struts are linear in the
angles while the body's rotation below is exact: that is the MuJoCo model's convention,
reproduced here, not an approximation of this module.)

*Kinetic energy.* The centre of mass sits on the joints, so the translation is ż alone.
The body's angular velocity in body axes is

    ω_body = R_x(φ)ᵀ (0, θ̇, 0) + (φ̇, 0, 0) = (φ̇, θ̇ cos φ, -θ̇ sin φ),

and with the principal inertias I_xx = ``i_roll``, I_yy = ``i_pitch``, I_zz = ``i_yaw``
about the body axes

    T = ½ m_s ż² + ½ [I_xx φ̇² + (I_yy cos²φ + I_zz sin²φ) θ̇²] + Σ_i ½ m_u,i ż_u,i².

The mass matrix is diagonal, M(p) = diag(m_s, M_θθ(φ), I_xx, m_u,1 .. m_u,C) with
M_θθ(φ) = I_yy cos²φ + I_zz sin²φ (there is no θ̇ φ̇ cross term: ω_x is φ̇ alone and
ω_y, ω_z hold θ̇ alone). Lagrange's equations d/dt ∂T/∂ṗ - ∂T/∂p = Q give

    heave:  m_s z̈                                              = Q_z
    pitch:  M_θθ(φ) θ̈ + 2 (I_zz - I_yy) sin φ cos φ φ̇ θ̇         = Q_θ
    roll:   I_xx φ̈    - (I_zz - I_yy) sin φ cos φ θ̇²            = Q_φ
    wheel:  m_u,i z̈_u,i                                         = Q_u,i

*The angle-dependent terms* are exactly three, all from the rotational kinetic energy
and all proportional to I_zz - I_yy (``i_yaw - i_pitch``): the pitch inertia of the
rolled body M_θθ(φ), the Coriolis (gyroscopic) term 2 (I_zz - I_yy) sin φ cos φ φ̇ θ̇ in
the pitch equation, and the centrifugal term -(I_zz - I_yy) sin φ cos φ θ̇² in the roll
equation. Nothing depends on θ (the outer hinge turns about a fixed axis) or on z. They
vanish without roll (the half car: φ ≡ 0, M_θθ = I_yy) and for I_yy = I_zz. A
heave-only, one-corner vehicle is exactly the paper's eq. (2).

*Generalised forces*, per corner i, with the piecewise damper coefficient
b(ḋ) = b_e if ḋ > 0 else b_c:

    f_i  = -(k_s1 d_i + k_n1 d_i³ + b(ḋ_i) ḋ_i) + u_i + f_arb,i     along suspension i
    Q_chassis += J_iᵀ (f_i + F_l,i)     (the disturbance F_l acts on the sprung body only)
    Q_u,i     += -f_i - T_i,   T_i = F_i = k_f (z_u,i - z_r,i) + b_f (ż_u,i - ż_r,i)

with u_i the applied (delayed) actuator force and T_i the dynamic tyre force (N) (the
linear tyre's; the unilateral one below). An anti-roll bar between a left corner l and a
right corner r with torsional stiffness k_arb (N m/rad) and track t = y_l - y_r
stores ½ k_arb ((d_l - d_r) / t)²; it pushes along the two suspensions with
f_arb,l = -k_arb (d_l - d_r) / t² and f_arb,r = +k_arb (d_l - d_r) / t².

*The unilateral tyre* (``tyre="unilateral"``). Gravity is left out and p is the deviation
from the static equilibrium, where tyre i is already compressed and pushes up with its
static load W_i; its total contact force is W_i - F_i and may not become a pull. So the
wheel receives T_i = min(F_i, W_i): while F_i > W_i the wheel is in the air and the tyre
passes on W_i (the static load it no longer carries), else F_i. W_i is computed here,
`MultibodySystem.static_tyre_loads_N`, from the masses, the geometry and the linear
stiffnesses: the rigid chassis at rest under gravity (m_s g at the centre of mass, m_u,i g
at each wheel) on the linear springs (k_s1), anti-roll bars and tyres of this module's
own force laws, W_i = -k_f z_u,i at that equilibrium; i.e. W_i = (s_i + m_u,i) g with s_i
the sprung mass corner i carries (through its spring and, if twisted at rest, its bar).
For a half car it is the lever rule, for a left-right symmetric full car the lever rule
split evenly per axle. The instants where a margin W_i - F_i changes sign (lift-off,
touch-down) are terminal solve_ivp events, one per corner, like the damper's kinks, so
each piece has one tyre law per corner and stays smooth.

Exactness
---------
`integrate_multibody` integrates with `scipy.integrate.solve_ivp` (DOP853, rtol 1e-12)
piecewise, between the jump instants of EVERY corner's applied force (computed here by
`qcar_mj.reference.quarter_car.applied_force_schedule` from the commands and that
corner's delay profile, independently of the delay queue) and every corner road's
breakpoints; within a piece the damper of each corner with b_e != b_c is frozen on one
side and its kink ḋ_i = 0 is a terminal solve_ivp event (one event per such corner), so
each piece has a smooth right-hand side; with the unilateral tyre each corner's tyre law
is frozen on one side too and its lift-off/touch-down W_i - F_i = 0 is another terminal
event. solve_ivp tests an event's sign only at its step ends, so a crossing of ḋ_i = 0
(or of a tyre margin) and back within one solver step (a graze, several per second on a
rough road) would go unseen; the dense output is therefore also sampled within each step
(`SUBSTEP_SAMPLES`) and a piece ends at the first such crossing too.
A corner whose ḋ_i = 0 and stays there (a car at rest) would fire its event at once; it
is then integrated with the damper chosen by sign for ``STALL_ESCAPE_S`` without an
event, as in the quarter-car reference (a tyre margin likewise, with the tyre law
chosen by sign). The road under each corner is mapped from the
left and right tracks by this module's own `corner_road_inputs` (the rear axle on
`LaggedRoad`), not by `qcar_mj.inputs.tracks`.

Verification (tests/test_multibody.py): M(p), the bias forces and the tendon lengths
against MuJoCo's joint chain (``mj_fullM``, ``qfrc_bias``, ``ten_length``) at random
states; the whole right-hand side against the same model derived by
``sympy.physics.mechanics`` (Lagrange, the springs, tyres and anti-roll bars as
potential energy); a one-corner heave-only car against `qcar_mj.reference.quarter_car`.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Sequence
from typing import ClassVar

import numpy as np
import numpy.typing as npt
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from qcar_mj.inputs.delay import DelayProfile, NoDelay
from qcar_mj.inputs.roads import FlatRoad, Road
from qcar_mj.reference import quarter_car
from qcar_mj.reference.quarter_car import (
    REFERENCE_ATOL,
    REFERENCE_RTOL,
    STALL_ESCAPE_S,
    STALL_S,
    TYRE_LAWS,
    TYRE_MARGIN_ATOL_N,
    TYRE_PROBE_S,
    ForceSchedule,
    applied_force_schedule,
)
from qcar_mj.vehicle.disturbance import Disturbance, NoDisturbance
from qcar_mj.vehicle.params import VehicleParams

__all__ = [
    "LaggedRoad",
    "MultibodySolution",
    "MultibodySystem",
    "corner_road_inputs",
    "integrate_multibody",
    "replay_multibody",
]

#: |ḋ| below this many times atol (m/s) at the start of a piece counts as a kink: the sign
#: of d̈ then decides the damper's side (as in the quarter-car reference); a sample of ḋ
#: this far on the wrong side counts as a missed crossing.
KINK_PROBE_FACTOR = 1e3
#: Samples of the dense output per solver step to find crossings of ḋ = 0 and back within
#: one step: a graze shorter than 1/16 of a step (about 30 µs here) is not seen, and it
#: would change the damper force only where |ḋ| < d̈ × 30 µs, an error far below 1e-9 m.
SUBSTEP_SAMPLES = 16


@dataclasses.dataclass(frozen=True)
class MultibodySolution:
    """The reference sampled at ``t`` (SI). n samples, D chassis dofs, C corners.

    Attributes
    ----------
    t
        (n,) sample times (s).
    dofs
        the chassis dofs (heave m, pitch rad, roll rad), D of them.
    corners
        C names.
    q, q_dot, q_ddot
        (n, D) chassis coordinates and their derivatives.
    zu, zu_dot, zu_ddot
        (n, C) wheel displacements (m) and derivatives.
    zs, zs_dot, zs_ddot
        (n, C) sprung displacement at each strut, J q (m), and
        derivatives.
    n_pieces
        how many smooth pieces solve_ivp integrated.
    n_kinks
        how many zero crossings of a corner's ḋ (with b_e != b_c) ended a piece.
    tyre_events_s
        the lift-off and touch-down instants (s) of a unilateral tyre, in
        order (empty for the linear tyre).
    tyre_event_corners
        the corner of each.
    """

    t: np.ndarray
    dofs: tuple[str, ...]
    corners: tuple[str, ...]
    q: np.ndarray
    q_dot: np.ndarray
    q_ddot: np.ndarray
    zu: np.ndarray
    zu_dot: np.ndarray
    zu_ddot: np.ndarray
    zs: np.ndarray
    zs_dot: np.ndarray
    zs_ddot: np.ndarray
    n_pieces: int
    n_kinks: int
    tyre_events_s: tuple[float, ...] = ()
    tyre_event_corners: tuple[str, ...] = ()


class MultibodySystem:
    """The hand-derived equations of motion of one vehicle on its roads (module docstring).

    The state is x = [p, ṗ] with p = [chassis dofs (D), z_u (C)], shape (2 (D + C),).

    Parameters
    ----------
    params
        the vehicle.
    roads
        the road under each corner, in corner order.
    disturbance
        F_l on the sprung body at each corner, a function of (t, ḋ_i).
    tyre
        ``"linear"`` (the paper's) or ``"unilateral"`` (module docstring); None
        takes ``params.tyre``.
    """

    def __init__(
        self,
        params: VehicleParams,
        roads: Sequence[Road],
        disturbance: Disturbance | None = None,
        tyre: str | None = None,
    ) -> None:
        roads = tuple(roads)
        if len(roads) != params.n_corners:
            raise ValueError(f"{params.n_corners} corners need as many roads, got {len(roads)}")
        tyre = params.tyre if tyre is None else tyre
        if tyre not in TYRE_LAWS:
            raise ValueError(f"tyre must be one of {TYRE_LAWS}, got {tyre!r}")
        self.tyre = tyre
        self.params = params
        self.n_dofs = len(params.dofs)
        self.n_corners = params.n_corners
        self.n = self.n_dofs + self.n_corners
        self.roads = roads
        self._distinct: list[Road] = []
        self._road_index: list[int] = []
        for road in roads:
            found = next((i for i, r in enumerate(self._distinct) if r is road), None)
            if found is None:
                found = len(self._distinct)
                self._distinct.append(road)
            self._road_index.append(found)
        self.disturbance = disturbance if disturbance is not None else NoDisturbance()
        self._has_disturbance = not isinstance(self.disturbance, NoDisturbance)
        corners = params.corners
        # J_i = [1, -x_i, y_i], cut to the dofs (written out here, not taken from params).
        column = {"heave": lambda c: 1.0, "pitch": lambda c: -c.x_m, "roll": lambda c: c.y_m}
        self.J = np.array([[column[dof](c) for dof in params.dofs] for c in corners])
        self.k_s1 = np.array([c.k_s1 for c in corners])
        self.k_n1 = np.array([c.k_n1 for c in corners])
        self.b_e = np.array([c.b_e for c in corners])
        self.b_c = np.array([c.b_c for c in corners])
        self.k_f = np.array([c.k_f for c in corners])
        self.b_f = np.array([c.b_f for c in corners])
        self.m_u = np.array([c.m_u for c in corners])
        #: corners whose damper has a kink (b_e != b_c), in corner order
        self.kinked = tuple(i for i, c in enumerate(corners) if c.b_e != c.b_c)
        names = params.corner_names
        self.bars = tuple(
            (
                names.index(bar.left),
                names.index(bar.right),
                bar.k_N_m_per_rad
                / (params.corner(bar.left).y_m - params.corner(bar.right).y_m) ** 2,
            )
            for bar in params.anti_roll_bars
        )
        self.has_pitch = "pitch" in params.dofs
        self.has_roll = "roll" in params.dofs
        self.m_s = params.m_s
        self.i_xx, self.i_yy, self.i_zz = params.i_roll, params.i_pitch, params.i_yaw
        #: W_i of each corner (N), shape (C,), for the unilateral tyre; None: linear
        self.static_loads: np.ndarray | None = (
            self.static_tyre_loads_N() if tyre == "unilateral" else None
        )

    # -- the static load of the unilateral tyre -----------------------------------------

    def elastic_forces(self, p: np.ndarray) -> np.ndarray:
        """Q of the linear springs (k_s1), anti-roll bars and tyres at displacement p, at
        rest on a flat road (N, N m, N m, then N per wheel), shape (D + C,)."""
        D = self.n_dofs
        d = self.J @ p[:D] - p[D:]
        f = -self.k_s1 * d
        for left, right, gain in self.bars:
            twist_force = gain * (d[left] - d[right])
            f[left] -= twist_force
            f[right] += twist_force
        return np.concatenate([self.J.T @ f, -f - self.k_f * p[D:]])

    def static_tyre_loads_N(self) -> np.ndarray:
        """W_i (N), shape (C,): what each tyre carries with the car at rest under gravity.

        The chassis and wheels under gravity (-m_s g on the heave, the centre of mass
        being on the joints; -m_u,i g on wheel i; g = 9.80665 m/s²) settle where the
        linear elastic forces balance it, K p = g_vec with K = -∂Q/∂p assembled here
        column by column from `elastic_forces`; the tyre then pushes up with
        W_i = -k_f z_u,i = (s_i + m_u,i) g. The loads sum to (m_s + Σ m_u,i) g.
        """
        n, D = self.n, self.n_dofs
        if "heave" not in self.params.dofs:
            raise ValueError("the static tyre loads need a heave dof")
        stiffness = np.column_stack([-self.elastic_forces(e) for e in np.eye(n)])
        g = quarter_car.G_N_M_PER_S2  # read at call time (a test scales it)
        weight = np.zeros(n)
        weight[self.params.dofs.index("heave")] = -self.m_s * g
        weight[D:] = -self.m_u * g
        p_static = np.linalg.solve(stiffness, weight)
        return -self.k_f * p_static[D:]

    # -- the inertial side --------------------------------------------------------------

    def mass_matrix(self, p: np.ndarray) -> np.ndarray:
        """M(p), shape (D + C, D + C): diag(m_s, I_yy cos²φ + I_zz sin²φ, I_xx, m_u,i)."""
        diagonal = [self.m_s]
        phi = float(p[2]) if self.has_roll else 0.0
        if self.has_pitch:
            diagonal.append(self.i_yy * math.cos(phi) ** 2 + self.i_zz * math.sin(phi) ** 2)
        if self.has_roll:
            diagonal.append(self.i_xx)
        return np.diag([*diagonal, *self.m_u])

    def bias_forces(self, p: np.ndarray, p_dot: np.ndarray) -> np.ndarray:
        """c(p, ṗ), shape (D + C,): the Coriolis and centrifugal terms, M p̈ + c = Q.

        Pitch 2 (I_zz - I_yy) sin φ cos φ φ̇ θ̇, roll -(I_zz - I_yy) sin φ cos φ θ̇², else 0.
        """
        c = np.zeros(self.n)
        if self.has_roll:
            phi, theta_dot, phi_dot = float(p[2]), float(p_dot[1]), float(p_dot[2])
            k = (self.i_zz - self.i_yy) * math.sin(phi) * math.cos(phi)
            c[1] = 2.0 * k * phi_dot * theta_dot
            c[2] = -k * theta_dot * theta_dot
        return c

    # -- the forces ---------------------------------------------------------------------

    def road_inputs(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(z_r, ż_r) under each corner at t, shape (C,) each (m, m/s)."""
        values = [road(t) for road in self._distinct]
        z_r = np.array([values[i][0] for i in self._road_index])
        z_r_dot = np.array([values[i][1] for i in self._road_index])
        return z_r, z_r_dot

    def deflections(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(d, ḋ) of each suspension (m, m/s), shape (C,) each."""
        D, n = self.n_dofs, self.n
        d = self.J @ x[:D] - x[D:n]
        d_dot = self.J @ x[n : n + D] - x[n + D :]
        return d, d_dot

    def damping(self, d_dot: np.ndarray) -> np.ndarray:
        """The damper coefficient chosen by the sign of ḋ (N s/m), shape (C,)."""
        return np.where(d_dot > 0.0, self.b_e, self.b_c)

    def tyre_margins_N(self, t: float, x: np.ndarray) -> np.ndarray:
        """W_i - F_i of each corner (N), shape (C,): the unilateral tyre's total contact
        force before the clip; negative while the wheel is in the air."""
        D, n = self.n_dofs, self.n
        if self.static_loads is None:
            raise ValueError("the linear tyre has no static load")
        z_r, z_r_dot = self.road_inputs(t)
        tyre = self.k_f * (x[D:n] - z_r) + self.b_f * (x[n + D :] - z_r_dot)
        return self.static_loads - tyre

    def generalized_forces(
        self,
        t: float,
        x: np.ndarray,
        u: np.ndarray,
        damping: np.ndarray | None = None,
        airborne: np.ndarray | None = None,
    ) -> np.ndarray:
        """Q(t, x), shape (D + C,) (N, N m, N m, then N per wheel; module docstring).

        ``u``: the applied actuator force of each corner (N), shape (C,). ``damping``: the
        damper coefficient of each corner (N s/m), shape (C,); None chooses it by sign.
        ``airborne``: with the unilateral tyre, which wheels pass W_i on (bool, shape
        (C,)); None chooses by sign (airborne where F_i > W_i). Ignored for the linear tyre.
        """
        D, n = self.n_dofs, self.n
        d, d_dot = self.deflections(x)
        b = self.damping(d_dot) if damping is None else damping
        f = u - (self.k_s1 * d + self.k_n1 * d * d * d + b * d_dot)
        for left, right, gain in self.bars:
            twist_force = gain * (d[left] - d[right])
            f[left] -= twist_force
            f[right] += twist_force
        sprung = f
        if self._has_disturbance:
            sprung = f + np.array([self.disturbance(t, float(r)) for r in d_dot])
        z_r, z_r_dot = self.road_inputs(t)
        if self.static_loads is None:
            q_wheel = -f - self.k_f * (x[D:n] - z_r) - self.b_f * (x[n + D :] - z_r_dot)
            return np.concatenate([self.J.T @ sprung, q_wheel])
        tyre = self.k_f * (x[D:n] - z_r) + self.b_f * (x[n + D :] - z_r_dot)
        if airborne is None:
            airborne = tyre > self.static_loads
        # off the road: the contact force W - F would be a pull; the tyre passes W on
        tyre = np.where(airborne, self.static_loads, tyre)
        return np.concatenate([self.J.T @ sprung, -f - tyre])

    # -- the equations of motion --------------------------------------------------------

    def accelerations(
        self,
        t: float,
        x: np.ndarray,
        u: np.ndarray,
        damping: np.ndarray | None = None,
        airborne: np.ndarray | None = None,
    ) -> np.ndarray:
        """p̈ = M(p)⁻¹ (Q - c(p, ṗ)), shape (D + C,), written out for the diagonal M."""
        n = self.n
        Q = self.generalized_forces(t, x, u, damping, airborne)
        acc = np.empty(n)
        acc[0] = Q[0] / self.m_s
        if self.has_roll:
            phi, theta_dot, phi_dot = x[2], x[n + 1], x[n + 2]
            s, c = math.sin(phi), math.cos(phi)
            k = (self.i_zz - self.i_yy) * s * c
            acc[1] = (Q[1] - 2.0 * k * phi_dot * theta_dot) / (
                self.i_yy * c * c + self.i_zz * s * s
            )
            acc[2] = (Q[2] + k * theta_dot * theta_dot) / self.i_xx
        elif self.has_pitch:
            acc[1] = Q[1] / self.i_yy
        acc[self.n_dofs :] = Q[self.n_dofs :] / self.m_u
        return acc

    def rhs(
        self,
        t: float,
        x: np.ndarray,
        u: np.ndarray,
        damping: np.ndarray | None = None,
        airborne: np.ndarray | None = None,
    ) -> np.ndarray:
        """ẋ = [ṗ, p̈], shape (2 (D + C),)."""
        return np.concatenate([x[self.n :], self.accelerations(t, x, u, damping, airborne)])


@dataclasses.dataclass(frozen=True)
class LaggedRoad(Road):
    """``road`` met ``lag_s`` later: z_r(t) = road(t - lag_s) (m, m/s); breakpoints shifted.

    The reference's own copy of the wheelbase delay (it does not use
    `qcar_mj.inputs.tracks.ShiftedRoad`), so that a slip there shows up as a difference.
    """

    road: Road
    lag_s: float

    type_name: ClassVar[str] = "lagged"

    def __call__(self, t_s: float) -> tuple[float, float]:
        return self.road(t_s - self.lag_s)

    def profile(self, t_s: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        return self.road.profile(np.asarray(t_s, dtype=float) - self.lag_s)

    @property
    def breakpoints_s(self) -> tuple[float, ...]:
        return tuple(b + self.lag_s for b in self.road.breakpoints_s)


def corner_road_inputs(
    left: Road,
    right: Road | None,
    speed_m_per_s: float | None,
    params: VehicleParams,
) -> tuple[Road, ...]:
    """The road under each corner, written out again for the reference.

    A corner left of the centre line (y > 0) or on it runs on ``left``, one right of it
    on ``right`` (``left`` if None); a corner Δx behind the front-most one meets its
    track Δx / V later, V = ``speed_m_per_s`` or the track's own ``speed_m_per_s``.

    Raises
    ------
    ValueError
        a trailing corner on a road whose speed is unknown.
    """
    x_front = max(c.x_m for c in params.corners)
    out: list[Road] = []
    for corner in params.corners:
        track = right if (corner.y_m < 0.0 and right is not None) else left
        behind = x_front - corner.x_m
        if behind == 0.0 or isinstance(track, FlatRoad):
            out.append(track)
            continue
        speed = speed_m_per_s
        if speed is None:
            speed = getattr(track, "speed_m_per_s", None)
        if speed is None:
            raise ValueError(f"corner '{corner.name}' trails the front axle: give the speed")
        out.append(LaggedRoad(track, behind / speed))
    return tuple(out)


def _side_of(
    system: MultibodySystem, t: float, x: np.ndarray, u: np.ndarray, corner: int, atol: float
) -> tuple[float, float]:
    """Damper coefficient and crossing direction of ``corner`` for a piece from (t, x)."""
    _, d_dot = system.deflections(x)
    rate = float(d_dot[corner])
    if abs(rate) <= KINK_PROBE_FACTOR * atol:  # at a kink: the sign of d'' decides
        damping = system.damping(d_dot)
        damping[corner] = 0.0
        acc = system.accelerations(t, x, u, damping)
        rate = float(system.J[corner] @ acc[: system.n_dofs] - acc[system.n_dofs + corner])
    if rate > 0.0:
        return float(system.b_e[corner]), -1.0
    return float(system.b_c[corner]), 1.0


def _tyre_side_of(
    system: MultibodySystem, t: float, x: np.ndarray, u: np.ndarray, corner: int
) -> tuple[bool, float]:
    """Airborne or not, and the margin's crossing direction, of ``corner``'s tyre for a
    piece from (t, x): by the sign of W - F, or just after t where it is 0 (within
    ``TYRE_MARGIN_ATOL_N``, at lift-off or touch-down: the state extrapolated along the
    rhs by ``TYRE_PROBE_S``)."""
    margin = float(system.tyre_margins_N(t, x)[corner])
    if abs(margin) <= TYRE_MARGIN_ATOL_N:
        ahead = x + TYRE_PROBE_S * system.rhs(t, x, u)
        margin = float(system.tyre_margins_N(t + TYRE_PROBE_S, ahead)[corner])
    return (True, 1.0) if margin < 0.0 else (False, -1.0)


def integrate_multibody(
    params: VehicleParams,
    roads: Sequence[Road],
    sample_times_s: np.ndarray,
    *,
    forces: Sequence[ForceSchedule] | None = None,
    disturbance: Disturbance | None = None,
    initial_state: Sequence[float] | None = None,
    rtol: float = REFERENCE_RTOL,
    atol: float = REFERENCE_ATOL,
    tyre: str | None = None,
) -> MultibodySolution:
    """Integrate the vehicle's equations of motion and sample them at ``sample_times_s``.

    Parameters
    ----------
    params
        the vehicle (any corners and dofs).
    roads
        the road under each corner, in corner order (e.g. the ``roads`` of
        `qcar_mj.inputs.tracks.corner_roads`).
    sample_times_s
        where to report the solution, increasing from 0, shape (n,).
    forces
        the applied actuator force of each corner (default none: passive).
    disturbance
        F_l at each corner (default none).
    initial_state
        x = [p, ṗ] at t = 0, shape (2 (D + C),) (default rest).
    rtol, atol
        solve_ivp tolerances.
    tyre
        ``"linear"`` or ``"unilateral"`` (module docstring), with the static loads
        W_i computed here; None takes ``params.tyre``.
    """
    system = MultibodySystem(params, roads, disturbance, tyre)
    C, D, n = system.n_corners, system.n_dofs, system.n
    samples = np.asarray(sample_times_s, dtype=float)
    end = float(samples[-1])
    if forces is None:
        forces = [ForceSchedule(np.array([0.0]), np.array([0.0]))] * C
    forces = tuple(forces)
    if len(forces) != C:
        raise ValueError(f"{C} corners need as many force schedules, got {len(forces)}")
    edges = {0.0, end}
    for schedule in forces:
        # Only where the level changes: a passive run's schedule is all zeros.
        levels = np.asarray(schedule.levels_N, dtype=float)
        changes = np.flatnonzero(np.diff(levels) != 0.0) + 1
        edges |= {float(s) for s in np.asarray(schedule.starts_s)[changes] if 0.0 < s < end}
    for road in system.roads:
        edges |= {float(b) for b in road.breakpoints_s if 0.0 < b < end}
    state = np.zeros(2 * n) if initial_state is None else np.asarray(initial_state, dtype=float)
    if state.shape != (2 * n,):
        raise ValueError(f"initial_state needs {2 * n} values, got {state.shape}")
    out = np.empty((len(samples), 2 * n))
    acc = np.empty((len(samples), n))
    n_pieces = n_kinks = 0
    escape_until = dict.fromkeys(system.kinked, -math.inf)
    #: the corners whose tyre is unilateral (all or none), and their stall escapes
    tyred = tuple(range(C)) if system.static_loads is not None else ()
    tyre_escape_until = dict.fromkeys(tyred, -math.inf)
    tyre_events: list[tuple[float, int]] = []

    def sample_forces(t: float) -> np.ndarray:
        return np.array([schedule.at(t) for schedule in forces])

    for a, b in itertools.pairwise(sorted(edges)):
        u = sample_forces(a)
        t0 = a
        while t0 < b:
            free = [i for i in system.kinked if escape_until[i] > t0]
            watched = [i for i in system.kinked if escape_until[i] <= t0]
            tyre_free = [i for i in tyred if tyre_escape_until[i] > t0]
            tyre_watched = [i for i in tyred if tyre_escape_until[i] <= t0]
            damping = system.b_e.copy()  # the symmetric corners: b_e == b_c
            events, directions = [], []
            for i in watched:
                damping[i], direction = _side_of(system, t0, state, u, i, atol)
                events.append(_rate_event(system, i, direction))
                directions.append(direction)
            airborne = None
            if tyred:
                airborne = np.zeros(C, dtype=bool)
                for i in tyre_watched:
                    airborne[i], direction = _tyre_side_of(system, t0, state, u, i)
                    events.append(_margin_event(system, i, direction))
                    directions.append(direction)
            t_end = min([b, *(escape_until[i] for i in free),
                         *(tyre_escape_until[i] for i in tyre_free)])  # fmt: skip
            if free or tyre_free:
                # A stalled corner's damper (tyre law) is chosen by sign, the others stay
                # frozen.
                fixed = damping.copy()
                free_mask = np.zeros(C, dtype=bool)
                free_mask[free] = True
                tyre_mask = np.zeros(C, dtype=bool)
                tyre_mask[tyre_free] = True

                def rhs(t, x, u=u, fixed=fixed, free_mask=free_mask, airborne=airborne,
                        tyre_mask=tyre_mask):  # fmt: skip
                    _, d_dot = system.deflections(x)
                    coefficients = np.where(free_mask, system.damping(d_dot), fixed)
                    if airborne is not None and tyre_mask.any():
                        by_sign = system.tyre_margins_N(t, x) < 0.0
                        airborne = np.where(tyre_mask, by_sign, airborne)
                    return system.rhs(t, x, u, coefficients, airborne)
            else:

                def rhs(t, x, u=u, damping=damping, airborne=airborne):
                    return system.rhs(t, x, u, damping, airborne)

            sol = solve_ivp(
                rhs, (t0, t_end), state, method="DOP853", rtol=rtol, atol=atol,
                dense_output=True, events=events or None,
            )  # fmt: skip
            if not sol.success:
                raise RuntimeError(f"reference integration failed at t = {t0}: {sol.message}")
            n_pieces += 1
            t1 = float(sol.t[-1]) if sol.status == 1 else t_end
            # the watched event that ended the piece, as (kind, corner)
            watches = [("damper", i) for i in watched] + [("tyre", i) for i in tyre_watched]
            fired = None
            if sol.status == 1:
                fired = next(w for w, times in zip(watches, sol.t_events, strict=True)
                             if len(times))  # fmt: skip
            if fired is not None and t1 - t0 <= STALL_S:
                # ḋ = 0 (or W - F = 0) and stays there (a corner at rest, or grazing): its
                # event fires at once. Step over a short stretch with its law chosen by
                # sign instead. (solve_ivp records only the terminating event, at t1.)
                _escape(fired, t0, escape_until, tyre_escape_until)
                continue
            missed = _first_missed_crossing(
                system, sol, t0, t1, watched, tyre_watched, directions, atol
            )
            if missed is not None and missed[0] - t0 <= STALL_S:
                _escape(watches[missed[1]], t0, escape_until, tyre_escape_until)  # as above
                continue
            if missed is not None:
                # ḋ (or W - F) crossed zero and back within one solver step, where
                # solve_ivp's sign test does not see it: the piece ends at the first such
                # crossing.
                t1 = missed[0]
                fired = watches[missed[1]]
            if fired is not None and fired[0] == "damper":
                n_kinks += 1
            elif fired is not None:
                tyre_events.append((t1, fired[1]))
            lo = np.searchsorted(samples, t0, side="left")
            hi = np.searchsorted(samples, t1, side="right" if t1 >= b else "left")
            if hi > lo:
                pts = samples[lo:hi]
                out[lo:hi] = sol.sol(pts).T
                for j, (ts, xs) in enumerate(zip(pts, out[lo:hi], strict=True)):
                    acc[lo + j] = system.accelerations(ts, xs, sample_forces(ts))
            state = sol.sol(t1) if missed is not None else sol.y[:, -1]
            t0 = t1
    J = system.J
    q, zu = out[:, :D], out[:, D:n]
    q_dot, zu_dot = out[:, n : n + D], out[:, n + D :]
    q_ddot, zu_ddot = acc[:, :D], acc[:, D:]
    return MultibodySolution(
        t=samples, dofs=params.dofs, corners=params.corner_names,
        q=q, q_dot=q_dot, q_ddot=q_ddot, zu=zu, zu_dot=zu_dot, zu_ddot=zu_ddot,
        zs=q @ J.T, zs_dot=q_dot @ J.T, zs_ddot=q_ddot @ J.T, n_pieces=n_pieces,
        n_kinks=n_kinks, tyre_events_s=tuple(t for t, _ in tyre_events),
        tyre_event_corners=tuple(params.corner_names[i] for _, i in tyre_events),
    )  # fmt: skip


def _escape(
    watch: tuple[str, int],
    t0: float,
    escape_until: dict[int, float],
    tyre_escape_until: dict[int, float],
) -> None:
    """Let the stalled damper or tyre ``watch`` = (kind, corner) choose its law by sign
    for ``STALL_ESCAPE_S`` from t0 (s)."""
    kind, corner = watch
    target = escape_until if kind == "damper" else tyre_escape_until
    target[corner] = t0 + STALL_ESCAPE_S


def _first_missed_crossing(
    system: MultibodySystem,
    sol,
    t0: float,
    t1: float,
    watched: Sequence[int],
    tyre_watched: Sequence[int],
    directions: Sequence[float],
    atol: float,
) -> tuple[float, int] | None:
    """The first crossing in (t0, t1) that the solver's event test missed, of a watched
    ḋ = 0 or (then) a watched tyre margin W - F = 0, as (time, position in the events
    ``watched`` + ``tyre_watched``), or None.

    solve_ivp tests the sign of an event only at its step ends, so a crossing of zero
    and back within one step (a graze, common on a rough road) goes unseen. The dense
    output is sampled at `SUBSTEP_SAMPLES` points per step; a sample beyond the noise
    level (``KINK_PROBE_FACTOR`` atol in m/s, ``TYRE_MARGIN_ATOL_N`` in N) on the other
    side of 0 than the piece assumes is bracketed by the last sample on the assumed side
    (or t0) and the root found by brentq on the dense output. If the value was never on
    the assumed side (a corner at rest whose side was chosen on noise), the time
    returned is t0: the caller treats it as a stall.
    """
    if not watched and not tyre_watched:
        return None
    steps = np.asarray(sol.t, dtype=float)
    fractions = np.arange(1, SUBSTEP_SAMPLES + 1) / SUBSTEP_SAMPLES
    points = (steps[:-1, None] + np.diff(steps)[:, None] * fractions).ravel()
    points = points[(points > t0) & (points < t1)]
    if points.size == 0:
        return None
    D, n = system.n_dofs, system.n
    rows = system.J[list(watched)]
    wheels = n + D + np.asarray(watched, dtype=int)
    tyres = np.asarray(tyre_watched, dtype=int)
    noise = np.array([KINK_PROBE_FACTOR * atol] * len(watched)
                     + [TYRE_MARGIN_ATOL_N] * len(tyre_watched))  # fmt: skip

    def values_at(t: np.ndarray | float) -> np.ndarray:
        """The watched functions at t, shape (len(watched) + len(tyre_watched),) for a
        scalar t, else with one column per time."""
        y = sol.sol(t)
        rates = rows @ y[n : n + D] - y[wheels]
        if not tyres.size:
            return rates
        roads = [system.roads[i].profile(t) for i in tyres]
        z_r = np.array([z for z, _ in roads])
        z_r_dot = np.array([z_dot for _, z_dot in roads])
        shape = (-1,) + (1,) * np.ndim(t)  # one row per tyre
        k_f, b_f, loads = (v[tyres].reshape(shape) for v in
                           (system.k_f, system.b_f, system.static_loads))  # fmt: skip
        margins = loads - (k_f * (y[D + tyres] - z_r) + b_f * (y[n + D + tyres] - z_r_dot))
        return np.concatenate([rates, margins], axis=0)

    # direction -1: the piece assumes the value > 0 (b_e; in contact) and ends where it
    # falls through 0.
    assumed = -np.asarray(directions, dtype=float)
    signed = assumed[:, None] * values_at(points)
    wrong = signed < -noise[:, None]
    if not wrong.any():
        return None
    first = np.argmax(wrong, axis=1)
    t_bad, j = min((points[k], j) for j, k in enumerate(first) if wrong[j, k])
    k = int(np.searchsorted(points, t_bad))
    right_side = np.flatnonzero(signed[j, :k] > 0.0)
    if right_side.size:
        t_good = float(points[right_side[-1]])
    elif assumed[j] * values_at(t0)[j] > 0.0:
        t_good = t0
    else:
        return t0, j

    def value(t: float) -> float:
        return float(values_at(t)[j])

    return float(brentq(value, t_good, float(t_bad), xtol=4 * np.finfo(float).eps)), j


def _margin_event(system: MultibodySystem, corner: int, direction: float):
    """The terminal solve_ivp event W - F = 0 of ``corner``'s tyre, crossed in
    ``direction`` (-1: lift-off, +1: touch-down)."""

    def margin(t: float, x: np.ndarray) -> float:
        return float(system.tyre_margins_N(t, x)[corner])

    margin.terminal = True
    margin.direction = direction
    return margin


def _rate_event(system: MultibodySystem, corner: int, direction: float):
    """The terminal solve_ivp event ḋ_corner = 0, crossed in ``direction``."""
    row, D, n = system.J[corner], system.n_dofs, system.n

    def rate(t: float, x: np.ndarray) -> float:
        return float(row @ x[n : n + D]) - float(x[n + D + corner])

    rate.terminal = True
    rate.direction = direction
    return rate


def replay_multibody(
    trajectory_t_s: np.ndarray,
    commands_N: np.ndarray,
    params: VehicleParams,
    roads: Sequence[Road],
    *,
    delays: Sequence[DelayProfile] | DelayProfile | None = None,
    disturbance: Disturbance | None = None,
    **kwargs: float,
) -> MultibodySolution:
    """Open-loop replay of a run: each corner's commands, shape (n, C), through its delay.

    ``commands_N[:, i]`` (the run's ``u_limited``) is held between the instants
    ``trajectory_t_s`` and applied at corner i through ``delays[i]`` (one profile for every
    corner is accepted too). The jump instants are computed here from the commands and
    the profiles, not taken from the MuJoCo run.
    """
    t = np.asarray(trajectory_t_s, dtype=float)
    commands = np.asarray(commands_N, dtype=float).reshape(len(t), -1)
    C = params.n_corners
    if commands.shape[1] != C:
        raise ValueError(f"{C} corners need {C} command columns, got {commands.shape[1]}")
    if delays is None:
        delays = NoDelay()
    if isinstance(delays, DelayProfile):
        delays = (delays,) * C
    delays = tuple(delays)
    if len(delays) != C:
        raise ValueError(f"{C} corners need as many delay profiles, got {len(delays)}")
    schedules = [
        applied_force_schedule(t, commands[:, i], delays[i], float(t[-1])) for i in range(C)
    ]
    return integrate_multibody(
        params, roads, t, forces=schedules, disturbance=disturbance, **kwargs
    )

"""The multibody reference: its hand derivation against MuJoCo's joint chain and against
sympy.physics.mechanics, its reduction to eq. (2), and its own decoupling properties.

Reading MuJoCo's mass matrix here is a test of the derivation; the reference module itself
never does.
"""

import dataclasses

import mujoco
import numpy as np
import pytest
import sympy as sp
from sympy.physics import mechanics as me

from qcar_mj.inputs.roads import BumpRoad, FlatRoad, Road
from qcar_mj.inputs.tracks import Tracks, corner_roads
from qcar_mj.reference import quarter_car
from qcar_mj.reference.cases import default_cases
from qcar_mj.reference.multibody import (
    MultibodySystem,
    corner_road_inputs,
    integrate_multibody,
    replay_multibody,
)
from qcar_mj.vehicle.description import half_car_of, load_description
from qcar_mj.vehicle.model import build_vehicle
from qcar_mj.vehicle.params import AntiRollBar, CornerParams, QuarterCarParams, VehicleParams

#: Agreement of two evaluations of the same closed-form expressions (mass matrix, bias
#: forces, right-hand side): rounding of a few dozen operations, relative.
ROUNDING_RTOL = 1e-10
#: The multibody and the quarter-car references on a one-corner, heave-only car: the same
#: equations by DOP853 at rtol 1e-12, differing in rounding and in where pieces end (the
#: quarter-car reference also watches the kink of a symmetric damper) (m).
QUARTER_CAR_AGREEMENT_M = 1e-12
#: Two references of decoupled or reduced systems: each at rtol 1e-12 on a solution of
#: ~0.1 m, they differ by rounding and where their pieces end, about 2e-13 m (m).
REDUCTION_AGREEMENT_M = 1e-12
#: The angle-dependent terms must change case (h) by more than this factor times the
#: validation tolerance (1e-6 m), so that MuJoCo's agreement within it checks them
#: (they change it by about 7e-5 m: its roll reaches 0.07 rad, i_yaw - i_pitch = 330.5).
VALIDATION_TOLERANCE_M = 1e-6
ANGLE_TERMS_FACTOR = 10

RNG_SEED = 20260
N_STATES = 5


class ConstantRoad(Road):
    """z_r, ż_r held constant (m, m/s): a road input at one instant."""

    type_name = "constant"

    def __init__(self, z_m: float, z_dot_m_per_s: float) -> None:
        self.z, self.z_dot = z_m, z_dot_m_per_s

    def __call__(self, t_s):
        return self.z, self.z_dot

    def profile(self, t_s):
        t = np.asarray(t_s, dtype=float)
        return np.full_like(t, self.z), np.full_like(t, self.z_dot)


@dataclasses.dataclass(frozen=True)
class LinearDisturbance:
    """F_l = offset + slope ḋ (N): a disturbance that depends on the corner's rate."""

    offset_N: float
    slope_N_s_per_m: float

    def __call__(self, t_s: float, rate: float) -> float:
        return self.offset_N + self.slope_N_s_per_m * rate

    def describe(self) -> dict:
        return {"type": "linear"}


def _random_vehicle(rng, dofs=("heave", "pitch", "roll")) -> VehicleParams:
    """A vehicle with random (physical) inertias, geometry and force laws."""
    signs = {"fl": (1, 1), "fr": (1, -1), "rl": (-1, 1), "rr": (-1, -1)}
    if len(dofs) == 2:
        signs = {"f": (1, 0), "r": (-1, 0)}
    if len(dofs) == 1:
        signs = {"c": (0, 0)}
    corners = tuple(
        CornerParams(
            name, x_m=sx * rng.uniform(0.9, 1.4), y_m=sy * rng.uniform(0.5, 0.8),
            m_u=rng.uniform(25, 60), k_s1=rng.uniform(2e4, 6e4), k_n1=rng.uniform(0, 5e6),
            b_e=rng.uniform(1000, 3000), b_c=rng.uniform(1000, 3000),
            k_f=rng.uniform(1.5e5, 3e5), b_f=rng.uniform(0, 500),
        )
        for name, (sx, sy) in signs.items()
    )  # fmt: skip
    bars = ()
    if "roll" in dofs:
        bars = (
            AntiRollBar("f", "fl", "fr", rng.uniform(1e4, 3e4)),
            AntiRollBar("r", "rl", "rr", rng.uniform(1e4, 3e4)),
        )
    i_pitch, i_roll = rng.uniform(800, 1000), rng.uniform(300, 500)
    return VehicleParams(
        m_s=rng.uniform(900, 1300), corners=corners, dofs=dofs, i_pitch=i_pitch,
        i_roll=i_roll, i_yaw=i_pitch + rng.uniform(0.5, 1.0) * i_roll,  # a physical body
        anti_roll_bars=bars,
    )  # fmt: skip


def _random_state(rng, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Positions (angles up to 0.6 rad) and velocities of n coordinates."""
    return rng.uniform(-0.6, 0.6, n), rng.uniform(-2.0, 2.0, n)


def _mujoco_order(vehicle) -> list[int]:
    """MuJoCo's dof address of each reference coordinate [chassis dofs, wheels]."""
    return [*vehicle.chassis_dof_adr, *(c.wheel_dof_adr for c in vehicle.corners)]


@pytest.mark.parametrize("dofs", [("heave", "pitch", "roll"), ("heave", "pitch"), ("heave",)])
def test_hand_mass_matrix_bias_and_lever_arms_are_mujocos_joint_chain(dofs):
    rng = np.random.default_rng(RNG_SEED)
    params = _random_vehicle(rng, dofs)
    description = load_description({3: "full_car", 2: "half_car", 1: "quarter_car"}[len(dofs)])
    vehicle = build_vehicle(description, params)
    model, data = vehicle.model, mujoco.MjData(vehicle.model)
    system = MultibodySystem(params, [FlatRoad()] * params.n_corners)
    order = _mujoco_order(vehicle)
    D = len(dofs)
    pitch_inertias = []
    for _ in range(N_STATES):
        p, p_dot = _random_state(rng, system.n)
        data.qpos[[vehicle.chassis_qpos_adr[i] for i in range(D)]] = p[:D]
        data.qpos[[c.wheel_qpos_adr for c in vehicle.corners]] = p[D:]
        data.qvel[order] = p_dot
        mujoco.mj_forward(model, data)  # no callbacks: qfrc_bias holds only C(q, q') q'
        full = np.zeros((model.nv, model.nv))
        mujoco.mj_fullM(model, data, full)
        M_mujoco = full[np.ix_(order, order)]
        M_hand = system.mass_matrix(p)
        np.testing.assert_allclose(M_hand, M_mujoco, rtol=ROUNDING_RTOL, atol=1e-9)
        bias = data.qfrc_bias[order]
        scale = np.max(np.abs(bias)) + 1.0
        np.testing.assert_allclose(system.bias_forces(p, p_dot), bias, atol=ROUNDING_RTOL * scale)
        # The suspension tendons' lengths are the hand deflections d_i = J_i q - z_u,i.
        x = np.concatenate([p, p_dot])
        d, d_dot = system.deflections(x)
        np.testing.assert_allclose([data.ten_length[c.tendon_id] for c in vehicle.corners], d,
                                   rtol=ROUNDING_RTOL, atol=1e-12)  # fmt: skip
        np.testing.assert_allclose([data.ten_velocity[c.tendon_id] for c in vehicle.corners],
                                   d_dot, rtol=ROUNDING_RTOL, atol=1e-12)  # fmt: skip
        if len(dofs) > 1:
            pitch_inertias.append(M_hand[1, 1])
    if "roll" in dofs:
        # Not a vacuous check: the rolled body's pitch inertia moves well away from i_pitch,
        # and the bias forces are not zero.
        assert np.ptp(pitch_inertias) > 0.01 * params.i_pitch
        assert np.max(np.abs(bias)) > 1.0
    else:
        assert np.all(system.bias_forces(p, p_dot) == 0.0)


def _sympy_accelerations(params: VehicleParams, road: tuple[float, float], u, disturbance):
    """q'' of the vehicle by sympy.physics.mechanics (Lagrange), as a numeric function of
    x = [q, q'], with the damper coefficient chosen by the sign of each ḋ (Piecewise).

    The springs, the tyres and the anti-roll bars enter as potential energy, so sympy
    differentiates them into generalised forces; the dampers, the actuator force and the
    disturbance act along N.z at the strut top, a point whose height is the tendon's
    z - x θ + y φ, and on the wheel.
    """
    t = me.dynamicsymbols._t
    names = {"heave": "z", "pitch": "theta", "roll": "phi"}
    chassis = [me.dynamicsymbols(names[d]) for d in params.dofs]
    coordinate = dict(zip(params.dofs, chassis, strict=True))
    wheels = [me.dynamicsymbols(f"z_u{i}") for i in range(params.n_corners)]
    q = [*chassis, *wheels]
    N = me.ReferenceFrame("N")
    origin = me.Point("O")
    origin.set_vel(N, 0)
    frame = N
    if "pitch" in params.dofs:  # the pitch hinge about y, then roll about the pitched x
        frame = frame.orientnew("P", "Axis", [coordinate["pitch"], frame.y])
    if "roll" in params.dofs:
        frame = frame.orientnew("B", "Axis", [coordinate["roll"], frame.x])
    centre = origin.locatenew("G", coordinate["heave"] * N.z)
    centre.set_vel(N, centre.pos_from(origin).dt(N))
    inertia = me.inertia(frame, params.i_roll, params.i_pitch, params.i_yaw)
    body = me.RigidBody("chassis", centre, frame, params.m_s, (inertia, centre))
    theta = coordinate.get("pitch", sp.S.Zero)
    phi = coordinate.get("roll", sp.S.Zero)
    particles, forcelist, deflections = [], [], []
    potential = sp.S.Zero
    for i, c in enumerate(params.corners):
        wheel = origin.locatenew(f"W{i}", wheels[i] * N.z)
        wheel.set_vel(N, wheel.pos_from(origin).dt(N))
        particles.append(me.Particle(f"wheel{i}", wheel, c.m_u))
        height = coordinate["heave"] - c.x_m * theta + c.y_m * phi
        strut = origin.locatenew(f"S{i}", height * N.z)
        strut.set_vel(N, strut.pos_from(origin).dt(N))
        d = height - wheels[i]
        d_dot = sp.diff(d, t)
        deflections.append(d)
        potential += c.k_s1 * d**2 / 2 + c.k_n1 * d**4 / 4 + c.k_f * (wheels[i] - road[0]) ** 2 / 2
        damper = sp.Piecewise((c.b_e * d_dot, d_dot > 0), (c.b_c * d_dot, True))
        pair = -damper + u[i]  # on the strut, and its opposite on the wheel
        sprung = pair + disturbance.offset_N + disturbance.slope_N_s_per_m * d_dot
        tyre_damper = -c.b_f * (sp.diff(wheels[i], t) - road[1])
        forcelist += [(strut, sprung * N.z), (wheel, (-pair + tyre_damper) * N.z)]
    for bar in params.anti_roll_bars:
        left = params.corner_names.index(bar.left)
        right = params.corner_names.index(bar.right)
        track = params.corners[left].y_m - params.corners[right].y_m
        potential += bar.k_N_m_per_rad * ((deflections[left] - deflections[right]) / track) ** 2 / 2
    lagrangian = me.Lagrangian(N, body, *particles) - potential
    method = me.LagrangesMethod(lagrangian, q, forcelist=forcelist, frame=N)
    method.form_lagranges_equations()
    q_dot = [sp.diff(x, t) for x in q]
    symbols = sp.symbols(f"x0:{2 * len(q)}")
    # velocities first: substituting q first would turn q' into d(symbol)/dt = 0
    values = dict(zip([*q_dot, *q], [*symbols[len(q) :], *symbols[: len(q)]], strict=True))
    mass = sp.lambdify(symbols, method.mass_matrix.subs(values), "numpy")
    forcing = sp.lambdify(symbols, method.forcing.subs(values), "numpy")

    def accelerations(x: np.ndarray) -> np.ndarray:
        return np.linalg.solve(np.array(mass(*x), float), np.array(forcing(*x), float).ravel())

    return accelerations


@pytest.mark.parametrize("dofs", [("heave", "pitch", "roll"), ("heave", "pitch"), ("heave",)])
def test_sympy_mechanics_derives_the_same_equations(dofs):
    rng = np.random.default_rng(RNG_SEED + 1)
    params = _random_vehicle(rng, dofs)
    road = (rng.uniform(-0.05, 0.05), rng.uniform(-0.5, 0.5))
    u = rng.uniform(-1000, 1000, params.n_corners)
    disturbance = LinearDisturbance(offset_N=rng.uniform(-200, 200), slope_N_s_per_m=150.0)
    sympy_acc = _sympy_accelerations(params, road, u, disturbance)
    system = MultibodySystem(params, [ConstantRoad(*road)] * params.n_corners, disturbance)
    for _ in range(N_STATES):
        p, p_dot = _random_state(rng, system.n)
        x = np.concatenate([p, p_dot])
        hand = system.accelerations(0.0, x, u)
        expected = sympy_acc(x)
        np.testing.assert_allclose(hand, expected, rtol=ROUNDING_RTOL,
                                   atol=ROUNDING_RTOL * np.max(np.abs(expected)))  # fmt: skip
        assert np.max(np.abs(expected)) > 1.0  # the forces are not all negligible


def test_one_corner_heave_only_is_exactly_eq_2():
    for case in default_cases()[:6]:
        t = np.linspace(0.0, case.duration_s, 501)
        vehicle = case.params.vehicle()
        if case.force is not None:
            commands = np.array([case.force(s) for s in t])
            a = quarter_car.replay(t, commands, case.params, case.road, delay=case.delay)
            b = replay_multibody(t, commands[:, None], vehicle, [case.road], delays=case.delay)
        else:
            a = quarter_car.integrate_reference(case.params, case.road, t)
            b = integrate_multibody(vehicle, [case.road], t)
        for name in ("zs", "zu"):
            difference = np.max(np.abs(getattr(a, name) - getattr(b, name)[:, 0]))
            assert difference <= QUARTER_CAR_AGREEMENT_M, (case.name, name, difference)
        assert np.max(np.abs(b.zs)) > 1e-3  # the car moves


def test_a_dynamic_index_one_half_car_is_two_quarter_cars_in_the_reference():
    half = load_description("half_car").params
    front, rear = half.corners
    wheelbase = front.x_m - rear.x_m
    index_one = half.m_s * front.x_m * -rear.x_m
    params = half.replace(i_pitch=index_one, i_yaw=index_one + half.i_roll)
    bump = BumpRoad()
    roads = corner_road_inputs(bump, None, None, params)
    t = np.linspace(0.0, 2.0, 501)
    ref = integrate_multibody(params, roads, t)
    shares = (params.m_s * -rear.x_m / wheelbase, params.m_s * front.x_m / wheelbase)
    for i, (corner, share) in enumerate(zip(params.corners, shares, strict=True)):
        quarter = QuarterCarParams(m_s=share, **corner.coefficients())
        alone = quarter_car.integrate_reference(quarter, roads[i], t)
        assert np.max(np.abs(ref.zs[:, i] - alone.zs)) <= REDUCTION_AGREEMENT_M
        assert np.max(np.abs(ref.zu[:, i] - alone.zu)) <= REDUCTION_AGREEMENT_M
    # ... and with the bundled pitch inertia the corners are coupled, far beyond that.
    coupled = integrate_multibody(half, roads, t)
    assert np.max(np.abs(coupled.zs - ref.zs)) > 1e4 * REDUCTION_AGREEMENT_M


def test_a_symmetric_full_car_is_its_half_car_in_the_reference():
    description = load_description("full_car")
    full = description.params  # anti-roll bars of zero stiffness
    half = half_car_of(description).params
    bump = BumpRoad()
    t = np.linspace(0.0, 2.0, 501)
    ref_full = integrate_multibody(full, corner_road_inputs(bump, None, None, full), t)
    ref_half = integrate_multibody(half, corner_road_inputs(bump, None, None, half), t)
    axle = [0, 0, 1, 1]  # fl, fr -> f; rl, rr -> r
    assert np.max(np.abs(ref_full.zs - ref_half.zs[:, axle])) <= REDUCTION_AGREEMENT_M
    assert np.max(np.abs(ref_full.zu - ref_half.zu[:, axle])) <= REDUCTION_AGREEMENT_M
    assert np.max(np.abs(ref_full.q[:, :2] - ref_half.q)) <= REDUCTION_AGREEMENT_M
    assert np.max(np.abs(ref_full.q[:, 2])) <= REDUCTION_AGREEMENT_M  # no roll


def test_the_angle_dependent_terms_matter_in_case_h():
    case = next(c for c in default_cases() if c.name.startswith("h_"))
    roads = corner_road_inputs(case.road.left, case.road.right, None, case.params)
    t = np.linspace(0.0, case.duration_s, 501)
    with_terms = integrate_multibody(case.params, roads, t)
    # i_yaw = i_pitch removes all three terms (each is proportional to i_yaw - i_pitch).
    without = integrate_multibody(case.params.replace(i_yaw=case.params.i_pitch), roads, t)
    assert np.max(np.abs(with_terms.q[:, 2])) > 0.01  # it rolls
    assert np.max(np.abs(with_terms.zs - without.zs)) > ANGLE_TERMS_FACTOR * VALIDATION_TOLERANCE_M


def test_the_reference_maps_the_tracks_to_the_corners_as_the_simulation_does():
    full = load_description("full_car").params
    bump = BumpRoad()
    tracks = Tracks(bump, BumpRoad(height_m=0.05, start_s=0.3))
    mine = corner_road_inputs(tracks.left, tracks.right, None, full)
    theirs = corner_roads(tracks, full.corners).roads
    t = np.linspace(-0.5, 2.0, 2001)
    for a, b in zip(mine, theirs, strict=True):
        np.testing.assert_array_equal(np.array(a.profile(t)), np.array(b.profile(t)))
        assert a.breakpoints_s == pytest.approx(b.breakpoints_s, abs=1e-15)
    lags = [getattr(r, "lag_s", 0.0) for r in mine]
    wheelbase = full.corners[0].x_m - full.corners[2].x_m
    lag = wheelbase / bump.speed_m_per_s
    assert lags == pytest.approx([0.0, 0.0, lag, lag])
    with pytest.raises(ValueError, match="trails the front axle"):
        corner_road_inputs(ConstantRoad(0.0, 0.0), None, None, full)

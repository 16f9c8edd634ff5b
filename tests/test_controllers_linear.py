"""Tests of the linear baselines: linear model, H∞ (γ-iteration), LQR, delay margin."""

import json
import math

import numpy as np
import pytest
from scipy.linalg import solve_continuous_are
from scipy.optimize import minimize_scalar
from scipy.signal import tf2ss

from qcar_mj.controllers import Measurement
from qcar_mj.controllers.delay_margin import (
    delay_margin,
    delayed_closed_loop_poles,
    loop_transfer,
    loop_transfer_matrix,
    pade_delay,
    resolvents,
)
from qcar_mj.controllers.hinf import (
    HInfinityController,
    design_hinf,
    hinf_norm,
    solve_hinf_riccati,
)
from qcar_mj.controllers.linear_model import (
    GAIN_UNITS,
    STANDARD_GRAVITY_M_PER_S2,
    STATE_NAMES,
    DesignLimits,
    linear_quarter_car,
    linear_vehicle,
    normalised_outputs,
    state_vector,
    static_sprung_loads_N,
)
from qcar_mj.controllers.lqr import LQRController, design_lqr
from qcar_mj.inputs.delay import NoDelay
from qcar_mj.inputs.delay_queue import ActuatorQueues, DelayedActuator
from qcar_mj.vehicle.params import QuarterCarParams

PARAMS = QuarterCarParams()
OTHER = QuarterCarParams(m_s=450.0, m_u=45.0, k_s1=20_000.0, b_e=1800.0, b_c=1400.0)


@pytest.fixture(scope="module")
def hinf_design():
    return design_hinf(PARAMS)


# ---------------------------------------------------------------- linear model
@pytest.mark.parametrize("params", [PARAMS, OTHER])
def test_linear_model_matches_the_force_laws(params):
    """A x + B_u u + B_w w against eq. (1) with the linearised parameters, random points."""
    model = linear_quarter_car(params)
    p = params.linearised()
    rng = np.random.default_rng(3)
    for _ in range(20):
        zs, zu, zr = rng.uniform(-0.1, 0.1, 3)
        zs_dot, zu_dot, zr_dot = rng.uniform(-1.0, 1.0, 3)
        u = rng.uniform(-2000.0, 2000.0)
        d, d_dot = zs - zu, zs_dot - zu_dot
        # eq. (1) written out (the linearised parameters: no cubic term, b_e = b_c)
        susp = p.k_s1 * d + p.k_n1 * d**3 + (p.b_e if d_dot > 0 else p.b_c) * d_dot
        tyre = p.k_f * (zu - zr) + p.b_f * (zu_dot - zr_dot)
        zs_ddot = (-susp + u) / p.m_s
        zu_ddot = (susp - tyre - u) / p.m_u
        x = state_vector(zs, zs_dot, zu, zu_dot, zr)
        x_dot = model.A @ x + model.B_u[:, 0] * u + model.B_w[:, 0] * zr_dot
        expected = [zs_dot - zu_dot, zu_dot - zr_dot, zs_ddot, zu_ddot]
        np.testing.assert_allclose(x_dot, expected, rtol=1e-12, atol=1e-9)
        y = model.C @ x + model.D[:, 0] * u
        np.testing.assert_allclose(y, [zs_ddot, zs - zu, zu - zr], rtol=1e-12, atol=1e-9)


def test_linearisation_drops_cubic_and_averages_damping():
    model = linear_quarter_car(PARAMS)
    (corner,) = model.params.corners
    assert corner.k_n1 == 0.0
    assert corner.b_e == corner.b_c == 0.5 * (PARAMS.b_e + PARAMS.b_c)
    assert np.all(model.poles.real < 0.0)  # the passive car is stable


def test_normalised_outputs_divide_by_the_limits():
    model = linear_quarter_car(PARAMS)
    limits = DesignLimits(acceleration_m_per_s2=2.0, travel_m=0.08, force_N=1000.0)
    C_e, D_e = normalised_outputs(model, limits)
    tyre_limit = (PARAMS.m_s + PARAMS.m_u) * STANDARD_GRAVITY_M_PER_S2 / PARAMS.k_f
    np.testing.assert_allclose(C_e[0], model.C[0] / 2.0)
    np.testing.assert_allclose(C_e[1], [1 / 0.08, 0, 0, 0])
    np.testing.assert_allclose(C_e[2], [0, 1 / tyre_limit, 0, 0])
    np.testing.assert_allclose(C_e[3], 0.0)
    np.testing.assert_allclose(D_e[:, 0], [1 / (2.0 * PARAMS.m_s), 0, 0, 1e-3])


# ---------------------------------------------------------------- H∞
def _sigma_max(A, B, C, w):
    return np.linalg.norm(C @ np.linalg.solve(1j * w * np.eye(len(A)) - A, B), 2)


def _swept_norm(A, B, C):
    """Largest singular value over a dense log grid, refined around the peak."""
    grid = np.logspace(-2, 4, 6000)
    values = [_sigma_max(A, B, C, w) for w in grid]
    i = int(np.argmax(values))
    lo, hi = np.log(grid[max(i - 1, 0)]), np.log(grid[min(i + 1, len(grid) - 1)])
    res = minimize_scalar(
        lambda lw: -_sigma_max(A, B, C, np.exp(lw)), bounds=(lo, hi), method="bounded",
        options={"xatol": 1e-10},
    )  # fmt: skip
    return max(values[i], -res.fun, _sigma_max(A, B, C, 0.0))


def _closed_loop(params, K, limits=None):
    model = linear_quarter_car(params)
    C_e, D_e = normalised_outputs(model, limits or DesignLimits())
    k = K.reshape(1, -1)
    return model, model.A + model.B_u @ k, model.B_w, C_e + D_e @ k


def test_hinf_gain_stabilises_the_linear_plant(hinf_design):
    _, A_cl, _, _ = _closed_loop(PARAMS, hinf_design.K)
    eig = np.linalg.eigvals(A_cl)
    assert np.all(eig.real < 0.0)
    np.testing.assert_allclose(np.sort_complex(eig), np.sort_complex(hinf_design.closed_loop_poles))


def test_hinf_norm_by_frequency_sweep_is_below_gamma_and_close(hinf_design):
    _, A_cl, B_cl, C_cl = _closed_loop(PARAMS, hinf_design.K)
    swept = _swept_norm(A_cl, B_cl, C_cl)
    assert swept <= hinf_design.gamma_design
    assert swept >= hinf_design.gamma_optimal * (1.0 - 1e-5)  # no K beats γ_opt
    assert swept == pytest.approx(hinf_design.gamma_design, rel=0.05)
    assert swept == pytest.approx(hinf_design.gamma_achieved, rel=1e-5)


def test_gamma_iteration_brackets_the_optimum(hinf_design):
    model = linear_quarter_car(PARAMS)
    C_e, D_e = normalised_outputs(model, DesignLimits())
    args = (model.A, model.B_u, model.B_w, C_e, D_e)
    assert hinf_design.gamma_design == pytest.approx(1.05 * hinf_design.gamma_optimal)
    assert solve_hinf_riccati(*args, hinf_design.gamma_optimal * 1.001).admissible
    assert not solve_hinf_riccati(*args, hinf_design.gamma_optimal * 0.999).admissible


def test_hinf_riccati_residual_and_gain_formula(hinf_design):
    model = linear_quarter_car(PARAMS)
    C, D = normalised_outputs(model, DesignLimits())
    A, Bu, Bw, X, g = model.A, model.B_u, model.B_w, hinf_design.X, hinf_design.gamma_design
    R, S = D.T @ D, C.T @ D
    # General form: A'X + XA + C'C - (XB_u + S) R^-1 (B_u'X + S') + γ^-2 X B_w B_w' X = 0
    residual = (
        A.T @ X + X @ A + C.T @ C
        - (X @ Bu + S) @ np.linalg.solve(R, Bu.T @ X + S.T)
        + X @ Bw @ Bw.T @ X / g**2
    )  # fmt: skip
    assert np.abs(residual).max() <= 1e-9 * np.abs(X).max() * np.abs(A).max()
    np.testing.assert_allclose(hinf_design.K, -np.linalg.solve(R, Bu.T @ X + S.T), rtol=1e-12)
    assert np.all(np.linalg.eigvalsh(X) >= -1e-9 * np.abs(X).max())


def test_hinf_norm_routine_against_a_known_system():
    """G(s) = 1/(s^2 + 2ζs + 1): peak 1/(2ζ sqrt(1-ζ^2)) for ζ < 1/√2."""
    zeta = 0.1
    A = np.array([[0.0, 1.0], [-1.0, -2.0 * zeta]])
    B = np.array([[0.0], [1.0]])
    C = np.array([[1.0, 0.0]])
    assert hinf_norm(A, B, C) == pytest.approx(1.0 / (2 * zeta * math.sqrt(1 - zeta**2)), rel=1e-7)


def test_hinf_design_depends_on_the_nominal_model(hinf_design):
    other = design_hinf(OTHER)
    assert not np.allclose(other.K, hinf_design.K)
    _, A_cl, _, _ = _closed_loop(OTHER, other.K)
    assert np.all(np.linalg.eigvals(A_cl).real < 0.0)


def test_hinf_controller_law_and_from_gain(hinf_design):
    K = np.array([1000.0, -2000.0, -300.0, 40.0])
    c = HInfinityController.from_gain(K, PARAMS)
    m = Measurement.quarter_car(0.0, zs=0.02, zs_dot=0.5, zu=0.01, zu_dot=-0.2, zr=0.03, zr_dot=9.0)
    # 1000 * 0.01 - 2000 * (-0.02) - 300 * 0.5 + 40 * (-0.2) = 10 + 40 - 150 - 8
    assert c(m, ActuatorQueues([DelayedActuator(NoDelay())])) == pytest.approx(-108.0, abs=1e-12)
    assert c.describe()["design"] == "gain given directly"
    margin = c.delay_margin()
    assert margin is not None
    designed = HInfinityController(PARAMS)
    np.testing.assert_allclose(designed.K, hinf_design.K)
    assert designed.describe()["design"]["gamma_optimal"] == hinf_design.gamma_optimal
    with pytest.raises(ValueError):
        HInfinityController.from_gain([1.0, 2.0, 3.0])


# ---------------------------------------------------------------- delay margin
def test_delay_margin_pade_stable_below_unstable_above(hinf_design):
    model = linear_quarter_car(PARAMS)
    margin = hinf_design.delay_margin
    tau = margin.delay_s
    assert margin.stable_without_delay and 0.0 < tau < math.inf
    w_c = margin.critical_rad_s
    assert abs(loop_transfer(model.A, model.B_u, hinf_design.K, w_c)[0]) == pytest.approx(1.0)
    below = delayed_closed_loop_poles(model.A, model.B_u, hinf_design.K, 0.97 * tau, order=8)
    above = delayed_closed_loop_poles(model.A, model.B_u, hinf_design.K, 1.03 * tau, order=8)
    assert np.all(below.real < 0.0)
    assert np.any(above.real > 0.0)
    # At the margin a pair sits on the imaginary axis at ω_c.
    at = delayed_closed_loop_poles(model.A, model.B_u, hinf_design.K, tau, order=10)
    j = np.argmin(np.abs(at.real))
    assert abs(at[j].real) < 1e-3 * w_c and abs(abs(at[j].imag) - w_c) < 1e-3 * w_c


def test_delay_margin_of_a_first_order_loop():
    """ẋ = -x + u, u = -k x: L = k/(s+1), ω_c = sqrt(k^2-1), PM = π - atan(ω_c)."""
    k = 3.0
    margin = delay_margin(np.array([[-1.0]]), np.array([[1.0]]), np.array([-k]))
    w_c = math.sqrt(k * k - 1.0)
    assert margin.crossovers_rad_s == pytest.approx((w_c,))
    assert margin.delay_s == pytest.approx((math.pi - math.atan(w_c)) / w_c, rel=1e-9)
    small = delay_margin(np.array([[-1.0]]), np.array([[1.0]]), np.array([-0.5]))
    assert small.delay_s == math.inf and small.crossovers_rad_s == ()


def test_mimo_delay_margin_of_coupled_first_order_loops():
    """ẋ = -x + B u, u = K x with -K B = V diag(3, 2) V^-1 (coupled, non-normal): the
    eigenvalues of L(s) are 3/(s+1) and 2/(s+1), so the crossovers are sqrt(8), sqrt(3)
    and the margin is the smaller of the two first-order margins; Padé agrees."""
    V = np.array([[1.0, 0.7], [-0.4, 1.0]])
    KB = -V @ np.diag([3.0, 2.0]) @ np.linalg.inv(V)
    B = np.array([[1.0, 0.5], [0.2, 1.0]])
    K = KB @ np.linalg.inv(B)
    A = -np.eye(2)
    margin = delay_margin(A, B, K)
    expected = {k: (math.pi - math.atan(math.sqrt(k * k - 1))) / math.sqrt(k * k - 1)
                for k in (3.0, 2.0)}  # fmt: skip
    assert margin.crossovers_rad_s == pytest.approx((math.sqrt(3.0), math.sqrt(8.0)), rel=1e-9)
    assert margin.delay_s == pytest.approx(min(expected.values()), rel=1e-9)
    assert margin.critical_rad_s == pytest.approx(math.sqrt(8.0), rel=1e-9)
    tau = margin.delay_s
    assert np.all(delayed_closed_loop_poles(A, B, K, 0.97 * tau, order=8).real < 0.0)
    assert np.any(delayed_closed_loop_poles(A, B, K, 1.03 * tau, order=8).real > 0.0)
    eigenvalues = np.linalg.eigvals(loop_transfer_matrix(A, B, K, margin.critical_rad_s)[0])
    assert np.abs(eigenvalues).max() == pytest.approx(1.0, rel=1e-9)


@pytest.mark.parametrize(("n", "m"), [(4, 1), (8, 2), (14, 4)])
def test_resolvents_are_a_loop_of_solves_bit_for_bit(n, m):
    """The stacked solve of `resolvents` (what every delay margin's 20 001-point grid
    uses) gives exactly the numbers of one `numpy.linalg.solve` per ω, and so do the loop
    transfers built on it; the comparison sees a one-ulp change."""
    rng = np.random.default_rng(n)
    A, B, K = rng.normal(size=(n, n)), rng.normal(size=(n, m)), rng.normal(size=(m, n))
    omega = np.exp(np.linspace(math.log(1e-3), math.log(1e6), 2001))
    eye = np.eye(n)
    looped = np.stack([np.linalg.solve(1j * w * eye - A, B) for w in omega])
    stacked = resolvents(A, B, omega)
    assert stacked.shape == (omega.size, n, m)
    assert np.array_equal(stacked, looped)
    nudged = looped.copy()
    nudged[1000, 0, 0] = (
        np.nextafter(nudged[1000, 0, 0].real, np.inf) + 1j * nudged[1000, 0, 0].imag
    )
    assert not np.array_equal(stacked, nudged)
    transfers = np.stack([-K @ x for x in looped])
    assert np.array_equal(loop_transfer_matrix(A, B, K, omega), transfers)
    if m == 1:
        assert np.array_equal(loop_transfer(A, B, K, omega), transfers[:, 0, 0])


@pytest.mark.parametrize("order", [1, 3, 6])
def test_pade_realisation_matches_its_transfer_function(order):
    tau = 0.02
    A, B, C, D = pade_delay(tau, order)
    for w in (1.0, 30.0, 200.0):
        s = 1j * w
        value = (C @ np.linalg.solve(s * np.eye(order) - A, B) + D)[0, 0]
        assert abs(value) == pytest.approx(1.0, rel=1e-9)  # all-pass
        if w * tau < 0.5:
            assert value == pytest.approx(np.exp(-s * tau), abs=1e-3 if order == 1 else 1e-8)
    # Same transfer function as scipy's realisation of the same coefficients.
    c = [
        math.factorial(2 * order - k) * math.factorial(order)
        / (math.factorial(2 * order) * math.factorial(k) * math.factorial(order - k))
        for k in range(order + 1)
    ]  # fmt: skip
    num = [ck * (-tau) ** k for k, ck in enumerate(c)][::-1]
    den = [ck * tau**k for k, ck in enumerate(c)][::-1]
    A2, B2, C2, D2 = tf2ss(num, den)
    s = 1j * 50.0
    v1 = (C @ np.linalg.solve(s * np.eye(order) - A, B) + D)[0, 0]
    v2 = (C2 @ np.linalg.solve(s * np.eye(order) - A2, B2) + D2)[0, 0]
    assert v1 == pytest.approx(v2, rel=1e-9)


# ---------------------------------------------------------------- LQR
def test_lqr_gain_against_an_independent_riccati_solve():
    design = design_lqr(PARAMS)
    p = PARAMS.linearised()
    m_s, m_u, k, b, k_f, b_f = p.m_s, p.m_u, p.k_s1, p.b_e, p.k_f, p.b_f
    A = np.array([
        [0, 0, 1, -1],
        [0, 0, 0, 1],
        [-k / m_s, 0, -b / m_s, b / m_s],
        [k / m_u, -k_f / m_u, b / m_u, -(b + b_f) / m_u],
    ])  # fmt: skip
    B = np.array([[0], [0], [1 / m_s], [-1 / m_u]])
    a_lim, travel = 2.0, 0.08
    tyre = (p.m_s + p.m_u) * 9.80665 / k_f
    force = p.m_s * 9.80665
    # e = [z̈_s / a_lim, x1 / travel, x2 / tyre, u / force]
    C = np.array([A[2] / a_lim, [1 / travel, 0, 0, 0], [0, 1 / tyre, 0, 0], [0, 0, 0, 0]])
    D = np.array([[1 / (m_s * a_lim)], [0], [0], [1 / force]])
    Q, N, R = C.T @ C, C.T @ D, D.T @ D
    X = solve_continuous_are(A, B, Q, R, s=N)
    K = -np.linalg.solve(R, B.T @ X + N.T)
    np.testing.assert_allclose(design.K, K, rtol=1e-9)
    residual = A.T @ X + X @ A - (X @ B + N) @ np.linalg.solve(R, B.T @ X + N.T) + Q
    assert np.abs(residual).max() <= 1e-9 * np.abs(X).max() * np.abs(A).max()
    np.testing.assert_allclose(design.Q, Q, rtol=1e-12)
    np.testing.assert_allclose(design.N, N, rtol=1e-12, atol=1e-15)
    assert np.all(np.linalg.eigvals(A + B @ K).real < 0.0)


def test_lqr_controller_applies_its_gain():
    c = LQRController(PARAMS)
    m = Measurement.quarter_car(0.0, zs=0.02, zs_dot=0.5, zu=0.01, zu_dot=-0.2, zr=0.03, zr_dot=9.0)
    x = state_vector(m.zs[0], m.zs_dot[0], m.zu[0], m.zu_dot[0], m.zr[0])
    u = c(m, ActuatorQueues([DelayedActuator(NoDelay())]))
    assert u == pytest.approx(c.K @ x, rel=1e-14)
    assert c.describe()["design"]["limits"]["force_N"] == pytest.approx(600.0 * 9.80665)


def test_delay_margin_on_mujoco_with_a_linear_plant(hinf_design):
    """The MuJoCo car with linear force laws, H∞ gain, constant delay 0.9 τ and 1.1 τ.

    Below the margin an initial deflection decays, above it grows: the engine, the
    delay queue and the frequency-domain margin agree. (The 2 kHz zero-order hold adds
    about 0.25 ms, 2 % of τ, so the factors keep clear of it.)
    """
    from qcar_mj.inputs.delay import ConstantDelay
    from qcar_mj.inputs.roads import FlatRoad
    from qcar_mj.sim.settings import InitialState, SimSettings
    from qcar_mj.sim.simulate import simulate
    from qcar_mj.vehicle.model import load_vehicle

    vehicle = load_vehicle(overrides=PARAMS.linearised().as_dict())
    controller = HInfinityController.from_gain(hinf_design.K, PARAMS)
    tau = hinf_design.delay_margin.delay_s
    settings = SimSettings(duration_s=3.0, control_rate_hz=2000.0, timestep_s=5e-4)
    growth = {}
    for factor in (0.9, 1.1):
        run = simulate(
            vehicle, FlatRoad(), controller, delay=ConstantDelay(factor * tau),
            settings=settings, initial_state=InitialState(zs=0.01),
        )  # fmt: skip
        deflection = np.abs(run.zs - run.zu)
        early = deflection[(run.t > 0.5) & (run.t < 1.0)].max()
        late = deflection[run.t > 2.5].max()
        growth[factor] = late / early
    assert growth[0.9] < 0.5
    assert growth[1.1] > 2.0


# ---------------------------------------------------------------- any vehicle
#: From the quarter-car design before generalisation (commit d792f47, `design_lqr` and
#: `design_hinf` of QuarterCarParams() on x = [z_s - z_u, z_u - z_r, ż_s, ż_u]): the
#: regression reference of the general design on a one-corner vehicle.
QUARTER_CAR_REFERENCE = {
    "lqr_K": [2868.7983206413874, -8807.11364606949, -1738.5037135389111, -1993.1205042878073],
    "hinf_K": [
        -120126.19871509772,
        -127720.20159655155,
        -27076.52978621025,
        -2361.6850853334863,
    ],
    "gamma_optimal": 2.5523028079515555,
    "gamma_design": 2.6799179483491335,
    "gamma_achieved": 2.672565920692975,
    "hinf_delay_margin_s": 0.01350868730615132,
    "hinf_crossover_rad_s": 48.53050403280246,
}


def _vehicle(name, **overrides):
    from qcar_mj.vehicle.model import load_vehicle

    params = load_vehicle(name).params
    return params.replace(**overrides) if overrides else params


@pytest.fixture(scope="module")
def designs():
    """LQR and H∞ designs of the bundled half and full car, by (vehicle, method)."""
    out = {}
    for name in ("half_car", "full_car"):
        vehicle = _vehicle(name)
        out[name, "lqr"] = design_lqr(vehicle)
        out[name, "hinf"] = design_hinf(vehicle)
    return out


@pytest.mark.parametrize("nominal", ["params", "vehicle"])
def test_general_design_on_the_quarter_car_equals_the_old_one(nominal):
    """The general model on one corner: the same state, the same gains to 1e-9."""
    params = PARAMS if nominal == "params" else _vehicle("quarter_car")
    lqr, hinf = design_lqr(params), design_hinf(params)
    ref = QUARTER_CAR_REFERENCE
    assert lqr.K.shape == hinf.K.shape == (1, 4)
    np.testing.assert_allclose(lqr.K[0], ref["lqr_K"], rtol=1e-9, atol=0)
    np.testing.assert_allclose(hinf.K[0], ref["hinf_K"], rtol=1e-9, atol=0)
    for key in ("gamma_optimal", "gamma_design", "gamma_achieved"):
        assert getattr(hinf, key) == pytest.approx(ref[key], rel=1e-9)
    assert hinf.delay_margin.delay_s == pytest.approx(ref["hinf_delay_margin_s"], rel=1e-9)
    assert hinf.delay_margin.critical_rad_s == pytest.approx(ref["hinf_crossover_rad_s"], rel=1e-9)
    assert lqr.delay_margin.delay_s == math.inf
    assert hinf.control_effort_output.startswith("none")
    model = hinf.model
    assert model.state_names == STATE_NAMES and model.gain_units == GAIN_UNITS
    assert list(hinf.as_dict()["K"]) == list(STATE_NAMES)


@pytest.mark.parametrize(
    ("name", "overrides"),
    [
        ("quarter_car", {}),
        ("half_car", {"b_f": 150.0}),
        ("full_car", {"k_arb_f": 2.0e4, "k_arb_r": 1.0e4, "b_f": 150.0}),
    ],
)
def test_linear_model_is_mujocos_linearisation(name, overrides):
    """A and B_u against central differences of MuJoCo's accelerations (the vehicle with
    linearised force laws, z_r = 0), mapped to x = [q - J⁺ z_u, z_u, q̇, ż_u]."""
    import mujoco

    from qcar_mj.inputs.roads import FlatRoad
    from qcar_mj.vehicle.model import load_vehicle
    from qcar_mj.vehicle.plant import Plant

    nominal = _vehicle(name, **overrides)
    vehicle = load_vehicle(name, overrides=nominal.linearised().flat_dict())
    n_c, n_d = nominal.n_corners, len(nominal.dofs)
    n_q = n_d + n_c
    q_adr = [*vehicle.chassis_qpos_adr, *(c.wheel_qpos_adr for c in vehicle.corners)]
    v_adr = [*vehicle.chassis_dof_adr, *(c.wheel_dof_adr for c in vehicle.corners)]

    def derivative(xi, u):
        plant = Plant.for_vehicle(vehicle, FlatRoad(), commands_N=u)
        data = mujoco.MjData(vehicle.model)
        data.qpos[q_adr], data.qvel[v_adr] = xi[:n_q], xi[n_q:]
        with plant.installed(data):
            mujoco.mj_forward(vehicle.model, data)
        return np.concatenate([xi[n_q:], data.qacc[v_adr]])

    h, n = 1e-6, 2 * n_q
    eye, zero_u = np.eye(n), np.zeros(n_c)
    A_xi = np.column_stack([(derivative(h * e, zero_u) - derivative(-h * e, zero_u)) / (2 * h)
                            for e in eye])  # fmt: skip
    B_xi = np.column_stack([(derivative(np.zeros(n), e) - derivative(np.zeros(n), -e)) / 2
                            for e in np.eye(n_c)])  # fmt: skip
    model = linear_vehicle(nominal)
    T = np.eye(n)
    T[:n_d, n_d:n_q] = -model.J_pinv
    np.testing.assert_allclose(T @ A_xi @ np.linalg.inv(T), model.A, rtol=0,
                               atol=1e-9 * np.abs(model.A).max())  # fmt: skip
    np.testing.assert_allclose(T @ B_xi, model.B_u, rtol=0, atol=1e-12)


def test_linear_model_road_inputs_and_the_dropped_warp():
    """The full car with anti-roll bars against the stiffness matrix of `VehicleParams`
    (an independent assembly): exact on a road plane under the wheels; on a warped road
    the difference is the dropped term, a strut force K_d P z_r (module docstring)."""
    vehicle = _vehicle("full_car", k_arb_f=2.0e4, k_arb_r=1.0e4, b_f=150.0)
    model = linear_vehicle(vehicle)
    p = model.params
    J, J_pinv, P = model.J, model.J_pinv, model.P
    n_c, n_d = p.n_corners, len(p.dofs)
    stiffness = p.stiffness_matrix()  # on [q, z_u] with z_r = 0
    k_f = np.diag([c.k_f for c in p.corners])
    b_f = np.diag([c.b_f for c in p.corners])
    k_d = stiffness[n_d:, n_d:] - k_f  # springs and bars along the struts
    G = np.hstack([J, -np.eye(n_c)])  # d = G [q, z_u]
    damping = G.T @ np.diag([c.b_e for c in p.corners]) @ G
    mass = np.diag([p.m_s, p.i_pitch, p.i_roll] + [c.m_u for c in p.corners])
    rng = np.random.default_rng(7)
    for planar in (True, False):
        q, z_u, q_dot, zu_dot = (rng.uniform(-0.05, 0.05, k) for k in (n_d, n_c, n_d, n_c))
        z_r = J @ rng.uniform(-0.05, 0.05, n_d) if planar else rng.uniform(-0.05, 0.05, n_c)
        zr_dot, u = rng.uniform(-1.0, 1.0, n_c), rng.uniform(-2000.0, 2000.0, n_c)
        xi, xi_dot = np.concatenate([q, z_u]), np.concatenate([q_dot, zu_dot])
        road = np.concatenate([np.zeros(n_d), k_f @ z_r + b_f @ zr_dot])
        accel = np.linalg.solve(
            mass, -stiffness @ xi - damping @ xi_dot + G.T @ u + road
            - np.concatenate([np.zeros(n_d), b_f @ zu_dot])
        )  # fmt: skip
        expected = np.concatenate([q_dot - J_pinv @ zu_dot, zu_dot - zr_dot, accel])
        x = np.concatenate([J_pinv @ (J @ q - z_u), z_u - z_r, q_dot, zu_dot])
        warp_force = k_d @ P @ z_r
        assert (np.abs(warp_force).max() < 1e-9) == planar
        x_dot = model.A @ x + model.B_u @ (u + warp_force) + model.B_w @ zr_dot
        np.testing.assert_allclose(x_dot, expected, rtol=1e-10, atol=1e-9)
        y = model.C @ x + model.D @ (u + warp_force)
        deflection = J @ q - z_u
        np.testing.assert_allclose(
            y, np.concatenate([J @ accel[:n_d], deflection + P @ z_r, z_u - z_r]),
            rtol=1e-10, atol=1e-9,
        )  # fmt: skip


@pytest.mark.parametrize("name", ["half_car", "full_car"])
@pytest.mark.parametrize("method", ["lqr", "hinf"])
def test_half_and_full_car_designs_stabilise(designs, name, method):
    design = designs[name, method]
    vehicle = _vehicle(name)
    n_c, n = vehicle.n_corners, 2 * (len(vehicle.dofs) + vehicle.n_corners)
    model = linear_vehicle(vehicle)
    assert design.K.shape == (n_c, n) and np.all(np.isfinite(design.K))
    eig = np.linalg.eigvals(model.A + model.B_u @ design.K)
    assert np.all(eig.real < 0.0)
    np.testing.assert_allclose(np.sort_complex(eig), np.sort_complex(design.closed_loop_poles))
    assert design.delay_margin.stable_without_delay
    summary = design.as_dict()
    assert list(summary["K"]) == list(vehicle.corner_names)
    assert len(summary["K"][vehicle.corner_names[0]]) == n
    json.dumps(summary)


def test_lqr_weights_are_positive_definite_and_hinf_adds_effort_only_when_needed(designs):
    for name in ("half_car", "full_car"):
        lqr = designs[name, "lqr"]
        assert np.linalg.eigvalsh(lqr.R)[0] > 0.0
        np.testing.assert_allclose(lqr.scales.force_N, static_sprung_loads_N(_vehicle(name)))
        # The acceleration outputs alone: R = D_e' D_e with D_e = J M_q^-1 J' / a_lim.
        _, D_e = normalised_outputs(lqr.model, DesignLimits())
        rank = np.linalg.matrix_rank(D_e.T @ D_e)
        hinf = designs[name, "hinf"]
        if name == "half_car":
            assert rank == 2 and hinf.scales.force_N is None
            assert hinf.control_effort_output.startswith("none")
        else:
            assert rank == 3  # four actuators, three chassis dofs: the warp is unweighted
            assert hinf.control_effort_output.startswith("added automatically")
            np.testing.assert_allclose(hinf.scales.force_N, lqr.scales.force_N)


@pytest.mark.parametrize("name", ["half_car", "full_car"])
def test_mimo_hinf_norm_gamma_and_riccati(designs, name):
    design = designs[name, "hinf"]
    model = design.model
    C_e, D_e = normalised_outputs(model, design.scales)
    A_cl, B_cl, C_cl = model.A + model.B_u @ design.K, model.B_w, C_e + D_e @ design.K
    swept = _swept_norm(A_cl, B_cl, C_cl)
    assert swept <= design.gamma_design
    assert swept >= design.gamma_optimal * (1.0 - 1e-5)
    assert swept == pytest.approx(design.gamma_achieved, rel=1e-5)
    args = (model.A, model.B_u, model.B_w, C_e, D_e)
    assert solve_hinf_riccati(*args, design.gamma_optimal * 1.001).admissible
    assert not solve_hinf_riccati(*args, design.gamma_optimal * 0.999).admissible
    A, Bu, Bw, X, g = model.A, model.B_u, model.B_w, design.X, design.gamma_design
    R, S = D_e.T @ D_e, C_e.T @ D_e
    residual = (
        A.T @ X + X @ A + C_e.T @ C_e
        - (X @ Bu + S) @ np.linalg.solve(R, Bu.T @ X + S.T)
        + X @ Bw @ Bw.T @ X / g**2
    )  # fmt: skip
    assert np.abs(residual).max() <= 1e-8 * np.abs(X).max() * np.abs(A).max()


def _mirror(vehicle):
    """Permutations of the full car's states and corners under y -> -y (fl <-> fr,
    rl <-> rr, roll -> -roll): x' = S_x x, u' = S_u u."""
    names = vehicle.corner_names
    swap = {"fl": "fr", "fr": "fl", "rl": "rr", "rr": "rl"}
    S_u = np.zeros((4, 4))
    for i, c in enumerate(names):
        S_u[names.index(swap[c]), i] = 1.0
    S_q = np.diag([1.0, 1.0, -1.0])  # heave, pitch, roll
    S_x = np.zeros((14, 14))
    for block, matrix in ((0, S_q), (3, S_u), (7, S_q), (10, S_u)):
        size = matrix.shape[0]
        S_x[block : block + size, block : block + size] = matrix
    return S_x, S_u


@pytest.mark.parametrize("method", ["lqr", "hinf"])
def test_symmetric_full_car_gains_mirror_left_and_right(designs, method):
    """u' = K x' for the mirrored state: K = S_u K S_x; row fr is row fl mirrored."""
    vehicle = _vehicle("full_car")
    K = designs["full_car", method].K
    S_x, S_u = _mirror(vehicle)
    scale = np.abs(K).max()
    np.testing.assert_allclose(S_u @ K @ S_x, K, rtol=0, atol=1e-9 * scale)
    fl, fr = vehicle.index("fl"), vehicle.index("fr")
    np.testing.assert_allclose(K[fr], K[fl] @ S_x, rtol=0, atol=1e-9 * scale)
    assert np.abs(K[fl, 2]) > 1e-3 * scale  # the roll gain is there, with opposite signs


def test_full_car_lqr_in_symmetric_motion_is_the_half_car_lqr(designs):
    """The half car is the full car's axle sums: for left/right-symmetric states the
    full-car LQR gives each corner half the half-car force (the cost there is twice the
    half car's)."""
    full, half = designs["full_car", "lqr"].K, designs["half_car", "lqr"].K
    E = np.zeros((14, 8))  # symmetric full-car state from the half-car state
    E[0:2, 0:2] = np.eye(2)  # heave, pitch (roll 0)
    E[3:7, 2:4] = [[1, 0], [1, 0], [0, 1], [0, 1]]  # tyre deflections f, f, r, r
    E[7:9, 4:6] = np.eye(2)
    E[10:14, 6:8] = [[1, 0], [1, 0], [0, 1], [0, 1]]
    split = np.array([[0.5, 0.0], [0.5, 0.0], [0.0, 0.5], [0.0, 0.5]])
    np.testing.assert_allclose(full @ E, split @ half, rtol=0, atol=1e-7 * np.abs(half).max())


def test_half_car_with_dynamic_index_one_decouples_into_quarter_cars():
    """i_pitch = m_s a b: the struts' accelerations decouple (J M_q^-1 J' diagonal), and
    so do the plant, the outputs and the designs. In corner coordinates
    [d, z_u - z_r, ż_s, ż_u] the LQR gain is two quarter-car LQR gains; the H∞ gain is
    block diagonal, γ_opt is the larger of the quarter cars', and each block is that
    quarter car's central gain at the half car's design γ."""
    base = _vehicle("half_car")
    a, b = base.corners[0].x_m, -base.corners[1].x_m
    index_one = base.m_s * a * b  # i_yaw raised with it, as a rigid body needs
    vehicle = base.replace(i_pitch=index_one, i_yaw=index_one + base.i_roll)
    model = linear_vehicle(vehicle)
    T = np.zeros((8, 8))  # corner coordinates from x (P = 0 for a square J)
    T[0:2, 0:2], T[2:4, 2:4], T[4:6, 4:6], T[6:8, 6:8] = model.J, np.eye(2), model.J, np.eye(2)
    np.testing.assert_allclose(model.D[:2], np.diag(np.diag(model.D[:2])), atol=1e-15)
    lqr = design_lqr(vehicle).K @ np.linalg.inv(T)
    hinf = design_hinf(vehicle)
    K_h = hinf.K @ np.linalg.inv(T)
    quarters = [vehicle.quarter_car(i) for i in range(2)]
    assert hinf.gamma_optimal == pytest.approx(
        max(design_hinf(q).gamma_optimal for q in quarters), rel=1e-5
    )
    for i, quarter in enumerate(quarters):
        own, other = [i, 2 + i, 4 + i, 6 + i], [1 - i, 3 - i, 5 - i, 7 - i]
        np.testing.assert_allclose(lqr[i, own], design_lqr(quarter).K[0], rtol=1e-9)
        assert np.abs(lqr[i, other]).max() < 1e-9 * np.abs(lqr[i]).max()
        q_model = linear_vehicle(quarter)
        C_e, D_e = normalised_outputs(q_model, DesignLimits())
        central = solve_hinf_riccati(
            q_model.A, q_model.B_u, q_model.B_w, C_e, D_e, hinf.gamma_design
        )
        np.testing.assert_allclose(K_h[i, own], central.K[0], rtol=1e-7)
        assert np.abs(K_h[i, other]).max() < 1e-9 * np.abs(K_h[i]).max()


@pytest.mark.parametrize("name", ["half_car", "full_car"])
@pytest.mark.parametrize("method", ["lqr", "hinf"])
def test_mimo_delay_margin_agrees_with_pade(designs, name, method):
    """The same delay on every actuator: stable at 0.97 τ, unstable at 1.03 τ, and at τ
    a pair of Padé closed-loop poles sits on the imaginary axis at the critical ω."""
    design = designs[name, method]
    model, K, margin = design.model, design.K, design.delay_margin
    tau, w_c = margin.delay_s, margin.critical_rad_s
    assert 0.0 < tau < math.inf
    eigenvalues = np.linalg.eigvals(loop_transfer_matrix(model.A, model.B_u, K, w_c)[0])
    assert np.min(np.abs(np.abs(eigenvalues) - 1.0)) < 1e-9
    below = delayed_closed_loop_poles(model.A, model.B_u, K, 0.97 * tau, order=8)
    above = delayed_closed_loop_poles(model.A, model.B_u, K, 1.03 * tau, order=8)
    assert np.all(below.real < 0.0) and np.any(above.real > 0.0)
    at = delayed_closed_loop_poles(model.A, model.B_u, K, tau, order=10)
    j = np.argmin(np.abs(at.real))
    assert abs(at[j].real) < 1e-3 * w_c and abs(abs(at[j].imag) - w_c) < 1e-3 * w_c


def test_state_feedback_law_on_a_full_car_measurement(designs):
    """u = K x with x = [J⁺ (zs - zu), zu - zr, q_dot, zu_dot] from the measurement;
    J⁺ (zs - zu) = q - J⁺ zu since zs = J q."""
    vehicle = _vehicle("full_car")
    controller = LQRController(vehicle)
    model = controller.model
    rng = np.random.default_rng(11)
    q, q_dot = rng.uniform(-0.05, 0.05, 3), rng.uniform(-0.5, 0.5, 3)
    zu, zu_dot, zr, zr_dot = (rng.uniform(-0.05, 0.05, 4) for _ in range(4))
    m = Measurement(0.0, model.J @ q, model.J @ q_dot, zu, zu_dot, zr, zr_dot, q, q_dot)
    queues = ActuatorQueues([DelayedActuator(NoDelay()) for _ in range(4)])
    u = controller(m, queues)
    x = np.concatenate([q - model.J_pinv @ zu, zu - zr, q_dot, zu_dot])
    assert u.shape == (4,)
    np.testing.assert_allclose(u, designs["full_car", "lqr"].K @ x, rtol=1e-12)
    np.testing.assert_allclose(model.state(m), x, rtol=1e-12, atol=1e-15)
    assert controller.internals().shape == (0, 4)


def test_full_car_lqr_on_mujoco_is_stable_on_the_bump():
    """The 7-DOF MuJoCo full car (nonlinear force laws) with the full-car LQR on the
    bump: the run completes, the deflections decay, left and right stay equal, and each
    corner's force is half the half car's on the same road (the linear reason: the test
    of the symmetric motion above)."""
    from qcar_mj.inputs.roads import BumpRoad
    from qcar_mj.sim.settings import SimSettings
    from qcar_mj.sim.simulate import simulate
    from qcar_mj.vehicle.model import load_vehicle

    runs = {}
    for name in ("full_car", "half_car"):
        vehicle = load_vehicle(name)
        controller = LQRController(vehicle.params)
        runs[name] = simulate(vehicle, BumpRoad(), controller,
                              settings=SimSettings(duration_s=2.0))  # fmt: skip
    full, half = runs["full_car"], runs["half_car"]
    assert full.status == "completed"
    deflection = np.abs(full.zs - full.zu)
    assert np.all(deflection[full.t > 1.5].max(axis=0) < 0.05 * deflection.max(axis=0))
    np.testing.assert_allclose(full.u[:, 0], full.u[:, 1], rtol=1e-9, atol=1e-6)
    np.testing.assert_allclose(full.u[:, 2], full.u[:, 3], rtol=1e-9, atol=1e-6)
    np.testing.assert_allclose(full.u[:, [0, 2]], 0.5 * half.u, rtol=1e-6, atol=1e-3)

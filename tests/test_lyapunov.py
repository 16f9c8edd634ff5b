"""Tests of the Lyapunov audit (qcar_mj.analysis.lyapunov) on hand-built and simulated runs."""

import json
import math

import numpy as np
import pytest

from qcar_mj.analysis.lyapunov import audit, reaching_time_bound
from qcar_mj.analysis.trajectory import ARRAYS, Trajectory
from qcar_mj.controllers.smc import SlidingModeController, SmcSettings
from qcar_mj.inputs.delay import ConstantDelay, SinusoidalDelay
from qcar_mj.inputs.roads import BumpRoad
from qcar_mj.sim.settings import SimSettings
from qcar_mj.sim.simulate import simulate
from qcar_mj.vehicle.model import load_vehicle
from qcar_mj.vehicle.params import QuarterCarParams

PLANT = QuarterCarParams()  # m_s 600, m_u 60, k_s1 18e3, k_n1 1e3, b_c 2200, k_f 2e5, b_f 1e3
SETTINGS = SmcSettings(m_s_kg=600.0, m_u_kg=60.0)
PAPER_DELAY = SinusoidalDelay(0.015, 0.010, 0.5)
INTERNALS = ("z1", "z2", "z3", "z4", "V", "u_integral", "u1", "u2", "alpha1", "alpha2")


def _trajectory(t, metadata=None, **signals) -> Trajectory:
    """A hand-built trajectory: arrays and internals default to 0, scalars broadcast."""
    t = np.asarray(t, dtype=float)
    full = {name: np.broadcast_to(np.asarray(signals.get(name, 0.0), dtype=float), t.shape).copy()
            for name in (*ARRAYS, *INTERNALS) if name != "t"}  # fmt: skip
    if "V" not in signals:
        full["V"] = 0.5 * sum(full[f"z{i}"] ** 2 for i in range(1, 5))
    internals = {name: full.pop(name) for name in INTERNALS}
    return Trajectory(t=t, **full, internals=internals, metadata=metadata or {})


# Constant signals (SI): z_s = 0.01, z_u = 0.002, z_r = 0.001, at rest; u_h = 100 N,
# F_L = 5 N, u_integral = 2 N s, u1 = -606 N, u2 = 60 N, α constant (α̇ = 0).
#   ψ = -(18000 * 0.008 + 1000 * 0.008^3) = -144.000512 N;  F_t = 200 N, F_b = 0
#   ω1 = -2/600;  ω2 = (-144.000512 + 5)/600 + 60/600 = -0.13166752
#   ω3 = 2/60;    ω4 = (144.000512 - 200)/60 + 606/60 = 9.1666752   (> k_4 = 1)
CONSTANT = dict(
    zs=0.01, zu=0.002, zr=0.001, u_applied=100.0, u_limited=100.0, u=100.0, disturbance=5.0,
    z1=0.01, z2=0.5, z3=0.002, z4=-0.3, u_integral=2.0, u1=-606.0, u2=60.0,
    alpha1=-1.0, alpha2=-1.0,
)  # fmt: skip
OMEGA_CONSTANT = (-2.0 / 600.0, -0.13166752, 2.0 / 60.0, 9.1666752)


def test_constant_signals_give_the_closed_form_omegas():
    t = np.arange(41) * 1e-3
    result = audit(_trajectory(t, **CONSTANT), PLANT, SETTINGS, delay=ConstantDelay(0.02))
    for i, expected in enumerate(OMEGA_CONSTANT):
        np.testing.assert_allclose(result.omega[:, i], expected, rtol=1e-12, atol=1e-15)
        assert result.checks[i].max_abs == pytest.approx(abs(expected), rel=1e-12)
    assert [c.holds for c in result.checks] == [True, True, True, False]
    assert [c.fraction_below for c in result.checks] == [1.0, 1.0, 1.0, 0.0]
    assert not result.condition_14_holds
    assert result.reaching_bound.time_s is None
    assert "k_4" in result.reaching_bound.reason and "k_2" not in result.reaching_bound.reason
    assert result.alpha_switches == (0, 0)
    # Effective ω (σ = +1, ĥ = h = 0.02 s): ż_u = 100 - u(t - 0.02) is 100 before 0.02 s
    # (the command was 0 then) and 0 after.
    #   ω2 = (-144.000512 + 100 + 5)/600 + ż_u/600 + 606/600
    #   ω4 = (144.000512 - 200 - 100)/60 + ż_u/60 + 60/60
    zu_dot = np.where(t < 0.02 - 1e-12, 100.0, 0.0)
    np.testing.assert_allclose(
        result.omega_effective[:, 1], -39.000512 / 600 + zu_dot / 600 + 1.01, rtol=1e-12
    )
    np.testing.assert_allclose(
        result.omega_effective[:, 3], -155.999488 / 60 + zu_dot / 60 + 1.0, rtol=1e-12
    )
    np.testing.assert_allclose(result.omega_effective[:, 2], -2.0 / 60.0)
    json.dumps(result.as_json())  # JSON-able
    text = result.format_markdown()
    assert "| 4 | 1 m/s^2 | 9.167" in text and "NO" in text


def test_delay_rate_enters_omega2_and_omega4():
    t = np.arange(201) * 0.01
    result = audit(_trajectory(t, **CONSTANT), PLANT, SETTINGS, delay=PAPER_DELAY)
    h_dot = 0.010 * math.pi * np.cos(math.pi * t)  # 2π 0.5 Hz × 0.010 s
    np.testing.assert_allclose(result.omega[:, 1], OMEGA_CONSTANT[1] + h_dot * 100 / 600,
                               rtol=1e-12)  # fmt: skip
    np.testing.assert_allclose(result.omega[:, 3], OMEGA_CONSTANT[3] - h_dot * 100 / 60,
                               rtol=1e-12)  # fmt: skip


def test_nominal_masses_enter_omega1_and_omega3():
    t = np.arange(11) * 1e-3
    nominal = SmcSettings(m_s_kg=500.0, m_u_kg=50.0)
    result = audit(_trajectory(t, **CONSTANT), PLANT, nominal, delay=ConstantDelay(0.02))
    np.testing.assert_allclose(result.omega[:, 0], -2.0 / 500.0)
    np.testing.assert_allclose(result.omega[:, 2], 2.0 / 50.0)
    # Dynamics terms keep the plant's masses, controller terms take the nominal ones.
    np.testing.assert_allclose(result.omega[:, 1], -139.000512 / 600 + 60 / 500, rtol=1e-12)
    np.testing.assert_allclose(result.omega[:, 3], -55.999488 / 60 + 606 / 50, rtol=1e-12)


def test_alpha_switch_is_an_impulse_in_omega2():
    dt = 1e-3
    t = np.arange(21) * dt
    alpha1 = np.where(np.arange(21) < 10, -1.0, 1.0)  # flips between instants 9 and 10
    signals = {**CONSTANT, "alpha1": alpha1}
    result = audit(_trajectory(t, **signals), PLANT, SETTINGS, delay=ConstantDelay(0.02))
    # Central difference: α̇ = 2 / (2 dt) = 1000 /s at instants 9 and 10, 0 elsewhere.
    expected = np.full(21, OMEGA_CONSTANT[1])
    expected[[9, 10]] -= 1.0 / dt
    np.testing.assert_allclose(result.omega[:, 1], expected, rtol=1e-12)
    check = result.checks[1]
    assert check.max_abs == pytest.approx(1.0 / dt - OMEGA_CONSTANT[1], rel=1e-12)
    assert check.max_abs_between_switches == pytest.approx(abs(OMEGA_CONSTANT[1]), rel=1e-12)
    assert not check.holds and check.fraction_below == pytest.approx(19 / 21)
    assert result.alpha_switches == (1, 0)


def test_reaching_time_bound_against_hand_values():
    # |z0| = 5, θ = min(2 - 0.5, 2 - 1, 2 - 0, 2 - 1.5) = 0.5  ->  T_r = 10 s
    bound = reaching_time_bound(np.array([3.0, 4.0, 0.0, 0.0]), (2.0,) * 4, (0.5, 1.0, 0.0, 1.5))
    assert bound.time_s == pytest.approx(10.0, rel=1e-15)
    failed = reaching_time_bound(np.array([3.0, 4.0, 0.0, 0.0]), (2.0,) * 4, (0.5, 2.0, 0.0, 3))
    assert failed.time_s is None
    assert "k_2" in failed.reason and "k_4" in failed.reason and "k_1" not in failed.reason


def test_bound_holds_case_and_settling_of_v():
    """Small ω (only u_integral = 0.06 N s): ω1 = -1e-4, ω3 = 1e-3, ω2 = ω4 = 0."""
    t = np.arange(6) * 0.1
    V = np.array([0.845, 0.5, 1e-7, 2e-6, 1e-8, 1e-9])
    z = dict(z1=0.3, z2=0.4, z3=0.0, z4=1.2)
    result = audit(
        _trajectory(t, u_integral=0.06, alpha1=-1.0, alpha2=0.0, V=V, **z),
        PLANT, SETTINGS, delay=ConstantDelay(0.01),
    )  # fmt: skip
    assert result.condition_14_holds
    assert [c.max_abs for c in result.checks] == pytest.approx([1e-4, 0.0, 1e-3, 0.0])
    # T_r = sqrt(0.09 + 0.16 + 0 + 1.44) / min(1 - 1e-4, 1, 1 - 1e-3, 1) = 1.3 / 0.999
    assert result.reaching_bound.time_s == pytest.approx(1.3 / 0.999, rel=1e-12)
    assert result.settle_time_s == pytest.approx(0.4)  # V < 1e-6 from instant 4 on
    assert result.v_nonincreasing_fraction == pytest.approx(4 / 5)
    later = audit(
        _trajectory(t, u_integral=0.06, V=V, **z), PLANT, SETTINGS,
        delay=ConstantDelay(0.01), v_threshold=1e-1, t0_s=0.2,
    )  # fmt: skip
    assert later.t0_s == pytest.approx(0.2) and len(later.t_s) == 4
    assert later.settle_time_s == pytest.approx(0.2)
    never = audit(
        _trajectory(t, u_integral=0.06, V=1.0), PLANT, SETTINGS, delay=ConstantDelay(0.01)
    )
    assert never.settle_time_s is None


def test_delay_from_metadata_and_errors():
    t = np.arange(11) * 0.01
    meta = {"delay": PAPER_DELAY.describe()}
    a = audit(_trajectory(t, metadata=meta, **CONSTANT), PLANT, SETTINGS)
    b = audit(_trajectory(t, **CONSTANT), PLANT, SETTINGS, delay=PAPER_DELAY)
    np.testing.assert_array_equal(a.omega, b.omega)
    with pytest.raises(ValueError, match="delay"):
        audit(_trajectory(t, **CONSTANT), PLANT, SETTINGS)
    bare = Trajectory(**{name: np.zeros(5) for name in ARRAYS})
    with pytest.raises(ValueError, match="internals"):
        audit(bare, PLANT, SETTINGS, delay=PAPER_DELAY)


# ---------------------------------------------------------------- closed loop on MuJoCo
def _smc_run(plant_overrides=None, duration_s=1.0, **options):
    vehicle = load_vehicle(overrides=plant_overrides)
    controller = SlidingModeController(QuarterCarParams(), PAPER_DELAY, **options)
    run = simulate(vehicle, BumpRoad(), controller, delay=PAPER_DELAY,
                   settings=SimSettings(duration_s=duration_s))  # fmt: skip
    return vehicle, controller, run


def test_closed_loop_smc_on_the_bump_records_the_law_and_is_audited():
    vehicle, controller, run = _smc_run({"m_s": 700.0})
    assert run.completed and len(run.t) == 1001
    sig = {k: v[:, 0] for k, v in run.internals.items()}
    np.testing.assert_array_equal(sig["z1"], run.zs[:, 0])  # y_d = 0
    np.testing.assert_array_equal(sig["z3"], run.zu[:, 0])
    np.testing.assert_array_equal(sig["alpha1"], -np.sign(run.zs[:, 0]))
    np.testing.assert_array_equal(run.u[:, 0], sig["u1"] + sig["u2"])
    # Nominal 600 kg, not the plant's 700 kg, in z2 and u1.
    zs_dot = run.zs_dot[:, 0]
    np.testing.assert_allclose(sig["z2"], zs_dot - sig["alpha1"] + sig["u_integral"] / 600.0,
                               rtol=0, atol=1e-14)  # fmt: skip
    assert np.abs(sig["z2"] - (zs_dot - sig["alpha1"] + sig["u_integral"] / 700.0)).max() > 1e-4
    np.testing.assert_allclose(sig["u1"], 600.0 * (-sig["z1"] - np.sign(sig["z2"])), atol=1e-10)
    z = np.column_stack([sig[f"z{i}"] for i in range(1, 5)])
    np.testing.assert_allclose(sig["V"], 0.5 * np.sum(z**2, axis=1), rtol=1e-14, atol=0)
    # u_integral against the held commands integrated independently.
    t, u = run.t, run.u_limited[:, 0]
    for k in range(5, len(t), 97):
        lo = t[k] - PAPER_DELAY.delay_s(t[k])
        edges = np.concatenate([[lo], t[(t > lo) & (t < t[k])], [t[k]]])
        held = [u[np.searchsorted(t, a, side="right") - 1] if a >= t[0] else 0.0
                for a in edges[:-1]]  # fmt: skip
        assert sig["u_integral"][k] == pytest.approx(np.dot(held, np.diff(edges)), abs=1e-9)
    result = audit(run, vehicle.params, controller)
    assert result.checks[1].max_abs > 100.0 and not result.checks[1].holds  # α̇ impulses
    assert not result.checks[3].holds
    assert result.reaching_bound.time_s is None
    assert result.alpha_switches[0] > 0
    assert json.loads(json.dumps(result.as_json()))["checks"][3]["holds"] is False
    assert "Lyapunov audit" in result.format_markdown()


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_effective_omega_equals_eq8_only_with_the_sign_of_eq7(sign):
    """Nominal = plant, ĥ = h, no force limit: the two sets differ only through σ.

    With σ = -1 (the z_4 the paper differentiates) they agree; with eq. (5) as printed
    ω_4 differs by 2 ż_u / m_u and ω_3 changes sign. ż_u is rebuilt here from the
    recorded commands: u(t) - (1 - ḣ) u_h, u_h = the applied force.
    """
    vehicle, controller, run = _smc_run(z4_zu_sign=sign)
    result = audit(run, vehicle.params, controller)
    om, eff = result.omega, result.omega_effective
    h_dot = np.array([PAPER_DELAY.rate(x) for x in run.t])
    zu_dot = run.u_limited[:, 0] - (1.0 - h_dot) * run.u_applied[:, 0]
    scale = np.abs(om).max(axis=0)
    np.testing.assert_allclose(eff[:, 0], om[:, 0], atol=1e-12 * scale[0])
    np.testing.assert_allclose(eff[:, 1], om[:, 1], atol=1e-9 * scale[1])
    if sign < 0:
        np.testing.assert_allclose(eff[:, 2], om[:, 2], atol=1e-12 * scale[2])
        np.testing.assert_allclose(eff[:, 3], om[:, 3], atol=1e-9 * scale[3])
    else:
        np.testing.assert_allclose(eff[:, 2], -om[:, 2], atol=1e-12 * scale[2])
        np.testing.assert_allclose(eff[:, 3] - om[:, 3], 2.0 * zu_dot / 60.0,
                                   atol=1e-9 * scale[3])  # fmt: skip
        assert np.abs(zu_dot).max() > 100.0  # the difference is not vacuous


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_effective_omega_matches_finite_differences_of_the_recorded_z(sign):
    """Boundary layer (smooth α), plant 700 kg vs nominal 600 kg, the paper's delay.

    ż_i from np.gradient of the recorded z_i against eq. (10)'s decomposition with the
    effective ω: z1' = z2 + α1 + ω1, z2' = u1/m̂_s + ω2, z3' = z4 + α2 + ω3,
    z4' = -u2/m̂_u + ω4. With eq. (5) as printed (σ = +1), eq. (8)'s ω_4 fails this.
    """
    _, controller, run = _smc_run(
        {"m_s": 700.0}, boundary_layer=(0.01, 0.1, 0.01, 0.1), z4_zu_sign=sign
    )
    result = audit(run, load_vehicle(overrides={"m_s": 700.0}).params, controller)
    sig, t = {k: v[:, 0] for k, v in run.internals.items()}, run.t
    eff = result.omega_effective
    model = [
        sig["z2"] + sig["alpha1"] + eff[:, 0],
        sig["u1"] / 600.0 + eff[:, 1],
        sig["z4"] + sig["alpha2"] + eff[:, 2],
        -sig["u2"] / 60.0 + eff[:, 3],
    ]
    for i, derivative in enumerate(model):
        fd = np.gradient(sig[f"z{i + 1}"], t)
        error = np.abs(fd - derivative)[1:-1].max()
        assert error <= 0.05 * np.ptp(derivative), i
    eq8_z4 = -sig["u2"] / 60.0 + result.omega[:, 3]
    eq8_error = np.abs(np.gradient(sig["z4"], t) - eq8_z4)[1:-1].max()
    if sign > 0:
        assert eq8_error > 0.2 * np.ptp(eq8_z4)
    else:
        assert eq8_error <= 0.05 * np.ptp(eq8_z4)

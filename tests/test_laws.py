"""Each force law of eq. (1), compiled once (`qcar_mj.vehicle.laws`), against hand values."""

import math

import pytest

from qcar_mj.errors import InputError
from qcar_mj.vehicle.disturbance import (
    CoulombFriction,
    NoDisturbance,
    SinusoidalDisturbance,
    disturbance_from_config,
)
from qcar_mj.vehicle.laws import (
    anti_roll_force_N,
    suspension_force_N,
    tyre_margin_N,
    wheel_force_N,
)


def test_cubic_spring_and_piecewise_damper():
    # 18000 * 0.05 + 1000 * 0.05**3 = 900 + 0.125, no rate
    assert suspension_force_N(18_000.0, 1_000.0, 2500.0, 2200.0, 0.05, 0.0) == pytest.approx(
        900.125, rel=1e-15)  # fmt: skip
    assert suspension_force_N(18_000.0, 5e6, 0.0, 0.0, -0.1, 0.0) == pytest.approx(-6800.0)
    # extension (d' > 0) b_e, compression b_c
    assert suspension_force_N(0.0, 0.0, 2500.0, 2200.0, 0.0, 0.2) == pytest.approx(500.0)
    assert suspension_force_N(0.0, 0.0, 2500.0, 2200.0, 0.0, -0.2) == pytest.approx(-440.0)
    assert suspension_force_N(0.0, 0.0, 2500.0, 2200.0, 0.0, 0.0) == 0.0


def test_linear_and_unilateral_tyre():
    nan = math.nan
    # wheel 0.01 m above a road at 0.03 m: the tyre is compressed 0.02 m and pushes up
    # k_f 0.02 = 4000 N; the damper adds b_f (0.5 - 0.2) = 300 N against the motion
    assert wheel_force_N(100.0, 0.01, 0.5, 0.03, 0.2, 200_000.0, 1000.0, nan) == pytest.approx(
        100.0 + 4000.0 - 300.0)  # fmt: skip
    # unilateral: the same in contact (F = -3700 N < W), the load W passed on once airborne
    assert wheel_force_N(100.0, 0.01, 0.5, 0.03, 0.2, 200_000.0, 1000.0, 5000.0) == (
        pytest.approx(3800.0))  # fmt: skip
    lifted = wheel_force_N(0.0, 0.05, 0.0, 0.0, 0.0, 200_000.0, 0.0, 5000.0)
    assert lifted == -5000.0  # F = 10 kN > W: the tyre passes W on, the road pushes no more
    assert tyre_margin_N(0.05, 0.0, 0.0, 0.0, 200_000.0, 0.0, 5000.0) == -5000.0
    assert tyre_margin_N(0.0, 0.0, 0.0, 0.0, 200_000.0, 0.0, 5000.0) == 5000.0


def test_anti_roll_bar():
    gain = 25_000.0 / 1.242**2
    assert anti_roll_force_N(gain, 0.01) == pytest.approx(-gain * 0.01)


def test_disturbances_are_bounded_and_as_defined():
    assert NoDisturbance()(1.0, 0.3) == 0.0
    sine = SinusoidalDisturbance(amplitude_N=50.0, frequency_hz=2.0)
    assert sine(0.125, 0.0) == pytest.approx(50.0)  # sin(pi/2)
    assert sine.bound_N == 50.0
    friction = CoulombFriction(force_N=30.0, smoothing_velocity_m_per_s=0.01)
    assert friction(0.0, 0.01) == pytest.approx(-30.0 * math.tanh(1.0))
    assert abs(friction(0.0, 10.0)) <= friction.bound_N


def test_disturbance_config_errors_name_the_key():
    assert isinstance(disturbance_from_config({"type": "none"}), NoDisturbance)
    assert disturbance_from_config({"type": "coulomb", "force_N": 5.0}).force_N == 5.0
    with pytest.raises(InputError, match="unknown key 'amplitude'"):
        disturbance_from_config({"type": "sinusoidal", "amplitude": 1.0, "frequency_hz": 1})
    with pytest.raises(InputError, match="unknown type 'wind'"):
        disturbance_from_config({"type": "wind"})
    with pytest.raises(InputError, match="force_N must be >= 0"):
        CoulombFriction(force_N=-1.0)

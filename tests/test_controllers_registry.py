"""Tests of make_controller (qcar_mj.controllers.registry)."""

import json

import numpy as np
import pytest

from qcar_mj.controllers import (
    CONTROLLER_NAMES,
    Controller,
    HInfinityController,
    LQRController,
    PassiveController,
    SkyhookController,
    SlidingModeController,
    make_controller,
)
from qcar_mj.controllers.hinf_delay import DelayAwareHInfinityController
from qcar_mj.controllers.skyhook import skyhook_coefficient_N_s_per_m
from qcar_mj.errors import InputError
from qcar_mj.inputs.delay import ConstantDelay, SinusoidalDelay
from qcar_mj.vehicle.params import QuarterCarParams

NOMINAL = QuarterCarParams(m_s=550.0)
DELAY = SinusoidalDelay(0.015, 0.010, 0.5)


@pytest.mark.parametrize(
    ("name", "cls"),
    [
        ("passive", PassiveController),
        ("smc", SlidingModeController),
        ("hinf", HInfinityController),
        ("hinf-delay", DelayAwareHInfinityController),
        ("lqr", LQRController),
        ("skyhook", SkyhookController),
    ],
)
def test_each_name_builds_its_controller(name, cls):
    c = make_controller(name, NOMINAL, DELAY, {})
    assert isinstance(c, cls) and isinstance(c, Controller)
    assert c.name == name
    assert c.describe()["name"] == name
    json.dumps(c.describe())  # provenance goes into trajectory metadata as JSON
    assert set(CONTROLLER_NAMES) == {"passive", "smc", "hinf", "hinf-delay", "lqr", "skyhook"}


def test_smc_options_reach_the_controller():
    c = make_controller(
        "smc", NOMINAL, DELAY,
        {"k1": 2, "k4": 0.5, "boundary_layer": [0.01, 0.1, 0.01, 0.1], "z4_zu_sign": -1},
    )  # fmt: skip
    assert isinstance(c, SlidingModeController)
    assert c.settings.gains == (2.0, 1.0, 1.0, 0.5)
    assert c.settings.boundary_layer == (0.01, 0.1, 0.01, 0.1)
    assert c.settings.z4_zu_sign == -1.0
    assert c.settings.m_s_kg == (550.0,)
    assert c.delay_estimate is DELAY
    constant = make_controller("smc", NOMINAL, DELAY, {"delay_estimate_s": 0.02})
    assert constant.delay_estimate == ConstantDelay(0.02)


def test_hinf_gain_option_and_skyhook_options():
    c = make_controller("hinf", NOMINAL, DELAY, {"gain": [1, 2, 3, 4]})
    np.testing.assert_array_equal(c.K, [[1.0, 2.0, 3.0, 4.0]])
    sky = make_controller("skyhook", NOMINAL, DELAY, {"damping_ratio": 0.3})
    assert sky.c_sky_N_s_per_m == pytest.approx(skyhook_coefficient_N_s_per_m(NOMINAL, 0.3))
    lqr = make_controller("lqr", NOMINAL, DELAY, {"travel_limit_m": 0.05})
    assert lqr.design.limits.travel_m == 0.05


@pytest.mark.parametrize(
    ("name", "options", "needle"),
    [
        ("fuzzy", {}, "fuzzy"),
        ("smc", {"k5": 1.0}, "k5"),
        ("smc", {"k1": "one"}, "k1"),
        ("smc", {"k2": -1.0}, "k2"),
        ("smc", {"boundary_layer": [0.1, 0.2]}, "boundary_layer"),
        ("hinf", {"gain": [1, 2, 3]}, "gain"),
        ("hinf", {"gain": [1, 2, 3, 4], "travel_limit_m": 0.1}, "travel_limit_m"),
        ("lqr", {"travel_limit_m": -0.1}, "travel_limit_m"),
        ("passive", {"k1": 1.0}, "k1"),
        ("skyhook", {"c_sky_N_s_per_m": 1000.0, "damping_ratio": 0.5}, "damping_ratio"),
    ],
)
def test_errors_of_use_name_the_bad_input(name, options, needle):
    with pytest.raises(InputError, match=needle):
        make_controller(name, NOMINAL, DELAY, options)


@pytest.mark.parametrize("vehicle_name", ["half_car", "full_car"])
@pytest.mark.parametrize("name", ["hinf", "lqr"])
def test_linear_baselines_are_built_for_any_vehicle(vehicle_name, name):
    from qcar_mj.controllers import Measurement
    from qcar_mj.inputs.delay import NoDelay
    from qcar_mj.inputs.delay_queue import ActuatorQueues, DelayedActuator
    from qcar_mj.vehicle.model import load_vehicle

    vehicle = load_vehicle(vehicle_name).params
    c = make_controller(name, vehicle, DELAY, {"travel_limit_m": 0.1})
    n_c, n_d = vehicle.n_corners, len(vehicle.dofs)
    assert c.K.shape == (n_c, 2 * (n_d + n_c))
    assert c.design.scales.travel_m.tolist() == [0.1] * n_c
    settings = c.describe()
    json.dumps(settings)
    assert list(settings["design"]["K"]) == list(vehicle.corner_names)
    assert settings["nominal_params"]["dofs"] == list(vehicle.dofs)
    zeros = np.zeros(n_c)
    m = Measurement(0.0, zeros, zeros, zeros, zeros, zeros + 0.01, zeros, np.zeros(n_d),
                    np.zeros(n_d))  # fmt: skip
    u = c(m, ActuatorQueues([DelayedActuator(NoDelay()) for _ in range(n_c)]))
    # a road 1 cm up under every wheel: x has only the tyre deflections, -0.01 m
    np.testing.assert_allclose(u, -0.01 * c.K[:, n_d : n_d + n_c].sum(axis=1), rtol=1e-12)


def test_hinf_gain_option_for_several_corners():
    from qcar_mj.vehicle.model import load_vehicle

    half = load_vehicle("half_car").params
    rows = [[float(i + 8 * r) for i in range(8)] for r in range(2)]
    c = make_controller("hinf", half, DELAY, {"gain": rows})
    np.testing.assert_array_equal(c.K, rows)
    assert c.describe()["design"] == "gain given directly"
    assert "delay_margin" in c.describe()
    for bad, needle in (([1.0] * 8, "gain"), ([[1.0] * 8], "2 rows"), ([[1.0] * 7] * 2, "gain")):
        with pytest.raises(InputError, match=needle):
            make_controller("hinf", half, DELAY, {"gain": bad})

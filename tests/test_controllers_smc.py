"""Tests of the paper's sliding-mode law (qcar_mj.controllers.smc) against hand values."""

import math

import numpy as np
import pytest
from scipy.integrate import quad

from qcar_mj.controllers import Controller, Measurement
from qcar_mj.controllers.smc import SlidingModeController, SmcSettings
from qcar_mj.inputs.delay import ConstantDelay, NoDelay, SinusoidalDelay
from qcar_mj.inputs.delay_queue import ActuatorQueues, DelayedActuator
from qcar_mj.vehicle.params import QuarterCarParams

#: Nominal parameters of the controller: masses differ from the plant default (600, 60).
NOMINAL = QuarterCarParams(m_s=500.0, m_u=50.0)
#: The state of the hand-computed cases (m, m/s); z_r, ż_r must not matter.
STATE = Measurement.quarter_car(
    t_s=0.03, zs=0.02, zs_dot=-0.1, zu=-0.01, zu_dot=0.3, zr=0.5, zr_dot=-7.0
)


def _queue() -> ActuatorQueues:
    """Commands 100, -50, 30 N held from 0, 0.01, 0.02 s (history of the hand cases).

    With ĥ = 0.025 s at t = 0.03 s the window is [0.005, 0.03]:
    100 * 0.005 - 50 * 0.01 + 30 * 0.01 = 0.3 N s.
    """
    q = DelayedActuator(ConstantDelay(0.025))
    for t, u in ((0.0, 100.0), (0.01, -50.0), (0.02, 30.0)):
        q.push(t, u)
    return ActuatorQueues([q])


def _internals(c: SlidingModeController) -> dict[str, float]:
    return dict(zip(c.internal_names, c.internals()[:, 0], strict=True))


# Hand computation (paper gains, z_u = 0.3 N s, m̂_s = 500, m̂_u = 50):
#   z1 = 0.02; α1 = -sgn(0.02) = -1; z2 = -0.1 + 1 + 0.3/500 = 0.9006
#   z3 = -0.01; α2 = -sgn(-0.01) = +1; z4 = 0.3 - 1 + 0.3/50 = -0.694
#   u1 = 500 (-0.02 - 1) = -510; u2 = 50 (-0.01 + sgn(-0.694)) = -50.5; u = -560.5
# Gains k = (2, 3, 0.5, 4):
#   α1 = -2; z2 = 1.9006; α2 = 0.5; z4 = 0.3 - 0.5 + 0.006 = -0.194
#   u1 = 500 (-0.02 - 3) = -1510; u2 = 50 (-0.01 - 4) = -200.5; u = -1710.5
HAND_CASES = [
    pytest.param(
        {},
        dict(z1=0.02, z2=0.9006, z3=-0.01, z4=-0.694, alpha1=-1.0, alpha2=1.0,
             u1=-510.0, u2=-50.5),
        -560.5,
        id="paper-gains",
    ),
    pytest.param(
        dict(k1=2.0, k2=3.0, k3=0.5, k4=4.0),
        dict(z1=0.02, z2=1.9006, z3=-0.01, z4=-0.194, alpha1=-2.0, alpha2=0.5,
             u1=-1510.0, u2=-200.5),
        -1710.5,
        id="gain-overrides",
    ),
    pytest.param(
        # φ = (0.04 m, 2 m/s, 0.02 m, 1 m/s): sat(0.5) = 0.5 -> α1 = -0.5,
        # z2 = -0.1 + 0.5 + 0.0006 = 0.4006, sat(0.2003); α2 = 0.5, z4 = -0.194, sat = -0.194
        # u1 = 500 (-0.02 - 0.2003) = -110.15; u2 = 50 (-0.01 - 0.194) = -10.2
        dict(boundary_layer=(0.04, 2.0, 0.02, 1.0)),
        dict(z1=0.02, z2=0.4006, z3=-0.01, z4=-0.194, alpha1=-0.5, alpha2=0.5,
             u1=-110.15, u2=-10.2),
        -120.35,
        id="boundary-layer",
    ),
    pytest.param(
        # One φ = 0.05 for all: sat(0.4) -> α1 = -0.4, z2 = 0.3006 -> sat(6.012) = 1;
        # sat(-0.2) -> α2 = 0.2, z4 = 0.3 - 0.2 + 0.006 = 0.106 -> sat(2.12) = 1
        # u1 = 500 (-0.02 - 1) = -510; u2 = 50 (-0.01 + 1) = 49.5
        dict(boundary_layer=0.05),
        dict(z1=0.02, z2=0.3006, z3=-0.01, z4=0.106, alpha1=-0.4, alpha2=0.2,
             u1=-510.0, u2=49.5),
        -460.5,
        id="scalar-boundary-layer",
    ),
    pytest.param(
        # z4 with the sign of the paper's eq. (7): z4 = 0.3 - 1 - 0.006 = -0.706
        dict(z4_zu_sign=-1.0),
        dict(z1=0.02, z2=0.9006, z3=-0.01, z4=-0.706, alpha1=-1.0, alpha2=1.0,
             u1=-510.0, u2=-50.5),
        -560.5,
        id="z4-sign-of-eq7",
    ),
]  # fmt: skip


@pytest.mark.parametrize(("options", "expected", "u_expected"), HAND_CASES)
def test_law_matches_hand_computed_eq11(options, expected, u_expected):
    c = SlidingModeController(NOMINAL, ConstantDelay(0.025), **options)
    u = c(STATE, _queue())
    got = _internals(c)
    assert got["u_integral"] == pytest.approx(0.3, abs=1e-13)
    for name, value in expected.items():
        assert got[name] == pytest.approx(value, abs=1e-12), name
    assert u == pytest.approx(u_expected, abs=1e-10)
    assert u == got["u1"] + got["u2"]
    z = [expected[f"z{i}"] for i in range(1, 5)]
    assert got["V"] == pytest.approx(0.5 * sum(x * x for x in z), abs=1e-12)


def test_nominal_masses_are_used_not_the_plants():
    """With the plant's 600/60 kg the same history gives different z2, z4, u1, u2."""
    plant_massed = SlidingModeController(QuarterCarParams(), ConstantDelay(0.025))
    nominal = SlidingModeController(NOMINAL, ConstantDelay(0.025))
    nominal(STATE, _queue())
    plant_massed(STATE, _queue())
    a, b = _internals(nominal), _internals(plant_massed)
    assert b["z2"] == pytest.approx(-0.1 + 1.0 + 0.3 / 600.0, abs=1e-12)
    assert b["z4"] == pytest.approx(0.3 - 1.0 + 0.3 / 60.0, abs=1e-12)
    assert b["u1"] == pytest.approx(600.0 * (-0.02 - 1.0), abs=1e-10)
    assert b["u2"] == pytest.approx(60.0 * (-0.01 - 1.0), abs=1e-10)
    assert a["z2"] != b["z2"] and a["u1"] != b["u1"]


def test_reference_tracking_terms():
    """y_d = 0.01 m, ẏ_d = 0.2 m/s: z1 = 0.01, α1 = 0.2 - 1 = -0.8, z2 = -0.1 + 0.8 + 0.0006."""
    c = SlidingModeController(NOMINAL, ConstantDelay(0.025), reference=lambda t: (0.01, 0.2))
    c(STATE, _queue())
    got = _internals(c)
    assert got["z1"] == pytest.approx(0.01, abs=1e-15)
    assert got["alpha1"] == pytest.approx(-0.8, abs=1e-15)
    assert got["z2"] == pytest.approx(0.7006, abs=1e-12)
    assert got["u1"] == pytest.approx(500.0 * (-0.01 - 1.0), abs=1e-10)


def test_at_rest_gives_zero_because_sgn_of_zero_is_zero():
    c = SlidingModeController(QuarterCarParams(), NoDelay())
    rest = Measurement.quarter_car(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert c(rest, ActuatorQueues([DelayedActuator(NoDelay())])) == 0.0
    assert np.all(c.internals() == 0.0)
    # sgn(-1e-300) = -1: the relay switches at the smallest deflection
    tiny = Measurement.quarter_car(0.0, -1e-300, 0.0, 0.0, 0.0, 0.0, 0.0)
    c(tiny, ActuatorQueues([DelayedActuator(NoDelay())]))
    assert c.internals()[8, 0] == 1.0  # alpha1 = -k1 sgn(z1) = +1


def test_u_integral_is_the_integral_of_the_held_commands():
    """z_u from the queue against scipy quad over the ZOH signal, time-varying ĥ."""
    estimate = SinusoidalDelay(0.02, 0.012, 3.0, phase_rad=0.4)
    period = 0.004
    rng = np.random.default_rng(7)
    commands = rng.uniform(-800.0, 800.0, 60)
    times = period * np.arange(len(commands))

    def held(v: float) -> float:
        k = np.searchsorted(times, v, side="right") - 1
        return float(commands[k]) if k >= 0 else 0.0

    c = SlidingModeController(QuarterCarParams(), estimate)
    queue = DelayedActuator(estimate)
    checked = 0
    for k, (t, u) in enumerate(zip(times, commands, strict=True)):
        if k >= 3:
            c(Measurement.quarter_car(t, 0.01, 0.0, 0.0, 0.0, 0.0, 0.0), ActuatorQueues([queue]))
            lo = t - estimate.delay_s(t)
            points = [p for p in times if lo < p < t]
            reference, _ = quad(held, lo, t, points=points or None, limit=200, epsabs=1e-12)
            assert _internals(c)["u_integral"] == pytest.approx(reference, abs=1e-9)
            checked += 1
        queue.push(t, u)
    assert checked == len(commands) - 3


def test_protocol_describe_and_reset():
    c = SlidingModeController(NOMINAL, ConstantDelay(0.02), boundary_layer=0.1)
    assert isinstance(c, Controller)
    assert c.name == "smc"
    assert c.internal_names == (
        "z1", "z2", "z3", "z4", "V", "u_integral", "u1", "u2", "alpha1", "alpha2",
    )  # fmt: skip
    d = c.describe()
    assert d["k"] == [1.0, 1.0, 1.0, 1.0]
    assert d["m_s_kg"] == 500.0 and d["m_u_kg"] == 50.0
    assert d["boundary_layer"] == [0.1] * 4
    assert d["delay_estimate"]["type"] == "constant"
    assert d["sgn_zero"] == 0.0
    c(STATE, _queue())
    assert c.internals()[0, 0] != 0.0
    c.reset()
    assert np.all(c.internals() == 0.0)


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(k1=-1.0),
        dict(k2=math.nan),
        dict(boundary_layer=0.0),
        dict(boundary_layer=(0.1, 0.1)),
        dict(z4_zu_sign=0.5),
    ],
)
def test_bad_settings_raise(kwargs):
    with pytest.raises(ValueError):
        SlidingModeController(NOMINAL, NoDelay(), **kwargs)


def test_settings_are_frozen():
    s = SmcSettings(m_s_kg=600.0, m_u_kg=60.0)
    assert s.gains == (1.0, 1.0, 1.0, 1.0)
    with pytest.raises(AttributeError):
        s.k1_m_per_s = 2.0  # type: ignore[misc]

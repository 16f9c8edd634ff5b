"""Modes and MuJoCo's own linearisation (issue 16 part A): the analytic model against
MuJoCo's centred mjd_transitionFD, names from shapes, the closed loop, the CLI."""

import dataclasses
import json
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

import qcar_mj as qm
from qcar_mj.analysis.linearise import linearise, relative_difference
from qcar_mj.analysis.modes import (
    DELAY_MODE_NAME,
    Mode,
    analytic_modes,
    closed_loop_modes,
    compare_modes,
    modes_of,
    mujoco_modes,
)
from qcar_mj.cli import main
from qcar_mj.controllers.delay_margin import delayed_closed_loop_poles
from qcar_mj.controllers.linear_form import linear_feedback, static_feedback
from qcar_mj.controllers.linear_model import linear_vehicle
from qcar_mj.controllers.registry import make_controller
from qcar_mj.errors import InputError
from qcar_mj.inputs.delay import NoDelay
from qcar_mj.reference.cases import (
    CASE_H_K_ARB_FRONT_N_M_PER_RAD,
    CASE_H_K_ARB_REAR_N_M_PER_RAD,
    LINEARISATION_RTOL,
    linearisation_cases,
)
from qcar_mj.reference.validate import run_linearisation_case
from qcar_mj.vehicle.model import load_vehicle

BARS = {"k_arb_f": CASE_H_K_ARB_FRONT_N_M_PER_RAD, "k_arb_r": CASE_H_K_ARB_REAR_N_M_PER_RAD}
NAMES = {
    "quarter_car": ["heave", "wheel hop"],
    "half_car": ["heave", "pitch", "wheel hop r", "wheel hop f"],
    "full_car": ["heave", "roll", "pitch", "wheel hop r in phase", "wheel hop r anti-phase",
                 "wheel hop f in phase", "wheel hop f anti-phase"],
}  # fmt: skip


@pytest.fixture(scope="module")
def vehicles():
    return {name: load_vehicle(name) for name in NAMES}


def test_a_mode_is_its_eigenvalue():
    lam = complex(-3.0, 4.0)
    mode = Mode("analytic", "heave", lam, {"heave": 1.0})
    assert mode.natural_frequency_hz == pytest.approx(5.0 / (2 * math.pi))
    assert mode.damped_frequency_hz == pytest.approx(4.0 / (2 * math.pi))
    assert mode.damping_ratio == pytest.approx(0.6)


def test_a_single_mass_spring_damper_is_its_textbook_mode():
    # x'' + 2 ζ ω x' + ω² x = 0 on the state [x, x'], velocity row 1: one mode, ω and ζ.
    omega, zeta = 2 * math.pi * 1.5, 0.3
    A = np.array([[0.0, 1.0], [-(omega**2), -2 * zeta * omega]])
    params = qm.QuarterCarParams().vehicle()
    (mode,) = [m for m in modes_of(A, [1, 1], params, "analytic")]
    assert mode.natural_frequency_hz == pytest.approx(1.5, rel=1e-12)
    assert mode.damping_ratio == pytest.approx(zeta, rel=1e-12)
    assert mode.damped_frequency_hz == pytest.approx(1.5 * math.sqrt(1 - zeta**2), rel=1e-12)


@pytest.mark.parametrize("name", list(NAMES))
def test_mujoco_agrees_with_the_analytic_model(vehicles, name):
    vehicle = vehicles[name]
    lin = linearise(vehicle)
    A, B = lin.in_analytic_state()
    model = linear_vehicle(vehicle.params)
    assert relative_difference(model.A, A) <= LINEARISATION_RTOL
    assert relative_difference(model.B_u, B) <= LINEARISATION_RTOL
    comparison = compare_modes(analytic_modes(vehicle.params), mujoco_modes(lin))
    assert [a.name for a, _ in comparison.pairs] == NAMES[name]
    assert [m.name for _, m in comparison.pairs] == NAMES[name]
    assert comparison.max_relative_difference <= LINEARISATION_RTOL
    for a, m in comparison.pairs:
        assert max(abs(v) for v in a.shape.values()) == pytest.approx(1.0)
        for key, value in a.shape.items():
            assert m.shape[key] == pytest.approx(value, abs=1e-9)


def test_the_full_car_modes_are_those_the_outside_check_found(vehicles):
    # issue 16: bounce 1.540 Hz, roll 1.807, pitch 2.149, wheel hop 10.19-13.20 Hz
    f = {m.name: m.natural_frequency_hz for m in analytic_modes(vehicles["full_car"].params)}
    assert (round(f["heave"], 3), round(f["roll"], 3), round(f["pitch"], 3)) == (1.54, 1.807, 2.149)
    assert round(f["wheel hop r in phase"], 2) == 10.19
    assert round(f["wheel hop f anti-phase"], 2) == 13.20


def test_the_anti_roll_bars_enter_both_sides():
    plain, barred = load_vehicle("full_car"), load_vehicle("full_car", BARS)
    roll = {v: next(m for m in mujoco_modes(v) if m.name == "roll") for v in (plain, barred)}
    assert roll[barred].natural_frequency_hz > 1.1 * roll[plain].natural_frequency_hz
    lin = linearise(barred)
    assert relative_difference(linear_vehicle(barred.params).A,
                               lin.in_analytic_state()[0]) <= LINEARISATION_RTOL  # fmt: skip


def test_forward_differences_misstate_the_damping(vehicles):
    # the piecewise damper's slope is b_e on one side of ḋ = 0 and b_c on the other
    vehicle = vehicles["full_car"]
    forward = compare_modes(analytic_modes(vehicle.params), mujoco_modes(vehicle, centred=False))
    errors = [m.damping_ratio / a.damping_ratio - 1 for a, m in forward.pairs]
    assert min(errors) < -0.05 and max(errors) > 0.05
    model = linear_vehicle(vehicle.params)
    A = linearise(vehicle, centred=False).in_analytic_state()[0]
    assert relative_difference(model.A, A) > 1e3 * LINEARISATION_RTOL


def test_a_symmetric_damper_needs_no_centring():
    # with b_e = b_c the damper is linear: forward differences agree as well as centred ones
    vehicle = load_vehicle("quarter_car", {"b_e": 2350.0, "b_c": 2350.0})
    A = linearise(vehicle, centred=False).in_analytic_state()[0]
    assert relative_difference(linear_vehicle(vehicle.params).A, A) <= LINEARISATION_RTOL


def _lever_arm_edit(factor):
    def edit(model):
        tendon = "suspension_r" if model.ntendon == 2 else "suspension_rl"
        t = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TENDON, tendon)
        adr = int(model.tendon_adr[t])
        for w in range(adr, adr + int(model.tendon_num[t])):
            if model.joint(int(model.wrap_objid[w])).name == "chassis_pitch":
                model.wrap_prm[w] *= factor

    return edit


@pytest.mark.parametrize("case", linearisation_cases(), ids=lambda c: c.name)
def test_the_linearisation_cases_pass_and_have_teeth(case):
    assert run_linearisation_case(case).passed
    forward = run_linearisation_case(dataclasses.replace(case, centred=False))
    assert not forward.passed and forward.max_relative_error > 1e-3
    if case.model != "quarter_car":
        broken = run_linearisation_case(dataclasses.replace(case, model_edit=_lever_arm_edit(1.05)))
        assert not broken.passed and broken.max_relative_error > 1e-2
        same = dataclasses.replace(case, model_edit=_lever_arm_edit(1.0))
        assert run_linearisation_case(same).passed


def test_the_json_keeps_the_validate_contract():
    entry = run_linearisation_case(linearisation_cases()[0]).as_json()
    assert {"name", "max_error_zs", "max_error_zu", "order", "passed"} <= set(entry)
    assert entry["max_error_zs"] is None and entry["order"] is None and entry["passed"] is True


def test_native_damping_is_refused():
    vehicle = load_vehicle("quarter_car")
    vehicle.model.dof_damping[0] = 10.0
    with pytest.raises(InputError, match="dof_damping"):
        linearise(vehicle)


def test_closed_loop_without_delay_is_a_plus_bk(vehicles):
    params = vehicles["half_car"].params
    model = linear_vehicle(params)
    controller = make_controller("lqr", params, NoDelay())
    feedback = linear_feedback(controller, model)
    modes = closed_loop_modes(params, feedback)
    expected = np.linalg.eigvals(model.A + model.B_u @ controller.K)
    expected = sorted(expected[expected.imag >= 0], key=abs)
    assert np.allclose([m.eigenvalue for m in modes], expected, rtol=1e-10)


def test_closed_loop_with_delay_is_the_pade_closed_loop(vehicles):
    params = vehicles["quarter_car"].params
    model = linear_vehicle(params)
    controller = make_controller("hinf", params, NoDelay())
    modes = closed_loop_modes(params, linear_feedback(controller, model), 0.015, 4)
    poles = delayed_closed_loop_poles(model.A, model.B_u, controller.K, 0.015, 4)
    upper = poles[poles.imag >= -1e-9 * abs(poles)]
    assert np.allclose(sorted(abs(m.eigenvalue) for m in modes), sorted(abs(upper)), rtol=1e-9)
    vehicle_modes = [m for m in modes if not m.name.startswith(DELAY_MODE_NAME)]
    undelayed = closed_loop_modes(params, linear_feedback(controller, model))
    assert sorted(m.name for m in vehicle_modes) == sorted(m.name for m in undelayed)
    assert len(modes) > len(undelayed)  # the Padé states add modes of their own


def test_the_delayed_closed_loop_loses_stability_beyond_the_delay_margin(vehicles):
    # the quarter car's H∞ design has a delay margin of 13.5 ms (README): stable at 12 ms,
    # a mode with negative damping at 15 ms
    params = vehicles["quarter_car"].params
    model = linear_vehicle(params)
    controller = make_controller("hinf", params, NoDelay())
    margin = controller.delay_margin().delay_s
    assert 0.012 < margin < 0.015
    feedback = linear_feedback(controller, model)
    for delay_s, unstable in ((0.012, False), (0.015, True)):
        modes = closed_loop_modes(params, feedback, delay_s)
        assert any(m.damping_ratio < 0 for m in modes) is unstable


def test_skyhook_linear_form_is_its_law(vehicles):
    params = vehicles["full_car"].params
    model = linear_vehicle(params)
    controller = make_controller("skyhook", params, NoDelay())
    K = linear_feedback(controller, model).D_c
    rng = np.random.default_rng(1)
    x = rng.normal(size=model.n_states)
    zs_dot = model.J @ x[model.n_dofs + model.n_corners : 2 * model.n_dofs + model.n_corners]
    assert np.allclose(K @ x, -controller.c_sky_N_s_per_m * zs_dot, rtol=1e-12)
    assert static_feedback(K).A_c.shape == (0, 0)


def test_smc_has_no_linear_form(vehicles):
    params = vehicles["quarter_car"].params
    with pytest.raises(InputError, match="'smc' has no linear form"):
        linear_feedback(make_controller("smc", params, NoDelay()), linear_vehicle(params))


def test_api_modes(vehicles):
    result = qm.modes(vehicles["half_car"], "skyhook", delay_s=0.0)
    assert result.max_relative_difference <= LINEARISATION_RTOL
    assert {m.source for m in result.modes} == {"analytic", "mujoco", "closed_loop"}
    with pytest.raises(InputError, match="delay_s"):
        qm.modes("quarter_car", "lqr", delay_s=-1.0)


def test_cli_modes_json_contract(capsys):
    assert main(["modes", "full_car", "--controller", "lqr", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["max_relative_difference"] <= LINEARISATION_RTOL
    sources = {m["source"] for m in report["modes"]}
    assert sources == {"analytic", "mujoco", "closed_loop", "closed_loop_delay"}
    keys = {"source", "name", "natural_frequency_hz", "damped_frequency_hz", "damping_ratio",
            "shape"}  # fmt: skip
    assert all(keys <= set(m) for m in report["modes"])
    analytic = [m for m in report["modes"] if m["source"] == "analytic"]
    assert [m["name"] for m in analytic] == NAMES["full_car"]
    assert set(analytic[0]["shape"]) == {"heave", "pitch", "roll", "zu_fl", "zu_fr", "zu_rl",
                                         "zu_rr"}  # fmt: skip
    assert report["delay_s"] == 0.015


def test_cli_modes_text_and_a_vehicle_toml(capsys):
    toml = Path(qm.__file__).parent / "data" / "vehicles" / "half_car.toml"
    assert main(["modes", str(toml), "--controller", "passive"]) == 0
    out = capsys.readouterr().out
    assert "wheel hop f" in out and "mujoco f_n" in out and "closed loop with passive" in out


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["modes", "quarter_car", "--controller", "smc"], "smc"),
        (["modes", "no_such_car"], "no_such_car"),
        (["modes", "quarter_car", "--controller", "nope"], "nope"),
        (["modes", "quarter_car", "--delay-s", "-3"], "--delay-s"),
        (["modes", "quarter_car", "--delay-s", "2"], "--delay-s"),
        (["modes", "quarter_car", "--delay-s", "nan"], "--delay-s"),
    ],
)
def test_cli_modes_bad_input_exits_2_naming_it(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err


def test_model_show_prints_tyre_loads_and_frequencies(capsys):
    assert main(["model", "show", "quarter_car", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["corners"]["fl"]["static_tyre_load_N"] == pytest.approx(660 * 9.80665)
    names = [m["name"] for m in report["modes"]]
    assert names == ["heave", "wheel hop"]
    assert all(m["damped_frequency_hz"] < m["natural_frequency_hz"] for m in report["modes"])
    assert main(["model", "show", "full_car"]) == 0
    out = capsys.readouterr().out
    assert "static tyre load" in out and "wheel hop f anti-phase" in out and "undamped" in out

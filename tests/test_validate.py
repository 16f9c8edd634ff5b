"""The MuJoCo-SciPy check passes, and has teeth: breaking one side makes it fail."""

import contextlib
import dataclasses
import io
import json

import numpy as np
import pytest

from qcar_mj.cli import main
from qcar_mj.inputs.delay import ConstantDelay, SinusoidalDelay, StepDelay
from qcar_mj.inputs.tracks import CornerRoads, Tracks
from qcar_mj.reference.cases import (
    DECOUPLING_TOLERANCE_M,
    LINEARISATION_RTOL,
    RK4_MIN_ORDER,
    TOLERANCE_M,
    default_cases,
)
from qcar_mj.reference.multibody import MultibodySystem
from qcar_mj.reference.quarter_car import integrate_reference
from qcar_mj.reference.validate import CaseResult, format_table, observed_order, run_case
from qcar_mj.vehicle.params import VehicleParams

CASES = {case.name.split("_")[0]: case for case in default_cases()}

#: the tests of the one validation run (the module fixture below) on one xdist worker
#: (pyproject's ``--dist loadgroup``): run on both workers it cost 60-80 s on each
ONE_VALIDATION = pytest.mark.xdist_group("the validation run")


def test_observed_order_of_exact_powers():
    h = np.array([4e-3, 2e-3, 1e-3])
    assert observed_order(h, 3.0 * h**4) == pytest.approx(4.0)
    assert observed_order(h, [1e-9, 0.0, 1e-12]) is None


@pytest.fixture(scope="module")
def validation(tmp_path_factory):
    """``qcar-mj validate --json --rrd FILE`` run once: (exit code, report, recording)."""
    rrd = tmp_path_factory.mktemp("validate") / "validation.rrd"
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = main(["validate", "--json", "--rrd", str(rrd)])
    return code, json.loads(out.getvalue()), rrd


@ONE_VALIDATION
def test_the_validation_passes_with_the_stated_targets(validation):
    code, report, rrd = validation
    assert code == 0
    # The recording holds each case's MuJoCo - SciPy difference at the default timestep
    # (nm): a quarter car's signed, a car of several corners' worst corner's |Δ|.
    differences = _recorded_differences(rrd)
    # the linearisation cases (n1-n3) have no trajectory: null errors and order
    linearised = [c for c in report["cases"] if c["name"].startswith("n")]
    assert [c["name"][:2] for c in linearised] == ["n1", "n2", "n3"]
    for case in linearised:
        assert case["max_error_zs"] is None and case["max_error_zu"] is None
        assert case["order"] is None and case["passed"] is True
        assert case["max_relative_error"] <= LINEARISATION_RTOL == case["tolerance"] == 1e-9
        assert case["max_relative_difference_modes"] <= LINEARISATION_RTOL
    assert report["passed"] is True
    names = [c["name"] for c in report["cases"]]
    assert [n[0] for n in names[:17]] == list("abcdefghijkklmnnn")
    assert names[17:] == [
        "sine_gains_quarter_linear", "sine_gains_half_linear", "spectral_rms_quarter_iso_c"]
    for case in _trajectory_cases(report):
        zs_difference = 1e-9 * differences[f"/runs/{case['name']}/validation/positions"][:, 0]
        assert np.max(np.abs(zs_difference)) == pytest.approx(case["max_error_zs"], rel=1e-12)
        assert case["max_error_zs"] == max(case["max_error_zs_by_corner"].values())
    assert report["passed"] is True
    assert [c["name"][0] for c in _trajectory_cases(report)] == list("abcdefghijkklm")
    for case in _trajectory_cases(report):
        assert {"name", "max_error_zs", "max_error_zu", "order", "passed"} <= set(case)
        assert case["passed"]
        assert max(case["max_error_zs"], case["max_error_zu"]) <= case["tolerance_m"]
        assert case["tolerance_m"] <= TOLERANCE_M
        for dof in case["dofs"]:
            assert case[f"max_error_{dof}"] == case["errors_dofs"][dof][-1]
    orders = {c["name"].split("_")[0]: c["order"] for c in report["cases"]}
    assert orders["a"] >= RK4_MIN_ORDER and orders["b"] >= RK4_MIN_ORDER
    for letter in "defghijlm":
        assert orders[letter] >= RK4_MIN_ORDER
    by_name = {c["name"].split("_")[0]: c for c in report["cases"]}
    # (l): the wheel really leaves the road, and both sides find the same events
    assert by_name["l"]["tyre"] == "unilateral"
    assert by_name["l"]["tyre_events_mujoco"] == by_name["l"]["tyre_events_reference"] >= 10
    # (m): a full car's left wheels leave the road, and the multibody reference agrees
    assert by_name["m"]["tyre"] == "unilateral"
    assert by_name["m"]["tyre_events_mujoco"] == by_name["m"]["tyre_events_reference"] == 4
    assert by_name["m"]["dofs"] == ["heave", "pitch", "roll"]
    assert "tyre" not in by_name["a"] and "tyre" not in by_name["h"]  # linear: as before
    assert by_name["h"]["dofs"] == ["heave", "pitch", "roll"] and by_name["g"]["dofs"] == [
        "heave", "pitch"
    ]  # fmt: skip
    for letter in ("k1", "k2"):
        assert by_name[letter]["tolerance_m"] == DECOUPLING_TOLERANCE_M
    assert by_name["k2"]["max_error_roll"] <= DECOUPLING_TOLERANCE_M  # the roll stays 0


@ONE_VALIDATION
def test_the_recording_holds_every_number_printed_and_the_thresholds(validation):
    from rrd_contents import document, read_columns

    _, report, rrd = validation
    text = document(read_columns(rrd), "/summary/validation")
    rows = {line.split(" | ")[0].lstrip("| "): line for line in text.splitlines()
            if line.startswith("| ")}  # fmt: skip
    for case in report["cases"]:
        row = rows[case["name"]]
        if case.get("max_error_zs") is not None:  # a trajectory case: errors, order, tolerance
            assert f"| {case['max_error_zs']:.2e} | {case['max_error_zu']:.2e} |" in row
            for dof in ("heave", "pitch", "roll"):
                if dof in case["dofs"] and len(case["dofs"]) > 1:
                    assert f"{case[f'max_error_{dof}']:.2e}" in row, (case["name"], dof)
            if case["order"] is not None:
                assert f"{case['order']:.2f} (≥ {case['min_order']})" in row
            assert f"| {case['tolerance_m']:g} | yes |" in row
        else:  # the linearisation and frequency-domain cases: relative errors, tolerance
            assert f"| {case['max_relative_error']:.2e} |" in row
            assert f"| {case['tolerance']:g} |" in row and "| yes |" in row
    assert "errors at 4 / 2 / 1 ms" in text


def _trajectory_cases(report: dict) -> list[dict]:
    """The cases that compare trajectories (the linearisation and frequency-domain ones
    have no z errors)."""
    return [c for c in report["cases"] if c["max_error_zs"] is not None]


@ONE_VALIDATION
def test_the_frequency_cases_keep_the_contract(validation):
    _, report, _ = validation
    frequency = [c for c in report["cases"] if "max_relative_error" in c
                 and not c["name"].startswith("n")]  # n1-n3: the linearisation cases
    assert [c["name"] for c in frequency] == [
        "sine_gains_quarter_linear", "sine_gains_half_linear", "spectral_rms_quarter_iso_c"]
    for case in frequency:
        assert case["max_error_zs"] is None and case["max_error_zu"] is None
        assert case["order"] is None and case["passed"] is True
        assert case["max_relative_error"] <= case["tolerance"]


@ONE_VALIDATION
def test_mujoco_locates_every_damper_kink_of_every_corner(validation):
    # With several corners, MuJoCo ends a step at each corner's ḋ = 0, the earliest first;
    # the reference ends a piece at each (also those within one of its steps).
    _, report, _ = validation
    counted = [c for c in report["cases"] if c.get("damper_kinks_reference") is not None]
    assert {c["name"][0] for c in counted} == set("ghijm")
    for case in counted:
        assert case["damper_kinks_mujoco"] == case["damper_kinks_reference"], case["name"]
    assert sum(c["damper_kinks_reference"] for c in counted) > 100


def _recorded_differences(path) -> dict[str, np.ndarray]:
    from rerun.chunk import RrdReader

    reader = RrdReader(path)
    (store,) = reader.recordings()
    out: dict[str, list] = {}
    for chunk in reader.stream(store=store).to_chunks():
        if chunk.entity_path.endswith("/validation/positions") and not chunk.is_static:
            batch = chunk.to_record_batch()
            out.setdefault(chunk.entity_path, []).extend(
                batch.column(batch.schema.get_field_index("Scalars:scalars")).to_pylist()
            )
    return {k: np.array(v) for k, v in out.items()}


def _reference_change(case, **changes):
    t = np.linspace(0.0, case.duration_s, 501)
    a = integrate_reference(case.params, case.road, t)
    b = integrate_reference(case.params.replace(**changes), case.road, t)
    return float(np.max(np.abs(a.zs - b.zs)))


def test_the_nonlinear_terms_of_case_c_matter_far_beyond_the_tolerance():
    case = CASES["c"]
    assert _reference_change(case, k_n1=0.0) > 1000 * TOLERANCE_M
    mean = 0.5 * (case.params.b_e + case.params.b_c)
    assert _reference_change(case, b_e=mean, b_c=mean) > 1000 * TOLERANCE_M


@pytest.mark.parametrize("letter", ["b", "c"])
def test_dropping_the_cubic_term_in_mujoco_fails(letter):
    case = CASES[letter]
    broken = dataclasses.replace(case, params=case.params.replace(k_n1=0.0))
    assert not run_case(case, mujoco_case=broken).passed


def test_a_symmetric_damper_in_mujoco_fails_case_c():
    case = CASES["c"]
    broken = dataclasses.replace(case, params=case.params.replace(b_e=case.params.b_c))
    assert not run_case(case, mujoco_case=broken).passed


def test_shifting_the_delay_by_one_control_period_in_mujoco_fails_case_d():
    case = CASES["d"]
    period = 1.0 / case.control_rate_hz
    shifted = dataclasses.replace(case.delay, mean_s=case.delay.mean_s + period)
    result = run_case(case, mujoco_case=dataclasses.replace(case, delay=shifted))
    assert not result.passed and result.max_error_zs > 100 * TOLERANCE_M


def test_locating_the_damper_kinks_is_what_keeps_rk4_fourth_order():
    case = CASES["c"]
    located = run_case(case)
    stepped_over = run_case(dataclasses.replace(case, locate_damper_kinks=False))
    assert located.order >= RK4_MIN_ORDER
    assert stepped_over.order < 2.5 and not stepped_over.passed
    assert stepped_over.max_error_zs > 10 * located.max_error_zs


# -- the multi-corner cases have teeth: breaking the MuJoCo side alone fails them ------------

#: A broken side must miss the other side by more than this factor times the case's
#: tolerance: far beyond the discretisation error of the unbroken case (below 1e-8 m at
#: 1 ms, a hundredth of the tolerance; 4.1e-8 m in case m, whose 1 m bump is short).
BROKEN_FACTOR = 100


def _at_default_timestep(case):
    """The case at its default timestep alone: a broken side shows there, and the order
    study of the unbroken case is in the validation run."""
    return dataclasses.replace(case, timesteps_s=(case.default_timestep_s,))


def _passed_in_validation(validation, name) -> bool:
    _, report, _ = validation
    return next(c for c in report["cases"] if c["name"] == name)["passed"]


def _wrap(model, tendon: str, joint: str) -> int:
    """The index in ``wrap_prm`` of ``joint`` in the fixed tendon ``tendon``."""
    tendon_id, joint_id = model.tendon(tendon).id, model.joint(joint).id
    first, count = int(model.tendon_adr[tendon_id]), int(model.tendon_num[tendon_id])
    (wrap,) = [w for w in range(first, first + count) if model.wrap_objid[w] == joint_id]
    return wrap


def _broken(case, mujoco_case):
    result = run_case(_at_default_timestep(case), _at_default_timestep(mujoco_case))
    worst = max(result.max_error_zs, result.max_error_zu)
    return result, worst


@ONE_VALIDATION
def test_flipping_one_pitch_lever_arm_in_mujoco_fails_case_g(validation):
    # The rear tendon then measures its deflection with the wrong pitch arm while the
    # plant still pushes with the right one: a non-conservative coupling that makes the car
    # unstable (it diverges after 1.2 s), so the first second is compared.
    case = dataclasses.replace(CASES["g"], duration_s=1.0)

    def flip_rear_pitch_arm(model):
        model.wrap_prm[_wrap(model, "suspension_r", "chassis_pitch")] *= -1.0

    result, worst = _broken(case, dataclasses.replace(case, model_edit=flip_rear_pitch_arm))
    assert _passed_in_validation(validation, case.name)
    assert not result.passed and worst > BROKEN_FACTOR * case.tolerance_m


@ONE_VALIDATION
def test_dropping_the_wheelbase_delay_in_mujoco_fails_case_g(validation):
    case = CASES["g"]
    corners = case.vehicle_params.corner_names
    unshifted = CornerRoads(corners, (case.road, case.road), Tracks(case.road))
    result, worst = _broken(case, dataclasses.replace(case, road=unshifted))
    assert _passed_in_validation(validation, case.name)
    assert not result.passed and worst > BROKEN_FACTOR * case.tolerance_m


@ONE_VALIDATION
def test_an_anti_roll_bar_on_one_wheel_only_in_mujoco_fails_case_h(validation):
    case = CASES["h"]

    def drop_the_right_wheel_from_the_front_bar(model):
        model.wrap_prm[_wrap(model, "anti_roll_f", "wheel_fr_z")] = 0.0

    broken = dataclasses.replace(case, model_edit=drop_the_right_wheel_from_the_front_bar)
    result, worst = _broken(case, broken)
    assert _passed_in_validation(validation, case.name)
    assert not result.passed and worst > BROKEN_FACTOR * case.tolerance_m


@ONE_VALIDATION
def test_the_decoupling_cases_fail_when_the_mujoco_side_couples(validation):
    k1, k2 = CASES["k1"], CASES["k2"]
    coupled = dataclasses.replace(k1, params=k1.params.replace(i_pitch=1.05 * k1.params.i_pitch))
    _, worst = _broken(k1, coupled)
    assert _passed_in_validation(validation, k1.name) and worst > BROKEN_FACTOR * k1.tolerance_m
    lopsided = dataclasses.replace(k2, params=k2.params.replace(k_s1_fl=1.05 * 30_000.0))
    result, worst = _broken(k2, lopsided)
    assert _passed_in_validation(validation, k2.name) and worst > BROKEN_FACTOR * k2.tolerance_m
    assert result.max_error_dofs["roll"] > BROKEN_FACTOR * k2.tolerance_m  # it rolls


# -- case (m): the full car's unilateral tyres, with teeth on either side ----------------


@ONE_VALIDATION
def test_a_linear_tyre_in_mujoco_fails_case_m(validation):
    case = CASES["m"]
    result, _ = _broken(case, dataclasses.replace(case, tyre="linear"))
    assert _passed_in_validation(validation, case.name)
    # the linear tyre holds the wheels down: measured 0.10 m in z_u at 1 ms
    assert not result.passed and result.max_error_zu > 1e-2


@ONE_VALIDATION
def test_a_wrong_static_load_in_the_multibody_reference_fails_case_m(validation, monkeypatch):
    true = MultibodySystem.static_tyre_loads_N
    monkeypatch.setattr(MultibodySystem, "static_tyre_loads_N", lambda self: 0.95 * true(self))
    case = CASES["m"]
    result, worst = _broken(case, case)
    assert _passed_in_validation(validation, case.name)
    assert not result.passed and worst > BROKEN_FACTOR * case.tolerance_m  # measured 4.9e-3 m


@ONE_VALIDATION
def test_a_wrong_static_load_in_mujoco_fails_case_m(validation, monkeypatch):
    # VehicleParams.static_tyre_loads_N feeds the plant only: the reference computes its own.
    true = VehicleParams.static_tyre_loads_N
    monkeypatch.setattr(VehicleParams, "static_tyre_loads_N", lambda self: 0.95 * true(self))
    case = CASES["m"]
    result, worst = _broken(case, case)
    assert _passed_in_validation(validation, case.name)
    assert not result.passed and worst > BROKEN_FACTOR * case.tolerance_m  # measured 4.9e-3 m


def test_without_locating_lift_off_case_m_loses_its_order():
    case = CASES["m"]
    result = run_case(case, dataclasses.replace(case, locate_tyre_events=False))
    assert not result.passed  # measured: 6.1e-6 m at 1 ms, order 1.89
    assert result.order < 3.0


def test_per_corner_delays_are_each_corners_own():
    # A different delay profile at each corner, time-varying, constant and stepped (up at
    # 0.3 s: commands are applied again; down at 0.7 s: some are never applied). Checked
    # for accuracy at the default timestep: with four jump instants per control period the
    # observed order over 4/2/1 ms is not RK4's (see `default_cases`, case j).
    case = dataclasses.replace(CASES["j"], duration_s=1.0, delay=(
        SinusoidalDelay(mean_s=0.015, amplitude_s=0.010, frequency_hz=0.5),
        SinusoidalDelay(mean_s=0.020, amplitude_s=0.008, frequency_hz=1.2, phase_rad=1.0),
        ConstantDelay(0.025),
        StepDelay(times_s=(0.0, 0.3, 0.7), delays_s=(0.010, 0.030, 0.005)),
    ))  # fmt: skip
    own = run_case(_at_default_timestep(case))
    assert max(own.max_error_zs, own.max_error_zu) <= case.tolerance_m
    fl, fr, rl, rr = case.delay
    swapped = dataclasses.replace(case, delay=(fr, fl, rl, rr))
    _, worst = _broken(case, swapped)
    assert worst > BROKEN_FACTOR * case.tolerance_m


def test_the_table_shows_each_chassis_dof_the_case_has():
    def result(name, dofs, corners):
        errors = tuple((4e-7, 2e-8, 1e-9) for _ in dofs)
        return CaseResult(
            name=name, description="", timesteps_s=(0.004, 0.002, 0.001),
            errors_zs_m=(4e-7, 2e-8, 1e-9), errors_zu_m=(5e-7, 3e-8, 2e-9), order=4.0,
            min_order=RK4_MIN_ORDER, tolerance_m=TOLERANCE_M, reference_error_estimate_m=None,
            elapsed_s=1.5, dofs=dofs, errors_dofs=errors, corners=corners,
            errors_zs_corners_m=(1e-9,) * len(corners), errors_zu_corners_m=(2e-9,) * len(corners),
        )  # fmt: skip

    table = format_table([result("quarter", ("heave",), ("fl",)),
                          result("full", ("heave", "pitch", "roll"), ("fl", "fr", "rl", "rr"))])
    header, _, quarter, full = table.splitlines()
    assert "heave (m)" in header and "pitch (rad)" in header and "roll (rad)" in header
    assert quarter.count("—") == 2 and "—" not in full  # pitch and roll: the quarter car has none
    assert full.count("| yes |") == 1 and full.endswith("| 1.5 |")

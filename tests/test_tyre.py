"""The unilateral tyre: its law, its static load, its lift-off events in the exact
driver, the reference and the validation case (with teeth), the metrics, and the
engines that refuse it."""

import dataclasses
import math

import mujoco
import numpy as np
import pytest

from qcar_mj.analysis import metrics
from qcar_mj.analysis.batch_metrics import metrics_of_trajectory
from qcar_mj.controllers.open_loop import PassiveController
from qcar_mj.errors import InputError
from qcar_mj.experiment import build_controller, run_scenario
from qcar_mj.inputs.roads import BumpRoad, FlatRoad, SineRoad
from qcar_mj.inputs.tracks import Tracks
from qcar_mj.reference import quarter_car
from qcar_mj.reference.cases import RK4_MIN_ORDER, TOLERANCE_M, ValidationCase, default_cases
from qcar_mj.reference.multibody import (
    MultibodySystem,
    corner_road_inputs,
    integrate_multibody,
)
from qcar_mj.reference.quarter_car import integrate_reference
from qcar_mj.reference.validate import run_case
from qcar_mj.scenarios import load_scenario, parse_scenario
from qcar_mj.sim.batch import BatchRun, run_batch
from qcar_mj.sim.settings import SimSettings
from qcar_mj.sim.simulate import simulate
from qcar_mj.studies.tyre import compare_tyres, with_tyre
from qcar_mj.vehicle.laws import tyre_margin_N, wheel_force_N
from qcar_mj.vehicle.model import TYRE_NUMERIC, load_vehicle
from qcar_mj.vehicle.params import AntiRollBar, CornerParams, QuarterCarParams, VehicleParams
from qcar_mj.vehicle.plant import Plant

G = 9.80665  # m/s^2, written out again here
#: Scenario 3's road, on which the default passive car's wheel leaves the road.
LIFT_OFF_ROAD = SineRoad(amplitude_m=0.2, frequency_hz=3.0)
CASE_L = next(c for c in default_cases() if c.name.startswith("l_"))
CASE_M = next(c for c in default_cases() if c.name.startswith("m_"))
#: The multibody and the quarter-car references on a one-corner, heave-only car with the
#: unilateral tyre: the same equations and events by DOP853 at rtol 1e-12 (measured 1.6e-15
#: m); the lift-off instants to 1e-12 s.
REFERENCES_AGREEMENT = 1e-12


def _short(**kwargs):
    return SimSettings(duration_s=2.0, control_rate_hz=250.0, timestep_s=1e-3, **kwargs)


# --- the law and the static load ---------------------------------------------------------


def test_the_law_by_hand():
    def passed_on(f):  # the dynamic force the tyre passes on, F = k_f (z_u - z_r), k_f 1 N/m
        return -wheel_force_N(0.0, f, 0.0, 0.0, 0.0, 1.0, 0.0, 1000.0)

    assert passed_on(-300.0) == -300.0  # compressed: linear
    assert passed_on(700.0) == 700.0  # unloading, still in contact
    assert passed_on(2500.0) == 1000.0  # airborne: W passed on
    assert tyre_margin_N(700.0, 0.0, 0.0, 0.0, 1.0, 0.0, 1000.0) == 300.0  # contact force
    assert tyre_margin_N(2500.0, 0.0, 0.0, 0.0, 1.0, 0.0, 1000.0) == -1500.0  # airborne
    assert tyre_margin_N(-300.0, 0.0, 0.0, 0.0, 1.0, 0.0, 1000.0) == 1300.0


def test_static_tyre_loads_from_the_masses():
    quarter = load_vehicle("quarter_car").params
    assert quarter.static_tyre_loads_N() == pytest.approx([(600.0 + 60.0) * G], rel=1e-15)
    assert quarter.static_tyre_loads_N()[0] == pytest.approx(6472.389, abs=1e-3)
    for name in ("half_car", "full_car"):
        p = load_vehicle(name).params
        loads = p.static_tyre_loads_N()
        total = (p.m_s + sum(c.m_u for c in p.corners)) * G
        assert loads.sum() == pytest.approx(total, rel=1e-12)
        shares = p.static_sprung_shares_kg()
        for load, share, c in zip(loads, shares, p.corners, strict=True):
            assert load == pytest.approx((share + c.m_u) * G, rel=1e-15)


def test_half_car_loads_follow_the_lever_rule():
    p = load_vehicle("half_car").params
    front, rear = p.corners
    a, b = front.x_m, -rear.x_m
    loads = p.static_tyre_loads_N()
    # a rigid beam on two supports is statically determinate: the lever rule
    assert loads[0] == pytest.approx((p.m_s * b / (a + b) + front.m_u) * G, rel=1e-9)
    assert loads[1] == pytest.approx((p.m_s * a / (a + b) + rear.m_u) * G, rel=1e-9)


def _loads_by_the_reference(params: VehicleParams) -> np.ndarray:
    system = MultibodySystem(params, [FlatRoad()] * params.n_corners, tyre="unilateral")
    return system.static_loads


def test_the_multibody_reference_computes_the_plants_static_loads():
    full = load_vehicle("full_car").params
    cars = [load_vehicle(name).params for name in ("quarter_car", "half_car")]
    cars += [full, CASE_M.params]  # the full car without and with (case m's) anti-roll bars
    for p in cars:
        mine = _loads_by_the_reference(p)
        assert mine == pytest.approx(p.static_tyre_loads_N(), rel=1e-12)
    # the bundled full car, by hand: each axle's lever-rule load, split evenly left/right
    front, _, rear, _ = full.corners
    a, b = front.x_m, -rear.x_m
    expected = [(full.m_s * b / (a + b) / 2 + front.m_u) * G] * 2 + [
        (full.m_s * a / (a + b) / 2 + rear.m_u) * G] * 2  # fmt: skip
    assert _loads_by_the_reference(full) == pytest.approx(expected, rel=1e-12)
    assert _loads_by_the_reference(full)[0] == pytest.approx(3254.862, abs=1e-3)


def _asymmetric_full_car() -> VehicleParams:
    """A full car with no symmetry, anti-roll bars included (test values)."""
    return VehicleParams(
        m_s=1100.0, dofs=("heave", "pitch", "roll"), i_pitch=900.0, i_roll=400.0,
        i_yaw=1250.0,
        corners=tuple(CornerParams(name, x_m=x, y_m=y, m_u=m, k_s1=k, k_n1=0.0, b_e=1500.0,
                                   b_c=1500.0, k_f=kf, b_f=0.0)
                      for name, x, y, m, k, kf in (
                          ("fl", 1.1, 0.7, 30.0, 28e3, 2.0e5), ("fr", 1.1, -0.6, 35.0, 35e3, 1.7e5),
                          ("rl", -1.3, 0.65, 50.0, 31e3, 1.9e5),
                          ("rr", -1.2, -0.6, 45.0, 36e3, 2.1e5))),
        anti_roll_bars=(AntiRollBar("f", "fl", "fr", 2e4), AntiRollBar("r", "rl", "rr", 1e4)),
    )  # fmt: skip


def test_the_reference_static_loads_balance_an_asymmetric_car():
    # Four supports are statically indeterminate, but the loads must still balance the
    # weights: the sum, and the pitch and roll moments about the centre of mass.
    p = _asymmetric_full_car()
    loads = _loads_by_the_reference(p)
    m_u = np.array([c.m_u for c in p.corners])
    x = np.array([c.x_m for c in p.corners])
    y = np.array([c.y_m for c in p.corners])
    assert loads.sum() == pytest.approx((p.m_s + m_u.sum()) * G, rel=1e-12)
    assert loads @ x == pytest.approx(G * m_u @ x, abs=1e-9 * loads.sum())
    assert loads @ y == pytest.approx(G * m_u @ y, abs=1e-9 * loads.sum())
    assert np.all(loads > 0.0) and np.ptp(loads) > 100.0  # the corners carry different loads
    # the plant's own computation (its lever-rule shares missed the bars' load at rest and
    # the wheels' settlement here: 0.24 % without bars, 2.6 % with them)
    assert p.static_tyre_loads_N() == pytest.approx(loads, rel=1e-9)
    assert not np.allclose((p.static_sprung_shares_kg() + m_u) * G, loads, rtol=1e-3)


def test_one_corner_unilateral_multibody_is_the_quarter_car_reference():
    t = np.linspace(0.0, 2.0, 501)
    a = integrate_reference(QuarterCarParams(), LIFT_OFF_ROAD, t, tyre="unilateral")
    b = integrate_multibody(QuarterCarParams().vehicle(), [LIFT_OFF_ROAD], t, tyre="unilateral")
    for name in ("zs", "zu", "zs_dot", "zu_dot"):
        difference = np.max(np.abs(getattr(a, name) - getattr(b, name)[:, 0]))
        assert difference <= REFERENCES_AGREEMENT, (name, difference)
    assert len(b.tyre_events_s) == len(a.tyre_events_s) == 12
    assert b.tyre_events_s == pytest.approx(a.tyre_events_s, abs=REFERENCES_AGREEMENT)
    assert set(b.tyre_event_corners) == {"fl"}
    linear = integrate_multibody(QuarterCarParams().vehicle(), [LIFT_OFF_ROAD], t)
    assert linear.tyre_events_s == () and np.max(np.abs(linear.zu - b.zu)) > 0.05


@pytest.mark.parametrize("model", ["half_car", "full_car"])
def test_unilateral_half_and_full_cars_match_the_multibody_reference(model):
    # Scenario 3's road on both tracks at 20 m/s: every wheel leaves the road three times
    # in 1 s (a full car's left and right wheels together: one event each time).
    case = ValidationCase(
        model, "", load_vehicle(model).params, Tracks(LIFT_OFF_ROAD, speed_m_per_s=20.0),
        1.0, timesteps_s=(1e-3,), model=model, tyre="unilateral",
    )  # fmt: skip
    result = run_case(case)
    assert max(result.max_error_zs, result.max_error_zu) <= TOLERANCE_M  # measured 4.6e-8 m
    assert result.tyre_events_mujoco == result.tyre_events_reference == 12
    assert result.kinks_mujoco == result.kinks_reference


# --- the option ----------------------------------------------------------------------


def test_the_option_lives_in_the_model_file_and_reads_back():
    linear = load_vehicle("quarter_car")
    assert linear.params.tyre == "linear"
    assert linear.numeric(TYRE_NUMERIC) is None  # the bundled file has no such numeric
    unilateral = load_vehicle("quarter_car", {"tyre": "unilateral"})
    assert unilateral.params.tyre == "unilateral"
    assert unilateral.numeric(TYRE_NUMERIC) == 1.0
    assert "tyre" not in unilateral.params.flat_dict()  # the flat mapping stays numeric
    full = load_vehicle("full_car", {"tyre": "unilateral", "m_s": 1300.0})
    assert full.params.tyre == "unilateral" and full.params.m_s == 1300.0


def test_a_bad_tyre_is_an_input_error_naming_it():
    with pytest.raises(InputError, match="tyre"):
        load_vehicle("quarter_car", {"tyre": "bouncy"})
    with pytest.raises(InputError, match="tyre"):
        parse_scenario({"vehicle": {"tyre": 1.0}})


def test_a_scenario_file_sets_the_tyre():
    scenario = parse_scenario({"vehicle": {"model": "half_car", "tyre": "unilateral"}})
    assert scenario.plant().params.tyre == "unilateral"
    assert with_tyre(load_scenario("paper-3"), "unilateral").plant().params.tyre == "unilateral"
    assert load_scenario("paper-3").plant().params.tyre == "linear"


# --- the MuJoCo plant ---------------------------------------------------------------------


@pytest.mark.parametrize("tyre", ["linear", "unilateral"])
def test_the_passive_callback_clips_by_hand(tyre):
    vehicle = load_vehicle("quarter_car", {"tyre": tyre})
    p = QuarterCarParams()
    model, data = vehicle.model, mujoco.MjData(vehicle.model)
    corner = vehicle.corners[0]
    road = BumpRoad()
    plant = Plant.for_vehicle(vehicle, road)
    zs, zu, zu_dot = 0.01, 0.05, 0.4  # the wheel 5 cm above its rest on a flat stretch
    data.qpos[vehicle.chassis_qpos_adr[0]], data.qpos[corner.wheel_qpos_adr] = zs, zu
    data.qvel[corner.wheel_dof_adr] = zu_dot
    with plant.installed(data):
        mujoco.mj_forward(model, data)
    d, d_dot = zs - zu, -zu_dot
    suspension = p.k_s1 * d + p.k_n1 * d**3 + p.b_c * d_dot
    z_r, z_r_dot = road(0.0)
    dynamic = p.k_f * (zu - z_r) + p.b_f * (zu_dot - z_r_dot)
    load = (p.m_s + p.m_u) * G
    assert dynamic > load  # the state is one where a real wheel is in the air
    expected = suspension - (load if tyre == "unilateral" else dynamic)
    assert data.qfrc_passive[corner.wheel_dof_adr] == pytest.approx(expected, rel=1e-12)


def test_no_lift_off_means_the_linear_run():
    vehicle = load_vehicle("quarter_car", {"tyre": "unilateral"})
    run = simulate(vehicle, BumpRoad(), PassiveController(), settings=_short())
    linear = simulate(load_vehicle("quarter_car"), BumpRoad(), PassiveController(),
                      settings=_short())  # fmt: skip
    assert run.diagnostics["tyre_events_located"] == 0
    np.testing.assert_allclose(run.zu, linear.zu, rtol=0.0, atol=1e-14)


def test_the_wheel_lifts_off_and_every_event_is_located():
    vehicle = load_vehicle("quarter_car", {"tyre": "unilateral"})
    run = simulate(vehicle, LIFT_OFF_ROAD, PassiveController(), settings=_short())
    linear = simulate(load_vehicle("quarter_car"), LIFT_OFF_ROAD, PassiveController(),
                      settings=_short())  # fmt: skip
    reference = integrate_reference(QuarterCarParams(), LIFT_OFF_ROAD, run.t, tyre="unilateral")
    assert run.diagnostics["tyre_events_located"] == len(reference.tyre_events_s) == 12
    assert np.max(np.abs(run.zu - linear.zu)) > 0.05  # the law changes the motion
    assert run.metadata["tyre"] == "unilateral"
    assert run.metadata["static_tyre_loads_N"] == pytest.approx([6472.389], abs=1e-3)


def test_the_batch_engine_runs_the_unilateral_tyre():
    """Without its events located (the batch steps across them, as across damper kinks):
    close to the exact driver, and far from the linear tyre."""
    scenario = with_tyre(load_scenario("paper-3"), "unilateral")
    linear = load_scenario("paper-3")
    for controller in ("passive", "skyhook"):
        runs = [BatchRun(s.plant().params, s.corner_roads(), s.delays,
                         build_controller(s, controller), s.settings)
                for s in (scenario, linear)]  # fmt: skip
        batch, batch_linear = run_batch(scenario.model, runs)
        exact = run_scenario(scenario, controller)
        for key in ("airborne_time_fraction", "rms_sprung_acc", "ise_suspension",
                    "peak_tyre_load_ratio"):  # fmt: skip
            assert batch.metrics[key] == pytest.approx(exact.metrics[key], rel=0.02), key
        assert exact.metrics.airborne_time_fraction > 0.2
        assert abs(batch.metrics.ise_suspension - batch_linear.metrics.ise_suspension) > (
            0.05 * batch_linear.metrics.ise_suspension)  # fmt: skip


def test_half_and_full_cars_take_the_option():
    road = Tracks(LIFT_OFF_ROAD, speed_m_per_s=20.0)  # the rear meets it wheelbase / 20 later
    settings = SimSettings(duration_s=1.0, timestep_s=1e-3)
    for model in ("half_car", "full_car"):
        vehicle = load_vehicle(model, {"tyre": "unilateral"})
        linear = load_vehicle(model)
        run = simulate(vehicle, road, PassiveController(), settings=settings)
        run_linear = simulate(linear, road, PassiveController(), settings=settings)
        assert run.diagnostics["tyre_events_located"] >= 2 * vehicle.params.n_corners
        m = metrics.compute_metrics(run, vehicle.params)
        m_linear = metrics.compute_metrics(run_linear, linear.params)
        for c in vehicle.corner_names:
            assert m[f"airborne_time_fraction_{c}"] > 0.0
            assert m_linear[f"airborne_time_fraction_{c}"] > 0.0
        assert np.max(np.abs(run.zu - run_linear.zu)) > 0.01


# --- the validation case and its teeth -------------------------------------------------


def test_case_l_passes_at_fourth_order():
    result = run_case(CASE_L)
    assert result.passed
    assert max(result.max_error_zs, result.max_error_zu) < 1e-7  # measured 7.9e-9 m
    assert result.order >= RK4_MIN_ORDER
    assert result.tyre_events_mujoco == result.tyre_events_reference == 12


def test_a_linear_tyre_in_mujoco_fails_case_l():
    result = run_case(CASE_L, dataclasses.replace(CASE_L, tyre="linear"))
    assert not result.passed and result.max_error_zu > 1e-2


def test_a_wrong_static_load_in_mujoco_fails_case_l(monkeypatch):
    true = VehicleParams.static_tyre_loads_N
    monkeypatch.setattr(VehicleParams, "static_tyre_loads_N", lambda self: 0.95 * true(self))
    result = run_case(CASE_L)
    assert not result.passed and result.max_error_zu > 100 * TOLERANCE_M


def test_a_wrong_static_load_in_the_reference_fails_case_l(monkeypatch):
    monkeypatch.setattr(quarter_car, "G_N_M_PER_S2", 0.95 * G)
    result = run_case(CASE_L)
    assert not result.passed and result.max_error_zu > 100 * TOLERANCE_M


def test_case_m_lifts_both_left_wheels_and_passes():
    result = run_case(CASE_M)
    assert result.passed and result.order >= RK4_MIN_ORDER  # measured 3.87
    assert max(result.max_error_zs, result.max_error_zu) < 1e-7  # measured 4.1e-8 m
    assert result.tyre_events_mujoco == result.tyre_events_reference == 4
    road = CASE_M.road
    roads = corner_road_inputs(road.left, road.right, road.speed_m_per_s, CASE_M.params)
    t = np.linspace(0.0, CASE_M.duration_s, 501)
    reference = integrate_multibody(CASE_M.params, roads, t, tyre="unilateral")
    assert reference.tyre_event_corners == ("fl", "fl", "rl", "rl")  # off, on; off, on
    linear = integrate_multibody(CASE_M.params, roads, t, tyre="linear")
    assert np.max(np.abs(linear.zu - reference.zu)) > 1e-2  # the law changes the motion


def test_without_locating_lift_off_case_l_loses_its_order():
    result = run_case(CASE_L, dataclasses.replace(CASE_L, locate_tyre_events=False))
    assert not result.passed  # measured: 3.4e-6 m at 1 ms, order 2.2
    assert result.order < 3.0


# --- metrics ---------------------------------------------------------------------------


def test_airborne_fraction_and_load_ratio_by_hand():
    run = simulate(load_vehicle("quarter_car"), LIFT_OFF_ROAD, PassiveController(),
                   settings=_short())  # fmt: skip
    p = load_vehicle("quarter_car").params
    ratio = metrics.tyre_load_ratio(run, p)[:, 0]
    # the linear interpolant of the indicator, integrated by hand
    flag = (ratio > 1.0).astype(float)
    expected = np.sum(np.diff(run.t) * (flag[1:] + flag[:-1]) / 2.0) / (run.t[-1] - run.t[0])
    m = metrics.compute_metrics(run, p)
    assert m.airborne_time_fraction == pytest.approx(expected, rel=1e-12)
    assert 0.2 < m.airborne_time_fraction < 0.4  # measured 0.288
    assert m.peak_tyre_load_ratio == pytest.approx(np.max(np.abs(ratio)), rel=1e-15)
    unilateral = dataclasses.replace(p, tyre="unilateral")
    clipped = metrics.compute_metrics(run, unilateral)
    assert clipped.peak_tyre_load_ratio == pytest.approx(
        np.max(np.abs(np.minimum(ratio, 1.0))), rel=1e-15)  # fmt: skip
    assert clipped.airborne_time_fraction == m.airborne_time_fraction


def test_airborne_fraction_over_a_window_with_interpolated_edges():
    t = np.linspace(0.0, 1.0, 11)
    zu = np.where((t > 0.25) & (t < 0.75), 1.0, 0.0)  # 1 m of tyre extension: airborne
    trajectory = dataclasses.replace(
        simulate(load_vehicle("quarter_car"), BumpRoad(), PassiveController(),
                 settings=SimSettings(duration_s=1.0, control_rate_hz=10.0)),
        zu=zu[:, None],
    )  # fmt: skip
    # samples 0.3 .. 0.7 airborne; the interpolant ramps over 0.2-0.3 and 0.7-0.8
    assert metrics.compute_metrics(trajectory).airborne_time_fraction == pytest.approx(0.5)
    value = metrics.compute_metrics(trajectory, window=(0.25, 0.5)).airborne_time_fraction
    assert value == pytest.approx((0.05 * 0.75 + 0.2) / 0.25)


def test_the_batch_accumulates_the_airborne_fraction_as_compute_metrics():
    scenario = load_scenario("paper-3")
    short = dataclasses.replace(scenario.settings, duration_s=2.0)
    outcome = run_scenario(dataclasses.replace(scenario, settings=short), "lqr")
    for window in (None, (0.37, 1.5)):
        expected = metrics.compute_metrics(outcome.trajectory, outcome.plant_params, window)
        got, _ = metrics_of_trajectory(outcome.trajectory, outcome.plant_params, window)
        assert expected.airborne_time_fraction > 0.0
        assert got.airborne_time_fraction == pytest.approx(
            expected.airborne_time_fraction, rel=1e-12)  # fmt: skip
    batch = run_batch(scenario.model, [BatchRun(
        outcome.plant_params, scenario.corner_roads(), scenario.delays,
        build_controller(scenario, "lqr"), short)])[0]  # fmt: skip
    assert batch.metrics.airborne_time_fraction == pytest.approx(
        outcome.metrics.airborne_time_fraction, abs=0.01)  # fmt: skip


def test_compare_tyres_flags_scenario_3_and_not_scenario_1():
    settings = SimSettings(duration_s=2.0, timestep_s=1e-3)
    three = dataclasses.replace(load_scenario("paper-3"), settings=settings)
    one = dataclasses.replace(load_scenario("paper-1"), settings=settings)
    (c3,) = compare_tyres(three, ["passive"])
    (c1,) = compare_tyres(one, ["passive"])
    assert c3.outside_linear_validity and not c1.outside_linear_validity
    assert c3.unilateral.tyre_events > 0 and c3.linear.tyre_events is None
    assert c3.linear.peak_tyre_load_ratio["fl"] > 1.0
    assert c3.static_tyre_loads_N["fl"] == pytest.approx(6472.389, abs=1e-3)
    assert math.isfinite(c3.as_json()["unilateral"]["metrics"]["ise_suspension"])


def test_the_tyre_load_metrics_divide_by_the_plants_static_loads():
    # the metric's W must be the one the unilateral tyre lifts off at, also where the
    # lever-rule shares are wrong (an asymmetric car with bars)
    from qcar_mj.analysis.trajectory import ARRAYS, Trajectory

    p = _asymmetric_full_car()
    t = np.linspace(0.0, 1.0, 101)
    deflection_m = np.array([1e-3, 2e-3, 3e-3, 4e-3])
    arrays = {name: np.zeros((t.size, 4)) for name in ARRAYS if name != "t"}
    arrays["zu"] = np.ones((t.size, 1)) * deflection_m
    q = np.zeros((t.size, 3))
    trajectory = Trajectory(t=t, **arrays, corners=p.corner_names, dofs=p.dofs, q=q,
                            q_dot=q, q_ddot=q)  # fmt: skip
    ratio = metrics.tyre_load_ratio(trajectory, p)
    k_f = np.array([c.k_f for c in p.corners])
    np.testing.assert_allclose(ratio[0], k_f * deflection_m / p.static_tyre_loads_N(), rtol=1e-14)
    lever_rule = (p.static_sprung_shares_kg() + [c.m_u for c in p.corners]) * G
    assert np.max(np.abs(ratio[0] * p.static_tyre_loads_N() / lever_rule - ratio[0])) > 1e-6

"""Frequency response: the analytic H against a hand-written 2-dof model, MuJoCo's sine
gains against H (skyhook closed loop, a full car's one-sided road with its warp), the
validation case's teeth, the amplitude dependence of the nonlinear car, the CLI."""

from __future__ import annotations

import json
import math
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from qcar_mj.analysis.frequency_response import linear_gain, transmissibility
from qcar_mj.cli import main
from qcar_mj.controllers.registry import make_controller
from qcar_mj.errors import InputError
from qcar_mj.inputs.delay import NoDelay
from qcar_mj.inputs.roads import SineRoad
from qcar_mj.inputs.tracks import corner_roads
from qcar_mj.reference.frequency_cases import CASE_SETTINGS, sine_gain_case
from qcar_mj.scenarios import make_scenario
from qcar_mj.sim.batch import BatchRun, run_batch, run_batch_harmonics
from qcar_mj.studies.response import frequency_response
from qcar_mj.vehicle.model import load_vehicle


def _two_dof(flat: dict, f_hz: float) -> complex:
    """z̈_s / z_r of a quarter car written out by hand (mean damping)."""
    p = SimpleNamespace(**flat)
    s = 2j * math.pi * f_hz
    k, b = p.k_s1, 0.5 * (p.b_e + p.b_c)
    suspension = k + b * s
    tyre = p.k_f + p.b_f * s
    matrix = np.array([[p.m_s * s * s + suspension, -suspension],
                       [-suspension, p.m_u * s * s + suspension + tyre]])
    zs, _zu = np.linalg.solve(matrix, [0.0, tyre])
    return s * s * zs


def test_analytic_quarter_car_is_the_two_dof_model():
    p = load_vehicle("quarter_car").params
    freqs = [0.5, 1.3, 9.0, 30.0]
    response = transmissibility(p, freqs, outputs=["zs_ddot"], inputs=["road"])
    expected = [_two_dof(p.flat_dict(), f) for f in freqs]
    assert np.allclose(response.H[0, 0], expected, rtol=1e-12)


def test_a_delay_turns_the_phase_of_the_actuator_loop_only():
    p = load_vehicle("quarter_car").params
    K = linear_gain(make_controller("skyhook", p, (NoDelay(),)), p)
    a = transmissibility(p, [2.0], gain=K, inputs=["road"], outputs=["zs_ddot"])
    b = transmissibility(p, [2.0], gain=K, delay_s=0.02, inputs=["road"], outputs=["zs_ddot"])
    open_loop = transmissibility(p, [2.0], inputs=["road"], outputs=["zs_ddot"])
    assert abs(a.H[0, 0, 0] - b.H[0, 0, 0]) > 1e-3 * abs(a.H[0, 0, 0])
    assert abs(a.H[0, 0, 0] - open_loop.H[0, 0, 0]) > 1e-2 * abs(a.H[0, 0, 0])


def test_smc_has_no_linear_form():
    p = load_vehicle("quarter_car").params
    with pytest.raises(InputError, match="'smc' has no linear form"):
        linear_gain(make_controller("smc", p, (NoDelay(),)), p)


def _linear_scenario(model: str, controller: str = "passive"):
    p = load_vehicle(model).params
    overrides = {"k_n1": 0.0}
    for c in p.corners:
        overrides["b_c" if p.n_corners == 1 else f"b_c_{c.name}"] = c.b_e
    return make_scenario("t", vehicle=model, overrides=overrides, controller=controller,
                         settings=CASE_SETTINGS)


def _complex_rows(result):
    an = {(r["input"], r["output"], r["frequency_hz"]): r for r in result.rows
          if r["source"] == "analytic"}
    for r in result.rows:
        if r["source"] == "mujoco":
            a = an[(r["input"], r["output"], r["frequency_hz"])]
            yield (r["gain"] * np.exp(1j * math.radians(r["phase_deg"])),
                   a["gain"] * np.exp(1j * math.radians(a["phase_deg"])))


def test_skyhook_closed_loop_on_mujoco_is_the_analytic_one():
    result = frequency_response(_linear_scenario("quarter_car", "skyhook"),
                                frequencies_hz=[1.2, 9.0], amplitudes_m=[0.01], inputs=["road"])
    errors = [abs(m - a) / abs(a) for m, a in _complex_rows(result)]
    # the hold's model (1 - e^{-jωT})/(jωT) leaves 3e-5 of sampled-data effects at 1 kHz;
    # without it the error is 4e-3
    assert len(errors) == 8 and max(errors) < 1e-4


def test_full_car_one_sided_road_keeps_the_warp():
    # 1 mm: the hinges' rotation adds errors of order θ² (6.7e-5 at 10 mm)
    result = frequency_response(_linear_scenario("full_car"), frequencies_hz=[2.0],
                                amplitudes_m=[0.001], inputs=["road_left"],
                                outputs=["roll_acc", "suspension_deflection_fr",
                                         "suspension_deflection_rl"], speed_m_per_s=20.0)
    errors = [abs(m - a) / abs(a) for m, a in _complex_rows(result)]
    assert len(errors) == 3 and max(errors) < 1e-5


def test_sine_gain_case_passes_and_has_teeth():
    assert sine_gain_case("half_car").passed
    broken_arm = sine_gain_case("half_car", lever_arm_error_m=0.05)
    no_delay = sine_gain_case("half_car", drop_wheelbase_delay=True)
    assert not broken_arm.passed and broken_arm.max_relative_error > 1e-2
    assert not no_delay.passed and no_delay.max_relative_error > 1e-1


def test_the_nonlinear_car_and_the_smc_change_gain_with_amplitude():
    for controller in ("passive", "smc"):
        result = frequency_response("quarter_car", controller, frequencies_hz=[1.5],
                                    amplitudes_m=[0.005, 0.05], inputs=["road"],
                                    outputs=["zs_ddot"], sources=["mujoco"])
        small, large = (r["gain"] for r in result.rows)
        # (a linear car's gains agree to ~1e-7: test_sine_gain_case...)
        assert abs(large / small - 1.0) > 1e-5, controller


def test_harmonic_sums_leave_the_metrics_bit_for_bit():
    p = load_vehicle("quarter_car").params
    settings = CASE_SETTINGS.__class__(duration_s=1.0, control_rate_hz=1000.0,
                                       timestep_s=0.001, integrator="rk4")
    run = BatchRun(params=p, roads=corner_roads(SineRoad(0.01, 2.0), p.corners),
                   delays=(NoDelay(),), controller=make_controller("passive", p, (NoDelay(),)),
                   settings=settings)
    plain = run_batch("quarter_car", [run])[0]
    with_sums, sums = run_batch_harmonics("quarter_car", [run], np.array([[4 * np.pi, 0, 500]]))
    assert plain.metrics.as_dict() == with_sums[0].metrics.as_dict()
    assert np.all(sums[0, :, 3] > 0)


@pytest.mark.parametrize("args, words", [
    (["--freqs", "0"], "must be > 0"),
    (["--freqs", "600"], "half the control rate"),
    (["--amplitudes", "0,-1"], "amplitude"),
    (["--controller", "smc"], "'smc' has no linear form"),
    (["--freqs", "x"], "--freqs"),
    (["--delay-s", "-5"], "--delay-s must be a number of seconds in [0, 1]"),
    (["--delay-s", "nan"], "--delay-s must be a number of seconds in [0, 1]"),
])
def test_bad_input_exits_2_naming_it(capsys, args, words):
    assert main(["response", "quarter_car", *args]) == 2
    err = capsys.readouterr().err
    assert words in err and len(err.strip().splitlines()) == 1


def test_cli_json_and_tables(tmp_path, capsys):
    code = main(["response", "half_car", "--freqs", "1,4", "--amplitudes", "0.01",
                 "--inputs", "road,actuator", "--out", str(tmp_path), "--json"])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    keys = {"input", "output", "frequency_hz", "amplitude_m", "source", "gain", "phase_deg"}
    assert out["rows"] and all(keys <= set(r) for r in out["rows"])
    assert {r["source"] for r in out["rows"]} == {"analytic", "mujoco"}
    assert all(r["amplitude_m"] is None for r in out["rows"] if r["source"] == "analytic")
    table = pd.read_parquet(tmp_path / "response.parquet")
    assert len(table) == len(out["rows"])
    assert (tmp_path / "response.csv").is_file()


def test_ctrl_c_keeps_the_finished_rows():
    def stop(done: int, total: int) -> None:
        raise KeyboardInterrupt

    result = frequency_response("quarter_car", frequencies_hz=np.geomspace(1, 10, 41),
                                amplitudes_m=[0.01], inputs=["road"], outputs=["zs_ddot"],
                                progress=stop)
    measured = [r for r in result.rows if r["source"] == "mujoco"]
    assert result.interrupted and len(measured) == 40  # the first batch of 40, not the 41st


def test_the_bode_phase_line_breaks_where_the_phase_wraps():
    from qcar_mj.studies.response import _broken_at_wraps

    f, phase = _broken_at_wraps([1.0, 2.0, 3.0, 4.0], [170.0, 179.0, -179.0, -170.0])
    assert np.isnan(phase[2]) and np.isnan(f[2])
    assert np.array_equal(phase[[0, 1, 3, 4]], [170.0, 179.0, -179.0, -170.0])
    f, phase = _broken_at_wraps([1.0, 2.0, 3.0], [-10.0, -90.0, -170.0])
    assert not np.isnan(phase).any() and len(phase) == 3

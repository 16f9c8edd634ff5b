"""The simulation driver: sampling, delay, limits, divergence and failure handling."""

import dataclasses
import math

import numpy as np
import pytest

from qcar_mj.analysis.trajectory import CONTRACT_ARRAYS, Trajectory
from qcar_mj.controllers import OpenLoopForce, PassiveController
from qcar_mj.errors import InputError
from qcar_mj.inputs.delay import ConstantDelay
from qcar_mj.inputs.roads import BumpRoad, FlatRoad
from qcar_mj.reference.cases import SteppedForce, default_cases
from qcar_mj.reference.validate import run_case
from qcar_mj.sim.settings import SimSettings
from qcar_mj.sim.simulate import DivergenceError, SimulationError, SimulationInterrupted, simulate
from qcar_mj.vehicle import callbacks
from qcar_mj.vehicle.model import load_vehicle

SHORT = SimSettings(duration_s=0.5, control_rate_hz=200.0)


def test_samples_at_every_control_instant():
    run = simulate(load_vehicle(), BumpRoad(), PassiveController(), settings=SHORT)
    assert len(run) == 101
    np.testing.assert_allclose(run.t, np.arange(101) * 0.005, atol=1e-15)
    assert run.completed and run.zs.max() > 0.01
    np.testing.assert_array_equal(run.zr[:, 0], BumpRoad().profile(run.t)[0])
    np.testing.assert_array_equal(run.u, 0.0)


def test_applied_force_is_the_command_delayed():
    force = SteppedForce(period_s=0.005, duration_s=0.5)
    run = simulate(
        load_vehicle(), FlatRoad(), OpenLoopForce(force), delay=ConstantDelay(0.02), settings=SHORT
    )
    np.testing.assert_array_equal(run.u_applied[:4], 0.0)  # nothing arrives before 20 ms
    np.testing.assert_array_equal(run.u_applied[4:], run.u[:-4])  # four control periods later
    np.testing.assert_array_equal(run.delay, 0.02)


def test_accelerations_follow_eq_1():
    vehicle = load_vehicle()
    p = vehicle.params.quarter_car(0)
    run = simulate(vehicle, BumpRoad(), OpenLoopForce(lambda t: 300.0), settings=SHORT)
    d, d_dot = run.zs - run.zu, run.zs_dot - run.zu_dot
    suspension = p.k_s1 * d + p.k_n1 * d**3 + np.where(d_dot > 0, p.b_e, p.b_c) * d_dot
    tyre = p.k_f * (run.zu - run.zr) + p.b_f * (run.zu_dot - run.zr_dot)
    np.testing.assert_allclose(run.zs_ddot, (-suspension + run.u_applied) / p.m_s, atol=1e-9)
    np.testing.assert_allclose(run.zu_ddot, (suspension - tyre - run.u_applied) / p.m_u, atol=1e-9)


def test_force_limit_is_applied_before_the_queue():
    settings = dataclasses.replace(SHORT, force_limit_N=250.0)
    run = simulate(load_vehicle(), FlatRoad(), OpenLoopForce(lambda t: 1000.0), settings=settings)
    np.testing.assert_array_equal(run.u, 1000.0)
    np.testing.assert_array_equal(run.u_limited, 250.0)
    np.testing.assert_array_equal(run.u_applied, 250.0)


def test_step_splitting_is_what_keeps_rk4_accurate_under_force_jumps():
    case = default_cases()[3]  # the delayed, discontinuous force replay
    assert case.name.startswith("d_")
    split = run_case(dataclasses.replace(case, timesteps_s=(0.001,)))
    # Without splitting, the force jumps inside steps and RK4 degrades to first order.
    unsplit = _run_unsplit(case)
    assert split.max_error_zs < 1e-9
    assert unsplit > 100 * split.max_error_zs


def _run_unsplit(case):
    from qcar_mj.reference.quarter_car import replay

    settings = SimSettings(duration_s=case.duration_s, control_rate_hz=case.control_rate_hz,
                           timestep_s=0.001, split_at_jumps=False)  # fmt: skip
    run = simulate(load_vehicle(overrides=case.params.as_dict()), case.road,
                   OpenLoopForce(case.force), delay=case.delay, settings=settings)  # fmt: skip
    ref = replay(run.t, run.u_limited[:, 0], case.params, case.road, delay=case.delay)
    return float(np.max(np.abs(run.zs[:, 0] - ref.zs)))


def test_divergence_stops_with_when_and_what_and_keeps_the_data():
    with pytest.raises(DivergenceError) as info:
        simulate(load_vehicle(), FlatRoad(), OpenLoopForce(lambda t: 5e7), settings=SHORT)
    err = info.value
    assert err.quantity in {"zs", "zu", "zs_dot", "zu_dot"}
    assert f"t = {err.time_s:.6g} s" in str(err) and err.quantity in str(err)
    partial = err.trajectory
    assert 0 < len(partial) < 101 and partial.t[-1] < err.time_s
    assert np.all(np.isfinite(partial.zs)) and "diverged" in partial.status


def test_non_finite_controller_output_is_a_divergence():
    with pytest.raises(DivergenceError, match="controller output u = nan N") as info:
        simulate(load_vehicle(), FlatRoad(),
                 OpenLoopForce(lambda t: math.nan if t > 0.1 else 0.0), settings=SHORT)  # fmt: skip
    assert info.value.quantity == "u" and len(info.value.trajectory) == 21


def test_a_huge_controller_output_is_a_divergence_not_silently_zeroed():
    # MuJoCo would replace a ctrl above 1e10 N by 0 and only warn.
    with pytest.raises(DivergenceError, match="bound 1e\\+09 N") as info:
        simulate(load_vehicle(), FlatRoad(), OpenLoopForce(lambda t: 1e12), settings=SHORT)
    assert info.value.quantity == "u" and len(info.value.trajectory) == 0


def test_an_exception_keeps_the_partial_run_and_removes_callbacks():
    def broken(t):
        if t >= 0.25:
            raise RuntimeError("sensor failure")
        return 0.0

    with pytest.raises(SimulationError, match="sensor failure") as info:
        simulate(load_vehicle(), BumpRoad(), OpenLoopForce(broken), settings=SHORT)
    assert len(info.value.trajectory) == 50
    assert not callbacks.any_installed()


def test_ctrl_c_keeps_the_partial_run():
    def interrupt(t):
        if t >= 0.1:
            raise KeyboardInterrupt
        return 0.0

    with pytest.raises(SimulationInterrupted) as info:
        simulate(load_vehicle(), BumpRoad(), OpenLoopForce(interrupt), settings=SHORT)
    assert len(info.value.trajectory) == 20 and "interrupted" in info.value.trajectory.status
    assert not callbacks.any_installed()


def test_model_options_are_restored_after_a_run():
    vehicle = load_vehicle()
    before = (vehicle.model.opt.timestep, vehicle.model.opt.integrator)
    simulate(vehicle, FlatRoad(), PassiveController(),
             settings=dataclasses.replace(SHORT, timestep_s=2e-4, integrator="euler"))  # fmt: skip
    assert (vehicle.model.opt.timestep, vehicle.model.opt.integrator) == before


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"duration_s": 0.0}, "duration_s must be > 0"),
        ({"control_rate_hz": math.nan}, "control_rate_hz must be finite"),
        ({"duration_s": True}, "duration_s must be a number, got True"),
        ({"split_at_jumps": "no"}, "split_at_jumps must be true or false, got 'no'"),
        ({"duration_s": 0.0015, "control_rate_hz": 1000.0}, "not a whole number"),
        ({"integrator": "rk45"}, "unknown integrator"),
        ({"integrator": ["rk4"]}, "integrator must be a string"),
        ({"force_limit_N": -1.0}, "force_limit_N must be > 0"),
        ({"duration_s": 1e9}, r"1e\+12 samples, more than max_samples"),
        ({"timestep_s": 1e-12}, r"5e\+12 physics steps, more than max_steps"),
        ({"max_samples": 1.5}, "max_samples must be an integer"),
    ],
)
def test_bad_settings_are_named(kwargs, message):
    with pytest.raises(InputError, match=message):
        SimSettings(**kwargs)


def test_save_and_load_round_trip(tmp_path):
    run = simulate(load_vehicle(), BumpRoad(), PassiveController(), settings=SHORT)
    path = run.save(tmp_path / "run.npz")
    with np.load(path) as data:
        assert set(CONTRACT_ARRAYS) <= set(data.files)
        assert {data[name].shape for name in CONTRACT_ARRAYS} == {(101,)}
    back = Trajectory.load(path)
    for name, array in run.arrays().items():
        np.testing.assert_array_equal(back.arrays()[name], array)
    assert back.metadata["params"] == run.metadata["params"]
    assert back.metadata["road"]["left"]["type"] == "bump" and back.status == "completed"
    assert back.diagnostics == run.diagnostics and "damper_kinks_located" in back.diagnostics
    with pytest.raises(InputError, match=r"must end in \.npz"):
        run.save(tmp_path / "run.csv")
    with pytest.raises(InputError, match="not found"):
        Trajectory.load(tmp_path / "missing.npz")


def test_every_damper_kink_is_located():
    from qcar_mj.reference.quarter_car import integrate_reference

    vehicle = load_vehicle()  # b_e != b_c
    settings = SimSettings(duration_s=2.0, control_rate_hz=1000.0)
    run = simulate(vehicle, BumpRoad(), PassiveController(), settings=settings)
    t = np.linspace(0.0, 2.0, 200_001)
    ref = integrate_reference(vehicle.params.quarter_car(0), BumpRoad(), t)
    rate = ref.zs_dot - ref.zu_dot
    crossings = int(np.sum(np.sign(rate[1:]) * np.sign(rate[:-1]) < 0))
    assert crossings >= 3
    assert run.diagnostics["damper_kinks_located"] == crossings
    symmetric = load_vehicle(overrides={"b_e": 2200.0})
    run = simulate(symmetric, BumpRoad(), PassiveController(), settings=settings)
    assert run.diagnostics["damper_kinks_located"] == 0  # no kink, nothing to locate

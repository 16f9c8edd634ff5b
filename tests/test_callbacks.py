"""The compiled plant as MuJoCo callbacks: eq. (1)'s forces against hand-computed values,
the delayed command, per-data dispatch, cleanup after exceptions, no compiling inside."""

import dataclasses

import mujoco
import numpy as np
import pytest

from qcar_mj.errors import CallbackConflictError
from qcar_mj.inputs.delay import ConstantDelay, NoDelay
from qcar_mj.inputs.delay_kernel import delay_rows
from qcar_mj.inputs.delay_queue import new_queue_state, queue_push
from qcar_mj.inputs.road_kernel import road_rows
from qcar_mj.inputs.roads import BumpRoad, FlatRoad
from qcar_mj.vehicle import cabi, callbacks, plant
from qcar_mj.vehicle.disturbance import CoulombFriction, NoDisturbance
from qcar_mj.vehicle.model import load_vehicle


def _plant(vehicle, road, delay=None, disturbance=None, pushes=()):
    delay = delay if delay is not None else NoDelay()
    disturbance = disturbance if disturbance is not None else NoDisturbance()
    n = len(vehicle.corners)
    queues = new_queue_state([1.0] * n, 16)
    for t, u in pushes:
        for q in range(n):
            queue_push(queues, q, t, u)
    return plant.Plant(vehicle, road_rows([road]).table, [0] * n,
                       delay_rows([delay] * n).table, queues, disturbance)  # fmt: skip


@pytest.mark.parametrize("rate", [0.3, -0.3])
def test_passive_callback_applies_eq_1(rate):
    vehicle = load_vehicle(overrides={"k_n1": 2e6})
    p = vehicle.params.quarter_car(0)
    road = BumpRoad()
    plant_ = _plant(vehicle, road, disturbance=CoulombFriction(force_N=40.0),
                    pushes=[(0.0, 123.0)])  # fmt: skip
    m = vehicle.model
    d = mujoco.MjData(m)
    d.time = 0.1
    d.qpos[:] = [0.06, 0.01]
    d.qvel[:] = [0.2 + rate, 0.2]
    with plant_.installed(d):
        mujoco.mj_forward(m, d)
    z_r, z_r_dot = road(0.1)
    deflection = 0.05
    suspension = (p.k_s1 * deflection + p.k_n1 * deflection**3
                  + (p.b_e if rate > 0 else p.b_c) * rate)  # fmt: skip
    tyre = p.k_f * (0.01 - z_r) + p.b_f * (0.2 - z_r_dot)
    friction = -40.0 * np.tanh(rate / 0.01)
    expected = [-suspension + friction, suspension - tyre]
    np.testing.assert_allclose(d.qfrc_passive, expected, rtol=1e-13)
    np.testing.assert_allclose(d.qfrc_actuator, [123.0, -123.0])
    np.testing.assert_allclose(
        d.qacc, [(expected[0] + 123.0) / p.m_s, (expected[1] - 123.0) / p.m_u], rtol=1e-12
    )
    assert not callbacks.any_installed()


def test_the_unilateral_tyre_passes_at_most_its_static_load():
    vehicle = load_vehicle(overrides={"tyre": "unilateral"})
    w = float(vehicle.params.static_tyre_loads_N()[0])
    m = vehicle.model
    d = mujoco.MjData(m)
    d.qpos[:] = [0.0, 0.1]  # the wheel 0.1 m above its rest: F = k_f 0.1 > W, airborne
    with _plant(vehicle, FlatRoad()).installed(d):
        mujoco.mj_forward(m, d)
    p = vehicle.params.quarter_car(0)
    suspension = p.k_s1 * -0.1 + p.k_n1 * (-0.1) ** 3
    assert p.k_f * 0.1 > w
    np.testing.assert_allclose(d.qfrc_passive, [-suspension, suspension - w], rtol=1e-14)


def _stepper(overrides, force):
    vehicle = load_vehicle(overrides=overrides)
    return vehicle.model, mujoco.MjData(vehicle.model), _plant(
        vehicle, FlatRoad(), ConstantDelay(0.002), pushes=[(0.0, force)])  # fmt: skip


def _run_alone(overrides, force, n):
    m, d, plant_ = _stepper(overrides, force)
    with plant_.installed(d):
        for _ in range(n):
            plant_.start[0] = d.time
            mujoco.mj_step(m, d)
    return d.qpos.copy()


def test_two_vehicles_in_one_process_step_independently():
    a = _stepper({"m_s": 500.0}, 300.0)
    b = _stepper({"m_s": 700.0, "k_n1": 0.0}, -200.0)
    with a[2].installed(a[1]), b[2].installed(b[1]):
        assert callbacks.registered_count() == 2
        assert mujoco.get_mjcb_passive() is plant.PASSIVE_CALLBACK.pointer  # compiled, shared
        for _ in range(50):  # interleaved steps of two different models
            for m, d, plant_ in (a, b):
                plant_.start[0] = d.time
                mujoco.mj_step(m, d)
    assert not callbacks.any_installed()
    np.testing.assert_array_equal(a[1].qpos, _run_alone({"m_s": 500.0}, 300.0, 50))
    np.testing.assert_array_equal(b[1].qpos, _run_alone({"m_s": 700.0, "k_n1": 0.0}, -200.0, 50))
    assert not np.allclose(a[1].qpos, b[1].qpos)


def test_the_registry_dispatches_per_data_and_shares_the_slot_with_python():
    soft, stiff = load_vehicle(), load_vehicle(overrides={"k_s1": 40_000.0})
    m = soft.model
    a, b, c = (mujoco.MjData(m) for _ in range(3))
    for d in (a, b, c):
        d.qpos[:] = [0.05, 0.0]
    calls = []
    with _plant(soft, BumpRoad()).installed(a), _plant(stiff, BumpRoad()).installed(b):
        mujoco.mj_forward(m, a)
        mujoco.mj_forward(m, b)
        # a Python handler for a third data: the trampoline now serves everyone
        with callbacks.installed(c, passive=lambda mm, dd: calls.append(1)):
            assert mujoco.get_mjcb_passive() is callbacks._passive_trampoline
            mujoco.mj_forward(m, a)
            mujoco.mj_forward(m, c)
    assert calls == [1]
    assert a.qfrc_passive[0] == -18_000.0 * 0.05 - 1000.0 * 0.05**3
    assert b.qfrc_passive[0] == -40_000.0 * 0.05 - 1000.0 * 0.05**3
    unregistered = mujoco.MjData(m)
    unregistered.qpos[:] = [0.05, 0.0]
    with callbacks.installed(unregistered, passive=plant.PASSIVE_CALLBACK):
        mujoco.mj_forward(m, unregistered)  # no context: the callback adds nothing
    assert unregistered.qfrc_passive[0] == 0.0
    assert not callbacks.any_installed()


def test_a_wrong_mjdata_layout_fails_loudly():
    data = mujoco.MjData(load_vehicle().model)
    layout = cabi.data_layout(data)
    layout.verify(data)
    for i in range(1, len(layout.offsets)):
        broken = dataclasses.replace(
            layout, offsets=tuple(o + (1 if j == i else 0) for j, o in enumerate(layout.offsets))
        )
        with pytest.raises(cabi.CompiledUnavailableError, match=cabi.FIELDS[i]):
            broken.verify(data)
    broken_time = dataclasses.replace(layout, offsets=(layout.offsets[0] - 1, *layout.offsets[1:]))
    with pytest.raises(cabi.CompiledUnavailableError, match="time"):
        broken_time.verify(data)


def test_callbacks_are_removed_when_the_step_raises():
    m, d, _ = _stepper({}, 0.0)

    def broken(model, data):
        raise ZeroDivisionError("boom")

    with pytest.raises(ZeroDivisionError):
        with callbacks.installed(d, passive=broken):
            mujoco.mj_step(m, d)
    assert not callbacks.any_installed()
    assert callbacks.registered_count() == 0
    load_vehicle()  # compiling works again


def test_compiling_while_a_python_callback_is_installed_is_refused_with_a_clear_error():
    _m, d, _ = _stepper({}, 0.0)
    with callbacks.installed(d, passive=lambda model, data: None):
        with pytest.raises(CallbackConflictError, match="cannot compile"):
            load_vehicle()
    assert not callbacks.any_installed()


def test_compiling_while_the_compiled_plant_steps_is_allowed():
    _m, d, plant_ = _stepper({}, 0.0)
    with plant_.installed(d):
        load_vehicle()


def test_foreign_callback_is_not_clobbered():
    _m, d, plant_ = _stepper({}, 0.0)
    mujoco.set_mjcb_passive(lambda model, data: None)
    try:
        with pytest.raises(CallbackConflictError, match="not installed by qcar_mj"):
            with plant_.installed(d):
                pass
    finally:
        mujoco.set_mjcb_passive(None)

"""The compiled plant: the same forces as `Plant.passive` bit for bit, per-data dispatch,
a verified mjData layout, and road rows that evaluate like the roads themselves."""

import dataclasses

import mujoco
import numpy as np
import pytest

from qcar_mj.inputs.delay import NoDelay
from qcar_mj.inputs.delay_queue import DelayedActuator
from qcar_mj.inputs.iso8608 import IsoRoad
from qcar_mj.inputs.measured import MeasuredRoad
from qcar_mj.inputs.road_tables import UnsupportedRoadError, evaluate, road_rows
from qcar_mj.inputs.roads import BumpRoad, FlatRoad, SineRoad, SmoothStepRoad
from qcar_mj.inputs.tracks import ShiftedRoad, Tracks, corner_roads, unique_roads
from qcar_mj.vehicle import callbacks, compiled
from qcar_mj.vehicle.forces import CoulombFriction, NoDisturbance, SinusoidalDisturbance
from qcar_mj.vehicle.model import load_vehicle
from qcar_mj.vehicle.plant import Plant, _anti_roll_handles

COEFFICIENTS = ("k_s1", "k_n1", "b_e", "b_c", "k_f", "b_f")


def _tables(vehicle, roads, disturbance):
    distinct, index = unique_roads(roads.roads)
    data = vehicle.model.numeric_data
    corners = [
        compiled.CornerHandle(
            0, c.tendon_id, c.wheel_qpos_adr, c.wheel_dof_adr,
            tuple(zip(c.sprung_dofs, c.sprung_coefs, strict=True)),
            tuple(float(data[c.numeric_adr[k]]) for k in COEFFICIENTS), index[i], disturbance,
        )
        for i, c in enumerate(vehicle.corners)
    ]  # fmt: skip
    bars = [compiled.BarHandle(0, t, g, w) for t, g, w in _anti_roll_handles(vehicle)]
    return compiled.corner_rows(corners, bars, road_rows(distinct, (0.0, 2.0)), 1)


@pytest.mark.parametrize(
    ("model", "tracks", "disturbance"),
    [
        ("quarter_car", BumpRoad(), CoulombFriction(force_N=40.0)),
        ("half_car", BumpRoad(), NoDisturbance()),
        ("full_car", Tracks(BumpRoad(), SineRoad(0.02, 1.1), speed_m_per_s=12.5),
         SinusoidalDisturbance(50.0, 1.3, 0.2)),
    ],
)
def test_compiled_passive_force_is_plant_passive_bit_for_bit(model, tracks, disturbance):
    vehicle = load_vehicle(model, {"k_n1": 2e5})
    roads = corner_roads(tracks, vehicle.params.corners)
    plant = Plant(vehicle, roads.roads, [DelayedActuator(NoDelay()) for _ in vehicle.corners],
                  disturbance)  # fmt: skip
    tables = _tables(vehicle, roads, disturbance)
    context = compiled.passive_context(vehicle.model, tables)
    m = vehicle.model
    rng = np.random.default_rng(7)
    for _ in range(50):
        state = (rng.uniform(0.0, 1.0), rng.normal(size=m.nq) * 0.05, rng.normal(size=m.nv))
        python, native = mujoco.MjData(m), mujoco.MjData(m)
        for d in (python, native):
            d.time, d.qpos[:], d.qvel[:] = state
        with callbacks.installed(python, passive=plant.passive):
            mujoco.mj_forward(m, python)
        with compiled.registered(native, passive=context):
            with callbacks.installed(native, passive=compiled.PASSIVE_CALLBACK):
                assert mujoco.get_mjcb_passive() is compiled.PASSIVE_CALLBACK.pointer
                mujoco.mj_forward(m, native)
        np.testing.assert_array_equal(native.qfrc_passive, python.qfrc_passive)
        assert np.abs(native.qfrc_passive).max() > 1.0
    assert not callbacks.any_installed()


def test_the_registry_dispatches_per_data_and_shares_the_slot_with_python():
    vehicle = load_vehicle()
    roads = corner_roads(BumpRoad(), vehicle.params.corners)
    m = vehicle.model
    soft = compiled.passive_context(m, _tables(vehicle, roads, NoDisturbance()))
    stiff_vehicle = load_vehicle(overrides={"k_s1": 40_000.0})
    stiff = compiled.passive_context(m, _tables(stiff_vehicle, roads, NoDisturbance()))
    a, b, c = (mujoco.MjData(m) for _ in range(3))
    for d in (a, b, c):
        d.qpos[:] = [0.05, 0.0]
    calls = []
    with compiled.registered(a, passive=soft), compiled.registered(b, passive=stiff):
        with callbacks.installed(a, passive=compiled.PASSIVE_CALLBACK):
            with callbacks.installed(b, passive=compiled.PASSIVE_CALLBACK):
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
    with callbacks.installed(unregistered, passive=compiled.PASSIVE_CALLBACK):
        mujoco.mj_forward(m, unregistered)  # no context: the callback adds nothing
    assert unregistered.qfrc_passive[0] == 0.0
    assert not callbacks.any_installed()


def test_a_wrong_mjdata_layout_fails_loudly():
    data = mujoco.MjData(load_vehicle().model)
    layout = compiled.data_layout(data)
    layout.verify(data)
    for i in range(1, len(layout.offsets)):
        broken = dataclasses.replace(
            layout, offsets=tuple(o + (1 if j == i else 0) for j, o in enumerate(layout.offsets))
        )
        with pytest.raises(compiled.CompiledUnavailableError, match=compiled.FIELDS[i]):
            broken.verify(data)
    broken_time = dataclasses.replace(layout, offsets=(layout.offsets[0] - 1, *layout.offsets[1:]))
    with pytest.raises(compiled.CompiledUnavailableError, match="time"):
        broken_time.verify(data)


def test_road_rows_evaluate_as_the_roads_do(tmp_path):
    csv = tmp_path / "road.csv"
    x = np.linspace(0.0, 30.0, 61)
    csv.write_text("distance_m,height_m\n" + "".join(
        f"{a},{0.02 * np.sin(a)}\n" for a in x))  # fmt: skip
    roads = [
        FlatRoad(), BumpRoad(start_s=0.3), SineRoad(0.05, 1.5, 0.4), SmoothStepRoad(0.05, 0.2, 0.3),
        SmoothStepRoad(-0.02, 0.5, 0.0), ShiftedRoad(BumpRoad(), 0.188),
        MeasuredRoad.from_csv(csv, 12.5),
    ]  # fmt: skip
    table = road_rows(roads, (0.0, 3.0))
    times = np.concatenate([np.random.default_rng(1).uniform(-0.2, 3.0, 500),
                            [0.0, 0.2, 0.3, 0.5, 0.6, 0.688]])  # fmt: skip
    for i, road in enumerate(roads):
        for t in times:
            got = evaluate(float(t), *table.ints[i], table.floats[i], table.heap)
            assert got == road(float(t)), (road, t)


def test_the_iso_table_is_the_sum_of_sinusoids_to_its_stated_accuracy():
    roads = [IsoRoad("C", 20.0, seed=1), IsoRoad("D", 12.0, seed=5, fade_in_s=1.0)]
    table = road_rows(roads, (-0.2, 6.0))
    times = np.random.default_rng(2).uniform(-0.2, 6.0, 2000)
    for i, road in enumerate(roads):
        z_exact, zd_exact = road.profile(times)
        got = np.array([evaluate(float(t), *table.ints[i], table.floats[i], table.heap)
                        for t in times])  # fmt: skip
        assert np.abs(got[:, 0] - z_exact).max() < 1e-10  # m
        assert np.abs(got[:, 1] - zd_exact).max() < 1e-5  # m/s
        assert np.abs(z_exact).max() > 1e-3
    with pytest.raises(UnsupportedRoadError, match="exact sum"):
        road_rows(roads, allow_iso_table=False)

"""Half and full cars through the same driver, queues, controllers and files."""

import numpy as np
import pytest

from qcar_mj.analysis.trajectory import CONTRACT_ARRAYS, Trajectory
from qcar_mj.controllers import OpenLoopForce, PassiveController
from qcar_mj.controllers.registry import make_controller
from qcar_mj.controllers.skyhook import SkyhookController, skyhook_coefficient_N_s_per_m
from qcar_mj.controllers.smc import SlidingModeController, corner_coupling
from qcar_mj.errors import InputError
from qcar_mj.inputs.delay import ConstantDelay, NoDelay
from qcar_mj.inputs.roads import BumpRoad, FlatRoad
from qcar_mj.inputs.tracks import Tracks
from qcar_mj.scenarios import load_scenario, parse_scenario
from qcar_mj.sim.settings import SimSettings
from qcar_mj.sim.simulate import simulate
from qcar_mj.vehicle.model import load_vehicle

SHORT = SimSettings(duration_s=0.5, control_rate_hz=200.0)


@pytest.fixture(scope="module")
def full_run():
    vehicle = load_vehicle("full_car", {"k_arb_f": 20000.0})
    return vehicle, simulate(vehicle, Tracks(BumpRoad(), FlatRoad()), PassiveController(),
                             settings=SHORT)  # fmt: skip


def test_corner_displacements_are_the_lever_arms_of_the_chassis(full_run):
    vehicle, run = full_run
    J = vehicle.params.lever_arms()
    assert run.corners == ("fl", "fr", "rl", "rr") and run.dofs == ("heave", "pitch", "roll")
    np.testing.assert_array_equal(run.zs, run.q @ J.T)
    np.testing.assert_array_equal(run.zs_ddot, run.q_ddot @ J.T)
    assert np.abs(run.chassis("roll")).max() > 1e-3  # the one-sided bump rolls the body
    # the right wheels see a flat road, the left ones the bump (the rear later)
    assert np.all(run.zr[:, 1] == 0.0) and run.zr[:, 0].max() > 0.09


def test_npz_contract_for_several_corners(full_run, tmp_path):
    _, run = full_run
    path = run.save(tmp_path / "full.npz")
    n = len(run)
    with np.load(path) as data:
        assert data["corners"].tolist() == ["fl", "fr", "rl", "rr"]
        for name in ("heave", "pitch", "roll"):
            for suffix in ("", "_dot", "_ddot"):
                assert data[name + suffix].shape == (n,)
        for name in CONTRACT_ARRAYS[1:]:
            assert data[name].shape == (n, 4), name
        assert data["t"].shape == (n,)
    back = Trajectory.load(path)
    np.testing.assert_array_equal(back.q, run.q)
    np.testing.assert_array_equal(back.u_applied, run.u_applied)
    assert back.corners == run.corners and back.dofs == run.dofs


def test_a_symmetric_car_on_identical_tracks_does_not_roll():
    vehicle = load_vehicle("full_car")
    run = simulate(vehicle, BumpRoad(), PassiveController(), settings=SHORT)
    np.testing.assert_array_equal(run.chassis("roll"), 0.0)
    np.testing.assert_array_equal(run.zs[:, 0], run.zs[:, 1])


def test_each_corner_has_its_own_delay_queue():
    vehicle = load_vehicle("half_car")
    delays = (ConstantDelay(0.01), ConstantDelay(0.03))
    run = simulate(vehicle, FlatRoad(), OpenLoopForce(lambda t: [100.0, -200.0]), delay=delays,
                   settings=SHORT)  # fmt: skip
    np.testing.assert_array_equal(run.u[:, 0], 100.0)
    # 200 Hz control: the force arrives 2 and 6 periods later.
    np.testing.assert_array_equal(run.u_applied[:2, 0], 0.0)
    np.testing.assert_array_equal(run.u_applied[2:, 0], 100.0)
    np.testing.assert_array_equal(run.u_applied[:6, 1], 0.0)
    np.testing.assert_array_equal(run.u_applied[6:, 1], -200.0)
    np.testing.assert_array_equal(run.delay[0], [0.01, 0.03])
    with pytest.raises(InputError, match="one profile or 2"):
        simulate(vehicle, FlatRoad(), PassiveController(), delay=delays * 2, settings=SHORT)


def test_smc_is_applied_per_corner_with_the_static_shares():
    nominal = load_vehicle("full_car").params
    smc = make_controller("smc", nominal, NoDelay())
    assert isinstance(smc, SlidingModeController)
    np.testing.assert_allclose(smc.settings.m_s_kg, nominal.static_sprung_shares_kg())
    assert smc.settings.m_u_kg == (30.2, 30.2, 49.7, 49.7)
    coupling = smc.describe()["coupling_ignored"]
    # What the decentralised law ignores: the effective mass at a strut is not its share.
    effective = np.array(coupling["effective_sprung_mass_kg"])
    assert np.all(effective < np.array(coupling["static_share_kg"]))
    assert np.abs(np.array(coupling["cross_coupling"]) - np.eye(4)).max() > 0.1


def test_dynamic_index_one_decouples_the_half_car_in_the_coupling_report():
    half = load_vehicle("half_car").params
    a, b = 1.116, 1.232
    index_one = half.m_s * a * b
    coupling = corner_coupling(half.replace(i_pitch=index_one, i_yaw=index_one + half.i_roll))
    np.testing.assert_allclose(coupling["cross_coupling"], np.eye(2), atol=1e-12)
    np.testing.assert_allclose(coupling["effective_sprung_mass_kg"], coupling["static_share_kg"],
                               rtol=1e-12)  # fmt: skip


def test_skyhook_gain_per_corner_from_its_quarter_car():
    nominal = load_vehicle("half_car").params
    sky = SkyhookController.from_params(nominal)
    expected = [skyhook_coefficient_N_s_per_m(nominal.quarter_car(i)) for i in range(2)]
    np.testing.assert_allclose(sky.c_sky_N_s_per_m, expected, rtol=1e-15)


def test_a_controller_with_the_wrong_number_of_forces_stops_the_run():
    from qcar_mj.sim.simulate import SimulationError

    class ThreeForces(PassiveController):
        def __call__(self, measurement, history):
            return np.zeros(3)

    with pytest.raises(SimulationError, match="returned 3 forces for 2 corners"):
        simulate(load_vehicle("half_car"), FlatRoad(), ThreeForces(), settings=SHORT)


@pytest.mark.parametrize(
    "name", ["half-bump", "full-bump", "full-one-sided-bump", "full-iso-c"]
)
def test_bundled_vehicle_scenarios_load(name):
    scenario = load_scenario(name)
    assert scenario.model_params.n_corners in (2, 4)
    roads = scenario.corner_roads()
    assert len(roads.roads) == scenario.model_params.n_corners


def test_per_corner_delay_tables_and_their_errors():
    table = {
        "vehicle": {"model": "half_car"},
        "road": {"type": "bump"},
        "delay": {"f": {"type": "constant", "delay_s": 0.01}, "r": {"type": "none"}},
    }
    scenario = parse_scenario(table)
    assert [d.max_delay_s for d in scenario.delays] == [0.01, 0.0]
    assert scenario.delay_estimates == scenario.delays
    with pytest.raises(InputError, match="missing 'r'"):
        parse_scenario({**table, "delay": {"f": {"type": "none"}}})
    with pytest.raises(InputError, match="'fl' is neither 'type' nor a corner"):
        parse_scenario({**table, "delay": {"fl": {"type": "none"}}})
    with pytest.raises(InputError, match=r"\[delay\].f: delay: unknown type"):
        parse_scenario({**table, "delay": {"f": {"type": "x"}, "r": {"type": "none"}}})


def test_scenario_overrides_per_corner_table():
    scenario = parse_scenario({
        "vehicle": {"model": "full_car", "m_s": 1200.0, "rl": {"k_s1": 35000.0}},
        "road": {"type": "bump"},
    })  # fmt: skip
    plant = scenario.plant().params
    assert plant.m_s == 1200.0 and plant.corner("rl").k_s1 == 35000.0
    assert plant.corner("rr").k_s1 == 32500.0
    with pytest.raises(InputError, match="unknown vehicle parameter 'k_s1_zz'"):
        parse_scenario({"vehicle": {"model": "full_car", "zz": {"k_s1": 1.0}}})

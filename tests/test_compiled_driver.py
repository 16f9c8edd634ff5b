"""The exact driver with compiled callbacks, stepper and loop gives the Python driver's
numbers bit for bit, words divergences the same, streams the same blocks, and falls back
to Python where a part has no compiled form."""

import dataclasses

import numpy as np
import pytest

from qcar_mj.analysis.trajectory import CORNER_ARRAYS
from qcar_mj.controllers.open_loop import OpenLoopForce
from qcar_mj.experiment import build_controller
from qcar_mj.inputs.delay import SinusoidalDelay
from qcar_mj.inputs.iso8608 import IsoRoad
from qcar_mj.scenarios import load_scenario
from qcar_mj.sim.simulate import DivergenceError, SimSettings, simulate
from qcar_mj.vehicle import callbacks
from qcar_mj.vehicle.compiled import CompiledUnavailableError
from qcar_mj.vehicle.forces import CoulombFriction
from qcar_mj.vehicle.model import load_vehicle

#: Two seconds of each scenario: enough for the bump, the delay's jumps and the kinks.
SHORT_S = 2.0


def _both(scenario, controller, **kwargs):
    settings = dataclasses.replace(scenario.settings, duration_s=SHORT_S, **kwargs)
    out = []
    for mode in ("python", "auto"):
        controller_obj = build_controller(scenario, controller)
        out.append(simulate(scenario.plant(), scenario.tracks, controller_obj,
                            delay=scenario.delays, settings=settings,
                            disturbance=scenario.disturbance, callbacks_mode=mode))  # fmt: skip
    return out


def _assert_identical(a, b):
    for name in ("t", "q", "q_dot", "q_ddot", *CORNER_ARRAYS):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.internals.keys() == b.internals.keys()
    for name in a.internals:
        np.testing.assert_array_equal(a.internals[name], b.internals[name], err_msg=name)
    assert a.diagnostics == b.diagnostics and a.status == b.status


@pytest.mark.parametrize(("scenario", "controller"), [
    ("paper-2", "smc"), ("paper-2-uncertain", "hinf"), ("paper-2", "lqr"),
    ("paper-3", "skyhook"), ("paper-1", "passive"), ("half-bump", "smc"),
    ("full-one-sided-bump", "lqr"), ("full-one-sided-bump", "skyhook"),
])  # fmt: skip
def test_the_compiled_path_is_the_python_driver_bit_for_bit(scenario, controller):
    python, native = _both(load_scenario(scenario), controller)
    _assert_identical(python, native)
    assert python.diagnostics["damper_kinks_located"] > 0


def test_options_limits_and_disturbances_stay_bit_identical():
    scenario = dataclasses.replace(load_scenario("paper-2"),
                                   disturbance=CoulombFriction(force_N=30.0))  # fmt: skip
    python, native = _both(scenario, "smc", force_limit_N=400.0, locate_damper_kinks=False)
    _assert_identical(python, native)
    assert np.abs(native.u_limited).max() == 400.0
    python, native = _both(load_scenario("paper-1"), "smc", split_at_jumps=False,
                           timestep_s=0.0005)  # fmt: skip
    _assert_identical(python, native)


def test_a_divergence_is_worded_and_cut_the_same():
    scenario = load_scenario("paper-2")
    settings = dataclasses.replace(scenario.settings, duration_s=SHORT_S, max_force_N=300.0)
    errors = []
    for mode in ("python", "auto"):
        with pytest.raises(DivergenceError) as caught:
            simulate(scenario.plant(), scenario.tracks, build_controller(scenario, "smc"),
                     delay=scenario.delays, settings=settings, callbacks_mode=mode)  # fmt: skip
        errors.append(caught.value)
    python, native = errors
    assert str(python) == str(native) and python.quantity == native.quantity == "u"
    _assert_identical(python.trajectory, native.trajectory)
    assert not callbacks.any_installed()


def test_blocks_and_progress_as_the_python_driver_streams_them():
    scenario = load_scenario("paper-1")
    settings = dataclasses.replace(scenario.settings, duration_s=SHORT_S)
    blocks = {"python": [], "auto": []}
    fractions = []
    for mode in blocks:
        simulate(scenario.plant(), scenario.tracks, build_controller(scenario, "lqr"),
                 delay=scenario.delays, settings=settings, callbacks_mode=mode,
                 on_block=blocks[mode].append, block_size=300,
                 progress=fractions.append if mode == "auto" else None)  # fmt: skip
    assert [len(b) for b in blocks["auto"]] == [len(b) for b in blocks["python"]]
    for a, b in zip(blocks["python"], blocks["auto"], strict=True):
        np.testing.assert_array_equal(a.zs, b.zs)
    assert fractions[-1] == 1.0 and fractions == sorted(fractions)


def test_parts_without_a_compiled_form_run_in_python():
    vehicle = load_vehicle()
    iso = IsoRoad("C", 20.0, seed=1)
    settings = SimSettings(duration_s=0.2, timestep_s=0.001, integrator="rk4")
    force = OpenLoopForce(lambda t: 100.0)
    with pytest.raises(CompiledUnavailableError, match="ISO 8608"):
        simulate(vehicle, iso, force, settings=settings, callbacks_mode="compiled")
    a = simulate(vehicle, iso, force, settings=settings, callbacks_mode="auto")
    b = simulate(vehicle, iso, force, settings=settings, callbacks_mode="python")
    _assert_identical(a, b)
    delay = SinusoidalDelay(0.015, 0.01, 0.5)
    bump = load_scenario("paper-1").tracks
    a = simulate(vehicle, bump, force, delay=delay, settings=settings)  # compiled callbacks
    b = simulate(vehicle, bump, force, delay=delay, settings=settings, callbacks_mode="python")
    _assert_identical(a, b)


def test_a_subclass_of_a_controller_is_not_taken_for_its_array_law():
    from qcar_mj.controllers.array_laws import UnsupportedControllerError, law_of
    from qcar_mj.controllers.skyhook import SkyhookController
    from qcar_mj.sim.batch import BatchRun, run_batch

    class Halved(SkyhookController):
        def __call__(self, measurement, history):
            return 0.5 * super().__call__(measurement, history)

    scenario = load_scenario("paper-1")
    settings = dataclasses.replace(scenario.settings, duration_s=SHORT_S)
    vehicle = scenario.plant()
    halved = Halved.from_params(vehicle.params)
    with pytest.raises(UnsupportedControllerError):
        law_of(halved, 1, 1)
    with pytest.raises(UnsupportedControllerError):
        run_batch(scenario.model, [BatchRun(vehicle.params, scenario.corner_roads(),
                                            scenario.delays, halved, settings)])  # fmt: skip
    run = simulate(vehicle, scenario.tracks, halved, settings=settings)  # its own law ran
    c_sky, c_ground = halved.c_sky_N_s_per_m, halved.c_ground_N_s_per_m
    np.testing.assert_array_equal(run.u, 0.5 * (-c_sky * run.zs_dot - c_ground * run.zu_dot))

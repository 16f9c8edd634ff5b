"""Python code in the compiled paths (`qcar_mj.inputs.python_functions`): a controller, a
road or a delay profile written in Python runs through the same driver, stepper, queue
and force laws, and gives the numbers of its compiled twin bit for bit; its exceptions
come out as the run's failure at the right instant."""

import dataclasses
import math

import numpy as np
import pytest

from qcar_mj.analysis.trajectory import CORNER_ARRAYS
from qcar_mj.controllers.lqr import LQRController
from qcar_mj.controllers.registry import law_of
from qcar_mj.controllers.skyhook import SkyhookController
from qcar_mj.controllers.smc import SlidingModeController
from qcar_mj.errors import InputError
from qcar_mj.experiment import build_controller
from qcar_mj.inputs.delay import CallableDelay, DelayBoundsError, SinusoidalDelay
from qcar_mj.inputs.roads import BumpRoad, Road
from qcar_mj.scenarios import load_scenario
from qcar_mj.sim.batch import BatchRun, run_batch
from qcar_mj.sim.simulate import DivergenceError, SimulationError, simulate
from qcar_mj.vehicle import callbacks

#: Two seconds of each scenario: enough for the bump, the delay's jumps and the kinks.
SHORT_S = 2.0


def _run(scenario, controller, **kwargs):
    settings = dataclasses.replace(scenario.settings, duration_s=SHORT_S)
    return simulate(scenario.plant(), kwargs.pop("road", scenario.tracks), controller,
                    delay=kwargs.pop("delay", scenario.delays), settings=settings,
                    disturbance=scenario.disturbance, **kwargs)  # fmt: skip


def _assert_identical(a, b):
    for name in ("t", "q", "q_dot", "q_ddot", *CORNER_ARRAYS):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.internals.keys() == b.internals.keys()
    for name in a.internals:
        np.testing.assert_array_equal(a.internals[name], b.internals[name], err_msg=name)
    assert a.diagnostics == b.diagnostics and a.status == b.status


def _in_python(controller):
    """The same controller as a subclass: no compiled law, so the driver calls its
    ``__call__`` through Python (which evaluates the same law)."""
    twin = type(f"Python{type(controller).__name__}", (type(controller),), {})
    other = twin.__new__(twin)
    other.__dict__.update(controller.__dict__)
    assert law_of(other, 1, 1) is None
    return other


@pytest.mark.parametrize(("scenario", "controller"), [
    ("paper-2", "smc"), ("paper-2-uncertain", "hinf"), ("paper-3", "skyhook"),
    ("half-bump", "smc"), ("full-one-sided-bump", "lqr"),
])  # fmt: skip
def test_a_controller_in_python_gives_its_compiled_laws_numbers(scenario, controller):
    scenario = load_scenario(scenario)
    compiled = _run(scenario, build_controller(scenario, controller))
    python = _run(scenario, _in_python(build_controller(scenario, controller)))
    _assert_identical(compiled, python)
    assert compiled.diagnostics["damper_kinks_located"] > 0
    assert np.abs(compiled.u).max() > 1.0


class PythonBump(Road):
    """The paper's bump written in Python (the formula of `BumpRoad`)."""

    type_name = "python-bump"

    def __init__(self, bump: BumpRoad, fail_at_s: float = math.inf) -> None:
        self.bump, self.fail_at_s = bump, fail_at_s

    @property
    def breakpoints_s(self):
        return self.bump.breakpoints_s

    def __call__(self, t_s):
        if t_s >= self.fail_at_s:
            raise ZeroDivisionError("the road failed")
        b = self.bump
        if t_s < b.start_s or t_s > b._end_s:
            return 0.0, 0.0
        phase = b._omega_rad_per_s * (t_s - b.start_s)
        half_h = 0.5 * b.height_m
        return half_h * (1.0 - math.cos(phase)), half_h * b._omega_rad_per_s * math.sin(phase)


def _python_delay(profile: SinusoidalDelay, fail_at_s: float = math.inf) -> CallableDelay:
    def h(t):
        if t >= fail_at_s:
            return 1.0  # beyond its declared bound: the profile raises
        return profile.mean_s + profile.amplitude_s * math.sin(profile._omega_rad_s * t
                                                               + profile.phase_rad)

    def rate(t):
        w = profile._omega_rad_s
        return profile.amplitude_s * w * math.cos(w * t + profile.phase_rad)

    return CallableDelay(h, profile.max_delay_s, profile.max_rate, rate)


def test_a_road_and_a_delay_in_python_give_their_compiled_twins_numbers():
    scenario = load_scenario("paper-2")
    (profile,) = {p for p in scenario.delays}
    for controller in ("smc", "lqr"):
        compiled = _run(scenario, build_controller(scenario, controller))
        python = _run(scenario, build_controller(scenario, controller),
                      road=PythonBump(BumpRoad()), delay=_python_delay(profile))  # fmt: skip
        _assert_identical(compiled, python)


def test_exceptions_of_python_functions_stop_the_run_at_their_instant():
    scenario = load_scenario("paper-2")
    # the road fails at the last stage of the step to t = 0.5 s: in the period from 0.499 s
    with pytest.raises(SimulationError, match=r"run failed at t = 0\.499 s: ZeroDivisionError: "
                       "the road failed") as caught:  # fmt: skip
        _run(scenario, build_controller(scenario, "lqr"), road=PythonBump(BumpRoad(), 0.5))
    assert len(caught.value.trajectory) == 500 and caught.value.trajectory.t[-1] == 0.499
    (profile,) = {p for p in scenario.delays}
    with pytest.raises(SimulationError, match="DelayBoundsError") as caught:
        _run(scenario, build_controller(scenario, "smc"), delay=_python_delay(profile, 0.3))
    assert isinstance(caught.value.__cause__, DelayBoundsError)
    assert caught.value.time_s == pytest.approx(0.3, abs=2e-3)

    class Failing(SkyhookController):
        def __call__(self, measurement, history):
            if measurement.t_s >= 0.25:
                raise KeyError("no such sensor")
            return super().__call__(measurement, history)

    failing = Failing.from_params(scenario.plant().params)
    with pytest.raises(SimulationError, match=r"run failed at t = 0\.25 s: KeyError") as caught:
        _run(scenario, failing)
    assert len(caught.value.trajectory) == 250

    class Wrong(SkyhookController):
        def __call__(self, measurement, history):
            return np.zeros(3)

    with pytest.raises(SimulationError, match="returned 3 forces for 1 corners"):
        _run(scenario, Wrong.from_params(scenario.plant().params))
    assert not callbacks.any_installed()


def test_a_ctrl_c_in_python_code_keeps_the_partial_run():
    from qcar_mj.sim.simulate import SimulationInterrupted

    scenario = load_scenario("paper-1")

    class Interrupted(SkyhookController):
        def __call__(self, measurement, history):
            if measurement.t_s >= 0.1:
                raise KeyboardInterrupt
            return super().__call__(measurement, history)

    with pytest.raises(SimulationInterrupted) as caught:
        _run(scenario, Interrupted.from_params(scenario.plant().params))
    assert len(caught.value.trajectory) == 100


def test_a_divergence_is_worded_once_with_its_bound_and_unit():
    scenario = load_scenario("paper-2")
    settings = dataclasses.replace(scenario.settings, duration_s=SHORT_S, max_force_N=300.0)
    with pytest.raises(DivergenceError) as caught:
        simulate(scenario.plant(), scenario.tracks, build_controller(scenario, "smc"),
                 delay=scenario.delays, settings=settings)  # fmt: skip
    error = caught.value
    assert str(error) == (f"diverged at t = {error.time_s:.6g} s: controller output u = "
                          f"{error.value:.6g} N, beyond its bound 300 N")  # fmt: skip
    assert error.quantity == "u" and error.trajectory.status == str(error)
    assert not callbacks.any_installed()


def test_blocks_and_progress_are_streamed():
    scenario = load_scenario("paper-1")
    blocks, fractions = [], []
    whole = _run(scenario, build_controller(scenario, "lqr"), on_block=blocks.append,
                 block_size=300, progress=fractions.append)  # fmt: skip
    assert [len(b) for b in blocks] == [300] * 6 + [201]
    np.testing.assert_array_equal(np.concatenate([b.zs for b in blocks]), whole.zs)
    assert fractions[-1] == 1.0 and fractions == sorted(fractions)


def test_a_subclass_of_a_controller_is_not_taken_for_its_compiled_law():
    class Halved(SkyhookController):
        def __call__(self, measurement, history):
            return 0.5 * super().__call__(measurement, history)

    scenario = load_scenario("paper-1")
    settings = dataclasses.replace(scenario.settings, duration_s=SHORT_S)
    vehicle = scenario.plant()
    halved = Halved.from_params(vehicle.params)
    assert law_of(halved, 1, 1) is None
    assert law_of(SkyhookController.from_params(vehicle.params), 1, 1) is not None
    with pytest.raises(InputError, match="has no compiled law"):
        run_batch(scenario.model, [BatchRun(vehicle.params, scenario.corner_roads(),
                                            scenario.delays, halved, settings)])  # fmt: skip
    run = simulate(vehicle, scenario.tracks, halved, settings=settings)  # its own law ran
    c_sky, c_ground = halved.c_sky_N_s_per_m, halved.c_ground_N_s_per_m
    np.testing.assert_array_equal(run.u, 0.5 * (-c_sky * run.zs_dot - c_ground * run.zu_dot))
    with pytest.raises(InputError, match=r"has no compiled law \(a dynamic law"):
        controller = build_controller(scenario, "hinf-delay")
        run_batch(scenario.model, [BatchRun(vehicle.params, scenario.corner_roads(),
                                            scenario.delays, controller, settings)])  # fmt: skip
    assert isinstance(LQRController(vehicle.params), LQRController)
    assert SlidingModeController is not None

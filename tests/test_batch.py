"""The batch engine against the exact single-car driver, its determinism, divergence as a
row, and the accumulated metrics against `compute_metrics`."""

import dataclasses
import math

import numpy as np
import pytest

from qcar_mj.analysis.batch_metrics import metrics_of_trajectory
from qcar_mj.analysis.metrics import compute_metrics
from qcar_mj.experiment import build_controller, run_scenario
from qcar_mj.scenarios import load_scenario
from qcar_mj.sim.batch import BatchRun, run_batch
from qcar_mj.sim.settings import SimSettings

#: Batch against the exact driver on the paper's delayed bump (the README's table states
#: the bound measured on every bundled scenario; this is a small batch of it).
AGREEMENT_RTOL = 1e-4


def _run(scenario, controller, **params):
    plant = scenario.plant().params.replace(**params)
    return BatchRun(plant, scenario.corner_roads(), scenario.delays,
                    build_controller(scenario, controller), scenario.settings,
                    scenario.disturbance, scenario.metrics_window_s)  # fmt: skip


def _relative(a: dict, b: dict) -> float:
    return max(abs(a[k] - b[k]) / max(abs(b[k]), 1e-12) for k in b)


def test_a_batch_of_one_is_the_exact_driver_when_the_driver_splits_nothing():
    scenario = load_scenario("paper-1")
    settings = dataclasses.replace(scenario.settings, split_at_jumps=False,
                                   locate_damper_kinks=False)  # fmt: skip
    scenario = dataclasses.replace(scenario, settings=settings)
    for controller in ("passive", "lqr", "smc"):
        (batch,) = run_batch(scenario.model, [_run(scenario, controller)])
        single = run_scenario(scenario, controller)
        assert batch.status == single.status == "completed"
        assert _relative(batch.metrics.as_dict(), single.metrics.as_dict()) < 1e-12


@pytest.mark.parametrize("controller", ["smc", "hinf", "lqr", "skyhook", "passive"])
def test_a_batch_agrees_with_the_exact_driver_under_a_time_varying_delay(controller):
    scenario = load_scenario("paper-2")
    runs = [_run(scenario, controller), _run(scenario, controller, m_s=680.0)]
    batch = run_batch(scenario.model, runs)
    single = run_scenario(scenario, controller)
    assert _relative(batch[0].metrics.as_dict(), single.metrics.as_dict()) < AGREEMENT_RTOL
    assert math.isclose(batch[0].growth_ratio, single.growth_ratio, rel_tol=AGREEMENT_RTOL)
    assert batch[0].max_travel_m == pytest.approx(single.max_travel_m, rel=AGREEMENT_RTOL)
    assert batch[0].verdict.word == single.verdict.word
    assert batch[0].metrics.as_dict() != batch[1].metrics.as_dict()


@pytest.mark.parametrize(("name", "controller"), [("full-one-sided-bump", "smc"),
                                                  ("half-bump", "lqr")])  # fmt: skip
def test_half_and_full_cars_run_as_replicas(name, controller):
    scenario = load_scenario(name)
    short = dataclasses.replace(scenario.settings, duration_s=2.0)
    scenario = dataclasses.replace(scenario, settings=short)
    (batch,) = run_batch(scenario.model, [_run(scenario, controller)])
    single = run_scenario(scenario, controller)
    assert _relative(batch.metrics.as_dict(), single.metrics.as_dict()) < AGREEMENT_RTOL
    assert "rms_weighted_acc" in batch.metrics


def test_a_run_does_not_depend_on_its_batch():
    scenario = load_scenario("paper-2")
    masses = [520.0, 600.0, 690.0, 575.0, 640.0]
    runs = [_run(scenario, "smc", m_s=m) for m in masses]
    forward = run_batch(scenario.model, runs)
    backward = run_batch(scenario.model, runs[::-1])[::-1]
    alone = run_batch(scenario.model, runs[2:3])
    def fields(results):  # every metric and field, bit for bit
        return [r.as_json() for r in results]

    assert fields(forward) == fields(backward)
    assert fields(alone) == fields(forward[2:3])
    assert fields(run_batch(scenario.model, runs, threads=2)) == fields(forward)


def test_a_diverged_replica_is_a_row_and_leaves_the_others_alone():
    scenario = load_scenario("paper-2")
    fragile = dataclasses.replace(scenario.settings, max_force_N=300.0)
    diverging = dataclasses.replace(_run(scenario, "smc"), settings=fragile)
    healthy = _run(scenario, "lqr")
    healthy_smc = _run(scenario, "smc", m_s=650.0)
    together = run_batch(scenario.model, [healthy_smc, diverging])
    assert run_batch(scenario.model, [healthy_smc])[0].as_json() == together[0].as_json()
    single = run_scenario(dataclasses.replace(scenario, settings=fragile), "smc")
    assert single.diverged and together[1].diverged
    assert together[1].status == single.status
    assert together[1].diverged_quantity == "u"
    assert together[1].samples == len(single.trajectory)
    assert _relative(together[1].metrics.as_dict(), single.metrics.as_dict()) < AGREEMENT_RTOL
    assert not run_batch(scenario.model, [healthy])[0].diverged


@pytest.mark.parametrize("window", [None, (0.8, 2.55), (1.2345, 9.0)])
def test_accumulated_metrics_are_compute_metrics(window):
    scenario = load_scenario("full-one-sided-bump")
    short = dataclasses.replace(scenario.settings, duration_s=3.0)
    outcome = run_scenario(dataclasses.replace(scenario, settings=short), "skyhook")
    expected = compute_metrics(outcome.trajectory, outcome.plant_params, window)
    got, growth = metrics_of_trajectory(outcome.trajectory, outcome.plant_params, window)
    assert list(got.as_dict()) == list(expected.as_dict())
    for key, value in expected.as_dict().items():
        assert got[key] == pytest.approx(value, rel=1e-12, abs=1e-300), key
    assert growth == pytest.approx(outcome.growth_ratio, rel=1e-15)


def test_accumulated_metrics_of_a_diverged_quarter_car():
    scenario = load_scenario("paper-2")
    fragile = SimSettings(duration_s=5.0, timestep_s=0.001, integrator="rk4", max_force_N=300.0)
    outcome = run_scenario(dataclasses.replace(scenario, settings=fragile), "smc")
    assert outcome.diverged
    expected = compute_metrics(outcome.trajectory, outcome.plant_params, None)
    got, growth = metrics_of_trajectory(outcome.trajectory, outcome.plant_params)
    np.testing.assert_allclose(list(got.as_dict().values()), list(expected.as_dict().values()),
                               rtol=1e-12)  # fmt: skip
    assert growth == math.inf

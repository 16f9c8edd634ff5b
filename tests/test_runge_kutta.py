"""`qcar_mj.sim.runge_kutta`: MuJoCo's RK4 written out gives ``mj_RungeKutta``'s numbers bit
for bit; with the position stage skipped it still does on a model of slide joints, and
does not on a model with a hinge (the reason `position_stage_is_constant` exists); the
batch engine's results are the same with the stage skipped or evaluated."""

import dataclasses

import mujoco
import numpy as np
import pytest

from qcar_mj.experiment import build_controller
from qcar_mj.scenarios import load_scenario
from qcar_mj.sim import batch
from qcar_mj.sim.runge_kutta import (
    STAGE_NONE,
    STAGE_POS,
    new_work,
    position_stage_is_constant,
    rk4_step,
    step_arrays,
)

# Two stacked bodies on slide joints with springs, dampers and gravity (a quarter car with
# MuJoCo's own forces), and the same with a hinge joint on the upper body.
_SLIDES = """
<mujoco><option timestep="0.002" integrator="RK4"><flag contact="disable" constraint="disable"/>
</option><worldbody>
 <body name="wheel" pos="0 0 0.3"><joint name="zu" type="slide" axis="0 0 1" stiffness="2e5"
   damping="30" springref="-0.01"/><inertial pos="0 0.01 0" mass="40" diaginertia="1 2 3"/>
  <body name="chassis" pos="0.1 0 0.4"><joint name="zs" type="slide" axis="0 0 1"
    stiffness="2e4" damping="1500"/>{hinge}<inertial pos="0.02 0 0.05" mass="300"
    diaginertia="30 40 50"/></body></body>
 <body name="side" pos="1 0 0"><joint name="x" type="slide" axis="1 0.5 0" stiffness="900"/>
  <inertial pos="0 0 0" mass="5" diaginertia="0.1 0.1 0.1"/></body>
</worldbody></mujoco>
"""
_HINGE = '<joint name="pitch" type="hinge" axis="0 1 0" stiffness="3e3"/>'


def _model(with_hinge: bool) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(_SLIDES.format(hinge=_HINGE if with_hinge else ""))


def _start(model: mujoco.MjModel) -> mujoco.MjData:
    data = mujoco.MjData(model)
    data.qpos[:] = np.linspace(0.02, -0.03, model.nq)
    data.qvel[:] = np.linspace(-0.4, 0.7, model.nv)
    data.time = 0.125
    return data


#: What a step leaves in mjData and the next one reads: the state, its accelerations, the
#: forces, time.
_STATE = ("qpos", "qvel", "qacc", "qacc_warmstart", "qacc_smooth", "qfrc_passive",
          "qfrc_bias", "qfrc_smooth", "time")  # fmt: skip


def _arrays(data: mujoco.MjData, names=None) -> dict[str, np.ndarray]:
    """Every numeric array of ``data`` (or those named), copied; not the timers and
    statistics of the call itself."""
    out = {}
    for name in names or dir(data):
        if name.startswith("_") or name in ("timer", "solver", "warning", "maxuse_stack",
                                            "maxuse_arena", "maxuse_threadstack"):  # fmt: skip
            continue
        value = getattr(data, name)
        if isinstance(value, (np.ndarray, float)):
            out[name] = np.array(value, copy=True)
    return out


def _mujoco_rk4(model, steps, names=_STATE):
    data = _start(model)
    out = []
    for _ in range(steps):
        mujoco.mj_forward(model, data)
        mujoco.mj_RungeKutta(model, data, 4)
        out.append(_arrays(data, names))
    return out


def _ours(model, steps, skip, names=_STATE):
    data = _start(model)
    work = new_work(model)
    arrays = step_arrays(data)
    mujoco.mj_fwdPosition(model, data)  # the position stage once
    out = []
    for _ in range(steps):
        mujoco.mj_forwardSkip(model, data, skip, 0)
        rk4_step(model._address, data._address, arrays, float(model.opt.timestep), skip, work)
        out.append(_arrays(data, names))
    return out


def _same(a: list[dict], b: list[dict]) -> bool:
    return len(a) == len(b) and all(
        x.keys() == y.keys() and all(np.array_equal(x[k], y[k]) for k in x)
        for x, y in zip(a, b, strict=True))  # fmt: skip


def _largest_difference(a: list[dict], b: list[dict]) -> float:
    return max(float(np.abs(x[k] - y[k]).max()) for x, y in zip(a, b, strict=True) for k in x)


@pytest.mark.parametrize("with_hinge", [False, True])
def test_written_out_rk4_is_mujocos_bit_for_bit(with_hinge):
    model = _model(with_hinge)
    every = tuple(_arrays(mujoco.MjData(model)))  # all of mjData: the same after each step
    assert len(every) > 50
    theirs = _mujoco_rk4(model, 400, every)
    assert np.ptp([s["qpos"][0] for s in theirs]) > 1e-3  # the state moves
    assert _same(_ours(model, 400, STAGE_NONE, every), theirs)


def test_slide_joints_skip_the_position_stage_bit_for_bit():
    model = _model(False)
    assert position_stage_is_constant(model)
    assert _same(_ours(model, 400, STAGE_POS), _mujoco_rk4(model, 400))


def test_a_hinge_changes_the_result_when_its_position_stage_is_skipped():
    model = _model(True)
    assert not position_stage_is_constant(model)
    skipped, theirs = _ours(model, 400, STAGE_POS), _mujoco_rk4(model, 400)
    assert not _same(skipped, theirs)
    assert _largest_difference(skipped, theirs) > 1e-9


def test_what_keeps_the_position_stage():
    spec = mujoco.MjSpec.from_string(_SLIDES.format(hinge=""))
    spec.option.disableflags = 0  # contacts and constraints on
    assert not position_stage_is_constant(spec.compile())
    with pytest.raises(ValueError, match="slide and hinge"):
        new_work(mujoco.MjModel.from_xml_string(
            "<mujoco><worldbody><body><freejoint/><geom size='0.1'/></body></worldbody></mujoco>"))


def _results(scenario_name, factors, duration=1.0, integrator="rk4"):
    scenario = load_scenario(scenario_name)
    base = scenario.plant().params
    settings = dataclasses.replace(scenario.settings, duration_s=duration,
                                   integrator=integrator)  # fmt: skip
    controller = build_controller(scenario, "smc")
    runs = [batch.BatchRun(base.replace(m_s=base.m_s * f), scenario.corner_roads(),
                           scenario.delays, controller, settings)
            for f in factors]  # fmt: skip
    return [r.as_json() for r in batch.run_batch(scenario.model, runs)]


@pytest.mark.parametrize("integrator", ["rk4", "euler", "implicit", "implicitfast"])
def test_the_batch_gives_the_same_results_with_the_stage_skipped(monkeypatch, integrator):
    skipped = _results("paper-2", (0.8, 1.0, 1.3), integrator=integrator)
    monkeypatch.setattr(batch, "position_stage_is_constant", lambda model: False)
    assert _results("paper-2", (0.8, 1.0, 1.3), integrator=integrator) == skipped


def test_the_batch_would_change_a_full_car_if_it_skipped_the_stage(monkeypatch):
    evaluated = _results("full-bump", (1.0,), duration=2.0)
    monkeypatch.setattr(batch, "position_stage_is_constant", lambda model: True)
    assert _results("full-bump", (1.0,), duration=2.0) != evaluated

"""The Python API (`import qcar_mj as qm`), controllers of the user's own from a file,
the registry as the one place a controller is described."""

import json
import textwrap

import numpy as np
import pytest

import qcar_mj as qm
from qcar_mj.cli import build_parser, main
from qcar_mj.controllers.registry import CONTROLLER_NAMES, entries, make_controller

GROUNDHOOK = '''
import numpy as np


class Groundhook:
    name = "groundhook"
    internal_names = ()

    def __init__(self, c_gnd_N_s_per_m=3000.0):
        self.c = c_gnd_N_s_per_m

    def reset(self):
        pass

    def __call__(self, measurement, history):
        return -self.c * measurement.zu_dot

    def internals(self):
        return np.zeros((0, 1))

    def describe(self):
        return {"name": self.name, "c_gnd_N_s_per_m": self.c}


class NotAController:
    name = "nothing"
'''


def test_every_public_name_resolves():
    assert qm.__version__
    for name in qm.__all__:
        assert getattr(qm, name) is not None, name
    assert set(dir(qm)) == set(qm.__all__)
    with pytest.raises(AttributeError, match="no attribute 'simulator'"):
        qm.simulator  # noqa: B018


def test_run_gives_metrics_verdict_trajectory_and_a_frame():
    result = qm.run("paper-1", "lqr")
    assert isinstance(result, qm.RunResult) and result.verdict.word == "kept stability"
    assert result.metrics["itae_suspension"] > 0 and result.metrics_units["itae_suspension"] == (
        "m s^2")  # fmt: skip
    frame = result.to_pandas()
    assert len(frame) == len(result.trajectory) == 5001 and frame.index.name == "t"
    np.testing.assert_array_equal(frame["zs"].to_numpy(), result.trajectory.zs[:, 0])
    assert {"zs", "zu_dot", "u_applied", "delay"} <= set(frame.columns)


def test_a_full_cars_frame_has_per_corner_columns():
    scenario = qm.make_scenario("short", vehicle="full_car", road=qm.BumpRoad(),
                                settings=qm.SimSettings(duration_s=0.5))  # fmt: skip
    frame = qm.run(scenario, "passive").to_pandas()
    assert {"zs_fl", "zs_rr", "u_applied_fr", "heave", "pitch_dot", "roll_ddot"} <= set(frame)


def test_a_scenario_from_python_objects_is_the_scenario_file():
    from_file = qm.load_scenario("paper-2")
    built = qm.make_scenario(
        "paper-2", road=qm.BumpRoad(), delay=qm.SinusoidalDelay(0.015, 0.010, 0.5),
        settings=from_file.settings, metrics_window_s=from_file.metrics_window_s,
    )  # fmt: skip
    assert built.delays[0] == from_file.delays[0] and built.tracks.left == from_file.tracks.left
    a, b = qm.run(from_file, "smc"), qm.run(built, "smc")
    assert a.metrics.as_dict() == b.metrics.as_dict()
    with pytest.raises(qm.InputError, match="unknown vehicle parameter 'm_z'"):
        qm.make_scenario(overrides={"m_z": 1.0})
    with pytest.raises(qm.InputError, match="delay: one DelayProfile or 1"):
        qm.make_scenario(delay=[qm.NoDelay(), qm.NoDelay()])


def test_a_controller_of_your_own_from_a_file(tmp_path):
    path = tmp_path / "hooks.py"
    path.write_text(GROUNDHOOK, encoding="utf-8")
    scenario = qm.load_scenario("paper-1")
    result = qm.run(scenario, f"{path}:Groundhook")
    assert result.controller == "groundhook" and result.kept_stability
    np.testing.assert_array_equal(result.trajectory.u, -3000.0 * result.trajectory.zu_dot)
    soft = make_controller(f"{path}:Groundhook", scenario.nominal_params(), scenario.delays,
                           {"c_gnd_N_s_per_m": 10.0})  # fmt: skip
    assert soft.c == 10.0


@pytest.mark.parametrize(("reference", "message"), [
    ("missing.py:Groundhook", "file not found"),
    ("{dir}/hooks.py:Skyhook",
     "has no class 'Skyhook' (classes there: Groundhook, NotAController)"),
    ("{dir}/hooks.py:NotAController", "does not follow the controller protocol"),
    ("{dir}/broken.py:Anything", "importing broken.py failed: ZeroDivisionError"),
])  # fmt: skip
def test_a_bad_controller_file_is_named(tmp_path, capsys, reference, message):
    (tmp_path / "hooks.py").write_text(GROUNDHOOK, encoding="utf-8")
    (tmp_path / "broken.py").write_text("1 / 0\n", encoding="utf-8")
    reference = reference.format(dir=tmp_path)
    with pytest.raises(qm.InputError, match="controller '.*" + message.split("(")[0]):
        qm.run("paper-1", reference)
    assert main(["run", "paper-1", "--controller", reference]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1 and "Traceback" not in err


def test_options_of_a_controller_of_your_own_are_its_keywords(tmp_path):
    path = tmp_path / "hooks.py"
    path.write_text(GROUNDHOOK, encoding="utf-8")
    with pytest.raises(qm.InputError, match=r"Groundhook.*refused its arguments"):
        make_controller(f"{path}:Groundhook", qm.load_vehicle().params, qm.NoDelay(),
                        {"c_sky": 1.0})  # fmt: skip


def test_a_scenario_names_a_controller_file_beside_it(tmp_path, capsys):
    (tmp_path / "hooks.py").write_text(GROUNDHOOK, encoding="utf-8")
    scenario = tmp_path / "mine.toml"
    scenario.write_text(textwrap.dedent("""
        [road]
        type = "bump"
        [controller]
        name = "hooks.py:Groundhook"
        [controller.options."hooks.py:Groundhook"]
        c_gnd_N_s_per_m = 1500.0
        [sim]
        duration_s = 1.0
    """), encoding="utf-8")  # fmt: skip
    assert main(["run", str(scenario), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["controller"] == "groundhook"
    assert report["controller_settings"]["c_gnd_N_s_per_m"] == 1500.0
    scenario.write_text(scenario.read_text().replace("hooks.py:", "nowhere.py:"))
    assert main(["run", str(scenario)]) == 2
    assert "controller file not found" in capsys.readouterr().err


def test_a_sweep_refuses_a_controller_without_a_compiled_law(tmp_path):
    (tmp_path / "hooks.py").write_text(GROUNDHOOK, encoding="utf-8")
    sweep = {"sweep": {"base": "paper-1", "controllers": [f"{tmp_path}/hooks.py:Groundhook"]},
             "grid": [{"key": "vehicle.m_s", "values": [500.0]}]}  # fmt: skip
    with pytest.raises(qm.InputError, match=r"Groundhook' cannot run in a batch: a class of "
                       "your own has no compiled law"):  # fmt: skip
        qm.sweep(sweep, tmp_path / "out")


def test_the_registry_is_the_one_description_of_each_controller():
    assert tuple(e.name for e in entries()) == CONTROLLER_NAMES
    run = build_parser()._subparsers._group_actions[0].choices["run"]
    help_text = run.format_help()
    for entry in entries():
        assert entry.description and entry.name in help_text
        assert (entry.law is None) == (entry.no_law_reason is not None)
    assert "FILE.py:Class" in help_text
    with pytest.raises(qm.InputError, match="allowed: passive, smc, hinf, hinf-delay, lqr, "
                       "skyhook, or a class of your own"):  # fmt: skip
        make_controller("pid", qm.load_vehicle().params, qm.NoDelay())


def test_a_controller_registered_from_python_runs_by_name():
    from qcar_mj.controllers.entry import ControllerEntry
    from qcar_mj.controllers.registry import register
    from qcar_mj.controllers.skyhook import SkyhookController

    class Soft(SkyhookController):
        name = "soft-sky"

    register(ControllerEntry(
        name="soft-sky", description="skyhook at 500 N s/m", cls=Soft, options=(),
        build=lambda nominal, delay, options: Soft(500.0),
        no_law_reason="a subclass, run through its Python __call__"))  # fmt: skip
    try:
        result = qm.run("paper-1", "soft-sky")
        np.testing.assert_array_equal(result.trajectory.u, -500.0 * result.trajectory.zs_dot)
        with pytest.raises(qm.InputError, match="registered already"):
            register(ControllerEntry(name="soft-sky", description="", cls=Soft, options=(),
                                     build=lambda *a: Soft(1.0), no_law_reason="-"))
    finally:
        from qcar_mj.controllers import registry

        registry._ENTRIES.pop("soft-sky", None)

"""Scenario files: the bundled paper scenarios and the errors for bad files."""

import pytest

import qcar_mj as qm
from qcar_mj.cli import main
from qcar_mj.errors import InputError
from qcar_mj.inputs.delay import ConstantDelay, NoDelay, SinusoidalDelay
from qcar_mj.inputs.roads import BumpRoad, SineRoad
from qcar_mj.recording.content import context_markdown
from qcar_mj.scenarios import bundled_scenarios, load_scenario


def test_the_paper_scenarios_are_bundled_as_stated():
    assert {"paper-1", "paper-2", "paper-3"} <= set(bundled_scenarios())
    one, two, three = (load_scenario(f"paper-{i}") for i in (1, 2, 3))
    assert one.road == BumpRoad(height_m=0.1, length_m=5.0, speed_m_per_s=12.5)
    assert one.delay == NoDelay() and one.settings.duration_s == 5.0
    figure6 = SinusoidalDelay(mean_s=0.015, amplitude_s=0.010, frequency_hz=0.5)
    assert two.delay == figure6 and two.road == one.road
    assert three.road == SineRoad(amplitude_m=0.2, frequency_hz=3.0)  # 0.2 sin(6 pi t)
    assert three.delay == figure6 and three.settings.duration_s == 10.0
    assert figure6.max_delay_s == pytest.approx(0.025) and figure6.max_rate < 0.032
    for scenario in (one, two, three):
        assert scenario.controller == "smc" and scenario.delay_estimate == scenario.delay


@pytest.mark.parametrize("i", [1, 2, 3])
def test_uncertain_variants_keep_the_controllers_nominal(i):
    scenario = load_scenario(f"paper-{i}-uncertain")
    assert scenario.plant().params.m_s == 700.0
    assert scenario.nominal_params().m_s == 600.0
    plain = load_scenario(f"paper-{i}")
    assert (scenario.road, scenario.delay, scenario.settings) == (
        plain.road, plain.delay, plain.settings)  # fmt: skip


def _write(tmp_path, text):
    path = tmp_path / "s.toml"
    path.write_text(text)
    return path


def test_a_full_user_scenario(tmp_path):
    path = _write(
        tmp_path,
        """
name = "mine"
[vehicle]
m_s = 650.0
[vehicle.disturbance]
type = "coulomb"
force_N = 20.0
[road]
type = "sine"
amplitude_m = 0.01
frequency_hz = 2.0
[delay]
type = "constant"
delay_s = 0.01
[controller]
name = "lqr"
delay_estimate = { type = "constant", delay_s = 0.02 }
nominal = { m_s = 550.0 }
[controller.options.smc]
boundary_layer = 0.01
[sim]
duration_s = 1.0
control_rate_hz = 500.0
force_limit_N = 3000.0
metrics_window_s = [0.0, 0.5]
""",
    )
    s = load_scenario(path)
    assert s.name == "mine" and s.plant().params.m_s == 650.0
    assert s.nominal_params().m_s == 550.0 and s.delay_estimate == ConstantDelay(0.02)
    assert s.options_for("smc") == {"boundary_layer": 0.01} and s.options_for("lqr") == {}
    assert s.settings.force_limit_N == 3000.0 and s.metrics_window_s == (0.0, 0.5)
    assert s.disturbance.force_N == 20.0 and "mine" in s.source_text


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[vehicle]\nm_sprung = 1.0\n", "unknown vehicle parameter 'm_sprung'"),
        ("[vehicle]\nm_s = -1.0\n", "'m_s' must be > 0"),
        ("[sim]\nduration = 5\n", r"\[sim\]: unknown key 'duration'"),
        ('[road]\ntype = "bump"\nhieght_m = 1\n', "hieght_m"),
        ('[delay]\ntype = "sinusoidal"\nmean = 1\n', "mean"),
        ("[controller]\nspeed = 1\n", "unknown key 'speed'"),
        ("[weather]\nrain = true\n", "unknown key 'weather'"),
        ("[sim]\nmetrics_window_s = [2, 1]\n", "metrics_window_s"),
        ("m_s = = 1\n", "not valid TOML"),
    ],
)
def test_bad_files_are_named(tmp_path, text, message):
    with pytest.raises(InputError, match=message):
        load_scenario(_write(tmp_path, text))


def test_unknown_names():
    with pytest.raises(InputError, match="unknown scenario 'paper-9'"):
        load_scenario("paper-9")
    with pytest.raises(InputError, match="not found"):
        load_scenario("missing.toml")


# -- the [initial] table ---------------------------------------------------------------


def test_the_initial_table(tmp_path):
    path = _write(tmp_path, """
[vehicle]
model = "full_car"
[controller]
name = "passive"
[sim]
duration_s = 0.01
[initial]
heave_m = 0.02
pitch_dot_rad_per_s = 0.1
roll_rad = -0.01
zu_m = 0.001
zu_rr_m = 0.003
zu_dot_fr_m_per_s = -0.2
[initial.fl]
zu_m = 0.002
""")  # fmt: skip
    s = load_scenario(path)
    state = s.initial_state
    assert state.q == (0.02, 0.0, -0.01) and state.q_dot == (0.0, 0.1, 0.0)
    assert state.zu == (0.002, 0.001, 0.001, 0.003)  # a corner's own value wins
    assert state.zu_dot == (0.0, -0.2, 0.0, 0.0)
    result = qm.run(s)
    traj = result.trajectory
    assert traj.q[0].tolist() == [0.02, 0.0, -0.01] and traj.q_dot[0, 1] == 0.1
    assert traj.zu[0].tolist() == [0.002, 0.001, 0.001, 0.003]
    described = state.describe(s.model_params.dofs, s.model_params.corner_names)
    assert traj.metadata["initial_state"] == described == result.as_json()["initial_state"]
    assert described["zu_rr_m"] == 0.003 and described["roll_rad"] == -0.01
    context = context_markdown("decay/passive", traj.metadata)  # the recording's context
    assert "## Initial state" in context and "zu_rr_m" in context


def test_a_scenario_without_initial_starts_at_rest():
    s = load_scenario("paper-1")
    assert s.initial_state.at_rest
    assert qm.make_scenario(initial={"heave_m": 0.01}).initial_state.q == (0.01,)
    assert qm.make_scenario(initial=qm.InitialState(zs=0.01)).initial_state.zs == 0.01
    with pytest.raises(InputError, match="q and q_dot need 1 values"):
        qm.make_scenario(initial=qm.InitialState(q=(0.0, 0.1)))


@pytest.mark.parametrize(
    ("model", "initial", "names"),
    [
        ("quarter_car", "heave = 0.05", ["heave"]),  # no unit in the name
        ("quarter_car", "heave_m = 0.05\nheave_dot_m = 0.1", ["heave_dot_m"]),
        ("quarter_car", 'heave_m = "0.05"', ["heave_m"]),
        ("quarter_car", "heave_m = true", ["heave_m"]),
        ("quarter_car", "heave_m = nan", ["heave_m"]),
        ("quarter_car", "zu_m = inf", ["zu_m"]),
        ("quarter_car", "zu_m = [0.01]", ["zu_m"]),
        ("quarter_car", "pitch_rad = 0.01", ["pitch_rad", "pitch"]),
        ("half_car", "roll_rad = 0.01", ["roll_rad", "roll"]),
        ("half_car", "roll_dot_rad_per_s = 0.01", ["roll_dot_rad_per_s"]),
        ("half_car", "zu_fl_m = 0.01", ["zu_fl_m"]),  # the half car's corners are f, r
        ("full_car", "zu_m_fl = 0.01", ["zu_m_fl"]),
        ("full_car", "[initial.xx]\nzu_m = 0.01", ["xx"]),
        ("full_car", "[initial.fl]\nzu = 0.01", ["zu"]),
        ("full_car", "[initial.fl]\nzu_m = false", ["zu_m"]),
    ],
)
def test_bad_initial_keys_exit_2_naming_the_key(tmp_path, capsys, model, initial, names):
    text = f'[vehicle]\nmodel = "{model}"\n[controller]\nname = "passive"\n[initial]\n{initial}\n'
    code = main(["run", str(_write(tmp_path, text))])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "Traceback" not in err
    assert all(name in err for name in names), err


def test_initial_not_a_table(tmp_path, capsys):
    assert main(["run", str(_write(tmp_path, "initial = 1\n"))]) == 2
    assert "[initial] must be a table" in capsys.readouterr().err


def test_a_sweep_sets_the_initial_state(tmp_path):
    """The batch engine starts each run from its own [initial] (a release from rest would
    give no travel at all), and twice the release gives twice the travel (linear forces:
    no cubic term, b_e = b_c)."""
    spec = {
        "sweep": {"base": "quarter-free-decay", "name": "releases",
                  "metrics": ["max_suspension_travel", "rms_sprung_acc"]},
        "set": {"vehicle.k_n1": 0.0, "vehicle.b_c": 2500.0, "sim.duration_s": 1.0},
        "grid": [{"key": "initial.heave_m", "values": [0.01, 0.02]}],
    }
    table = qm.sweep(spec, tmp_path / "out", executor="serial")
    travel = table.sort_values("initial.heave_m")["max_suspension_travel"].to_numpy()
    assert travel[0] > 0.005 and travel[1] == pytest.approx(2 * travel[0], rel=1e-9)
    single = qm.run(qm.load_scenario("quarter-free-decay"))
    assert single.metrics["max_suspension_travel"] > 0.02


def test_a_run_from_rest_has_no_initial_state_key():
    """The outputs of runs from rest (run --json, recordings, reproduce) stay as they were."""
    result = qm.run(qm.make_scenario(controller="passive", settings=qm.SimSettings(
        duration_s=0.01)))  # fmt: skip
    assert "initial_state" not in result.as_json()
    assert "initial_state" not in result.trajectory.metadata

"""The model builder: bundled files are its output, user descriptions build and load."""

import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

from qcar_mj.cli import main
from qcar_mj.errors import InputError
from qcar_mj.vehicle.builder import build_spec
from qcar_mj.vehicle.description import (
    bundled_descriptions,
    half_car_of,
    load_description,
    parse_description,
)
from qcar_mj.vehicle.model import load_vehicle, models_dir
from qcar_mj.vehicle.model_file import model_xml

USER_CAR = """
name = "my_van"
source = "made up for a test"

[chassis]
dofs = ["heave", "pitch", "roll"]
m_s = 2100.0
i_pitch = 3900.0
i_roll = 900.0

[corner_defaults]
k_n1 = 0.0
b_e = 3000.0
b_c = 2000.0
k_f = 250000.0
b_f = 300.0

[corners.fl]
x_m = 1.5
y_m = 0.8
m_u = 55.0
k_s1 = 40000.0

[corners.fr]
x_m = 1.5
y_m = -0.8
m_u = 55.0
k_s1 = 40000.0

[corners.rl]
x_m = -1.7
y_m = 0.85
m_u = 70.0
k_s1 = 60000.0

[corners.rr]
x_m = -1.7
y_m = -0.85
m_u = 70.0
k_s1 = 60000.0

[anti_roll_bars.f]
left = "fl"
right = "fr"
k_N_m_per_rad = 25000.0
"""


@pytest.mark.parametrize("name", ["quarter_car", "half_car", "full_car"])
def test_bundled_models_are_the_builders_output(name):
    """Change a description without rebuilding and this fails (run qcar-mj model build)."""
    assert name in bundled_descriptions()
    expected = model_xml(load_description(name))
    assert (models_dir() / f"{name}.xml").read_text(encoding="utf-8") == expected


def test_bundled_half_car_is_the_full_car_by_the_axle_rule():
    assert load_description("half_car").params == half_car_of(load_description("full_car")).params


@pytest.mark.parametrize("name", ["quarter_car", "half_car", "full_car"])
def test_loaded_models_read_back_their_description(name):
    assert load_vehicle(name).params == load_description(name).params


def test_a_user_description_builds_a_working_model(tmp_path):
    path = tmp_path / "van.toml"
    path.write_text(USER_CAR, encoding="utf-8")
    out = tmp_path / "van.xml"
    assert main(["model", "build", str(path), "-o", str(out)]) == 0
    vehicle = load_vehicle(out)
    p = vehicle.params
    assert p.dofs == ("heave", "pitch", "roll") and p.corner_names == ("fl", "fr", "rl", "rr")
    assert p.i_yaw == 3900.0 + 900.0  # the stated default
    assert p.corner("rl").y_m == 0.85 and p.corner("fr").b_f == 300.0
    assert p.anti_roll_bars[0].k_N_m_per_rad == 25000.0
    # The joint chain is the documented one: mass matrix at rest diag(m_s, I_yy, I_xx, m_u..).
    data = mujoco.MjData(vehicle.model)
    mujoco.mj_forward(vehicle.model, data)
    full = np.zeros((vehicle.model.nv, vehicle.model.nv))
    mujoco.mj_fullM(vehicle.model, data, full)
    np.testing.assert_allclose(np.diag(full), [2100.0, 3900.0, 900.0, 55.0, 55.0, 70.0, 70.0])
    assert main(["model", "build", str(path), "-o", str(out)]) == 2  # exists: refuses


def test_the_xml_keeps_six_digits_so_longer_values_are_refused():
    table = parse_description_table(USER_CAR)
    table["corners"]["fl"]["k_s1"] = 40000.123  # 8 significant digits
    with pytest.raises(InputError, match=r"k_s1_fl = 40000\.123 is written as 40000\.1"):
        model_xml(parse_description(table))


def parse_description_table(text: str) -> dict:
    import tomllib

    return tomllib.loads(text)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda t: t["chassis"].pop("m_s"), "needs m_s"),
        (lambda t: t["chassis"].pop("i_roll"), "needs i_roll"),
        (lambda t: t["corners"]["fl"].pop("k_s1"), "needs k_s1"),
        (lambda t: t["corners"]["fl"].update(k_s2=1.0), "unknown key 'k_s2'"),
        (lambda t: t.update(wheels={}), "unknown key 'wheels'"),
        (lambda t: t["anti_roll_bars"]["f"].update(left="fr", right="fl"), "must be left of"),
        (lambda t: t["chassis"].update(dofs=["roll"]), "chassis dofs must be one of"),
        (lambda t: t.update(name="my van"), "name must be"),
    ],
)
def test_bad_descriptions_name_what_is_wrong(edit, message):
    table = parse_description_table(USER_CAR)
    edit(table)
    with pytest.raises(InputError, match=message):
        parse_description(table)


def test_build_spec_compiles_for_other_parameters():
    description = load_description("full_car")
    other = description.params.replace(m_s=1000.0, k_arb_f=5000.0)
    model = build_spec(description, other).compile()
    assert model.body("chassis").mass[0] == 1000.0
    assert model.numeric("anti_roll_f_k").data[0] == 5000.0


def test_model_show_prints_parameters_with_units():
    result = subprocess.run(
        [sys.executable, "-m", "qcar_mj.cli", "model", "show", "half_car"],
        capture_output=True, text=True, check=True,
    )  # fmt: skip
    assert "k_s1_f" in result.stdout and "N/m" in result.stdout
    assert "static share of m_s 603.41 kg" in result.stdout


def test_a_hand_edited_model_that_breaks_the_convention_is_refused(tmp_path):
    text = (models_dir() / "full_car.xml").read_text(encoding="utf-8")
    broken = tmp_path / "broken.xml"
    broken.write_text(text.replace('coef="0.621"', 'coef="0.5"', 1), encoding="utf-8")
    # The strut's roll lever no longer matches the anti-roll bar's track: named.
    with pytest.raises(InputError, match="anti_roll_f"):
        load_vehicle(broken)
    assert Path(broken).is_file()

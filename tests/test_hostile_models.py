"""Hostile inputs of issue 19, the model / road / design half: the files an MJCF pulls
in, model files whose structure differs from the corner convention, measured roads
(size, range, interpolation), the delay-aware H∞ design's bounds, the names and paths
that must not split the one-line message, and the small things (road speeds beside a
track's ``type``, units in ``run --json``).

The contract is `tests.test_hostile_inputs`' (exit 2, one line on stderr starting with
``qcar-mj: error:`` naming the input, no traceback, nothing written); its helpers are
reused, with its per-case timeout and memory guard. Unit tests of the same points follow
(the interpolant never overshoots, the checks fail when the thing they check is broken).
"""

from __future__ import annotations

import json
import os
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from test_hostile_inputs import (  # noqa: F401  (_guard, _compiled_once: autouse fixtures)
    BUILD,
    CONTEXTS,
    DELETE,
    DIR,
    FIFO,
    FULL_DESC,
    MODELS,
    QUARTER,
    QUARTER_DESC,
    Case,
    _append,
    _compiled_once,
    _guard,
    _mjcf,
    _params,
    _set,
    invoke,
    mutate,
    run_case,
    scenario_case,
    toml_dumps,
)

from qcar_mj.cli import MAX_EXAGGERATE, main
from qcar_mj.controllers.hinf import hinf_norm
from qcar_mj.errors import InputError, one_line
from qcar_mj.inputs.measured import (
    MAX_CSV_ROWS,
    MAX_HEIGHT_M,
    MIN_KNOT_STEP_S,
    MeasuredRoad,
)
from qcar_mj.inputs.road_config import tracks_from_config
from qcar_mj.vehicle.mjcf_files import MAX_INCLUDES, check_mjcf_files
from qcar_mj.vehicle.model import load_vehicle

QUARTER_XML = (MODELS / "quarter_car.xml").read_text(encoding="utf-8")
HINF_DELAY = mutate(
    QUARTER,
    {"controller.name": "hinf-delay", "delay": {"type": "constant", "delay_s": 0.01}},
)


# --------------------------------------------------------------------------------------
# Files an MJCF pulls in: includes and assets, checked before MuJoCo opens them.


def _with(fragment: str) -> str:
    """The bundled quarter car with the elements of ``fragment`` appended to its root."""

    def edit(root: ET.Element) -> None:
        root.extend(list(ET.fromstring(f"<fragment>{fragment}</fragment>")))

    return _mjcf("quarter_car", edit)


INCLUDE = '<include file="{}"/>'
MESH = '<asset><mesh name="m" file="{}"/></asset>'
TEXTURE = '<asset><texture name="t" type="2d" file="{}"/></asset>'
CUBE = (
    '<asset><texture name="c" type="cube" fileright="{0}" fileleft="{0}" fileup="{0}" '
    'filedown="{0}" filefront="{0}" fileback="{0}"/></asset>'
)
HFIELD = '<asset><hfield name="h" file="{}"/></asset>'
SKIN = '<deformable><skin name="s" file="{}"/></deformable>'
INCLUDED_ASSET = "<mujoco>" + MESH.format("inner.stl") + "</mujoco>"

#: (case id, the model's extra XML, the files it needs, the name the message must hold)
PULLED_IN = [
    ("include fifo", INCLUDE.format("inc.xml"), (("inc.xml", FIFO),), "inc.xml"),
    ("include missing", INCLUDE.format("nope.xml"), (), "nope.xml"),
    ("include folder", INCLUDE.format("incdir"), (("incdir", DIR),), "incdir"),
    ("include /dev/zero", INCLUDE.format("/dev/zero"), (), "/dev/zero"),
    ("include binary", INCLUDE.format("bin.xml"), (("bin.xml", bytes(range(256))),), "bin.xml"),
    ("include not xml", INCLUDE.format("txt.xml"), (("txt.xml", "not <xml"),), "txt.xml"),
    (
        "include too large",
        INCLUDE.format("big.xml"),
        (("big.xml", "<mujoco/>" + " " * (10 * 2**20 + 1)),),
        "big.xml",
    ),
    (
        "nested include fifo",
        INCLUDE.format("outer.xml"),
        (("outer.xml", "<mujoco>" + INCLUDE.format("deep.xml") + "</mujoco>"), ("deep.xml", FIFO)),
        "deep.xml",
    ),
    (
        "mesh inside an include is a fifo",
        INCLUDE.format("assets.xml"),
        (("assets.xml", INCLUDED_ASSET), ("inner.stl", FIFO)),
        "inner.stl",
    ),
    ("mesh fifo", MESH.format("mesh.stl"), (("mesh.stl", FIFO),), "mesh.stl"),
    ("mesh missing", MESH.format("gone.stl"), (), "gone.stl"),
    ("mesh folder", MESH.format("meshes"), (("meshes", DIR),), "meshes"),
    ("mesh /dev/zero", MESH.format("/dev/zero"), (), "/dev/zero"),
    ("mesh /dev/urandom", MESH.format("/dev/urandom"), (), "/dev/urandom"),
    ("texture fifo", TEXTURE.format("tex.png"), (("tex.png", FIFO),), "tex.png"),
    ("cube texture face fifo", CUBE.format("face.png"), (("face.png", FIFO),), "face.png"),
    ("hfield fifo", HFIELD.format("field.png"), (("field.png", FIFO),), "field.png"),
    ("skin fifo", SKIN.format("skin.skn"), (("skin.skn", FIFO),), "skin.skn"),
    (
        "mesh under meshdir is a fifo",
        '<compiler meshdir="parts"/>' + MESH.format("m.stl"),
        (("parts/m.stl", FIFO),),
        "m.stl",
    ),
    (
        "texture under assetdir is a fifo",
        '<compiler assetdir="art"/>' + TEXTURE.format("t.png"),
        (("art/t.png", FIFO),),
        "t.png",
    ),
]


def _pulled_in_cases() -> list[Case]:
    cases = []
    for case_id, extra, files, name in PULLED_IN:
        model = ("car.xml", _with(extra))
        cases.append(
            scenario_case(
                f"run: {case_id}",
                mutate(QUARTER, {"vehicle.model": "car.xml"}),
                name,
                files=(model, *files),
            )
        )
        cases.append(Case(f"model show: {case_id}", ("model", "show", "car.xml"), (name,),
                          files=(model, *files)))  # fmt: skip
    for case_id, extra, files, name in PULLED_IN[:3] + PULLED_IN[9:10]:
        cases.append(Case(f"modes: {case_id}", ("modes", "car.xml"), (name,),
                          files=(("car.xml", _with(extra)), *files)))  # fmt: skip
    many = "".join(INCLUDE.format(f"i{k}.xml") for k in range(MAX_INCLUDES + 1))
    cases.append(
        Case(
            "model show: more includes than allowed",
            ("model", "show", "car.xml"),
            ("car.xml", str(MAX_INCLUDES)),
            files=(
                ("car.xml", _with(many)),
                *((f"i{k}.xml", "<mujoco/>") for k in range(MAX_INCLUDES + 1)),
            ),
        )
    )
    return cases


@_params(_pulled_in_cases())
def test_files_an_mjcf_pulls_in(case, capsys, monkeypatch):
    run_case(case, capsys, monkeypatch)


def test_a_model_with_a_regular_include_and_mesh_is_checked_and_loads(tmp_path):
    inc = tmp_path / "inc.xml"
    inc.write_text("<mujoco><size memory='1M'/></mujoco>", encoding="utf-8")
    car = tmp_path / "car.xml"
    car.write_text(_with(INCLUDE.format("inc.xml")), encoding="utf-8")
    check_mjcf_files(car)  # a regular include passes
    assert load_vehicle(car).params.m_s == 600.0
    # the same check refuses the include once it is a FIFO: it has teeth
    inc.unlink()
    os.mkfifo(inc)
    with pytest.raises(InputError, match=r"<include> \S*inc\.xml is not a regular file"):
        check_mjcf_files(car)


# --------------------------------------------------------------------------------------
# Model files whose structure differs from the corner convention.

SEAT = (
    '<body name="seat" pos="0 0 0.3"><inertial pos="0 0 0" mass="75" diaginertia="1 1 1"/>{}</body>'
)


def _inside(body: str, xml: str):
    def edit(root: ET.Element) -> None:
        parent = next(b for b in root.iter("body") if b.get("name") == body)
        parent.append(ET.fromstring(xml))

    return edit


def _world(xml: str):
    return _append("worldbody", xml)


def _actuator(xml: str):
    return _append("actuator", xml)


STRUCTURES = {
    # (the edit of the bundled model, the names the message must hold)
    "seat body with its own joint in the chassis": (
        "quarter_car", _inside("chassis", SEAT.format('<joint name="seat_z"/>')), ("seat", "75"),
    ),
    "seat welded to the chassis": ("quarter_car", _inside("chassis", SEAT.format("")), ("seat",)),
    "seat body with a joint in the world": (
        "quarter_car", _world(SEAT.format('<joint name="seat_z"/>')), ("seat",),
    ),
    "free body": ("quarter_car", _world(SEAT.format('<freejoint name="loose"/>')), ("seat",)),
    "seat in the full car": (
        "full_car", _inside("chassis", SEAT.format('<joint name="seat_z"/>')), ("seat",),
    ),
    "unnamed massive body": (
        "quarter_car",
        _world('<body><inertial pos="0 0 0" mass="5" diaginertia="1 1 1"/></body>'),
        ("unnamed",),
    ),
    "second joint on a wheel": (
        "quarter_car", _inside("wheel_fl", '<joint name="wheel_fl_x" axis="1 0 0"/>'),
        ("wheel_fl", "fl"),
    ),
    "wheel inside the chassis": (
        "quarter_car",
        lambda root: _move_wheel_into_chassis(root, "wheel_fl"),
        ("wheel_fl",),
    ),
    "extra actuator": (
        "quarter_car", _actuator('<general name="shaker" joint="wheel_fl_z"/>'), ("shaker",),
    ),
}  # fmt: skip


def _move_wheel_into_chassis(root: ET.Element, name: str) -> None:
    world = next(root.iter("worldbody"))
    wheel = next(b for b in world if b.get("name") == name)
    world.remove(wheel)
    next(b for b in root.iter("body") if b.get("name") == "chassis").append(wheel)


def _structure_cases() -> list[Case]:
    cases = []
    for case_id, (model, edit, names) in STRUCTURES.items():
        content = _mjcf(model, edit)
        table = mutate(CONTEXTS["full"] if model == "full_car" else QUARTER,
                       {"vehicle.model": "car.xml"})  # fmt: skip
        cases.append(scenario_case(f"run: {case_id}", table, "car.xml", *names,
                                   files=(("car.xml", content),)))  # fmt: skip
        cases.append(Case(f"model show: {case_id}", ("model", "show", "car.xml"),
                          ("car.xml", *names), files=(("car.xml", content),)))  # fmt: skip
    return cases


@_params(_structure_cases())
def test_model_structure_beyond_the_convention(case, capsys, monkeypatch):
    run_case(case, capsys, monkeypatch)


def test_model_build_output_with_a_seat_is_refused_naming_the_body(tmp_path, capsys):
    (tmp_path / "car.toml").write_text(toml_dumps(QUARTER_DESC), encoding="utf-8")
    os.chdir(tmp_path)
    assert main(["model", "build", "car.toml", "-o", "car.xml", "-q"]) == 0
    root = ET.parse("car.xml").getroot()
    _inside("chassis", SEAT.format('<joint name="seat_z"/>'))(root)
    Path("seated.xml").write_text(ET.tostring(root, encoding="unicode"), encoding="utf-8")
    capsys.readouterr()
    code, _, err = invoke(["model", "show", "seated.xml"], capsys)
    assert code == 2 and "body 'seat' (75 kg, 1 joint)" in err and len(err.splitlines()) == 1


def test_a_massless_body_without_joints_is_accepted():
    """Drawing-only bodies change nothing the parameters describe: they load."""
    xml = _mjcf("quarter_car", _inside("chassis", '<body name="mirror" pos="0 0 0.2"/>'))
    import mujoco

    model = mujoco.MjSpec.from_string(xml).compile()
    from qcar_mj.vehicle.model import read_params

    assert read_params(model).m_s == 600.0


# --------------------------------------------------------------------------------------
# Measured roads: size, range and interpolation.


def _csv_case(case_id: str, content, *names, table_changes=None) -> Case:
    table = mutate(CONTEXTS["csv"], {"road.path": "bad.csv", **(table_changes or {})})
    file = () if table_changes else ("bad.csv",)  # a bad key is named by its key
    return scenario_case(f"csv {case_id}", table, *file, *names,
                         files=(("bad.csv", content),))  # fmt: skip


ROWS = "0,0\n1,0.01\n2,0\n3,-0.01\n4,0\n"
CSV_CASES = [
    _csv_case("height 1e308", ROWS.replace("0.01", "1e308"), "height_m", "100"),
    _csv_case("height -1e308", ROWS.replace("-0.01", "-1e308"), "height_m", "100"),
    _csv_case("height 1e300", ROWS.replace("0.01", "1e300"), "height_m"),
    _csv_case("height 101 m", ROWS.replace("0.01", "101"), "height_m", "line 2"),
    _csv_case("height -inf", ROWS.replace("-0.01", "-inf"), "height_m", "line 4"),
    _csv_case("height nan", ROWS.replace("0.01", "nan"), "height_m", "line 2"),
    _csv_case("distance 1e308", ROWS.replace("4,0", "1e308,0"), "distance_m", "line 5"),
    _csv_case("distance -1e300", "-1e300,0\n" + ROWS, "distance_m", "line 1"),
    _csv_case("points too close", "0,0\n1e-300,0.05\n2,0\n3,0\n4,0\n", "distance_m"),
    _csv_case("too many lines", "0,0\n" * (MAX_CSV_ROWS + 1), str(MAX_CSV_ROWS)),
    _csv_case("interpolation unknown", ROWS, "interpolation", "pchip",
              table_changes={"road.interpolation": "akima"}),
    _csv_case("interpolation a number", ROWS, "interpolation",
              table_changes={"road.interpolation": 3}),
    _csv_case("interpolation empty", ROWS, "interpolation",
              table_changes={"road.interpolation": ""}),
    scenario_case(
        "csv tracks right column 1e308",
        mutate(CONTEXTS["csv_tracks"], {"road.path": "bad3.csv"}),
        "bad3.csv", "right_m",
        files=(("bad3.csv", "0,0,0\n1,0,1e308\n2,0,0\n3,0,0\n4,0,0\n"),),
    ),
]  # fmt: skip


@_params(CSV_CASES)
def test_csv_road_hostile(case, capsys, monkeypatch):
    run_case(case, capsys, monkeypatch)


def test_the_row_bound_is_checked_before_parsing(tmp_path, monkeypatch):
    """Over the bound nothing is parsed: `float` is never called on a cell."""
    path = tmp_path / "big.csv"
    path.write_text("0,0\n" * (MAX_CSV_ROWS + 1), encoding="utf-8")
    import builtins

    calls = []
    real_float = builtins.float
    monkeypatch.setattr(builtins, "float", lambda v: calls.append(v) or real_float(v))
    with pytest.raises(InputError, match=f"more than the {MAX_CSV_ROWS}"):
        MeasuredRoad.from_csv(path, 10.0)
    monkeypatch.undo()
    assert calls == []


@pytest.mark.parametrize(
    "text",
    [
        "distance_m,height_m\n0,0\n1,0.01\n2, -0.02\n3,0\n",
        "0,0,0\n1,0.01,-0.01\n2,0.02,0\n3,0,0\n4,0,1e-3\n",
        "0,0\n1,1e1\n2,2.\n3,+3\n\n",
    ],
)
def test_the_fast_parser_reads_a_plain_table_as_the_row_parser_does(text, tmp_path):
    from qcar_mj.inputs.measured import _parse_fast, _parse_rows

    fast = _parse_fast(text, (2, 3))
    assert fast is not None  # the plain table takes the fast path
    np.testing.assert_array_equal(fast, _parse_rows(tmp_path / "t.csv", text, (2, 3)))


@pytest.mark.parametrize(
    "text",
    ["# c\n0,0\n1,0\n", "0,0\n1,0,0\n2,0\n3\n", "0,0\n1,x\n", "0,0\n0,1\n", "0,0\n1,101\n",
     "0,0\n1,nan\n", "0,0\r\n1,0\r\n", "0,0\n\n1,0\n"],
)  # fmt: skip
def test_anything_but_a_plain_table_goes_to_the_row_parser(text):
    from qcar_mj.inputs.measured import _parse_fast

    assert _parse_fast(text, (2, 3)) is None


def _pothole(width_m: float = 0.5, spacing_m: float = 0.05):
    x = np.arange(0.0, 10.0 + spacing_m / 2, spacing_m)
    return x, np.where((x >= 4.0) & (x <= 4.0 + width_m), -0.03, 0.0)


@pytest.mark.parametrize("width_m", [0.05, 0.1, 0.5, 2.0])
def test_a_sharp_pothole_never_leaves_its_data_range(width_m):
    x, h = _pothole(width_m)
    road = MeasuredRoad(x, h, 10.0)
    t = np.linspace(0.0, 1.1, 220_001)
    z, _ = road.profile(t)
    assert z.min() >= -0.03 and z.max() <= 0.0
    assert z.min() == -0.03  # it reaches the bottom


def test_the_spline_rings_on_the_same_pothole():
    """The check above fails for the C2 spline: it has teeth."""
    x, h = _pothole()
    z, _ = MeasuredRoad(x, h, 10.0, interpolation="spline").profile(np.linspace(0, 1.1, 220_001))
    assert z.min() < -0.033 and z.max() > 0.003  # -33.2 ... +3.2 mm measured


@pytest.mark.parametrize("height_m", [0.05, -0.08])
def test_a_step_is_monotone_and_stays_between_its_levels(height_m):
    x = np.arange(0.0, 6.0, 0.1)
    h = np.where(x >= 3.0, height_m, 0.0)
    road = MeasuredRoad(x, h, 5.0)
    z, zd = road.profile(np.linspace(0.0, 1.3, 130_001))
    low, high = sorted((0.0, height_m))
    assert z.min() >= low and z.max() <= high
    assert np.all(np.sign(zd) * np.sign(height_m) >= 0.0)  # never back the other way
    spline, _ = MeasuredRoad(x, h, 5.0, interpolation="spline").profile(np.linspace(0, 1.3, 13001))
    assert spline.min() < low or spline.max() > high  # the spline overshoots the step


def test_pchip_is_c1_at_the_knots_and_flat_at_the_ends():
    x = np.linspace(0.0, 20.0, 41)
    h = 0.02 * np.sin(x) + 0.01 * np.cos(3.0 * x)
    road = MeasuredRoad(x, h, 10.0)
    for t in x[1:-1] / 10.0:
        (z0, zd0), (z1, zd1) = road(t - 1e-9), road(t + 1e-9)
        assert abs(z1 - z0) < 1e-9 and abs(zd1 - zd0) < 1e-5
    assert road(x[0] / 10.0 + 1e-9)[1] == pytest.approx(0.0, abs=1e-7)
    assert road(x[-1] / 10.0 - 1e-9)[1] == pytest.approx(0.0, abs=1e-7)
    np.testing.assert_allclose(road.profile(x / 10.0)[0], h, rtol=0, atol=1e-15)


def test_knots_are_breakpoints_only_when_the_steps_can_end_there():
    x = np.arange(0.0, 5.0, 0.05)
    h = np.zeros_like(x)
    slow = MeasuredRoad(x, h, 0.99 * 0.05 / MIN_KNOT_STEP_S)  # knots just over 1 ms apart
    assert len(slow.breakpoints_s) == x.size
    fast = MeasuredRoad(x, h, 0.05 / MIN_KNOT_STEP_S * 1.01)
    assert len(fast.breakpoints_s) == 2
    assert len(MeasuredRoad(x, h, 1.0, interpolation="spline").breakpoints_s) == 2


def test_a_height_beyond_the_bound_is_refused_by_the_class_too():
    with pytest.raises(InputError, match=r"height_m\[2\] = 101.0 is outside the allowed range"):
        MeasuredRoad([0, 1, 2, 3], [0, 0, MAX_HEIGHT_M + 1, 0], 1.0)
    with pytest.raises(InputError, match="interpolation must be one of pchip, spline"):
        MeasuredRoad([0, 1, 2, 3], [0, 0, 0, 0], 1.0, interpolation="linear")


def test_a_csv_road_runs_with_either_interpolation(capsys, tmp_path):
    os.chdir(tmp_path)
    Path("road.csv").write_text(ROWS, encoding="utf-8")
    results = {}
    for interpolation in ("pchip", "spline"):
        Path("s.toml").write_text(
            toml_dumps(mutate(CONTEXTS["csv"], {"road.interpolation": interpolation})),
            encoding="utf-8",
        )
        code, out, err = invoke(["run", "s.toml", "--json", "-q"], capsys)
        assert code == 0 and err == "", err
        results[interpolation] = json.loads(out)["metrics"]["max_suspension_travel"]
    assert results["pchip"] != results["spline"]  # the key reaches the road


# --------------------------------------------------------------------------------------
# The delay-aware H∞ design and the suboptimality: bounded, named.


def _design_case(case_id: str, controller: str, options: dict, *names) -> Case:
    table = mutate(HINF_DELAY, {"controller.name": controller,
                                f"controller.options.{controller}": options})  # fmt: skip
    return scenario_case(f"design {case_id}", table, *names)


DESIGN_CASES = [
    _design_case("h_max_s 1e6", "hinf-delay", {"h_max_s": 1e6}, "h_max_s", "1 s"),
    _design_case("h_max_s 1e300", "hinf-delay", {"h_max_s": 1e300}, "h_max_s"),
    _design_case("h_max_s 1e-300", "hinf-delay", {"h_max_s": 1e-300}, "h_max_s", "0.0001"),
    _design_case("h_max_s 1e-5", "hinf-delay", {"h_max_s": 1e-5}, "h_max_s"),
    _design_case("h_max_s 2 s", "hinf-delay", {"h_max_s": 2.0}, "h_max_s"),
    _design_case("h_max_s -0.01", "hinf-delay", {"h_max_s": -0.01}, "h_max_s"),
    _design_case("hinf-delay suboptimality 1e300", "hinf-delay", {"suboptimality": 1e300},
                 "suboptimality", "100"),
    _design_case("hinf suboptimality 1e300", "hinf", {"suboptimality": 1e300}, "suboptimality"),
    _design_case("hinf suboptimality 1e4", "hinf", {"suboptimality": 1e4}, "suboptimality"),
    _design_case("hinf suboptimality 1", "hinf", {"suboptimality": 1.0}, "suboptimality"),
    _design_case("pade_order 6 at 1 ms: no design", "hinf-delay",
                 {"h_max_s": 0.001, "pade_order": 6}, "pade_order", "h_max_s"),
]  # fmt: skip


@_params(DESIGN_CASES)
def test_design_bounds(case, capsys, monkeypatch):
    run_case(case, capsys, monkeypatch)


def test_hinf_norm_gives_up_instead_of_looping():
    """A pole on the imaginary axis within the Hamiltonian test's tolerance (|Re| 1.5e-9
    below 1e-9 times the norm of a system with a 1000/s pole): no γ is ever "above", and
    the doubling stops instead of running to inf and for ever."""
    A = np.diag([-1.5e-9, -1e3])
    with pytest.raises(ValueError, match="no upper bound on the H∞ norm"):
        hinf_norm(A, np.ones((2, 1)), np.ones((1, 2)))
    # a well-posed one still converges
    assert hinf_norm(np.array([[-1.0]]), np.array([[1.0]]), np.array([[1.0]])) == pytest.approx(
        1.0, rel=1e-6
    )


# --------------------------------------------------------------------------------------
# Vehicle descriptions for `model build`: names.


def _build_case(case_id: str, changes: dict, *names) -> Case:
    return Case(f"build {case_id}", BUILD, names, description=mutate(QUARTER_DESC, changes))


def _axle(name: str) -> dict:
    bars = {name: {"left": "fl", "right": "fr", "k_N_m_per_rad": 1000.0}}
    return mutate(FULL_DESC, {"anti_roll_bars": bars})


BUILD_CASES = [
    _build_case("name with a final newline", {"name": "car\n"}, "name"),
    _build_case("name with a final carriage return", {"name": "car\r"}, "name"),
    _build_case("name with a tab", {"name": "car\tx"}, "name"),
    *(
        Case(
            f"build axle name {name!r}", BUILD, ("axle", "anti_roll_bars"), description=_axle(name)
        )
        for name in ('<f&">', "front axle", "", "1f", "f.r", "f-r")
    ),
]


@_params(BUILD_CASES)
def test_model_build_names(case, capsys, monkeypatch):
    run_case(case, capsys, monkeypatch)


# --------------------------------------------------------------------------------------
# Paths with control characters: the message stays one line.

NEWLINE_CASES = [
    Case("run: scenario path with a newline", ("run", "a\nb.toml"), ("a\\nb.toml",)),
    Case("model show: path with a newline", ("model", "show", "a\nb.xml"), ("a\\nb.xml",)),
    Case("model show: path with a carriage return", ("model", "show", "a\rb.xml"), ("a\\rb.xml",)),
    Case("model show: path with an escape", ("model", "show", "a\x1b[2Jb.xml"), ("\\x1b",)),
    Case("model build: output with a newline",
         ("model", "build", "car.toml", "-o", "no\ndir/c.xml"), ("no\\ndir",),
         description=QUARTER_DESC),
    Case("model build: description with a newline", ("model", "build", "x\ny.toml", "-o", "c.xml"),
         ("x\\ny.toml",)),
    scenario_case("run: --rrd in a folder with a newline", QUARTER, "--rrd", "no\\nsuch",
                  args=("--rrd", "no\nsuch/r.rrd")),
    scenario_case("run: --save in a folder with a newline", QUARTER, "--save",
                  args=("--save", "x\ny/r.npz")),
    scenario_case("run: road csv path with a newline", mutate(CONTEXTS["csv"],
                  {"road.path": "r\noad.csv"}), "r\\noad.csv"),
    scenario_case("run: model path with a newline", mutate(QUARTER, {"vehicle.model": "c\nar.xml"}),
                  "c\\nar.xml"),
]  # fmt: skip


@_params(NEWLINE_CASES)
def test_control_characters_do_not_split_the_message(case, capsys, monkeypatch):
    run_case(case, capsys, monkeypatch)


@pytest.mark.parametrize(
    ("text", "shown"),
    [("a\nb", "a\\nb"), ("tab\there", "tab\\there"), ("\x00", "\\x00"), ("ü 日本", "ü 日本"),
     ("\u2028", "\\u2028"), ("plain", "plain")],
)  # fmt: skip
def test_one_line_escapes_only_what_breaks_a_line(text, shown):
    assert one_line(text) == shown and "\n" not in one_line(text)


# --------------------------------------------------------------------------------------
# --exaggerate: bounded.

EXAGGERATE_CASES = [
    scenario_case(f"run --exaggerate={value}", QUARTER, "--exaggerate",
                  args=("--rrd", "r.rrd", f"--exaggerate={value}"))
    for value in ("1e308", str(MAX_EXAGGERATE * 1.001), "1e309", "0", "-1", "nan")
]  # fmt: skip


@_params(EXAGGERATE_CASES)
def test_exaggerate_is_bounded(case, capsys, monkeypatch):
    run_case(case, capsys, monkeypatch)


# --------------------------------------------------------------------------------------
# The small things.


def test_a_time_domain_tracks_speed_is_accepted_beside_its_type():
    tracks = tracks_from_config(
        {"left": {"type": "sine", "speed_m_per_s": 10.0}, "right": {"type": "flat"}}
    )
    assert tracks.speed_m_per_s == 10.0
    km = tracks_from_config(
        {"left": {"type": "step", "height_m": 0.01, "start_s": 0.0, "rise_time_s": 0.1,
                  "speed_km_per_h": 36.0}, "right": {"type": "flat", "speed_m_per_s": 10.0}}
    )  # fmt: skip
    assert km.speed_m_per_s == pytest.approx(10.0)


@pytest.mark.parametrize(
    ("table", "words"),
    [
        ({"left": {"type": "sine", "speed_m_per_s": 10.0},
          "right": {"type": "flat", "speed_m_per_s": 5.0}}, "differ"),
        ({"left": {"type": "sine", "speed_m_per_s": 10.0}, "right": {"type": "flat"},
          "speed_m_per_s": 12.0}, "differ"),
        ({"left": {"type": "sine", "speed_m_per_s": -1.0}, "right": {"type": "flat"}},
         "[road.left]"),
        ({"left": {"type": "sine", "speed_m_per_s": 1.0, "speed_km_per_h": 3.6},
          "right": {"type": "flat"}}, "only one"),
    ],
)  # fmt: skip
def test_track_speeds_that_contradict_are_refused(table, words):
    with pytest.raises(InputError, match="road") as info:
        tracks_from_config(table)
    assert words in str(info.value)


def test_run_json_carries_units(capsys, tmp_path):
    os.chdir(tmp_path)
    Path("s.toml").write_text(toml_dumps(QUARTER), encoding="utf-8")
    code, out, _ = invoke(["run", "s.toml", "--json", "-q"], capsys)
    assert code == 0
    result = json.loads(out)
    assert set(result["metrics_units"]) == set(result["metrics"])
    assert result["units"]["max_travel_m"] == "m" and result["units"]["duration_s"] == "s"
    assert set(result["params_units"]) >= set(result["plant_params"])
    assert result["params_units"]["m_s"] == "kg" and result["params_units"]["k_n1"] == "N/m^3"


# --------------------------------------------------------------------------------------
# Your own MJCF: `qcar-mj model map CAR.xml MAPPING.toml -o OUT.xml`.

OWN_NAMES = {
    "chassis": "body_main", "chassis_heave": "z", "wheel_fl": "wfl", "wheel_fl_z": "wfl_slide",
    "suspension_fl": "strut", "actuator_fl": "motor", "fl_k_s1": "spring", "fl_k_n1": "cubic",
    "fl_b_e": "rebound", "fl_b_c": "bump", "fl_k_f": "tyre", "fl_b_f": "tyre_damping",
}  # fmt: skip
OWN_MAPPING = {
    "chassis": "body_main",
    "chassis_joints": {"heave": "z"},
    "corners": {
        "fl": {"wheel_body": "wfl", "wheel_joint": "wfl_slide", "suspension": "strut",
               "actuator": "motor", "k_s1": "spring", "k_n1": "cubic", "b_e": "rebound",
               "b_c": "bump", "k_f": "tyre", "b_f": "tyre_damping"}
    },
}  # fmt: skip


def _own_car(extra=None) -> str:
    """The bundled quarter car with every convention name replaced by another one."""

    def edit(root: ET.Element) -> None:
        for element in root.iter():
            for attribute in ("name", "joint", "tendon"):
                if element.get(attribute) in OWN_NAMES:
                    element.set(attribute, OWN_NAMES[element.get(attribute)])
        if extra is not None:
            extra(root)

    return _mjcf("quarter_car", edit)


MAP = ("model", "map", "own.xml", "map.toml", "-o", "mapped.xml")


def _map_case(case_id: str, mapping, *names, car=None, argv=MAP, files=()) -> Case:
    return Case(
        f"map {case_id}", argv, names,
        files=(("own.xml", car or _own_car()), ("map.toml", toml_dumps(mapping)), *files),
    )  # fmt: skip


def _without(table: dict, path: str) -> dict:
    return mutate(table, {path: DELETE})


MAP_CASES = [
    _map_case("no chassis key", _without(OWN_MAPPING, "chassis"), "chassis"),
    _map_case("unknown top key", mutate(OWN_MAPPING, {"wheels": 4}), "wheels"),
    _map_case("no heave", _without(OWN_MAPPING, "chassis_joints.heave"), "heave"),
    _map_case("unknown joint key", mutate(OWN_MAPPING, {"chassis_joints.yaw": "y"}), "yaw"),
    _map_case("no corners", _without(OWN_MAPPING, "corners"), "corners"),
    _map_case("corner without a coefficient", _without(OWN_MAPPING, "corners.fl.b_f"), "b_f"),
    _map_case("unknown corner key", mutate(OWN_MAPPING, {"corners.fl.spring": "s"}), "spring"),
    _map_case("bad corner name", {**OWN_MAPPING, "corners": {"front left": {}}}, "front left"),
    _map_case("a name that is a number", mutate(OWN_MAPPING, {"chassis": 3}), "chassis"),
    _map_case("an empty name", mutate(OWN_MAPPING, {"corners.fl.actuator": ""}), "actuator"),
    _map_case("a body not in the file", mutate(OWN_MAPPING, {"chassis": "hull"}), "hull",
              "chassis"),
    _map_case("one name mapped twice", mutate(OWN_MAPPING, {"corners.fl.k_n1": "spring"}),
              "spring", "k_n1"),
    _map_case("a rename onto another element's name",
              mutate(OWN_MAPPING, {"corners.fl.k_s1": "fl_k_s1"}), "fl_k_s1"),
    _map_case("the car has a seat", OWN_MAPPING, "seat",
              car=_own_car(_inside("body_main", SEAT.format('<joint name="seat_z"/>')))),
    _map_case("the car's tendon spans another joint", OWN_MAPPING, "suspension_fl",
              car=_own_car(_append("fixed", '<joint joint="wfl_slide" coef="1"/>'))),
    _map_case("output in another folder", OWN_MAPPING, "--output", "folder",
              argv=("model", "map", "own.xml", "map.toml", "-o", "sub/mapped.xml"),
              files=(("sub/keep", ""),)),
    _map_case("output not .xml", OWN_MAPPING, "mapped.txt",
              argv=("model", "map", "own.xml", "map.toml", "-o", "mapped.txt")),
    _map_case("mapping file missing", OWN_MAPPING, "nomap.toml",
              argv=("model", "map", "own.xml", "nomap.toml", "-o", "mapped.xml")),
    _map_case("mapping file a fifo", OWN_MAPPING, "fifo.toml",
              argv=("model", "map", "own.xml", "fifo.toml", "-o", "mapped.xml"),
              files=(("fifo.toml", FIFO),)),
    _map_case("car includes a fifo", OWN_MAPPING, "inc.xml",
              car=_own_car(lambda root: root.append(ET.fromstring(INCLUDE.format("inc.xml")))),
              files=(("inc.xml", FIFO),)),
]  # fmt: skip


@_params(MAP_CASES)
def test_model_map_hostile(case, capsys, monkeypatch):
    run_case(case, capsys, monkeypatch)


def test_model_map_gives_the_bundled_car_back(tmp_path, capsys):
    """The renamed car mapped back loads with the bundled car's parameters and modes,
    bit for bit; without the mapping it is refused (the mapping does the work)."""
    os.chdir(tmp_path)
    Path("own.xml").write_text(_own_car(), encoding="utf-8")
    Path("map.toml").write_text(toml_dumps(OWN_MAPPING), encoding="utf-8")
    code, _, err = invoke(["model", "show", "own.xml"], capsys)
    assert code == 2 and "no body named 'chassis'" in err and "model map" in err
    code, _, err = invoke(list(MAP), capsys)
    assert code == 0, err
    mapped, bundled = load_vehicle("mapped.xml"), load_vehicle("quarter_car")
    assert mapped.params == bundled.params
    assert mapped.timestep_s == bundled.timestep_s and mapped.integrator == bundled.integrator
    code, out_mapped, _ = invoke(["model", "show", "mapped.xml", "--json"], capsys)
    code, out_bundled, _ = invoke(["model", "show", "quarter_car", "--json"], capsys)
    a, b = json.loads(out_mapped), json.loads(out_bundled)
    assert a["modes"] == b["modes"] and a["params"] == b["params"]

"""Bringing your own MJCF: a car that follows the corner convention's physics under other
names, renamed by a small mapping file into a model qcar_mj loads.

``qcar-mj model map CAR.xml MAPPING.toml -o OUT.xml`` reads the mapping (TOML)::

    chassis = "body"                 # the sprung body
    [chassis_joints]                 # those the car has: heave, pitch, roll
    heave = "z"
    [corners.fl]                     # one table per corner; its key becomes the corner name
    wheel_body = "wheel_front_left"
    wheel_joint = "wfl_slide"
    suspension = "strut_fl"          # the fixed tendon whose length is the deflection
    actuator = "motor_fl"
    k_s1 = "fl_spring"               # the <numeric> of each coefficient (all six)
    k_n1 = "fl_cubic"
    b_e = "fl_rebound"
    b_c = "fl_bump"
    k_f = "fl_tyre"
    b_f = "fl_tyre_damping"
    [anti_roll_bars.f]               # optional, per axle
    tendon = "arb_front"
    k = "arb_front_k"

and renames those elements of ``CAR.xml`` (and every reference to them: a tendon's
``joint``, an actuator's ``tendon``, ...) to the convention's names (``chassis``,
``chassis_heave``, ``wheel_fl``, ``wheel_fl_z``, ``suspension_fl``, ``actuator_fl``,
``fl_k_s1`` ..., ``anti_roll_f``, ``anti_roll_f_k``). Nothing else changes: the physics
must already be the convention's (a world-child wheel on a vertical slide, a fixed tendon
1 / -x / y / -1, gravity off, ...). The result is checked exactly as any model file
(`qcar_mj.vehicle.model.load_vehicle`: the structure, the lever arms, the numerics)
before it is written; a car that does not fit is refused naming what does not, and
nothing is written. The named elements must be in ``CAR.xml`` itself (not in a file it
includes), and ``OUT.xml`` must be in the same folder (so that its includes and assets
resolve as they did).
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from qcar_mj.checks import check_keys, subtable
from qcar_mj.errors import InputError
from qcar_mj.inputs.files import MAX_TEXT_BYTES, read_text, read_toml, shown
from qcar_mj.outputs import atomic_output
from qcar_mj.vehicle.builder import CHASSIS_JOINTS
from qcar_mj.vehicle.mjcf_files import check_mjcf_files
from qcar_mj.vehicle.model import CHASSIS_BODY, Vehicle, load_vehicle
from qcar_mj.vehicle.params import CORNER_COEFFICIENTS, check_element_name

__all__ = ["map_model", "mapping_renames"]

#: MJCF element tags by the namespace of their names.
_KINDS = {
    "body": "body",
    "joint": "joint",
    "freejoint": "joint",
    "fixed": "tendon",
    "spatial": "tendon",
    "numeric": "numeric",
    **{tag: "actuator" for tag in ("general", "motor", "position", "velocity", "intvelocity",
                                   "damper", "cylinder", "muscle", "adhesion")},
}  # fmt: skip
#: Attributes that refer to an element by name, and the namespace they refer to.
_REFERENCES = {
    "joint": "joint", "joint1": "joint", "joint2": "joint", "jointinparent": "joint",
    "tendon": "tendon", "tendon1": "tendon", "tendon2": "tendon",
    "body": "body", "body1": "body", "body2": "body", "childclass": None,
    "actuator": "actuator",
}  # fmt: skip
_CORNER_KEYS = {"wheel_body", "wheel_joint", "suspension", "actuator", *CORNER_COEFFICIENTS}


def mapping_renames(mapping: Mapping[str, Any]) -> dict[tuple[str, str], tuple[str, str]]:
    """{(namespace, the car's name): (the mapping key, the convention's name)} of a
    parsed mapping (module docstring). Raises `InputError` naming a bad key."""
    check_keys("mapping", mapping, {"chassis", "chassis_joints", "corners", "anti_roll_bars"})
    renames: dict[tuple[str, str], tuple[str, str]] = {}

    def add(kind: str, key: str, value: object, new: str) -> None:
        if not isinstance(value, str) or not value:
            raise InputError(f"mapping: {key} must be the name of a {kind}, got {value!r}")
        if (kind, value) in renames:
            raise InputError(f"mapping: {key} names {kind} '{value}', which "
                             f"{renames[(kind, value)][0]} names too")  # fmt: skip
        renames[(kind, value)] = (key, new)

    if "chassis" not in mapping:
        raise InputError("mapping: needs chassis (the name of the sprung body)")
    add("body", "chassis", mapping["chassis"], CHASSIS_BODY)
    joints = subtable(mapping, "chassis_joints")
    check_keys("mapping [chassis_joints]", joints, set(CHASSIS_JOINTS))
    if "heave" not in joints:
        raise InputError("mapping [chassis_joints]: needs heave (every car heaves)")
    for dof, name in joints.items():
        add("joint", f"[chassis_joints] {dof}", name, CHASSIS_JOINTS[dof])
    corners = subtable(mapping, "corners")
    if not corners:
        raise InputError("mapping: needs at least one [corners.<name>] table")
    for corner, table in corners.items():
        check_element_name(f"mapping [corners.{corner}]: the corner name", corner)
        where = f"[corners.{corner}]"
        check_keys(f"mapping {where}", subtable(corners, corner), _CORNER_KEYS)
        missing = sorted(_CORNER_KEYS - set(table))
        if missing:
            raise InputError(f"mapping {where}: needs {missing[0]}")
        add("body", f"{where} wheel_body", table["wheel_body"], f"wheel_{corner}")
        add("joint", f"{where} wheel_joint", table["wheel_joint"], f"wheel_{corner}_z")
        add("tendon", f"{where} suspension", table["suspension"], f"suspension_{corner}")
        add("actuator", f"{where} actuator", table["actuator"], f"actuator_{corner}")
        for key in CORNER_COEFFICIENTS:
            add("numeric", f"{where} {key}", table[key], f"{corner}_{key}")
    bars = subtable(mapping, "anti_roll_bars")
    for axle, table in bars.items():
        check_element_name(f"mapping [anti_roll_bars.{axle}]: the axle name", axle)
        where = f"[anti_roll_bars.{axle}]"
        check_keys(f"mapping {where}", subtable(bars, axle), {"tendon", "k"})
        for key in ("tendon", "k"):
            if key not in table:
                raise InputError(f"mapping {where}: needs {key}")
        add("tendon", f"{where} tendon", table["tendon"], f"anti_roll_{axle}")
        add("numeric", f"{where} k", table["k"], f"anti_roll_{axle}_k")
    return renames


def _renamed(root: ET.Element, renames: Mapping[tuple[str, str], tuple[str, str]],
             where: str) -> None:  # fmt: skip
    """Rename the elements of ``root`` and the references to them, in place."""
    found: dict[tuple[str, str], int] = {}
    taken: set[tuple[str, str]] = set()
    for element in root.iter():
        kind, name = _KINDS.get(element.tag), element.get("name")
        if kind is None or name is None:
            continue
        found[(kind, name)] = found.get((kind, name), 0) + 1
        taken.add((kind, name))
    for (kind, name), (key, new) in renames.items():
        if (kind, name) not in found:
            raise InputError(f"{where}: no {kind} named '{name}' (mapping {key})")
        if (kind, new) in taken and (kind, new) not in renames:
            raise InputError(f"{where}: mapping {key} renames {kind} '{name}' to '{new}', "
                             f"but the file has another {kind} of that name")  # fmt: skip
    for element in root.iter():
        kind = _KINDS.get(element.tag)
        name = element.get("name")
        if kind is not None and name is not None and (kind, name) in renames:
            element.set("name", renames[(kind, name)][1])
        for attribute, target in _REFERENCES.items():
            value = element.get(attribute)
            if target is not None and value is not None and (target, value) in renames:
                element.set(attribute, renames[(target, value)][1])


def map_model(
    model: str | os.PathLike[str],
    mapping: str | os.PathLike[str],
    output: str | os.PathLike[str],
) -> Vehicle:
    """Write ``output``: ``model`` with its elements renamed by ``mapping`` (module
    docstring), checked to load as a qcar_mj vehicle first; returns that vehicle.

    Raises
    ------
    InputError
        a bad file, mapping key or name, an output in another folder than the
        model, or a renamed model that does not follow the convention (the
        message names what does not); nothing is written then.
    OutputError
        the file could not be written.
    """
    model, output = Path(model), Path(output)
    check_mjcf_files(model)
    if output.suffix != ".xml":
        raise InputError(f"--output: the mapped model must end in .xml: {shown(output)}")
    if output.absolute().parent != model.absolute().parent:
        raise InputError(f"--output {shown(output)}: must be in the folder of {shown(model)}, "
                         "so that its includes and assets resolve as they did")  # fmt: skip
    table, _ = read_toml(mapping, "mapping file")
    try:
        renames = mapping_renames(table)
    except InputError as exc:
        raise InputError(f"{shown(mapping)}: {exc}") from None
    root = ET.fromstring(read_text(model, "model file", MAX_TEXT_BYTES))
    _renamed(root, renames, f"{shown(model)}")
    text = ET.tostring(root, encoding="unicode")
    with atomic_output(output, "model file") as temporary:
        temporary.write_text(text, encoding="utf-8")
        try:
            vehicle = load_vehicle(temporary)
        except InputError as exc:
            message = str(exc).replace(str(temporary), shown(model))
            raise InputError(f"{shown(model)} mapped by {shown(mapping)}: {message}") from None
    return vehicle

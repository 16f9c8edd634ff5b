"""Vehicle descriptions: a TOML file that says what a vehicle is, for the model builder.

A description is what a user writes to get an MJCF model of their own vehicle
(``qcar-mj model build VEHICLE.toml -o car.xml``, `qcar_mj.vehicle.builder`). The bundled
models are built from the bundled descriptions in ``qcar_mj/data/vehicles/``. Keys (SI; x
forward, y left, from the sprung centre of mass; see `qcar_mj.vehicle.params`)::

    name = "my_car"                  # the MJCF model name (letters, digits, '_', '-')
    description = "..."              # optional, written into the file's header comment
    source = "..."                   # optional: where the numbers come from

    [chassis]
    dofs = ["heave", "pitch", "roll"]   # or ["heave"], ["heave", "pitch"]
    m_s = 1150.0                     # kg, sprung mass
    i_pitch = 861.8                  # kg m^2 about y (needed with pitch)
    i_roll = 330.5                   # kg m^2 about x (needed with roll)
    i_yaw = 1192.3                   # kg m^2 about z (optional, default i_pitch + i_roll)
    m_s_min = 1000.0                 # optional uncertainty range of m_s, kg
    m_s_max = 1300.0

    [corner_defaults]                # optional: keys every corner takes unless it sets them
    k_n1 = 1000.0

    [corners.fl]                     # one table per corner, in model order
    x_m = 1.116                      # m, forward of the centre of mass
    y_m = 0.621                      # m, left of it
    m_u = 30.2                       # kg; and k_s1, k_n1, b_e, b_c, k_f, b_f

    [anti_roll_bars.f]               # optional, per axle (needs roll)
    left = "fl"
    right = "fr"
    k_N_m_per_rad = 0.0

    [drawing]                        # optional, only where the viewer draws things (m)
    chassis_height_m = 0.75          # height of the sprung centre of mass
    wheel_radius_m = 0.3

    [sim]                            # optional defaults of the model file
    timestep_s = 0.001
    integrator = "rk4"

Every unknown table or key, and every bad value, is an `InputError` naming it.
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any

from qcar_mj.checks import check_keys, subtable
from qcar_mj.errors import InputError
from qcar_mj.inputs.files import bundled_or_path, read_toml
from qcar_mj.physical_ranges import check_range
from qcar_mj.vehicle.params import (
    CORNER_KEYS,
    AntiRollBar,
    CornerParams,
    VehicleParams,
    check_element_name,
)

__all__ = [
    "INTEGRATORS",
    "Drawing",
    "VehicleDescription",
    "bundled_descriptions",
    "bundled_descriptions_dir",
    "half_car_of",
    "load_description",
    "parse_description",
]

_TOP_KEYS = {"name", "description", "source", "chassis", "corner_defaults", "corners",
             "anti_roll_bars", "drawing", "sim"}  # fmt: skip
_CHASSIS_KEYS = {"dofs", "m_s", "i_pitch", "i_roll", "i_yaw", "m_s_min", "m_s_max"}
_CORNER_KEYS = {"x_m", "y_m", *CORNER_KEYS}
_BAR_KEYS = {"left", "right", "k_N_m_per_rad"}
_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_\-]*")  # fullmatch: "$" admits a final newline
INTEGRATORS = ("rk4", "euler", "implicit", "implicitfast")


@dataclasses.dataclass(frozen=True)
class Drawing:
    """Where the geometry sits for viewing (m). It does not enter the dynamics."""

    chassis_height_m: float = 0.75
    wheel_centre_height_m: float = 0.3
    wheel_radius_m: float = 0.3
    wheel_half_width_m: float = 0.1
    chassis_half_height_m: float = 0.1

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not value > 0:
                raise InputError(f"[drawing] {field.name} must be a number > 0, got {value!r}")
            check_range(f"[drawing] {field.name}", float(value), "drawing.length_m")
            object.__setattr__(self, field.name, float(value))


@dataclasses.dataclass(frozen=True)
class VehicleDescription:
    """Everything the builder needs: the parameters, the names, the drawing, the defaults."""

    name: str
    params: VehicleParams
    description: str = ""
    source: str = ""
    m_s_range_kg: tuple[float, float] | None = None
    drawing: Drawing = Drawing()
    timestep_s: float = 0.001
    integrator: str = "rk4"
    source_file: str = ""


def bundled_descriptions_dir() -> Path:
    """The folder of the bundled vehicle descriptions."""
    return Path(str(resources.files("qcar_mj") / "data" / "vehicles"))


def bundled_descriptions() -> tuple[str, ...]:
    return tuple(sorted(p.stem for p in bundled_descriptions_dir().glob("*.toml")))


def load_description(name_or_path: str | Path) -> VehicleDescription:
    """A bundled description by name (``"full_car"``) or a TOML file by path."""
    path = bundled_or_path(
        name_or_path, ".toml", bundled_descriptions_dir(), "vehicle description",
        bundled_descriptions,
    )  # fmt: skip
    table, _ = read_toml(path, "vehicle description")
    if not table:
        raise InputError(f"vehicle description {path.name} is empty")
    try:
        description = parse_description(table, default_name=path.stem)
    except InputError as exc:
        raise InputError(f"{path.name}: {exc}") from None
    bundled = path.parent.resolve() == bundled_descriptions_dir().resolve()
    return dataclasses.replace(
        description, source_file=f"qcar_mj/data/vehicles/{path.name}" if bundled else path.name
    )


def parse_description(
    table: Mapping[str, Any], default_name: str = "vehicle"
) -> VehicleDescription:
    """Build a `VehicleDescription` from a parsed TOML mapping (module docstring)."""
    check_keys("description", table, _TOP_KEYS)
    name = table.get("name", default_name)
    if not isinstance(name, str) or not _NAME.fullmatch(name):
        raise InputError(f"name must be letters, digits, '_' or '-', got {name!r}")
    chassis = subtable(table, "chassis")
    check_keys("[chassis]", chassis, _CHASSIS_KEYS)
    if "m_s" not in chassis:
        raise InputError("[chassis] needs m_s (kg)")
    dofs = chassis.get("dofs", ["heave"])
    if not isinstance(dofs, list) or not all(isinstance(d, str) for d in dofs):
        raise InputError(f"[chassis] dofs must be a list of names, got {dofs!r}")
    inertias = {k: chassis[k] for k in ("i_pitch", "i_roll") if k in chassis}
    for dof, key in (("pitch", "i_pitch"), ("roll", "i_roll")):
        if dof in dofs and key not in inertias:
            raise InputError(f"[chassis] needs {key} (kg m^2) for the {dof} dof")
        inertias.setdefault(key, 100.0)
    if "i_yaw" in chassis:
        inertias["i_yaw"] = chassis["i_yaw"]
    elif "pitch" in dofs or "roll" in dofs:
        # Perpendicular-axis rule of a flat body: a stated default, it enters only
        # through the pitch inertia of a rolled body (i_pitch cos² φ + i_yaw sin² φ).
        inertias["i_yaw"] = _plain_number("[chassis] i_pitch", inertias["i_pitch"]) + (
            _plain_number("[chassis] i_roll", inertias["i_roll"])
        )
    defaults = subtable(table, "corner_defaults")
    check_keys("[corner_defaults]", defaults, _CORNER_KEYS - {"x_m", "y_m"})
    corner_tables = subtable(table, "corners")
    if not corner_tables:
        raise InputError("needs at least one [corners.<name>] table")
    corners = []
    for corner_name, corner in corner_tables.items():
        if not isinstance(corner, Mapping):
            raise InputError(f"[corners.{corner_name}] must be a table")
        check_keys(f"[corners.{corner_name}]", corner, _CORNER_KEYS)
        values = {**defaults, **corner}
        missing = [k for k in CORNER_KEYS if k not in values]
        if missing:
            raise InputError(f"[corners.{corner_name}] needs {missing[0]}")
        corners.append(CornerParams(corner_name, **values))
    bars = []
    for axle, bar in subtable(table, "anti_roll_bars").items():
        check_element_name(f"[anti_roll_bars.{axle}]: the axle name", axle)
        if not isinstance(bar, Mapping):
            raise InputError(f"[anti_roll_bars.{axle}] must be a table")
        check_keys(f"[anti_roll_bars.{axle}]", bar, _BAR_KEYS)
        for key in ("left", "right"):
            if not isinstance(bar.get(key), str):
                raise InputError(f"[anti_roll_bars.{axle}] needs {key} (a corner name)")
        stiffness = bar.get("k_N_m_per_rad", 0.0)
        try:
            bars.append(AntiRollBar(axle, bar["left"], bar["right"], stiffness))
        except InputError as exc:
            where = f"[anti_roll_bars.{axle}] k_N_m_per_rad = {stiffness!r}"
            raise InputError(f"{where}: {exc}") from None
    params = VehicleParams(
        m_s=chassis["m_s"], corners=tuple(corners), dofs=tuple(dofs),
        anti_roll_bars=tuple(bars), **inertias,
    )  # fmt: skip
    m_range = None
    if "m_s_min" in chassis or "m_s_max" in chassis:
        lo, hi = (
            check_range(f"[chassis] {key}", _plain_number(f"[chassis] {key}",
                        chassis.get(key, params.m_s)), "m_s")
            for key in ("m_s_min", "m_s_max")
        )  # fmt: skip
        if not 0 < lo <= params.m_s <= hi:
            raise InputError(
                f"[chassis] needs 0 < m_s_min <= m_s <= m_s_max, got {lo}, {params.m_s}, {hi}"
            )
        m_range = (lo, hi)
    drawing = subtable(table, "drawing")
    allowed_drawing = {f.name for f in dataclasses.fields(Drawing)}
    check_keys("[drawing]", drawing, allowed_drawing)
    sim = subtable(table, "sim")
    check_keys("[sim]", sim, {"timestep_s", "integrator"})
    timestep = _plain_number("[sim] timestep_s", sim.get("timestep_s", 0.001))
    if not (math.isfinite(timestep) and timestep > 0):
        raise InputError(f"[sim] timestep_s must be a finite number > 0, got {timestep}")
    check_range("[sim] timestep_s", timestep, "sim.timestep_s")
    integrator = sim.get("integrator", "rk4")
    if not isinstance(integrator, str) or integrator not in INTEGRATORS:
        raise InputError(f"[sim] integrator must be one of {', '.join(INTEGRATORS)}, "
                         f"got {integrator!r}")  # fmt: skip
    for key in ("description", "source"):
        if not isinstance(table.get(key, ""), str):
            raise InputError(f"{key} must be a string")
    return VehicleDescription(
        name=name, params=params, description=table.get("description", ""),
        source=table.get("source", ""), m_s_range_kg=m_range, drawing=Drawing(**drawing),
        timestep_s=timestep, integrator=integrator,
    )  # fmt: skip


def half_car_of(full: VehicleDescription, name: str = "half_car") -> VehicleDescription:
    """The pitch-plane half car of a full car (the rule the bundled half car follows).

    Each anti-roll axle's left and right corners become one corner on the centre line
    at their mean x, with the sums of m_u, k_s1, k_n1, b_e, b_c, k_f and b_f (on equal
    deflections two springs in parallel are one of twice the stiffness, the cubic term
    included); the body keeps m_s and its inertias; roll and the anti-roll bars go. The
    corner is named after the axle. On identical tracks and without anti-roll bars the
    full car's heave and pitch are then exactly the half car's, and its roll stays 0.

    Raises
    ------
    InputError
        a vehicle without roll, or a corner that is on no anti-roll axle.
    """
    p = full.params
    if "roll" not in p.dofs:
        raise InputError(f"half_car_of: '{full.name}' does not roll")
    paired = {c for bar in p.anti_roll_bars for c in (bar.left, bar.right)}
    lonely = [c for c in p.corner_names if c not in paired]
    if lonely:
        raise InputError(f"half_car_of: corner '{lonely[0]}' is on no axle (anti_roll_bars)")
    corners = []
    for bar in p.anti_roll_bars:
        left, right = p.corner(bar.left), p.corner(bar.right)
        summed = {key: getattr(left, key) + getattr(right, key) for key in CORNER_KEYS}
        corners.append(CornerParams(bar.axle, x_m=0.5 * (left.x_m + right.x_m), y_m=0.0, **summed))
    half = VehicleParams(
        m_s=p.m_s, corners=tuple(corners), dofs=("heave", "pitch"),
        i_pitch=p.i_pitch, i_roll=p.i_roll, i_yaw=p.i_yaw,
    )  # fmt: skip
    return dataclasses.replace(full, name=name, params=half)


def _plain_number(where: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InputError(f"{where} must be a number, got {value!r}")
    return float(value)


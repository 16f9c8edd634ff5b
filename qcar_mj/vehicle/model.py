"""Loading an MJCF vehicle, reading its parameters back, named handles to each corner.

The MJCF file is the physical model (the conventions are those of
`qcar_mj.vehicle.builder`, which writes the bundled files). Parameter overrides are
applied to the file's own `mujoco.MjSpec` (body masses and inertias,
``<custom><numeric>`` coefficients, anti-roll tendon stiffness) before compiling, never
to a second copy, and the parameters are then read back from the compiled model, so what
is reported is what is stepped.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any
from xml.etree import ElementTree

import mujoco
import numpy as np

from qcar_mj.errors import InputError
from qcar_mj.inputs.files import MAX_TEXT_BYTES, bundled_or_path, check_readable
from qcar_mj.vehicle import callbacks
from qcar_mj.vehicle.builder import CHASSIS_JOINTS, build_spec
from qcar_mj.vehicle.description import VehicleDescription
from qcar_mj.vehicle.mjcf_files import check_mjcf_files
from qcar_mj.vehicle.params import (
    CHASSIS_DOFS,
    CORNER_COEFFICIENTS,
    TYRE_LINEAR,
    TYRE_UNILATERAL,
    AntiRollBar,
    CornerParams,
    VehicleParams,
)

#: Name of the sprung body in every vehicle file.
CHASSIS_BODY = "chassis"
CHASSIS_HEAVE_JOINT = CHASSIS_JOINTS["heave"]

# used with fullmatch ("$" would admit a final newline)
_TENDON_PATTERN = re.compile(r"suspension_(?P<corner>\w+)")
_ANTI_ROLL_PATTERN = re.compile(r"anti_roll_(?P<axle>\w+)")
_JOINT_TYPES = {
    "heave": (mujoco.mjtJoint.mjJNT_SLIDE, (0.0, 0.0, 1.0)),
    "pitch": (mujoco.mjtJoint.mjJNT_HINGE, (0.0, 1.0, 0.0)),
    "roll": (mujoco.mjtJoint.mjJNT_HINGE, (1.0, 0.0, 0.0)),
}
#: The ``<custom><numeric>`` holding the tyre model: 1 unilateral, 0 (or absent) linear.
TYRE_NUMERIC = "tyre_unilateral"
#: Geometry read back from tendon coefficients is rounded to this (m) when compared.
GEOMETRY_TOL_M = 1e-12

INTEGRATORS: dict[str, int] = {
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "rk4": mujoco.mjtIntegrator.mjINT_RK4,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
}


def models_dir() -> Path:
    """The folder of bundled MJCF files, in an installed wheel or in a checkout."""
    package = Path(__file__).resolve().parent.parent  # qcar_mj/
    for candidate in (package / "models", package.parent / "models"):
        if (candidate / "quarter_car.xml").is_file():
            return candidate
    raise FileNotFoundError(f"bundled models not found next to {package}")


def bundled_models() -> tuple[str, ...]:
    """Names of the bundled vehicle models (``full_car``, ``half_car``, ``quarter_car``)."""
    return tuple(sorted(p.stem for p in models_dir().glob("*.xml")))


def resolve_model_path(name_or_path: str | Path) -> Path:
    """A bundled model name (``"quarter_car"``) or a path to an MJCF ``.xml`` file.

    Raises
    ------
    InputError
        an unknown name, or a path that is not a readable regular file
        (`qcar_mj.inputs.files.check_readable`), or a file it includes or an asset it
        names that is not (`qcar_mj.vehicle.mjcf_files.check_mjcf_files`): checked
        before MuJoCo opens any of them.
    """
    path = bundled_or_path(name_or_path, ".xml", models_dir(), "vehicle model", bundled_models)
    path = check_readable(path, "model file", MAX_TEXT_BYTES)
    check_mjcf_files(path)
    return path


@dataclasses.dataclass(frozen=True)
class Corner:
    """Handles to one suspension corner of a compiled model (see the MJCF convention).

    ``sprung_dofs`` and ``sprung_coefs`` give the tendon's lever arms on the chassis
    degrees of freedom: the deflection is sum(coef * q_chassis) - z_u.
    """

    name: str
    tendon_id: int
    actuator_id: int
    wheel_body_id: int
    wheel_qpos_adr: int
    wheel_dof_adr: int
    sprung_dofs: tuple[int, ...]
    sprung_coefs: tuple[float, ...]
    numeric_adr: Mapping[str, int]


@dataclasses.dataclass(frozen=True, eq=False)
class Vehicle:
    """A compiled MJCF vehicle with its parameters and handles.

    Attributes
    ----------
    model
        the compiled model (its ``opt.timestep`` is changed while stepping and
        restored afterwards).
    path
        the MJCF file it came from (or a description's name when built in memory).
    params
        the parameters read back from the compiled model.
    corners
        one `Corner` per ``suspension_<corner>`` tendon, in tendon order.
    chassis_body_id
        the sprung body.
    chassis_qpos_adr, chassis_dof_adr
        qpos and dof addresses of its joints, in the
        order of ``params.dofs``.
    """

    model: mujoco.MjModel
    path: Path
    params: VehicleParams
    corners: tuple[Corner, ...]
    chassis_body_id: int
    chassis_qpos_adr: tuple[int, ...]
    chassis_dof_adr: tuple[int, ...]

    @property
    def corner_names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.corners)

    @property
    def timestep_s(self) -> float:
        """The model's physics timestep (s)."""
        return float(self.model.opt.timestep)

    @property
    def integrator(self) -> str:
        """The model's integrator, as a lower-case name (``"rk4"``, ``"euler"``, ...)."""
        for name, value in INTEGRATORS.items():
            if value == self.model.opt.integrator:
                return name
        return str(self.model.opt.integrator)

    def numeric(self, name: str) -> float | None:
        """A ``<custom><numeric>`` scalar of the file, or None if absent."""
        try:
            return float(self.model.numeric(name).data[0])
        except KeyError:
            return None


def load_vehicle(
    name_or_path: str | Path = "quarter_car",
    overrides: Mapping[str, Any] | None = None,
    *,
    timestep_s: float | None = None,
    integrator: str | None = None,
) -> Vehicle:
    """Compile an MJCF vehicle and apply parameter overrides to it.

    Parameters
    ----------
    name_or_path
        a bundled model name or an MJCF path.
    overrides
        flat-key parameter overrides (`qcar_mj.vehicle.params`), validated:
        unknown keys and impossible values raise `InputError`.
    timestep_s
        physics timestep (s), default the file's.
    integrator
        ``"rk4"``, ``"euler"``, ``"implicit"`` or ``"implicitfast"``,
        default the file's.

    Raises
    ------
    InputError
        bad name, file, override or setting.
    CallbackConflictError
        a MuJoCo callback is installed (MuJoCo cannot compile then).
    """
    path = resolve_model_path(name_or_path)
    callbacks.ensure_none_installed(f"compile {path.name}")
    try:
        spec = mujoco.MjSpec.from_file(str(path))
    except ValueError as exc:
        overflow = _numeric_overflow(path) if "too much data" in str(exc) else None
        message = overflow or f"{path}: MuJoCo could not read it: {mujoco_message(exc)}"
        raise InputError(message) from None
    try:
        model = _compile(spec, path)
        params = read_params(model, path)  # the corners, chassis dofs and parameters
    except InputError as exc:  # every message about the file names it
        raise InputError(exc if path.name in str(exc) else f"{path}: {exc}") from None
    if overrides:
        # Overrides go into the file's own spec before compiling again: changing
        # body_mass of a compiled model is not enough (MuJoCo keeps derived constants).
        params = params.replace(**dict(overrides))
        apply_to_spec(spec, path, params)
        model = _compile(spec, path)
    return _finish(model, path, timestep_s, integrator)


def build_vehicle(
    description: VehicleDescription,
    params: VehicleParams | None = None,
    *,
    timestep_s: float | None = None,
    integrator: str | None = None,
) -> Vehicle:
    """Compile a vehicle straight from a description (and optionally other parameters),
    without a file: the builder's model, read back like a loaded one."""
    callbacks.ensure_none_installed(f"compile {description.name}")
    path = Path(f"<{description.name}>")
    model = _compile(build_spec(description, params), path)
    return _finish(model, path, timestep_s, integrator)


def _compile(spec: mujoco.MjSpec, path: Path) -> mujoco.MjModel:
    try:
        return spec.compile()
    except ValueError as exc:
        raise InputError(f"{path}: MuJoCo could not compile it: {mujoco_message(exc)}") from None


def mujoco_message(exc: BaseException) -> str:
    """MuJoCo's message in one line (it puts the element and line on lines of their own)."""
    return "; ".join(part.strip() for part in str(exc).splitlines() if part.strip())


def _finish(
    model: mujoco.MjModel, path: Path, timestep_s: float | None, integrator: str | None
) -> Vehicle:
    vehicle = _index(model, path)
    if timestep_s is not None:
        if not (timestep_s > 0.0 and np.isfinite(timestep_s)):
            raise InputError(f"timestep_s must be a positive number of seconds, got {timestep_s}")
        model.opt.timestep = timestep_s
    if integrator is not None:
        key = integrator.lower()
        if key not in INTEGRATORS:
            raise InputError(
                f"unknown integrator '{integrator}' (allowed: {', '.join(INTEGRATORS)})"
            )
        model.opt.integrator = INTEGRATORS[key]
    return vehicle


def _require(model: mujoco.MjModel, path: Path, obj_type: int, name: str) -> int:
    index = mujoco.mj_name2id(model, obj_type, name)
    if index < 0:
        kind = mujoco.mjtObj(obj_type).name.removeprefix("mjOBJ_").lower()
        raise InputError(
            f"{path}: no {kind} named '{name}' (see the corner convention; a car with "
            "other names: qcar-mj model map)"
        )
    return index


def _scalar_numeric(model: mujoco.MjModel, path: Path, name: str) -> int:
    """The address in ``numeric_data`` of the one-value ``<numeric>`` called ``name``.

    Raises
    ------
    InputError
        no such numeric, or one that holds another count of values than one.
    """
    numeric_id = _require(model, path, mujoco.mjtObj.mjOBJ_NUMERIC, name)
    if model.numeric_size[numeric_id] != 1:
        raise InputError(
            f"{path}: numeric '{name}' must hold exactly one value, "
            f"has {int(model.numeric_size[numeric_id])}"
        )
    return int(model.numeric_adr[numeric_id])


def _numeric_overflow(path: Path) -> str | None:
    """The first ``<numeric>`` of the file whose ``data`` holds more values than its
    ``size`` (MuJoCo says only "attribute 'data' has too much data" and a line), named,
    or None (also for a file that is not XML: MuJoCo's own message then stands)."""
    try:
        root = ElementTree.parse(path).getroot()
    except (ElementTree.ParseError, OSError):
        return None
    for numeric in root.iter("numeric"):
        size, data = numeric.get("size"), (numeric.get("data") or "").split()
        if size is not None and size.strip().isdigit() and len(data) > int(size):
            return (
                f"{path}: numeric '{numeric.get('name', '?')}' has {len(data)} values in data "
                f'but size="{size.strip()}" (allowed: at most size values; every numeric '
                'qcar_mj reads holds one, size="1" and one number)'
            )
    return None


def _chassis_dofs(model: mujoco.MjModel, path: Path, chassis: int) -> tuple[str, ...]:
    """The chassis joints, checked against the convention, as dof names in order."""
    first, count = int(model.body_jntadr[chassis]), int(model.body_jntnum[chassis])
    dofs = []
    for joint in range(first, first + count):
        name = model.joint(joint).name
        dof = next((d for d, j in CHASSIS_JOINTS.items() if j == name), None)
        if dof is None:
            raise InputError(
                f"{path}: chassis joint '{name}' is not one of {', '.join(CHASSIS_JOINTS.values())}"
            )
        kind, axis = _JOINT_TYPES[dof]
        if model.jnt_type[joint] != kind or not np.allclose(model.jnt_axis[joint], axis):
            raise InputError(f"{path}: joint '{name}' must be a {kind.name} along {axis}")
        if not np.allclose(model.jnt_pos[joint], model.body_ipos[chassis]):
            raise InputError(f"{path}: joint '{name}' must sit at the chassis' centre of mass")
        dofs.append(dof)
    if tuple(dofs) != tuple(d for d in CHASSIS_DOFS if d in dofs) or dofs[:1] != ["heave"]:
        raise InputError(
            f"{path}: chassis joints must be chassis_heave[, chassis_pitch[, chassis_roll]] "
            f"in that order, got {[CHASSIS_JOINTS[d] for d in dofs]}"
        )
    if not np.allclose(model.body_iquat[chassis], (1.0, 0.0, 0.0, 0.0)):
        raise InputError(f"{path}: the chassis inertia must be given along the body axes")
    return tuple(dofs)


def _index(model: mujoco.MjModel, path: Path) -> Vehicle:
    chassis = _require(model, path, mujoco.mjtObj.mjOBJ_BODY, CHASSIS_BODY)
    if model.opt.gravity.any():
        raise InputError(
            f"{path}: gravity must be off; coordinates are deviations from static equilibrium"
        )
    dofs = _chassis_dofs(model, path, chassis)
    chassis_joints = [_require(model, path, mujoco.mjtObj.mjOBJ_JOINT, CHASSIS_JOINTS[d])
                      for d in dofs]  # fmt: skip
    dof_of_joint = {int(model.jnt_dofadr[j]): d for j, d in zip(chassis_joints, dofs, strict=True)}
    corners = []
    for tendon_id in range(model.ntendon):
        match = _TENDON_PATTERN.fullmatch(model.tendon(tendon_id).name)
        if not match:
            continue
        corner = match["corner"]
        wheel_joint = _require(model, path, mujoco.mjtObj.mjOBJ_JOINT, f"wheel_{corner}_z")
        actuator = _require(model, path, mujoco.mjtObj.mjOBJ_ACTUATOR, f"actuator_{corner}")
        if model.jnt_type[wheel_joint] != mujoco.mjtJoint.mjJNT_SLIDE or not np.allclose(
            model.jnt_axis[wheel_joint], (0.0, 0.0, 1.0)
        ):
            raise InputError(f"{path}: joint wheel_{corner}_z must be a vertical slide joint")
        if model.actuator_trntype[actuator] != mujoco.mjtTrn.mjTRN_TENDON or (
            model.actuator_trnid[actuator][0] != tendon_id
        ):
            raise InputError(f"{path}: actuator_{corner} must act on tendon suspension_{corner}")
        sprung_dofs, sprung_coefs, wheel_coef = [], [], None
        first = model.tendon_adr[tendon_id]
        for wrap in range(first, first + model.tendon_num[tendon_id]):
            if model.wrap_type[wrap] != mujoco.mjtWrap.mjWRAP_JOINT:
                raise InputError(f"{path}: tendon suspension_{corner} must be a fixed tendon")
            joint, coef = int(model.wrap_objid[wrap]), float(model.wrap_prm[wrap])
            if joint == wheel_joint:
                wheel_coef = coef
            elif joint in chassis_joints:
                sprung_dofs.append(int(model.jnt_dofadr[joint]))
                sprung_coefs.append(coef)
            else:
                raise InputError(
                    f"{path}: tendon suspension_{corner} may span only the chassis joints "
                    f"and wheel_{corner}_z, not '{model.joint(joint).name}'"
                )
        if wheel_coef != -1.0:
            raise InputError(
                f"{path}: tendon suspension_{corner} must have coef -1 on wheel_{corner}_z"
            )
        heave = dict(zip(sprung_dofs, sprung_coefs, strict=True)).get(
            int(model.jnt_dofadr[chassis_joints[0]])
        )
        if heave != 1.0:
            raise InputError(
                f"{path}: tendon suspension_{corner} must have coef 1 on chassis_heave"
            )
        numeric_adr = {}
        for key in CORNER_COEFFICIENTS:
            numeric_adr[key] = _scalar_numeric(model, path, f"{corner}_{key}")
        corners.append(
            Corner(
                name=corner,
                tendon_id=tendon_id,
                actuator_id=actuator,
                wheel_body_id=int(model.jnt_bodyid[wheel_joint]),
                wheel_qpos_adr=int(model.jnt_qposadr[wheel_joint]),
                wheel_dof_adr=int(model.jnt_dofadr[wheel_joint]),
                sprung_dofs=tuple(sprung_dofs),
                sprung_coefs=tuple(sprung_coefs),
                numeric_adr=numeric_adr,
            )
        )
    if not corners:
        raise InputError(f"{path}: no tendon named suspension_<corner>")
    _check_structure(model, path, chassis, corners)
    params = _read_params(model, path, chassis, dofs, dof_of_joint, corners)
    return Vehicle(
        model=model,
        path=path,
        params=params,
        corners=tuple(corners),
        chassis_body_id=chassis,
        chassis_qpos_adr=tuple(int(model.jnt_qposadr[j]) for j in chassis_joints),
        chassis_dof_adr=tuple(int(model.jnt_dofadr[j]) for j in chassis_joints),
    )


def _body_name(model: mujoco.MjModel, body: int) -> str:
    return model.body(body).name or f"#{body} (unnamed)"


def _check_structure(
    model: mujoco.MjModel, path: Path, chassis: int, corners: list[Corner]
) -> None:
    """Refuse what MuJoCo would simulate but the parameters do not describe (issue 19).

    Everything qcar_mj computes besides the stepping (`model show`, the controllers'
    nominal models, the metrics, the static loads, the analytic modes) is read from the
    chassis body, the wheel bodies, the tendons and the numerics. A body with mass or
    joints beyond those (a seat, a trailer), a wheel body with other joints or not a
    child of the world, or an actuator besides ``actuator_C`` would be simulated and
    ignored by all of that: such a file is refused, naming the element.
    """
    wheels = {c.wheel_body_id: c.name for c in corners}
    if model.body_parentid[chassis] != 0:
        raise InputError(f"{path}: body '{CHASSIS_BODY}' must be a child of the world body")
    for body in range(1, model.nbody):
        if body == chassis:
            continue
        joints = int(model.body_jntnum[body])
        if body in wheels:
            corner = wheels[body]
            if model.body_parentid[body] != 0 or joints != 1:
                raise InputError(
                    f"{path}: wheel body '{_body_name(model, body)}' of corner {corner} must "
                    f"be a child of the world body with the one joint wheel_{corner}_z "
                    f"(it has {joints} joints)"
                )
            continue
        mass = float(model.body_mass[body])
        if mass > 0.0 or joints > 0:
            raise InputError(
                f"{path}: body '{_body_name(model, body)}' ({mass:g} kg, {joints} joint"
                f"{'' if joints == 1 else 's'}) is not part of the corner convention (the "
                "chassis and one wheel body per corner): MuJoCo would simulate it while the "
                "parameters, nominal models, metrics and static loads ignore it; remove it, "
                "or put its mass into the chassis"
            )
    if model.nu != len(corners):
        known = {c.actuator_id for c in corners}
        extra = next(a for a in range(model.nu) if a not in known)
        raise InputError(
            f"{path}: actuator '{model.actuator(extra).name or extra}' is not one of the "
            f"corners' actuator_<corner> ({', '.join(f'actuator_{c.name}' for c in corners)})"
        )


def read_params(model: mujoco.MjModel, path: Path | str = "<model>") -> VehicleParams:
    """The parameters of a compiled vehicle model (the MJCF convention)."""
    return _index(model, Path(path)).params


def _read_params(
    model: mujoco.MjModel,
    path: Path,
    chassis: int,
    dofs: tuple[str, ...],
    dof_of_joint: Mapping[int, str],
    corners: list[Corner],
) -> VehicleParams:
    chassis_pos = model.body_pos[chassis]
    corner_params = []
    for corner in corners:
        arms = {dof_of_joint[d]: c for d, c in zip(corner.sprung_dofs, corner.sprung_coefs,
                                                    strict=True)}  # fmt: skip
        wheel_pos = model.body_pos[corner.wheel_body_id] - chassis_pos
        # Lever arms are authoritative where the dof exists; else the drawing's position.
        x_m = -arms["pitch"] if "pitch" in arms else float(wheel_pos[0])
        y_m = arms["roll"] if "roll" in arms else float(wheel_pos[1])
        values = {key: float(model.numeric_data[adr]) for key, adr in corner.numeric_adr.items()}
        corner_params.append(
            CornerParams(
                corner.name, x_m=0.0 + x_m, y_m=0.0 + y_m,
                m_u=float(model.body_mass[corner.wheel_body_id]), **values,
            )
        )  # fmt: skip
    names = [c.name for c in corners]
    bars = []
    for tendon_id in range(model.ntendon):
        match = _ANTI_ROLL_PATTERN.fullmatch(model.tendon(tendon_id).name)
        if not match:
            continue
        axle = match["axle"]
        wheels = {}
        first = model.tendon_adr[tendon_id]
        for wrap in range(first, first + model.tendon_num[tendon_id]):
            joint_name = model.joint(int(model.wrap_objid[wrap])).name
            if joint_name.startswith("wheel_") and joint_name.endswith("_z"):
                wheels[joint_name[len("wheel_") : -len("_z")]] = float(model.wrap_prm[wrap])
        left = [c for c, coef in wheels.items() if coef == -1.0 and c in names]
        right = [c for c, coef in wheels.items() if coef == 1.0 and c in names]
        if len(left) != 1 or len(right) != 1 or len(wheels) != 2:
            raise InputError(
                f"{path}: tendon anti_roll_{axle} must span one left wheel (coef -1) "
                "and one right wheel (coef +1)"
            )
        arms = {model.joint(int(model.wrap_objid[w])).name: float(model.wrap_prm[w])
                for w in range(first, first + model.tendon_num[tendon_id])}  # fmt: skip
        lc = next(c for c in corner_params if c.name == left[0])
        rc = next(c for c in corner_params if c.name == right[0])
        expected = {CHASSIS_JOINTS["roll"]: lc.y_m - rc.y_m}
        if "pitch" in dofs:
            expected[CHASSIS_JOINTS["pitch"]] = rc.x_m - lc.x_m
        if any(abs(arms.get(j, 0.0) - v) > GEOMETRY_TOL_M for j, v in expected.items()) or (
            set(arms) - set(expected) - {f"wheel_{left[0]}_z", f"wheel_{right[0]}_z"}
        ):
            raise InputError(
                f"{path}: tendon anti_roll_{axle} must be d_{left[0]} - d_{right[0]}: coef "
                f"{expected[CHASSIS_JOINTS['roll']]:g} (the track) on chassis_roll"
                + (", x_right - x_left on chassis_pitch" if "pitch" in dofs else "")
            )
        k = float(model.numeric_data[_scalar_numeric(model, path, f"anti_roll_{axle}_k")])
        bars.append(AntiRollBar(axle, left[0], right[0], k))
    mass = float(model.body_mass[chassis])
    inertia = model.body_inertia[chassis]
    return VehicleParams(
        m_s=mass, corners=tuple(corner_params), dofs=dofs, i_roll=float(inertia[0]),
        i_pitch=float(inertia[1]), i_yaw=float(inertia[2]), anti_roll_bars=tuple(bars),
        tyre=_read_tyre(model, path),
    )  # fmt: skip


def _read_tyre(model: mujoco.MjModel, path: Path) -> str:
    """The tyre model from the numeric `TYRE_NUMERIC` (absent: the paper's linear tyre)."""
    numeric_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_NUMERIC, TYRE_NUMERIC)
    if numeric_id < 0:
        return TYRE_LINEAR
    value = float(model.numeric_data[model.numeric_adr[numeric_id]])
    if model.numeric_size[numeric_id] != 1 or value not in (0.0, 1.0):
        raise InputError(f"{path}: numeric '{TYRE_NUMERIC}' must be one value, 0 or 1")
    return TYRE_UNILATERAL if value == 1.0 else TYRE_LINEAR


def apply_to_spec(spec: mujoco.MjSpec, path: Path, params: VehicleParams,
                  prefix: str = "") -> None:  # fmt: skip
    """Write masses, inertias, coefficients and anti-roll stiffness into ``spec``: into
    the vehicle whose element names start with ``prefix`` (a replica attached under it;
    "" for the file's own spec)."""

    def element(kind: str, name: str):
        found = getattr(spec, kind)(prefix + name)
        if found is None:
            raise InputError(f"{path}: no {kind} named '{name}' (see the corner convention)")
        return found

    chassis = element("body", CHASSIS_BODY)
    chassis.mass = params.m_s
    chassis.inertia = [params.i_roll, params.i_pitch, params.i_yaw]
    for corner in params.corners:
        element("body", f"wheel_{corner.name}").mass = corner.m_u
        for key in CORNER_COEFFICIENTS:
            element("numeric", f"{corner.name}_{key}").data = [getattr(corner, key)]
    for bar in params.anti_roll_bars:
        element("numeric", f"anti_roll_{bar.axle}_k").data = [bar.k_N_m_per_rad]
    tyre = spec.numeric(prefix + TYRE_NUMERIC)
    flag = 1.0 if params.tyre == TYRE_UNILATERAL else 0.0
    if tyre is not None:
        tyre.data = [flag]
    elif flag:  # a linear tyre adds nothing: the bundled files stay as they are
        spec.add_numeric(name=prefix + TYRE_NUMERIC, data=[flag])

"""The model builder: an MJCF vehicle (MjSpec) from a vehicle description.

Every bundled model (``models/quarter_car.xml``, ``half_car.xml``, ``full_car.xml``) is
this builder's output for the description of the same name in ``qcar_mj/data/vehicles/``
(a test keeps them in sync), and ``qcar-mj model build VEHICLE.toml -o car.xml`` runs it
on a user's description (`qcar_mj.vehicle.model_file` writes the file and checks that
it reads back). The conventions, which `qcar_mj.vehicle.model` reads back:

- body ``chassis`` at the sprung centre of mass, with explicit inertia diag(i_roll,
  i_pitch, i_yaw) and joints ``chassis_heave`` (slide along z), ``chassis_pitch`` (hinge
  about y) and ``chassis_roll`` (hinge about x) at the centre of mass, those the
  vehicle has, in that order (so roll turns with pitch: a nested chain);
- per corner C: body ``wheel_C`` (the unsprung mass, a world child) on the vertical
  slide joint ``wheel_C_z``; fixed tendon ``suspension_C`` whose length is the
  deflection d = z - x θ + y φ - z_u (coefficients: the lever arms 1, -x, y and -1 on the
  wheel); motor ``actuator_C`` on that tendon (+u on the chassis, -u on the wheel);
  numerics ``C_k_s1``, ``C_k_n1``, ``C_b_e``, ``C_b_c``, ``C_k_f``, ``C_b_f``;
- per anti-roll bar on axle A: fixed tendon ``anti_roll_A`` whose length is the
  deflection difference d_left - d_right (m; coefficients: the track on roll, -1 and +1
  on the wheels), and numeric ``anti_roll_A_k`` (N m/rad), the bar's torsional
  stiffness k_arb: the passive callback adds the torque -k_arb (d_left - d_right) / track
  as the force -k_arb (d_left - d_right) / track² along the tendon;
- gravity and contacts off (coordinates are deviations from static equilibrium),
  timestep and integrator from the description; the force laws of eq. (1) are not in
  the file: they enter through the passive callback (`qcar_mj.vehicle.plant`).
"""

from __future__ import annotations

import mujoco

from qcar_mj.vehicle.description import VehicleDescription
from qcar_mj.vehicle.params import CORNER_COEFFICIENTS, VehicleParams

__all__ = [
    "CHASSIS_JOINTS",
    "CHASSIS_MARGIN_X_M",
    "CHASSIS_MIN_HALF_WIDTH_M",
    "CHASSIS_RGBA",
    "ROAD_RGBA",
    "TYRE_RGBA",
    "WHEEL_INERTIA_KG_M2",
    "build_spec",
]

#: Names of the chassis joints by degree of freedom, and their axes (body frame).
CHASSIS_JOINTS = {"heave": "chassis_heave", "pitch": "chassis_pitch", "roll": "chassis_roll"}
_JOINT_AXES = {"heave": (0.0, 0.0, 1.0), "pitch": (0.0, 1.0, 0.0), "roll": (1.0, 0.0, 0.0)}
#: Drawing only: colours, chassis box margins beyond the corners (m).
CHASSIS_RGBA = (0.2, 0.4, 0.8, 1.0)
TYRE_RGBA = (0.1, 0.1, 0.1, 1.0)
ROAD_RGBA = (0.4, 0.4, 0.4, 1.0)
CHASSIS_MARGIN_X_M = 0.4
CHASSIS_MIN_HALF_WIDTH_M = 0.3
#: Inertia of a wheel body (kg m^2): it only slides, so it does not enter the dynamics.
WHEEL_INERTIA_KG_M2 = 1.0
_INTEGRATORS = {
    "rk4": mujoco.mjtIntegrator.mjINT_RK4,
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
}


def _coef(value: float) -> float:
    return 0.0 + value  # no "-0" in the file


def build_spec(
    description: VehicleDescription, params: VehicleParams | None = None
) -> mujoco.MjSpec:
    """The MjSpec of a vehicle (the conventions of the module docstring).

    Parameters
    ----------
    description
        the vehicle; its ``params`` (SI: masses kg, inertias kg m^2, corner
        positions m, force-law coefficients as in `qcar_mj.vehicle.params`), drawing
        (m), timestep (s) and integrator.
    params
        parameters that replace the description's (e.g. an uncertain plant).

    Returns
    -------
    mujoco.MjSpec
        A new `mujoco.MjSpec`, not compiled.
    """
    p = params if params is not None else description.params
    draw = description.drawing
    spec = mujoco.MjSpec()
    spec.modelname = description.name
    spec.compiler.degree = False
    spec.compiler.autolimits = True
    spec.option.timestep = description.timestep_s
    spec.option.integrator = _INTEGRATORS[description.integrator]
    spec.option.gravity = [0.0, 0.0, 0.0]
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT

    default = spec.default
    default.geom.contype = 0
    default.geom.conaffinity = 0
    default.geom.density = 0.0
    default.joint.type = mujoco.mjtJoint.mjJNT_SLIDE
    default.joint.axis = [0.0, 0.0, 1.0]

    for corner in p.corners:
        for key in CORNER_COEFFICIENTS:
            spec.add_numeric(name=f"{corner.name}_{key}", data=[getattr(corner, key)])
    if description.m_s_range_kg is not None:
        spec.add_numeric(name="m_s_min", data=[description.m_s_range_kg[0]])
        spec.add_numeric(name="m_s_max", data=[description.m_s_range_kg[1]])

    world = spec.worldbody
    xs = [c.x_m for c in p.corners]
    ys = [c.y_m for c in p.corners]
    half_x = max(abs(x) for x in xs) + CHASSIS_MARGIN_X_M
    half_y = max(CHASSIS_MIN_HALF_WIDTH_M, max(abs(y) for y in ys) - 1.5 * draw.wheel_half_width_m)
    world.add_geom(
        name="road", type=mujoco.mjtGeom.mjGEOM_PLANE, rgba=ROAD_RGBA,
        size=[half_x + 1.6, half_y + 0.7, 0.01],
    )  # fmt: skip
    world.add_light(pos=[0.0, -2.0, 3.0], dir=[0.0, 1.0, -1.0])
    chassis = world.add_body(name="chassis", pos=[0.0, 0.0, draw.chassis_height_m])
    chassis.explicitinertial = True
    chassis.mass = p.m_s
    chassis.ipos = [0.0, 0.0, 0.0]
    chassis.inertia = [p.i_roll, p.i_pitch, p.i_yaw]
    for dof in p.dofs:
        joint = chassis.add_joint(name=CHASSIS_JOINTS[dof], axis=list(_JOINT_AXES[dof]))
        if dof != "heave":
            joint.type = mujoco.mjtJoint.mjJNT_HINGE
    chassis.add_geom(
        name="chassis_box", type=mujoco.mjtGeom.mjGEOM_BOX, rgba=CHASSIS_RGBA,
        size=[half_x, half_y, draw.chassis_half_height_m],
    )  # fmt: skip
    for corner in p.corners:
        chassis.add_site(
            name=f"strut_top_{corner.name}",
            pos=[corner.x_m, corner.y_m, -draw.chassis_half_height_m],
        )
    for corner in p.corners:
        wheel = world.add_body(
            name=f"wheel_{corner.name}", pos=[corner.x_m, corner.y_m, draw.wheel_centre_height_m]
        )
        wheel.explicitinertial = True
        wheel.mass = corner.m_u
        wheel.ipos = [0.0, 0.0, 0.0]
        wheel.inertia = [WHEEL_INERTIA_KG_M2] * 3
        wheel.add_joint(name=f"wheel_{corner.name}_z")
        wheel.add_geom(
            name=f"tyre_{corner.name}", type=mujoco.mjtGeom.mjGEOM_CYLINDER, rgba=TYRE_RGBA,
            size=[draw.wheel_radius_m, draw.wheel_half_width_m, 0.0],
            quat=[0.7071067811865476, 0.7071067811865476, 0.0, 0.0],
        )  # fmt: skip
        wheel.add_site(name=f"strut_bottom_{corner.name}")

    lever = {"heave": lambda c: 1.0, "pitch": lambda c: -c.x_m, "roll": lambda c: c.y_m}
    for corner in p.corners:
        tendon = spec.add_tendon(name=f"suspension_{corner.name}")
        tendon.springlength = [0.0, 0.0]
        for dof in p.dofs:
            tendon.wrap_joint(CHASSIS_JOINTS[dof], _coef(lever[dof](corner)))
        tendon.wrap_joint(f"wheel_{corner.name}_z", -1.0)
    for bar in p.anti_roll_bars:
        left, right = p.corner(bar.left), p.corner(bar.right)
        track = left.y_m - right.y_m
        spec.add_numeric(name=f"anti_roll_{bar.axle}_k", data=[bar.k_N_m_per_rad])
        tendon = spec.add_tendon(name=f"anti_roll_{bar.axle}")
        tendon.springlength = [0.0, 0.0]
        if "pitch" in p.dofs:
            tendon.wrap_joint(CHASSIS_JOINTS["pitch"], _coef(right.x_m - left.x_m))
        tendon.wrap_joint(CHASSIS_JOINTS["roll"], _coef(track))
        tendon.wrap_joint(f"wheel_{left.name}_z", -1.0)
        tendon.wrap_joint(f"wheel_{right.name}_z", 1.0)
    for corner in p.corners:
        actuator = spec.add_actuator(
            name=f"actuator_{corner.name}", target=f"suspension_{corner.name}",
            trntype=mujoco.mjtTrn.mjTRN_TENDON,
        )  # fmt: skip
        actuator.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
    return spec

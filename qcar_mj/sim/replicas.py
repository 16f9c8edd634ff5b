"""The batch engine's model: one MjModel holding a replica of a vehicle file per run.

`replica_model` builds it from the file's own MjSpec: each replica stripped of what the
compiled callback computes itself (tendons, motors, drawing), attached in groups under a
prefix, with its masses and coefficients written as `qcar_mj.vehicle.model.load_vehicle`
writes overrides, compiled, and read back and checked against the parameters given
(`ReplicaIndex`: the replica's addresses and corner rows, `qcar_mj.vehicle.plant`'s one
derivation of them). The stepping is `qcar_mj.sim.batch`'s.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path

import mujoco

from qcar_mj.errors import InputError
from qcar_mj.vehicle import callbacks, plant
from qcar_mj.vehicle.model import (
    CHASSIS_BODY,
    Vehicle,
    apply_to_spec,
    load_vehicle,
    resolve_model_path,
)
from qcar_mj.vehicle.params import CORNER_COEFFICIENTS, VehicleParams

__all__ = ["ATTACH_GROUP_SIZE", "ReplicaIndex", "replica_model"]

#: Replicas attached into one group spec before the groups are attached into the batch:
#: ``MjSpec.attach`` slows with the size of the parent (1000 quarter cars one by one took
#: 5.8 s, in groups of 32 0.25 s, measured on the project's 2-core machine).
ATTACH_GROUP_SIZE = 32


@dataclasses.dataclass(frozen=True)
class ReplicaIndex:
    """Addresses of one replica in the batch model (its corners' handles carry the
    suspension tendon's wraps: the batch model has no tendons of its own)."""

    prefix: str
    chassis_qpos: tuple[int, ...]
    chassis_dof: tuple[int, ...]
    corners: tuple[plant.CornerHandle, ...]  # replica, road and disturbance set later
    bars: tuple[plant.BarHandle, ...]


#: MuJoCo stages a batch model turns off, each after checking it has nothing to do there:
#: native springs (the force laws are the callback's), gravity (off in every vehicle
#: file) and constraints (no contacts, limits, equalities or friction loss). Measured on
#: 1000 quarter-car replicas: about 10 % faster, the same numbers (tests).
_DISABLED_STAGES = (
    mujoco.mjtDisableBit.mjDSBL_SPRING | mujoco.mjtDisableBit.mjDSBL_GRAVITY
    | mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
)  # fmt: skip


def _strip(spec: mujoco.MjSpec) -> None:
    """Remove what a batch replica does not step: drawing (geoms, sites, lights: contacts
    are off and densities zero) and the suspension and anti-roll tendons and the motors
    on them, whose lengths, rates and forces the compiled callback computes from the
    same coefficients (MuJoCo's per-tendon and per-actuator work is about a third of a
    quarter car's step)."""
    for kind in ("geoms", "sites", "lights", "actuators", "tendons"):
        for element in list(getattr(spec, kind)):
            spec.delete(element)


def _copy_options(target: mujoco.MjSpec, source: mujoco.MjSpec) -> None:
    for name in ("timestep", "integrator", "gravity", "disableflags", "enableflags",
                 "jacobian"):  # fmt: skip
        setattr(target.option, name, getattr(source.option, name))


def _group(source: mujoco.MjSpec, root: mujoco.MjSpec, n: int) -> mujoco.MjSpec:
    """A spec of ``n`` copies of ``source`` attached under the prefixes ``r<k>_``."""
    group = mujoco.MjSpec()
    _copy_options(group, root)
    for k in range(n):
        group.attach(source.copy(), prefix=f"r{k}_", frame=group.worldbody.add_frame())
    return group


def _check_nothing_to_disable(model: mujoco.MjModel, path: Path) -> None:
    checks = {
        "native joint or tendon stiffness": bool(model.jnt_stiffness.any())
        or bool(model.tendon_stiffness.any()),
        "gravity": bool(model.opt.gravity.any()),
        "contacts": not model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT,
        "equality constraints": model.neq > 0,
        "joint or tendon limits": bool(model.jnt_limited.any())
        or bool(model.tendon_limited.any()),
        "friction loss": bool(model.dof_frictionloss.any())
        or bool(model.tendon_frictionloss.any()),
        "native damping": bool(model.dof_damping.any()) or bool(model.tendon_damping.any()),
    }
    found = [what for what, present in checks.items() if present]
    if found:
        raise InputError(
            f"{path}: the batch engine needs a vehicle without {', '.join(found)} "
            "(the qcar_mj conventions: the force laws come from the callback)"
        )


def replica_model(
    model: str | Path, params: Sequence[VehicleParams]
) -> tuple[mujoco.MjModel, list[ReplicaIndex]]:
    """One MjModel with a replica of the vehicle file per parameter set.

    Each replica is the file's MjSpec, stripped (`_strip`), attached with the prefix
    ``g<j>_r<k>_`` (a full group of `ATTACH_GROUP_SIZE` built once and copied), with its
    parameters written as `load_vehicle` writes overrides (`apply_to_spec` under its
    prefix). After compiling, every replica's masses, inertias and coefficients are read
    back and must equal the parameters given.

    Raises
    ------
    InputError
        a parameter set that does not fit the file (other corners or dofs),
        or a file with native forces or constraints.
    RuntimeError
        the compiled model does not hold the parameters given.
    """
    path = resolve_model_path(model)
    base = load_vehicle(path)
    _check_nothing_to_disable(base.model, path)
    for p in params:
        if p.corner_names != base.params.corner_names or p.dofs != base.params.dofs:
            raise InputError(f"{path.name}: a replica's corners or dofs differ from the file's")
    callbacks.ensure_none_installed(f"compile a batch of {path.name}")
    source = mujoco.MjSpec.from_file(str(path))
    _strip(source)
    root = mujoco.MjSpec()
    _copy_options(root, source)
    root.option.disableflags |= _DISABLED_STAGES
    prefixes = []
    full_group = None  # a group of ATTACH_GROUP_SIZE replicas, copied for every full group
    for start in range(0, len(params), ATTACH_GROUP_SIZE):
        j = start // ATTACH_GROUP_SIZE
        n = min(ATTACH_GROUP_SIZE, len(params) - start)
        if n == ATTACH_GROUP_SIZE:
            if full_group is None:
                full_group = _group(source, root, n)
            group = full_group.copy()
        else:
            group = _group(source, root, n)
        # each replica's parameters written into its group's copy before the group is
        # attached (the compiled model is the same, array for array, as with each child
        # written before attaching; looking the elements up by name in a group of 32 is
        # what keeps it cheap: in the assembled spec a lookup scans every replica's)
        for k, p in enumerate(params[start : start + n]):
            apply_to_spec(group, path, p, f"r{k}_")
        root.attach(group, prefix=f"g{j}_", frame=root.worldbody.add_frame())
        prefixes.extend(f"g{j}_r{k}_" for k in range(n))
    try:
        compiled_model = root.compile()
    except ValueError as exc:
        raise InputError(f"{path}: MuJoCo could not compile a batch of it: {exc}") from None
    index = [_replica_index(compiled_model, prefix, base, p)
             for prefix, p in zip(prefixes, params, strict=True)]  # fmt: skip
    return compiled_model, index


def _replica_index(model: mujoco.MjModel, prefix: str, base: Vehicle,
                   p: VehicleParams) -> ReplicaIndex:  # fmt: skip
    """The replica's addresses and handles (`qcar_mj.vehicle.plant.vehicle_handles`, the
    one derivation of the corner rows), checked to hold the parameters given."""
    obj = mujoco.mjtObj
    chassis = mujoco.mj_name2id(model, obj.mjOBJ_BODY, prefix + CHASSIS_BODY)
    inertia = model.body_inertia[chassis].tolist()
    if (float(model.body_mass[chassis]), inertia) != (p.m_s, [p.i_roll, p.i_pitch, p.i_yaw]):
        raise RuntimeError(f"batch model: replica {prefix} does not hold the sprung mass given")
    first, count = int(model.body_jntadr[chassis]), int(model.body_jntnum[chassis])
    chassis_qpos = tuple(int(model.jnt_qposadr[j]) for j in range(first, first + count))
    chassis_dof = tuple(int(model.jnt_dofadr[j]) for j in range(first, first + count))
    corners, bars = plant.vehicle_handles(model, base, p, prefix)
    for c, handle, corner in zip(base.corners, corners, p.corners, strict=True):
        wheel = mujoco.mj_name2id(model, obj.mjOBJ_JOINT, f"{prefix}wheel_{c.name}_z")
        if float(model.body_mass[model.jnt_bodyid[wheel]]) != corner.m_u:
            raise RuntimeError(f"batch model: replica {prefix} does not hold m_u given")
        for key, value in zip(CORNER_COEFFICIENTS, handle.coefficients, strict=True):
            if value != getattr(corner, key):
                raise RuntimeError(f"batch model: replica {prefix} does not hold {key} given")
        if [s[1] for s in handle.sprung] != list(c.sprung_coefs):
            raise RuntimeError(f"batch model: replica {prefix} corner {c.name} tendon differs")
    for bar in p.anti_roll_bars:
        numeric = mujoco.mj_name2id(model, obj.mjOBJ_NUMERIC, f"{prefix}anti_roll_{bar.axle}_k")
        if float(model.numeric_data[model.numeric_adr[numeric]]) != bar.k_N_m_per_rad:
            raise RuntimeError(f"batch model: replica {prefix} does not hold k_arb given")
    return ReplicaIndex(prefix, chassis_qpos, chassis_dof, corners, bars)

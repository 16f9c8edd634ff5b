"""The plant: eq. (1)'s forces and the delayed actuators as compiled MuJoCo callbacks.

One vehicle (or many replicas of it, the batch) is a set of tables derived once from the
compiled model (`vehicle_handles`, `plant_tables`): one row per corner, one per anti-roll
bar. `plant_forces` (numba) evaluates, at the time MuJoCo passes at every integrator
stage, the road under each corner (`qcar_mj.inputs.road_kernel`), each corner's force
laws (`qcar_mj.vehicle.laws`) and the bars, and adds them to ``qfrc_passive``; the
passive callback calls it. The control callback sets each corner's actuator ``ctrl`` to
the delayed command read from that corner's queue at the stage time
(`qcar_mj.inputs.delay_queue.applied_at_stage`). Evaluating them at the stage time (not
freezing them over a step) is what keeps RK4 fourth order.

Eq. (1) in generalised forces, per corner i with deflection d_i and rate d_i':
    chassis dofs += J_i (F_l - F_s - F_d)     (J_i: the tendon's lever arms 1, -x_i, y_i)
    wheel i      += F_s + F_d - F_t - F_b      (a unilateral tyre: - min(F_t + F_b, W_i))
and the actuator adds +u_i along the tendon. An anti-roll bar on axle A with torsional
stiffness k_arb (N m/rad) and track t adds the force -k_arb (d_left - d_right) / t²
along the tendon ``anti_roll_A`` whose length is d_left - d_right.

Two modes. ``MODE_TENDONS`` (a single run) reads each suspension's deflection and rate
from MuJoCo's tendons and MuJoCo's actuators apply the commands; ``MODE_WRAPS`` (the
batch, whose replicas have no tendons or motors) computes them from the joint state and
the tendon's coefficients and applies each actuator force alpha + beta (t - start) along
the same coefficients into ``qfrc_applied``.

Corner rows (``ci`` int64, ``cf`` float64; `CORNER_INT_WIDTH`, `CORNER_FLOAT_WIDTH`):

=============  ============================================================================
columns        content
=============  ============================================================================
ci 0 .. 4      tendon id, wheel qpos address, wheel dof address, road row, sprung dof count
ci 5 .. 7      the sprung dofs (chassis heave, pitch, roll addresses)
ci 8, 9, 10    replica, disturbance kind (`qcar_mj.vehicle.laws`), tendon wrap count
ci 11 .. 14    the wraps' qpos addresses, in the tendon's order (``MODE_WRAPS``)
ci 15 .. 18    the wraps' dof addresses, in dof order (``MODE_WRAPS``)
cf 0 .. 5      k_s1, k_n1, b_e, b_c, k_f, b_f (SI)
cf 6 .. 8      the sprung dofs' lever arms (1, -x, y)
cf 9 .. 11     the disturbance's three parameters
cf 12 .. 15    the wraps' coefficients in the tendon's order
cf 16 .. 19    the wraps' coefficients in dof order
cf 20          the static tyre load W (N) of a unilateral tyre, NaN for the linear tyre
=============  ============================================================================

Bar rows (``bi`` int64, ``bf`` float64): bi tendon, wrap count, four wrap dofs, replica,
four wrap qpos addresses; bf gain k_arb / t² (N/m), four wrap coefficients.

The contexts the callbacks read are blocks of int64 words (`PX_*` for the passive,
`CX_*` for the control callback), registered per ``mjData`` in the registry of
`qcar_mj.vehicle.cabi`.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import NamedTuple

import mujoco
import numba
import numpy as np
from numba import types

from qcar_mj import numba_cache  # noqa: F401  (numba's cache locator, before any @njit)
from qcar_mj.inputs.delay_kernel import DELAY_FLOAT_WIDTH, DELAY_INT_WIDTH, DelayTable
from qcar_mj.inputs.delay_queue import QueueState, applied_at_stage
from qcar_mj.inputs.road_kernel import ROAD_FLOAT_WIDTH, ROAD_INT_WIDTH, RoadTable, evaluate
from qcar_mj.vehicle import callbacks
from qcar_mj.vehicle.cabi import (
    F_CTRL,
    F_QFRC_APPLIED,
    F_QFRC_PASSIVE,
    F_QPOS,
    F_QVEL,
    F_TEN_LENGTH,
    F_TEN_VELOCITY,
    F_TIME,
    REGISTRY_FIELD_BASE,
    REGISTRY_MAX_OFFSET,
    REGISTRY_WORDS,
    CompiledUnavailableError,
    Context,
    address_of,
    array_address,
    as_pointer,
    registered,
    registry_address,
    slot_context,
)
from qcar_mj.vehicle.disturbance import Disturbance, NoDisturbance
from qcar_mj.vehicle.laws import (
    anti_roll_force_N,
    disturbance_force_N,
    suspension_force_N,
    wheel_force_N,
)
from qcar_mj.vehicle.params import CORNER_COEFFICIENTS, TYRE_UNILATERAL, VehicleParams

__all__ = [
    "MODE_TENDONS",
    "MODE_WRAPS",
    "BarHandle",
    "CornerHandle",
    "Plant",
    "PlantTables",
    "control_callback",
    "control_context",
    "passive_callback",
    "passive_context",
    "plant_forces",
    "plant_tables",
    "vehicle_handles",
]

# Corner rows (module docstring).
CI_TENDON, CI_WHEEL_Q, CI_WHEEL_V, CI_ROAD, CI_NSPRUNG, CI_DOF0 = 0, 1, 2, 3, 4, 5
CI_REPLICA, CI_DIST, CI_NWRAPS, CI_WRAP_Q0, CI_RATE_V0 = 8, 9, 10, 11, 15
CORNER_INT_WIDTH = 19
CF_K_S1, CF_K_N1, CF_B_E, CF_B_C, CF_K_F, CF_B_F, CF_COEF0, CF_DIST0 = 0, 1, 2, 3, 4, 5, 6, 9
CF_WRAP_C0, CF_RATE_C0, CF_LOAD = 12, 16, 20
CORNER_FLOAT_WIDTH = 21
# Bar rows (module docstring).
BI_TENDON, BI_NWRAPS, BI_DOF0, BI_REPLICA, BI_WRAP_Q0 = 0, 1, 2, 6, 7
BAR_INT_WIDTH = 11
BAR_FLOAT_WIDTH = 5
MAX_SPRUNG_DOFS = 3
MAX_WRAPS = 4
#: How the kernel gets each suspension's deflection and rate (module docstring).
MODE_TENDONS, MODE_WRAPS = 0, 1


class PlantTables(NamedTuple):
    """The rows `plant_forces` reads (module docstring): ``ci``, ``cf`` (K corners),
    ``bi``, ``bf`` (B bars), ``active`` (R,) int64 (1: the replica's forces applied, 0:
    parked, a diverged replica of a batch)."""

    ci: np.ndarray
    cf: np.ndarray
    bi: np.ndarray
    bf: np.ndarray
    active: np.ndarray


@dataclasses.dataclass(frozen=True)
class CornerHandle:
    """One corner of one vehicle (replica) in a compiled model.

    Attributes
    ----------
    tendon_id
        the suspension tendon (-1 where the model has none, a batch replica).
    wheel_qpos_adr, wheel_dof_adr
        the wheel's slide joint.
    sprung
        ((chassis dof address, lever arm), ...) in the tendon's order.
    coefficients
        k_s1, k_n1, b_e, b_c, k_f, b_f (SI), read from the model.
    static_load_N
        W of a unilateral tyre (N), NaN for the linear tyre.
    wraps
        the tendon's (qpos address, dof address, coefficient), in its order.
    replica, road, disturbance
        set per run (`dataclasses.replace`).
    """

    tendon_id: int
    wheel_qpos_adr: int
    wheel_dof_adr: int
    sprung: tuple[tuple[int, float], ...]
    coefficients: tuple[float, float, float, float, float, float]
    static_load_N: float
    wraps: tuple[tuple[int, int, float], ...]
    replica: int = 0
    road: int = 0
    disturbance: Disturbance = dataclasses.field(default_factory=NoDisturbance)


@dataclasses.dataclass(frozen=True)
class BarHandle:
    """One anti-roll bar: its tendon (-1 if none), gain k_arb / t² (N/m) and wraps
    ((dof, coefficient), ...) with their qpos addresses."""

    tendon_id: int
    gain_N_per_m: float
    wraps: tuple[tuple[int, float], ...]
    wrap_qpos: tuple[int, ...]
    replica: int = 0


def _id(model: mujoco.MjModel, kind: mujoco.mjtObj, name: str, required: bool = True) -> int:
    i = mujoco.mj_name2id(model, kind, name)
    if i < 0 and required:
        raise RuntimeError(f"plant: the model has no {kind.name} '{name}'")
    return i


def _tendon_wraps(vehicle_model: mujoco.MjModel, tendon: int) -> list[tuple[str, float]]:
    """(joint name, coefficient) of a tendon of the vehicle's own model, in its order."""
    adr, num = int(vehicle_model.tendon_adr[tendon]), int(vehicle_model.tendon_num[tendon])
    return [(vehicle_model.joint(int(vehicle_model.wrap_objid[w])).name,
             float(vehicle_model.wrap_prm[w])) for w in range(adr, adr + num)]  # fmt: skip


def vehicle_handles(
    model: mujoco.MjModel, vehicle, params: VehicleParams, prefix: str = ""
) -> tuple[tuple[CornerHandle, ...], tuple[BarHandle, ...]]:
    """The corners and bars of one vehicle in ``model``: derived once, read by every path.

    Parameters
    ----------
    model
        the model stepped: the vehicle's own (``prefix`` "") or a batch model
        holding it as a replica with names prefixed by ``prefix``.
    vehicle
        the `qcar_mj.vehicle.model.Vehicle` of the file (its tendons give the
        lever arms; a batch model has none).
    params
        the parameters stepped (the static tyre loads of a unilateral tyre).

    The force-law coefficients are read from ``model``'s ``<custom><numeric>`` data, so
    they are what the model holds.
    """
    obj = mujoco.mjtObj
    loads = (params.static_tyre_loads_N().tolist() if params.tyre == TYRE_UNILATERAL
             else [math.nan] * params.n_corners)  # fmt: skip

    def joint(name: str) -> tuple[int, int]:
        j = _id(model, obj.mjOBJ_JOINT, prefix + name)
        return int(model.jnt_qposadr[j]), int(model.jnt_dofadr[j])

    corners = []
    for c, load in zip(vehicle.corners, loads, strict=True):
        wraps = tuple((*joint(name), coef) for name, coef in _tendon_wraps(vehicle.model,
                                                                          c.tendon_id))
        wheel_q, wheel_v = joint(f"wheel_{c.name}_z")
        sprung = tuple((dof, coef) for _q, dof, coef in wraps if dof != wheel_v)
        coefficients = tuple(
            float(model.numeric_data[model.numeric_adr[_id(model, obj.mjOBJ_NUMERIC,
                                                           f"{prefix}{c.name}_{key}")]])
            for key in CORNER_COEFFICIENTS
        )  # fmt: skip
        tendon = _id(model, obj.mjOBJ_TENDON, f"{prefix}suspension_{c.name}", required=False)
        corners.append(CornerHandle(tendon, wheel_q, wheel_v, sprung, coefficients,  # type: ignore[arg-type]
                                    float(load), wraps))  # fmt: skip
    bars = []
    for bar in params.anti_roll_bars:
        track = params.corner(bar.left).y_m - params.corner(bar.right).y_m
        own = _id(vehicle.model, obj.mjOBJ_TENDON, f"anti_roll_{bar.axle}")
        pairs = [(*joint(name), coef) for name, coef in _tendon_wraps(vehicle.model, own)]
        tendon = _id(model, obj.mjOBJ_TENDON, f"{prefix}anti_roll_{bar.axle}", required=False)
        bars.append(BarHandle(tendon, bar.k_N_m_per_rad / (track * track),
                              tuple((dof, coef) for _q, dof, coef in pairs),
                              tuple(q for q, _d, _c in pairs)))  # fmt: skip
    return tuple(corners), tuple(bars)


def plant_tables(corners: Sequence[CornerHandle], bars: Sequence[BarHandle],
                 n_replicas: int) -> PlantTables:  # fmt: skip
    """The rows of `plant_forces` for these corners and bars (module docstring)."""
    ci = np.zeros((len(corners), CORNER_INT_WIDTH), dtype=np.int64)
    cf = np.zeros((len(corners), CORNER_FLOAT_WIDTH))
    for row, c in enumerate(corners):
        if len(c.sprung) > MAX_SPRUNG_DOFS or len(c.wraps) > MAX_WRAPS:
            raise CompiledUnavailableError(f"a corner with {len(c.wraps)} tendon wraps")
        kind, params = c.disturbance.row()
        ci[row, :CI_DOF0] = (c.tendon_id, c.wheel_qpos_adr, c.wheel_dof_adr, c.road, len(c.sprung))
        for j, (dof, coef) in enumerate(c.sprung):
            ci[row, CI_DOF0 + j] = dof
            cf[row, CF_COEF0 + j] = coef
        ci[row, CI_REPLICA] = c.replica
        ci[row, CI_DIST] = kind
        cf[row, CF_K_S1 : CF_K_S1 + 6] = c.coefficients
        cf[row, CF_DIST0 : CF_DIST0 + 3] = params
        cf[row, CF_LOAD] = c.static_load_N
        ci[row, CI_NWRAPS] = len(c.wraps)
        for j, (qadr, _dof, coef) in enumerate(c.wraps):
            ci[row, CI_WRAP_Q0 + j] = qadr
            cf[row, CF_WRAP_C0 + j] = coef
        for j, (_qadr, dof, coef) in enumerate(sorted(c.wraps, key=lambda w: w[1])):
            ci[row, CI_RATE_V0 + j] = dof
            cf[row, CF_RATE_C0 + j] = coef
    bi = np.zeros((len(bars), BAR_INT_WIDTH), dtype=np.int64)
    bf = np.zeros((len(bars), BAR_FLOAT_WIDTH))
    for row, b in enumerate(bars):
        if len(b.wraps) > MAX_WRAPS:
            raise CompiledUnavailableError(f"an anti-roll bar with {len(b.wraps)} wraps")
        bi[row, BI_TENDON], bi[row, BI_NWRAPS], bi[row, BI_REPLICA] = (
            b.tendon_id, len(b.wraps), b.replica,
        )  # fmt: skip
        bf[row, 0] = b.gain_N_per_m
        for j, (dof, coef) in enumerate(b.wraps):
            bi[row, BI_DOF0 + j] = dof
            bf[row, 1 + j] = coef
        for j, qadr in enumerate(b.wrap_qpos):
            bi[row, BI_WRAP_Q0 + j] = qadr
    return PlantTables(ci, cf, bi, bf, np.ones(n_replicas, dtype=np.int64))


# ----------------------------------------------------------------------------- the kernel


@numba.njit(cache=True)
def plant_forces(
    t: float,
    qpos: np.ndarray,
    qvel: np.ndarray,
    ten_length: np.ndarray,
    ten_velocity: np.ndarray,
    qfrc: np.ndarray,
    tables: PlantTables,
    roads: RoadTable,
    road_values: np.ndarray,
    mode: int,
    applied: np.ndarray,
    alpha: np.ndarray,
    beta: np.ndarray,
    start: float,
) -> None:
    """Add eq. (1)'s forces of every active corner and bar to ``qfrc`` (module docstring).

    ``road_values`` (R, 2) receives (z_r m, ż_r m/s) of every road row at ``t``. With
    `MODE_WRAPS` corner c's actuator force alpha[c] + beta[c] (t - start) (N) is written
    along the tendon's coefficients into ``applied`` (qfrc_applied).
    """
    ci, cf, bi, bf, active = tables
    for r in range(roads.ints.shape[0]):
        z, zd = evaluate(t, r, roads)
        road_values[r, 0] = z
        road_values[r, 1] = zd
    tau = t - start
    if mode == MODE_WRAPS:
        for c in range(ci.shape[0]):
            for j in range(ci[c, CI_NWRAPS]):
                applied[ci[c, CI_RATE_V0 + j]] = 0.0
    for c in range(ci.shape[0]):
        if active[ci[c, CI_REPLICA]] == 0:
            continue
        if mode == MODE_WRAPS:
            deflection = 0.0
            rate = 0.0
            for j in range(ci[c, CI_NWRAPS]):
                deflection += cf[c, CF_WRAP_C0 + j] * qpos[ci[c, CI_WRAP_Q0 + j]]
            for j in range(ci[c, CI_NWRAPS]):
                rate += cf[c, CF_RATE_C0 + j] * qvel[ci[c, CI_RATE_V0 + j]]
            u = alpha[c] + beta[c] * tau
            for j in range(ci[c, CI_NWRAPS]):
                applied[ci[c, CI_RATE_V0 + j]] += cf[c, CF_RATE_C0 + j] * u
        else:
            tendon = ci[c, CI_TENDON]
            deflection = ten_length[tendon]
            rate = ten_velocity[tendon]
        suspension = suspension_force_N(cf[c, CF_K_S1], cf[c, CF_K_N1], cf[c, CF_B_E],
                                        cf[c, CF_B_C], deflection, rate)  # fmt: skip
        sprung_force = -suspension
        kind = ci[c, CI_DIST]
        if kind != 0:
            sprung_force += disturbance_force_N(kind, cf[c, CF_DIST0], cf[c, CF_DIST0 + 1],
                                                cf[c, CF_DIST0 + 2], t, rate)  # fmt: skip
        for j in range(ci[c, CI_NSPRUNG]):
            qfrc[ci[c, CI_DOF0 + j]] += cf[c, CF_COEF0 + j] * sprung_force
        road = ci[c, CI_ROAD]
        wheel_q, wheel_v = ci[c, CI_WHEEL_Q], ci[c, CI_WHEEL_V]
        qfrc[wheel_v] += wheel_force_N(suspension, qpos[wheel_q], qvel[wheel_v],
                                       road_values[road, 0], road_values[road, 1],
                                       cf[c, CF_K_F], cf[c, CF_B_F], cf[c, CF_LOAD])  # fmt: skip
    for b in range(bi.shape[0]):
        if active[bi[b, BI_REPLICA]] == 0:
            continue
        if mode == MODE_WRAPS:
            length = 0.0
            for j in range(bi[b, BI_NWRAPS]):
                length += bf[b, 1 + j] * qpos[bi[b, BI_WRAP_Q0 + j]]
        else:
            length = ten_length[bi[b, BI_TENDON]]
        force = anti_roll_force_N(bf[b, 0], length)
        for j in range(bi[b, BI_NWRAPS]):
            qfrc[bi[b, BI_DOF0 + j]] += bf[b, 1 + j] * force


# ----------------------------------------------------------------------------- callbacks

# Passive context layout (int64 words).
(PX_NQ, PX_NV, PX_NTENDON, PX_CI, PX_NCORNERS, PX_CF, PX_RI, PX_NROADS, PX_RF, PX_HEAP,
 PX_HEAP_LEN, PX_ROAD_VALUES, PX_BI, PX_NBARS, PX_BF, PX_ACTIVE, PX_NREPLICAS, PX_MODE,
 PX_ALPHA, PX_BETA, PX_START) = range(21)  # fmt: skip
PASSIVE_CONTEXT_WORDS = 21


@numba.njit(cache=True, inline="always")
def _field(d, registry: np.ndarray, field: int, size: int) -> np.ndarray:
    words = numba.carray(d, (registry[REGISTRY_MAX_OFFSET] + 1,), np.int64)
    return numba.carray(as_pointer(words[registry[REGISTRY_FIELD_BASE + field]]), (size,),
                        np.float64)  # fmt: skip


@numba.njit(cache=True, inline="always")
def _time(d, registry: np.ndarray) -> float:
    offset = registry[REGISTRY_FIELD_BASE + F_TIME]
    return numba.carray(d, (offset + 1,), np.float64)[offset]


def _passive_callback(m, d):  # pragma: no cover - called by MuJoCo
    registry = numba.carray(as_pointer(registry_address()), (REGISTRY_WORDS,), np.int64)
    context_address = slot_context(registry, address_of(d), 1)
    if context_address == 0:
        return
    ctx = numba.carray(as_pointer(context_address), (PASSIVE_CONTEXT_WORDS,), np.int64)
    t = _time(d, registry)
    nq, nv, nt = ctx[PX_NQ], ctx[PX_NV], ctx[PX_NTENDON]
    qpos = _field(d, registry, F_QPOS, nq)
    qvel = _field(d, registry, F_QVEL, nv)
    qfrc = _field(d, registry, F_QFRC_PASSIVE, nv)
    applied = _field(d, registry, F_QFRC_APPLIED, nv)
    ten_length = _field(d, registry, F_TEN_LENGTH, nt)
    ten_velocity = _field(d, registry, F_TEN_VELOCITY, nt)
    nc, nr, nb = ctx[PX_NCORNERS], ctx[PX_NROADS], ctx[PX_NBARS]
    tables = PlantTables(
        numba.carray(as_pointer(ctx[PX_CI]), (nc, CORNER_INT_WIDTH), np.int64),
        numba.carray(as_pointer(ctx[PX_CF]), (nc, CORNER_FLOAT_WIDTH), np.float64),
        numba.carray(as_pointer(ctx[PX_BI]), (nb, BAR_INT_WIDTH), np.int64),
        numba.carray(as_pointer(ctx[PX_BF]), (nb, BAR_FLOAT_WIDTH), np.float64),
        numba.carray(as_pointer(ctx[PX_ACTIVE]), (ctx[PX_NREPLICAS],), np.int64),
    )
    roads = RoadTable(
        numba.carray(as_pointer(ctx[PX_RI]), (nr, ROAD_INT_WIDTH), np.int64),
        numba.carray(as_pointer(ctx[PX_RF]), (nr, ROAD_FLOAT_WIDTH), np.float64),
        numba.carray(as_pointer(ctx[PX_HEAP]), (ctx[PX_HEAP_LEN],), np.float64),
    )
    road_values = numba.carray(as_pointer(ctx[PX_ROAD_VALUES]), (max(1, nr), 2), np.float64)
    mode = ctx[PX_MODE]
    n_forces = nc if mode == MODE_WRAPS else 0
    alpha = numba.carray(as_pointer(ctx[PX_ALPHA]), (n_forces,), np.float64)
    beta = numba.carray(as_pointer(ctx[PX_BETA]), (n_forces,), np.float64)
    start = numba.carray(as_pointer(ctx[PX_START]), (1,), np.float64)[0] if mode else 0.0
    plant_forces(t, qpos, qvel, ten_length, ten_velocity, qfrc, tables, roads, road_values,
                 mode, applied, alpha, beta, start)  # fmt: skip



# Control context layout (int64 words): corner c's actuator actuator[c] applies queue c's
# command read through delay row c at the stage time.
(CX_N, CX_NU, CX_ACTUATOR, CX_DELAY_I, CX_DELAY_F, CX_DELAY_HEAP, CX_DELAY_HEAP_LEN,
 CX_NDELAYS, CX_START, CX_CAPACITY, CX_TIMES, CX_VALUES, CX_CUMULATIVE, CX_LENGTH,
 CX_PRUNE, CX_PRUNED, CX_HISTORY, CX_INITIAL, CX_ERROR) = range(19)  # fmt: skip
CONTROL_CONTEXT_WORDS = 19


def _control_callback(m, d):  # pragma: no cover - called by MuJoCo
    registry = numba.carray(as_pointer(registry_address()), (REGISTRY_WORDS,), np.int64)
    context_address = slot_context(registry, address_of(d), 2)
    if context_address == 0:
        return
    ctx = numba.carray(as_pointer(context_address), (CONTROL_CONTEXT_WORDS,), np.int64)
    t = _time(d, registry)
    ctrl = _field(d, registry, F_CTRL, ctx[CX_NU])
    n, nd, cap = ctx[CX_N], ctx[CX_NDELAYS], ctx[CX_CAPACITY]
    actuator = numba.carray(as_pointer(ctx[CX_ACTUATOR]), (n,), np.int64)
    delays = DelayTable(
        numba.carray(as_pointer(ctx[CX_DELAY_I]), (nd, DELAY_INT_WIDTH), np.int64),
        numba.carray(as_pointer(ctx[CX_DELAY_F]), (nd, DELAY_FLOAT_WIDTH), np.float64),
        numba.carray(as_pointer(ctx[CX_DELAY_HEAP]), (ctx[CX_DELAY_HEAP_LEN],), np.float64),
    )
    queues = QueueState(
        numba.carray(as_pointer(ctx[CX_TIMES]), (n, cap), np.float64),
        numba.carray(as_pointer(ctx[CX_VALUES]), (n, cap), np.float64),
        numba.carray(as_pointer(ctx[CX_CUMULATIVE]), (n, cap), np.float64),
        numba.carray(as_pointer(ctx[CX_LENGTH]), (n,), np.int64),
        numba.carray(as_pointer(ctx[CX_PRUNE]), (n,), np.int64),
        numba.carray(as_pointer(ctx[CX_PRUNED]), (n,), np.int64),
        numba.carray(as_pointer(ctx[CX_HISTORY]), (n,), np.float64),
        numba.carray(as_pointer(ctx[CX_INITIAL]), (n,), np.float64),
        numba.carray(as_pointer(ctx[CX_ERROR]), (1,), np.int64),
    )
    start = numba.carray(as_pointer(ctx[CX_START]), (1,), np.float64)[0]
    for c in range(n):
        ctrl[actuator[c]] = applied_at_stage(queues, c, t, start, c, delays)


#: The C signature of MuJoCo's callbacks: void (const mjModel*, mjData*).
_CALLBACK_SIGNATURE = types.void(types.voidptr, types.voidptr)


@functools.cache
def _compiled(function):
    """``function`` as a numba ``cfunc`` (kept alive here: MuJoCo holds its address)."""
    return numba.cfunc(_CALLBACK_SIGNATURE, nopython=True, cache=True)(function)


@functools.cache
def passive_callback() -> callbacks.CompiledCallback:
    """The compiled passive callback, for `qcar_mj.vehicle.callbacks.installed`.

    Compiled (or loaded from numba's cache) on first use, not at import: a numba
    ``cfunc`` is built when it is declared, 0.1-0.3 s from the cache and about 7 s the
    first time (measured with ``python -X importtime``), and a command that never steps
    a car should not pay it. The same function every call.
    """
    return callbacks.CompiledCallback(_compiled(_passive_callback).address, "qcar_mj passive")


@functools.cache
def control_callback() -> callbacks.CompiledCallback:
    """The compiled control callback (the delayed command of each corner at the stage
    time), built on first use as `passive_callback`."""
    return callbacks.CompiledCallback(_compiled(_control_callback).address, "qcar_mj control")


def __getattr__(name: str) -> callbacks.CompiledCallback:
    """``PASSIVE_CALLBACK`` and ``CONTROL_CALLBACK``: `passive_callback()` and
    `control_callback()`, built when first asked for."""
    if name == "PASSIVE_CALLBACK":
        return passive_callback()
    if name == "CONTROL_CALLBACK":
        return control_callback()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def passive_context(
    model: mujoco.MjModel,
    tables: PlantTables,
    roads: RoadTable,
    road_values: np.ndarray,
    forces: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> Context:
    """The passive context of ``tables`` and ``roads`` for ``model`` (it keeps them alive).

    Parameters
    ----------
    road_values
        (max(1, R), 2) float64, written with every road's value at each call.
    forces
        None to read MuJoCo's tendons (`MODE_TENDONS`); (alpha, beta, start) for
        `MODE_WRAPS`: per corner row, the actuator force alpha + beta (t - start[0]).
    """
    ci = tables.ci
    mode = MODE_TENDONS if forces is None else MODE_WRAPS
    dofs = [ci[:, CI_WHEEL_V], tables.bi[:, BI_DOF0 : BI_DOF0 + MAX_WRAPS].ravel()]
    if mode == MODE_WRAPS:
        dofs.append(ci[:, CI_RATE_V0 : CI_RATE_V0 + MAX_WRAPS].ravel())
        if model.ntendon or model.nu:
            raise ValueError("MODE_WRAPS is for a model without tendons and actuators")
    elif int(ci[:, CI_TENDON].max(initial=-1)) >= model.ntendon:
        raise ValueError("compiled tables name tendons the model does not have")
    if max(int(x.max(initial=-1)) for x in dofs) >= model.nv:
        raise ValueError("compiled tables name dofs the model does not have")
    if road_values.shape != (max(1, roads.ints.shape[0]), 2):
        raise ValueError("road_values must be (max(1, R), 2)")
    ctx = np.zeros(PASSIVE_CONTEXT_WORDS, dtype=np.int64)
    ctx[PX_NQ], ctx[PX_NV], ctx[PX_NTENDON] = model.nq, model.nv, model.ntendon
    ctx[PX_CI], ctx[PX_NCORNERS] = array_address(ci), ci.shape[0]
    ctx[PX_CF] = array_address(tables.cf)
    ctx[PX_RI], ctx[PX_NROADS] = array_address(roads.ints), roads.ints.shape[0]
    ctx[PX_RF] = array_address(roads.floats)
    ctx[PX_HEAP], ctx[PX_HEAP_LEN] = array_address(roads.heap), roads.heap.size
    ctx[PX_ROAD_VALUES] = array_address(road_values)
    ctx[PX_BI], ctx[PX_NBARS] = array_address(tables.bi), tables.bi.shape[0]
    ctx[PX_BF] = array_address(tables.bf)
    ctx[PX_ACTIVE], ctx[PX_NREPLICAS] = array_address(tables.active), tables.active.size
    ctx[PX_MODE] = mode
    if forces is not None:
        alpha, beta, start = forces
        if not (alpha.dtype == beta.dtype == start.dtype == np.float64
                and alpha.size == beta.size == ci.shape[0] and start.size == 1):  # fmt: skip
            raise ValueError("forces: float64 alpha and beta per corner row, one start time")
        ctx[PX_ALPHA], ctx[PX_BETA], ctx[PX_START] = (
            array_address(alpha), array_address(beta), array_address(start),
        )  # fmt: skip
    return Context(ctx, (tables, roads, road_values, forces))


def control_context(model: mujoco.MjModel, actuators: np.ndarray, delays: DelayTable,
                    queues: QueueState, start: np.ndarray) -> Context:  # fmt: skip
    """The control context: corner c's actuator ``actuators[c]`` applies queue c through
    delay row c, the step starting at ``start[0]`` (s)."""
    n = actuators.size
    if delays.ints.shape[0] < n or queues.times.shape[0] != n:
        raise ValueError("control context: one delay row and one queue per actuator")
    ctx = np.zeros(CONTROL_CONTEXT_WORDS, dtype=np.int64)
    ctx[CX_N], ctx[CX_NU], ctx[CX_NDELAYS] = n, model.nu, delays.ints.shape[0]
    ctx[CX_ACTUATOR] = array_address(actuators)
    ctx[CX_DELAY_I], ctx[CX_DELAY_F] = array_address(delays.ints), array_address(delays.floats)
    ctx[CX_DELAY_HEAP], ctx[CX_DELAY_HEAP_LEN] = array_address(delays.heap), delays.heap.size
    ctx[CX_START], ctx[CX_CAPACITY] = array_address(start), queues.times.shape[1]
    for word, array in ((CX_TIMES, queues.times), (CX_VALUES, queues.values),
                        (CX_CUMULATIVE, queues.cumulative), (CX_LENGTH, queues.length),
                        (CX_PRUNE, queues.prune_length), (CX_PRUNED, queues.pruned),
                        (CX_HISTORY, queues.history), (CX_INITIAL, queues.initial),
                        (CX_ERROR, queues.error)):  # fmt: skip
        ctx[word] = array_address(array)
    return Context(ctx, (actuators, delays, queues, start))


class Plant:
    """One vehicle's compiled callbacks for a single run (`MODE_TENDONS`).

    Parameters
    ----------
    vehicle
        the compiled `qcar_mj.vehicle.model.Vehicle`.
    roads
        the road table (`qcar_mj.inputs.road_kernel.road_rows`) and the road row
        of each corner.
    road_index
        (C,) the row of each corner's road.
    delays
        the delay table, row c the delay of corner c.
    queues
        the corners' queue state (shared with the driver, which pushes).
    disturbance
        F_l on the sprung mass at each corner.

    Attributes
    ----------
    start
        (1,) the start time (s) of the step being integrated, written by the
        driver and the stepper before each step and read by the control callback.
    road_values
        (max(1, R), 2) the roads' values at the latest callback.
    """

    def __init__(self, vehicle, roads: RoadTable, road_index: Sequence[int], delays: DelayTable,
                 queues: QueueState, disturbance: Disturbance) -> None:  # fmt: skip
        corners, bars = vehicle_handles(vehicle.model, vehicle, vehicle.params)
        corners = tuple(dataclasses.replace(c, road=int(r), disturbance=disturbance)
                        for c, r in zip(corners, road_index, strict=True))  # fmt: skip
        self.corners = corners
        self.tables = plant_tables(corners, bars, 1)
        self.roads = roads
        self.road_values = np.zeros((max(1, roads.ints.shape[0]), 2))
        self.start = np.zeros(1)
        self.actuators = np.array([c.actuator_id for c in vehicle.corners], dtype=np.int64)
        self.queues = queues
        self.passive = passive_context(vehicle.model, self.tables, roads, self.road_values)
        self.control = control_context(vehicle.model, self.actuators, delays, queues,
                                       self.start)  # fmt: skip

    @classmethod
    def for_vehicle(cls, vehicle, road=None, delay=None, disturbance: Disturbance | None = None,
                    commands_N: Sequence[float] | None = None, capacity: int = 16,
                    span_s: tuple[float, float] = (0.0, 0.0)) -> Plant:  # fmt: skip
        """A plant for ``vehicle`` alone, outside a run (e.g. to linearise the model or
        evaluate its forces): one road for every corner (flat by default), one delay
        profile for every corner (none by default), and, if given, one command per corner
        (N) pushed into the queues at t = 0 (s). ``span_s`` (s) is where an ISO 8608
        road's table is defined (NaN outside it; `qcar_mj.inputs.road_kernel.road_rows`)."""
        from qcar_mj.inputs.delay import NoDelay
        from qcar_mj.inputs.delay_kernel import delay_rows
        from qcar_mj.inputs.delay_queue import new_queue_state, queue_push
        from qcar_mj.inputs.road_kernel import road_rows
        from qcar_mj.inputs.roads import FlatRoad

        n = len(vehicle.corners)
        delay = delay if delay is not None else NoDelay()
        queues = new_queue_state([delay.max_delay_s + 1.0] * n, capacity)
        if commands_N is not None:
            for q, u in enumerate(commands_N):
                queue_push(queues, q, 0.0, float(u))
        roads = road_rows([road if road is not None else FlatRoad()], span_s)
        plant = cls(vehicle, roads.table, [0] * n, delay_rows([delay] * n).table, queues,
                    disturbance if disturbance is not None else NoDisturbance())  # fmt: skip
        plant._keep = roads  # a road written in Python stays alive with the plant
        return plant

    @contextmanager
    def installed(self, data: mujoco.MjData) -> Iterator[None]:
        """Register ``data`` and install the compiled callbacks for it."""
        with registered(data, passive=self.passive, control=self.control):
            with callbacks.installed(data, passive=passive_callback(),
                                     control=control_callback()):
                yield

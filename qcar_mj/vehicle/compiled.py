"""The plant's passive callback compiled with numba: eq. (1) without Python at every stage.

`qcar_mj.vehicle.plant.Plant.passive` is a Python function MuJoCo calls at every
integrator stage (four times per RK4 step); each call costs a few microseconds of Python
before any arithmetic. MuJoCo also accepts a compiled callback (a C function pointer:
shared/MUJOCO_RERUN_FACTS.md, "Compiled callbacks"), which it calls without the GIL. This
module provides one, `PASSIVE_CALLBACK`, for any number of vehicles and replicas:

- the force laws of `Plant.passive` (cubic spring, piecewise damper, tyre, disturbance,
  anti-roll bars) in `plant_forces`, a numba function over tables of corners (one row per
  corner of every vehicle or replica: `PlantTables`), with the roads of
  `qcar_mj.inputs.road_tables`. The operations are those of `Plant.passive` in the same
  order, so the forces are the same numbers (tests compare them bit for bit);
- a registry that maps each `mujoco.MjData` (its address) to its tables, so the one
  process-global callback serves every registered simulation, like the Python
  trampolines of `qcar_mj.vehicle.callbacks`. The compiled function finds the registry
  through a symbol given to LLVM's linker at import (`llvmlite.binding.add_symbol`), so
  the compiled code is cached on disk (numba ``cache=True``) and still finds this
  process's registry;
- the offsets of the `mjData` fields it reads (``time``, ``qpos``, ...). A compiled
  function sees only the raw struct, and offsets are version-specific. They are found at
  run time: ``time`` by scanning the struct for sentinel values written through the
  binding, the array pointers from their order in the ``mjData`` struct of the header
  that ships with MuJoCo (``mujoco/include/mujoco/mjdata.h``), and then **verified**:
  every pointer read through its offset must equal the binding's array address, and the
  time read through its offset the binding's ``d.time``. If anything disagrees,
  `CompiledUnavailableError` is raised (callers fall back to the Python callbacks or
  refuse) instead of stepping with wrong data.
"""

from __future__ import annotations

import ctypes
import dataclasses
import math
import re
import threading
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

import llvmlite.binding as llvm
import mujoco
import numba
import numpy as np
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

from qcar_mj.errors import CallbackConflictError
from qcar_mj.inputs.delay import STAGE_TIME_TOL_S
from qcar_mj.inputs.delay_arrays import DELAY_FLOAT_WIDTH, delay_value
from qcar_mj.inputs.road_tables import RoadTable, evaluate
from qcar_mj.vehicle import callbacks

__all__ = [
    "CONTROL_CALLBACK",
    "PASSIVE_CALLBACK",
    "CompiledPlant",
    "CompiledUnavailableError",
    "PlantTables",
    "corner_rows",
    "data_layout",
    "plant_forces",
    "registered",
]


class CompiledUnavailableError(RuntimeError):
    """The compiled callbacks cannot be used here (unverified mjData layout, full registry)."""


# ----------------------------------------------------------------------------- pointers


@intrinsic
def as_pointer(typingctx, address):
    """An integer address as a ``void*`` (for `numba.carray`)."""
    sig = types.voidptr(address)

    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], cgutils.voidptr_t)

    return sig, codegen


@intrinsic
def address_of(typingctx, pointer):
    """A ``void*`` as an integer address."""
    sig = types.int64(pointer)

    def codegen(context, builder, signature, args):
        return builder.ptrtoint(args[0], ir.IntType(64))

    return sig, codegen


#: Name of the registry symbol given to LLVM's linker; versioned with the layout below.
REGISTRY_SYMBOL = "qcar_mj_compiled_registry_v1"


@intrinsic
def registry_address(typingctx):
    """Address of this process's registry (an external symbol, resolved at load time)."""
    sig = types.int64()

    def codegen(context, builder, signature, args):
        module = builder.module
        try:
            gv = module.get_global(REGISTRY_SYMBOL)
        except KeyError:
            gv = ir.GlobalVariable(module, ir.IntType(64), name=REGISTRY_SYMBOL)
            gv.linkage = "external"
        return builder.ptrtoint(gv, ir.IntType(64))

    return sig, codegen


# Registry layout (int64 words): [0] number of slots in use (high-water mark), [1 .. ]
# the word offsets of the mjData fields (`FIELDS` order), then per slot
# (mjData address, passive context address, control context address, unused).
#: mjData fields the compiled callbacks read, in registry order.
FIELDS = ("time", "qpos", "qvel", "qacc", "ctrl", "qfrc_passive", "ten_length", "ten_velocity",
          "qfrc_applied")
(F_TIME, F_QPOS, F_QVEL, F_QACC, F_CTRL, F_QFRC_PASSIVE, F_TEN_LENGTH, F_TEN_VELOCITY,
 F_QFRC_APPLIED) = range(9)  # fmt: skip
REGISTRY_FIELD_BASE = 1
#: Registry word holding the largest field offset (how far the struct is read).
REGISTRY_MAX_OFFSET = REGISTRY_FIELD_BASE + len(FIELDS)
REGISTRY_SLOT_BASE = 16
REGISTRY_SLOT_WORDS = 4
#: At most this many MjData registered at once (simulations stepping in one process).
REGISTRY_SLOTS = 64
REGISTRY_WORDS = REGISTRY_SLOT_BASE + REGISTRY_SLOT_WORDS * REGISTRY_SLOTS

_registry = (ctypes.c_int64 * REGISTRY_WORDS)()
llvm.add_symbol(REGISTRY_SYMBOL, ctypes.addressof(_registry))
_registry_view = np.ctypeslib.as_array(_registry)
_registry_lock = threading.Lock()


# ----------------------------------------------------------------------------- MuJoCo's C API


def _libmujoco() -> ctypes.CDLL:
    """The MuJoCo library the Python binding uses (the one next to it in the wheel)."""
    folder = Path(mujoco.__file__).parent
    candidates = sorted(folder.glob("libmujoco.so*")) + sorted(folder.glob("libmujoco*.dylib"))
    if not candidates:
        raise CompiledUnavailableError(f"no libmujoco next to {folder}")
    return ctypes.CDLL(str(candidates[0]))


_lib = _libmujoco()
_MJ_FUNCTIONS = {
    "mj_step": types.void(types.voidptr, types.voidptr),
    "mj_forward": types.void(types.voidptr, types.voidptr),
    "mj_RungeKutta": types.void(types.voidptr, types.voidptr, types.intc),
    "mj_Euler": types.void(types.voidptr, types.voidptr),
    "mj_implicit": types.void(types.voidptr, types.voidptr),
    "mj_solveM": types.void(types.voidptr, types.voidptr, types.voidptr, types.voidptr,
                            types.intc),
}  # fmt: skip
for _name in _MJ_FUNCTIONS:
    llvm.add_symbol(f"qcar_mj_{_name}", ctypes.cast(getattr(_lib, _name), ctypes.c_void_p).value)
#: MuJoCo's C functions, callable from numba code (linker symbols: cacheable).
mj_step = types.ExternalFunction("qcar_mj_mj_step", _MJ_FUNCTIONS["mj_step"])
mj_forward = types.ExternalFunction("qcar_mj_mj_forward", _MJ_FUNCTIONS["mj_forward"])
mj_RungeKutta = types.ExternalFunction("qcar_mj_mj_RungeKutta", _MJ_FUNCTIONS["mj_RungeKutta"])
mj_Euler = types.ExternalFunction("qcar_mj_mj_Euler", _MJ_FUNCTIONS["mj_Euler"])
mj_implicit = types.ExternalFunction("qcar_mj_mj_implicit", _MJ_FUNCTIONS["mj_implicit"])
mj_solveM = types.ExternalFunction("qcar_mj_mj_solveM", _MJ_FUNCTIONS["mj_solveM"])


# ----------------------------------------------------------------------------- layout

#: Sentinels written to ``d.time`` to find its offset (two, so a chance match is ruled out).
_TIME_SENTINELS = (12345.678901234567, -98765.4321012345)
_PAGE_BYTES = 4096
#: The struct is scanned page by page, never beyond this (bytes): far more than
#: sizeof(mjData) needs to reach ``time`` (about 160 KB in MuJoCo 4.0.1).
_MAX_SCAN_BYTES = 1 << 22


@dataclasses.dataclass(frozen=True)
class DataLayout:
    """Word offsets (8-byte units from the start of mjData) of `FIELDS`."""

    offsets: tuple[int, ...]

    def verify(self, data: mujoco.MjData) -> None:
        """Read every field through its offset and compare with the binding.

        Raises:
            CompiledUnavailableError: a pointer or the time does not match.
        """
        base = data._address
        words = (ctypes.c_int64 * (max(self.offsets) + 1)).from_address(base)
        for name, offset in zip(FIELDS, self.offsets, strict=True):
            if name == "time":
                saved = data.time
                try:
                    for sentinel in _TIME_SENTINELS:
                        data.time = sentinel
                        read = ctypes.c_double.from_address(base + 8 * offset).value
                        if read != sentinel:
                            raise CompiledUnavailableError(
                                f"mjData layout: 'time' read through word {offset} is {read!r},"
                                f" the binding says {sentinel!r}"
                            )
                finally:
                    data.time = saved
                continue
            array = getattr(data, name)
            if array.size and words[offset] != array.ctypes.data:
                raise CompiledUnavailableError(
                    f"mjData layout: '{name}' read through word {offset} points to "
                    f"{words[offset]:#x}, the binding's array is at {array.ctypes.data:#x}"
                )


def _header_pointer_order() -> list[tuple[str, int]]:
    """(name, words) of the mjData fields from ``time`` on, from MuJoCo's own header."""
    header = Path(mujoco.__file__).parent / "include" / "mujoco" / "mjdata.h"
    try:
        text = header.read_text(encoding="utf-8")
    except OSError as exc:
        raise CompiledUnavailableError(f"mjData layout: cannot read {header}: {exc}") from None
    start = text.find("struct mjData_")
    end = text.find("};", start)
    body = re.sub(r"//[^\n]*", "", text[start:end])
    time_at = re.search(r"\bmjtNum\s+time\s*;", body)
    if start < 0 or time_at is None:
        raise CompiledUnavailableError(f"mjData layout: no 'mjtNum time;' in {header}")
    fields = []
    for match in re.finditer(r"([A-Za-z_][\w]*\s*\**)\s+([A-Za-z_]\w*)\s*(\[(\d+)\])?\s*;",
                             body[time_at.start():]):  # fmt: skip
        kind, name, count = match.group(1), match.group(2), match.group(4)
        if "*" not in kind and kind.strip() not in ("mjtNum", "double"):
            break  # the fields after time are 8-byte numbers, then pointers only
        fields.append((name, int(count) if count else 1))
    return fields


def _find_time_offset(data: mujoco.MjData) -> int:
    """The word offset of ``time``: where the first sentinel shows, confirmed by the second.

    The struct is scanned whole page by whole page from its start (a page holding part of
    the struct is mapped), stopping at the first page with a hit: ``time`` lies inside the
    struct, so the scan never reads memory it may not.
    """
    base = data._address
    first, second = _TIME_SENTINELS
    saved = data.time
    try:
        data.time = first
        address, hits = base, []
        while not hits and address - base < _MAX_SCAN_BYTES:
            page_end = (address // _PAGE_BYTES + 1) * _PAGE_BYTES
            chunk = np.ctypeslib.as_array(
                (ctypes.c_double * ((page_end - address) // 8)).from_address(address)
            )
            hits = [(address - base) // 8 + int(i) for i in np.flatnonzero(chunk == first)]
            address = page_end
        data.time = second
        confirmed = [w for w in hits if ctypes.c_double.from_address(base + 8 * w).value == second]
    finally:
        data.time = saved
    if len(confirmed) != 1:
        raise CompiledUnavailableError(f"mjData layout: 'time' found at words {confirmed}")
    return confirmed[0]


_layout: DataLayout | None = None
_timestep_offset: int | None = None


def timestep_offset(model: mujoco.MjModel) -> int:
    """The word offset of ``opt.timestep`` in mjModel, found by sentinels and verified.

    Raises:
        CompiledUnavailableError: not found, or it does not read back as the binding's.
    """
    global _timestep_offset
    base = model._address
    saved = model.opt.timestep
    first, second = _TIME_SENTINELS
    try:
        if _timestep_offset is None:
            model.opt.timestep = first
            address, hits = base, []
            while not hits and address - base < _MAX_SCAN_BYTES:
                page_end = (address // _PAGE_BYTES + 1) * _PAGE_BYTES
                chunk = np.ctypeslib.as_array(
                    (ctypes.c_double * ((page_end - address) // 8)).from_address(address)
                )
                hits = [(address - base) // 8 + int(i) for i in np.flatnonzero(chunk == first)]
                address = page_end
            model.opt.timestep = second
            found = [w for w in hits
                     if ctypes.c_double.from_address(base + 8 * w).value == second]  # fmt: skip
            if len(found) != 1:
                raise CompiledUnavailableError(f"mjModel layout: opt.timestep at words {found}")
            _timestep_offset = found[0]
        for sentinel in _TIME_SENTINELS:
            model.opt.timestep = sentinel
            read = ctypes.c_double.from_address(base + 8 * _timestep_offset).value
            if read != sentinel:
                raise CompiledUnavailableError(
                    f"mjModel layout: opt.timestep read through word {_timestep_offset} is "
                    f"{read!r}, the binding says {sentinel!r}"
                )
    finally:
        model.opt.timestep = saved
    return _timestep_offset


def data_layout(data: mujoco.MjData) -> DataLayout:
    """The verified offsets of `FIELDS` (found once per process, verified for ``data``).

    Raises:
        CompiledUnavailableError: the layout could not be found or does not verify.
    """
    global _layout
    if _layout is None:
        time_offset = _find_time_offset(data)
        offsets = {}
        word = time_offset
        for name, count in _header_pointer_order():
            offsets[name] = word
            word += count
        missing = [f for f in FIELDS if f not in offsets]
        if missing:
            raise CompiledUnavailableError(f"mjData layout: no field '{missing[0]}' in the header")
        layout = DataLayout(tuple(offsets[f] for f in FIELDS))
        layout.verify(data)
        _layout = layout
        with _registry_lock:
            for i, offset in enumerate(layout.offsets):
                _registry_view[REGISTRY_FIELD_BASE + i] = offset
            _registry_view[REGISTRY_MAX_OFFSET] = max(layout.offsets)
    else:
        _layout.verify(data)
    return _layout


# ----------------------------------------------------------------------------- tables

# Corner rows (int64).
CI_TENDON, CI_WHEEL_Q, CI_WHEEL_V, CI_ROAD, CI_NSPRUNG, CI_DOF0 = 0, 1, 2, 3, 4, 5
CI_REPLICA, CI_DIST, CI_NWRAPS, CI_WRAP_Q0, CI_RATE_V0 = 8, 9, 10, 11, 15
CORNER_INT_WIDTH = 19
# Corner rows (float64): k_s1, k_n1, b_e, b_c, k_f, b_f, three sprung coefficients, three
# disturbance parameters, the tendon's coefficients in its own order (for the length) and
# in dof order (for the rate and the actuator's moment).
CF_K_S1, CF_K_N1, CF_B_E, CF_B_C, CF_K_F, CF_B_F, CF_COEF0, CF_DIST0 = 0, 1, 2, 3, 4, 5, 6, 9
CF_WRAP_C0, CF_RATE_C0 = 12, 16
CORNER_FLOAT_WIDTH = 20
#: Disturbance kinds: none, sinusoidal (A, f, phase), Coulomb (F_c, v_s).
DIST_NONE, DIST_SINUSOIDAL, DIST_COULOMB = 0, 1, 2
# Anti-roll bar rows: tendon, number of wraps, four wrap dofs, replica, four wrap qpos
# addresses / gain, four coefficients.
BI_TENDON, BI_NWRAPS, BI_DOF0, BI_REPLICA, BI_WRAP_Q0 = 0, 1, 2, 6, 7
BAR_INT_WIDTH = 11
BAR_FLOAT_WIDTH = 5
MAX_SPRUNG_DOFS = 3
MAX_WRAPS = 4
#: How the kernel gets each suspension's deflection and rate: from MuJoCo's tendons
#: (``ten_length``, ``ten_velocity``), or from the tendons' coefficients and the joint
#: state, for a model without tendons (the batch), which then also applies each
#: actuator's force alpha + beta (t - start) along the same coefficients (into
#: ``qfrc_applied``) in place of MuJoCo's actuators.
MODE_TENDONS, MODE_WRAPS = 0, 1


@dataclasses.dataclass(frozen=True, eq=False)
class PlantTables:
    """Everything `plant_forces` needs, as arrays (module docstring).

    Attributes:
        corner_ints, corner_floats: (K, `CORNER_INT_WIDTH`) and (K, `CORNER_FLOAT_WIDTH`),
            one row per corner of every vehicle (replica), in stepping order.
        roads: the distinct roads, `RoadTable` rows.
        bar_ints, bar_floats: (B, ...) anti-roll bars.
        active: (R,) int64, 1 for a replica whose forces are applied, 0 for one parked
            (a diverged replica of a batch).
    """

    corner_ints: np.ndarray
    corner_floats: np.ndarray
    roads: RoadTable
    bar_ints: np.ndarray
    bar_floats: np.ndarray
    active: np.ndarray
    scratch: np.ndarray = dataclasses.field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "scratch", np.zeros((max(1, len(self.roads)), 2)))


def disturbance_row(disturbance: object) -> tuple[int, tuple[float, ...]]:
    """(kind, parameters) of a disturbance (`qcar_mj.vehicle.forces`).

    Raises:
        CompiledUnavailableError: a disturbance type without a compiled form.
    """
    from qcar_mj.vehicle.forces import CoulombFriction, NoDisturbance, SinusoidalDisturbance

    if isinstance(disturbance, NoDisturbance):
        return DIST_NONE, ()
    if isinstance(disturbance, SinusoidalDisturbance):
        return DIST_SINUSOIDAL, (
            disturbance.amplitude_N, disturbance.frequency_hz, disturbance.phase_rad,
        )  # fmt: skip
    if isinstance(disturbance, CoulombFriction):
        return DIST_COULOMB, (disturbance.force_N, disturbance.smoothing_velocity_m_per_s)
    raise CompiledUnavailableError(f"disturbance {disturbance!r} has no compiled form")


@dataclasses.dataclass(frozen=True)
class CornerHandle:
    """One corner of one vehicle (replica) in a compiled model, for `corner_rows`.

    ``wraps`` are the suspension tendon's (qpos address, dof address, coefficient), in
    the tendon's order (needed only where the model has no tendons, `MODE_WRAPS`).
    """

    replica: int
    tendon_id: int
    wheel_qpos_adr: int
    wheel_dof_adr: int
    sprung: tuple[tuple[int, float], ...]
    coefficients: tuple[float, float, float, float, float, float]  # k_s1 .. b_f
    road: int
    disturbance: object
    wraps: tuple[tuple[int, int, float], ...] = ()


@dataclasses.dataclass(frozen=True)
class BarHandle:
    """One anti-roll bar: its tendon, its gain k_arb / track² (N/m) and its wraps
    ((dof, coefficient), ...); ``wrap_qpos`` their qpos addresses (`MODE_WRAPS`)."""

    replica: int
    tendon_id: int
    gain: float
    wraps: tuple[tuple[int, float], ...]
    wrap_qpos: tuple[int, ...] = ()


def corner_rows(
    corners: Sequence[CornerHandle],
    bars: Sequence[BarHandle],
    roads: RoadTable,
    n_replicas: int,
) -> PlantTables:
    """The tables of `plant_forces` for these corners, bars and roads."""
    ci = np.zeros((len(corners), CORNER_INT_WIDTH), dtype=np.int64)
    cf = np.zeros((len(corners), CORNER_FLOAT_WIDTH))
    for row, c in enumerate(corners):
        if len(c.sprung) > MAX_SPRUNG_DOFS or len(c.wraps) > MAX_WRAPS:
            raise CompiledUnavailableError(f"a corner with {len(c.wraps)} tendon wraps")
        kind, params = disturbance_row(c.disturbance)
        ci[row, :CI_DOF0] = (c.tendon_id, c.wheel_qpos_adr, c.wheel_dof_adr, c.road, len(c.sprung))
        for j, (dof, coef) in enumerate(c.sprung):
            ci[row, CI_DOF0 + j] = dof
            cf[row, CF_COEF0 + j] = coef
        ci[row, CI_REPLICA] = c.replica
        ci[row, CI_DIST] = kind
        cf[row, CF_K_S1 : CF_K_S1 + 6] = c.coefficients
        cf[row, CF_DIST0 : CF_DIST0 + len(params)] = params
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
        bf[row, 0] = b.gain
        for j, (dof, coef) in enumerate(b.wraps):
            bi[row, BI_DOF0 + j] = dof
            bf[row, 1 + j] = coef
        for j, qadr in enumerate(b.wrap_qpos):
            bi[row, BI_WRAP_Q0 + j] = qadr
    return PlantTables(ci, cf, roads, bi, bf, np.ones(n_replicas, dtype=np.int64))


# ----------------------------------------------------------------------------- the kernel


@numba.njit(cache=True)
def plant_forces(
    t: float,
    qpos: np.ndarray,
    qvel: np.ndarray,
    ten_length: np.ndarray,
    ten_velocity: np.ndarray,
    qfrc: np.ndarray,
    ci: np.ndarray,
    cf: np.ndarray,
    road_ints: np.ndarray,
    road_floats: np.ndarray,
    heap: np.ndarray,
    scratch: np.ndarray,
    bi: np.ndarray,
    bf: np.ndarray,
    active: np.ndarray,
    mode: int,
    applied: np.ndarray,
    alpha: np.ndarray,
    beta: np.ndarray,
    start: float,
) -> None:
    """Add eq. (1)'s forces of every active corner and bar to ``qfrc`` (`Plant.passive`).

    With `MODE_WRAPS` the deflections and rates come from the joint state through the
    tendons' coefficients, and corner c's actuator force alpha[c] + beta[c] (t - start)
    is written along them into ``applied`` (qfrc_applied, which MuJoCo adds where it
    would add the actuators' force).
    """
    for r in range(road_ints.shape[0]):
        z, zd = evaluate(t, road_ints[r, 0], road_ints[r, 1], road_ints[r, 2],
                         road_floats[r], heap)  # fmt: skip
        scratch[r, 0] = z
        scratch[r, 1] = zd
    if mode == MODE_WRAPS:
        for c in range(ci.shape[0]):
            for j in range(ci[c, CI_NWRAPS]):
                applied[ci[c, CI_RATE_V0 + j]] = 0.0
        tau = t - start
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
        damping = cf[c, CF_B_E] if rate > 0.0 else cf[c, CF_B_C]
        suspension = (
            cf[c, CF_K_S1] * deflection
            + cf[c, CF_K_N1] * deflection * deflection * deflection
            + damping * rate
        )
        sprung_force = -suspension
        kind = ci[c, CI_DIST]
        if kind == DIST_SINUSOIDAL:
            sprung_force += cf[c, CF_DIST0] * math.sin(
                2.0 * math.pi * cf[c, CF_DIST0 + 1] * t + cf[c, CF_DIST0 + 2]
            )
        elif kind == DIST_COULOMB:
            sprung_force += -cf[c, CF_DIST0] * math.tanh(rate / cf[c, CF_DIST0 + 1])
        for j in range(ci[c, CI_NSPRUNG]):
            dof = ci[c, CI_DOF0 + j]
            qfrc[dof] += cf[c, CF_COEF0 + j] * sprung_force
        road = ci[c, CI_ROAD]
        wheel_q, wheel_v = ci[c, CI_WHEEL_Q], ci[c, CI_WHEEL_V]
        qfrc[wheel_v] += (
            suspension
            - cf[c, CF_K_F] * (qpos[wheel_q] - scratch[road, 0])
            - cf[c, CF_B_F] * (qvel[wheel_v] - scratch[road, 1])
        )
    for b in range(bi.shape[0]):
        if active[bi[b, BI_REPLICA]] == 0:
            continue
        if mode == MODE_WRAPS:
            length = 0.0
            for j in range(bi[b, BI_NWRAPS]):
                length += bf[b, 1 + j] * qpos[bi[b, BI_WRAP_Q0 + j]]
        else:
            length = ten_length[bi[b, BI_TENDON]]
        force = -bf[b, 0] * length
        for j in range(bi[b, BI_NWRAPS]):
            dof = bi[b, BI_DOF0 + j]
            qfrc[dof] += bf[b, 1 + j] * force


# Passive context layout (int64 words).
(PX_NQ, PX_NV, PX_NTENDON, PX_CI, PX_NCORNERS, PX_CF, PX_RI, PX_NROADS, PX_RF, PX_HEAP,
 PX_HEAP_LEN, PX_SCRATCH, PX_BI, PX_NBARS, PX_BF, PX_ACTIVE, PX_NREPLICAS, PX_MODE,
 PX_ALPHA, PX_BETA, PX_START) = range(21)  # fmt: skip
PASSIVE_CONTEXT_WORDS = 21


@numba.njit(cache=True)
def _slot_context(registry: np.ndarray, data_address: int, which: int) -> int:
    for i in range(registry[0]):
        slot = REGISTRY_SLOT_BASE + REGISTRY_SLOT_WORDS * i
        if registry[slot] == data_address:
            return registry[slot + which]
    return 0


@numba.cfunc(types.void(types.voidptr, types.voidptr), nopython=True, cache=True)
def _passive_callback(m, d):  # pragma: no cover - called by MuJoCo
    registry = numba.carray(as_pointer(registry_address()), (REGISTRY_WORDS,), np.int64)
    context_address = _slot_context(registry, address_of(d), 1)
    if context_address == 0:
        return
    ctx = numba.carray(as_pointer(context_address), (PASSIVE_CONTEXT_WORDS,), np.int64)
    base = REGISTRY_FIELD_BASE
    words = numba.carray(d, (registry[REGISTRY_MAX_OFFSET] + 1,), np.int64)
    numbers = numba.carray(d, (registry[base + F_TIME] + 1,), np.float64)
    t = numbers[registry[base + F_TIME]]
    nq, nv, nt = ctx[PX_NQ], ctx[PX_NV], ctx[PX_NTENDON]
    qpos = numba.carray(as_pointer(words[registry[base + F_QPOS]]), (nq,), np.float64)
    qvel = numba.carray(as_pointer(words[registry[base + F_QVEL]]), (nv,), np.float64)
    qfrc = numba.carray(as_pointer(words[registry[base + F_QFRC_PASSIVE]]), (nv,), np.float64)
    applied = numba.carray(as_pointer(words[registry[base + F_QFRC_APPLIED]]), (nv,),
                           np.float64)  # fmt: skip
    ten_length = numba.carray(as_pointer(words[registry[base + F_TEN_LENGTH]]), (nt,), np.float64)
    ten_velocity = numba.carray(as_pointer(words[registry[base + F_TEN_VELOCITY]]), (nt,),
                                np.float64)  # fmt: skip
    nc, nr, nb = ctx[PX_NCORNERS], ctx[PX_NROADS], ctx[PX_NBARS]
    ci = numba.carray(as_pointer(ctx[PX_CI]), (nc, CORNER_INT_WIDTH), np.int64)
    cf = numba.carray(as_pointer(ctx[PX_CF]), (nc, CORNER_FLOAT_WIDTH), np.float64)
    ri = numba.carray(as_pointer(ctx[PX_RI]), (nr, 3), np.int64)
    rf = numba.carray(as_pointer(ctx[PX_RF]), (nr, 9), np.float64)
    heap = numba.carray(as_pointer(ctx[PX_HEAP]), (ctx[PX_HEAP_LEN],), np.float64)
    scratch = numba.carray(as_pointer(ctx[PX_SCRATCH]), (max(1, nr), 2), np.float64)
    bi = numba.carray(as_pointer(ctx[PX_BI]), (nb, BAR_INT_WIDTH), np.int64)
    bf = numba.carray(as_pointer(ctx[PX_BF]), (nb, BAR_FLOAT_WIDTH), np.float64)
    active = numba.carray(as_pointer(ctx[PX_ACTIVE]), (ctx[PX_NREPLICAS],), np.int64)
    mode = ctx[PX_MODE]
    n_forces = nc if mode == MODE_WRAPS else 0
    alpha = numba.carray(as_pointer(ctx[PX_ALPHA]), (n_forces,), np.float64)
    beta = numba.carray(as_pointer(ctx[PX_BETA]), (n_forces,), np.float64)
    start = numba.carray(as_pointer(ctx[PX_START]), (1,), np.float64)[0] if mode else 0.0
    plant_forces(t, qpos, qvel, ten_length, ten_velocity, qfrc, ci, cf, ri, rf, heap, scratch,
                 bi, bf, active, mode, applied, alpha, beta, start)  # fmt: skip


#: The compiled passive callback, for `qcar_mj.vehicle.callbacks.installed`.
PASSIVE_CALLBACK = callbacks.CompiledCallback(_passive_callback.address, "qcar_mj passive")


# Control context layout (int64 words): per corner c the actuator actuator[c] applies the
# command of queue c read through delay row c (`qcar_mj.inputs.delay_arrays`) at the
# stage time, as `DelayedActuator.applied_at_stage` reads it.
(CX_N, CX_ACTUATOR, CX_DELAY_I, CX_DELAY_F, CX_DELAY_HEAP, CX_DELAY_HEAP_LEN, CX_TIMES,
 CX_VALUES, CX_CAPACITY, CX_COUNT, CX_START, CX_NU, CX_NDELAYS) = range(13)  # fmt: skip
CONTROL_CONTEXT_WORDS = 13


@numba.njit(cache=True)
def applied_at_stage(t: float, start: float, kind: int, offset: int, count: int,
                     p: np.ndarray, heap: np.ndarray, times: np.ndarray, n: int,
                     values: np.ndarray) -> float:  # fmt: skip
    """`DelayedActuator.applied_at_stage` on arrays (initial command 0, no pruning)."""
    tol = STAGE_TIME_TOL_S
    if -tol <= t - start <= tol:
        stage = t + tol
        read = stage - delay_value(stage, kind, offset, count, p, heap, False)
        lo, hi = 0, n
        while lo < hi:  # bisect_right
            mid = (lo + hi) // 2
            if read < times[mid]:
                hi = mid
            else:
                lo = mid + 1
    else:
        stage = t - tol
        read = stage - delay_value(stage, kind, offset, count, p, heap, True)
        lo, hi = 0, n
        while lo < hi:  # bisect_left
            mid = (lo + hi) // 2
            if times[mid] < read:
                lo = mid + 1
            else:
                hi = mid
    return values[lo - 1] if lo else 0.0


@numba.cfunc(types.void(types.voidptr, types.voidptr), nopython=True, cache=True)
def _control_callback(m, d):  # pragma: no cover - called by MuJoCo
    registry = numba.carray(as_pointer(registry_address()), (REGISTRY_WORDS,), np.int64)
    context_address = _slot_context(registry, address_of(d), 2)
    if context_address == 0:
        return
    ctx = numba.carray(as_pointer(context_address), (CONTROL_CONTEXT_WORDS,), np.int64)
    base = REGISTRY_FIELD_BASE
    words = numba.carray(d, (registry[REGISTRY_MAX_OFFSET] + 1,), np.int64)
    numbers = numba.carray(d, (registry[base + F_TIME] + 1,), np.float64)
    t = numbers[registry[base + F_TIME]]
    ctrl = numba.carray(as_pointer(words[registry[base + F_CTRL]]), (ctx[CX_NU],), np.float64)
    n = ctx[CX_N]
    nd = ctx[CX_NDELAYS]
    actuator = numba.carray(as_pointer(ctx[CX_ACTUATOR]), (n,), np.int64)
    di = numba.carray(as_pointer(ctx[CX_DELAY_I]), (nd, 3), np.int64)
    df = numba.carray(as_pointer(ctx[CX_DELAY_F]), (nd, DELAY_FLOAT_WIDTH), np.float64)
    heap = numba.carray(as_pointer(ctx[CX_DELAY_HEAP]), (ctx[CX_DELAY_HEAP_LEN],), np.float64)
    capacity = ctx[CX_CAPACITY]
    times = numba.carray(as_pointer(ctx[CX_TIMES]), (capacity,), np.float64)
    values = numba.carray(as_pointer(ctx[CX_VALUES]), (n, capacity), np.float64)
    pushed = numba.carray(as_pointer(ctx[CX_COUNT]), (1,), np.int64)[0]
    start = numba.carray(as_pointer(ctx[CX_START]), (1,), np.float64)[0]
    for c in range(n):
        ctrl[actuator[c]] = applied_at_stage(t, start, di[c, 0], di[c, 1], di[c, 2], df[c],
                                             heap, times, pushed, values[c])  # fmt: skip


#: The compiled control callback (the delayed command of each corner at the stage time).
CONTROL_CALLBACK = callbacks.CompiledCallback(_control_callback.address, "qcar_mj control")


def _address(array: np.ndarray) -> int:
    if not (array.flags.c_contiguous and array.flags.aligned):
        raise ValueError("compiled tables must be C-contiguous and aligned")
    return array.ctypes.data


@dataclasses.dataclass(frozen=True, eq=False)
class Context:
    """The block of addresses a compiled callback reads (``words``), and the arrays those
    addresses point into, kept alive with it (``keep``)."""

    words: np.ndarray
    keep: tuple


def passive_context(
    model: mujoco.MjModel,
    tables: PlantTables,
    forces: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> Context:
    """The passive context of ``tables`` for ``model`` (it keeps the tables alive).

    Args:
        forces: None to read MuJoCo's tendons (`MODE_TENDONS`); (alpha, beta, start) for
            `MODE_WRAPS`: per corner row, the actuator force alpha + beta (t - start[0]).
    """
    for name in ("corner_ints", "bar_ints", "active"):
        if getattr(tables, name).dtype != np.int64:
            raise ValueError(f"PlantTables.{name} must be int64")
    ci = tables.corner_ints
    mode = MODE_TENDONS if forces is None else MODE_WRAPS
    dofs = [ci[:, CI_WHEEL_V], tables.bar_ints[:, BI_DOF0 : BI_DOF0 + MAX_WRAPS].ravel()]
    if mode == MODE_WRAPS:
        dofs.append(ci[:, CI_RATE_V0 : CI_RATE_V0 + MAX_WRAPS].ravel())
        if model.ntendon or model.nu:
            raise ValueError("MODE_WRAPS is for a model without tendons and actuators")
    elif int(ci[:, CI_TENDON].max(initial=-1)) >= model.ntendon:
        raise ValueError("compiled tables name tendons the model does not have")
    if max(int(x.max(initial=-1)) for x in dofs) >= model.nv:
        raise ValueError("compiled tables name dofs the model does not have")
    ctx = np.zeros(PASSIVE_CONTEXT_WORDS, dtype=np.int64)
    ctx[PX_NQ], ctx[PX_NV], ctx[PX_NTENDON] = model.nq, model.nv, model.ntendon
    ctx[PX_CI], ctx[PX_NCORNERS] = _address(ci), ci.shape[0]
    ctx[PX_CF] = _address(tables.corner_floats)
    ctx[PX_RI], ctx[PX_NROADS] = _address(tables.roads.ints), len(tables.roads)
    ctx[PX_RF] = _address(tables.roads.floats)
    ctx[PX_HEAP], ctx[PX_HEAP_LEN] = _address(tables.roads.heap), tables.roads.heap.size
    ctx[PX_SCRATCH] = _address(tables.scratch)
    ctx[PX_BI], ctx[PX_NBARS] = _address(tables.bar_ints), tables.bar_ints.shape[0]
    ctx[PX_BF] = _address(tables.bar_floats)
    ctx[PX_ACTIVE], ctx[PX_NREPLICAS] = _address(tables.active), tables.active.size
    ctx[PX_MODE] = mode
    if forces is not None:
        alpha, beta, start = forces
        if not (alpha.dtype == beta.dtype == start.dtype == np.float64
                and alpha.size == beta.size == ci.shape[0] and start.size == 1):  # fmt: skip
            raise ValueError("forces: float64 alpha and beta per corner row, one start time")
        ctx[PX_ALPHA], ctx[PX_BETA], ctx[PX_START] = (
            _address(alpha), _address(beta), _address(start),
        )  # fmt: skip
    return Context(ctx, (tables, forces))


@contextmanager
def registered(
    data: mujoco.MjData,
    passive: Context | None = None,
    control: Context | None = None,
) -> Iterator[None]:
    """Register ``data`` with its passive and control contexts in the compiled registry.

    The caller installs the callbacks (`callbacks.installed`) inside this block.

    Raises:
        CompiledUnavailableError: the mjData layout does not verify, or the registry is full.
    """
    data_layout(data)
    key = data._address
    with _registry_lock:
        used = int(_registry_view[0])
        slots = [REGISTRY_SLOT_BASE + REGISTRY_SLOT_WORDS * i for i in range(used)]
        if any(_registry_view[s] == key for s in slots):
            raise CallbackConflictError("this MjData is already registered")
        free = next((s for s in slots if _registry_view[s] == 0), None)
        if free is None:
            if used >= REGISTRY_SLOTS:
                raise CompiledUnavailableError(f"more than {REGISTRY_SLOTS} MjData registered")
            free = REGISTRY_SLOT_BASE + REGISTRY_SLOT_WORDS * used
        _registry_view[free + 1] = 0 if passive is None else _address(passive.words)
        _registry_view[free + 2] = 0 if control is None else _address(control.words)
        _registry_view[free] = key  # last: a slot is live once its key is set
        if free == REGISTRY_SLOT_BASE + REGISTRY_SLOT_WORDS * used:
            _registry_view[0] = used + 1
    try:
        yield
    finally:
        with _registry_lock:
            _registry_view[free] = 0  # a tombstone: slots never move while in use
            _registry_view[free + 1] = _registry_view[free + 2] = 0
        del passive, control  # the contexts outlive their registration


class CompiledPlant:
    """The exact driver's plant (`qcar_mj.vehicle.plant.Plant`) with compiled callbacks.

    The same forces and delayed commands, bit for bit, without Python at the integrator
    stages: the passive forces of `plant_forces` and the control callback reading a
    mirror of each corner's queue (`push` copies every command the driver pushes into
    the Python queues, which stay the authority for the controller's integral and the
    jump times).

    Raises:
        CompiledUnavailableError: a road (an ISO 8608 sum, a user's road), a delay
            profile or a disturbance without a compiled form, a unilateral tyre (its
            clip and the lift-off events have no compiled form: `simulate` in ``auto``
            mode runs it with the Python callbacks), or an unverified layout.
    """

    def __init__(self, vehicle, roads, actuators, disturbance, capacity: int) -> None:
        from qcar_mj.errors import InputError
        from qcar_mj.inputs.delay_arrays import delay_rows
        from qcar_mj.inputs.road_tables import road_rows
        from qcar_mj.inputs.tracks import unique_roads
        from qcar_mj.vehicle.params import TYRE_LINEAR
        from qcar_mj.vehicle.plant import _anti_roll_handles

        if vehicle.params.tyre != TYRE_LINEAR:
            raise CompiledUnavailableError(
                f"the {vehicle.params.tyre} tyre has no compiled form (Python callbacks)"
            )

        self.roads = tuple(roads)
        distinct, index = unique_roads(roads)
        try:
            road_table = road_rows(distinct, allow_iso_table=False)
            delays = delay_rows([a.profile for a in actuators])
        except InputError as exc:
            raise CompiledUnavailableError(str(exc)) from None
        model = vehicle.model
        data = model.numeric_data
        corners = [
            CornerHandle(
                0, c.tendon_id, c.wheel_qpos_adr, c.wheel_dof_adr,
                tuple(zip(c.sprung_dofs, c.sprung_coefs, strict=True)),
                tuple(float(data[c.numeric_adr[k]]) for k in ("k_s1", "k_n1", "b_e", "b_c",
                                                                "k_f", "b_f")),
                index[i], disturbance,
            )
            for i, c in enumerate(vehicle.corners)
        ]  # fmt: skip
        bars = [BarHandle(0, t, g, w) for t, g, w in _anti_roll_handles(vehicle)]
        self.tables = corner_rows(corners, bars, road_table, 1)
        self.model = model
        self.passive = passive_context(model, self.tables)
        n = len(vehicle.corners)
        self.times = np.zeros(capacity)
        self.values = np.zeros((n, capacity))
        self.count = np.zeros(1, dtype=np.int64)
        self.start = np.zeros(1)
        self.actuators = np.array([c.actuator_id for c in vehicle.corners], dtype=np.int64)
        self.delays = delays
        ctx = np.zeros(CONTROL_CONTEXT_WORDS, dtype=np.int64)
        ctx[CX_N], ctx[CX_NU], ctx[CX_NDELAYS] = n, model.nu, delays.ints.shape[0]
        ctx[CX_ACTUATOR] = _address(self.actuators)
        ctx[CX_DELAY_I], ctx[CX_DELAY_F] = _address(delays.ints), _address(delays.floats)
        ctx[CX_DELAY_HEAP], ctx[CX_DELAY_HEAP_LEN] = _address(delays.heap), delays.heap.size
        ctx[CX_TIMES], ctx[CX_VALUES], ctx[CX_CAPACITY] = (
            _address(self.times), _address(self.values), capacity,
        )  # fmt: skip
        ctx[CX_COUNT], ctx[CX_START] = _address(self.count), _address(self.start)
        self.control = Context(ctx, (self.actuators, delays, self.times, self.values, self.count,
                                     self.start))  # fmt: skip

    @property
    def step_start_s(self) -> float:
        """Start time (s) of the step being integrated (read by the control callback)."""
        return float(self.start[0])

    @step_start_s.setter
    def step_start_s(self, value: float) -> None:
        self.start[0] = value

    def push(self, t_s: float, u_N: Sequence[float]) -> None:
        """Mirror a push of every corner's command (N) at t_s (s)."""
        k = int(self.count[0])
        if k >= self.times.size:
            raise CompiledUnavailableError("CompiledPlant: more pushes than its capacity")
        self.times[k] = t_s
        self.values[:, k] = u_N
        self.count[0] = k + 1

    @contextmanager
    def installed(self, data: mujoco.MjData) -> Iterator[None]:
        """Register ``data`` and install the compiled callbacks for it."""
        with registered(data, passive=self.passive, control=self.control):
            with callbacks.installed(data, passive=PASSIVE_CALLBACK, control=CONTROL_CALLBACK):
                yield

"""The MuJoCo C-ABI layer: what compiled code needs to step MuJoCo and read its data.

A compiled (numba) callback sees only the raw ``mjModel*`` and ``mjData*``; compiled
drivers call MuJoCo's C functions directly. This module is everything that depends on
MuJoCo's binary layout, in one place:

- `as_pointer`, `address_of`: integer addresses and ``void*`` in numba code;
- MuJoCo's C functions (`mj_step`, `mj_forward`, `mj_forwardSkip`, `mj_RungeKutta`,
  `mj_Euler`, `mj_implicit`, `mj_solveM`) as numba external functions, bound to the library the
  Python binding uses through symbols given to LLVM's linker (so numba's on-disk cache
  stays valid across processes);
- the word offsets of the ``mjData`` fields the callbacks read (`FIELDS`) and of
  ``opt.timestep`` in ``mjModel``, found at run time (``time`` by sentinel values
  written through the binding, the array pointers from their order in the ``mjData``
  struct of the header that ships with MuJoCo) and **verified** against the binding for
  every data registered: a mismatch raises `CompiledUnavailableError` instead of
  stepping with wrong data;
- the registry: one process-global table that maps each registered ``mjData`` (its
  address) to the addresses of its passive and control contexts, found by the compiled
  callbacks through a linker symbol (`registry_address`).

Registry layout (int64 words):

==========================  =======================================================
words                       content
==========================  =======================================================
0                           slots in use (a high-water mark: freed slots are reused)
1 .. len(FIELDS)            the word offset of each `FIELDS` entry in ``mjData``
1 + len(FIELDS)             the largest of them (how far the struct is read)
16 + 4 s .. 19 + 4 s        slot s: ``mjData`` address, passive context address,
                            control context address, unused
==========================  =======================================================

A context is a block of int64 words (addresses of arrays and sizes) that the callback
reads; its layout is the callback's own (`qcar_mj.vehicle.plant`).
"""

from __future__ import annotations

import ctypes
import dataclasses
import re
import threading
from collections.abc import Iterator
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

from qcar_mj import numba_cache  # noqa: F401  (numba's cache locator, before any @njit)
from qcar_mj.errors import CallbackConflictError

__all__ = [
    "FIELDS",
    "F_CTRL",
    "F_QACC",
    "F_QFRC_APPLIED",
    "F_QFRC_PASSIVE",
    "F_QPOS",
    "F_QVEL",
    "F_TEN_LENGTH",
    "F_TEN_VELOCITY",
    "F_TIME",
    "REGISTRY_FIELD_BASE",
    "REGISTRY_MAX_OFFSET",
    "REGISTRY_WORDS",
    "CompiledUnavailableError",
    "Context",
    "DataLayout",
    "address_of",
    "array_address",
    "as_pointer",
    "data_layout",
    "mj_Euler",
    "mj_RungeKutta",
    "mj_forward",
    "mj_forwardSkip",
    "mj_implicit",
    "mj_solveM",
    "mj_step",
    "registered",
    "registry_address",
    "slot_context",
    "time_view",
    "timestep_offset",
    "timestep_view",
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
    "mj_forwardSkip": types.void(types.voidptr, types.voidptr, types.intc, types.intc),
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
mj_forwardSkip = types.ExternalFunction("qcar_mj_mj_forwardSkip", _MJ_FUNCTIONS["mj_forwardSkip"])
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

        Raises
        ------
        CompiledUnavailableError
            a pointer or the time does not match.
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

    Raises
    ------
    CompiledUnavailableError
        not found, or it does not read back as the binding's.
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

    Raises
    ------
    CompiledUnavailableError
        the layout could not be found or does not verify.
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



@numba.njit(cache=True)
def slot_context(registry: np.ndarray, data_address: int, which: int) -> int:
    for i in range(registry[0]):
        slot = REGISTRY_SLOT_BASE + REGISTRY_SLOT_WORDS * i
        if registry[slot] == data_address:
            return registry[slot + which]
    return 0



def array_address(array: np.ndarray) -> int:
    """The address of a C-contiguous, aligned array's data (for a context word)."""
    if not (array.flags.c_contiguous and array.flags.aligned):
        raise ValueError("compiled tables must be C-contiguous and aligned")
    return array.ctypes.data


@dataclasses.dataclass(frozen=True, eq=False)
class Context:
    """The block of addresses a compiled callback reads (``words``), and the arrays those
    addresses point into, kept alive with it (``keep``)."""

    words: np.ndarray
    keep: tuple



@contextmanager
def registered(
    data: mujoco.MjData,
    passive: Context | None = None,
    control: Context | None = None,
) -> Iterator[None]:
    """Register ``data`` with its passive and control contexts in the compiled registry.

    The caller installs the callbacks (`callbacks.installed`) inside this block.

    Raises
    ------
    CompiledUnavailableError
        the mjData layout does not verify, or the registry is full.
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
        _registry_view[free + 1] = 0 if passive is None else array_address(passive.words)
        _registry_view[free + 2] = 0 if control is None else array_address(control.words)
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


def time_view(data: mujoco.MjData) -> np.ndarray:
    """``d.time`` as a writable float64 array of shape (1,) (compiled code writes it)."""
    layout = data_layout(data)
    return np.ctypeslib.as_array(
        (ctypes.c_double * 1).from_address(data._address + 8 * layout.offsets[0]))


def timestep_view(model: mujoco.MjModel) -> np.ndarray:
    """``m.opt.timestep`` as a writable float64 array of shape (1,)."""
    offset = timestep_offset(model)
    return np.ctypeslib.as_array(
        (ctypes.c_double * 1).from_address(model._address + 8 * offset))

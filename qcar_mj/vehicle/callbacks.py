"""Installing MuJoCo callbacks safely.

MuJoCo's callbacks (``mjcb_passive``, ``mjcb_control``) are process-global: one installed
for one model acts on every model stepped in the process, and while a Python callback is
installed, compiling any model fails ("engine error: Python exception raised").
qcar_mj therefore installs one pair of trampolines that dispatch on the `mujoco.MjData`
being stepped, only while some simulation is stepping, and always removes them again,
also when the step raises.

Usage::

    with installed(data, passive=plant.passive, control=plant.control):
        mujoco.mj_step(model, data)

A handler may also be a `CompiledCallback`, a C function ``void f(const mjModel*,
mjData*)`` (e.g. a numba ``cfunc``, `qcar_mj.vehicle.plant`) that dispatches on the
data itself. When every registered data uses the same compiled function for a callback,
that function is installed directly and MuJoCo calls it without Python (or the GIL);
otherwise the Python trampoline is installed and calls the compiled function through
ctypes for the data that registered it.
"""

from __future__ import annotations

import contextlib
import ctypes
import dataclasses
import threading
from collections.abc import Callable, Iterator

import mujoco

from qcar_mj.errors import CallbackConflictError

__all__ = [
    "Callback",
    "CompiledCallback",
    "any_installed",
    "ensure_none_installed",
    "installed",
    "registered_count",
]

_CFUNC = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)


@dataclasses.dataclass(frozen=True, eq=False)
class CompiledCallback:
    """A compiled MuJoCo callback: the address of ``void f(const mjModel*, mjData*)``.

    Called from Python (by the trampoline, when it must share the slot with Python
    handlers) it passes the raw model and data pointers.
    """

    address: int
    name: str = "compiled"
    pointer: object = dataclasses.field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "pointer", _CFUNC(self.address))

    def __call__(self, m: mujoco.MjModel, d: mujoco.MjData) -> None:
        self.pointer(m._address, d._address)


Callback = Callable[[mujoco.MjModel, mujoco.MjData], None] | CompiledCallback

# id(MjData) -> (passive, control). MuJoCo hands the callbacks the very Python objects
# that were passed to mj_step, so identity is a safe key while the data is alive.
_handlers: dict[int, tuple[Callback | None, Callback | None]] = {}
_lock = threading.Lock()


def _passive_trampoline(m: mujoco.MjModel, d: mujoco.MjData) -> None:
    handler = _handlers.get(id(d))
    if handler is not None and handler[0] is not None:
        handler[0](m, d)


def _control_trampoline(m: mujoco.MjModel, d: mujoco.MjData) -> None:
    handler = _handlers.get(id(d))
    if handler is not None and handler[1] is not None:
        handler[1](m, d)


_TRAMPOLINES = (_passive_trampoline, _control_trampoline)
_SETTERS = (mujoco.set_mjcb_passive, mujoco.set_mjcb_control)
_GETTERS = (mujoco.get_mjcb_passive, mujoco.get_mjcb_control)


def _wanted(slot: int) -> object:
    """What slot 0 (passive) or 1 (control) should hold for the registered handlers."""
    handlers = [h[slot] for h in _handlers.values() if h[slot] is not None]
    if not handlers:
        return None
    first = handlers[0]
    if isinstance(first, CompiledCallback) and all(h is first for h in handlers):
        return first.pointer
    return _TRAMPOLINES[slot]


def _ours(value: object) -> bool:
    return value is None or value in _TRAMPOLINES or any(
        isinstance(h, CompiledCallback) and h.pointer is value
        for pair in _handlers.values() for h in pair
    )  # fmt: skip


def _sync() -> None:
    """Install, per slot, the compiled function all handlers share, else the trampoline."""
    for slot in (0, 1):
        wanted = _wanted(slot)
        if _GETTERS[slot]() is not wanted:
            _SETTERS[slot](wanted)


def any_installed() -> bool:
    """True if any passive or control callback is installed in this process."""
    return mujoco.get_mjcb_passive() is not None or mujoco.get_mjcb_control() is not None


def ensure_none_installed(action: str) -> None:
    """Raise `CallbackConflictError` if a Python callback is installed (before compiling).

    A compiled callback of qcar_mj's own does not count: it cannot raise a Python
    exception, and it does nothing for a data not registered with it (MuJoCo's compiler
    steps its own), so models compile while other simulations step with it.
    """
    with _lock:
        compiled = {id(h.pointer) for pair in _handlers.values() for h in pair
                    if isinstance(h, CompiledCallback)}  # fmt: skip
    installed = [cb for cb in (mujoco.get_mjcb_passive(), mujoco.get_mjcb_control())
                 if cb is not None]  # fmt: skip
    if any(id(cb) not in compiled for cb in installed):
        raise CallbackConflictError(
            f"cannot {action} while a MuJoCo callback is installed: MuJoCo refuses to "
            "compile models then; compile every model before stepping"
        )


@contextlib.contextmanager
def installed(
    data: mujoco.MjData,
    *,
    passive: Callback | None = None,
    control: Callback | None = None,
) -> Iterator[None]:
    """Route MuJoCo's passive/control callbacks for ``data`` to the given functions.

    Several ``data`` may be registered at once (two vehicles stepped in one process);
    the trampolines are installed with the first and removed with the last, also when
    the body of the ``with`` raises.

    Raises
    ------
    CallbackConflictError
        a foreign callback (not qcar_mj's) is installed, or
        ``data`` is already registered.
    """
    key = id(data)
    with _lock:
        current = (mujoco.get_mjcb_passive(), mujoco.get_mjcb_control())
        if not all(_ours(cb) for cb in current):
            raise CallbackConflictError(
                "a MuJoCo callback not installed by qcar_mj is active; remove it first"
            )
        if key in _handlers:
            raise CallbackConflictError("this MjData already has callbacks registered")
        _handlers[key] = (passive, control)
        _sync()
    try:
        yield
    finally:
        with _lock:
            _handlers.pop(key, None)
            _sync()


def registered_count() -> int:
    """How many MjData currently have callbacks registered (for tests and diagnostics)."""
    return len(_handlers)

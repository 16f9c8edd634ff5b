"""The one way Python code enters the compiled paths: a Python function as a C function.

Every law of qcar_mj is compiled once (numba) and called by the MuJoCo callbacks, the
single-run driver and the batch engine alike. Three things a user writes in Python
cannot be compiled: a road of their own (a `qcar_mj.inputs.roads.Road` subclass with its
own ``__call__``; an ISO 8608 road too large for its table, `qcar_mj.inputs.iso8608`, is
evaluated by its exact sum this way), a delay profile of their own
(`qcar_mj.inputs.delay.CallableDelay` or a `DelayProfile` subclass) and a controller of
their own (or one whose law is Python, such as ``hinf-delay``). Such a function is
wrapped here in a C function pointer (ctypes) and its address stored in the road, delay
or law table; the compiled code calls it through `call_python` where it would evaluate a
compiled row. Nothing else changes: the same compiled driver, stepper, queue and force
laws run around it, so a Python road gives the numbers it would give if it were compiled
with the same arithmetic.

Reasons and costs. A ctypes call costs about a microsecond plus the function's own
Python; the compiled code holds the GIL while it runs such a run (the batch engine, which
releases it, refuses Python functions). An exception cannot cross the C boundary: the
wrapper catches it (KeyboardInterrupt too), records it with the time it happened, sets a
flag the compiled loop checks, and returns NaN; the driver raises it when the compiled
call returns (`PythonErrors.raise_first`).
"""

from __future__ import annotations

import ctypes
import math
from collections.abc import Callable

import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

__all__ = [
    "PYTHON_CONTROLLER",
    "PYTHON_SCALAR",
    "PythonErrors",
    "PythonFunction",
    "call_python",
    "call_python_law",
]

#: C signature of a scalar Python function: double f(double t, int64 which).
PYTHON_SCALAR = ctypes.CFUNCTYPE(ctypes.c_double, ctypes.c_double, ctypes.c_int64)
#: C signature of a Python controller step: int64 f(int64 k) (0: done, 1: it failed).
PYTHON_CONTROLLER = ctypes.CFUNCTYPE(ctypes.c_int64, ctypes.c_int64)


class PythonErrors:
    """The exceptions Python functions raised inside one compiled run.

    ``flag`` (int64 (1,)) is read by the compiled loop: nonzero once any function failed.
    """

    def __init__(self) -> None:
        self.flag = np.zeros(1, dtype=np.int64)
        self.errors: list[tuple[float, BaseException]] = []

    def record(self, t_s: float, exc: BaseException) -> None:
        self.errors.append((t_s, exc))
        self.flag[0] = 1

    @property
    def failed(self) -> bool:
        return bool(self.flag[0])

    @property
    def first_time_s(self) -> float:
        """When the first recorded error happened (s)."""
        return self.errors[0][0]

    def raise_first(self) -> None:
        """Raise the first recorded exception (its own type and traceback), if any, and
        forget them all."""
        if self.errors:
            exc = self.errors[0][1]
            self.errors.clear()
            self.flag[0] = 0
            raise exc


class PythonFunction:
    """``fn(t, which) -> float`` as a C function pointer (``address``), exceptions caught.

    Parameters
    ----------
    fn
        the Python function; ``which`` selects the value (e.g. 0 a road's height,
        1 its rate), so one pointer serves a road or a delay profile.
    errors
        where an exception is recorded; the function then returns NaN.
    """

    def __init__(self, fn: Callable[[float, int], float], errors: PythonErrors) -> None:
        self._fn = fn
        self._errors = errors

        def trampoline(t: float, which: int) -> float:
            try:
                return float(fn(t, which))
            except BaseException as exc:
                errors.record(t, exc)
                return math.nan

        self._pointer = PYTHON_SCALAR(trampoline)
        self.address = ctypes.cast(self._pointer, ctypes.c_void_p).value


@intrinsic
def call_python(typingctx, address, t, which):
    """Call the C function ``double f(double, int64)`` at ``address`` (`PythonFunction`)."""
    sig = types.float64(types.int64, types.float64, types.int64)

    def codegen(context, builder, signature, args):
        fnty = ir.FunctionType(ir.DoubleType(), [ir.DoubleType(), ir.IntType(64)])
        fn = builder.inttoptr(args[0], fnty.as_pointer())
        return builder.call(fn, [args[1], args[2]])

    return sig, codegen


@intrinsic
def call_python_law(typingctx, address, k):
    """Call the C function ``int64 f(int64)`` at ``address`` (a Python controller step)."""
    sig = types.int64(types.int64, types.int64)

    def codegen(context, builder, signature, args):
        fnty = ir.FunctionType(ir.IntType(64), [ir.IntType(64)])
        fn = builder.inttoptr(args[0], fnty.as_pointer())
        return builder.call(fn, [args[1]])

    return sig, codegen


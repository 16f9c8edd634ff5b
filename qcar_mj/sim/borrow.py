"""Borrowed arrays in compiled kernels: views that take no references.

numba counts references to every array it holds (an atomic increment and decrement of
the array's meminfo). Its pruning removes most of them, but not in a long kernel with
loops, early returns and calls to MuJoCo: there every array handed to a function, and
every array taken out of a named tuple, takes and drops a reference, and in the
single-run driver's period loop that was ~100 pairs of atomic operations a control
period, about 1 µs (measured against a 7 µs ``mj_step``).

A kernel whose caller holds its arrays for the whole call does not need them: `borrowed`
returns its argument (an array, or a named tuple of arrays and scalars, nested) with
every array's meminfo and parent cleared, like the views `numba.carray` makes of raw
memory. numba's reference counting skips a null meminfo, so everything the kernel does
with the views, and every function it calls with them, costs no atomic operation. The
views must not outlive the call (a kernel that returns or stores one would hand out an
array nobody owns); arrays the kernel allocates itself keep their references.
"""

from __future__ import annotations

from numba import types
from numba.core import cgutils
from numba.core.typing import signature
from numba.extending import intrinsic

__all__ = ["borrowed"]


def _clear(context, builder, ty, value):
    """``value`` of type ``ty`` with every array's meminfo and parent null."""
    if isinstance(ty, types.Array):
        array = context.make_array(ty)(context, builder, value=value)
        array.meminfo = cgutils.get_null_value(array.meminfo.type)
        array.parent = cgutils.get_null_value(array.parent.type)
        return array._getvalue()
    if isinstance(ty, types.BaseTuple):
        items = [_clear(context, builder, t, builder.extract_value(value, i))
                 for i, t in enumerate(ty)]  # fmt: skip
        return context.make_tuple(builder, ty, items)
    return value


@intrinsic
def borrowed(typingctx, value):
    """``value`` with its arrays as borrowed views (module docstring); same type."""

    def codegen(context, builder, signature, args):
        return _clear(context, builder, signature.args[0], args[0])

    return signature(value, value), codegen

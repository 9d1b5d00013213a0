"""A spin lock for the compiled engine, on an int64 array element.

Threads sharing the units of one simulation hold it for a few microseconds
at a time: to take a unit or to give one back.
"""

from __future__ import annotations

from numba import types
from numba.core import cgutils
from numba.extending import intrinsic


def _first_element(context, builder, signature, args):
    aryty = signature.args[0]
    ary = context.make_array(aryty)(context, builder, args[0])
    zero = context.get_constant(types.intp, 0)
    return cgutils.get_item_pointer(context, builder, aryty, ary, [zero])


def _is_int64_array(a) -> bool:
    return isinstance(a, types.Array) and a.dtype == types.int64


@intrinsic
def try_lock(typingctx, flag):
    """flag[0]: 0 -> 1, atomically (acquire); True if this call made the change.

    ``flag`` is an int64 array shared by the threads; 0 means free.
    """
    if not _is_int64_array(flag):
        return None

    def codegen(context, builder, signature, args):
        ptr = _first_element(context, builder, signature, args)
        zero = context.get_constant(types.int64, 0)
        one = context.get_constant(types.int64, 1)
        pair = builder.cmpxchg(ptr, zero, one, "acquire", "monotonic")
        return builder.extract_value(pair, 1)

    return types.boolean(flag), codegen


@intrinsic
def unlock(typingctx, flag):
    """flag[0] = 0, atomically (release): everything written before is seen by the next holder."""
    if not _is_int64_array(flag):
        return None

    def codegen(context, builder, signature, args):
        ptr = _first_element(context, builder, signature, args)
        zero = context.get_constant(types.int64, 0)
        builder.atomic_rmw("xchg", ptr, zero, "release")
        return context.get_dummy_value()

    return types.void(flag), codegen

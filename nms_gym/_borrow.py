"""Borrowed array views for the compiled kernels: views that hold no reference, so passing them costs no atomics.

numba counts references to every array a compiled function passes on: each argument of an inlined function and each
array chosen at run time (``Y2 if second else YB``) is an atomic increment and decrement of the array's meminfo. In
the one-environment closed loop that was about 40 atomic operations per model evaluation, 9 % of the whole loop
(2.98 against 2.70 µs per substep).
:func:`borrow` gives a view of the same data whose meminfo is null, for which numba's reference counting is a test of
a null pointer. Use it only inside a compiled function, on arrays whose owners stay alive while the view is used
(arguments of the function, or arrays it holds in a variable that it uses after the view), and never return such a
view to Python.
"""

from __future__ import annotations

from numba import types
from numba.extending import intrinsic
from numba.np.arrayobj import make_array, populate_array

__all__ = ["borrow"]


@intrinsic
def borrow(typingctx, arr):
    """A view of the array ``arr`` (same type, data, shape and strides) that holds no reference to it."""
    if not isinstance(arr, types.Array):
        return None

    def codegen(context, builder, signature, args):
        src = make_array(signature.args[0])(context, builder, args[0])
        out = make_array(signature.return_type)(context, builder)
        populate_array(out, data=src.data, shape=src.shape, strides=src.strides, itemsize=src.itemsize, meminfo=None)
        return out._getvalue()

    return arr(arr), codegen

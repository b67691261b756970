"""Handing the GIL from one solving thread to the next without a sleep between.

A default solve spends part of its time in the kernel (GIL released) and part in Python (GIL held). Two
threads could overlap the two halves, but CPython makes a thread that wants the GIL while another holds
it sleep on a condition variable; on a virtual machine the wake-up of an idle core can take longer than
the kernel call, and the holder, back from its kernel, takes the GIL again first.

The baton is a hint shared by every kernel call of the process: baton[0] is 1 while a thread that has
left a kernel call runs Python (so holds, or is about to hold, the GIL), 0 once a thread enters a
kernel call (it has just released the GIL). A thread finishing its kernel call while baton[0] is 1
spins, the GIL still released, until it turns 0 (the other thread has released the GIL) and only then
returns to take it: the take is immediate, no sleep. The spin is bounded (`SPIN` loads) and one thread
spins at a time (baton[1]): a thread that stays in Python longer costs the others one bounded spin each,
then the usual wait. The baton is only a hint: whatever it says, every solve's answer is the same.
One thread alone never spins (its own entry cleared the baton). kernel.loop's entries call `enter` and
`leave` around each solve.
"""

from __future__ import annotations

import numpy as np
from numba import types
from numba.core.extending import intrinsic

from .jit import kernel_jit

__all__ = ["BATON", "SPIN", "enter", "leave"]

#: the process's baton: [a thread that left a kernel call runs Python (0/1), a thread spins (0/1), spare]
BATON = np.zeros(8, dtype=np.int64)

#: the most loads of the baton a thread makes before taking the usual wait for the GIL: long enough to cover
#: the Python half of a default kinik.solve
SPIN = 150_000


@intrinsic
def _exchange(typingctx, array, index, value):
    """Atomically store value at array[index] (int64); return the old value (sequentially consistent)."""
    sig = types.int64(array, types.intp, types.int64)

    def codegen(context, builder, signature, args):
        ary = context.make_array(signature.args[0])(context, builder, args[0])
        ptr = builder.gep(ary.data, [args[1]])
        return builder.atomic_rmw("xchg", ptr, args[2], "seq_cst")

    return sig, codegen


@intrinsic
def _load(typingctx, array, index):
    """Atomically load array[index] (int64, acquire): a load the compiler cannot hoist out of a loop."""
    sig = types.int64(array, types.intp)

    def codegen(context, builder, signature, args):
        ary = context.make_array(signature.args[0])(context, builder, args[0])
        ptr = builder.gep(ary.data, [args[1]])
        return builder.load_atomic(ptr, "acquire", 8)

    return sig, codegen


@kernel_jit(nogil=True, error_model="numpy")
def enter(baton):
    """A thread has released the GIL: no kinik thread is known to hold it."""
    _exchange(baton, 0, 0)


@kernel_jit(nogil=True, error_model="numpy")
def leave(baton, spin):
    """Before taking the GIL back: while another thread that left a kernel call runs Python, wait (at most
    `spin` loads, and only if no other thread is waiting so) for it to enter its next kernel call."""
    if _load(baton, 0) != 0 and _exchange(baton, 1, 1) == 0:
        k = 0
        while _load(baton, 0) != 0 and k < spin:
            k += 1
        _exchange(baton, 1, 0)
    _exchange(baton, 0, 1)

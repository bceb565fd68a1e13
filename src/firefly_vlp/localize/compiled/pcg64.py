"""numpy's PCG64 stream, compiled: a PCG64 bit generator's raw 64-bit outputs from its state.

:meth:`numpy.random.PCG64.random_raw` hands them out one C call per draw, ~3 ns each: PSO draws
25,200 per fix (200 particles × 21 steps × 2 × 3), which was a fifth of its time.  The stream
is numpy's (``numpy/random/src/pcg64/pcg64.h``, O'Neill's PCG XSL-RR 128/64): the 128-bit
state steps s ← s·M + inc (mod 2¹²⁸), then outputs rotr64(hi(s) ⊕ lo(s), hi(s) >> 58).  The
128-bit arithmetic is LLVM's own ``i128`` (a 64 × 64 → 128-bit multiply on x86-64), so the
outputs are numpy's to the bit (``tests/localize/test_pso.py`` holds them equal).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import cast

import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

#: PCG's 128-bit default multiplier (PCG_DEFAULT_MULTIPLIER_128).
MULTIPLIER = (2549297995355413924 << 64) + 4865540595714422341


@intrinsic
def _step(typingctx, hi, lo, inc_hi, inc_lo):
    """One PCG64 step (compiled code only) from the state's and the increment's 64-bit halves
    (uint64): the new state's (hi, lo) and its output, the next ``random_raw``."""
    u64 = types.uint64
    if (hi, lo, inc_hi, inc_lo) != (u64, u64, u64, u64):
        return None

    def codegen(context, builder, signature, args):
        i64, i128 = ir.IntType(64), ir.IntType(128)

        def joined(high, low):
            wide_high = builder.shl(builder.zext(high, i128), ir.Constant(i128, 64))
            return builder.or_(wide_high, builder.zext(low, i128))

        product = builder.mul(joined(*args[:2]), ir.Constant(i128, MULTIPLIER))
        state = builder.add(product, joined(*args[2:]))  # (mod 2^128: i128 wraps)
        new_hi = builder.trunc(builder.lshr(state, ir.Constant(i128, 64)), i64)
        new_lo = builder.trunc(state, i64)
        mixed = builder.xor(new_hi, new_lo)
        rot = builder.lshr(new_hi, ir.Constant(i64, 58))
        back = builder.and_(builder.sub(ir.Constant(i64, 64), rot), ir.Constant(i64, 63))
        out = builder.or_(builder.lshr(mixed, rot), builder.shl(mixed, back))  # rotate right by rot
        return context.make_tuple(builder, signature.return_type, [new_hi, new_lo, out])

    return types.UniTuple(u64, 3)(u64, u64, u64, u64), codegen


#: :func:`_step` as compiled code calls it (numba's intrinsic, typed for the type checker).
_U64 = np.uint64
step = cast("Callable[[_U64, _U64, _U64, _U64], tuple[_U64, _U64, _U64]]", _step)


_MASK64 = (1 << 64) - 1


def states_of(bit_generators: Sequence[np.random.BitGenerator]) -> np.ndarray:
    """The PCG64 bit generators' states as the kernels take them (m, 4) uint64: the 128-bit
    state's high and low halves, then the increment's."""
    rows = []
    for generator in bit_generators:
        state = generator.state["state"]
        s, inc = state["state"], state["inc"]
        rows.append((s >> 64, s & _MASK64, inc >> 64, inc & _MASK64))
    return np.array(rows, dtype=np.uint64).reshape(len(rows), 4)


def set_states(bit_generators: Sequence[np.random.BitGenerator], states: np.ndarray) -> None:
    """Move each bit generator to its row of ``states`` (:func:`states_of`'s layout), as far on
    as the kernel stepped it (its buffered 32 bits, if any, kept)."""
    for generator, (hi, lo) in zip(bit_generators, states[:, :2].tolist(), strict=True):
        state = generator.state
        state["state"]["state"] = (hi << 64) | lo
        generator.state = state

"""x^y for x > 0 in plain arithmetic, so that a loop of them vectorises (eq. 1's cos^m ψ in PSO).

libm's ``pow`` is a call the compiler cannot vectorise: in PSO's fitness it was ~60 % of the
time (one per LED per particle).  Here x^y = exp(y·log x), with fdlibm's log (``e_log.c``) and
exp (``e_exp.c``) reductions and minimax polynomials (Sun Microsystems' fdlibm 5.3, "Permission
to use, copy, modify, and distribute this software is freely granted, provided that this notice
is preserved"), written without a branch (selects) and with the exponent taken from the bits,
so LLVM runs four at a time (AVX2) and every step is IEEE arithmetic: the same bits on any
machine, fused multiply-adds or not (the compiler may not contract without fast-math).

Accuracy: log and exp are each within 1 ulp (measured), and y·log x rounds once, which moves
the result by up to |y·log x|·2⁻⁵³ relatively: within about (2·|y·log x| + 2) ulp in all, 34 ulp
at worst (7e-15) for cos ψ in [0.17, 1] and m = 14, where libm's ``pow`` is within 1 ulp
(``tests/localize/test_vector_pow.py`` measures both).  Domain: x positive (normal or subnormal)
and finite, y finite; the result overflows to inf and underflows (through the subnormals, one
rounding) to 0 as ``pow`` does.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import cast

import numba
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

from firefly_vlp.localize.compiled.model import jit

#: Inlined into the caller's loop (numba's IR, before LLVM): LLVM's own inliner finds these too
#: large, and a call per element keeps the loop from vectorising.
inline = numba.njit(inline="always", cache=True, nogil=True, error_model="numpy")


@intrinsic
def _bits_intrinsic(typingctx, x):
    """A double's 64 bits as an int64 (a bit cast: a no-op the vectoriser keeps in registers)."""
    if x != types.float64:
        return None

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.IntType(64))

    return types.int64(types.float64), codegen


@intrinsic
def _double_intrinsic(typingctx, bits):
    """The double whose 64 bits are ``bits`` (int64)."""
    if bits != types.int64:
        return None

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.DoubleType())

    return types.float64(types.int64), codegen


#: The two bit casts as compiled code calls them (numba's intrinsics, typed for the type checker).
_bits = cast("Callable[[float], int]", _bits_intrinsic)
_double = cast("Callable[[int], float]", _double_intrinsic)

# fdlibm e_log.c: log(1+f) = f − f²/2 + s·(f²/2 + R(s²)), s = f/(2+f), |R error| < 2^-58.45.
_LG1 = 6.666666666666735130e-01
_LG2 = 3.999999999940941908e-01
_LG3 = 2.857142874366239149e-01
_LG4 = 2.222219843214978396e-01
_LG5 = 1.818357216161805012e-01
_LG6 = 1.531383769920937332e-01
_LG7 = 1.479819860511658591e-01
_LN2_HI = 6.93147180369123816490e-01  # ln 2's leading 32 bits: k·ln2_hi is exact for |k| < 2^20
_LN2_LO = 1.90821492927058770002e-10
# fdlibm e_exp.c: exp(r) = 1 + 2r/(2 − c), c = r − r²·P(r²), |r| ≤ ln2/2, error < 2^-59.
_P1 = 1.66666666666666019037e-01
_P2 = -2.77777777770155933842e-03
_P3 = 6.61375632143793436117e-05
_P4 = -1.65339022054652515390e-06
_P5 = 4.13813679705723846039e-08
_INV_LN2 = 1.44269504088896338700e00
_ROUND = 6755399441055744.0  # 1.5·2^52: t + _ROUND − _ROUND is t rounded to the nearest integer
_ROUND_BITS = 0x4338000000000000  # its bits: bits(t + _ROUND) − _ROUND_BITS is that integer
_MIN_NORMAL = 2.2250738585072014e-308
_TWO_54 = 18014398509481984.0
_MANTISSA = 0x000FFFFFFFFFFFFF
_ONE_BITS = 0x3FF0000000000000
_SQRT2_MANTISSA = 0x6A09E667F3BCD  # mantissa bits of sqrt(2): above it, halve and count one more 2
_T_LIMIT = 1400.0  # |y·log x| beyond which the result is 0 or inf anyway (the scaling stays normal)


@inline
def log_positive(x: float) -> float:
    """Natural log of x > 0 (normal or subnormal), finite: fdlibm's, within 1 ulp, no branch."""
    small = x < _MIN_NORMAL  # a subnormal: scale it to a normal first
    xs = x * _TWO_54 if small else x
    bits = _bits(xs)
    mantissa = bits & _MANTISSA
    high = mantissa > _SQRT2_MANTISSA  # f in [sqrt(2)/2, sqrt(2)): halve the upper part's
    k = (bits >> 52) - 1023 + (1 if high else 0) - (54 if small else 0)
    f = _double(mantissa | (_ONE_BITS - (0x0010000000000000 if high else 0))) - 1.0
    s = f / (2.0 + f)
    dk = float(k)
    z = s * s
    w = z * z
    t1 = w * (_LG2 + w * (_LG4 + w * _LG6))
    t2 = z * (_LG1 + w * (_LG3 + w * (_LG5 + w * _LG7)))
    r = t2 + t1
    hfsq = 0.5 * f * f
    return dk * _LN2_HI - ((hfsq - (s * (hfsq + r) + dk * _LN2_LO)) - f)


@inline
def exp_clamped(t: float) -> float:
    """e^t for finite t: fdlibm's reduction and polynomial, within 1 ulp, no branch; 2^k applied
    as two normal factors so that the subnormal results round once and the huge ones overflow."""
    t = -_T_LIMIT if t < -_T_LIMIT else (_T_LIMIT if t > _T_LIMIT else t)  # (NaN stays NaN)
    shifted = t * _INV_LN2 + _ROUND
    kf = shifted - _ROUND
    k = _bits(shifted) - _ROUND_BITS
    hi = t - kf * _LN2_HI
    lo = kf * _LN2_LO
    r = hi - lo
    z = r * r
    c = r - z * (_P1 + z * (_P2 + z * (_P3 + z * (_P4 + z * _P5))))
    y = 1.0 - ((lo - (r * c) / (2.0 - c)) - hi)
    half = k >> 1
    return y * _double((half + 1023) << 52) * _double((k - half + 1023) << 52)


@inline
def pow_positive(x: float, y: float) -> float:
    """x^y for x > 0 finite and y finite (the module docstring: within ~(2·|y·log x| + 2) ulp)."""
    return exp_clamped(y * log_positive(x))


@jit
def pow_rows(x: np.ndarray, y: float, out: np.ndarray) -> None:
    """:func:`pow_positive` of every x (n,) to the power y, into ``out`` (n,): one loop."""
    for j in range(x.shape[0]):
        out[j] = pow_positive(x[j], y)

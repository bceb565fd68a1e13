"""A linear solve for the kernels: ``np.linalg.solve`` bit for bit, for a fraction of its compile.

numba's ``np.linalg.solve`` is LAPACK's ``dgesv`` on Fortran-ordered copies of its operands,
wrapped in generic code for any layout and rank whose slice copy formats its shape-mismatch
error at run time: compiling that wrapper (with the string machinery the message needs) took
~8 s of a fresh install's first run, for fusion's one call.  :func:`solve` makes the same copies
in loops and calls the same ``dgesv`` through the same binding (numba's, which loads scipy's
LAPACK), so the same bits, with the same errors (non-finite input, a singular matrix).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numba.np import linalg as _numba_linalg

from firefly_vlp.localize.compiled.model import jit

#: numba's binding of LAPACK's ``?gesv`` (the one its ``np.linalg.solve`` calls), for doubles.
_dgesv = _numba_linalg._LAPACK().numba_xgesv(numba.float64)
#: LAPACK's integer (the pivots' type) as numba's LAPACK binding takes it.
_LAPACK_INT = _numba_linalg.F_INT_nptype
_DOUBLE = ord("d")  # the binding's kind: real double precision


@jit
def solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.linalg.solve(a, b)`` for a (n, n) and b (n, m), float: x (n, m) (Fortran-ordered,
    as numba's).  Raises ``np.linalg.LinAlgError`` for a non-finite input or a singular ``a``."""
    n, m = b.shape
    for i in range(n):
        for j in range(n):
            if not math.isfinite(a[i, j]):
                raise np.linalg.LinAlgError("Array must not contain infs or NaNs.")
        for j in range(m):
            if not math.isfinite(b[i, j]):
                raise np.linalg.LinAlgError("Array must not contain infs or NaNs.")
    if a.shape[0] != n or a.shape[1] != n:
        raise np.linalg.LinAlgError("solve needs a square matrix the height of the right-hand side")
    lu = np.empty((n, n)).T  # Fortran order: LAPACK's, destroyed by it
    x = np.empty((m, n)).T  # the right-hand sides, overwritten with the solution
    for j in range(n):
        for i in range(n):
            lu[i, j] = a[i, j]
    for j in range(m):
        for i in range(n):
            x[i, j] = b[i, j]
    if n == 0:
        return x
    pivots = np.empty(n, dtype=_LAPACK_INT)
    info = _dgesv(_DOUBLE, n, m, lu.ctypes, n, pivots.ctypes, x.ctypes, n)
    if info > 0:
        raise np.linalg.LinAlgError("Matrix is singular to machine precision.")
    if info < 0 or lu.size < 0 or pivots.size < 0:  # (the operands live to here; info < 0: a bad argument)
        raise np.linalg.LinAlgError("LAPACK's dgesv refused its arguments")
    return x

"""The kernels' arguments typed alike, so that one compiled specialisation serves every caller.

numba compiles a kernel once per argument *type*, and a read-only array (a flight log's, whose
arrays are frozen) is another type than a writable one of the same shape: the same kernel was
compiled twice, or four times, over a run that met both (the test suite paid ~16 s for it on an
empty cache).  A kernel's inputs are therefore passed as :func:`read_only` views: read-only
whatever they came from, without a copy.  (No numba here: the callers import this at start-up.)
"""

from __future__ import annotations

from typing import Any

import numpy as np


def read_only(values: Any, dtype: Any = float) -> np.ndarray:
    """``values`` as a C-contiguous ``dtype`` array that a kernel only reads, read-only (a view:
    no copy unless the layout or type had to change)."""
    array = np.ascontiguousarray(values, dtype=dtype)
    if array.flags.writeable:
        array = array.view()
        array.flags.writeable = False
    return array

"""The one exception type for a user's mistake.

Library code raises :class:`InputError` for anything the user can fix (a missing file, a malformed
table, an unknown method); the CLI turns it into one line on stderr and exit status 2.  Anything
else is a bug and keeps its traceback.
"""

from __future__ import annotations

import math
import numbers


class InputError(ValueError):
    """Bad input: the message names the file or field and what is wrong with it, on one line."""

    def __init__(self, message: str) -> None:
        super().__init__(" ".join(message.split()))


def check_number(where: str, value: object, *, low: float = 0.0, allow_low: bool = False) -> float:
    """``value`` as a finite float above ``low`` (or equal to it), else an InputError naming ``where``.

    Any real number is taken: Python's, numpy's scalars, a 0-d array.
    """
    if getattr(value, "ndim", None) == 0 and hasattr(value, "item"):
        value = value.item()  # a 0-d numpy array or a numpy scalar
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise InputError(f"{where} must be a finite number, got {value!r}")
    if value < low or (value == low and not allow_low):
        bound = f">= {low:g}" if allow_low else ("positive" if low == 0 else f"> {low:g}")
        raise InputError(f"{where} must be {bound}, got {value!r}")
    return float(value)

"""Bounds on every size a file or a flag can set, and the memory budget work is checked against.

Each size that a scenario file, a flight file or a command-line flag sets is bounded where it is
read, with one line naming the field; work whose size follows from several of them (a
simulation: flights × duration × sample rate × LEDs; a bounds map: cells × candidate heights)
estimates the memory it needs before it starts and is refused past :func:`memory_limit_bytes`:

=============================== ===================== ============================================
bound                           value                 where
=============================== ===================== ============================================
:data:`MAX_FLIGHTS`             10 000                ``--flights``, a scenario's ``flights``
:data:`MAX_ROOM_SIDE_M`         1000 m                every side of a testbed's ``room_m``
:data:`MAX_SAMPLE_RATE_HZ`      1 MHz                 the receiver's ``sampling.sample_rate_hz``
:data:`MAX_SAMPLES_PER_WINDOW`  65 536                the receiver's ``sampling.samples_per_window``
:data:`MAX_GRID_CELLS`          1 000 000             ``bounds``: cells of the floor grid (x × y)
memory                          2 GiB                 ``FIREFLY_MEMORY_LIMIT_GIB`` overrides it
=============================== ===================== ============================================
"""

from __future__ import annotations

import numbers
import os

from firefly_vlp.errors import InputError

MAX_FLIGHTS = 10_000
MAX_ROOM_SIDE_M = 1000.0
MAX_SAMPLE_RATE_HZ = 1e6
MAX_SAMPLES_PER_WINDOW = 1 << 16
MAX_GRID_CELLS = 1_000_000
#: The default memory budget of one piece of work (bytes).
MEMORY_LIMIT_BYTES = 2 * 1024**3
MEMORY_LIMIT_ENV = "FIREFLY_MEMORY_LIMIT_GIB"


def memory_limit_bytes() -> int:
    """The memory budget: ``FIREFLY_MEMORY_LIMIT_GIB`` (GiB, a positive number) or 2 GiB."""
    text = os.environ.get(MEMORY_LIMIT_ENV)
    if text is None or not text.strip():
        return MEMORY_LIMIT_BYTES
    try:
        gib = float(text)
    except ValueError:
        gib = float("nan")
    if not gib > 0 or gib == float("inf"):
        raise InputError(f"{MEMORY_LIMIT_ENV}={text!r}: expected a positive number of GiB")
    return int(gib * 1024**3)


def check_memory(what: str, n_bytes: float) -> None:
    """Refuse work ``what`` that needs about ``n_bytes`` if that is past the budget."""
    limit = memory_limit_bytes()
    if n_bytes > limit:
        raise InputError(
            f"{what} needs about {n_bytes / 1024**3:.3g} GiB of memory, more than the limit of "
            f"{limit / 1024**3:.3g} GiB (set {MEMORY_LIMIT_ENV} to change it)"
        )


def check_count(where: str, value: object, maximum: int, *, minimum: int = 1) -> int:
    """``value`` as an int in [minimum, maximum] (numpy integers too), else an InputError."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise InputError(f"{where}: expected a whole number, got {value!r}")
    if not minimum <= int(value) <= maximum:
        raise InputError(f"{where}: must be between {minimum} and {maximum}, got {value!r}")
    return int(value)


def check_seed(where: str, value: object) -> int:
    """A random seed: a whole number >= 0 (numpy's generators refuse negative seeds)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise InputError(f"{where}: a seed must be a whole number, got {value!r}")
    if int(value) < 0:
        raise InputError(f"{where}: a seed must be >= 0, got {value!r}")
    return int(value)


__all__ = [
    "MAX_FLIGHTS",
    "MAX_GRID_CELLS",
    "MAX_ROOM_SIDE_M",
    "MAX_SAMPLES_PER_WINDOW",
    "MAX_SAMPLE_RATE_HZ",
    "MEMORY_LIMIT_BYTES",
    "MEMORY_LIMIT_ENV",
    "check_count",
    "check_memory",
    "check_seed",
    "memory_limit_bytes",
]

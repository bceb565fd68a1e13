"""The floor grid the bound and ambiguity maps share: cell centres over the room's floor at one
height, checked against the size and memory limits, evaluated a chunk of positions at a time.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterator
from dataclasses import replace

import numpy as np

from firefly_vlp.channel import received_power
from firefly_vlp.errors import InputError
from firefly_vlp.layout import height_range
from firefly_vlp.limits import MAX_GRID_CELLS, check_memory
from firefly_vlp.testbed import FloatArray, Testbed


def check_height(testbed: Testbed, height_m: float) -> float:
    """``height_m`` if it is inside the room on the LEDs' lit side (off their plane), else an
    InputError: above floor LEDs facing up, below ceiling LEDs facing down."""
    low, high = height_range(testbed, 0.0, "bounds")
    side = testbed.led_side
    number = isinstance(height_m, numbers.Real) and math.isfinite(height_m)
    if not (
        number
        and (low < height_m if side == 1 else low <= height_m)
        and (height_m <= high if side != -1 else height_m < high)
    ):
        where = {1: "above the LEDs", -1: "below the LEDs", 0: "inside the room"}[side]
        raise InputError(
            f"height_m must be {where} of testbed {testbed.name!r} ({low:g} to {high:g} m), got {height_m!r}"
        )
    return float(height_m)


#: Positions evaluated at once (times the candidate heights for the ambiguity map): bounds the
#: work arrays to tens of MB whatever the grid.
CHUNK_ELEMENTS = 1 << 18

#: Bytes a map needs per cell: the maps, the report's tables and their CSV text, the figures
#: (measured: 232 MB peak resident for a 400 x 400 grid, 130 MB of it the interpreter).
_BYTES_PER_CELL = 1024


def floor_grid(testbed: Testbed, grid_step_m: float) -> tuple[FloatArray, FloatArray]:
    """Cell centres (x (nx,), y (ny,)) covering the room's floor at ``grid_step_m`` spacing;
    at most :data:`~firefly_vlp.limits.MAX_GRID_CELLS` cells, and the memory they need checked."""
    if not (
        isinstance(grid_step_m, numbers.Real)
        and not isinstance(grid_step_m, bool)
        and math.isfinite(grid_step_m)
        and grid_step_m > 0
    ):
        raise InputError(f"grid_step_m must be a positive number, got {grid_step_m!r}")
    room_x, room_y, _ = testbed.room_m
    nx, ny = max(round(room_x / grid_step_m), 1), max(round(room_y / grid_step_m), 1)
    if nx * ny > MAX_GRID_CELLS:
        raise InputError(
            f"grid_step_m {grid_step_m:g} m gives {nx} x {ny} = {nx * ny} cells over the "
            f"{room_x:g} x {room_y:g} m floor, more than {MAX_GRID_CELLS}; take a larger step"
        )
    check_memory(f"a {nx} x {ny} grid at {grid_step_m:g} m", nx * ny * _BYTES_PER_CELL)
    return (np.arange(nx) + 0.5) * room_x / nx, (np.arange(ny) + 0.5) * room_y / ny


def chunks(n: int, size: int) -> Iterator[slice]:
    for start in range(0, n, max(size, 1)):
        yield slice(start, min(start + max(size, 1), n))


def grid_positions(x_m: FloatArray, y_m: FloatArray, height_m: float) -> FloatArray:
    """(ny, nx, 3) positions: rows are y, columns x (the layout of ``pcolormesh(x, y, C)``)."""
    xx, yy = np.meshgrid(x_m, y_m)
    return np.stack([xx, yy, np.full_like(xx, height_m)], axis=-1)


def clipped_cells(testbed: Testbed, x_m: FloatArray, y_m: FloatArray, height_m: float) -> FloatArray:
    """(ny, nx, L) bool: where a level receiver at ``height_m`` over the grid reads LED i at or
    above the receiver's ceiling (:meth:`~firefly_vlp.testbed.Noise.usable`): that reading
    gives no information (:func:`fisher_information` drops it)."""
    power = received_power(testbed, grid_positions(np.asarray(x_m), np.asarray(y_m), height_m))
    return (power > 0) & ~testbed.noise.usable(power)


def with_transmit_power(testbed: Testbed, pt_w: float) -> Testbed:
    """A copy of ``testbed`` whose every LED transmits ``pt_w`` (W)."""
    return replace(testbed, leds=tuple(replace(led, pt_w=pt_w) for led in testbed.leds))

"""Indirect-H's false heights over the floor plane (``firefly bounds``).

Height ambiguity.  Indirect-H (:mod:`~firefly_vlp.localize.indirect_h`) minimises a cost c(h)
over candidate heights.  For four LEDs on one circle (the paper's square) the noiseless c(h)
has, besides the true height, a second zero: the horizontal fix p(h) moves along the line from
the circle's centre, p(h') = s²·p + (1 − s²)·c with s = (h'/h)^((m+1)/(m+3)), and one scalar
equation in h' picks a point whose parallel-model powers equal the true ones exactly — a twin
position no estimator can tell from the truth by the powers of a level receiver alone.
:func:`height_ambiguity` sweeps c(h) with Indirect-H's own sweep (:func:`indirect_h_costs`) on
noiseless powers,
refines every interior local minimum, and flags a position when a minimum at least
``min_separation_m`` from the global one costs at most ``factor`` × the global cost plus
``residual_tolerance_m``² (an RMS distance misfit below the tolerance: indistinguishable from
the truth at that ranging precision).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

from firefly_vlp.analysis.floor_grid import CHUNK_ELEMENTS, check_height, chunks, floor_grid, grid_positions
from firefly_vlp.channel import received_power
from firefly_vlp.errors import InputError
from firefly_vlp.layout import height_range
from firefly_vlp.localize.indirect_h import IndirectHParams, candidate_heights, indirect_h_costs
from firefly_vlp.testbed import FloatArray, Testbed


@dataclass(frozen=True, kw_only=True)
class AmbiguitySettings:
    """How :func:`height_ambiguity` sweeps and what it calls ambiguous (see the module docstring).

    ``step_m``: coarse sweep step (5 mm), each interior local minimum then refined 100× finer,
    twice; ``min_separation_m``: a second minimum must lie at least this far from the global one
    (5 cm); ``factor``: the "small factor" on the global minimum's cost (10);
    ``residual_tolerance_m``: RMS distance misfit under which a false minimum is as good as the
    truth (0.1 mm: the layout's own twins; raise it to the ranging noise to see where noise can
    make Indirect-H pick the wrong height).
    """

    step_m: float = 0.005
    min_separation_m: float = 0.05
    factor: float = 10.0
    residual_tolerance_m: float = 1e-4

    def __post_init__(self) -> None:
        for name in ("step_m", "min_separation_m", "factor", "residual_tolerance_m"):
            value = getattr(self, name)
            if not (isinstance(value, numbers.Real) and math.isfinite(value) and float(value) > 0):
                raise InputError(f"ambiguity {name} must be a positive number, got {value!r}")
        if self.factor < 1:
            raise InputError(f"ambiguity factor must be >= 1, got {self.factor!r}")


@dataclass(frozen=True)
class HeightAmbiguity:
    """Where Indirect-H's noiseless cost has a false height: ``ambiguous`` (ny, nx) bool,
    ``false_height_m`` (ny, nx) the best false minimum's height (NaN where there is none),
    ``false_residual_m`` (ny, nx) its RMS distance misfit sqrt(c) (NaN where none), on cell
    centres ``x_m`` (nx,), ``y_m`` (ny,) at the true height ``height_m``."""

    testbed_name: str
    height_m: float
    x_m: FloatArray
    y_m: FloatArray
    ambiguous: np.ndarray
    false_height_m: FloatArray
    false_residual_m: FloatArray
    led_positions_m: FloatArray
    settings: AmbiguitySettings

    @property
    def fraction(self) -> float:
        """Share of the grid flagged ambiguous."""
        return float(np.mean(self.ambiguous))


def _refine_minima(
    testbed: Testbed, power_w: FloatArray, heights_m: FloatArray, step_m: float, low_m: float, top_m: float
) -> tuple[FloatArray, FloatArray]:
    """Heights and costs of eq. 6 minima refined from (k,) starting heights, powers (k, L)."""
    h = heights_m
    cost = np.full(len(h), np.inf)
    for _ in range(2):  # each pass narrows the bracket 50×: 5 mm -> 0.1 mm -> 2 µm
        grid = np.clip(h[:, None] + np.linspace(-step_m, step_m, 101), low_m, top_m)
        c, _ = indirect_h_costs(testbed, power_w, grid)
        best = np.argmin(c, axis=-1)
        h, cost = grid[np.arange(len(h)), best], c[np.arange(len(h)), best]
        step_m = step_m / 50
    return h, cost


def _ambiguity_chunk(
    testbed: Testbed, positions: FloatArray, heights: FloatArray, s: AmbiguitySettings
) -> tuple[np.ndarray, FloatArray, FloatArray, np.ndarray]:
    """For positions (n, 3): ambiguous (n,), the false minimum's height and cost (n,), and
    whether at least three LEDs are usable (n,)."""
    power = received_power(testbed, positions)  # level receiver: the parallel model is exact
    usable = testbed.noise.usable(power)
    # Indirect-H's own range: its grid's lowest candidate to the far end of the lit side.
    margin = IndirectHParams(step_m=s.step_m).min_height_m
    low, top = float(heights[0]), height_range(testbed, margin, "bounds")[1]
    cost, _ = indirect_h_costs(testbed, power, heights)  # (n, H)
    inner = cost[:, 1:-1]
    is_min = np.isfinite(inner) & (inner <= cost[:, :-2]) & (inner <= cost[:, 2:])
    rows, cols = np.nonzero(is_min)
    n = len(positions)
    false_h, false_c = np.full(n, np.nan), np.full(n, np.inf)
    ambiguous = np.zeros(n, dtype=bool)
    if rows.size:
        h_min, c_min = _refine_minima(testbed, power[rows], heights[cols + 1], s.step_m, low, top)
        for k in np.unique(rows):
            mine = rows == k
            hk, ck = h_min[mine], c_min[mine]
            g = int(np.argmin(ck))
            others = np.abs(hk - hk[g]) >= s.min_separation_m
            if not others.any():
                continue
            j = int(np.argmin(np.where(others, ck, np.inf)))
            false_h[k], false_c[k] = hk[j], ck[j]
            ambiguous[k] = ck[j] <= s.factor * ck[g] + s.residual_tolerance_m**2
    return ambiguous, false_h, false_c, usable.sum(-1) >= 3


def height_ambiguity(
    testbed: Testbed, height_m: float, settings: AmbiguitySettings | None = None, *, grid_step_m: float = 0.1
) -> HeightAmbiguity:
    """Flag the grid positions at ``height_m`` whose Indirect-H cost has a false height minimum."""
    height_m = check_height(testbed, height_m)
    s = settings or AmbiguitySettings()
    x, y = floor_grid(testbed, grid_step_m)
    positions = grid_positions(x, y, height_m).reshape(-1, 3)
    heights, _ = candidate_heights(testbed, IndirectHParams(step_m=s.step_m))  # Indirect-H's own grid
    n = len(positions)
    false_h, false_c = np.full(n, np.nan), np.full(n, np.inf)
    ambiguous, enough = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
    for part in chunks(n, CHUNK_ELEMENTS // len(heights)):
        found = _ambiguity_chunk(testbed, positions[part], heights, s)
        ambiguous[part], false_h[part], false_c[part], enough[part] = found
    shape = (len(y), len(x))
    with np.errstate(invalid="ignore"):
        residual = np.sqrt(false_c)
    return HeightAmbiguity(
        testbed_name=testbed.name,
        height_m=height_m,
        x_m=x,
        y_m=y,
        ambiguous=(ambiguous & enough).reshape(shape),
        false_height_m=np.where(enough, false_h, np.nan).reshape(shape),
        false_residual_m=np.where(enough & np.isfinite(residual), residual, np.nan).reshape(shape),
        led_positions_m=testbed.led_positions_m,
        settings=s,
    )

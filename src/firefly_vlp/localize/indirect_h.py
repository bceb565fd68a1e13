"""Indirect-H (2D+H), Plets et al. 2019: sweep the height, keep the best 3D fit.

For each candidate height h (1 mm over the room's height on the LEDs' lit side by default) the parallel-model
distances d_i(h) (channel eq. 3) give horizontal ranges r_i² = d_i² − (h − z_i)², a linear 2D
least-squares fix p(h) (trilateration eq. 5), and a cost::

    c(h) = mean_i (d_i(h) − |x_i − (p(h), h)|)²                                  (eq. 6)

The estimate is (p(h*), h*) with h* = argmin c.  The *fast search* sweeps a coarse grid first and
then the fine grid within one coarse step of each of the ``candidates`` lowest local minima of
the coarse costs: c(h) can have more than one minimum (four LEDs on one circle, as in the
paper's square, admit false height minima), and refining only the lowest coarse point can
land in the wrong one.  One evaluation is one candidate height (all LEDs).

Stateless, so trivially causal, and vectorised over epochs and heights: every candidate lies
on the lit side of every LED (above floor LEDs, below ceiling ones), so the LEDs that enter an
epoch's fix are the same at each of its heights, and eq. 5 reduces to one 2 × L matrix per epoch
applied to r²(h) at every h (see ``_sweep_gain``).
Epochs are swept a few at a time so that the work arrays stay a few MB on any flight.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass, field

import numpy as np

from firefly_vlp.channel import parallel_distance, total_power_w
from firefly_vlp.errors import InputError
from firefly_vlp.layout import height_range, parallel_side
from firefly_vlp.localize.base import Estimates, estimates_from_fixes
from firefly_vlp.localize.streaming import EpochwiseStreaming
from firefly_vlp.localize.trilateration import linear_ls_gain
from firefly_vlp.log import FlightLog
from firefly_vlp.testbed import FloatArray, Testbed


@dataclass(frozen=True, kw_only=True)
class IndirectHParams:
    """Sweep settings: fine step, and the fast search's coarse step (None: exhaustive)."""

    step_m: float = 0.001
    coarse_step_m: float | None = None
    #: Lowest candidate height above the LED plane (m); the parallel model needs h > 0.
    min_height_m: float = 0.001
    #: Fast search: how many of the lowest coarse local minima are refined.
    candidates: int = 3

    def __post_init__(self) -> None:
        if not self.step_m > 0:
            raise InputError(f"indirect-h step_m must be positive, got {self.step_m}")
        if self.coarse_step_m is not None and not self.coarse_step_m > self.step_m:
            raise InputError("indirect-h coarse_step_m must exceed step_m")
        if self.candidates < 1:
            raise InputError(f"indirect-h candidates must be >= 1, got {self.candidates}")
        if not self.min_height_m > 0:
            raise InputError(f"indirect-h min_height_m must be positive, got {self.min_height_m}")


#: Candidate heights × epochs evaluated at once: bounds the (chunk, H, L) work arrays to a few MB
#: whatever the flight's length (2000 heights: 32 epochs a chunk).
_CHUNK_EVALUATIONS = 1 << 16


def _sweep(
    testbed: Testbed,
    scale: FloatArray,
    ok: np.ndarray,
    heights_m: FloatArray,
    reference_m: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray]:
    """Costs (n, H) and fixes (n, H, 2) of eq. 6 for every epoch and candidate height (H,) or (n, H).

    ``scale`` (n, L) and ``reference_m`` (H, L) or (n, H, L): eq. 3's distances factored as
    d_i(h) = scale_i · reference_i(h) (:func:`_distance_scale`, :func:`_reference_distance`,
    computed here when not given), ``scale`` 0 for the LEDs that do not enter; ``ok`` (n, L):
    the LEDs that enter.
    """
    from firefly_vlp.localize.compiled import sweep  # numba: imported on first use

    anchors = testbed.led_positions_m
    h = np.asarray(heights_m, dtype=float)
    h = h[None, :] if h.ndim == 1 else h  # (1 or n, H)
    if reference_m is None:
        reference_m = _reference_distance(testbed, h)
    reference = np.asarray(reference_m, dtype=float)
    reference = reference[None] if reference.ndim == 2 else reference  # (1 or n, H, L)
    n = len(scale)
    cost, xy = np.empty((n, h.shape[1])), np.empty((n, h.shape[1], 2))
    gain = linear_ls_gain(anchors[:, :2], ok)  # (n, 2, L), eq. 5
    sweep.sweep_rows(
        np.ascontiguousarray(scale, dtype=float),
        np.ascontiguousarray(ok),
        np.ascontiguousarray(h),
        np.ascontiguousarray(reference),
        np.ascontiguousarray(gain),
        anchors,
        _shoulders(testbed),
        cost,
        xy,
    )
    return cost, xy


def _shoulders(testbed: Testbed) -> FloatArray:
    """The LEDs' orders and pattern shoulders (2, L), as the sweep kernels take them."""
    return np.stack([testbed.lambertian_orders, testbed.pattern_shapes])


def _lambertian_part(testbed: Testbed) -> Testbed:
    """``testbed`` with its LEDs' pattern shoulders taken off (channel ``led_pattern``): the
    Lambertian part whose eq. 3 factors as d(P, h) = s·d(K, h); the sweeps refine each
    shouldered LED's distance at each height from it (``channel.shouldered_distance``)."""
    if not testbed.pattern_shapes.any():
        return testbed
    return _shoulder_free(testbed)


@functools.lru_cache(maxsize=8)
def _shoulder_free(testbed: Testbed) -> Testbed:
    leds = tuple(dataclasses.replace(led, pattern_shape=0.0) for led in testbed.leds)
    return dataclasses.replace(testbed, leds=leds)


def _reference_distance(testbed: Testbed, heights_m: FloatArray) -> FloatArray:
    """Eq. 3 at the heights (...) for the reference powers K_i (the channel's scale, as a line of
    sight: the reading of it adds the diffuse term, eq. 1b), of the LEDs' Lambertian part
    (:func:`_lambertian_part`): (..., L)."""
    reference_w = total_power_w(testbed.power_constants_w, testbed.diffuse_powers_w)
    return parallel_distance(_lambertian_part(testbed), reference_w, heights_m)


def _distance_scale(
    testbed: Testbed,
    power_w: FloatArray,
    reference_height_m: float,
    reference_m: FloatArray,
    keep: np.ndarray,
) -> tuple[FloatArray, np.ndarray]:
    """Each reading's eq. 3 distance per unit reference distance, the same at every height, and
    the LEDs that enter: (n, L) each.

    Eq. 3 is a power law in the power, d ∝ Pr^(−1/(m+3)), so d(Pr, h) = s·d(K, h) with
    s = d(Pr, h0) / d(K, h0) for any h0: a sweep needs the channel's inversion once per epoch
    and once per candidate height, not once per pair.  ``reference_m`` (L,) is d(K, h0); the
    LEDs that enter are those ``keep`` (1 or n, L) with a finite scale, and the others' scale
    is 0 (:func:`~firefly_vlp.localize.compiled.sweep.distance_scale_rows`).  Of the LEDs'
    Lambertian part (:func:`_lambertian_part`): a pattern with a shoulder is no power law, and
    the sweep refines such an LED's distance at each height.
    """
    from firefly_vlp.localize.compiled import model, sweep  # numba: imported on first use
    from firefly_vlp.localize.trilateration import TINY_W

    power = np.ascontiguousarray(power_w, dtype=float)
    scale, ok = np.empty(power.shape), np.empty(power.shape, dtype=bool)
    sweep.distance_scale_rows(
        model.model_arrays(_lambertian_part(testbed), TINY_W),
        power,
        float(reference_height_m),
        np.ascontiguousarray(reference_m, dtype=float),
        np.ascontiguousarray(np.atleast_2d(keep), dtype=bool),
        scale,
        ok,
    )
    return scale, ok


def _best(cost: FloatArray, xy: FloatArray, heights_m: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The lowest cost (n,) of each row and its fix (n, 3); the first one where costs tie."""
    rows = np.arange(len(cost))
    k = np.argmin(cost, axis=-1)
    h = np.broadcast_to(heights_m, cost.shape)[rows, k]
    return cost[rows, k], np.concatenate([xy[rows, k], h[:, None]], axis=-1)


#: The most candidate heights a sweep may have (a bound on its memory, whatever the room).
MAX_CANDIDATE_HEIGHTS = 1_000_000


def candidate_heights(testbed: Testbed, params: IndirectHParams) -> tuple[FloatArray, FloatArray | None]:
    """The fine grid (H,) of candidate heights (m, testbed frame) and the fast search's coarse one.

    The candidates span the receiver's side of the LED plane (:func:`~firefly_vlp.layout.height_range`:
    above floor LEDs facing up, below ceiling LEDs facing down), ``min_height_m`` off it; at most
    :data:`MAX_CANDIDATE_HEIGHTS` of them.
    """
    parallel_side(testbed, "indirect-h")
    low, high = height_range(testbed, params.min_height_m, "indirect-h")
    if (high - low) / params.step_m > MAX_CANDIDATE_HEIGHTS:
        raise InputError(
            f"indirect-h: step_m {params.step_m:g} m gives more than {MAX_CANDIDATE_HEIGHTS} candidate "
            f"heights over the {high - low:g} m the receiver can be in; take a larger step"
        )
    fine = np.arange(low, high + params.step_m / 2, params.step_m)
    if params.coarse_step_m is None:
        return fine, None
    return fine, np.arange(fine[0], high + params.step_m / 2, params.coarse_step_m)


def _refinement_offsets(params: IndirectHParams) -> FloatArray:
    """The fine steps within one coarse step either side of a coarse minimum (m)."""
    assert params.coarse_step_m is not None
    half = round(params.coarse_step_m / params.step_m)
    return np.arange(-half, half + 1, dtype=float) * params.step_m


def sweep_evaluations(testbed: Testbed, params: IndirectHParams) -> int:
    """Candidate heights evaluated per fix: the fine grid, or the coarse grid plus the refinements."""
    fine, coarse = candidate_heights(testbed, params)
    if coarse is None:
        return len(fine)
    return len(coarse) + params.candidates * len(_refinement_offsets(params))


def _fix_chunk(
    testbed: Testbed, scale: FloatArray, ok: np.ndarray, params: IndirectHParams, setup: _SweepSetup
) -> tuple[FloatArray, FloatArray]:
    """Best cost (n,) and fix (n, 3) of a few epochs: the exhaustive or the fast search, on
    ``setup``'s grids (:func:`_sweep_setup`)."""
    if params.coarse_step_m is None:
        cost, xy = _sweep(testbed, scale, ok, setup.grid_m, setup.grid_reference_m)
        return _best(cost, xy, setup.grid_m)
    # The coarse sweep, its lowest local minima and their refinement, row by row in one kernel.
    from firefly_vlp.localize.compiled import sweep  # numba: imported on first use

    assert setup.refine_m is not None and setup.refine_reference_m is not None
    n = len(scale)
    cost, pos = np.empty(n), np.empty((n, 3))
    sweep.fast_search_rows(
        testbed.led_positions_m,
        np.ascontiguousarray(scale, dtype=float),
        np.ascontiguousarray(ok, dtype=bool),
        np.ascontiguousarray(linear_ls_gain(setup.anchors_xy_m, ok)),
        setup.grid_m,
        setup.grid_reference_m,
        setup.refine_m,
        setup.refine_reference_m,
        params.candidates,
        setup.shoulders,
        cost,
        pos,
    )
    return cost, pos


def indirect_h_costs(
    testbed: Testbed, power_w: FloatArray, heights_m: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Indirect-H's cost c(h) (eq. 6 of indirect_h, m²) and its fix (m) at every candidate height.

    ``power_w`` (n, L); ``heights_m`` (H,) or (n, H), all above the LEDs.  Returns costs (n, H)
    (inf where there is no fix) and fixes (n, H, 3).  The same distance scaling, LED selection
    and sweep as :func:`indirect_h_fix` (for studying the cost curve itself, e.g. its false minima).
    """
    power = np.atleast_2d(np.asarray(power_w, dtype=float))
    heights = np.asarray(heights_m, dtype=float)
    heights_2d = np.atleast_2d(heights)  # (1 or n, H)
    reference_ok = np.all(np.isfinite(_reference_distance(testbed, heights_2d)), axis=1)  # (1 or n, L)
    h0 = float(heights.max())
    keep = testbed.noise.usable(power) & reference_ok
    scale, ok = _distance_scale(testbed, power, h0, _reference_distance(testbed, np.asarray(h0)), keep)
    cost, xy = _sweep(testbed, scale, ok, heights)
    h = np.broadcast_to(heights_2d, cost.shape)
    return cost, np.concatenate([xy, h[..., None]], axis=-1)


@dataclass(frozen=True)
class _SweepSetup:
    """What a sweep needs besides the powers, the same at every epoch (built once per testbed
    and settings: a streaming epoch would otherwise spend most of its time here)."""

    fine_m: FloatArray  # the fine grid of candidate heights
    grid_m: FloatArray  # the grid swept first: fine (exhaustive) or coarse (fast search)
    grid_reference_m: FloatArray  # eq. 3 at the reference powers on that grid
    reference_height_m: float  # the candidate farthest from the LED plane
    reference_m: FloatArray  # (L,) eq. 3 at the reference powers there
    ends_ok: np.ndarray  # (L,) LEDs with finite distances at both ends of the fine grid
    evaluations: int  # per fix
    #: The fast search's fine heights about each coarse one (H, R) and eq. 3 at the reference
    #: powers there (H, R, L) (:func:`~firefly_vlp.localize.compiled.sweep.refinement_grid`;
    #: about twice the fine grid's size); None for the exhaustive sweep.
    refine_m: FloatArray | None
    refine_reference_m: FloatArray | None
    shoulders: FloatArray  # (2, L) the LEDs' orders and shoulders (:func:`_shoulders`)
    anchors_xy_m: FloatArray  # (L, 2) the LEDs' horizontal positions, contiguous


#: The last (testbed, settings, setup) :func:`_sweep_setup` gave: a streamed epoch asks again for
#: the same objects, and this finds them by identity (hashing a testbed costs more than a sweep's
#: set-up around its kernel).
_last_setup: list[tuple[Testbed, IndirectHParams, _SweepSetup]] = []


def _sweep_setup(testbed: Testbed, params: IndirectHParams) -> _SweepSetup:
    """The :class:`_SweepSetup` of ``testbed`` and ``params`` (cached; never written, and left
    writable: the compiled kernels take one kind of array, and a read-only one would be
    compiled again for it)."""
    if _last_setup and _last_setup[0][0] is testbed and _last_setup[0][1] is params:
        return _last_setup[0][2]
    setup = _built_setup(testbed, params)
    _last_setup[:] = [(testbed, params, setup)]
    return setup


@functools.lru_cache(maxsize=32)
def _built_setup(testbed: Testbed, params: IndirectHParams) -> _SweepSetup:
    """:func:`_sweep_setup`, cached by value."""
    fine, coarse = candidate_heights(testbed, params)
    grid = fine if coarse is None else coarse
    # Any height gives the same scale; the one farthest from the LED plane is the best conditioned.
    h0 = float(fine[-1] if testbed.led_side == 1 else fine[0])
    ends = _reference_distance(testbed, fine[[0, -1]])  # (2, L)
    refine = refine_reference = None
    if coarse is not None:
        from firefly_vlp.localize.compiled import model, sweep  # numba: imported on first use
        from firefly_vlp.localize.trilateration import TINY_W

        offsets = _refinement_offsets(params)
        top = height_range(testbed, params.min_height_m, "indirect-h")[1]
        refine = np.empty((len(grid), len(offsets)))
        refine_reference = np.empty((len(grid), len(offsets), testbed.n_leds))
        sweep.refinement_grid(
            model.model_arrays(_lambertian_part(testbed), TINY_W),
            grid,
            offsets,
            float(fine[0]),
            top,
            refine,
            refine_reference,
        )
    return _SweepSetup(
        fine_m=fine,
        grid_m=grid,
        grid_reference_m=_reference_distance(testbed, grid),
        reference_height_m=h0,
        reference_m=_reference_distance(testbed, np.asarray(h0)),
        ends_ok=np.all(np.isfinite(ends), axis=0),
        evaluations=sweep_evaluations(testbed, params),
        refine_m=refine,
        refine_reference_m=refine_reference,
        shoulders=_shoulders(testbed),
        anchors_xy_m=np.ascontiguousarray(testbed.led_positions_m[:, :2]),
    )


def indirect_h_fix(
    testbed: Testbed,
    power_w: FloatArray,
    params: IndirectHParams | None = None,
    *,
    usable: np.ndarray | None = None,
) -> tuple[FloatArray, np.ndarray]:
    """Indirect-H positions (n, 3) and evaluations per epoch (n,) from powers (n, L).

    Epochs with fewer than three usable LEDs give NaN and zero evaluations.  Epochs are swept a
    chunk at a time (``_CHUNK_EVALUATIONS`` candidate heights × epochs), so memory stays bounded.
    ``usable`` (n, L) is the readings' ``Noise.usable`` when the caller has it.
    """
    params = params or IndirectHParams()
    power_w = np.atleast_2d(np.asarray(power_w, dtype=float))
    if usable is None:
        usable = testbed.noise.usable(power_w)
    setup = _sweep_setup(testbed, params)
    # Every candidate lies on the LEDs' lit side and d(K, h) grows with the distance to their
    # plane, so a distance finite at the lowest and the highest candidate is finite at all of
    # them: the LEDs that enter are the same at every height.
    scale, ok = _distance_scale(
        testbed, power_w, setup.reference_height_m, setup.reference_m, usable & setup.ends_ok
    )

    n = len(power_w)
    per_chunk = max(1, _CHUNK_EVALUATIONS // setup.evaluations)
    if 0 < n <= per_chunk:  # one chunk (a streamed epoch): its arrays as the kernel fills them
        cost, pos = _fix_chunk(testbed, scale, ok, params, setup)
    else:
        cost, pos = np.full(n, np.inf), np.full((n, 3), np.nan)
        for part in (slice(lo, lo + per_chunk) for lo in range(0, n, per_chunk)):
            cost[part], pos[part] = _fix_chunk(testbed, scale[part], ok[part], params, setup)
    good = np.isfinite(cost) & (usable.sum(-1) >= 3)
    pos = np.where(good[:, None], pos, np.nan)
    return pos, np.where(good, setup.evaluations, 0)


@dataclass(frozen=True, kw_only=True)
class IndirectH:
    """The Indirect-H localizer (see the module docstring)."""

    params: IndirectHParams = field(default_factory=IndirectHParams)
    name: str = "indirect-h"

    def locate(self, log: FlightLog) -> Estimates:
        pos, evals = indirect_h_fix(log.testbed, log.require("power", by=self.name)[0].values, self.params)
        return estimates_from_fixes(log, pos, evals)

    def streaming(self, testbed: Testbed, takeoff_height_m: float | None = None) -> EpochwiseStreaming:
        """Memoryless: each epoch's fix by :func:`indirect_h_fix` on its readings alone."""
        fix = functools.partial(indirect_h_fix, testbed, params=self.params)
        return EpochwiseStreaming(testbed, self.name, lambda power, usable: fix(power, usable=usable))

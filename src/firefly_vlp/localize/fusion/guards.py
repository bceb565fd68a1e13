"""The fusion filter's guards: the barometer's suspect spells, re-anchoring, the LEDs'
arbitration, and the divergence test of the horizontal state.

Barometer (see ``FusionParams.baro_reanchor_after``): a sample that fails the gate opens a
*suspect* spell in which barometer samples are held out (their innovations kept).  The spell
ends as a transient once ``baro_clear_after`` samples in a row pass the gate and lie nearer the
filter's height than the spell's own level; after ``baro_reanchor_after`` samples, the LEDs
arbitrate (:func:`explains_better`) between a height that ran off (:func:`height_reset`) and a
step in the barometer's zero (:func:`reanchor`).  On the take-off pad, samples below it are
dropped, unless as many in a row say the zero stepped on the pad.

Steps are also told early, by :class:`StepDetector` (see ``FusionParams.baro_step_after``): a
jump in the innovations that keeps its new level while the accelerometer is quiet is a step in
the zero, whatever the phase of flight, measured as the difference of the levels either side
of it.  Resting on the pad, where the height is known, a short run off the gate is one
(:meth:`BarometerGuard.resting`).
"""

from __future__ import annotations

import math
import statistics
from collections import deque
from enum import Enum

import numpy as np

from firefly_vlp.localize.fusion.init import fixes_at
from firefly_vlp.localize.fusion.models import B, W
from firefly_vlp.localize.fusion.params import FusionParams
from firefly_vlp.testbed import Testbed

_CHI2_2DOF_999 = 13.8155


class Verdict(Enum):
    """What to do with one barometer sample."""

    USE = "use"  # take it in
    DROP = "drop"  # hold it out
    REANCHOR = "reanchor"  # the run of innovations is a step in the barometer's zero
    ARBITRATE = "arbitrate"  # a long spell: the LEDs decide between a step and a height gone off


class BarometerGuard:
    """The barometer's current suspect spell and its run below the take-off pad.

    Its memory is at most ``baro_reanchor_after`` innovations, whatever the flight's length.
    """

    def __init__(self, prm: FusionParams) -> None:
        self.params = prm
        self.suspect: list[float] = []  # innovations of the current suspect spell
        self.cleared = 0  # samples in a row back inside the gate during it
        self.below_pad: list[float] = []  # innovations of the samples dropped below the pad

    @property
    def spell_open(self) -> bool:
        """Is a suspect spell open (the fix then "degraded")?"""
        return bool(self.suspect)

    def below_the_pad(self, innovation: float) -> tuple[Verdict, list[float]]:
        """A sample that puts the drone below the pad it sits on: the spin-up dip, dropped,
        unless it lasts as long as a suspect spell: then the zero stepped on the pad."""
        self.below_pad.append(innovation)
        if len(self.below_pad) >= self.params.baro_reanchor_after:
            run, self.below_pad = self.below_pad, []
            return Verdict.REANCHOR, run
        return Verdict.DROP, []

    def resting(self, innovation: float, inside: bool) -> tuple[Verdict, list[float]]:
        """A sample while the drone rests on its pad (its height known): off the gate,
        ``pad_reanchor_after`` in a row are a step in the zero; inside, it is used."""
        if inside:
            self.below_pad = []
            return Verdict.USE, []
        self.below_pad.append(innovation)
        if len(self.below_pad) >= self.params.pad_reanchor_after:
            run, self.below_pad = self.below_pad, []
            return Verdict.REANCHOR, run
        return Verdict.DROP, []

    def screen(self, innovation: float, inside: bool) -> tuple[Verdict, list[float]]:
        """A sample at or above the pad, ``inside`` the innovation gate or not: its verdict and,
        for a long spell, the spell's innovations."""
        prm = self.params
        self.below_pad = []
        if self.suspect:
            # Back only if nearer the filter's height than the spell's own level: the gate alone
            # widens as the filter coasts, and would let a step in the zero through in the end.
            back = inside and abs(innovation) < abs(innovation - float(np.median(self.suspect)))
            self.suspect.append(innovation)
            self.cleared = self.cleared + 1 if back else 0
            if len(self.suspect) >= prm.baro_reanchor_after:
                run, self.suspect, self.cleared = self.suspect, [], 0
                return Verdict.ARBITRATE, run
            if self.cleared < prm.baro_clear_after:
                return Verdict.DROP, []
            self.suspect, self.cleared = [], 0  # a transient, over: this sample is used again
            return Verdict.USE, []
        if not inside:
            self.suspect = [innovation]
            return Verdict.DROP, []
        return Verdict.USE, []


class StepDetector:
    """The barometer's step detector (``FusionParams.baro_step_after``): a jump in the
    innovations, watched for a few samples, is a step in the zero if it keeps its level.

    Its memory is a few innovations, whatever the flight's length.
    """

    def __init__(self, prm: FusionParams) -> None:
        self.params = prm
        self.recent: deque[float] = deque(maxlen=5)  # the latest innovations taken in
        self.watch: list[float] = []  # innovations held out since a jump
        self.watch_t = math.nan

    @property
    def watching(self) -> bool:
        return bool(self.watch)

    def forget(self) -> None:
        """Start afresh (after samples the filter did not take: the propwash dip's)."""
        self.recent.clear()
        self.watch = []

    def shift(self, change_m: float) -> None:
        """The filter's predicted barometer reading (z + b) moved by ``change_m`` without a
        sample (a re-anchoring, a height reset): the innovations kept are moved with it, so that
        the change is not taken for a jump in the next sample's innovation.

        Without this, on t5 with a +0.5 m step in the climb, each re-anchoring by the suspect
        spell's arbitration was followed 0.2 s later by a "step" of the opposite sign that undid
        it (the kept innovations were those from before it), four times over 7 s."""
        self.recent = deque((v - change_m for v in self.recent), maxlen=self.recent.maxlen)
        self.watch = [v - change_m for v in self.watch]

    def take(self, innovation: float, t_s: float, knock_t_s: float) -> tuple[bool, float]:
        """One sample's innovation: (held out, the step found or 0).  ``knock_t_s``: the latest
        time the accelerometer read beyond ``knock_mps2``."""
        prm = self.params
        if prm.baro_step_after <= 0:
            return False, 0.0
        if self.watch:
            self.watch.append(innovation)
            if len(self.watch) < prm.baro_step_after:
                return True, 0.0
            after = np.array(self.watch)
            before = float(np.median(list(self.recent)[-3:]))
            # The first samples after the jump against the last before: over those few tenths
            # of a second the height the innovations are taken against has coasted least.
            jump = float(np.median(after[:3])) - before
            kept = bool(np.all(np.abs(after - before) > prm.baro_jump_trigger_m))
            quiet = not knock_t_s >= self.watch_t - prm.max_hold_s
            self.watch = []
            self.recent.clear()
            if (
                quiet
                and kept
                and abs(jump) >= prm.baro_jump_m
                and float(np.ptp(after)) <= prm.baro_step_spread_m
            ):
                self.recent.extend(after - jump)
                return True, jump
            return False, 0.0
        if len(self.recent) >= 3 and abs(innovation - _median_of(self.recent)) > prm.baro_jump_trigger_m:
            self.watch, self.watch_t = [innovation], t_s
            return True, 0.0
        self.recent.append(innovation)
        return False, 0.0


def _median_of(values: deque[float]) -> float:
    """``np.median`` of a few floats, bit for bit (the middle value, or the mean of the two
    middle ones, NaN if any is: ``statistics.median``'s rule), at every barometer sample
    without numpy's overhead on five values (~20 µs) or a compiled call's (~3 µs)."""
    return math.nan if any(v != v for v in values) else float(statistics.median(values))


def climb_step(readings: deque[float], offset_m: float, coast_z_m: float, prm: FusionParams) -> float:
    """The step in the barometer's zero seen at the end of the accelerometer's coast from the
    pad (``FusionParams.climb_check``): the barometer's height (the median of the last
    ``readings`` less the offset ``offset_m``) less the accelerometer's ``coast_z_m``, if at
    least ``baro_jump_m``; else 0."""
    level = float(np.median(np.fromiter(readings, dtype=float))) - offset_m - coast_z_m
    return level if abs(level) >= prm.baro_jump_m else 0.0


def reanchor(
    x: np.ndarray, cov: np.ndarray, innovations: list[float], prm: FusionParams
) -> tuple[np.ndarray, np.ndarray]:
    """A step in the barometer's zero, measured by a run of its innovations: the run's first
    half measures it best, as the height they are taken against has coasted least then."""
    first = innovations[: len(innovations) // 2]
    x, cov = x.copy(), cov.copy()
    x[B] += float(np.median(first))
    cov[B, B] += prm.baro_std_m**2 / len(first)
    return x, cov


def height_reset(x: np.ndarray, cov: np.ndarray, z_m: float, std_m: float) -> tuple[np.ndarray, np.ndarray]:
    """The height set to the barometer's, z = reading − e (e the barometer's error the state
    holds: b, or b + w with the wander; σ ``std_m`` for the reading), its speed zeroed (spread
    0.3 m/s).  The new height is that function of the barometer's error states, so its
    covariance is theirs, against them: var z = σ² + var e and cov(z, s) = −cov(e, s) for
    every other state s (the old height's correlations go with it; zeroing them instead left
    the covariance indefinite wherever b was correlated with the position or the LEDs'
    states), so that the barometer's predicted reading z + e is as uncertain as the reading."""
    x = x.copy()
    x[2], x[5] = z_m, 0.0
    cov = cov.copy()
    wander = len(x) > W
    # cov(z, ·) = −cov(e, ·), with the states as they are.
    against = -(cov[B] + cov[W]) if wander else -cov[B]
    against[[2, 5]] = 0.0
    cov[[2, 5], :] = 0.0
    cov[:, [2, 5]] = 0.0
    cov[2, :] = against
    cov[:, 2] = against
    var_e = -(against[B] + against[W]) if wander else -against[B]
    cov[2, 2], cov[5, 5] = std_m**2 + var_e, 0.3**2
    return x, cov


def explains_better(
    testbed: Testbed,
    z_m: float,
    other_z_m: float,
    power: np.ndarray,
    usable: np.ndarray,
    attitude: np.ndarray,
) -> bool:
    """Does height ``z_m`` explain an epoch's powers better than ``other_z_m``?

    Compares the costs of the epoch's Firefly 2D solve (tilt-aware ML) at the two heights.
    """
    _, _, cost = fixes_at(testbed, np.array([z_m, other_z_m]), power, usable, attitude)
    return bool(np.isfinite(cost[0]) and (not np.isfinite(cost[1]) or cost[0] < cost[1]))


def outside_ellipse(fix: np.ndarray, x: np.ndarray, cov: np.ndarray, fix_std_m: float) -> bool:
    """Is ``fix`` outside the 99.9 % ellipse of the filter's horizontal position (widened by
    the fix's own uncertainty)?  Epochs in a row of it are a sign the filter is lost."""
    if not np.all(np.isfinite(fix)):
        return False
    d = fix - x[:2]
    s = cov[:2, :2] + fix_std_m**2 * np.eye(2)
    return float(d @ np.linalg.solve(s, d)) > _CHI2_2DOF_999


__all__ = [
    "BarometerGuard",
    "StepDetector",
    "Verdict",
    "climb_step",
    "explains_better",
    "height_reset",
    "outside_ellipse",
    "reanchor",
]

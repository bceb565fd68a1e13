"""``FusionFilter``: fusion's streaming form, the recursive state taking one sample at a time.

Every sample predicts the state to its time (:func:`~firefly_vlp.localize.fusion.models.predict`,
the acceleration held while fresh: :mod:`~firefly_vlp.localize.inputs`), then updates it with
its own measurement model; a power epoch reports an estimate.  The batch path
(:meth:`~firefly_vlp.localize.fusion.Fusion.run`) is the replay of this filter over a log.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from firefly_vlp.layout import height_range, parallel_side
from firefly_vlp.localize.base import (
    STATUS_DEGRADED,
    STATUS_NONE,
    STATUS_OK,
    check_layout,
    weak_geometry,
)
from firefly_vlp.localize.fusion.guards import (
    BarometerGuard,
    StepDetector,
    Verdict,
    explains_better,
    height_reset,
    outside_ellipse,
    reanchor,
)
from firefly_vlp.localize.fusion.init import fix_xy, initial_state, initialise_xy
from firefly_vlp.localize.fusion.manoeuvre import ManoeuvreLevel
from firefly_vlp.localize.fusion.models import (
    B,
    P,
    barometer_error,
    barometer_measurement,
    horizontal_update,
    model_arrays,
    power_update,
    process_arguments,
)
from firefly_vlp.localize.fusion.pad import TakeoffPad
from firefly_vlp.localize.fusion.params import FusionParams, baro_states_for
from firefly_vlp.localize.fusion.readings import EpochReadings, epoch_readings
from firefly_vlp.localize.fusion.settle import offset_walk_density, settles
from firefly_vlp.localize.inputs import debias, implausible, is_fresh
from firefly_vlp.localize.liftoff import AIRBORNE, RESTING, SPINNING, LiftoffDetector
from firefly_vlp.testbed import Testbed


@dataclass(frozen=True)
class FusionFix:
    """The filter's answer at one power epoch: position (3,) and its covariance (3, 3), NaN
    before the first horizontal fix; status "ok" | "degraded" | "none"; evaluations; usable LEDs."""

    position_m: np.ndarray
    position_cov_m2: np.ndarray
    status: str
    evals: int
    n_leds: int


class FusionFilter(TakeoffPad):
    """The fusion filter's recursive state, taking samples one at a time in time order.

    The batch path (:meth:`Fusion.run`) replays a log through it; the streaming localizer
    (:mod:`~firefly_vlp.localize.streaming`) feeds it as samples arrive.  Its memory is the
    state, the latest inputs and the barometer's suspect spell (at most
    ``baro_reanchor_after`` innovations), whatever the flight's length.
    """

    def __init__(self, testbed: Testbed, params: FusionParams, takeoff_height_m: float | None = None) -> None:
        check_layout(testbed)  # LEDs all on one line: refused
        prm = self.params = baro_states_for(params, testbed)
        self.testbed = testbed
        parallel_side(testbed, "fusion")  # its fixes and resets are Firefly's 2D solves
        low_z, high_z = height_range(testbed, 0.01, "fusion")
        room = np.asarray(testbed.room_m, dtype=float)
        self._lo = np.array([0.0, 0.0, low_z])
        self._hi = np.array([room[0], room[1], high_z])
        self._z0 = takeoff_height_m if takeoff_height_m is not None else 0.5 * room[2]
        self.x, self.cov = initial_state(room, self._z0, takeoff_height_m is not None, prm)
        from firefly_vlp.localize.fusion import events, kernels  # numba: imported on first use

        self._kernels, self._events = kernels, events
        self._model = model_arrays(testbed)
        # The IMU's state, as the compiled event functions take it (events.S_*): the held
        # acceleration, the state's time, the inputs' times, the vertical bias, the attitude.
        k = events
        self._s = np.zeros(k.S_SIZE)
        self._s[[k.S_T, k.S_ACC_T, k.S_FAULT_T]] = math.nan  # no sample yet
        self._s[k.S_KNOCK_T] = -math.inf  # the latest strong (not implausible) vertical acceleration
        self._s[k.S_SHAKE_T] = math.nan
        self._s[k.S_IMPACT_T] = -math.inf  # the latest shake past the touch-down level, or impact
        self._acc_sum = np.zeros(3)  # the running bias's sum (inputs.debias) of all three axes
        limits = (
            prm.implausible_acceleration_mps2,
            prm.acc_bias_samples,
            prm.max_acceleration_mps2,
            prm.knock_mps2,
            prm.touchdown_shake_time_s,
            prm.touchdown_shake_mps2,
        )
        self._q = np.array([prm.max_hold_s, *process_arguments(prm), *limits], dtype=float)  # events.Q_*
        self._baro_first = math.nan
        # q_h scaled to the flight's manoeuvring (FusionParams.manoeuvre_ref_mps2).
        self._manoeuvre = ManoeuvreLevel(prm.manoeuvre_ref_mps2) if prm.manoeuvre_ref_mps2 > 0 else None
        self._guard = BarometerGuard(prm)
        self._last_epoch: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._last_power_t = -math.inf
        self._off_in_a_row = 0
        self._doubt = False  # a divergence suspected: the next epoch checks its own 2D fix
        self._initialised = False  # no estimate is reported before the first horizontal fix
        self._pad_m: float | None = takeoff_height_m  # the pad's height, until the drone has left it
        self._weak: dict[bytes, bool] = {}  # weak_geometry by the usable LEDs' pattern
        # The pad's phases from the accelerometer and barometer (FusionParams.use_liftoff_detector).
        use_detector = prm.use_liftoff_detector and takeoff_height_m is not None
        self._liftoff = LiftoffDetector(prm.liftoff) if use_detector else None
        # σ_b once the barometer's zero has settled after lift-off (FusionParams.baro_settle_s).
        self._settles = use_detector and settles(prm)
        self._touchdown = use_detector and prm.use_touchdown_detector
        self._impact_seen = -math.inf  # the latest impact the touch-down detector has looked at
        self._landing = False  # touched down, the landing's shake not yet settled
        #: When the drone touched down (its latest landing, NaN before), told by the detector.
        self.touchdown_t_s = math.nan
        self._steps = StepDetector(prm)
        self._climb_readings: deque[float] = deque(maxlen=max(prm.climb_check_samples, 1))
        self._climb_checked = not prm.climb_check  # the climb's barometer against the accelerometer
        self._pad_offset = math.nan  # the barometer's offset as the drone left the pad ...
        self._told_offset = 0.0  # ... and the steps in it told since
        self._step_t = -math.inf  # the latest step in the barometer's zero told by the detector
        #: How many times the filter has overruled its own state (a horizontal re-initialisation,
        #: a height reset, a barometer re-anchor): decisions, not measurements (the smoother
        #: does not smooth across them).
        self.resets = 0

    def _weak_geometry(self, usable: np.ndarray) -> bool:
        """:func:`~firefly_vlp.localize.base.weak_geometry` of one epoch, kept per pattern of
        usable LEDs (it depends on nothing else)."""
        key = usable.tobytes()
        weak = self._weak.get(key)
        if weak is None:
            weak = self._weak[key] = bool(weak_geometry(self.testbed, usable)[0])
        return weak

    def _advance(self, t_s: float) -> None:
        """Predict to ``t_s`` (eq. 10-11), with the acceleration held while fresh (the step
        split where it goes stale), then the pad's bound; nothing on the first sample."""
        if self._events.advance(self._s, self.x, self.cov, t_s, self._q) and self._pad_m is not None:
            self._keep_above_pad()  # (in place; off the pad, nothing to bound)

    def _reanchor(self, innovations: list[float]) -> None:
        """The barometer's zero stepped by what ``innovations`` measure (guards.reanchor)."""
        b = self.x[B]
        self.x, self.cov = reanchor(self.x, self.cov, innovations, self.params)
        self._steps.shift(self.x[B] - b)  # the innovations it keeps are against the old zero
        self._told_offset += self.x[B] - b
        self.resets += 1

    def fault_suspected(self, t_s: float) -> bool:
        """A barometer suspect spell or step watch open, a step told or an implausible
        acceleration within ``max_hold_s``."""
        hold = self.params.max_hold_s
        return (
            self._guard.spell_open
            or self._steps.watching
            or is_fresh(t_s, self._step_t, hold)
            or is_fresh(t_s, float(self._s[self._events.S_FAULT_T]), hold)
        )

    def _keep_in_room(self) -> None:
        """Keep the position in the room and below the LEDs (kernels.keep_in_room: truncated
        at a bound it crossed, fusion.bounds, then clipped)."""
        self._kernels.keep_in_room(self.x, self.cov, self._lo, self._hi)  # in place

    @property
    def imu_compiled(self) -> bool:
        """Whether an IMU sample is the compiled event functions' alone (events.imu_run):
        once the pad no longer bounds the state and the lift-off detector's accelerometer climb
        is over (``FusionParams.climb_check``), when only the vertical axis is driven."""
        coasting = self._liftoff is not None and not self._climb_checked and self._liftoff.coasting
        return self._pad_m is None and not self.params.use_horizontal_acceleration and not coasting

    def acceleration(self, t_s: float, acceleration_mps2: np.ndarray) -> None:
        """A world-frame, gravity-removed acceleration (3,) m/s², bias removed as it comes."""
        k, s = self._events, self._s
        if self.imu_compiled:
            k.on_vertical_acceleration(s, self.x, self.cov, t_s, float(acceleration_mps2[2]), self._q)
            return
        self._advance(t_s)
        a = np.asarray(acceleration_mps2, dtype=float)
        prm = self.params
        if prm.use_horizontal_acceleration:
            if np.any(implausible(a, prm)):
                # A knock or a sensor fault: neither integrated nor in the bias (an impact too).
                s[k.S_FAULT_T] = s[k.S_IMPACT_T] = t_s
                return
            k.track_shake(s, t_s, float(a[2]), self._q)
            if self._liftoff is not None:
                self._feed_liftoff(t_s, a)
            held, self._acc_sum, count = debias(self._acc_sum, int(s[k.S_COUNT]), a, prm)
            s[k.S_A : k.S_A + 3], s[k.S_COUNT], s[k.S_ACC_T] = held, count, t_s
            if abs(held[2]) > prm.knock_mps2:
                s[k.S_KNOCK_T] = t_s
        # Only the vertical axis is driven: its bias alone, as the compiled path takes it.
        elif k.take_vertical_acceleration(s, t_s, float(a[2]), self._q) and self._liftoff is not None:
            self._feed_liftoff(t_s, a)

    def attitude(self, t_s: float, attitude_rad: np.ndarray) -> None:
        """Roll, pitch, yaw (3,) rad: used by the power updates that follow."""
        k = self._events
        if self._pad_m is None:
            a = attitude_rad
            k.on_attitude(self._s, self.x, self.cov, t_s, float(a[0]), float(a[1]), float(a[2]), self._q)
            return
        self._advance(t_s)
        self._s[k.S_ATT : k.S_ATT + 3] = attitude_rad

    def barometer(self, t_s: float, altitude_m: float) -> None:
        """A barometer altitude (m, any offset): relative to the first, from the take-off height."""
        self._advance(t_s)
        if self._touchdown:
            self._check_touchdown(t_s)
        prm, x, cov = self.params, self.x, self.cov
        if not math.isfinite(self._baro_first):
            self._baro_first = float(altitude_m)
        reading = float(altitude_m) - self._baro_first + self._z0
        phase = None
        if self._liftoff is not None:
            if not self._landing:  # (the landing's shake: kept from the new detector)
                self._liftoff.barometer(t_s, float(altitude_m))
            phase = self._liftoff.at(t_s)
            if phase == SPINNING or self._landing or t_s < self._liftoff.liftoff_t_s + prm.propwash_s:
                self._steps.forget()
                if phase == SPINNING:
                    self._pad_offset, self._told_offset = float(x[B]), 0.0
                return  # the propwash dip (at a touch-down, its shake's too)
            if not self._climb_checked and phase == AIRBORNE:
                self._check_the_climb(t_s, reading)  # (may re-anchor: the state taken after it)
                x, cov = self.x, self.cov
        predicted, h = barometer_measurement(x)
        innovation = reading - predicted
        s = h @ cov @ h + prm.baro_std_m**2
        inside = innovation**2 <= prm.gate_sigma**2 * s
        held, step = self._steps.take(innovation, t_s, float(self._s[self._events.S_KNOCK_T]))
        if step:
            # The step, as measured from baro_step_after samples (reanchor takes a run's first half).
            self.x, self.cov = reanchor(x, cov, [step] * (2 * prm.baro_step_after), prm)
            self._told_offset += step
            self.resets += 1
            self._step_t = t_s
        if held:
            return
        if phase == RESTING:
            verdict, run = self._guard.resting(innovation, inside)
            if verdict is Verdict.REANCHOR:
                self._reanchor(run)
            if verdict is Verdict.USE:
                self._kernels.scalar_update(self.x, self.cov, h, innovation, s)  # in place
                self._keep_above_pad()
            return
        if (
            self._liftoff is None
            and self._pad_m is not None
            and reading - barometer_error(x) < self._pad_m - prm.pad_hold_sigma * prm.baro_std_m
        ):
            verdict, run = self._guard.below_the_pad(innovation)  # the spin-up dip, or a step
            if verdict is Verdict.REANCHOR:
                self._reanchor(run)
            return
        verdict, run = self._guard.screen(innovation, inside)
        if verdict is Verdict.ARBITRATE:
            # Two seconds of disagreement: either the barometer's zero stepped, or the
            # filter's height ran off (a knock integrated) and gates the barometer out.
            # The LEDs arbitrate: the height at which the latest epoch's 2D solve
            # explains the powers better is the one believed.
            baro_height = reading - barometer_error(x)
            epoch = self._last_epoch if t_s - self._last_power_t <= prm.max_coast_s else None
            # A height outside the room is no candidate, however the powers fit it.
            in_room = self._lo[2] <= baro_height <= self._hi[2]
            if in_room and epoch is not None and explains_better(self.testbed, baro_height, x[2], *epoch):
                self.x, self.cov = height_reset(x, cov, baro_height, prm.baro_std_m)
                self._steps.shift(self.x[2] - x[2])
                self.resets += 1
            else:
                self._reanchor(run)
            return
        if verdict is Verdict.DROP:
            return
        self._kernels.scalar_update(x, cov, h, innovation, s)  # in place (x is self.x)
        self._keep_above_pad()

    def power(self, t_s: float, power_w: np.ndarray, readings: EpochReadings | None = None) -> FusionFix:
        """A received-power epoch (L,) W (NaN: no reading): the update, and the estimate.
        ``readings``: the epoch's :func:`epoch_readings`, when the caller has them."""
        if self._manoeuvre is not None:  # q_h from here on (the prediction to t_s included)
            k = self._events
            level = self._manoeuvre.update(t_s, self._s[k.S_ATT : k.S_ATT + 3])
            self._q[k.Q_PROCESS + 1] = self.params.horizontal_acc_density * max(1.0, level)
        if self._settles:  # σ_b by the time airborne (settle.py), the prediction to t_s included
            lift = self._liftoff.liftoff_t_s if self._liftoff is not None else math.nan
            self._q[self._events.Q_PROCESS + 3] = offset_walk_density(self.params, t_s - lift)
        self._advance(t_s)
        if self._touchdown:
            self._check_touchdown(t_s)
        prm, testbed = self.params, self.testbed
        power = np.asarray(power_w, dtype=float)
        if readings is None:
            readings = epoch_readings(testbed, power[None], prm.min_snr)[0]
        attitude = self._s[self._events.S_ATT : self._events.S_ATT + 3].copy()
        usable, n_strong = readings.usable, readings.n_strong
        spent_init = 0
        apart, fix = False, None
        if n_strong >= 3:
            lost = self._off_in_a_row >= prm.lost_after_epochs or t_s - self._last_power_t > prm.max_coast_s
            uncertain = _largest_std_xy(self.cov) > prm.init_xy_std_m
            # The epoch's own 2D fix only where it is needed: to (re-)initialise, and while a
            # divergence is suspected (the last epoch gated an LED out, or its fix lay apart).
            needed = not self._initialised or uncertain or lost or self._doubt
            if needed or prm.fix_every_epoch:
                fix, spent_init = fix_xy(testbed, self.x, power, usable, attitude)
                apart = outside_ellipse(fix, self.x, self.cov, prm.fix_xy_std_m)
                if np.all(np.isfinite(fix)) and (uncertain or lost or not self._initialised):
                    self.x, self.cov = initialise_xy(self.x, self.cov, fix, prm)
                    self.resets += 1
                    self._off_in_a_row, apart = 0, False
                    self._initialised = True
        # While the barometer is suspect, the powers do not move the height (hold_height_on_suspect).
        hold = prm.hold_height_on_suspect and (self._guard.spell_open or self._steps.watching)
        self.x, self.cov, used, gated, spent = power_update(
            testbed,
            self.x,
            self.cov,
            power,
            usable,
            attitude,
            prm,
            self._model,
            in_place=True,
            hold_vertical=hold,
        )
        if prm.fix_when_few_trusted and self._initialised and used < 3 and n_strong >= 3:
            # Fewer than three LEDs within the trusted angle (low over the LEDs): the horizontal
            # state would coast on one or two; the epoch's own 2D fix, from every strong LED,
            # is taken in as a measurement of x and y instead (when it lies within the ellipse).
            if fix is None:
                fix, spent_fix = fix_xy(testbed, self.x, power, usable, attitude)
                spent_init += spent_fix
                apart = outside_ellipse(fix, self.x, self.cov, prm.fix_xy_std_m)
            if np.all(np.isfinite(fix)) and not apart:
                self.x, self.cov = horizontal_update(self.x, self.cov, fix, prm.fix_xy_std_m)
        self._keep_above_pad()
        self._last_epoch = (power, usable, attitude)
        # One LED out of the innovation gate is an outlier; two or more say the state is off
        # (a filter that drifts away keeps gating out the LEDs that would pull it back).
        inconsistent = gated >= 2
        self._off_in_a_row = self._off_in_a_row + 1 if (apart or inconsistent) else 0
        self._doubt = gated >= 1 or self._off_in_a_row > 0
        self._last_power_t = t_s
        self._keep_in_room()
        evals, n_leds = spent + spent_init, readings.n_usable
        if not self._initialised:
            return FusionFix(np.full(3, np.nan), np.full((3, 3), np.nan), STATUS_NONE, evals, n_leds)
        cov_p = self.cov[P, P].copy()
        degraded = (
            used < 3
            or (cov_p[0, 0] + cov_p[1, 1]) + cov_p[2, 2] > prm.degraded_trace_m2  # np.trace's order
            or self.fault_suspected(t_s)
            or readings.n_counted < 3  # base.measured
            or self._weak_geometry(usable)
        )
        return FusionFix(self.x[P].copy(), cov_p, STATUS_DEGRADED if degraded else STATUS_OK, evals, n_leds)


def _largest_std_xy(cov: np.ndarray) -> float:
    """The horizontal position's largest standard deviation: the square root of the larger
    eigenvalue of the covariance's (x, y) block, in closed form."""
    a, b, c = cov[0, 0], cov[0, 1], cov[1, 1]
    return math.sqrt(0.5 * (a + c) + math.hypot(0.5 * (a - c), b))


__all__ = ["FusionFilter", "FusionFix"]

"""``fusion``: a causal, multi-rate extended Kalman filter over VLP, IMU and barometer.

State x = [p (3), v (3), b] — position and velocity in the testbed frame and the barometer's
zero offset b (m).  Streams are consumed in time order as they arrive; an estimate is reported
at each received-power epoch, after every sample at or before it.  :class:`FusionFilter` holds
the recursive state and takes one sample at a time: the batch path replays a log through it,
and ``streaming_localizer(Fusion(), ...)`` feeds it live, with the same estimates.

*Prediction* over dt (at every sample of any stream)::

    vertical:    p_z ← p_z + v_z·dt + a_z·dt²/2,   v_z ← v_z + a_z·dt                (eq. 10)
    horizontal:  v ← φ·v,  p ← p + τ·(1 − φ)·v,    φ = e^(−dt/τ)
    P ← F P Fᵀ + Q: continuous white acceleration (densities q_z, q_h), random-walk b (eq. 11)

a_z is the world-frame, gravity-removed vertical acceleration with its bias removed causally
(as in the height filter), held between samples.  The horizontal velocity is a decaying random
walk (time constant τ) rather than the integral of the logged horizontal acceleration: on the
real logs that acceleration carries an in-flight offset of 0.2-0.36 m/s² in x and 0.05-0.16 m/s²
in y (against the motion capture's second derivative; correlation 0.6-0.85), and integrating it
made the horizontal error worse even with the offset as a state (``use_horizontal_acceleration``
turns it back on for a better IMU).

*Barometer* (relative altitude y = asl − asl₀ + z₀): y = p_z + b + n,  n ~ N(0, σ_baro²), behind
a guard against its two real faults: the propeller spin-up dip on the pad (−1 to −2.5 m for
about half a second in every real flight) and a step in its zero (see ``baro_reanchor_after``).
The dip's first samples can pass the gate; the pad itself stops them: when the log gives the
take-off height z₀, the drone cannot be below it, so until the estimate first rises
``pad_margin_m`` above the pad a barometer sample below it (by ``pad_hold_sigma`` σ_baro) is
dropped and a height below it is projected onto z₀.  On the real flight t8 a dip sample had pulled
the height 10 cm low and the first fix, taken there at grazing angles, was 0.55 m off.

*Received power*, LED by LED, in log space through the one forward model with the receiver's
latest attitude (tilt-aware incidence angle)::

    log P_i = log E_i + n_i,   E_i = sqrt(M_i(p, attitude)² + floor²),
    n_i ~ N(0, σ_P² + (F_i / P_i)²)                                                 (eq. 12)

(E is the FFT bin's mean reading, :meth:`~firefly_vlp.testbed.Noise.expected_reading_w`; F_i
the reading's floor with the other LEDs' leakage, :meth:`~firefly_vlp.testbed.Noise.reading_floor_w`;
the noise is taken at the measured reading P_i, not at E_i, so that a filter gone astray cannot
discount the LEDs it mispredicts as "near the floor"), linearised with ∇ log E = M·∇M / E²
(channel eq. 2) and iterated (IEKF) because log M is strongly curved at the Lambertian orders
of real LEDs.  σ_P (1.0) is about twice the residual spread of the calibrated model on the real
flights (0.49): those residuals are correlated in time (lag-one correlation ≈ 0.9 at 10 Hz) and
half common to the four LEDs, and a white model at their spread made the filter overconfident.
(Per-LED Gauss-Markov error states, the textbook remedy, absorbed the height information along
with the error and were worse on the real flights: 24.7 against 16.3 cm.)

Every update is *gated*: an LED whose normalised innovation exceeds ``gate_sigma``, or that is
seen beyond ``max_emission_angle_deg`` off its axis, is left out of that epoch.  One LED out is
an outlier; two or more count as a sign the state is off (below).  The height is kept above the
LED plane.  The horizontal state is (re-)initialised from the epoch's own Firefly 2D fix at the
filter's height at the start, after a gap, and when fixes and filter disagree for
``lost_after_epochs`` epochs.

The noise levels were chosen on the real flights t1-t4 (leave-one-flight-out calibrated) and
checked on t5-t8.  Estimates are reported as "degraded" (:mod:`~firefly_vlp.localize.base`'s
status vocabulary) when their position covariance trace exceeds ``degraded_trace_m2``, when
they used fewer than three LEDs or fewer than three read above a tenth of the noise floor, when
the usable LEDs are on one line seen from above, while a barometer suspect spell is open, and
within ``max_hold_s`` of an implausible acceleration (beyond ``implausible_acceleration_mps2``,
3 g: a knock or a sensor fault, not taken in at all, as in the height filter).

Faults, after review (a +0.5 to +1 m barometer step or a 0.5 s burst of 50 g accelerometer
samples had pinned the uncalibrated filter at the ceiling until landing): a suspect spell
clears only on readings closer to the filter's height than to the spell's own level (the
coasted covariance widens the gate, and a permanent step used to "clear" once it was wide
enough and then pull the height up by the step), and a height held at the room's floor or
ceiling has its speed into that bound zeroed (it had kept a climb of 2 m/s running, gating the
barometer out).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np

from firefly_vlp.channel import geometry, received_power_gradient, receiver_up_axis
from firefly_vlp.errors import InputError, check_number
from firefly_vlp.layout import height_range, parallel_side
from firefly_vlp.localize.base import (
    STATUS_DEGRADED,
    STATUS_NONE,
    STATUS_OK,
    Estimates,
    check_layout,
    measured,
    weak_geometry,
)
from firefly_vlp.localize.firefly import trilaterate_twice
from firefly_vlp.localize.height import ACCELERATION, ATTITUDE, BAROMETER, event_order, is_fresh
from firefly_vlp.localize.trilateration import TINY_W
from firefly_vlp.log import FlightLog
from firefly_vlp.testbed import Testbed

# State layout: position, velocity, barometer offset.
_P, _V, _B, _DIM = slice(0, 3), slice(3, 6), 6, 7
_CHI2_2DOF_999 = 13.8155


@dataclass(frozen=True, kw_only=True)
class FusionParams:
    """Noise model and gates of the fusion filter (SI units).

    Defaults: q_z (``vertical_acc_density``, m/s²/√Hz: white acceleration, so the filter does
    not depend on how often samples arrive) covers the logged vertical acceleration's error;
    q_h and τ the horizontal manoeuvres of a small quadrotor (the stationary speed spread is
    q_h·sqrt(τ/2) = 0.18 m/s); σ_baro is the spread of the Crazyflie barometer (0.1-0.3 m in the
    real logs' hover segments); σ_b lets its zero drift wander by centimetres per second; σ_P
    (``power_log_std``) is explained in the module docstring.  Chosen on the real flights t1-t4:
    see the module docstring.
    """

    vertical_acc_density: float = 0.06
    horizontal_acc_density: float = 0.25
    horizontal_velocity_time_s: float = 1.0
    use_horizontal_acceleration: bool = False
    baro_std_m: float = 0.2
    baro_drift_std_m_per_sqrt_s: float = 0.03
    power_log_std: float = 1.0
    initial_xy_std_m: float = 1.0
    initial_z_std_m: float = 0.05
    gate_sigma: float = 3.0
    #: LEDs seen further off their axis than this are left out of the update.  On the real
    #: flights the calibrated Lambertian model's log residual is within ±0.5 up to about 50°
    #: and reaches +0.7 to +1.0 beyond 55° (the LEDs emit more off-axis than cos^m says), so
    #: there the model would pull the estimate rather than inform it.
    max_emission_angle_deg: float = 60.0
    #: Barometer guard: a sample that fails the gate opens a *suspect* spell in which barometer
    #: samples are held out (their innovations kept).  The spell ends as a transient (the
    #: propeller spin-up dip on the pad, a gust) once ``baro_clear_after`` samples in a row pass
    #: the gate again.  If it lasts ``baro_reanchor_after`` samples (2 s at the logs' 20 Hz),
    #: the LEDs arbitrate: if the latest power epoch (at most ``max_coast_s`` old) is explained
    #: better at the barometer's height (when it lies in the room) than at the filter's, the
    #: filter's height ran off and is reset to the barometer's; otherwise the barometer is
    #: taken to have jumped, and its offset moves by the median innovation of the spell's
    #: first half.
    baro_reanchor_after: int = 40
    baro_clear_after: int = 5
    #: Longest time (s) the horizontal state is coasted on the IMU alone: after a longer gap in
    #: the power stream, the next fix re-initialises it (the accelerometer's in-flight offsets make
    #: a longer dead-reckoning worse than a fresh fix).
    max_coast_s: float = 1.0
    #: While the horizontal position is this uncertain (m, 1σ), an epoch with at least three
    #: LEDs read above ``min_snr`` × the noise floor re-initialises it from a Firefly 2D fix
    #: at the filter's height, with ``fix_xy_std_m`` as its uncertainty.  A linearised update
    #: from a far-off guess would be unsafe in the strongly curved power model.
    init_xy_std_m: float = 0.5
    fix_xy_std_m: float = 0.15
    min_snr: float = 3.0
    #: Divergence: after this many epochs in a row in which the epoch's own Firefly 2D fix lies
    #: outside the filter's 99.9 % horizontal ellipse (widened by the fix's uncertainty), the
    #: horizontal state is declared lost and re-initialised from the fix.
    lost_after_epochs: int = 3
    iterations: int = 3
    acc_bias_samples: int = 40
    #: As in the height filter (:class:`~firefly_vlp.localize.height.HeightFilterParams`): the
    #: vertical acceleration is clipped at 1 g, and not held once older than ``max_hold_s``.
    max_acceleration_mps2: float = 9.81
    max_hold_s: float = 0.5
    #: An acceleration sample with a driven axis beyond this (m/s², 3 g) is a fault, not taken in.
    implausible_acceleration_mps2: float = 3 * 9.80665
    degraded_trace_m2: float = 0.25
    #: The take-off pad (when the log gives its height z₀): the drone cannot be below it.  Until
    #: the height estimate first rises ``pad_margin_m`` above it, a barometer sample that puts
    #: the drone more than ``pad_hold_sigma`` × σ_baro below the pad is dropped (the
    #: propellers' spin-up dip, −1 to −2.65 m in the real logs, whose first samples would
    #: otherwise pass the gate and pull the height down or go into the barometer's offset;
    #: ``baro_reanchor_after`` of them in a row are a step in its zero instead), and an
    #: estimate below z₀ is projected back onto it (a measurement z = z₀ of spread
    #: ``pad_std_m``, which moves the speed and the offset with it).  The stated take-off
    #: height must be right to about 5 cm: 10 cm too low, the campaign's max error grows
    #: from 33 to 44 cm.  The bound lets go on the estimate alone: on three of the eight real
    #: flights a barometer rising on the pad takes it past the margin before the dip.
    pad_margin_m: float = 0.1
    pad_std_m: float = 0.005
    pad_hold_sigma: float = 2.0

    def __post_init__(self) -> None:
        positive = (
            "vertical_acc_density",
            "horizontal_acc_density",
            "horizontal_velocity_time_s",
            "baro_std_m",
            "initial_xy_std_m",
            "initial_z_std_m",
            "gate_sigma",
            "degraded_trace_m2",
            "power_log_std",
            "max_coast_s",
            "max_acceleration_mps2",
            "max_hold_s",
            "implausible_acceleration_mps2",
            "pad_std_m",
            "pad_hold_sigma",
        )
        for name in positive:
            check_number(f"fusion {name}", getattr(self, name))
        check_number("fusion baro_drift_std_m_per_sqrt_s", self.baro_drift_std_m_per_sqrt_s, allow_low=True)
        check_number("fusion pad_margin_m", self.pad_margin_m, allow_low=True)
        counts = (
            self.iterations,
            self.acc_bias_samples,
            self.lost_after_epochs,
            self.baro_reanchor_after,
            self.baro_clear_after,
        )
        if min(counts) < 1:
            raise InputError("fusion iteration and sample counts must be >= 1")


@dataclass(frozen=True, kw_only=True)
class FusionResult:
    """Estimates plus the filter's own (n, 3, 3) position covariance at each epoch."""

    estimates: Estimates
    position_cov_m2: np.ndarray

    def nees(self, log: FlightLog, min_true_height_m: float = 0.25) -> np.ndarray:
        """Normalised estimation error squared eᵀ·P⁻¹·e of the position at each epoch with an
        estimate, while the true height exceeds ``min_true_height_m`` (as scored).

        A consistent filter's NEES averages the state dimension, 3.
        """
        if log.truth is None:
            raise InputError(f"flight {log.name}: NEES needs ground truth")
        truth = log.truth.interpolate(self.estimates.t_s)
        error = self.estimates.position_m - truth
        keep = (truth[:, 2] > min_true_height_m) & np.all(np.isfinite(error), axis=-1)
        cov = self.position_cov_m2[keep]
        return np.einsum("ni,ni->n", error[keep], np.linalg.solve(cov, error[keep][..., None])[..., 0])


@dataclass(frozen=True, kw_only=True)
class Fusion:
    """The fusion localizer (see the module docstring)."""

    params: FusionParams = field(default_factory=FusionParams)
    name: str = "fusion"

    def locate(self, log: FlightLog) -> Estimates:
        return self.run(log).estimates

    def run(self, log: FlightLog) -> FusionResult:
        """Estimates and covariances of ``log`` (causal)."""
        return _run(log, self.params)


@dataclass(frozen=True)
class FusionFix:
    """The filter's answer at one power epoch: position (3,) and its covariance (3, 3), NaN
    before the first horizontal fix; status "ok" | "degraded" | "none"; model evaluations."""

    position_m: np.ndarray
    position_cov_m2: np.ndarray
    status: str
    evals: int


class FusionFilter:
    """The fusion filter's recursive state, taking samples one at a time in time order.

    The batch path (:meth:`Fusion.run`) replays a log through it; the streaming localizer
    (:mod:`~firefly_vlp.localize.streaming`) feeds it as samples arrive.  Its memory is the
    state, the latest inputs and the barometer's suspect spell (at most
    ``baro_reanchor_after`` innovations), whatever the flight's length.
    """

    def __init__(self, testbed: Testbed, params: FusionParams, takeoff_height_m: float | None = None) -> None:
        check_layout(testbed)  # LEDs all on one line: refused
        prm = self.params = params
        self.testbed = testbed
        parallel_side(testbed, "fusion")  # its fixes and resets are Firefly's 2D solves
        low_z, high_z = height_range(testbed, 0.01, "fusion")
        room = np.asarray(testbed.room_m, dtype=float)
        self._lo = np.array([0.0, 0.0, low_z])
        self._hi = np.array([room[0], room[1], high_z])
        self._z0 = takeoff_height_m if takeoff_height_m is not None else 0.5 * room[2]
        z0_std = prm.initial_z_std_m if takeoff_height_m is not None else room[2]
        self.x = np.zeros(_DIM)
        self.x[_P] = [*(0.5 * room[:2]), self._z0]
        self.cov = np.diag([prm.initial_xy_std_m**2] * 2 + [z0_std**2] + [0.1**2] * 3 + [0.05**2])
        self._t = math.nan
        self._acc_sum, self._acc_count = np.zeros(3), 0  # the running bias, as the height filter's
        self._a = np.zeros(3)
        self._acc_t = math.nan
        self._acc_fault_t = math.nan  # the latest implausible acceleration sample
        self._attitude = np.zeros(3)
        self._baro_first = math.nan
        self._h_baro = np.zeros(_DIM)
        self._h_baro[2] = self._h_baro[_B] = 1.0
        self._suspect: list[float] = []  # innovations of the barometer's current suspect spell
        self._cleared = 0  # samples in a row inside the gate during it
        self._last_epoch: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._last_power_t = -math.inf
        self._off_in_a_row = 0
        self._initialised = False  # no estimate is reported before the first horizontal fix
        self._pad_m: float | None = takeoff_height_m  # the pad's height, until the estimate has left it
        self._below_pad: list[float] = []  # innovations of the barometer samples dropped below it
        #: How many times the filter has overruled its own state (a horizontal re-initialisation,
        #: a height reset, a barometer re-anchor): decisions, not measurements (the smoother
        #: does not smooth across them).
        self.resets = 0

    def _advance(self, t_s: float) -> None:
        """Predict to ``t_s`` (eq. 10-11), with the acceleration held while fresh."""
        if math.isnan(self._t):  # the first sample: nothing to predict over
            self._t = t_s
            return
        # A step that crosses the time the acceleration goes stale is split there.
        stale = self._acc_t + self.params.max_hold_s
        for end in (stale, t_s) if self._t < stale < t_s else (t_s,):
            if end > self._t:
                held = self._a if is_fresh(self._t, self._acc_t, self.params.max_hold_s) else np.zeros(3)
                self.x, self.cov = _predict(self.x, self.cov, held, end - self._t, self.params)
                self._t = end
        self._keep_above_pad()

    def _reanchor(self, innovations: list[float]) -> None:
        """A step in the barometer's zero, measured by a run of its innovations: the run's first
        half measures it best, as the height they are taken against has coasted least then."""
        first = innovations[: len(innovations) // 2]
        self.resets += 1
        self.x[_B] += float(np.median(first))
        self.cov[_B, _B] += self.params.baro_std_m**2 / len(first)

    def fault_suspected(self, t_s: float) -> bool:
        """A barometer suspect spell open, or an implausible acceleration within ``max_hold_s``."""
        return bool(self._suspect) or is_fresh(t_s, self._acc_fault_t, self.params.max_hold_s)

    def _keep_in_room(self) -> None:
        """Project a position outside the room (or below the LEDs) onto its bound, as the pad's
        projection does (a measurement of spread ``pad_std_m``, moving the correlated states
        along: a barometer that reads the drone above the ceiling has its offset moved), then
        clip, with the speed into a bound it sits on zeroed."""
        for axis in range(3):
            bound = min(max(self.x[axis], self._lo[axis]), self._hi[axis])
            if bound != self.x[axis]:
                h = np.zeros(_DIM)
                h[axis] = 1.0
                s = self.cov[axis, axis] + self.params.pad_std_m**2
                self.x, self.cov = _scalar_update(self.x, self.cov, h, bound - self.x[axis], s)
        p = self.x[_P]
        low, high = p <= self._lo, p >= self._hi
        self.x[_P] = np.clip(p, self._lo, self._hi)
        v = self.x[_V]
        self.x[_V] = np.where(low, np.maximum(v, 0.0), np.where(high, np.minimum(v, 0.0), v))

    @property
    def on_pad(self) -> bool:
        """Whether the take-off pad still bounds the height (see ``FusionParams.pad_margin_m``)."""
        return self._pad_m is not None

    def _keep_above_pad(self) -> None:
        """Project a height below the take-off pad back onto it, until the drone has left it."""
        if self._pad_m is None:
            return
        if self.x[2] > self._pad_m + self.params.pad_margin_m:
            self._pad_m = None  # left the pad
        elif self.x[2] < self._pad_m:
            h = np.zeros(_DIM)
            h[2] = 1.0
            s = self.cov[2, 2] + self.params.pad_std_m**2
            self.x, self.cov = _scalar_update(self.x, self.cov, h, self._pad_m - self.x[2], s)

    def acceleration(self, t_s: float, acceleration_mps2: np.ndarray) -> None:
        """A world-frame, gravity-removed acceleration (3,) m/s², bias removed as it comes."""
        self._advance(t_s)
        a = np.asarray(acceleration_mps2, dtype=float)
        driven = a if self.params.use_horizontal_acceleration else a[2:]
        if np.any(np.abs(driven) > self.params.implausible_acceleration_mps2):
            self._acc_fault_t = t_s  # a knock or a sensor fault: neither integrated nor in the bias
            return
        if self._acc_count < self.params.acc_bias_samples:
            self._acc_sum, self._acc_count = self._acc_sum + a, self._acc_count + 1
        limit = self.params.max_acceleration_mps2
        self._a = np.clip(a - self._acc_sum / self._acc_count, -limit, limit)
        self._acc_t = t_s

    def attitude(self, t_s: float, attitude_rad: np.ndarray) -> None:
        """Roll, pitch, yaw (3,) rad: used by the power updates that follow."""
        self._advance(t_s)
        self._attitude = np.asarray(attitude_rad, dtype=float)

    def barometer(self, t_s: float, altitude_m: float) -> None:
        """A barometer altitude (m, any offset): relative to the first, from the take-off height."""
        self._advance(t_s)
        prm, x, cov = self.params, self.x, self.cov
        if not math.isfinite(self._baro_first):
            self._baro_first = float(altitude_m)
        reading = float(altitude_m) - self._baro_first + self._z0
        innovation = reading - (x[2] + x[_B])
        if self._pad_m is not None and reading - x[_B] < self._pad_m - prm.pad_hold_sigma * prm.baro_std_m:
            # A height below the pad the drone sits on: the spin-up dip, dropped.  Unless it
            # lasts as long as a suspect spell: then the barometer's zero stepped on the pad.
            self._below_pad.append(innovation)
            if len(self._below_pad) >= prm.baro_reanchor_after:
                self._reanchor(self._below_pad)
                self._below_pad = []
            return
        self._below_pad = []
        s = self._h_baro @ cov @ self._h_baro + prm.baro_std_m**2
        inside = innovation**2 <= prm.gate_sigma**2 * s
        if self._suspect:
            # Back only if nearer the filter's height than the spell's own level: the gate alone
            # widens as the filter coasts, and would let a step in the zero through in the end.
            back = inside and abs(innovation) < abs(innovation - float(np.median(self._suspect)))
            self._suspect.append(innovation)
            self._cleared = self._cleared + 1 if back else 0
            if len(self._suspect) >= prm.baro_reanchor_after:
                # Two seconds of disagreement: either the barometer's zero stepped, or the
                # filter's height ran off (a knock integrated) and gates the barometer out.
                # The LEDs arbitrate: the height at which the latest epoch's 2D solve
                # explains the powers better is the one believed.
                baro_height = reading - x[_B]
                epoch = self._last_epoch if t_s - self._last_power_t <= prm.max_coast_s else None
                # A height outside the room is no candidate, however the powers fit it.
                in_room = self._lo[2] <= baro_height <= self._hi[2]
                if (
                    in_room
                    and epoch is not None
                    and _explains_better(self.testbed, baro_height, x[2], *epoch)
                ):
                    self.x, self.cov = _height_reset(x, cov, baro_height, prm.baro_std_m)
                    self.resets += 1
                else:
                    self._reanchor(self._suspect)
                self._suspect, self._cleared = [], 0
                return
            if self._cleared < prm.baro_clear_after:
                return
            self._suspect, self._cleared = [], 0  # a transient, over: this sample is used again
        elif not inside:
            self._suspect = [innovation]
            return
        self.x, self.cov = _scalar_update(x, cov, self._h_baro, innovation, s)
        self._keep_above_pad()

    def power(self, t_s: float, power_w: np.ndarray) -> FusionFix:
        """A received-power epoch (L,) W (NaN: no reading): the update, and the estimate."""
        self._advance(t_s)
        prm, testbed = self.params, self.testbed
        power = np.asarray(power_w, dtype=float)
        usable = testbed.noise.usable(power)
        spent_init = 0
        # Strong: above the receiver's noise floor (the 2D solve weights leakage itself).
        strong = usable & (power >= prm.min_snr * testbed.noise.floor_w)
        apart = False
        if strong.sum() >= 3:
            fix, spent_init = _fix_xy(testbed, self.x, power, usable, self._attitude)
            uncertain = np.sqrt(np.linalg.eigvalsh(self.cov[:2, :2])[-1]) > prm.init_xy_std_m
            apart = _outside_ellipse(fix, self.x, self.cov, prm.fix_xy_std_m)
            lost = self._off_in_a_row >= prm.lost_after_epochs or t_s - self._last_power_t > prm.max_coast_s
            if np.all(np.isfinite(fix)) and (uncertain or lost or not self._initialised):
                self.x, self.cov = _initialise_xy(self.x, self.cov, fix, prm)
                self.resets += 1
                self._off_in_a_row, apart = 0, False
                self._initialised = True
        self.x, self.cov, used, gated, spent = _power_update(
            testbed, self.x, self.cov, power, usable, self._attitude, prm
        )
        self._keep_above_pad()
        self._last_epoch = (power, usable, self._attitude)
        # One LED out of the innovation gate is an outlier; two or more say the state is off
        # (a filter that drifts away keeps gating out the LEDs that would pull it back).
        inconsistent = gated >= 2
        self._off_in_a_row = self._off_in_a_row + 1 if (apart or inconsistent) else 0
        self._last_power_t = t_s
        self._keep_in_room()
        evals = spent + spent_init
        if not self._initialised:
            return FusionFix(np.full(3, np.nan), np.full((3, 3), np.nan), STATUS_NONE, evals)
        cov_p = self.cov[_P, _P].copy()
        degraded = (
            used < 3
            or np.trace(cov_p) > prm.degraded_trace_m2
            or self.fault_suspected(t_s)
            or int(measured(testbed, power).sum()) < 3
            or bool(weak_geometry(testbed, usable)[0])
        )
        return FusionFix(self.x[_P].copy(), cov_p, STATUS_DEGRADED if degraded else STATUS_OK, evals)


def replay(flt: FusionFilter, log: FlightLog) -> Iterator[tuple[int, int, FusionFix | None]]:
    """Feed ``log``'s samples to ``flt`` in :func:`event_order`; after each, yield its stream
    kind, its index in that stream and, for a power epoch, the epoch's estimate."""
    acc, att, baro, power = log.require("acceleration", "attitude", "barometer", "power", by="fusion")
    for kind, i, _ in zip(*event_order(acc.t_s, att.t_s, baro.t_s, power.t_s), strict=True):
        fix = None
        if kind == ACCELERATION:
            flt.acceleration(float(acc.t_s[i]), acc.values[i])
        elif kind == ATTITUDE:
            flt.attitude(float(att.t_s[i]), att.values[i])
        elif kind == BAROMETER:
            flt.barometer(float(baro.t_s[i]), float(baro.values[i, 0]))
        else:
            fix = flt.power(float(power.t_s[i]), power.values[i])
        yield kind, i, fix


def _run(log: FlightLog, prm: FusionParams) -> FusionResult:
    """The log's samples replayed through a :class:`FusionFilter`."""
    flt = FusionFilter(log.testbed, prm, log.takeoff_height_m)
    (power,) = log.require("power", by="fusion")
    n = len(power)
    out = np.full((n, 3), np.nan)
    out_cov = np.full((n, 3, 3), np.nan)
    status = np.full(n, STATUS_NONE, dtype=object)
    evals = np.zeros(n, dtype=int)
    for _, i, fix in replay(flt, log):
        if fix is not None:
            out[i], out_cov[i], status[i], evals[i] = (
                fix.position_m,
                fix.position_cov_m2,
                fix.status,
                fix.evals,
            )
    return fusion_result(log, out, out_cov, status, evals)


def fusion_result(
    log: FlightLog, position_m: np.ndarray, cov_m2: np.ndarray, status: np.ndarray, evals: np.ndarray
) -> FusionResult:
    """The result of a fusion-filter run over ``log``'s power epochs: positions (n, 3), their
    covariances (n, 3, 3), statuses (n,) and evaluations (n,), with σ from the covariances."""
    power = log.power
    assert power is not None  # the run required it
    estimates = Estimates(
        t_s=power.t_s,
        position_m=position_m,
        evals=evals,
        n_leds=log.testbed.noise.usable(power.values).sum(-1),
        status=status.astype(str),
        sigma_m=position_std_m(cov_m2),
    )
    return FusionResult(estimates=estimates, position_cov_m2=cov_m2)


def position_std_m(position_cov_m2: np.ndarray) -> np.ndarray:
    """σx, σy, σz (..., 3) from position covariances (..., 3, 3)."""
    return np.sqrt(np.diagonal(position_cov_m2, axis1=-2, axis2=-1))


def _fixes_at(
    testbed: Testbed, heights_m: np.ndarray, power: np.ndarray, usable: np.ndarray, attitude: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One epoch's Firefly 2D fixes (k, 2) at each of the heights (k,), their model evaluations
    (k,) and costs (k,)."""
    k = len(heights_m)
    return trilaterate_twice(
        testbed,
        np.repeat(power[None], k, 0),
        np.repeat(usable[None], k, 0),
        np.asarray(heights_m, dtype=float),
        np.repeat(attitude[None], k, 0),
    )


def _fix_xy(
    testbed: Testbed, x: np.ndarray, power: np.ndarray, usable: np.ndarray, attitude: np.ndarray
) -> tuple[np.ndarray, int]:
    """This epoch's own Firefly 2D fix at the filter's height, and its model evaluations."""
    xy, evals, _ = _fixes_at(testbed, x[2:3], power, usable, attitude)
    return xy[0], int(evals[0])


def _explains_better(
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
    _, _, cost = _fixes_at(testbed, np.array([z_m, other_z_m]), power, usable, attitude)
    return bool(np.isfinite(cost[0]) and (not np.isfinite(cost[1]) or cost[0] < cost[1]))


def _scalar_update(
    x: np.ndarray, cov: np.ndarray, h: np.ndarray, innovation: float, s: float
) -> tuple[np.ndarray, np.ndarray]:
    """Kalman update with one scalar measurement of row ``h`` (dim,): its innovation and its
    innovation variance s = h P hᵀ + r."""
    gain = cov @ h / s
    return x + gain * innovation, cov - np.outer(gain, h @ cov)


def _height_reset(x: np.ndarray, cov: np.ndarray, z_m: float, std_m: float) -> tuple[np.ndarray, np.ndarray]:
    """The height set to the barometer's, z = reading − b (σ ``std_m`` for the reading), its
    speed zeroed.  The new height inherits the offset's uncertainty, against it: var z = σ² +
    P_bb and cov(z, b) = −P_bb; its other correlations are reset."""
    x = x.copy()
    x[2], x[5] = z_m, 0.0
    cov = cov.copy()
    p_bb = cov[_B, _B]
    cov[[2, 5], :] = 0.0
    cov[:, [2, 5]] = 0.0
    cov[2, 2], cov[5, 5] = std_m**2 + p_bb, 0.3**2
    cov[2, _B] = cov[_B, 2] = -p_bb
    return x, cov


def _outside_ellipse(fix: np.ndarray, x: np.ndarray, cov: np.ndarray, fix_std_m: float) -> bool:
    """Is ``fix`` outside the 99.9 % ellipse of the filter's horizontal position?"""
    if not np.all(np.isfinite(fix)):
        return False
    d = fix - x[:2]
    s = cov[:2, :2] + fix_std_m**2 * np.eye(2)
    return float(d @ np.linalg.solve(s, d)) > _CHI2_2DOF_999


def _initialise_xy(
    x: np.ndarray, cov: np.ndarray, fix: np.ndarray, prm: FusionParams
) -> tuple[np.ndarray, np.ndarray]:
    """Horizontal state set to ``fix``; its velocity zeroed and its correlations reset."""
    x = x.copy()
    x[:2] = fix
    x[3:5] = 0.0
    cov = cov.copy()
    horizontal = [0, 1, 3, 4]
    cov[horizontal, :] = 0.0
    cov[:, horizontal] = 0.0
    cov[0, 0] = cov[1, 1] = prm.fix_xy_std_m**2
    cov[3, 3] = cov[4, 4] = 0.3**2
    return x, cov


def _predict(
    x: np.ndarray, cov: np.ndarray, a: np.ndarray, dt: float, prm: FusionParams
) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 10-11 over dt: vertical axis driven by the held acceleration, horizontal velocity decaying."""
    f = transition_matrix(dt, prm)
    x = f @ x
    driven = [2, 0, 1] if prm.use_horizontal_acceleration else [2]
    x[driven] += 0.5 * a[driven] * dt * dt
    x[[3 + k for k in driven]] += a[driven] * dt
    q = np.zeros((_DIM, _DIM))
    densities = (prm.horizontal_acc_density, prm.horizontal_acc_density, prm.vertical_acc_density)
    for axis, density in enumerate(densities):  # continuous white acceleration over dt
        q_a = density**2
        q[axis, axis] = q_a * dt**3 / 3
        q[axis, 3 + axis] = q[3 + axis, axis] = q_a * dt**2 / 2
        q[3 + axis, 3 + axis] = q_a * dt
    q[_B, _B] = prm.baro_drift_std_m_per_sqrt_s**2 * dt
    return x, f @ cov @ f.T + q


def transition_matrix(dt: float, prm: FusionParams) -> np.ndarray:
    """F of eq. 10-11 over ``dt`` (the acceleration enters as an input, not through F).

    It depends on the step's length only, and F(dt₁)·F(dt₂) = F(dt₁ + dt₂).
    """
    phi = math.exp(-dt / prm.horizontal_velocity_time_s)
    f = np.eye(_DIM)
    f[2, 5] = dt
    for axis in (0, 1):
        f[axis, 3 + axis] = prm.horizontal_velocity_time_s * (1 - phi)
        f[3 + axis, 3 + axis] = phi
    return f


def _power_update(
    testbed: Testbed,
    x: np.ndarray,
    cov: np.ndarray,
    power: np.ndarray,
    usable: np.ndarray,
    attitude: np.ndarray,
    prm: FusionParams,
) -> tuple[np.ndarray, np.ndarray, int, int, int]:
    """Gated iterated EKF update with the log powers of one epoch (eq. 12).

    Returns the state, its covariance, the LEDs used, the LEDs the innovation gate rejected
    (not counting those beyond the trusted angle), and the model evaluations.
    """
    if not usable.any():
        return x, cov, 0, 0, 0
    noise = testbed.noise
    n_led = testbed.n_leds
    log_p = np.log(np.where(usable, power, 1.0))
    # At the readings, so fixed over the iterations; every lit LED's leakage, a clipped one's too.
    r_var = noise.reading_log_std(power, prm.power_log_std) ** 2
    up = receiver_up_axis(attitude)  # the attitude too
    x_prior = x
    x_i = x.copy()
    keep = usable.copy()
    h = np.zeros((n_led, _DIM))
    spent = 0
    for it in range(prm.iterations):
        pr, grad = received_power_gradient(testbed, x_i[_P], up_axis=up)
        spent += 1
        # The reading's mean is sqrt(M² + floor²) (eq. 12 with the noise floor): near the
        # floor a reading says little, and its gradient says so too.
        expected = np.maximum(noise.expected_reading_w(pr), TINY_W)
        h[:, _P] = grad * (pr / expected**2)[:, None]
        # IEKF: linearise at x_i, innovation relative to the prior.
        innovation = log_p - np.log(expected) - h @ (x_prior - x_i)
        if it == 0:
            s_diag = np.einsum("lk,kj,lj->l", h, cov, h) + r_var
            # Beyond the calibrated pattern's range the model is not trusted (see FusionParams).
            _, _, cos_psi, _ = geometry(testbed, x_i[_P], up_axis=up)
            trusted = usable & (cos_psi >= math.cos(math.radians(prm.max_emission_angle_deg)))
            keep = trusted & (innovation**2 <= prm.gate_sigma**2 * s_diag)
            gated = int((trusted & ~keep).sum())
            if not keep.any():
                return x, cov, 0, gated, spent
        hk = h[keep]
        s = hk @ cov @ hk.T + np.diag(r_var[keep])
        gain = np.linalg.solve(s, hk @ cov).T
        x_i = x_prior + gain @ innovation[keep]
    new_cov = cov - gain @ hk @ cov
    return x_i, 0.5 * (new_cov + new_cov.T), int(keep.sum()), gated, spent


__all__ = [
    "STATUS_DEGRADED",
    "Fusion",
    "FusionFilter",
    "FusionFix",
    "FusionParams",
    "FusionResult",
    "fusion_result",
    "position_std_m",
    "replay",
    "transition_matrix",
]

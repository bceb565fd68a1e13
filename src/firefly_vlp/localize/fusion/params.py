"""The fusion filter's parameters: noise model, gates and guards (SI units)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

from firefly_vlp.errors import InputError, check_number
from firefly_vlp.localize.inputs import InputParams
from firefly_vlp.localize.liftoff import LiftoffParams
from firefly_vlp.testbed import Testbed


@dataclass(frozen=True, kw_only=True)
class FusionParams(InputParams):
    """Noise model and gates of the fusion filter (SI units).

    Defaults: q_z (``vertical_acc_density``, m/s²/√Hz: white acceleration, so the filter does
    not depend on how often samples arrive) covers the logged vertical acceleration's error;
    q_h and τ the horizontal manoeuvres of a small quadrotor (the stationary speed spread is
    q_h·sqrt(τ/2) = 0.18 m/s); σ_baro is the spread of the Crazyflie barometer (0.1-0.3 m in the
    real logs' hover segments); σ_b lets its zero drift wander by centimetres per second; σ_P
    (``power_log_std``) is explained in the package docstring (:mod:`firefly_vlp.localize.fusion`).

    Where they come from: the noise levels, gates and guards were chosen on the real flights
    t1-t4 (leave-one-flight-out calibrated) and checked on t5-t8; ``max_emission_angle_deg``
    from the calibrated model's residuals on the real flights; the pad's guard from the spin-up
    dip seen in every real flight (t8's first fix was 0.55 m off without it).

    The accelerometer's bias, clip, fault and stale-input rules and their parameters
    (``acc_bias_samples``, ``max_acceleration_mps2``, ``max_hold_s``,
    ``implausible_acceleration_mps2``) are :class:`~firefly_vlp.localize.inputs.InputParams`,
    the same as the height filter's; fusion applies the fault test to the driven axes only (the
    vertical, or all three with ``use_horizontal_acceleration``).
    """

    vertical_acc_density: float = 0.06
    horizontal_acc_density: float = 0.25
    horizontal_velocity_time_s: float = 1.0
    use_horizontal_acceleration: bool = False
    #: q_h scaled to the flight: at each power epoch q_h × max(1, level / ``manoeuvre_ref_mps2``),
    #: level the drone's sideways acceleration measured from its attitude
    #: (:mod:`~firefly_vlp.localize.fusion.manoeuvre`; 0 turns it off).  q_h and τ were chosen on
    #: flights at 0.22-0.26 m/s; a drone that manoeuvres harder outruns that model, and the
    #: horizontal lag then pulls the height (the powers barely inform it near 1.5 m): on
    #: Bitcraze's uSD flight (0.33 m/s median, level 0.40 m/s²) fusion's height fell 0.3 m
    #: below the truth.  The reference, 0.19 m/s², is the largest in-flight level of t1-t4 (0.186;
    #: 0.14-0.16 on average), so that the model chosen on them is kept wherever the drone
    #: manoeuvres no harder than they did; checked on t5-t8 (levels up to 0.2, t6's spike 0.36).
    manoeuvre_ref_mps2: float = 0.19
    baro_std_m: float = 0.2
    baro_drift_std_m_per_sqrt_s: float = 0.03
    #: The barometer's zero settles in flight (:mod:`~firefly_vlp.localize.fusion.settle`): from
    #: ``baro_settle_s`` after lift-off on, the offset walks at
    #: ``baro_settled_drift_std_m_per_sqrt_s`` instead (inf: never; the early density all flight;
    #: so too without the lift-off detector, which needs the take-off height).
    #: 20 s: the real flights t1-t4 are 20-23 s airborne and their zero moves up to 50 cm within
    #: them, so the model chosen on them is kept for as long as they fly.  The settled density,
    #: chosen on Bitcraze's uSD flight (the only flight longer than 24 s; seed 1, checked on
    #: seeds 2-3, which change the synthesised light but not that barometer), is nearly none:
    #: its zero wanders ±15 cm about a flat level after 20 s, which ``baro_std_m`` covers.
    baro_settle_s: float = 20.0
    baro_settled_drift_std_m_per_sqrt_s: float = 0.003
    #: The barometer's error beyond its offset b (heightp's port of realz's states): b drifts
    #: at a rate ḃ whose prior spread is ``baro_rate_std_mps`` and which walks by
    #: ``baro_rate_walk_mps_per_sqrt_s``, and a wander w, Gauss-Markov of spread
    #: ``baro_wander_std_m`` and time constant ``baro_wander_time_s``, comes on top of the
    #: per-sample noise ``baro_std_m``.  Measured against the truth on t1-t4 in flight
    #: (``benchmarks/bench_baro_error.py --part baro``: the barometer less the true height, less
    #: each flight's own line, its structure function fitted by σ_n² + σ_w²(1 − e^(−τ/τ_w))):
    #: wander σ_w = 0.107 m, τ_w = 0.87 s; the lines' drift rates −0.002, +0.025, +0.003,
    #: +0.027 m/s (rms 0.018).  The same on t5-t8: 0.095 m, 0.63 s, rms 0.010 m/s.  All 0
    #: leaves both states out: the filter then has nine states (:attr:`baro_states`).  On by
    #: default (the t1-t4 figures, the rate's walk 0), but only where the LEDs' model has a
    #: diffuse term (``baro_states_need_diffuse``): LOFO with the LEDs' pattern and diffuse
    #: term fitted (``--calibration loo-pattern-diffuse``) fusion 15.18 / 35.94 / 10.88 ->
    #: 12.39 / 29.12 / 7.61 cm (mean / max / height MAE; t1-t4 17.11 -> 13.26, t5-t8 13.24 ->
    #: 11.51), the smoother 13.27 / 24.70 / 5.49, issue 17's faults at most 1.12 × on average
    #: (the drift's worst flight 1.64 -> 1.69 ×, the −0.5 m climb step's 1.40 -> 1.43 ×).
    baro_rate_std_mps: float = 0.018
    baro_rate_walk_mps_per_sqrt_s: float = 0.0
    baro_wander_std_m: float = 0.107
    baro_wander_time_s: float = 0.87
    #: The barometer's error states only where the LEDs' model reads the height without a bias
    #: (:func:`baro_states_for`): on a testbed whose LEDs carry a fitted diffuse term (a
    #: calibration with ``--calibration loo-diffuse`` or one that fits it), else the filter has
    #: nine states whatever the spreads above.  The calibrated Lambertian model alone reads the
    #: height 8-10 cm low (0.4 m low in the climb over the LEDs' centre), and the drift rate
    #: integrates that bias: on the real flights LOFO the states lose under the Lambertian
    #: calibration (fusion 14.27 -> 22.85 cm) and uncalibrated (20.39 -> 31.40), and pay with
    #: the diffuse term fitted (15.47 -> 13.13).  False: wherever the spreads are set.
    baro_states_need_diffuse: bool = True
    power_log_std: float = 1.0
    #: The LEDs' common errors, learnt in flight (the two things a calibration fits, common to
    #: all LEDs): the gain e^c (``power_gain_std``: the prior and stationary spread of c) and the
    #: Lambertian order m_i + Δm (``power_order_std``), each a Gauss-Markov process of time
    #: constant ``power_common_time_s`` (inf: constants); 0 leaves one out (the default).
    #: For an uncalibrated testbed: the nominal firefly-logs model reads the synthesised LEDs
    #: (the gains and orders calibration fits on the real flights) with a common log error of
    #: sd 0.71 that stays correlated for over 10 s (0.73 at 10 s), and a least-squares common
    #: (c, Δm) at the truth is (−0.76, −4.7) on the uSD flight; on the real flights
    #: leave-one-flight-out calibrated the common error is sd 0.39-0.73, decorrelated within
    #: 1 s, and (c, Δm) ≈ (0.0, −1.6).  Learning them (0.5, 1.5, 60 s, chosen on uSD seed 1)
    #: makes fusion beat Firefly's height on the uncalibrated uSD flights, but on calibrated
    #: flights the extra freedom takes the LEDs' height information the barometer needs (t2
    #: and t4 LOFO 17.7 / 10.7 cm -> 24.4 / 19.2 cm), and on the real flights uncalibrated too
    #: (mean / max / height MAE 20.39 / 43.22 / 12.46 -> 23.60 / 49.68 / 18.72 cm; the gain
    #: alone 25.61, the order alone 20.25 cm mean): the real barometers' zero moves fast early
    #: in flight and only the powers bring it back.  So it is off by default.  (With the
    #: settled barometer, ``baro_settle_s``, uSD uncalibrated seeds 1-3: 28.02 / 16.04 learnt
    #: against 29.44 / 17.40 cm not.)
    power_gain_std: float = 0.0
    power_order_std: float = 0.0
    power_common_time_s: float = math.inf
    initial_xy_std_m: float = 1.0
    #: The stated take-off height's uncertainty (m): with the lift-off detector the height
    #: keeps this prior on the pad (only its speed is held at zero there), so that the
    #: barometer on the pad and the LEDs and barometer in flight can move it.  Chosen on t1-t4
    #: among 0.05 / 0.1 / 0.15 / 0.2 m: 15.75 / 15.09 / 15.15 / 15.15 cm mean (the height
    #: held on the pad instead: 15.74 cm).
    initial_z_std_m: float = 0.1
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
    #: The epoch's own Firefly 2D fix is computed only where it is needed: while the filter is
    #: not initialised or its horizontal position is uncertain, after a gap, and while a
    #: divergence is suspected (the last epoch gated an LED out or its fix lay apart).  True:
    #: at every epoch with three strong LEDs, as before issue 14 (the divergence test then
    #: sees every epoch; it costs a full Firefly fix per epoch).
    fix_every_epoch: bool = False
    #: When fewer than three LEDs are within ``max_emission_angle_deg`` but at least three read
    #: strong (low over the LEDs, where the trusted cone is narrow), the epoch's own Firefly 2D
    #: fix (from every strong LED, at the filter's height) is taken in as a measurement of x and
    #: y of spread ``fix_xy_std_m`` that moves the horizontal state only (a Schmidt update: the
    #: fix is taken at the filter's height and must not move it).  Without it the horizontal
    #: state coasted on one or two LEDs: on Bitcraze's uSD flight lit with firefly-logs (seed
    #: 1, 0.47 m up) fusion's error grew to 1.6 m there.  Chosen on t1-t4 (LOFO: mean / max /
    #: height MAE 14.85 / 35.2 / 10.18 cm against 15.09 / 34.99 / 9.99 without; taking the fix
    #: into every state instead, 15.99 / 37.34 / 11.53) and uSD seed 1 (40.1 against 43.1 cm,
    #: max 82 against 159 cm).
    fix_when_few_trusted: bool = True
    iterations: int = 3
    degraded_trace_m2: float = 0.25
    #: Barometer steps, told early (:class:`~firefly_vlp.localize.fusion.guards.StepDetector`):
    #: an innovation ``baro_jump_trigger_m`` off the last few opens a watch of
    #: ``baro_step_after`` samples, held out; if they keep a level of their own (within
    #: ``baro_step_spread_m``) at least ``baro_jump_m`` from the one before, and no debiased
    #: vertical acceleration beyond ``knock_mps2`` came from ``max_hold_s`` before the watch on
    #: (the height cannot have run off), the zero stepped and the offset moves by the jump.  On
    #: the real flights t1-t8 the barometer's own level moves by at most 0.29 m from five samples
    #: to the next five in flight (the truth's noise included); the thresholds were chosen on
    #: t1-t4, where no clean flight has a step told, and checked on t5-t8 (none either).
    #: ``baro_step_after = 0`` turns the detector off.
    baro_step_after: int = 4
    baro_jump_trigger_m: float = 0.25
    baro_jump_m: float = 0.35
    baro_step_spread_m: float = 0.25
    knock_mps2: float = 5.0
    #: The climb's check (``climb_check``; once, ``LiftoffParams.coast_s`` after lift-off, unless
    #: a suspect spell or step watch is open, which arbitrate themselves): the barometer's height
    #: (the median of its last ``climb_check_samples`` readings less its offset as the drone left
    #: the pad and the steps told since) against the accelerometer's own climb from the pad since
    #: spin-up (:attr:`~firefly_vlp.localize.liftoff.LiftoffDetector.coast_m`).  A difference
    #: of at least ``baro_jump_m`` is a step in the zero that the propwash dip's tail hid from
    #: the step detector (which sees jumps): the offset is re-anchored by it and the height then
    #: measured as the accelerometer's (spread ``climb_coast_std_m``: the accelerometer's climb is
    #: within 0.08 m of the truth then on t1-t4, 0.17 m on t5-t8).  On the clean real flights
    #: the difference is within ±0.12 m but on t3 (+0.31 m: its dip runs into the climb and the
    #: barometer overshoots), so no clean flight tells a step; with a -0.5 m step 0.5 s into the
    #: climb it is -0.40 m on t5 (told: 1.92 -> 1.51 × the clean mean) and -0.19 m on t3 (not
    #: told).  Designed on the traces of t3 and t5 with that step; its threshold is the step
    #: detector's (chosen on t1-t4).
    climb_check: bool = True
    climb_check_samples: int = 3
    climb_coast_std_m: float = 0.1
    #: While a barometer suspect spell or step watch is open (the barometer held out), the
    #: powers' update is a Schmidt update that moves neither the height, its speed nor the
    #: barometer's offset: the height coasts on the accelerometer until the spell's end or its
    #: arbitration.  The powers' height alone sits low on the real flights (about 0.25 m, from
    #: the pad's grazing angles up), and with the barometer out it pulled the coasting height
    #: down: on t3 with a +0.5 m step 0.5 s into the climb the height fell 0.36 m below the
    #: accelerometer's own coast within the 2 s spell, so that the arbitration then chose the
    #: wrong height.  Chosen on t1-t4 with the faults of ``benchmarks/bench_height.py --part
    #: faults`` (that step: worst flight 1.94 -> 1.26 x the clean mean; clean flights 14.34 ->
    #: 14.32 cm mean over t1-t8), checked on t5-t8.
    hold_height_on_suspect: bool = True
    #: The take-off pad's phases, told by :mod:`~firefly_vlp.localize.liftoff` from the
    #: accelerometer and the barometer, never from the estimate (``use_liftoff_detector``; the
    #: rule below, on the estimate, is kept for ``False``): resting, the speed is held at zero
    #: and a barometer sample off the gate is a step in its zero (``pad_reanchor_after`` of
    #: them in a row re-anchor it: the height is known there to ``initial_z_std_m``);
    #: spinning, the accelerometer takes the climb in from spin-up, bounded below by the pad
    #: (the real drones rise 2-4 cm before the truth's 3 cm lift-off is told); the barometer
    #: samples from spin-up to ``propwash_s`` after lift-off are the propwash dip's, dropped
    #: (the real logs read 12-24 cm low 0.1 s after lift-off, within 5 cm after 0.2 s).
    #: Chosen on t1-t4 (spin-up and lift-off as the detector's own docstring says).
    use_liftoff_detector: bool = True
    liftoff: LiftoffParams = field(default_factory=LiftoffParams)
    propwash_s: float = 0.3
    pad_reanchor_after: int = 5
    #: Touch-down (with the lift-off detector, from ``liftoff.coast_s`` after lift-off on):
    #: the vertical acceleration's shake (its spread, weighted exponentially over
    #: ``touchdown_shake_time_s``) beyond ``touchdown_shake_mps2``, or an implausible sample
    #: (an impact beyond ``implausible_acceleration_mps2``), while the drone is near its pad:
    #: the filter's height within ``touchdown_margin_m`` of it, or the latest power epoch (at
    #: most ``max_coast_s`` old) explained better at the pad's height than at the filter's (the
    #: LEDs arbitrate, as for a suspect barometer).  The drone is then on its pad again: the
    #: height set to it (known to ``initial_z_std_m``, its speed zero) and held there while it
    #: rests, the pad's phases told afresh by a new lift-off detector without the time-out
    #: (``LiftoffDetector(timeout=False)``: motors spinning on the ground are no lift-off; a
    #: drone that climbs again is followed).  Without
    #: The landing's own shake (until ``touchdown_settle_s`` after its last sample past the
    #: level) is kept from the new lift-off detector, whose climb rule its bounces would pass
    #: (the landings' shake lasts 0.3-0.6 s on t2, t6 and t7), and so are its barometer
    #: samples (the landing's propwash, as the spin-up dip; on the uSD flight they passed its
    #: barometer-alone rule).  Without
    #: it the landing's fall and impact were integrated (the impact's samples beyond 3 g are
    #: dropped, the fall's are not): the height went 1.2 m below the floor on t6 and t7 before
    #: the room's bound clipped it, and on t2 it stayed 0.5 m above the pad after touch-down.
    #: The level: 1.6 × the largest in-flight shake of t1-t4 (0.63 m/s², t1; t2's touch-down,
    #: the only one in t1-t4, passes it 0.05 s after the truth reaches the pad, with the
    #: filter's height 0.46 m above the pad and the LEDs not deciding: hence the margin); checked on
    #: t5-t8 (in flight at most 0.69 m/s², t7's climb; t6 and t7 tell their landings 0.22 and
    #: 0.25 s before the truth reaches the pad, as the motors stop 0.1 m above it).
    use_touchdown_detector: bool = True
    touchdown_shake_mps2: float = 1.0
    touchdown_shake_time_s: float = 0.1
    touchdown_margin_m: float = 0.5
    touchdown_settle_s: float = 0.5
    #: Without the lift-off detector (``use_liftoff_detector = False``), the take-off pad (when
    #: the log gives its height z₀): the drone cannot be below it.  Until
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
        super().__post_init__()
        positive = (
            "vertical_acc_density",
            "horizontal_acc_density",
            "horizontal_velocity_time_s",
            "baro_std_m",
            "baro_wander_time_s",
            "initial_xy_std_m",
            "initial_z_std_m",
            "gate_sigma",
            "degraded_trace_m2",
            "power_log_std",
            "max_coast_s",
            "pad_std_m",
            "pad_hold_sigma",
            "baro_jump_trigger_m",
            "baro_jump_m",
            "baro_step_spread_m",
            "knock_mps2",
            "climb_coast_std_m",
            "touchdown_shake_mps2",
            "touchdown_shake_time_s",
            "touchdown_settle_s",
        )
        for name in positive:
            check_number(f"fusion {name}", getattr(self, name))
        check_number("fusion baro_drift_std_m_per_sqrt_s", self.baro_drift_std_m_per_sqrt_s, allow_low=True)
        settled = self.baro_settled_drift_std_m_per_sqrt_s
        check_number("fusion baro_settled_drift_std_m_per_sqrt_s", settled, allow_low=True)
        if self.baro_settle_s != math.inf:
            check_number("fusion baro_settle_s", self.baro_settle_s, allow_low=True)
        check_number("fusion manoeuvre_ref_mps2", self.manoeuvre_ref_mps2, allow_low=True)
        check_number("fusion pad_margin_m", self.pad_margin_m, allow_low=True)
        check_number("fusion touchdown_margin_m", self.touchdown_margin_m, allow_low=True)
        check_number("fusion propwash_s", self.propwash_s, allow_low=True)
        check_number("fusion power_gain_std", self.power_gain_std, allow_low=True)
        check_number("fusion power_order_std", self.power_order_std, allow_low=True)
        for name in ("baro_rate_std_mps", "baro_rate_walk_mps_per_sqrt_s", "baro_wander_std_m"):
            check_number(f"fusion {name}", getattr(self, name), allow_low=True)
        if not math.isinf(self.power_common_time_s):
            check_number("fusion power_common_time_s", self.power_common_time_s)
        if self.baro_step_after < 0:
            raise InputError("fusion baro_step_after must be >= 0 (0: no step detector)")
        counts = (
            self.iterations,
            self.lost_after_epochs,
            self.baro_reanchor_after,
            self.baro_clear_after,
            self.pad_reanchor_after,
            self.climb_check_samples,
        )
        if min(counts) < 1:
            raise InputError("fusion iteration and sample counts must be >= 1")

    @property
    def baro_states(self) -> bool:
        """Whether the state carries the barometer's drift rate and wander (any of their
        spreads above 0): eleven states, else nine."""
        spreads = (self.baro_rate_std_mps, self.baro_rate_walk_mps_per_sqrt_s, self.baro_wander_std_m)
        return max(spreads) > 0


def baro_states_for(prm: FusionParams, testbed: Testbed) -> FusionParams:
    """``prm`` as a filter on ``testbed`` takes it: without the barometer's error states where
    ``baro_states_need_diffuse`` and no LED of the testbed has a diffuse term (the LEDs'
    model is then the bare Lambertian, whose height bias the drift rate would integrate)."""
    if not prm.baro_states or not prm.baro_states_need_diffuse or any(testbed.diffuse_powers_w > 0):
        return prm
    return replace(prm, baro_rate_std_mps=0.0, baro_rate_walk_mps_per_sqrt_s=0.0, baro_wander_std_m=0.0)


__all__ = ["FusionParams", "baro_states_for"]

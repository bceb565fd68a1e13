"""``fusion``: a causal, multi-rate extended Kalman filter over VLP, IMU and barometer.

State x = [p (3), v (3), b, c, Δm] — position and velocity in the testbed frame, the barometer's
zero offset b (m), and the LEDs' common gain (log) and Lambertian order errors, learnt in flight
for a testbed nobody calibrated (``FusionParams.power_gain_std``; by default they are left out:
known, zero, with zero variance); where the LEDs' model has a diffuse term, the barometer's
drift rate ḃ and wander w follow (x = [..., ḃ, w]: ``FusionParams.baro_states_need_diffuse``).
Streams are consumed in time order as they arrive; an estimate is reported
at each received-power epoch, after every sample at or before it.  :class:`FusionFilter` holds
the recursive state and takes one sample at a time; :class:`FusionStream` is fusion's streaming
form over it (``streaming_localizer(Fusion(), ...)`` feeds it live), and the batch path is the
replay of a log through that form (:func:`~firefly_vlp.localize.streaming.replay`, the one
replay loop), with the same estimates.

*Prediction* over dt (at every sample of any stream)::

    vertical:    p_z ← p_z + v_z·dt + a_z·dt²/2,   v_z ← v_z + a_z·dt                (eq. 10)
    horizontal:  v ← φ·v,  p ← p + τ·(1 − φ)·v,    φ = e^(−dt/τ)
    P ← F P Fᵀ + Q: continuous white acceleration (densities q_z, q_h), random-walk b (eq. 11;
                 slower once the barometer's zero has settled in flight: fusion.settle)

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

Low over the LEDs, where fewer than three lie within the trusted angle, the epoch's own Firefly
2D fix (from every strong LED) is taken in as a measurement of the horizontal state alone
(``fix_when_few_trusted``).

Every update is *gated*: an LED whose normalised innovation exceeds ``gate_sigma``, or that is
seen beyond ``max_emission_angle_deg`` off its axis, is left out of that epoch.  One LED out is
an outlier; two or more count as a sign the state is off (below).  The height is kept above the
LED plane.  The horizontal state is (re-)initialised from the epoch's own Firefly 2D fix at the
filter's height at the start, after a gap, and when fixes and filter disagree for
``lost_after_epochs`` epochs.  That fix is computed only where it is needed (issue 14): before
the first fix, while the horizontal position is uncertain, after a gap, and while a divergence
is suspected (the last epoch gated an LED out, or its fix lay apart); on the 8 real flights
this changed no estimate and cut the model evaluations per fix from 15-18 to 3
(``fix_every_epoch`` restores the old rule).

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

The package, in data-flow order: :mod:`.params` (:class:`FusionParams`), :mod:`.models` (the
process and measurement models, each with its Jacobian, and the Kalman updates),
:mod:`.guards` (barometer spells, re-anchoring, divergence), :mod:`.init` (the prior and the
horizontal (re-)initialisation), :mod:`.pad` (the take-off pad's bound and the climb check),
:mod:`.filter` (:class:`FusionFilter`, the streaming form) and
:mod:`.localizer` (:class:`Fusion` and its streaming form :class:`FusionStream`; the batch path
replays a log through that form).  The arithmetic of the models and updates is compiled once, in
:mod:`.kernels` (numba, cached on disk, imported when a filter is first built).  The
accelerometer's bias and stale-input rules are :mod:`~firefly_vlp.localize.inputs`, shared with
the height filter.
"""

from firefly_vlp.localize.base import STATUS_DEGRADED
from firefly_vlp.localize.fusion.filter import FusionFilter, FusionFix
from firefly_vlp.localize.fusion.localizer import (
    Fusion,
    FusionResult,
    FusionStream,
    fusion_estimates,
    fusion_result,
    position_std_m,
)
from firefly_vlp.localize.fusion.models import transition_matrix
from firefly_vlp.localize.fusion.params import FusionParams

__all__ = [
    "STATUS_DEGRADED",
    "Fusion",
    "FusionFilter",
    "FusionFix",
    "FusionParams",
    "FusionResult",
    "FusionStream",
    "fusion_estimates",
    "fusion_result",
    "position_std_m",
    "transition_matrix",
]

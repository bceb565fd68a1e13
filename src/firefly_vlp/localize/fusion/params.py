"""The fusion filter's parameters: noise model, gates and guards (SI units)."""

from __future__ import annotations

from dataclasses import dataclass

from firefly_vlp.errors import InputError, check_number
from firefly_vlp.localize.inputs import InputParams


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
    #: The epoch's own Firefly 2D fix is computed only where it is needed: while the filter is
    #: not initialised or its horizontal position is uncertain, after a gap, and while a
    #: divergence is suspected (the last epoch gated an LED out or its fix lay apart).  True:
    #: at every epoch with three strong LEDs, as before issue 14 (the divergence test then
    #: sees every epoch; it costs a full Firefly fix per epoch).
    fix_every_epoch: bool = False
    iterations: int = 3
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
        super().__post_init__()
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
            "pad_std_m",
            "pad_hold_sigma",
        )
        for name in positive:
            check_number(f"fusion {name}", getattr(self, name))
        check_number("fusion baro_drift_std_m_per_sqrt_s", self.baro_drift_std_m_per_sqrt_s, allow_low=True)
        check_number("fusion pad_margin_m", self.pad_margin_m, allow_low=True)
        counts = (
            self.iterations,
            self.lost_after_epochs,
            self.baro_reanchor_after,
            self.baro_clear_after,
        )
        if min(counts) < 1:
            raise InputError("fusion iteration and sample counts must be >= 1")


__all__ = ["FusionParams"]

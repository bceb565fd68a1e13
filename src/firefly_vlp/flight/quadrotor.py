"""Quadrotor: the attitude a trajectory demands, and the disturbances that shake it.

A quadrotor pushes along its body z axis.  To follow the acceleration a (world frame) against
gravity g and a gust's specific force w (wind force per unit mass), its specific thrust is::

    f = a + g·ẑ − w                                                                (eq. 1)

and its thrust axis is b₃ = f/|f| exactly (no small-angle approximation).  With the yaw ψ given,
write f in the yawed frame, f' = Rz(−ψ)·f.  For R = Rz(ψ)·Ry(θ)·Rx(φ) (roll φ, pitch θ, ZYX body
to world, as :func:`firefly_vlp.channel.rotation_matrix`), the third column of Ry(θ)·Rx(φ) is
(cos φ·sin θ, −sin φ, cos φ·cos θ), hence::

    θ = atan2(f'_x, f'_z),      φ = atan2(−f'_y, √(f'_x² + f'_z²))                  (eq. 2)

A level acceleration a along x thus tilts the drone by atan(a/g) about y.

Disturbances are drawn once per flight from a ``numpy.random.Generator`` and are then fixed,
smooth functions of time, so the pose can be evaluated at any times (the receiver's 1 kHz samples
as well as the sensors' stamps) and agree:

* gusts: each horizontal axis of w is a sum of K sinusoids with frequencies drawn uniformly in a
  band, random phases and amplitude σ_w·√(2/K), so its standard deviation is σ_w          (eq. 3)
* attitude oscillation: roll and pitch each gain A·sin(2π·f_osc·t + ϕ), ϕ random         (eq. 4)

Both act only in the air: they fade in (smoothstep) over ``airborne_blend_s`` after lift-off and
out before touchdown, so the drone sits level on its pad.  The position follows the trajectory
exactly (a perfect tracking controller); disturbances change only the attitude.

Motors spin up ``spin_up_lead_s`` before lift-off over ``spin_up_s`` (smoothstep) and stop
``spin_down_lag_s`` after touchdown.  The motor level, 0 when off and 1 at hover thrust, is::

    m = ramp(t)·|f|/g                                                              (eq. 5)

The barometer's propwash error and the accelerometer's vibration noise scale with it.  Lift-off
and touchdown come from :class:`GroundContact`: by default the last instant the trajectory rests
where it starts and the first it rests where it ends (:func:`ground_contact`).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from firefly_vlp.attitude import STANDARD_GRAVITY_MPS2 as GRAVITY_MPS2
from firefly_vlp.errors import InputError
from firefly_vlp.flight.trajectory import Kinematics, Trajectory, grid_times
from firefly_vlp.testbed import FloatArray


def attitude_for_thrust(specific_thrust_mps2: ArrayLike, yaw_rad: ArrayLike = 0.0) -> FloatArray:
    """Roll, pitch, yaw (..., 3) whose body z axis is along ``specific_thrust_mps2`` (..., 3), eq. 2."""
    from firefly_vlp.flight.kernels import thrust_attitude  # compiled on first use: f' = Rz(−ψ)·f, eq. 2

    f = np.asarray(specific_thrust_mps2, dtype=float)
    psi = np.broadcast_to(np.asarray(yaw_rad, dtype=float), f.shape[:-1])
    flat = np.ascontiguousarray(f.reshape(-1, 3))
    return thrust_attitude(flat, np.ascontiguousarray(psi.ravel())).reshape(*f.shape[:-1], 3)


def attitude_for_acceleration(acceleration_mps2: ArrayLike, yaw_rad: ArrayLike = 0.0) -> FloatArray:
    """Roll, pitch, yaw (..., 3) a quadrotor needs for ``acceleration_mps2`` (..., 3), eq. 1-2, no wind."""
    a = np.asarray(acceleration_mps2, dtype=float)
    return attitude_for_thrust(a + np.array([0.0, 0.0, GRAVITY_MPS2]), yaw_rad)  # (eq. 1)


@dataclass(frozen=True, kw_only=True)
class Quadrotor:
    """Disturbances and motor timing (module docstring); SI units, angles in rad.

    The default gusts and oscillation make the paper route tilt by up to 4.6-6.8° above 0.7 m
    (median of 30 seeds 5.8°), where the real logs reach 5.6-7.0° (median 6.5°); the logs' small
    5 Hz attitude bump is worth 0.1-0.15°.  See ``flight/__init__`` for the measurements.
    """

    gust_std_mps2: float = 0.15
    gust_band_hz: tuple[float, float] = (0.2, 1.2)
    gust_components: int = 8
    oscillation_amplitude_rad: float = math.radians(0.2)
    oscillation_frequency_hz: float = 5.0
    spin_up_lead_s: float = 0.5
    spin_up_s: float = 0.3
    spin_down_lag_s: float = 0.2
    airborne_blend_s: float = 0.5

    def __post_init__(self) -> None:
        for name in ("gust_std_mps2", "oscillation_amplitude_rad", "spin_up_lead_s", "spin_down_lag_s"):
            if not getattr(self, name) >= 0:
                raise InputError(f"quadrotor {name} must be >= 0, got {getattr(self, name)}")
        for name in ("spin_up_s", "airborne_blend_s", "oscillation_frequency_hz"):
            if not getattr(self, name) > 0:
                raise InputError(f"quadrotor {name} must be positive, got {getattr(self, name)}")
        low, high = self.gust_band_hz
        if not 0 < low <= high:
            raise InputError(f"quadrotor gust_band_hz must be 0 < low <= high, got {self.gust_band_hz}")
        if self.gust_components < 1:
            raise InputError(f"quadrotor gust_components must be at least 1, got {self.gust_components}")

    @classmethod
    def ideal(cls) -> Quadrotor:
        """No gusts and no oscillation: the attitude is eq. 1-2 of the trajectory alone."""
        return cls(gust_std_mps2=0.0, oscillation_amplitude_rad=0.0)


@dataclass(frozen=True, kw_only=True)
class GroundContact:
    """When the drone leaves and regains its pad, and the pad's height (the photodiode's z on it).

    ``liftoff_s = -inf`` means airborne from the start, ``touchdown_s = inf`` airborne to the end;
    ``pad_height_m = -inf`` means no pad (no propwash near the ground).
    """

    liftoff_s: float
    touchdown_s: float
    pad_height_m: float

    def __post_init__(self) -> None:
        if math.isnan(self.liftoff_s) or math.isnan(self.touchdown_s) or math.isnan(self.pad_height_m):
            raise InputError("ground contact times and pad height must not be NaN")
        if self.touchdown_s < self.liftoff_s:
            raise InputError(
                f"ground contact touchdown_s {self.touchdown_s} is before liftoff_s {self.liftoff_s}"
            )

    @classmethod
    def airborne(cls) -> GroundContact:
        """In the air from start to end, far from any ground."""
        return cls(liftoff_s=-math.inf, touchdown_s=math.inf, pad_height_m=-math.inf)


#: Samples of the lift-off and touchdown search evaluated at once: the first chunk from each end,
#: then twice as many each time up to the last (a flight usually rests for a few seconds only, so
#: the search mostly ends in its first chunks; memory is bounded by the last).
_CONTACT_FIRST_CHUNK = 1 << 10
_CONTACT_CHUNK = 1 << 14


def _chunks_from_the_ends(n: int) -> tuple[list[slice], list[slice]]:
    """Slices covering range(n) in growing chunks: from the start forwards, and from the end
    backwards (each listed in search order)."""
    forward, backward = [], []
    lo, hi, size = 0, n, _CONTACT_FIRST_CHUNK
    while lo < n:
        forward.append(slice(lo, min(lo + size, n)))
        backward.append(slice(max(hi - size, 0), hi))
        lo, hi, size = lo + size, hi - size, min(2 * size, _CONTACT_CHUNK)
    return forward, [c for c in backward if c.start < c.stop]


def _moved(trajectory: Trajectory, t_s: FloatArray, rest_m: FloatArray, tolerance_m: float) -> np.ndarray:
    """Indices of the times ``t_s`` at which the trajectory is more than ``tolerance_m`` from ``rest_m``."""
    p = trajectory.evaluate(t_s).position_m
    return np.flatnonzero(np.linalg.norm(p - rest_m, axis=1) > tolerance_m)


def ground_contact(
    trajectory: Trajectory, *, tolerance_m: float = 1e-6, step_s: float = 1e-3
) -> GroundContact:
    """Lift-off and touchdown of a trajectory that rests on a pad at its ends.

    A trajectory that starts (ends) with non-zero velocity or acceleration is airborne there.
    Otherwise it lifts off at the last sample (every ``step_s``) before it first moves more than
    ``tolerance_m`` from its start, and touches down at the first sample after which it stays
    within ``tolerance_m`` of its end.  The pad is at the starting height (else the ending one).
    A trajectory that never moves never lifts off.
    """
    n = max(int(np.ceil((trajectory.end_s - trajectory.start_s) / step_s)) + 1, 2)

    def t(lo: int, hi: int) -> FloatArray:  # np.linspace(start, end, n)[lo:hi], not all held
        return grid_times(trajectory.start_s, trajectory.end_s, n, lo, hi)

    ends = trajectory.evaluate(np.concatenate([t(0, 1), t(n - 1, n)]))
    first, last = ends.position_m

    def at_rest(i: int) -> bool:
        # Tolerances, not zeros: a polynomial's derivatives at the end of a piece carry rounding.
        return bool(
            np.all(np.abs(ends.velocity_mps[i]) <= 1e-9) and np.all(np.abs(ends.acceleration_mps2[i]) <= 1e-7)
        )

    # The first sample that moved from the start and the last that moved from the end, searched
    # a chunk of samples at a time from each end (a long flight's samples are never all held,
    # and the search stops at lift-off and touchdown).
    forward, backward = _chunks_from_the_ends(n)
    moved_from_start = next(
        (
            c.start + hits[0]
            for c in forward
            if (hits := _moved(trajectory, t(c.start, c.stop), first, tolerance_m)).size
        ),
        None,
    )
    if moved_from_start is None:
        return GroundContact(liftoff_s=math.inf, touchdown_s=math.inf, pad_height_m=float(first[2]))
    moved_from_end = next(
        c.start + hits[-1]
        for c in backward
        if (hits := _moved(trajectory, t(c.start, c.stop), last, tolerance_m)).size
    )
    liftoff = float(t(moved_from_start - 1, moved_from_start)[0]) if at_rest(0) else -math.inf
    touchdown = float(t(moved_from_end + 1, moved_from_end + 2)[0]) if at_rest(-1) else math.inf
    if math.isfinite(liftoff):
        pad = float(first[2])
    elif math.isfinite(touchdown):
        pad = float(last[2])
    else:
        pad = -math.inf
    return GroundContact(liftoff_s=liftoff, touchdown_s=touchdown, pad_height_m=pad)


@dataclass(frozen=True, kw_only=True, eq=False)
class Disturbances:
    """One draw of the gusts (eq. 3) and the attitude oscillation (eq. 4)."""

    gust_frequency_hz: FloatArray  # (K, 2): component, horizontal axis
    gust_phase_rad: FloatArray  # (K, 2)
    gust_amplitude_mps2: float
    oscillation_frequency_hz: float
    oscillation_amplitude_rad: float
    oscillation_phase_rad: FloatArray  # (2,): roll, pitch

    @functools.cached_property
    def sines(self) -> tuple[FloatArray, FloatArray]:
        """Every sine's frequency (Hz) and phase (rad), (2K + 2,): the gust's K for x, its K
        for y, then the oscillation's for roll and pitch (as :func:`.kernels.flown` takes them)."""
        f, phase = self.gust_frequency_hz, self.gust_phase_rad
        oscillation = np.full(2, float(self.oscillation_frequency_hz))
        return (
            np.ascontiguousarray(np.concatenate([f[:, 0], f[:, 1], oscillation]), dtype=float),
            np.ascontiguousarray(
                np.concatenate([phase[:, 0], phase[:, 1], self.oscillation_phase_rad]), dtype=float
            ),
        )

    def gust_mps2(self, t_s: FloatArray) -> FloatArray:
        """Gust specific force w (n, 3) at ``t_s`` (n,), horizontal (eq. 3)."""
        from firefly_vlp.flight.kernels import sum_of_sines  # compiled on first use

        w = np.zeros((len(t_s), 3))
        w[:, :2] = sum_of_sines(  # (eq. 3)
            np.ascontiguousarray(t_s, dtype=float),
            self.gust_frequency_hz,
            self.gust_phase_rad,
            self.gust_amplitude_mps2,
        )
        return w

    def oscillation_rad(self, t_s: FloatArray) -> FloatArray:
        """Roll, pitch, yaw offsets (n, 3) at ``t_s`` (n,) (eq. 4)."""
        from firefly_vlp.flight.kernels import sum_of_sines  # compiled on first use

        wobble = np.zeros((len(t_s), 3))
        wobble[:, :2] = sum_of_sines(  # (eq. 4): one sine per axis
            np.ascontiguousarray(t_s, dtype=float),
            np.full((1, 2), self.oscillation_frequency_hz),
            self.oscillation_phase_rad.reshape(1, 2),
            self.oscillation_amplitude_rad,
        )
        return wobble


def draw_disturbances(quadrotor: Quadrotor, rng: np.random.Generator) -> Disturbances:
    """Draw gust frequencies and phases and the oscillation's phases (always the same draws, in the
    same order, whatever the amplitudes, so switching one disturbance off leaves the other as it was)."""
    k = quadrotor.gust_components
    low, high = quadrotor.gust_band_hz
    frequency = rng.uniform(low, high, size=(k, 2))
    phase = rng.uniform(0.0, 2 * np.pi, size=(k, 2))
    oscillation_phase = rng.uniform(0.0, 2 * np.pi, size=2)
    return Disturbances(
        gust_frequency_hz=frequency,
        gust_phase_rad=phase,
        gust_amplitude_mps2=quadrotor.gust_std_mps2 * math.sqrt(2.0 / k),
        oscillation_frequency_hz=quadrotor.oscillation_frequency_hz,
        oscillation_amplitude_rad=quadrotor.oscillation_amplitude_rad,
        oscillation_phase_rad=oscillation_phase,
    )


@dataclass(frozen=True, kw_only=True, eq=False)
class FlightMotion:
    """A flown trajectory: the trajectory, the quadrotor, its ground contact and disturbance draw.

    Every method takes times ``t_s`` (n,) and is a fixed function of them.
    """

    trajectory: Trajectory
    quadrotor: Quadrotor
    ground: GroundContact
    disturbances: Disturbances

    def kinematics(self, t_s: ArrayLike) -> Kinematics:
        return self.trajectory.evaluate(np.asarray(t_s, dtype=float).ravel())

    def airborne_weight(self, t_s: ArrayLike) -> FloatArray:
        """0 on the pad, 1 in the air: a smoothstep over ``airborne_blend_s`` at lift-off and landing."""
        from firefly_vlp.flight.kernels import fades  # compiled on first use

        t = np.ascontiguousarray(t_s, dtype=float).ravel()
        g = self.ground
        return fades(t, g.liftoff_s, g.touchdown_s, self.quadrotor.airborne_blend_s)

    def motors_on(self, t_s: ArrayLike) -> FloatArray:
        """Motor ramp (n,): 0 off, 1 spinning (module docstring)."""
        from firefly_vlp.flight.kernels import fades  # compiled on first use

        t = np.ascontiguousarray(t_s, dtype=float).ravel()
        q, g = self.quadrotor, self.ground
        return fades(t, g.liftoff_s - q.spin_up_lead_s, g.touchdown_s + q.spin_down_lag_s, q.spin_up_s)

    def specific_thrust_mps2(self, t_s: ArrayLike) -> FloatArray:
        """f (n, 3), eq. 1, with the gust faded in the air."""
        t = np.asarray(t_s, dtype=float).ravel()
        return self._flown(t, self.kinematics(t), None, attitude=False)[0]

    def attitude_rad(self, t_s: ArrayLike) -> FloatArray:
        """True roll, pitch, yaw (n, 3): eq. 2 for f plus the oscillation (eq. 4) in the air."""
        t = np.asarray(t_s, dtype=float).ravel()
        return self._flown(t, self.kinematics(t), None, attitude=True)[1]

    def pose(
        self, t_s: ArrayLike, *, windows: tuple[int, float] | None = None
    ) -> tuple[FloatArray, FloatArray]:
        """True position (n, 3) m and attitude (n, 3) rad at ``t_s`` (n,), testbed frame.

        ``windows`` = (N, fs) says the times come in windows of N samples 1/fs apart, as the
        receiver's (:func:`~firefly_vlp.receiver.adc.sample_times_s`): the disturbances' sines
        are then taken once per window and carried along it by angle addition (the same
        attitude within a few units in the last place, at a twentieth of the sines; a window
        not on that grid is computed directly).  Without it every sine is taken at every time.
        """
        t = np.asarray(t_s, dtype=float).ravel()
        kinematics = self.kinematics(t)
        return kinematics.position_m, self._flown(t, kinematics, windows, attitude=True)[1]

    def motor_level(self, t_s: ArrayLike, kinematics: Kinematics | None = None) -> FloatArray:
        """m (n,), eq. 5: 0 with the motors off, about 1 at hover; ``kinematics`` the
        trajectory's at ``t_s`` when the caller has them already."""
        t = np.asarray(t_s, dtype=float).ravel()
        at = self.kinematics(t) if kinematics is None else kinematics
        thrust = self._flown(t, at, None, attitude=False)[0]
        return self.motors_on(t) * (np.linalg.norm(thrust, axis=1) / GRAVITY_MPS2)  # (eq. 5)

    def height_above_pad_m(self, t_s: ArrayLike, kinematics: Kinematics | None = None) -> FloatArray:
        """|z − pad height| (n,); infinite without a pad; ``kinematics`` as :meth:`motor_level`'s."""
        z = (self.kinematics(t_s) if kinematics is None else kinematics).position_m[:, 2]
        return np.abs(z - self.ground.pad_height_m)

    def _flown(
        self, t: FloatArray, kinematics: Kinematics, windows: tuple[int, float] | None, *, attitude: bool
    ) -> tuple[FloatArray, FloatArray]:
        """Eq. 1's f (n, 3) and, with ``attitude``, eqs. 2 and 4's attitude (n, 3), in one
        compiled pass over the times (:func:`firefly_vlp.flight.kernels.flown`; the trajectory
        is evaluated once per call and shared: the receiver asks for a pose at every sample)."""
        from firefly_vlp.flight.kernels import flown  # compiled on first use

        d, g = self.disturbances, self.ground
        samples, rate = (1, 1.0) if windows is None else (int(windows[0]), float(windows[1]))
        return flown(
            np.ascontiguousarray(t, dtype=float),
            np.ascontiguousarray(kinematics.acceleration_mps2, dtype=float),
            np.ascontiguousarray(kinematics.yaw_rad, dtype=float),
            g.liftoff_s,
            g.touchdown_s,
            self.quadrotor.airborne_blend_s,
            *d.sines,
            len(d.gust_frequency_hz),
            d.gust_amplitude_mps2,
            d.oscillation_amplitude_rad,
            GRAVITY_MPS2,
            samples,
            rate,
            attitude,
        )


def fly(
    trajectory: Trajectory,
    quadrotor: Quadrotor,
    rng: np.random.Generator,
    *,
    ground: GroundContact | None = None,
) -> FlightMotion:
    """Fly ``trajectory``, drawing the disturbances from ``rng``; ``ground`` defaults to detection.

    See :func:`ground_contact` for the detection.
    """
    return FlightMotion(
        trajectory=trajectory,
        quadrotor=quadrotor,
        ground=ground if ground is not None else ground_contact(trajectory),
        disturbances=draw_disturbances(quadrotor, rng),
    )

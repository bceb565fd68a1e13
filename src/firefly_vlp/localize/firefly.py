"""Firefly (paper §III): fused height, then 2D trilateration twice, the second time tilt-aware.

At each received-power epoch t, using only samples at or before t:

1. Height z(t) from the complementary filter of barometer and vertical acceleration, its drift
   pulled toward the Indirect-H height while nearly level (:mod:`~firefly_vlp.localize.height`);
   Indirect-H runs every ``indirect_h_every``-th epoch (4 by default) with its fast search.
2. A first 2D fix assuming the receiver parallel to the LEDs: parallel-model distances
   (channel eq. 3) at z, a linear least-squares start (eq. 5), then the maximum-likelihood solve
   with the level forward model.
3. A second 2D fix with the receiver's attitude: the maximum-likelihood solve with the full,
   tilt-aware forward model (true incidence angle from roll, pitch and yaw), started at step 2.

Deviations from the published method, and why:

* The paper re-computes distances with cos θ from the step-2 estimate (eq. 4) and solves the
  linear system again.  We minimise the likelihood of the powers under the tilt-aware model
  directly, which is the fixed point of that re-computation rather than one pass of it, and
  weights each LED by its noise instead of equally.
* The paper's incidence formula treats roll as an azimuth; we rotate the photodiode normal by
  the full attitude (checked against scipy's Rotation in the tests).
* The tilt gate compares |roll| and |pitch| (the reference compared signed angles).
* Indirect-H steers the drift only where the powers stand above the noise floor (see
  ``drift_min_snr``): on the take-off pad the readings are noise, and the paper's gate (level
  attitude) alone lets that noise pull the barometer toward a meaningless height.
* Causal throughout: no look-ahead filtering of the powers or the acceleration (the paper's
  offline analysis low-passed both at 0.1 Hz with a zero-phase filter).
* The drift correction's Indirect-H is the fast search (1 cm coarse grid, the 3 lowest minima
  refined at 1 mm: 263 evaluations instead of 2000) run every 4th epoch, as the paper allows
  (its drift correction may run every k-th epoch; the fast search is Plets et al.'s), not the
  exhaustive sweep at every epoch, which was about 90 % of the batch time (now about 10 %).
  Measured on the eight real flights (macro means): mean error 21.92 → 21.80 cm, height MAE
  13.43 → 13.24 cm, max 62.8 → 52.2 cm.  The fast search alone changes neither figure (it finds
  the exhaustive height at ≥ 98 % of the epochs, and ε = 0.003 makes the correction a slow
  pull); every 2nd epoch gives 21.93 / 13.37 cm, every 3rd 21.90 / 13.37, every 8th 21.72 /
  13.16.  On eight synthetic loops the mean error moves by −4.3 mm (paper testbed) and +0.6 mm
  (firefly-logs testbed).  ``FireflyParams(indirect_h=IndirectHParams(), indirect_h_every=1)``
  is the paper's exhaustive, every-epoch setting.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from firefly_vlp.errors import InputError
from firefly_vlp.layout import parallel_side
from firefly_vlp.localize.base import Estimates, check_layout
from firefly_vlp.localize.height import EVENT_KINDS, HeightFilter, HeightFilterParams
from firefly_vlp.localize.indirect_h import IndirectHParams, indirect_h_fix
from firefly_vlp.localize.streaming import StreamingLocalizer, replay
from firefly_vlp.localize.trilateration import (
    ML_COST_TOLERANCE,
    ML_MAX_ITERATIONS,
    ML_TOLERANCE_M,
    TINY_W,
    solve_readings,
)
from firefly_vlp.log import FlightLog
from firefly_vlp.testbed import FloatArray, Testbed


@dataclass(frozen=True, kw_only=True)
class FireflyParams:
    """Firefly's settings: the height filter, the Indirect-H it leans on, and how often."""

    height: HeightFilterParams = field(default_factory=HeightFilterParams)
    #: The fast search (1 cm coarse grid, 3 minima refined to 1 mm), every 4th epoch: see the
    #: module docstring for why, and what it changes.
    indirect_h: IndirectHParams = field(default_factory=lambda: IndirectHParams(coarse_step_m=0.01))
    indirect_h_every: int = 4
    #: Indirect-H feeds the drift correction only at epochs where every usable LED reads at
    #: least this many times the noise floor (``testbed.noise.floor_w``): on the pad, the
    #: readings are the floor alone and Indirect-H's height is meaningless.
    drift_min_snr: float = 3.0
    tilt_correction: bool = True

    def __post_init__(self) -> None:
        if self.indirect_h_every < 1:
            raise InputError(f"firefly indirect_h_every must be >= 1, got {self.indirect_h_every}")


#: Levenberg–Marquardt iterations of the level solve when the tilt-aware solve refines it.
LEVEL_START_ITERATIONS = 5


def trilaterate_twice(
    testbed: Testbed,
    power_w: FloatArray,
    usable: np.ndarray,
    z_m: FloatArray,
    attitude_rad: FloatArray | None,
) -> tuple[FloatArray, np.ndarray, FloatArray]:
    """Firefly steps 2 and 3 at known heights: (n, 2) positions, (n,) model evaluations, and
    (n,) the final solve's cost (the negative log-likelihood of the powers, up to a constant).

    Step 2: parallel-model distances (channel eq. 3), the linear start (eq. 5), the ML solve
    with a level receiver.  Step 3 (when ``attitude_rad`` (n, 3) is given): the ML solve with
    the tilt-aware model, started at step 2.  Rows without a fix are NaN.
    """
    from firefly_vlp.localize.compiled import model, solve  # numba: imported on first use

    z = np.ascontiguousarray(z_m, dtype=float)
    power, usable, floor = solve_readings(testbed, power_w, usable)
    n = len(z)
    tilted = attitude_rad is not None
    attitude = np.ascontiguousarray(attitude_rad, dtype=float) if tilted else np.zeros((n, 3))
    # With a tilt pass to follow, the level solve is only its starting point: a few steps bring it
    # into the tilted optimum's basin (converging it fully moved the final fixes by < 0.1 mm on
    # the real flights and cost half the run time).
    level_iterations = LEVEL_START_ITERATIONS if tilted else ML_MAX_ITERATIONS
    xy, evals, cost = np.full((n, 2), np.nan), np.ones(n, dtype=np.int64), np.full(n, np.nan)
    # Per row: parallel-model ranges (channel eq. 3) at z, the linear start (eq. 5), the level ML
    # solve, the tilt-aware one from there (rows without a fix stay NaN).
    solve.trilaterate_rows(
        model.model_arrays(testbed, TINY_W),
        power,
        usable,
        floor,
        testbed.noise.log_std**2,
        z,
        attitude,
        tilted,
        level_iterations,
        ML_MAX_ITERATIONS,
        ML_TOLERANCE_M,
        ML_COST_TOLERANCE,
        xy,
        evals,
        cost,
    )
    return xy, evals, cost


def drift_reference(
    testbed: Testbed, power_w: FloatArray, usable: np.ndarray, params: FireflyParams, sweep: np.ndarray
) -> tuple[FloatArray, np.ndarray]:
    """Step 1's Indirect-H heights (n,) (NaN where none) and their evaluations (n,).

    Indirect-H runs at the epochs where ``sweep`` (n,) is true, and its height is kept only where
    every usable LED stands ``drift_min_snr`` above the noise floor.
    """
    n = len(power_w)
    evals = np.zeros(n, dtype=int)
    if not sweep.any():  # no Indirect-H at these epochs (3 in 4 streamed ones): no heights to gate
        return np.full(n, np.nan), evals
    if sweep.all():  # e.g. a streamed epoch with its Indirect-H run
        ih, evals = indirect_h_fix(testbed, power_w, params.indirect_h, usable=usable)
    else:
        ih = np.full((n, 3), np.nan)
        ih[sweep], evals[sweep] = indirect_h_fix(
            testbed, power_w[sweep], params.indirect_h, usable=usable[sweep]
        )
    with np.errstate(invalid="ignore"):
        weakest = np.where(usable, power_w, np.inf).min(axis=-1)
    trusted = weakest >= params.drift_min_snr * testbed.noise.floor_w
    return np.where(trusted, ih[:, 2], np.nan), evals


def fixes(
    testbed: Testbed,
    power_w: FloatArray,
    usable: np.ndarray,
    z_m: FloatArray,
    attitude_rad: FloatArray | None,
    ih_evals: np.ndarray,
) -> tuple[FloatArray, np.ndarray, np.ndarray]:
    """Steps 2 and 3 at the fused heights: positions (n, 3), whether fixed (n,), evaluations (n,)."""
    xy, fix_evals, _ = trilaterate_twice(testbed, power_w, usable, z_m, attitude_rad)
    pos = np.empty((len(xy), 3))
    pos[:, :2], pos[:, 2] = xy, z_m
    fixed = np.all(np.isfinite(pos), axis=-1)
    return pos, fixed, np.where(fixed, ih_evals + fix_evals, 0)


@dataclass(frozen=True, kw_only=True)
class Firefly:
    """The Firefly localizer (see the module docstring).

    Its recursive definition is :class:`FireflyStream` (the height filter stepped sample by
    sample); the batch path is that definition replayed over the log
    (:func:`~firefly_vlp.localize.streaming.replay`), the fixes made for all epochs at once.
    """

    params: FireflyParams = field(default_factory=FireflyParams)
    name: str = "firefly"

    def locate(self, log: FlightLog) -> Estimates:
        return replay(log, self.streaming(log.testbed, log.takeoff_height_m))

    def streaming(self, testbed: Testbed, takeoff_height_m: float | None = None) -> FireflyStream:
        """Firefly one sample at a time (see :class:`FireflyStream`)."""
        return FireflyStream(self, testbed, takeoff_height_m)


class FireflyStream(StreamingLocalizer):
    """Firefly's recursive definition: the height filter's state, the latest attitude, the
    epoch count (Indirect-H runs at every ``indirect_h_every``-th epoch, from the first).

    Prepared per epoch from its readings alone: step 1's Indirect-H height.  Stepped at the
    epoch: the fused height (the height filter's compiled event functions,
    :class:`~firefly_vlp.localize.height.HeightFilter`; batch, the whole event table through
    the same compiled dispatch), the attitude then, whether a fault is suspected.  Fixed from
    those: steps 2 and 3 (:func:`fixes`).
    """

    reads = ("power", "attitude", "acceleration", "barometer")

    def __init__(self, localizer: Firefly, testbed: Testbed, takeoff_height_m: float | None = None) -> None:
        super().__init__(testbed, localizer.name)
        parallel_side(testbed, "firefly")
        check_layout(testbed)
        self.params = localizer.params
        self._height = HeightFilter(self.params.height, float(testbed.room_m[2]), takeoff_height_m)
        self._attitude = np.zeros(3)  # level until the first attitude sample
        self._epochs = 0  # epochs prepared so far: Indirect-H runs at those ≡ 0 mod indirect_h_every

    def _on_acceleration(self, t_s: float, acceleration_mps2: FloatArray) -> None:
        self._height.acceleration(t_s, float(acceleration_mps2[2]))

    def _on_attitude(self, t_s: float, attitude_rad: FloatArray) -> None:
        self._attitude = attitude_rad
        self._height.attitude(t_s, float(attitude_rad[0]), float(attitude_rad[1]))

    def _on_barometer(self, t_s: float, altitude_m: FloatArray) -> None:
        self._height.barometer(t_s, float(altitude_m[0]))

    def _prepare(self, power_w: FloatArray) -> Sequence[Any]:
        p = self.params
        usable = self.testbed.noise.usable(power_w)
        sweep = (self._epochs + np.arange(len(power_w))) % p.indirect_h_every == 0
        self._epochs += len(power_w)
        return _Prepared(*drift_reference(self.testbed, power_w, usable, p, sweep), usable)

    def _step(self, t_s: float, power_w: FloatArray, prepared: Any) -> Any:
        # One epoch: its steps as a one-row table, the shape _estimates takes in batch too.
        z_m, fault = self._height.epoch(t_s, float(prepared.ih_z[0]))
        return _Steps(
            np.array([z_m]), self._attitude[None, :], np.array([fault]), prepared.ih_evals, prepared.usable
        )

    def _step_table(
        self,
        names: tuple[str, ...],
        kinds: np.ndarray,
        index: np.ndarray,
        times: FloatArray,
        values: Sequence[FloatArray],
        prepared: Sequence[Any],
    ) -> Sequence[Any]:
        assert isinstance(prepared, _Prepared)
        stream = dict(zip(names, values, strict=True))
        codes = np.array([EVENT_KINDS[name] for name in names], dtype=np.int64)[kinds]
        last = self._attitude.copy()
        z, faults, attitude = self._height.take_table(
            codes,
            index,
            times,
            stream["acceleration"][:, 2],
            stream["attitude"],
            stream["barometer"][:, 0],
            prepared.ih_z,
            last,
        )
        self._attitude = last
        return _Steps(z, attitude, faults, prepared.ih_evals, prepared.usable)

    def _estimates(self, t_s: FloatArray, power_w: FloatArray, steps: Sequence[Any]) -> Estimates:
        if not isinstance(steps, _Steps):  # epoch by epoch: the epochs' one-row steps, joined
            steps = _Steps.joined(steps, self.testbed.n_leds)
        tilt = steps.attitude if self.params.tilt_correction else None
        pos, _, evals = fixes(self.testbed, power_w, steps.usable, steps.z_m, tilt, steps.ih_evals)
        # Not a fix from readings far below the floor or outside the room; degraded while a
        # sensor fault is suspected or the LEDs are on one line (localize.base).
        return self.held(t_s, power_w, pos, evals, steps.faults, usable=steps.usable)


class _Prepared(Sequence[Any]):
    """The epochs' Indirect-H heights (n,) and evaluations (n,), and their usable readings
    (n, L) (``Noise.usable``, computed once per epoch); item i is epoch i's, as a one-row one."""

    def __init__(self, ih_z: FloatArray, ih_evals: np.ndarray, usable: np.ndarray) -> None:
        self.ih_z, self.ih_evals, self.usable = ih_z, ih_evals, usable

    def __len__(self) -> int:
        return len(self.ih_z)

    def __getitem__(self, i: Any) -> Any:
        rows = slice(i, i + 1)
        return _Prepared(self.ih_z[rows], self.ih_evals[rows], self.usable[rows])


class _Steps(Sequence[Any]):
    """The epochs' steps: fused heights (n,), attitudes (n, 3), fault flags (n,), Indirect-H
    evaluations (n,), usable readings (n, L)."""

    def __init__(
        self,
        z_m: FloatArray,
        attitude: FloatArray,
        faults: np.ndarray,
        ih_evals: np.ndarray,
        usable: np.ndarray,
    ) -> None:
        self.z_m, self.attitude, self.faults, self.ih_evals = z_m, attitude, faults, ih_evals
        self.usable = usable

    @classmethod
    def joined(cls, steps: Sequence[_Steps], n_leds: int) -> _Steps:
        """The epochs' steps (each a :class:`_Steps`) as one, in order."""
        if len(steps) == 1:
            return steps[0]
        if not steps:
            empty = np.zeros(0)
            none = np.zeros((0, n_leds), dtype=bool)
            return cls(empty, np.zeros((0, 3)), empty.astype(bool), empty.astype(int), none)
        return cls(*(np.concatenate(parts) for parts in zip(*(s.parts() for s in steps), strict=True)))

    def parts(self) -> tuple[FloatArray, FloatArray, np.ndarray, np.ndarray, np.ndarray]:
        return self.z_m, self.attitude, self.faults, self.ih_evals, self.usable

    def __len__(self) -> int:
        return len(self.z_m)

    def __getitem__(self, i: Any) -> Any:
        return float(self.z_m[i]), self.attitude[i], bool(self.faults[i]), int(self.ih_evals[i])

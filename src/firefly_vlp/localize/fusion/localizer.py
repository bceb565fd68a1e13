"""The ``fusion`` localizer: its streaming form (:class:`FusionStream`, the filter fed sample by
sample) and its batch path, the replay of a log through that form
(:func:`~firefly_vlp.localize.streaming.replay`, the one replay loop)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from firefly_vlp.channel_models import PATTERN_DIFFUSE
from firefly_vlp.localize.base import Estimates
from firefly_vlp.localize.fusion.filter import FusionFilter, FusionFix
from firefly_vlp.localize.fusion.params import FusionParams
from firefly_vlp.localize.fusion.readings import epoch_readings
from firefly_vlp.localize.streaming import EpochEstimate, StreamingLocalizer, replay
from firefly_vlp.log import FlightLog
from firefly_vlp.testbed import FloatArray, Testbed


@dataclass(frozen=True, kw_only=True)
class FusionResult:
    """Estimates plus the filter's own (n, 3, 3) position covariance at each epoch (the estimates
    carry its diagonal as σ; their consistency is :func:`~firefly_vlp.analysis.consistency.consistency`)."""

    estimates: Estimates
    position_cov_m2: np.ndarray


@dataclass(frozen=True, kw_only=True)
class Fusion:
    """The fusion localizer (see the package docstring)."""

    params: FusionParams = field(default_factory=FusionParams)
    name: str = "fusion"
    #: The LEDs' model the filter's barometer states need (``FusionParams.baro_states``): what
    #: the default calibration fits for it (``channel_models.channel_model``).
    channel_model: ClassVar[str] = PATTERN_DIFFUSE

    def locate(self, log: FlightLog) -> Estimates:
        return self.run(log).estimates

    def run(self, log: FlightLog) -> FusionResult:
        """Estimates and covariances of ``log`` (causal): the log replayed through :meth:`streaming`."""
        stream = self.streaming(log.testbed, log.takeoff_height_m)
        estimates = replay(log, stream)
        return FusionResult(estimates=estimates, position_cov_m2=stream.position_cov_m2)

    def streaming(self, testbed: Testbed, takeoff_height_m: float | None = None) -> FusionStream:
        """The filter one sample at a time (see :class:`FusionStream`)."""
        return FusionStream(self, testbed, FusionFilter(testbed, self.params, takeoff_height_m))


class FusionStream(StreamingLocalizer):
    """Fusion's streaming form: a :class:`~firefly_vlp.localize.fusion.filter.FusionFilter`
    stepped by every sample.  Its estimate at an epoch is the filter's own: status "none" before
    the first horizontal fix, then "ok" or "degraded" (it keeps estimating through epochs without
    enough LEDs: nothing is "held"), with σ from the filter's covariance.

    ``position_cov_m2`` holds the (n, 3, 3) covariances of the epochs last estimated.
    """

    reads = ("acceleration", "attitude", "barometer", "power")

    def __init__(self, localizer: Fusion | Any, testbed: Testbed, flt: FusionFilter) -> None:
        super().__init__(testbed, localizer.name)
        self.filter = flt
        self.position_cov_m2 = np.zeros((0, 3, 3))

    def take(self, stream: str, t_s: float, values: FloatArray) -> EpochEstimate | None:
        """The base's (a sample taken in, in time order; a power epoch prepared and stepped),
        except that an epoch's estimate is made from its fix directly: :meth:`_estimates`'
        fields for one epoch, without its arrays of one row."""
        if stream != "power":
            return super().take(stream, t_s, values)
        t = self._take_time(t_s, stream)
        fix = self._step(t, values, self._prepare(values[None])[0])
        cov = fix.position_cov_m2
        self.position_cov_m2 = cov[None]
        return EpochEstimate(t, fix.position_m, fix.evals, fix.n_leds, fix.status, position_std_m(cov))

    def _on_acceleration(self, t_s: float, acceleration_mps2: FloatArray) -> None:
        self.filter.acceleration(t_s, acceleration_mps2)

    def _on_attitude(self, t_s: float, attitude_rad: FloatArray) -> None:
        self.filter.attitude(t_s, attitude_rad)

    def _on_barometer(self, t_s: float, altitude_m: FloatArray) -> None:
        self.filter.barometer(t_s, float(altitude_m[0]))

    def _prepare(self, power_w: FloatArray) -> Sequence[Any]:
        """Each epoch's :class:`~firefly_vlp.localize.fusion.readings.EpochReadings`, at once."""
        return epoch_readings(self.testbed, power_w, self.filter.params.min_snr)

    def _step(self, t_s: float, power_w: FloatArray, prepared: Any) -> FusionFix:
        return self.filter.power(t_s, power_w, prepared)

    def _step_table(
        self,
        names: tuple[str, ...],
        kinds: np.ndarray,
        index: np.ndarray,
        times: FloatArray,
        values: Sequence[FloatArray],
        prepared: Sequence[Any],
    ) -> Sequence[Any]:
        """The events in order, as one sample at a time (the base's parts), except that a run of
        IMU samples the compiled event functions take alone (``FusionFilter.imu_compiled``) is
        handed to their compiled loop whole (:func:`~firefly_vlp.localize.fusion.events.imu_run`)."""
        flt = self.filter
        k = flt._events
        codes_of = {"acceleration": k.EV_ACCELERATION, "attitude": k.EV_ATTITUDE}
        codes = np.array([codes_of.get(name, k.EV_OTHER) for name in names], dtype=np.int64)[kinds]
        stream = dict(zip(names, values, strict=True))
        acc_z = np.array(stream["acceleration"][:, 2], dtype=float)  # own, writeable copies: one
        attitude = np.array(stream["attitude"], dtype=float)  # compiled specialisation
        rows = np.ascontiguousarray(index, dtype=np.int64)
        at = np.ascontiguousarray(times, dtype=float)
        takes = [self._sensors.get(name) for name in names]
        power_kind = names.index("power")
        steps: list[Any] = [None] * len(values[power_kind])
        kind_list, row_list, time_list = kinds.tolist(), index.tolist(), times.tolist()
        i, m = 0, len(kind_list)
        while i < m:
            kind = kind_list[i]
            if codes[i] != k.EV_OTHER and flt.imu_compiled:
                i = k.imu_run(flt._s, flt.x, flt.cov, flt._q, codes, rows, at, acc_z, attitude, i)
                continue
            row = row_list[i]
            if kind == power_kind:
                steps[row] = self._step(time_list[i], values[kind][row], prepared[row])
            elif (take := takes[kind]) is not None:
                take(time_list[i], values[kind][row])
            i += 1
        return steps

    def _estimates(self, t_s: FloatArray, power_w: FloatArray, steps: Sequence[Any]) -> Estimates:
        n = len(steps)
        cov = np.array([fix.position_cov_m2 for fix in steps], dtype=float).reshape(n, 3, 3)
        self.position_cov_m2 = cov
        return fusion_estimates(
            self.testbed,
            t_s,
            power_w,
            np.array([fix.position_m for fix in steps], dtype=float).reshape(n, 3),
            cov,
            np.array([fix.status for fix in steps], dtype=str),
            np.array([fix.evals for fix in steps], dtype=int),
            np.array([fix.n_leds for fix in steps], dtype=int),
        )


def fusion_estimates(
    testbed: Testbed,
    t_s: FloatArray,
    power_w: FloatArray,
    position_m: np.ndarray,
    cov_m2: np.ndarray,
    status: np.ndarray,
    evals: np.ndarray,
    n_leds: np.ndarray | None = None,
) -> Estimates:
    """Estimates of the fusion filter's epochs (n,) from their readings (n, L): positions
    (n, 3), their covariances (n, 3, 3), statuses (n,), evaluations (n,) and usable LEDs (n,;
    None: counted from the readings), σ from the covariances."""
    return Estimates(
        t_s=t_s,
        position_m=position_m,
        evals=evals,
        n_leds=testbed.noise.usable(power_w).sum(-1) if n_leds is None else n_leds,
        status=status.astype(str),
        sigma_m=position_std_m(cov_m2),
    )


def fusion_result(
    log: FlightLog, position_m: np.ndarray, cov_m2: np.ndarray, status: np.ndarray, evals: np.ndarray
) -> FusionResult:
    """The result of a fusion-filter run over ``log``'s power epochs (:func:`fusion_estimates`)."""
    power = log.require("power")[0]
    estimates = fusion_estimates(log.testbed, power.t_s, power.values, position_m, cov_m2, status, evals)
    return FusionResult(estimates=estimates, position_cov_m2=cov_m2)


def position_std_m(position_cov_m2: np.ndarray) -> np.ndarray:
    """σx, σy, σz (..., 3) from position covariances (..., 3, 3)."""
    return np.sqrt(np.diagonal(position_cov_m2, axis1=-2, axis2=-1))


__all__ = ["Fusion", "FusionResult", "FusionStream", "fusion_estimates", "fusion_result", "position_std_m"]

"""``fusion-smoother``: fusion's filter, then a fixed-interval Rauch–Tung–Striebel pass back.

**Not causal.**  The estimate at time t uses every sample of the flight, after t too: it is for
analysing recorded flights (as the paper's offline analysis did with its zero-phase low-pass
of the powers), never for flying.  Its name, its help and every table say so; it has no
streaming form.

The forward pass is :class:`~firefly_vlp.localize.fusion.FusionFilter` exactly (so fusion's
gates, guards, resets and pad rule all act as they do live); at each sample that updates the
state (barometer, power) it records the prior (after the prediction from the last such sample)
and the posterior (and likewise at a sample where the pad projection acts).  Samples that
only predict fold into the next prior: fusion's transition depends on the step length
only, and F(dt₁)·F(dt₂) = F(dt₁ + dt₂).
The backward pass (Rauch, Tung & Striebel 1965; Särkkä, *Bayesian Filtering and Smoothing*,
eq. 8.6)::

    C_k   = P_k|k · F_k+1ᵀ · P_k+1|k⁻¹
    x_k|N = x_k|k + C_k · (x_k+1|N − x_k+1|k)
    P_k|N = P_k|k + C_k · (P_k+1|N − P_k+1|k) · C_kᵀ

The filter's decisions are taken as they were made: the pass does not cross a step at which
the filter re-initialised its horizontal state, reset its height or re-anchored the barometer
(``FusionFilter.resets`` counts them), nor one at which it brought a position that had left the
room back into it (``FusionFilter._keep_in_room``), so that a jump the filter made because it
judged its state wrong is not smoothed into the past.  The room's bound is a truncation, not a
measurement: on the real flights it acts at touch-down, where the landing's impact integrated
from the accelerometer has taken the height 1.2 m below the floor (t6 at 188.45 s, t7 at
90.4 s); smoothed through, that 1.2 m correction of z, with the barometer's offset moved 0.6 m
against it, reached back ~15 s into the flight and took the height 15-60 cm low (t6 LOFO:
17.9 cm mean against fusion's 12.6; 11.0 cm with the pass stopped there).  The pad projection
is smoothed through (it is the pad's measurement, made while the drone sits on it), and the
smoothed positions are kept inside the bounds the filter keeps its state in.  Memory: about
2 kB per updating sample (states, covariances, transitions and the smoothed copies: some
200 MB for an hour at the logs' 30 updates per second).

The status and model evaluations are the forward filter's (so "degraded" says what the filter
knew then, even where the smoothed σ is small); epochs before the filter's first horizontal fix
stay "none".  The smoothed σ inherits the filter's overconfidence on the real flights (mean
NEES 18-41 uncalibrated, against fusion's 7-19): read it as a relative measure.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from firefly_vlp.errors import InputError
from firefly_vlp.localize.base import Estimates
from firefly_vlp.localize.fusion import (
    Fusion,
    FusionFilter,
    FusionFix,
    FusionParams,
    FusionResult,
    FusionStream,
    fusion_result,
)
from firefly_vlp.localize.streaming import replay
from firefly_vlp.log import FlightLog
from firefly_vlp.testbed import FloatArray, Testbed


def rts_smooth(
    x_prior: FloatArray,
    p_prior: FloatArray,
    x_post: FloatArray,
    p_post: FloatArray,
    f: FloatArray,
    breaks: np.ndarray | None = None,
) -> tuple[FloatArray, FloatArray]:
    """The Rauch–Tung–Striebel backward pass (module docstring) over n filter steps.

    ``x_prior`` (n, d) and ``p_prior`` (n, d, d): step k's prediction, made with ``f[k]``
    (n, d, d) from step k − 1's posterior (``f[0]`` is unused); ``x_post``, ``p_post``: each
    step's posterior.  ``breaks`` (n,) marks steps the pass does not cross (step k − 1 keeps
    its filtered estimate and the pass starts afresh there).  Returns the smoothed states
    (n, d) and covariances (n, d, d).
    """
    from firefly_vlp.localize.compiled.rts import rts_pass  # numba: imported on first use

    # C = P_k|k Fᵀ P_k+1|k⁻¹ is a solve against the (symmetric) predicted covariance, on the
    # states it holds uncertain: a state of zero variance (a model term left out, such as
    # fusion's LED errors by default) is known and correlated with none, its gain nil.
    x_s = np.array(x_post, dtype=float)
    p_s = np.array(p_post, dtype=float)
    rts_pass(  # writable C arrays: one specialisation
        _writable(x_prior),
        _writable(p_prior),
        _writable(x_post),
        _writable(p_post),
        _writable(f),
        _writable(np.zeros(len(x_s), dtype=bool) if breaks is None else breaks, bool),
        x_s,
        p_s,
    )
    return x_s, p_s


def step_transitions(params: FusionParams, t_s: FloatArray, size: int) -> FloatArray:
    """The recorded steps' F (models.transition_matrix), all at once: (n, size, size) for the
    steps' times ``t_s`` (n,) and a state of ``size`` (that of the recording: F[0] is unused)."""
    from firefly_vlp.localize.fusion import kernels  # numba: imported on first use

    tau = (params.horizontal_velocity_time_s, params.power_common_time_s, params.baro_wander_time_s)
    return kernels.transitions(np.diff(t_s, prepend=t_s[0]), *tau, size)


def _writable(values: FloatArray, dtype: type = float) -> np.ndarray:
    """``values`` as a C-contiguous, writable ``dtype`` array (itself when it is one): the
    kernel's one specialisation, whose products share those of fusion's kernels."""
    return np.require(values, dtype, ["C", "W"])


class _RecordingFilter(FusionFilter):
    """Fusion's filter, recording each updating sample's prior and posterior.

    The prior is the state after the prediction alone: the pad projection that follows a
    prediction is a measurement, part of the update, and a sample at which it acts is
    recorded even when it is an acceleration or attitude sample.
    """

    _prior: tuple[np.ndarray, np.ndarray]
    updated = False  # whether the last sample changed the state other than by predicting

    def _advance(self, t_s: float) -> None:
        self._predicting = True
        super()._advance(t_s)
        if self._predicting:  # the first sample: no prediction, no pad projection
            self._prior, self._predicting = (self.x.copy(), self.cov.copy()), False

    def _keep_above_pad(self) -> None:
        if self._predicting:
            self._prior, self._predicting = (self.x.copy(), self.cov.copy()), False
        if not self.on_pad:
            return  # nothing bounds the state any more (TakeoffPad._keep_above_pad)
        before = self.x.copy()
        super()._keep_above_pad()
        self.updated = self.updated or not np.array_equal(before, self.x)

    def _keep_in_room(self) -> None:
        before = self.x.copy()
        super()._keep_in_room()
        if not np.array_equal(before, self.x):
            self.resets += 1  # the state had left the room: not smoothed across (module docstring)

    def record(self) -> tuple[float, np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
        """(time, prior state, prior covariance, posterior state, posterior covariance, resets
        so far) now."""
        return self._t, self._prior[0], self._prior[1], self.x.copy(), self.cov.copy(), self.resets

    def clip(self, position_m: np.ndarray) -> np.ndarray:
        """Positions (n, 3) held inside the bounds the filter keeps its own state in."""
        return np.clip(position_m, self._lo, self._hi)


@dataclass(frozen=True, kw_only=True)
class FusionSmoother:
    """The fusion filter smoothed over the whole flight: NOT causal (see the module docstring)."""

    params: FusionParams = field(default_factory=FusionParams)
    name: str = "fusion-smoother"
    #: An estimate at t uses samples after t: only for recorded flights (not a setting).
    causal: ClassVar[bool] = False
    #: Fusion's filter: the channel model fusion assumes (``channel_models.channel_model``).
    channel_model: ClassVar[str] = Fusion.channel_model

    def locate(self, log: FlightLog) -> Estimates:
        return self.run(log).estimates

    def run(self, log: FlightLog) -> FusionResult:
        """Smoothed estimates and their (n, 3, 3) position covariances."""
        forward = _RecordingStream(self, log.testbed, log.takeoff_height_m)
        filtered = replay(log, forward)  # the forward pass: fusion's own estimates
        t, x_prior, p_prior, x_post, p_post, resets = (
            np.array(column) for column in zip(*forward.records, strict=True)
        )
        f = step_transitions(self.params, t, x_prior.shape[1])
        breaks = np.diff(resets, prepend=0) > 0  # the steps at which the filter overruled itself
        x_s, p_s = rts_smooth(x_prior, p_prior, x_post, p_post, f, breaks)
        x_s[:, :3] = forward.recording.clip(x_s[:, :3])
        n = len(filtered)
        position = np.full((n, 3), np.nan)
        cov = np.full((n, 3, 3), np.nan)
        fixed = np.all(np.isfinite(filtered.position_m), axis=1)  # the filter has a horizontal fix
        records = np.asarray(forward.epoch_records, dtype=int)[fixed]
        position[fixed], cov[fixed] = x_s[records, :3], p_s[records, :3, :3]
        return fusion_result(log, position, cov, filtered.status.astype(object), filtered.evals)

    def streaming(self, testbed: Testbed, takeoff_height_m: float | None = None) -> None:
        """Refused: the smoother is not causal."""
        raise InputError(
            f"method {self.name!r} is not causal (its estimates use the whole flight): it cannot stream"
        )


class _RecordingStream(FusionStream):
    """Fusion's streaming form over a :class:`_RecordingFilter`, keeping the record of every
    sample that updates the state (barometer, power, or a pad projection) and, for each epoch,
    the index of its record."""

    def __init__(self, smoother: FusionSmoother, testbed: Testbed, takeoff_height_m: float | None) -> None:
        self.recording = _RecordingFilter(testbed, smoother.params, takeoff_height_m)
        super().__init__(smoother, testbed, self.recording)
        self.records: list[tuple[float, np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]] = []
        self.epoch_records: list[int] = []

    def _keep(self, updates: bool) -> None:
        flt = self.recording
        if updates or flt.updated:
            self.records.append(flt.record())
        flt.updated = False

    def _on_acceleration(self, t_s: float, acceleration_mps2: FloatArray) -> None:
        super()._on_acceleration(t_s, acceleration_mps2)
        self._keep(False)

    def _on_attitude(self, t_s: float, attitude_rad: FloatArray) -> None:
        super()._on_attitude(t_s, attitude_rad)
        self._keep(False)

    def _on_barometer(self, t_s: float, altitude_m: FloatArray) -> None:
        super()._on_barometer(t_s, altitude_m)
        self._keep(True)

    def _step(self, t_s: float, power_w: FloatArray, prepared: Any) -> FusionFix:
        fix = super()._step(t_s, power_w, prepared)
        self._keep(True)
        self.epoch_records.append(len(self.records) - 1)
        return fix


__all__ = ["FusionSmoother", "rts_smooth"]

"""The IMU input rules shared by Firefly's height filter and fusion: one definition, one set of
parameters (:class:`InputParams`, which both :class:`~firefly_vlp.localize.height.HeightFilterParams`
and :class:`~firefly_vlp.localize.fusion.FusionParams` extend).

* **Bias**: the accelerometer's bias is the running mean of its first ``acc_bias_samples``
  samples, so no sample is corrected with a mean of samples that come after it.
* **Clip**: a debiased acceleration is clipped to ± ``max_acceleration_mps2``: a Crazyflie's
  thrust gives it about 1 g upward at most, so more is a knock on the frame or a clipped sensor,
  which integrated twice would throw the height off for seconds.
* **Fault**: a raw sample beyond ``implausible_acceleration_mps2`` (3 g) is not taken in at all
  (neither integrated nor counted in the bias); the epochs within ``max_hold_s`` of it are
  flagged as degraded.
* **Stale input**: a sample is held for ``max_hold_s`` after it was taken, no longer: a step
  that crosses the time it goes stale is split there (:func:`stale_split`), so that a gap in the
  stream integrates the last input for ``max_hold_s`` only, not for the whole gap.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, overload

import numpy as np

from firefly_vlp.errors import InputError
from firefly_vlp.testbed import FloatArray


@dataclass(frozen=True, kw_only=True)
class InputParams:
    """The input rules' parameters (see the module docstring; SI units)."""

    #: Samples whose running mean is the accelerometer's bias.
    acc_bias_samples: int = 40
    #: A debiased acceleration is clipped to ± this (m/s², about the 1 g a Crazyflie's thrust gives).
    max_acceleration_mps2: float = 9.81
    #: An input older than this (s) is no longer held: without fresh acceleration samples a
    #: filter integrates none (holding the last one through a gap integrates it as a constant).
    max_hold_s: float = 0.5
    #: A raw acceleration beyond this (m/s², 3 g) is a fault (a knock, a sensor fault), not taken in.
    implausible_acceleration_mps2: float = 3 * 9.80665

    def __post_init__(self) -> None:
        if self.acc_bias_samples < 1:
            raise InputError(f"acc_bias_samples must be at least 1, got {self.acc_bias_samples}")
        for name in ("max_acceleration_mps2", "max_hold_s", "implausible_acceleration_mps2"):
            value = getattr(self, name)
            if not value > 0:  # NaN too
                raise InputError(f"{name} must be positive, got {value}")


def is_fresh(now_s: float, sample_t_s: float, max_hold_s: float) -> bool:
    """Is a sample taken at ``sample_t_s`` still held from ``now_s`` on?  (False before any.)

    Held for ``max_hold_s`` after it was taken: fresh while now < t + max_hold (written so, not
    as now − t < max_hold, to agree exactly with :func:`stale_split`, which splits at t + max_hold).
    """
    return now_s < sample_t_s + max_hold_s  # False while sample_t_s is NaN


def stale_split(t_from_s: float, t_to_s: float, sample_t_s: float, max_hold_s: float) -> tuple[float, ...]:
    """The ends of the steps from ``t_from_s`` to ``t_to_s``: split where a sample taken at
    ``sample_t_s`` goes stale, when that falls strictly inside."""
    stale = sample_t_s + max_hold_s
    return (stale, t_to_s) if t_from_s < stale < t_to_s else (t_to_s,)


def implausible(acceleration_mps2: Any, params: InputParams) -> Any:
    """Is a raw acceleration sample (m/s²) beyond what the drone can do?  Element by element: a
    float gives a bool, an array (samples or axes) an array of them."""
    return beyond(acceleration_mps2, params.implausible_acceleration_mps2)


def beyond(value: Any, limit: float) -> Any:
    """|value| > limit, element by element (:func:`implausible`'s test on plain numbers, which
    the compiled height filter compiles from this source)."""
    return abs(value) > limit


@overload
def debias(
    total: float, count: int, acceleration_mps2: float, params: InputParams
) -> tuple[float, float, int]: ...


@overload
def debias(
    total: FloatArray, count: int, acceleration_mps2: FloatArray, params: InputParams
) -> tuple[FloatArray, FloatArray, int]: ...


def debias(total: Any, count: int, acceleration_mps2: Any, params: InputParams) -> tuple[Any, Any, int]:
    """One plausible sample taken in: (its debiased, clipped value, the bias's new sum and count).

    ``total``/``count`` are the running sum and count of the first ``acc_bias_samples`` samples
    (0 and 0 before any); the sample, a float or a vector of axes, counts in the bias while
    fewer than that have been seen.
    """
    debiased, total, count = debias_step(total, count, acceleration_mps2, params.acc_bias_samples)
    limit = params.max_acceleration_mps2
    if isinstance(debiased, float):
        return clip_acceleration(debiased, limit), total, count
    return np.clip(debiased, -limit, limit), total, count


def debias_step(total: Any, count: Any, acceleration_mps2: Any, bias_samples: Any) -> tuple[Any, Any, Any]:
    """:func:`debias` before the clip, on plain numbers (or arrays): (the sample less the running
    bias, the bias's new sum and count).  Arithmetic only, so that the compiled height filter
    compiles this very function (:mod:`~firefly_vlp.localize.compiled.height`)."""
    if count < bias_samples:
        total, count = total + acceleration_mps2, count + 1
    return acceleration_mps2 - total / count, total, count


def clip_acceleration(value: float, limit: float) -> float:
    """A debiased acceleration (a float) clipped to ± ``limit`` (compiled by the height filter too)."""
    return min(max(value, -limit), limit)


def debiased_acceleration(acceleration_mps2: FloatArray, bias_samples: int) -> FloatArray:
    """Acceleration (n, k) minus the causal bias of :func:`debias`, for a whole stream at once.

    Sample j has the mean of samples 0..min(j, bias_samples − 1) removed (not clipped).
    """
    acc = np.asarray(acceleration_mps2, dtype=float)
    n_seen = np.minimum(np.arange(1, len(acc) + 1), bias_samples)[:, None]
    head = np.cumsum(acc[:bias_samples], axis=0)
    bias = head[np.minimum(np.arange(len(acc)), bias_samples - 1)] / n_seen
    return acc - bias


__all__ = [
    "InputParams",
    "beyond",
    "clip_acceleration",
    "debias",
    "debias_step",
    "debiased_acceleration",
    "implausible",
    "is_fresh",
    "stale_split",
]

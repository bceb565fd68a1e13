"""Where the channel model misses: the log-power residual at the true pose, and its geometry.

For every usable reading of flights with ground truth (above a height gate, as the calibration
takes them), the residual log P − log E(p_true, attitude_true) of the testbed's own forward
model (:func:`~firefly_vlp.analysis.calibrate.model_readings`), beside the geometry that could
explain it: the emission angle ψ (off the LED's axis), the incidence angle θ (off the
photodiode's), the distance, the height, the drone's tilt, and how much of the reading the
other LEDs' leakage could be (:meth:`~firefly_vlp.testbed.Noise.reading_floor_w` over the model).

A wrong radiation pattern shows as a residual that follows ψ whatever the distance; an additive
term (reflections, an ambient floor, leakage) as one that grows as the direct power falls, i.e.
with ψ *and* with distance at a fixed ψ; a receiver response other than cos θ as one that
follows θ − ψ, which only a tilted drone separates from ψ (level, θ = ψ for floor LEDs).
``benchmarks/bench_pattern.py`` prints these tables for the real flights.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from firefly_vlp.analysis.calibrate import model_readings, truth_samples
from firefly_vlp.channel import geometry
from firefly_vlp.log import FlightLog
from firefly_vlp.testbed import FloatArray


@dataclass(frozen=True, kw_only=True)
class Residuals:
    """One row per usable reading (n,): which flight (index into ``flights``), epoch (its row
    among the flight's gated epochs) and LED (0-based), the residual log(P / E), and the
    geometry at the true pose (angles in degrees, lengths in m; ``leak_ratio`` is the reading's
    leakage floor over the model's power)."""

    flights: tuple[str, ...]
    flight: np.ndarray
    epoch: np.ndarray
    led: np.ndarray
    residual: FloatArray
    emission_deg: FloatArray
    incidence_deg: FloatArray
    distance_m: FloatArray
    height_m: FloatArray
    tilt_deg: FloatArray
    leak_ratio: FloatArray
    model_w: FloatArray
    reading_w: FloatArray

    def select(self, keep: np.ndarray) -> Residuals:
        """The rows where ``keep`` (n,) is true."""
        fields = {k: v[keep] for k, v in vars(self).items() if isinstance(v, np.ndarray)}
        return Residuals(flights=self.flights, **fields)


def power_residuals(logs: Sequence[FlightLog], *, min_true_height_m: float = 0.5) -> Residuals:
    """The residual of each usable reading of ``logs`` (each with its own, e.g. calibrated,
    testbed) at the true pose, with its geometry: :class:`Residuals`."""
    parts: dict[str, list[np.ndarray]] = {}
    for k, log in enumerate(logs):
        testbed = log.testbed
        _, pos, att, power = truth_samples(log, min_true_height_m)
        _, d, cos_psi, cos_theta = geometry(testbed, pos, att)
        model = model_readings(testbed, pos, att)
        ok = testbed.noise.usable(power) & (model > 0)
        leak = testbed.noise.reading_floor_w(power)
        with np.errstate(divide="ignore"):
            direct = np.where(ok, model, np.nan)
            ratio = leak / np.sqrt(np.maximum(direct**2 - testbed.noise.floor_w**2, 0.0))
        tilt = np.degrees(np.arccos(np.clip(np.cos(att[:, 0]) * np.cos(att[:, 1]), -1.0, 1.0)))
        rows, leds = np.nonzero(ok)
        columns = {
            "flight": np.full(len(rows), k),
            "epoch": rows,
            "led": leds,
            "residual": np.log(power[rows, leds]) - np.log(model[rows, leds]),
            "emission_deg": np.degrees(np.arccos(np.clip(cos_psi[rows, leds], -1.0, 1.0))),
            "incidence_deg": np.degrees(np.arccos(np.clip(cos_theta[rows, leds], -1.0, 1.0))),
            "distance_m": d[rows, leds],
            "height_m": pos[rows, 2],
            "tilt_deg": tilt[rows],
            "leak_ratio": ratio[rows, leds],
            "model_w": model[rows, leds],
            "reading_w": power[rows, leds],
        }
        for name, values in columns.items():
            parts.setdefault(name, []).append(values)
    return Residuals(
        flights=tuple(log.name for log in logs), **{k: np.concatenate(v) for k, v in parts.items()}
    )


def binned_mean(values: FloatArray, by: FloatArray, edges: Sequence[float]) -> tuple[FloatArray, np.ndarray]:
    """The mean of ``values`` in each bin [edges[j], edges[j+1]) of ``by`` (NaN where empty), and
    the count in each."""
    index = np.digitize(by, edges) - 1
    inside = (index >= 0) & (index < len(edges) - 1)
    count = np.bincount(index[inside], minlength=len(edges) - 1)
    total = np.bincount(index[inside], weights=values[inside], minlength=len(edges) - 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return total / count, count


def power_heights(log: FlightLog, heights_m: FloatArray, *, min_true_height_m: float = 0.5) -> FloatArray:
    """The height the powers alone give at each gated epoch's true horizontal position and
    attitude (k,): the candidate of ``heights_m`` (H,) that minimises Σ_i (log P_i − log E_i)² /
    σ_i², σ_i the reading's log-power spread (:meth:`~firefly_vlp.testbed.Noise.reading_log_std`
    with the testbed's ``log_std``), over the usable readings.  What the channel model says about
    height where the horizontal is known: its bias and spread against the truth."""
    testbed = log.testbed
    _, pos, att, power = truth_samples(log, min_true_height_m)
    usable = testbed.noise.usable(power)
    inv_var = np.where(usable, testbed.noise.reading_log_std(power) ** -2.0, 0.0)
    log_p = np.log(np.where(usable, power, 1.0))
    cost = np.empty((len(pos), len(heights_m)))
    for j, z in enumerate(heights_m):
        trial = pos.copy()
        trial[:, 2] = z
        with np.errstate(divide="ignore"):
            miss = log_p - np.log(model_readings(testbed, trial, att))
        cost[:, j] = np.sum(np.where(usable, miss**2 * inv_var, 0.0), axis=-1)
    return np.asarray(heights_m, dtype=float)[np.argmin(cost, axis=-1)]

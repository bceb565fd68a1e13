"""Adding a method is writing one module and one registry line.

The module here is a toy recursive method (the LEDs' power-weighted centroid at the height the
barometer has climbed since take-off); the one line registers it in ``METHODS``.  Nothing else
is told about it, yet it runs in batch (the replay of its streaming form), sample by sample and
per epoch (the same estimates), and in ``evaluate`` beside a registered method.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest

from firefly_vlp.analysis.evaluate import evaluate
from firefly_vlp.flight import PaperRoute
from firefly_vlp.localize import METHODS, Estimates, get_localizer, locate_per_epoch, streaming_localizer
from firefly_vlp.localize.streaming import StreamingLocalizer, replay
from firefly_vlp.log import FlightLog
from firefly_vlp.simulate.direct_readings import DirectReadings
from firefly_vlp.simulate.simulator import SimulationParams, simulate_flight
from firefly_vlp.testbed import FloatArray, Testbed

#: The paper's testbed read by the direct-readings receiver (no receiver chain).
PAPER_DIRECT = SimulationParams(testbed=Testbed.paper(), receiver=DirectReadings())


# ---- the method's module -------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class Centroid:
    """x, y: the LEDs' positions weighted by their readings; z: the take-off height plus the
    barometer's change since its first reading."""

    name: str = "toy-centroid"

    def locate(self, log: FlightLog) -> Estimates:
        return replay(log, self.streaming(log.testbed, log.takeoff_height_m))

    def streaming(self, testbed: Testbed, takeoff_height_m: float | None = None) -> CentroidStream:
        return CentroidStream(testbed, self.name, takeoff_height_m or 0.0)


class CentroidStream(StreamingLocalizer):
    reads = ("barometer", "power")

    def __init__(self, testbed: Testbed, name: str, takeoff_height_m: float) -> None:
        super().__init__(testbed, name)
        self._pad_m, self._first_m, self._z_m = takeoff_height_m, math.nan, math.nan

    def _on_barometer(self, t_s: float, altitude_m: FloatArray) -> None:
        if math.isnan(self._first_m):
            self._first_m = float(altitude_m[0])
        self._z_m = self._pad_m + float(altitude_m[0]) - self._first_m

    def _step(self, t_s: float, power_w: FloatArray, prepared: Any) -> Any:
        return self._z_m

    def _estimates(self, t_s: FloatArray, power_w: FloatArray, steps: Sequence[Any]) -> Estimates:
        weight = np.where(self.testbed.noise.usable(power_w), power_w, 0.0)
        with np.errstate(invalid="ignore", divide="ignore"):
            # Row by row (not a matrix product, whose rounding depends on the number of rows).
            xy = (weight[:, :, None] * self.testbed.led_positions_m[:, :2]).sum(1) / weight.sum(-1)[:, None]
        position = np.column_stack([xy, np.array(steps, dtype=float)])
        return self.held(t_s, power_w, position, np.ones(len(t_s), dtype=int))


# ---- the test ------------------------------------------------------------------------------


def test_a_method_written_as_one_module_and_registered_in_one_line_runs_everywhere(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setitem(METHODS, "toy-centroid", Centroid)  # the one registry line

    rng = np.random.default_rng(11)
    logs = [
        dataclasses.replace(simulate_flight(PAPER_DIRECT, PaperRoute(), rng), name=f"loop{k}")
        for k in range(2)
    ]
    log = logs[0]
    batch = get_localizer("toy-centroid").locate(log)
    assert np.mean(batch.status == "ok") > 0.8  # not a vacuous comparison

    stream = streaming_localizer(get_localizer("toy-centroid"), log.testbed, log.takeoff_height_m)
    pushed = []
    for t, name, _, values in log.events():  # a drone's arrivals: every stream, truth too
        if name == "power":
            pushed.append(stream.push_power(t, values))
        elif name == "barometer":
            stream.push_barometer(t, values)
        elif name in ("acceleration", "attitude"):
            getattr(stream, f"push_{name}")(t, values)
    assert batch == locate_per_epoch(get_localizer("toy-centroid"), log)
    np.testing.assert_array_equal([fix.position_m for fix in pushed], batch.position_m)
    np.testing.assert_array_equal([fix.status for fix in pushed], batch.status)

    result = evaluate(logs, ["toy-centroid", "firefly"])
    summary = result.summary.set_index("method")
    # A centroid is pulled toward the room's middle: a real error, but worse than Firefly's.
    assert 0.05 < summary.loc["toy-centroid", "mean_m"] < 2.0
    assert summary.loc["firefly", "mean_m"] < summary.loc["toy-centroid", "mean_m"]
    assert set(result.flights["method"]) == {"toy-centroid", "firefly"}

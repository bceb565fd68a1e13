"""The scoring rules every README figure rests on, against values computed by hand.

The rules (DESIGN.md, "Scoring"): the 3D error of each estimate against the truth linearly
interpolated to its time; only while the true height exceeds 0.25 m (strictly) and the truth
covers the time; per flight mean, median, max, std (population) and the mean absolute height
error; a campaign row is the mean over flights of each per-flight statistic (a macro mean, not
pooled over epochs; the time per fix, a median over flights); the improvement of A over B is
(B − A) / B.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np
import pytest

from firefly_vlp.analysis.evaluate import MIN_TRUE_HEIGHT_M, evaluate, flight_stats, markdown_table, score
from firefly_vlp.flight import PaperRoute
from firefly_vlp.localize.base import STATUS_NONE, STATUS_OK, Estimates
from firefly_vlp.log import FlightLog, Stream
from firefly_vlp.simulate.direct_readings import DirectReadings
from firefly_vlp.simulate.simulator import SimulationParams, simulate_flight
from firefly_vlp.testbed import Testbed

#: The paper's testbed read by the direct-readings receiver (no receiver chain).
PAPER_DIRECT = SimulationParams(testbed=Testbed.paper(), receiver=DirectReadings())


#: Truth: a climb from the floor to 0.5 m over the first second, then a hover (testbed frame).
TRUTH_T_S = np.array([0.0, 1.0, 2.0, 3.0])
TRUTH_M = np.array([[1.0, 1.0, 0.0], [1.0, 1.0, 0.5], [1.0, 1.0, 0.5], [1.0, 1.0, 0.5]])


def _flight(name: str) -> FlightLog:
    log = simulate_flight(PAPER_DIRECT, PaperRoute(), np.random.default_rng(0), name=name)
    return dataclasses.replace(log, truth=Stream(TRUTH_T_S, TRUTH_M))


def _estimates(t_s: list[float], position_m: list[list[float]]) -> Estimates:
    p = np.array(position_m, dtype=float)
    fixed = np.all(np.isfinite(p), axis=1)
    return Estimates(
        t_s=np.array(t_s),
        position_m=p,
        evals=np.ones(len(t_s), dtype=int),
        n_leds=np.full(len(t_s), 4),
        status=np.where(fixed, STATUS_OK, STATUS_NONE),
    )


def test_gate_is_strict_and_truth_must_cover_the_time() -> None:
    assert MIN_TRUE_HEIGHT_M == 0.25
    est = _estimates(
        [0.5, 1.5, 2.2, 2.5, 3.5],
        [
            [1.0, 1.0, 0.25],  # truth z is exactly 0.25 at 0.5 s: not above the gate
            [1.3, 1.4, 0.5],  # error 0.5 (a 3-4-5 triangle), height error 0
            [np.nan] * 3,  # no fix: not scored
            [1.0, 1.0, 0.6],  # error 0.1, height error +0.1
            [1.0, 1.0, 0.5],  # after the truth ends: not scored
        ],
    )
    errors = score(est, _flight("a"))
    np.testing.assert_allclose(errors.t_s, [1.5, 2.5])
    np.testing.assert_allclose(errors.error_m, [0.5, 0.1], atol=1e-12)
    np.testing.assert_allclose(errors.height_error_m, [0.0, 0.1], atol=1e-12)
    stats = flight_stats(errors)
    assert stats["mean_m"] == pytest.approx(0.3)
    assert stats["median_m"] == pytest.approx(0.3)
    assert stats["max_m"] == pytest.approx(0.5)
    assert stats["std_m"] == pytest.approx(0.2)  # population std: sqrt(((0.2)² + (0.2)²) / 2)
    assert stats["height_mae_m"] == pytest.approx(0.05)


def test_truth_is_interpolated_linearly_to_the_estimate_time() -> None:
    # At 0.8 s the truth is at z = 0.4: an estimate there at z = 0.4 has no error.
    est = _estimates([0.8], [[1.0, 1.0, 0.4]])
    assert score(est, _flight("a")).error_m == pytest.approx([0.0], abs=1e-12)


@dataclass(frozen=True)
class _Fixed:
    """A toy localizer giving set estimates per flight name."""

    name: str
    by_flight: dict[str, Estimates]

    def locate(self, log: FlightLog) -> Estimates:
        return self.by_flight[log.name]


class _SlowFirst:
    """A toy whose first fix waits, as a method's first flight loads (or compiles) its kernels."""

    name = "toy"

    def __init__(self, estimates: Estimates) -> None:
        self.estimates, self.calls = estimates, 0

    def locate(self, log: FlightLog) -> Estimates:
        self.calls += 1
        if self.calls == 1:
            time.sleep(0.05)
        return self.estimates


def test_the_time_per_fix_is_the_median_over_flights() -> None:
    estimates = _estimates([1.5, 2.5], [[1.1, 1.0, 0.5], [1.0, 1.3, 0.5]])
    result = evaluate([_flight(name) for name in "abc"], [_SlowFirst(estimates)], baseline="toy")
    per_flight = result.flights["us_per_fix"].to_numpy()
    assert per_flight[0] > 20_000 > 10 * max(per_flight[1:])  # 50 ms over two fixes
    assert result.summary["us_per_fix"].iloc[0] == np.median(per_flight)


def test_campaign_is_a_macro_mean_and_improvement_is_relative() -> None:
    # Flight "a": two scored epochs with errors 0.1 and 0.3; flight "b": one with error 0.6.
    # Pooled over epochs the mean would be 1.0 / 3; the macro mean is (0.2 + 0.6) / 2 = 0.4.
    good = {
        "a": _estimates([1.5, 2.5], [[1.1, 1.0, 0.5], [1.0, 1.3, 0.5]]),
        "b": _estimates([1.5], [[1.6, 1.0, 0.5]]),
    }
    # The baseline is twice as far off everywhere: mean 0.8, so the improvement is 0.5.
    bad = {
        "a": _estimates([1.5, 2.5], [[1.2, 1.0, 0.5], [1.0, 1.6, 0.5]]),
        "b": _estimates([1.5], [[2.2, 1.0, 0.5]]),
    }
    toys = [_Fixed("toy-good", good), _Fixed("toy-bad", bad)]
    result = evaluate([_flight("a"), _flight("b")], toys, baseline="toy-bad")
    row = result.summary.set_index("method")
    assert row.loc["toy-good", "mean_m"] == pytest.approx(0.4)
    assert row.loc["toy-good", "max_m"] == pytest.approx((0.3 + 0.6) / 2)
    assert row.loc["toy-bad", "mean_m"] == pytest.approx(0.8)
    assert row.loc["toy-good", "improvement_over_toy_bad"] == pytest.approx(0.5)
    assert row.loc["toy-bad", "improvement_over_toy_bad"] == pytest.approx(0.0)
    table = markdown_table(result)
    assert "| toy-good | 40.00 |" in table
    assert "50.0 %" in table and "-0.0 %" not in table

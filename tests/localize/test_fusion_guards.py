"""The barometer guards' own arithmetic (localize/fusion/guards.py)."""

from __future__ import annotations

import math
from collections import deque

import numpy as np
import pytest

from firefly_vlp.localize.fusion import FusionParams
from firefly_vlp.localize.fusion.guards import StepDetector
from firefly_vlp.localize.fusion.guards import _median_of as _median


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5])
def test_median_of_a_few_innovations_is_numpys_to_the_bit(n: int) -> None:
    rng = np.random.default_rng(n)
    for _ in range(500):
        values = deque(rng.normal(scale=rng.choice([1e-3, 1.0, 1e3]), size=n).tolist())
        assert _median(values) == float(np.median(values))
    ties = deque([0.1, 0.1, 0.3, 0.1][:n])
    assert _median(ties) == float(np.median(ties))


def test_median_with_a_nan_is_nan_as_numpys() -> None:
    values = deque([1.0, math.nan, 2.0])
    assert math.isnan(_median(values)) and math.isnan(float(np.median(values)))


def _taken(detector: StepDetector, innovations: list[float], t0_s: float) -> list[float]:
    """The steps the detector tells over ``innovations`` at 20 Hz from ``t0_s`` (accelerometer quiet)."""
    told = [detector.take(v, t0_s + 0.05 * k, -math.inf)[1] for k, v in enumerate(innovations)]
    return [step for step in told if step]


def test_a_re_anchoring_moves_the_step_detectors_memory_and_is_no_step() -> None:
    """After the filter moves its predicted reading by 0.56 m without a sample (a re-anchoring),
    the innovations fall by as much: with its memory shifted, the detector tells no step of
    −0.56 m (on t5 such "steps" undid four re-anchorings); a real step after it is still told."""
    rng = np.random.default_rng(5)
    detector = StepDetector(FusionParams())
    assert not _taken(detector, (0.56 + 0.03 * rng.standard_normal(5)).tolist(), 0.0)
    detector.shift(0.56)
    assert not _taken(detector, (0.03 * rng.standard_normal(10)).tolist(), 1.0)
    steps = _taken(detector, (0.5 + 0.03 * rng.standard_normal(6)).tolist(), 2.0)
    assert len(steps) == 1 and abs(steps[0] - 0.5) < 0.1
    unshifted = StepDetector(FusionParams())
    _taken(unshifted, (0.56 + 0.03 * rng.standard_normal(5)).tolist(), 0.0)
    assert _taken(unshifted, (0.03 * rng.standard_normal(10)).tolist(), 1.0)  # the bug it guards


@pytest.mark.parametrize("baro_states", [False, True])
def test_a_height_reset_puts_the_drone_where_the_barometer_reads_it(baro_states: bool) -> None:
    """After a reset to the barometer's height z = reading − b (− w, with the barometer's
    error states), the filter predicts that very reading, as uncertain as the reading alone,
    whatever the error states' own uncertainty and correlations (they move the height against
    them), and its covariance stays one."""
    from firefly_vlp.localize.fusion.guards import height_reset
    from firefly_vlp.localize.fusion.models import DIM, DIM_BARO, barometer_error, barometer_measurement

    n = DIM_BARO if baro_states else DIM
    rng = np.random.default_rng(3)
    a = rng.normal(size=(n, n))
    cov = a @ a.T * 0.01 + np.eye(n) * 1e-3  # every state uncertain and correlated
    x = rng.normal(size=n) * 0.1
    reading, std = 1.3, 0.2
    z = reading - barometer_error(x)
    x2, cov2 = height_reset(x, cov, z, std)
    predicted, h = barometer_measurement(x2)
    assert predicted == pytest.approx(reading) and len(h) == n
    assert h @ cov2 @ h == pytest.approx(std**2)
    assert x2[5] == 0.0 and np.allclose(cov2, cov2.T)
    assert np.all(np.linalg.eigvalsh(cov2) > -1e-12)  # still a covariance

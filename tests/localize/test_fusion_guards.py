"""The barometer guards' own arithmetic (localize/fusion/guards.py)."""

from __future__ import annotations

import math
from collections import deque

import numpy as np
import pytest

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

"""Fusion's room bounds (fusion.bounds, kernels.keep_in_room): a state found outside the room is
its Gaussian truncated at the bound it crossed, the states correlated with it moved along, not
pinned to the bound."""

from __future__ import annotations

import math

import numpy as np
import pytest

from firefly_vlp.localize.fusion import kernels
from firefly_vlp.localize.fusion.bounds import bound_update

LOW = np.array([0.0, 0.0, 0.01])
HIGH = np.array([2.0, 2.0, 2.0])


def _truncated_moments(mean: float, std: float, low: float, high: float) -> tuple[float, float]:
    """Mean and variance of N(mean, std²) restricted to [low, high], by quadrature."""
    z = np.linspace(max(low, mean - 45 * std), min(high, mean + 45 * std), 400_001)
    u = ((z - mean) / std) ** 2
    w = np.exp(-0.5 * (u - u.min()))  # (relative to the largest: no underflow far out)
    m = float(np.sum(w * z) / np.sum(w))
    return m, float(np.sum(w * (z - m) ** 2) / np.sum(w))


@pytest.mark.parametrize(
    ("mean", "std"),
    [
        (2.1, 0.2),
        (2.0 + 1e-9, 0.2),
        (2.5, 0.05),
        (2.0 + 12 * 0.01, 0.01),
        (2.0 + 40 * 0.01, 0.01),
        (-0.3, 0.1),
        (0.0, 0.3),
    ],
)
def test_the_bound_update_gives_the_truncated_normal_s_moments(mean: float, std: float) -> None:
    low, high = 0.01, 2.0
    innovation, s = bound_update(mean, std**2, low, high)
    gain = std**2 / s
    after_mean, after_var = mean + gain * innovation, std**2 * (1 - gain)
    want_mean, want_var = _truncated_moments(mean, std, low, high)
    assert low < after_mean < high
    assert after_mean == pytest.approx(want_mean, abs=1e-4 * std)
    assert after_var == pytest.approx(want_var, rel=2e-3)


def test_a_state_above_the_ceiling_is_the_truncated_gaussian_not_pinned_to_the_bound() -> None:
    """The height and the barometer's offset, correlated (the barometer reads z + b): the
    kernel's result is the moments of the samples of that Gaussian that lie below the ceiling
    (the Bayes posterior of "z <= 2 m"), and the height keeps a spread of centimetres, where
    the projection onto the bound it replaces left 5 mm."""
    rng = np.random.default_rng(7)
    dim = 9
    x = np.zeros(dim)
    x[:3] = [1.0, 1.0, 2.08]
    x[6] = 0.3
    cov = np.eye(dim) * 0.01
    cov[2, 2], cov[6, 6] = 0.2**2, 0.15**2
    cov[2, 6] = cov[6, 2] = -0.8 * 0.2 * 0.15
    samples = rng.multivariate_normal(x, cov, size=400_000)
    inside = samples[samples[:, 2] <= HIGH[2]]
    kernels.keep_in_room(x, cov, LOW, HIGH)
    assert x[5] == 0.0  # (its vertical speed was 0: not into the ceiling either)
    assert x[2] < HIGH[2] - 0.1
    np.testing.assert_allclose(x[[2, 6]], inside[:, [2, 6]].mean(axis=0), atol=3e-3)
    np.testing.assert_allclose(cov[np.ix_([2, 6], [2, 6])], np.cov(inside[:, [2, 6]].T), atol=5e-4)
    assert math.sqrt(cov[2, 2]) > 0.05
    np.testing.assert_allclose(x[[0, 1]], [1.0, 1.0])  # uncorrelated: untouched


def test_a_state_inside_the_room_is_left_as_it_is() -> None:
    x = np.array([0.5, 1.5, 1.99, 0.1, 0.0, 0.3, 0.2, 0.0, 0.0])
    cov = np.eye(9) * 0.04
    before = x.copy(), cov.copy()
    kernels.keep_in_room(x, cov, LOW, HIGH)
    assert np.array_equal(x, before[0]) and np.array_equal(cov, before[1])


def test_a_state_beyond_a_bound_does_not_keep_moving_into_it() -> None:
    """A height that ran off upward at 2 m/s (a knock integrated) is truncated below the ceiling
    with its climb stopped; one below the floor, its descent stopped; a speed away from the
    bound is kept."""
    for z, vz, kept in ((2.3, 2.0, 0.0), (-0.2, -1.0, 0.0), (2.3, -0.4, -0.4)):
        x = np.array([1.0, 1.0, z, 0.0, 0.0, vz, 0.0, 0.0, 0.0])
        cov = np.eye(9) * 0.04
        kernels.keep_in_room(x, cov, LOW, HIGH)
        assert LOW[2] < x[2] < HIGH[2] and x[5] == kept

"""The LEDs' measured pattern, |cos ψ|^m·exp(a·(1 − |cos ψ|)²), in the one forward model: the
Lambertian its special case to the bit, its gradient, its inversions, and the compiled twins."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from firefly_vlp.channel import (
    geometry,
    lambertian_pattern,
    led_pattern,
    local_order,
    parallel_distance,
    received_power,
    received_power_gradient,
    tilted_distance,
)
from firefly_vlp.errors import InputError
from firefly_vlp.optics import Led
from firefly_vlp.testbed import Testbed

#: Orders and shoulders of the size the real flights' calibration fits (m 14-15, a 21-27).
ORDERS = (15.0, 14.0, 13.5, 15.0)
SHAPES = (26.0, 22.0, -5.0, 30.0)


def _shouldered(base: Testbed | None = None, shapes: tuple[float, ...] = SHAPES) -> Testbed:
    base = Testbed.firefly_logs() if base is None else base
    leds = tuple(
        dataclasses.replace(led, lambertian_order=m, pattern_shape=a)
        for led, m, a in zip(base.leds, ORDERS, shapes, strict=True)
    )
    return dataclasses.replace(base, leds=leds)


def _poses(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    pos = rng.uniform([0.1, 0.1, 0.4], [1.9, 1.9, 1.9], size=(n, 3))
    att = rng.normal(0.0, 0.08, size=(n, 3))
    return pos, att


def test_no_shoulder_is_the_lambertian_to_the_bit() -> None:
    c = np.linspace(0.0, 1.0, 101)
    np.testing.assert_array_equal(led_pattern(7.3, 0.0, c), lambertian_pattern(7.3, c))
    np.testing.assert_array_equal(local_order(7.3, 0.0, c), 7.3)
    # A testbed whose shoulders are 0 is the Lambertian one (no exp taken: its own bits).
    plain = Testbed.firefly_logs()
    zero = _shouldered(plain, shapes=(0.0,) * 4)
    orders_only = dataclasses.replace(
        plain,
        leds=tuple(
            dataclasses.replace(led, lambertian_order=m) for led, m in zip(plain.leds, ORDERS, strict=True)
        ),
    )
    pos, att = _poses(40)
    np.testing.assert_array_equal(received_power(zero, pos, att), received_power(orders_only, pos, att))
    np.testing.assert_array_equal(
        received_power_gradient(zero, pos, att)[1], received_power_gradient(orders_only, pos, att)[1]
    )
    # ...and the shoulder moves the power off the axis only: none on it, more at 30° for a > 0.
    assert led_pattern(14.0, 25.0, 1.0) == 1.0
    assert led_pattern(14.0, 25.0, np.cos(np.radians(30))) > lambertian_pattern(14.0, np.cos(np.radians(30)))


def test_shoulder_bound_keeps_the_pattern_falling() -> None:
    c = np.linspace(1e-3, 1.0, 2001)
    for m, a in ((14.0, 28.0), (1.0, 2.0), (6.0, -40.0)):
        assert np.all(np.diff(led_pattern(m, a, c)) >= 0)  # never rises off the axis
        assert np.all(local_order(m, a, c) >= -1e-12)
    with pytest.raises(InputError, match="pattern_shape must be at most"):
        Led(position_m=(0, 0, 0), frequency_hz=60.0, pt_w=1.0, lambertian_order=10.0, pattern_shape=20.5)


def test_inversions_round_trip_the_shouldered_model() -> None:
    testbed = _shouldered()
    pos, att = _poses(200, seed=2)
    level = received_power(testbed, pos)
    _, d_true, cos_psi, cos_theta = geometry(testbed, pos)
    seen = level > 0
    d = parallel_distance(testbed, level, pos[:, 2])
    np.testing.assert_allclose(d[seen], d_true[seen], rtol=1e-12)
    tilted = received_power(testbed, pos, att)
    _, d_tilt, cos_psi, cos_theta = geometry(testbed, pos, att)
    ok = tilted > 0
    np.testing.assert_allclose(
        tilted_distance(testbed, tilted, cos_psi, cos_theta)[ok], d_tilt[ok], rtol=1e-12
    )
    # The Lambertian's closed form would read the shouldered LEDs' distances wrong by far more.
    lambertian = _shouldered(shapes=(0.0,) * 4)
    assert np.nanmax(np.abs(parallel_distance(lambertian, level, pos[:, 2]) / d_true - 1)) > 0.05


def test_compiled_twins_follow_the_shoulder() -> None:
    from firefly_vlp.localize.compiled import model
    from firefly_vlp.simulate.compiled import channel_powers

    testbed = _shouldered()
    pos, att = _poses(50, seed=3)
    np.testing.assert_allclose(
        channel_powers(testbed, pos, att), received_power(testbed, pos, att), rtol=1e-13
    )
    # Eq. 3 compiled (``model.parallel_distance`` inside a kernel: the reference powers K_i at
    # each height, as Indirect-H's fast search tabulates them) against the channel's.
    from firefly_vlp.localize.compiled import sweep

    heights = np.sort(pos[:, 2])
    out_h, out_d = np.empty((len(heights), 1)), np.empty((len(heights), 1, testbed.n_leds))
    sweep.refinement_grid(model.model_arrays(testbed, 0.0), heights, np.zeros(1), 0.0, 3.0, out_h, out_d)
    reference_w = testbed.power_constants_w + testbed.diffuse_powers_w
    np.testing.assert_allclose(out_d[:, 0], parallel_distance(testbed, reference_w, heights), rtol=1e-13)

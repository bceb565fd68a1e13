"""Physics of the one forward model: identities, inversions, geometry, derivatives."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy import integrate
from scipy.spatial.transform import Rotation

from firefly_vlp.channel import (
    geometry,
    parallel_distance,
    received_power,
    received_power_gradient,
    rotation_matrix,
    tilted_distance,
)
from firefly_vlp.optics import Led
from firefly_vlp.testbed import Testbed


def _single_led_testbed(m: float) -> Testbed:
    base = Testbed.paper()
    led = Led(position_m=(1.0, 1.0, 0.0), frequency_hz=60.0, pt_w=2.0, lambertian_order=m)
    return dataclasses.replace(base, leds=(led, led, led))


def _facing_attitude(direction: np.ndarray) -> np.ndarray:
    """Roll and pitch (yaw 0) that turn the photodiode (body −z) to look along −direction."""
    roll = -np.arcsin(direction[..., 1])
    pitch = np.arctan2(direction[..., 0], direction[..., 2])
    return np.stack([roll, pitch, np.zeros_like(roll)], axis=-1)


@pytest.mark.parametrize("m", [1.0, 3.7, 14.0])
def test_lambertian_pattern_integrates_to_one_over_the_hemisphere(m: float) -> None:
    testbed = _single_led_testbed(m)
    radius = 0.4
    pd = testbed.photodiode

    def radiant_intensity(psi: float, phi: float) -> float:
        u = np.array([np.sin(psi) * np.cos(phi), np.sin(psi) * np.sin(phi), np.cos(psi)])
        pos = np.array([1.0, 1.0, 0.0]) + radius * u
        pr = received_power(testbed, pos, _facing_attitude(u))[0]
        # Pr = Pt·(m+1)/(2π)·cos^m ψ·Ar/R² with the receiver facing the LED: recover the pattern.
        return float(pr * radius**2 / (testbed.leds[0].pt_w * pd.area_m2 * pd.gain) * np.sin(psi))

    total, _ = integrate.dblquad(radiant_intensity, 0, 2 * np.pi, 0, np.pi / 2 - 1e-9)
    assert total == pytest.approx(1.0, rel=1e-6)


def test_parallel_inversion_round_trips_the_forward_model() -> None:
    testbed = Testbed.paper()
    rng = np.random.default_rng(0)
    pos = rng.uniform([0.2, 0.2, 0.3], [1.8, 1.8, 1.9], size=(50, 3))
    power = received_power(testbed, pos)
    d = parallel_distance(testbed, power, pos[:, 2])
    _, d_true, _, _ = geometry(testbed, pos)
    np.testing.assert_allclose(d, d_true, rtol=1e-12)


def test_tilted_inversion_round_trips_the_forward_model() -> None:
    testbed = Testbed.firefly_logs()
    rng = np.random.default_rng(1)
    pos = rng.uniform([0.2, 0.2, 0.5], [1.8, 1.8, 1.9], size=(50, 3))
    att = np.radians(rng.uniform(-10, 10, size=(50, 3)))
    power = received_power(testbed, pos, att)
    _, d_true, cos_psi, cos_theta = geometry(testbed, pos, att)
    np.testing.assert_allclose(tilted_distance(testbed, power, cos_psi, cos_theta), d_true, rtol=1e-12)


def test_incidence_angle_matches_an_explicit_rotation_of_the_photodiode_normal() -> None:
    testbed = Testbed.paper()
    rng = np.random.default_rng(2)
    pos = rng.uniform([0.2, 0.2, 0.5], [1.8, 1.8, 1.9], size=(40, 3))
    att = np.radians(rng.uniform(-30, 30, size=(40, 3)) * [1, 1, 6])
    normal = Rotation.from_euler("ZYX", att[:, ::-1]).apply([0.0, 0.0, -1.0])  # world normal
    to_led = testbed.led_positions_m[None] - pos[:, None]
    expected = np.einsum("nk,nlk->nl", normal, to_led) / np.linalg.norm(to_led, axis=-1)
    _, _, _, cos_theta = geometry(testbed, pos, att)
    np.testing.assert_allclose(cos_theta, expected, atol=1e-12)
    np.testing.assert_allclose(
        rotation_matrix(att), Rotation.from_euler("ZYX", att[:, ::-1]).as_matrix(), atol=1e-12
    )


def test_level_receiver_sees_cos_theta_equal_to_height_over_distance() -> None:
    testbed = Testbed.paper()
    pos = np.array([0.7, 1.3, 1.1])
    _, d, cos_psi, cos_theta = geometry(testbed, pos, np.zeros(3))
    np.testing.assert_allclose(cos_theta, 1.1 / d)
    np.testing.assert_allclose(cos_psi, cos_theta)


@pytest.mark.parametrize("shoulders", [(0.0,) * 4, (26.0, 22.0, -5.0, 30.0)])
def test_power_gradient_agrees_with_finite_differences(shoulders: tuple[float, ...]) -> None:
    base = Testbed.firefly_logs()  # with the real flights' shoulders too (channel.led_pattern)
    leds = tuple(
        dataclasses.replace(led, lambertian_order=15.0, pattern_shape=a)
        for led, a in zip(base.leds, shoulders, strict=True)
    )
    testbed = dataclasses.replace(base, leds=leds)
    rng = np.random.default_rng(3)
    pos = rng.uniform([0.3, 0.3, 0.6], [1.7, 1.7, 1.8], size=(20, 3))
    att = np.radians(rng.uniform(-8, 8, size=(20, 3)))
    pr, grad = received_power_gradient(testbed, pos, att)
    np.testing.assert_allclose(pr, received_power(testbed, pos, att))
    h = 1e-6
    for k in range(3):
        step = np.zeros(3)
        step[k] = h
        fd = (received_power(testbed, pos + step, att) - received_power(testbed, pos - step, att)) / (2 * h)
        np.testing.assert_allclose(grad[..., k], fd, rtol=1e-6, atol=1e-9 * pr.max())


def test_field_of_view_cuts_off_light() -> None:
    testbed = Testbed.paper()  # 80° half-angle
    pos = np.array([1.0, 1.0, 1.0])
    tilted = np.radians([0.0, 85.0, 0.0])  # photodiode turned almost sideways
    _, _, _, cos_theta = geometry(testbed, pos, tilted)
    pr = received_power(testbed, pos, tilted)
    outside = cos_theta < np.cos(testbed.photodiode.fov_half_angle_rad)
    assert outside.any()
    assert np.all(pr[outside] == 0)
    assert np.all(pr[~outside] > 0)


def test_permuting_leds_permutes_the_powers() -> None:
    testbed = Testbed.firefly_logs()
    order = [2, 0, 3, 1]
    pos = np.array([[0.6, 1.4, 1.2], [1.5, 0.5, 0.9]])
    att = np.radians([[2.0, -3.0, 40.0], [-5.0, 1.0, -10.0]])
    np.testing.assert_array_equal(
        received_power(testbed.permuted(order), pos, att), received_power(testbed, pos, att)[:, order]
    )


def test_power_falls_with_distance_and_scales_with_pt() -> None:
    base = Testbed.paper()
    above = np.array([[0.25, 1.0, z] for z in (0.5, 1.0, 1.5)])
    pr = received_power(base, above)[:, 0]
    np.testing.assert_allclose(pr * np.array([0.5, 1.0, 1.5]) ** 2, pr[0] * 0.25, rtol=1e-12)
    doubled = dataclasses.replace(
        base, leds=tuple(dataclasses.replace(led, pt_w=2 * led.pt_w) for led in base.leds)
    )
    np.testing.assert_allclose(received_power(doubled, above), 2 * received_power(base, above))


DIFFUSE_W = (3e-7, 2e-7, 4e-7, 1e-7)


def test_diffuse_term_adds_the_same_power_everywhere_and_moves_no_gradient() -> None:
    # Eq. 1b: P = P_LOS + D_i, D_i the same at every pose (also where the line of sight is cut),
    # so the gradient is the line of sight's alone.
    plain = Testbed.firefly_logs()
    lit = plain.with_diffuse_powers(DIFFUSE_W)
    rng = np.random.default_rng(4)
    pos = rng.uniform([0.3, 0.3, 0.6], [1.7, 1.7, 1.8], size=(20, 3))
    att = np.radians(rng.uniform(-8, 8, size=(20, 3)))
    att[0] = np.radians([0.0, 85.0, 0.0])  # photodiode almost sideways: some LEDs out of view
    np.testing.assert_allclose(
        received_power(lit, pos, att) - received_power(plain, pos, att),
        np.broadcast_to(DIFFUSE_W, (20, 4)),
        rtol=1e-9,
    )
    _, grad_plain = received_power_gradient(plain, pos, att)
    pr, grad = received_power_gradient(lit, pos, att)
    np.testing.assert_array_equal(grad, grad_plain)
    np.testing.assert_array_equal(pr, received_power(lit, pos, att))


def test_inversions_round_trip_the_forward_model_with_a_diffuse_term() -> None:
    testbed = Testbed.firefly_logs().with_diffuse_powers(DIFFUSE_W)
    rng = np.random.default_rng(5)
    pos = rng.uniform([0.2, 0.2, 0.5], [1.8, 1.8, 1.9], size=(50, 3))
    level = np.zeros((50, 3))
    _, d_true, _, _ = geometry(testbed, pos, level)
    np.testing.assert_allclose(
        parallel_distance(testbed, received_power(testbed, pos, level), pos[:, 2]), d_true, rtol=1e-9
    )
    att = np.radians(rng.uniform(-10, 10, size=(50, 3)))
    _, d_true, cos_psi, cos_theta = geometry(testbed, pos, att)
    power = received_power(testbed, pos, att)
    np.testing.assert_allclose(tilted_distance(testbed, power, cos_psi, cos_theta), d_true, rtol=1e-9)
    # A reading below the diffuse term has no distance; one the diffuse term explains, none finite.
    below = parallel_distance(testbed, 0.9 * np.array(DIFFUSE_W), np.array(1.0))
    assert np.isnan(below).all()
    assert np.isposinf(parallel_distance(testbed, np.array(DIFFUSE_W), np.array(1.0))).all()

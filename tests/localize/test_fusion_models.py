"""Fusion's models against their Jacobians (central finite differences), and the shared input rules."""

from __future__ import annotations

import math

import numpy as np
import pytest

from firefly_vlp.channel import geometry, receiver_up_axis
from firefly_vlp.layout import height_range
from firefly_vlp.localize.fusion import FusionParams, transition_matrix
from firefly_vlp.localize.fusion.models import (
    DIM,
    DIM_BARO,
    B,
    C,
    D,
    M,
    W,
    barometer_measurement,
    bound_measurement,
    horizontal_update,
    power_measurement,
    power_update,
    predict,
    process_noise,
)
from firefly_vlp.localize.height import HeightFilterParams
from firefly_vlp.localize.inputs import InputParams, debias, debiased_acceleration
from firefly_vlp.testbed import Testbed

STEP = 1e-6  # m, m/s: central differences of a smooth model are good to ~STEP² relative


def numeric_jacobian(f, x: np.ndarray, step: float = STEP) -> np.ndarray:  # type: ignore[no-untyped-def]
    """∂f/∂x by central differences, (len f(x), len x)."""
    columns = []
    for k in range(len(x)):
        dx = np.zeros_like(x)
        dx[k] = step
        columns.append((np.asarray(f(x + dx), dtype=float) - np.asarray(f(x - dx), dtype=float)) / (2 * step))
    return np.stack(columns, axis=-1)


def random_state(testbed: Testbed, rng: np.random.Generator, n: int = DIM) -> np.ndarray:
    """A state of size ``n`` (DIM, or DIM_BARO with the barometer's drift rate and wander)."""
    low, high = height_range(testbed, 0.3, "test")
    room = np.asarray(testbed.room_m)
    x = np.zeros(n)
    x[:2] = rng.uniform(0.2, room[:2] - 0.2)
    x[2] = rng.uniform(low, high)
    x[3:6] = rng.normal(0.0, 0.5, 3)
    x[6] = rng.normal(0.0, 0.2)
    x[C] = rng.normal(0.0, 0.3)  # the LEDs' common gain (log) and order errors
    x[M] = rng.uniform(-3.0, 0.5)
    if n > W:
        x[D] = rng.normal(0.0, 0.02)  # the barometer offset's drift rate and its wander
        x[W] = rng.normal(0.0, 0.1)
    return x


#: The barometer's error states off (the nine-state model), and on (their sizes:
#: FusionParams' docstring, measured on t1-t4).
NINE = {"baro_rate_std_mps": 0.0, "baro_wander_std_m": 0.0}
BARO_STATES = {
    "baro_rate_std_mps": 0.018,
    "baro_rate_walk_mps_per_sqrt_s": 0.003,
    "baro_wander_std_m": 0.107,
    "baro_wander_time_s": 0.87,
}


def clear_of_the_edges(testbed: Testbed, x: np.ndarray, up: np.ndarray, step: float) -> bool:
    """No LED within reach of ``step`` of its visibility edge (where the power jumps to zero)."""
    _, d, cos_psi, cos_theta = geometry(testbed, x[:3], up_axis=up)
    fov_cos = math.cos(testbed.photodiode.fov_half_angle_rad)
    margin = 1e3 * step / float(np.min(d))
    return bool(np.all((np.abs(cos_theta - fov_cos) > margin) & (np.abs(cos_psi) > margin)))


def _firefly_logs_diffuse() -> Testbed:
    return Testbed.firefly_logs().with_diffuse_powers((3e-7, 2e-7, 4e-7, 1e-7))  # channel eq. 1b


@pytest.mark.parametrize(
    "preset", [Testbed.paper, Testbed.firefly_logs, Testbed.ceiling, _firefly_logs_diffuse]
)
def test_the_power_model_jacobian_is_its_derivative(preset) -> None:  # type: ignore[no-untyped-def]
    """∂ log E / ∂x at random states, level and tilted up to ±25°, LEDs on the floor (photodiode
    facing down: paper, firefly-logs, and firefly-logs with diffuse terms) and on the ceiling
    (facing up: ceiling), agrees with central differences of log E itself; only position and the
    LEDs' common gain and order errors move it."""
    testbed = preset()
    rng = np.random.default_rng(12)
    checked = tilted = 0
    while checked < 12:
        x = random_state(testbed, rng)
        attitude = np.zeros(3) if checked < 3 else rng.uniform(-1, 1, 3) * np.radians([25, 25, 180])
        up = receiver_up_axis(attitude)
        if not clear_of_the_edges(testbed, x, up, STEP):
            continue
        value, jacobian = power_measurement(testbed, x, up)
        assert value.shape == (testbed.n_leds,) and jacobian.shape == (testbed.n_leds, DIM)
        strong = value > np.log(max(10 * testbed.noise.floor_w, 1e-12))
        if not strong.any():
            continue  # every LED near the floor at this state (weak LEDs, a lowered order)
        numeric = numeric_jacobian(lambda s, up=up: power_measurement(testbed, s, up)[0], x)
        # Per LED: 1e-6 of its largest entry, plus the differences' own rounding (log E is
        # about −17; an LED far below the floor has a gradient near zero, lost in that rounding).
        scale = np.max(np.abs(jacobian), axis=1, keepdims=True)
        rounding = 1e-14 * np.abs(value)[:, None] / STEP
        assert np.all(np.abs(jacobian - numeric) <= 1e-6 * scale + rounding)
        if not np.any(scale[strong] > 1e3 * rounding[strong]):
            continue  # the strong readings are diffuse light, which the position hardly moves
        assert np.all(jacobian[:, 3:C] == 0.0)
        checked += 1
        tilted += bool(np.any(attitude[:2]))
    assert tilted >= 9


def test_the_power_model_goes_through_the_one_channel() -> None:
    """log E = log sqrt(M² + floor²) with M the channel's received power (channel.py)."""
    from firefly_vlp.channel import received_power

    testbed = Testbed.firefly_logs()
    x = random_state(testbed, np.random.default_rng(3))
    x[C] = x[M] = 0.0
    attitude = np.radians([8.0, -5.0, 30.0])
    value, _ = power_measurement(testbed, x, receiver_up_axis(attitude))
    m = received_power(testbed, x[:3], attitude)
    np.testing.assert_allclose(value, np.log(np.sqrt(m**2 + testbed.noise.floor_w**2)), rtol=1e-12)


def test_the_leds_common_errors_are_a_testbed_of_other_gains_and_orders() -> None:
    """With the common errors (c, Δm) in the state, log E is the channel's own for LEDs of gain
    g·e^c and Lambertian order m + Δm: what a calibration would have fitted."""
    import dataclasses

    from firefly_vlp.channel import received_power

    testbed = _firefly_logs_diffuse()  # the diffuse terms (eq. 1b) stay as they are
    rng = np.random.default_rng(9)
    for c, dm in ((-0.76, -4.7), (0.3, 2.0), (0.0, -1.6)):
        x = random_state(testbed, rng)
        x[C], x[M] = c, dm
        attitude = np.radians(rng.uniform(-10.0, 10.0, 3))
        value, _ = power_measurement(testbed, x, receiver_up_axis(attitude))
        leds = tuple(
            dataclasses.replace(led, gain=led.gain * math.exp(c), lambertian_order=led.lambertian_order + dm)
            for led in testbed.leds
        )
        m = received_power(dataclasses.replace(testbed, leds=leds), x[:3], attitude)
        np.testing.assert_allclose(value, np.log(np.sqrt(m**2 + testbed.noise.floor_w**2)), rtol=1e-9)


@pytest.mark.parametrize(("horizontal", "baro_states"), [(False, False), (True, False), (False, True)])
def test_the_process_model_jacobian_is_the_transition_matrix(horizontal: bool, baro_states: bool) -> None:
    """∂f/∂x of the prediction's mean is F(dt), and ∂f/∂a the kinematic input (dt²/2, dt) on the
    driven axes; the mean's covariance is F P Fᵀ + Q (with the barometer's error states too)."""
    prm = FusionParams(use_horizontal_acceleration=horizontal, **(BARO_STATES if baro_states else NINE))
    n = DIM_BARO if baro_states else DIM
    rng = np.random.default_rng(4)
    for dt in (0.001, 0.01, 0.05, 0.7):
        x = random_state(Testbed.paper(), rng, n)
        a = rng.normal(0.0, 2.0, 3)
        mean = lambda s, a=a, dt=dt: predict(s, np.zeros((n, n)), a, dt, prm)[0]  # noqa: E731
        f = transition_matrix(dt, prm)
        assert f.shape == (n, n)
        np.testing.assert_allclose(numeric_jacobian(mean, x), f, atol=1e-8)
        by_input = numeric_jacobian(lambda u, x=x, dt=dt: predict(x, np.zeros((n, n)), u, dt, prm)[0], a)
        expected = np.zeros((n, 3))
        for axis in [0, 1, 2] if horizontal else [2]:
            expected[axis, axis], expected[3 + axis, axis] = dt * dt / 2, dt
        np.testing.assert_allclose(by_input, expected, atol=1e-8)
        cov = np.diag(rng.uniform(0.01, 1.0, n))
        np.testing.assert_allclose(predict(x, cov, a, dt, prm)[1], f @ cov @ f.T + process_noise(dt, prm))


def test_the_vertical_process_noise_is_white_acceleration_integrated() -> None:
    """Q's vertical block is ∫₀^dt Φ(s) [0, 1]ᵀ q_z² [0, 1] Φ(s)ᵀ ds (Φ = [[1, s], [0, 1]]), and
    the offset's variance grows as σ_b²·dt."""
    prm = FusionParams()
    dt = 0.3
    s = np.linspace(0.0, dt, 20001)
    g = np.stack([s, np.ones_like(s)])  # Φ(s)·[0, 1]ᵀ
    integrand = g[:, None, :] * g[None, :, :] * prm.vertical_acc_density**2
    exact = np.trapezoid(integrand, s, axis=-1)
    q = process_noise(dt, prm)
    np.testing.assert_allclose(q[np.ix_([2, 5], [2, 5])], exact, rtol=1e-6)
    assert q[6, 6] == pytest.approx(prm.baro_drift_std_m_per_sqrt_s**2 * dt)
    assert np.all(np.linalg.eigvalsh(q) >= -1e-15)


def test_the_barometer_error_states_are_a_drifting_offset_and_a_gauss_markov_wander() -> None:
    """The offset b integrates its drift rate ḃ, a random walk of σ_ḃ (Q's (b, ḃ) block is
    ∫₀^dt Φ(s) [0, 1]ᵀ σ_ḃ² [0, 1] Φ(s)ᵀ ds beside b's own walk); the wander w is Gauss-Markov:
    its variance, predicted from zero, tends to σ_w², and it decays by e^(−dt/τ_w)."""
    prm = FusionParams(**BARO_STATES)
    dt = 0.3
    s = np.linspace(0.0, dt, 20001)
    g = np.stack([s, np.ones_like(s)])
    exact = np.trapezoid(g[:, None, :] * g[None, :, :] * prm.baro_rate_walk_mps_per_sqrt_s**2, s, axis=-1)
    exact[0, 0] += prm.baro_drift_std_m_per_sqrt_s**2 * dt
    q = process_noise(dt, prm)
    np.testing.assert_allclose(q[np.ix_([B, D], [B, D])], exact, rtol=1e-6)
    assert np.all(np.linalg.eigvalsh(q) >= -1e-15)
    f = transition_matrix(dt, prm)
    assert f[B, D] == dt and f[W, W] == pytest.approx(math.exp(-dt / prm.baro_wander_time_s))
    x, cov = np.zeros(DIM_BARO), np.zeros((DIM_BARO, DIM_BARO))
    for _ in range(100):  # 30 s, some 34 time constants
        x, cov = predict(x, cov, np.zeros(3), dt, prm)
    assert cov[W, W] == pytest.approx(prm.baro_wander_std_m**2, rel=1e-9)
    # The nine states' model is the eleven's first nine rows and columns (the rate's walk
    # apart, which adds to the offset's variance), and off the filter has nine states.
    off, wander = FusionParams(**NINE), FusionParams(**NINE | {"baro_wander_std_m": 0.1})
    assert not off.baro_states and wander.baro_states
    np.testing.assert_array_equal(transition_matrix(dt, wander)[:DIM, :DIM], transition_matrix(dt, off))
    np.testing.assert_array_equal(process_noise(dt, wander)[:DIM, :DIM], process_noise(dt, off))
    assert process_noise(dt, off).shape == (DIM, DIM)


@pytest.mark.parametrize("n", [DIM, DIM_BARO])
def test_the_barometer_and_bound_models_jacobians(n: int) -> None:
    rng = np.random.default_rng(5)
    for _ in range(5):
        x = random_state(Testbed.ceiling(), rng, n)
        value, row = barometer_measurement(x)
        assert value == pytest.approx(x[2] + x[B] + (x[W] if n > W else 0.0)) and len(row) == n
        np.testing.assert_allclose(numeric_jacobian(lambda s: barometer_measurement(s)[0], x), row, atol=1e-9)
        for axis in range(3):
            value, row = bound_measurement(x, axis)
            assert value == x[axis]
            np.testing.assert_allclose(
                numeric_jacobian(lambda s, axis=axis: bound_measurement(s, axis)[0], x), row, atol=1e-9
            )


def test_fusion_and_the_height_filter_share_one_input_rule() -> None:
    """Both parameter sets are the one :class:`InputParams` (same fields, same defaults), and the
    streaming bias of :func:`debias` is the whole-stream :func:`debiased_acceleration`, clipped."""
    shared = {"acc_bias_samples", "max_acceleration_mps2", "max_hold_s", "implausible_acceleration_mps2"}
    for params in (FusionParams(), HeightFilterParams()):
        assert isinstance(params, InputParams)
        assert {name: getattr(params, name) for name in shared} == {
            name: getattr(InputParams(), name) for name in shared
        }
    prm = InputParams(acc_bias_samples=5, max_acceleration_mps2=3.0)
    acc = np.random.default_rng(8).normal(0.0, 2.0, (12, 3))
    total, count, out = np.zeros(3), 0, []
    for a in acc:
        debiased, total, count = debias(total, count, a, prm)
        out.append(debiased)
    np.testing.assert_array_equal(np.array(out), np.clip(debiased_acceleration(acc, 5), -3.0, 3.0))
    scalar = [0.0, 0]
    for k, a in enumerate(acc[:, 2]):
        value, scalar[0], scalar[1] = debias(float(scalar[0]), int(scalar[1]), float(a), prm)
        assert value == out[k][2]


def test_the_2d_fix_update_moves_the_horizontal_state_only() -> None:
    """A 2D fix taken in (FusionParams.fix_when_few_trusted) moves x, y and their speeds, never
    the height, its speed, the barometer's offset or the LED errors, however they correlate; with
    no correlation it is the Kalman update itself; its covariance stays symmetric positive."""
    rng = np.random.default_rng(21)
    a = rng.normal(size=(DIM, DIM))
    cov = a @ a.T / DIM + 0.01 * np.eye(DIM)
    x = random_state(Testbed.firefly_logs(), rng)
    fix = x[:2] + rng.normal(0.0, 0.3, 2)
    new_x, new_cov = horizontal_update(x, cov, fix, 0.15)
    others = [2, 5, 6, C, M]
    np.testing.assert_array_equal(new_x[others], x[others])
    np.testing.assert_allclose(new_cov[np.ix_(others, others)], cov[np.ix_(others, others)], atol=1e-12)
    assert np.all(np.linalg.eigvalsh(new_cov) > 0) and np.all(np.diag(new_cov)[:2] < np.diag(cov)[:2])
    block = np.zeros_like(cov)
    horizontal = [0, 1, 3, 4]
    block[np.ix_(horizontal, horizontal)] = cov[np.ix_(horizontal, horizontal)]
    block[np.ix_(others, others)] = cov[np.ix_(others, others)]
    h = np.zeros((2, DIM))
    h[0, 0] = h[1, 1] = 1.0
    s = h @ block @ h.T + 0.15**2 * np.eye(2)
    gain = block @ h.T @ np.linalg.inv(s)
    kx, kc = horizontal_update(x, block, fix, 0.15)
    np.testing.assert_allclose(kx, x + gain @ (fix - x[:2]), atol=1e-12)
    np.testing.assert_allclose(kc, block - gain @ h @ block, atol=1e-12)


@pytest.mark.parametrize("n", [DIM, DIM_BARO])
def test_a_held_power_update_moves_neither_the_height_nor_the_barometer_offset(n: int) -> None:
    """The powers' update while the barometer is suspect (``hold_vertical``): the height, its
    speed and the barometer's offset (its drift rate and wander too, where the state has them)
    and their variances stay as they were, however they
    correlate; the horizontal state moves as without the hold when nothing correlates with the
    vertical; the covariance stays symmetric positive."""
    testbed = Testbed.firefly_logs()
    rng = np.random.default_rng(22)
    x = random_state(testbed, rng, n)
    x[C] = x[M] = 0.0
    x[2] = 1.2
    prm = FusionParams(**(BARO_STATES if n > W else NINE))
    attitude = np.zeros(3)
    truth = x[:3] + np.array([0.2, -0.1, 0.3])
    up = receiver_up_axis(attitude)
    log_e, _ = power_measurement(testbed, np.concatenate([truth, x[3:]]), up)
    power = np.exp(log_e)
    usable = testbed.noise.usable(power)
    a = rng.normal(size=(n, n))
    cov = a @ a.T / n * 0.05 + 0.01 * np.eye(n)
    vertical = [2, 5, B, D, W] if n > W else [2, 5, B]
    inputs = (testbed, x, cov, power, usable, attitude, prm)
    held_x, held_cov, used, _, _ = power_update(*inputs, hold_vertical=True)
    assert used >= 3
    np.testing.assert_array_equal(held_x[vertical], x[vertical])
    box = np.ix_(vertical, vertical)
    np.testing.assert_allclose(held_cov[box], cov[box], atol=1e-12)
    assert np.allclose(held_cov, held_cov.T) and np.all(np.linalg.eigvalsh(held_cov) > 0)
    assert np.all(np.diag(held_cov)[:2] < np.diag(cov)[:2])
    free_x, _, _, _, _ = power_update(*inputs)
    assert abs(free_x[2] - x[2]) > 1e-3  # without the hold the powers do move the height
    block = cov.copy()
    block[np.ix_(vertical, [0, 1, 3, 4, C, M])] = block[np.ix_([0, 1, 3, 4, C, M], vertical)] = 0.0
    block[2, 2] = 1e-12  # a height known: then the hold changes nothing horizontally
    hx, _, _, _, _ = power_update(testbed, x, block, power, usable, attitude, prm, hold_vertical=True)
    kx, _, _, _, _ = power_update(testbed, x, block, power, usable, attitude, prm)
    np.testing.assert_allclose(hx[[0, 1, 3, 4]], kx[[0, 1, 3, 4]], atol=1e-6)

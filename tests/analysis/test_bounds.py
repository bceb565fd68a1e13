"""The Cramér-Rao bound and the Indirect-H height ambiguity map (firefly_vlp.analysis.crlb, .ambiguity).

The bound is checked against an independent oracle (Monte Carlo of a scipy nonlinear
least-squares fit, which is efficient at high SNR), its noise model against the receiver chain's
own simulated readings, its scaling with the transmitted power against theory, and for
invariance to the order of the LEDs.  The ambiguity map is checked physically: the false
height it reports is a twin position whose powers equal the truth's.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.optimize import least_squares

from firefly_vlp.analysis.ambiguity import AmbiguitySettings, height_ambiguity
from firefly_vlp.analysis.crlb import ReadingNoise, crlb_m, crlb_map, fisher_information, reading_std_w
from firefly_vlp.analysis.floor_grid import with_transmit_power
from firefly_vlp.channel import received_power, received_power_gradient
from firefly_vlp.errors import InputError
from firefly_vlp.localize.indirect_h import indirect_h_costs
from firefly_vlp.optics import Led
from firefly_vlp.receiver import ChainParams, demodulated_power, sample_times_s
from firefly_vlp.receiver.noise import BOLTZMANN_J_PER_K
from firefly_vlp.testbed import Testbed

PAPER = Testbed.paper()
#: Thermal noise only: σ does not depend on the powers, the textbook additive-Gaussian case.
THERMAL = ReadingNoise(shot=False)
#: Shot noise of the LEDs' own light only (dark room): σ² ∝ the powers.
SHOT = ReadingNoise(thermal=False)


def _asymmetric(testbed: Testbed) -> Testbed:
    """The paper's LEDs moved off their common circle (no three on a line, no four on a circle)."""
    spots = ((0.30, 0.40, 0.0), (1.10, 1.80, 0.0), (1.70, 0.90, 0.0), (0.80, 0.20, 0.0))
    return replace(
        testbed, leds=tuple(replace(led, position_m=p) for led, p in zip(testbed.leds, spots, strict=True))
    )


def _monte_carlo_rms(
    testbed: Testbed, truth: np.ndarray, noise: ReadingNoise, trials: int, *, known_height: bool
) -> float:
    """RMS error of a 1/σ-weighted nonlinear least-squares fit to Gaussian power readings."""
    rng = np.random.default_rng(7)
    power = received_power(testbed, truth)
    sigma = reading_std_w(testbed, power, noise)
    free = slice(0, 2) if known_height else slice(0, 3)

    def position(q: np.ndarray) -> np.ndarray:
        return np.concatenate([q, truth[2:]]) if known_height else q

    errors = []
    for _ in range(trials):
        reading = power + sigma * rng.standard_normal(power.shape)

        def residual(q: np.ndarray, reading: np.ndarray = reading) -> np.ndarray:
            return (received_power(testbed, position(q)) - reading) / sigma

        def jacobian(q: np.ndarray) -> np.ndarray:
            return received_power_gradient(testbed, position(q))[1][:, free] / sigma[:, None]

        # The ML estimate is the global minimum: fit from the truth and from a start 3 cm off
        # (the weighted cost has shallow local minima a few cm away) and keep the better fit.
        starts = (truth[free], truth[free] + rng.normal(0.0, 0.03, truth[free].shape))
        fits = [least_squares(residual, s, jac=jacobian, method="lm", xtol=1e-12, ftol=1e-12) for s in starts]
        best = min(fits, key=lambda fit: fit.cost)
        errors.append(np.linalg.norm(position(best.x) - truth))
    return float(np.sqrt(np.mean(np.square(errors))))


#: Where the 1/σ-weighted fit is efficient: the paper's centre, and the layout off the circle.
EFFICIENT_CASES = {
    "paper-centre": (PAPER, (1.0, 1.0, 1.3)),
    "asymmetric-inner": (_asymmetric(PAPER), (1.3, 0.7, 1.1)),
    "asymmetric-edge": (_asymmetric(PAPER), (0.55, 1.35, 0.9)),
}


@pytest.mark.parametrize("known_height", [False, True], ids=["3d", "2d-known-height"])
@pytest.mark.parametrize("case", list(EFFICIENT_CASES))
def test_bound_agrees_with_monte_carlo_of_an_efficient_estimator(case: str, known_height: bool) -> None:
    # Noise-dominated: 10 mW LEDs, so thermal noise gives errors from 0.1 mm to 3 cm, still
    # in the regime where the least-squares fit is efficient.
    layout, truth = EFFICIENT_CASES[case]
    testbed = with_transmit_power(layout, 0.01)
    p = np.array(truth)
    bound = float(crlb_m(testbed, p, THERMAL, known_height=known_height))
    assert 1e-5 < bound < 0.1, bound
    rms = _monte_carlo_rms(testbed, p, THERMAL, 250, known_height=known_height)
    assert rms == pytest.approx(bound, rel=0.2), (rms, bound)


def test_on_the_squares_twin_positions_the_estimator_misses_the_local_bound() -> None:
    # (0.55, 1.35, 0.9) over the paper's square has a twin at z ≈ 1.07 m with the same powers:
    # the 3D fit jumps between the two, so its RMS error is far above the local bound, while
    # with the height known (no twin) it meets the bound.
    testbed = with_transmit_power(PAPER, 0.05)
    truth = np.array([0.55, 1.35, 0.9])
    amb = height_ambiguity(PAPER, 0.9, grid_step_m=0.05)
    assert amb.ambiguous[np.abs(amb.y_m - 1.35).argmin(), np.abs(amb.x_m - 0.55).argmin()]
    bound_3d = float(crlb_m(testbed, truth, THERMAL))
    assert _monte_carlo_rms(testbed, truth, THERMAL, 200, known_height=False) > 2 * bound_3d
    bound_2d = float(crlb_m(testbed, truth, THERMAL, known_height=True))
    rms_2d = _monte_carlo_rms(testbed, truth, THERMAL, 200, known_height=True)
    assert rms_2d == pytest.approx(bound_2d, rel=0.2)


def test_bound_shrinks_with_transmit_power_as_theory_says() -> None:
    truth = np.array([[1.0, 1.0, 1.3], [0.4, 0.7, 0.8], [1.6, 1.5, 1.7]])
    pt_w = np.geomspace(0.05, 50.0, 7)
    for noise, exponent in ((THERMAL, -1.0), (SHOT, -0.5)):
        bounds = np.array([crlb_m(with_transmit_power(PAPER, pt), truth, noise) for pt in pt_w])
        slopes = np.polyfit(np.log(pt_w), np.log(bounds), 1)[0]
        # Exact up to rounding in J⁻¹, whose condition number reaches 1e9 at the corner point.
        np.testing.assert_allclose(slopes, exponent, rtol=1e-6, atol=0)


def test_bound_is_invariant_to_the_order_of_the_leds() -> None:
    order = (2, 0, 3, 1)
    own_shot = ReadingNoise(shot_from_all_leds=False)  # σ differs by LED: a mix-up would show
    for layout in (PAPER, _asymmetric(PAPER)):
        testbed = layout.with_led_gains((1.0, 0.6, 1.4, 0.8))
        a = crlb_map(testbed, 1.1, own_shot, grid_step_m=0.1)
        b = crlb_map(testbed.permuted(order), 1.1, own_shot, grid_step_m=0.1)
        # Summation order alone moves the ill-conditioned direction's eigenvalue at 1e-9.
        np.testing.assert_allclose(a.crlb_3d_m, b.crlb_3d_m, rtol=1e-6)
        np.testing.assert_allclose(a.crlb_2d_m, b.crlb_2d_m, rtol=1e-6)
        assert not np.allclose(a.crlb_3d_m, crlb_map(layout, 1.1, own_shot, grid_step_m=0.1).crlb_3d_m)
        amb, amb_perm = height_ambiguity(testbed, 1.1), height_ambiguity(testbed.permuted(order), 1.1)
        np.testing.assert_array_equal(amb.ambiguous, amb_perm.ambiguous)
        np.testing.assert_allclose(amb.false_height_m, amb_perm.false_height_m, atol=1e-5)


def test_known_height_never_hurts_and_fisher_information_is_symmetric_positive() -> None:
    grid = crlb_map(PAPER, 1.3, grid_step_m=0.1)
    assert np.all(np.isfinite(grid.crlb_3d_m))
    assert np.all(grid.crlb_2d_m <= grid.crlb_3d_m * (1 + 1e-12))
    info = fisher_information(PAPER, np.array([0.3, 1.2, 1.0]))
    np.testing.assert_allclose(info, info.T, rtol=1e-12)
    assert np.all(np.linalg.eigvalsh(info) > 0)
    # Noise doubled everywhere (thermal only: σ ∝ sqrt(T)) doubles the bound.
    hot = replace(THERMAL, temperature_k=4 * THERMAL.temperature_k)
    p = np.array([0.7, 0.9, 1.2])
    assert crlb_m(PAPER, p, hot) == pytest.approx(2 * crlb_m(PAPER, p, THERMAL), rel=1e-12)


def test_bound_is_infinite_where_fewer_than_three_leds_are_seen() -> None:
    narrow = replace(PAPER, photodiode=replace(PAPER.photodiode, fov_half_angle_rad=math.radians(45)))
    grid = crlb_map(narrow, 1.0, grid_step_m=0.1)
    xx, yy = np.meshgrid(grid.x_m, grid.y_m)
    seen = (received_power(narrow, np.stack([xx, yy, np.full_like(xx, 1.0)], -1)) > 0).sum(-1)
    assert np.any(seen < 3) and np.any(seen >= 3)
    assert np.all(np.isinf(grid.crlb_3d_m[seen < 3]))
    assert np.all(np.isfinite(grid.crlb_3d_m[seen >= 3]))


def test_thermal_term_is_four_kt_b_over_rf_in_the_channels_units() -> None:
    noise = ReadingNoise(shot=False)
    amp = noise.amplifier
    bandwidth_hz = 1000.0 / 64
    current_std_a = math.sqrt(4 * BOLTZMANN_J_PER_K * 300.0 * bandwidth_hz / amp.transimpedance_ohm)
    # Channel units of the paper's testbed are mean optical watts; the reading is the
    # fundamental's amplitude, (4/π) times the mean for a 50 % square wave.
    expected_w = current_std_a / amp.responsivity_a_per_w / (4 / math.pi)
    std = reading_std_w(PAPER, np.full(4, 1e-6), noise)
    np.testing.assert_allclose(std, expected_w, rtol=1e-12)
    assert noise.bandwidth_hz == bandwidth_hz


def test_reading_noise_matches_the_receiver_chains_simulated_readings() -> None:
    testbed = Testbed.firefly_logs()
    params = ChainParams.coherent()
    params = replace(params, adc=replace(params.adc, quantise=False))
    t_s = sample_times_s(params.sampling, 1500 * params.sampling.epoch_period_s)
    truth = np.array([0.8, 1.1, 1.2])
    power = np.broadcast_to(received_power(testbed, truth), (t_s.size, testbed.n_leds))
    _, readings = demodulated_power(params, testbed, t_s, power, np.random.default_rng(3))
    predicted = reading_std_w(
        testbed, received_power(testbed, truth), ReadingNoise.from_chain(params, testbed)
    )
    np.testing.assert_allclose(readings.std(axis=0), predicted, rtol=0.1)


def test_paper_square_has_false_heights_that_are_exact_twins() -> None:
    amb = height_ambiguity(PAPER, 1.3)
    assert 0.3 < amb.fraction < 1.0  # in most places, not everywhere
    flagged = np.argwhere(amb.ambiguous)
    rng = np.random.default_rng(0)
    for iy, ix in flagged[rng.choice(len(flagged), 5, replace=False)]:
        truth = np.array([amb.x_m[ix], amb.y_m[iy], 1.3])
        h_false = amb.false_height_m[iy, ix]
        assert abs(h_false - 1.3) >= amb.settings.min_separation_m
        power = received_power(PAPER, truth)[None]
        cost, fix = indirect_h_costs(PAPER, power, np.array([h_false, 1.3]))
        twin = fix[0, 0]  # Indirect-H's fix at the false height
        assert cost[0, 0] < amb.settings.residual_tolerance_m**2 and cost[0, 1] < 1e-20
        # Another position, the same four powers: no estimator can tell them apart.
        assert np.linalg.norm(twin - truth) > 0.05
        np.testing.assert_allclose(received_power(PAPER, twin), power[0], rtol=1e-4)


def test_layout_off_a_circle_is_ambiguous_less_often() -> None:
    square = height_ambiguity(PAPER, 1.3)
    off = height_ambiguity(_asymmetric(PAPER), 1.3)
    assert off.fraction < 0.5 * square.fraction, (off.fraction, square.fraction)
    # Its false minima exist but misfit the distances by millimetres, not micrometres.
    assert np.nanmedian(off.false_residual_m) > 10 * np.nanmedian(square.false_residual_m)
    # With a tolerance at the ranging noise of a real flight they count again.
    loose = height_ambiguity(_asymmetric(PAPER), 1.3, AmbiguitySettings(residual_tolerance_m=0.02))
    assert loose.fraction > off.fraction


@pytest.mark.parametrize("height_m", [0.0, -0.5, 2.5, float("nan")])
def test_height_outside_the_room_is_one_line_input_error(height_m: float) -> None:
    for call in (crlb_map, height_ambiguity):
        with pytest.raises(InputError, match="height_m") as info:
            call(PAPER, height_m)
        assert "\n" not in str(info.value)


def test_bad_settings_are_input_errors() -> None:
    with pytest.raises(InputError, match="grid_step_m"):
        crlb_map(PAPER, 1.0, grid_step_m=0.0)
    with pytest.raises(InputError, match="every source is off"):
        ReadingNoise(shot=False, thermal=False)
    with pytest.raises(InputError, match="duty_cycle"):
        ReadingNoise(duty_cycle=1.0)
    with pytest.raises(InputError, match="factor"):
        AmbiguitySettings(factor=0.5)


def test_leds_above_the_floor_bound_heights_above_them() -> None:
    raised = replace(
        PAPER,
        leds=tuple(replace(led, position_m=(*led.position_m[:2], 0.5)) for led in PAPER.leds),
    )
    assert isinstance(raised.leds[0], Led)
    with pytest.raises(InputError, match="above the LEDs"):
        crlb_map(raised, 0.4)
    assert np.all(np.isfinite(crlb_map(raised, 1.2, grid_step_m=0.2).crlb_3d_m))


def test_a_reading_at_the_ceiling_gives_no_information() -> None:
    """An LED whose power at the receiver is past its ceiling reads only "at the rail": its
    part of the Fisher information, and only its part (rank one), is gone."""
    testbed = Testbed.firefly_logs()
    position = np.array([0.4, 1.0, 0.6])  # near LED 1
    power = received_power(testbed, position)
    unclipped = replace(testbed, noise=replace(testbed.noise, saturation_w=(1.0,) * 4))
    clipped = replace(testbed, noise=replace(testbed.noise, saturation_w=(0.5 * power[0], 1.0, 1.0, 1.0)))
    full, partial = fisher_information(unclipped, position), fisher_information(clipped, position)
    assert np.trace(partial) < np.trace(full)
    assert np.linalg.matrix_rank(full - partial, tol=1e-9 * np.abs(full).max()) == 1

"""The residual analysis: zero where the model is the light, and the signature of what is missing."""

from __future__ import annotations

import numpy as np

from firefly_vlp.analysis.residuals import binned_mean, power_heights, power_residuals
from firefly_vlp.flight import PaperRoute
from firefly_vlp.simulate.direct_readings import DirectReadings
from firefly_vlp.simulate.simulator import SimulationParams, simulate_flight
from firefly_vlp.testbed import Testbed

DIFFUSE_W = (3e-7, 2e-7, 4e-7, 1e-7)


def _noiseless(testbed: Testbed):  # type: ignore[no-untyped-def]
    params = SimulationParams(testbed=testbed, receiver=DirectReadings()).noiseless()
    return simulate_flight(params, PaperRoute(), np.random.default_rng(0), name="synthetic")


def test_residuals_vanish_where_the_model_is_the_light_and_show_a_missing_diffuse_term() -> None:
    plain = Testbed.paper()  # no noise floor: a noiseless reading is the model's exactly
    exact = power_residuals([_noiseless(plain)])
    assert len(exact.residual) > 100
    # (the truth is interpolated between its samples at the power epochs: 2e-3 at most)
    np.testing.assert_allclose(exact.residual, 0.0, atol=2e-3)
    # Lit with a diffuse term the model leaves out: log(P/E) gains log(1 + D/M), growing off axis.
    lit = _noiseless(plain.with_diffuse_powers(DIFFUSE_W))
    missed = power_residuals([lit.with_testbed(plain)])
    np.testing.assert_array_equal(missed.led, exact.led)
    d = np.asarray(DIFFUSE_W)[missed.led]
    np.testing.assert_allclose(missed.residual - exact.residual, np.log1p(d / exact.reading_w), rtol=1e-9)
    means, counts = binned_mean(missed.residual, missed.emission_deg, (0, 20, 40, 60))
    assert counts.min() > 0 and np.all(np.diff(means) > 0)


def test_power_heights_recover_the_true_height_where_the_model_is_the_light() -> None:
    from firefly_vlp.analysis.calibrate import truth_samples

    log = _noiseless(Testbed.paper())
    grid = np.arange(0.3, 2.2, 0.005)
    heights = power_heights(log, grid)
    np.testing.assert_allclose(heights, truth_samples(log, 0.5)[1][:, 2], atol=0.01)

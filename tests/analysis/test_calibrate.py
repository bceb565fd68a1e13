"""Calibration recovers the LEDs a flight was really lit by, and round-trips through TOML."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from firefly_vlp.analysis.calibrate import Calibration, fit_calibration
from firefly_vlp.analysis.calibration_file import read_calibration, write_calibration
from firefly_vlp.analysis.evaluate import LEAVE_ONE_OUT, calibrated_logs
from firefly_vlp.errors import InputError
from firefly_vlp.flight import PaperRoute
from firefly_vlp.simulate.direct_readings import DirectReadings
from firefly_vlp.simulate.simulator import SimulationParams, simulate_flight
from firefly_vlp.testbed import Testbed

TRUE = Calibration(gains=(0.7, 1.1, 0.8, 0.5), lambertian_orders=(9.0, 12.0, 7.0, 14.0))


def _flights(n: int) -> list:
    nominal = Testbed.paper()
    lit = TRUE.apply(nominal)
    rngs = np.random.default_rng(4).spawn(n)
    # The log says the nominal testbed; the light radiates as the calibrated one.
    params = SimulationParams(testbed=nominal, true_testbed=lit, receiver=DirectReadings())
    return [simulate_flight(params, PaperRoute(), rng, name=f"f{k}") for k, rng in enumerate(rngs)]


def test_fit_recovers_the_true_gains_and_orders() -> None:
    fitted = fit_calibration(_flights(2))
    np.testing.assert_allclose(fitted.gains, TRUE.gains, rtol=0.03)
    np.testing.assert_allclose(fitted.lambertian_orders, TRUE.lambertian_orders, atol=0.3)
    gains_only = fit_calibration(_flights(1), fit_order=False)
    np.testing.assert_array_equal(gains_only.lambertian_orders, 14.0)


def test_leave_one_out_never_uses_the_flight_it_scores() -> None:
    logs = _flights(3)
    scored = calibrated_logs(logs, LEAVE_ONE_OUT)
    for k, log in enumerate(scored):
        others = [other for j, other in enumerate(logs) if j != k]
        expected = fit_calibration(others).apply(logs[k].testbed)
        assert log.testbed == expected


def test_toml_round_trip_and_refusals(tmp_path: Path) -> None:
    path = write_calibration(TRUE, tmp_path / "cal.toml")
    assert read_calibration(path) == TRUE
    (tmp_path / "bad.toml").write_text(
        'format = "firefly-vlp calibration 1"\n[[led]]\ngain = -1\nlambertian_order = 3\n'
    )
    with pytest.raises(InputError, match="gains must be finite and positive"):
        read_calibration(tmp_path / "bad.toml")
    with pytest.raises(InputError, match="no such calibration file"):
        read_calibration(tmp_path / "missing.toml")
    with pytest.raises(InputError, match="is for 2 LEDs"):
        Calibration(gains=(1.0, 1.0), lambertian_orders=(1.0, 1.0)).apply(Testbed.paper())


# --- fit quality --------------------------------------------------------------------------------


def test_fit_quality_measures_the_readings_spread_and_standard_errors() -> None:
    logs = _flights(3)
    fitted = fit_calibration(logs, quality=True)
    assert len(fitted.fit) == 4
    # The flights' readings scatter about the model by exp(N(0, s²)): the fit's spread is s.
    s = DirectReadings().log_std
    for f in fitted.fit:
        assert f.se_method == "jackknife over 3 flights"
        assert f.readings > 100 and f.warning == ""
        assert abs(f.residual_log_spread - s) < 0.25 * s
        assert 0 < f.gain_rel_se < 0.05 and 0 < f.order_se < 1.0
    # The truth lies within a few standard errors of the fit (4 SE: 2 parameters x 4 LEDs).
    for g, m, f, g0, m0 in zip(
        fitted.gains, fitted.lambertian_orders, fitted.fit, TRUE.gains, TRUE.lambertian_orders, strict=True
    ):
        assert abs(np.log(g / g0)) < 4 * f.gain_rel_se + 0.01
        assert abs(m - m0) < 4 * f.order_se + 0.1
    # Without quality asked for, nothing is measured (leave-one-out fits stay as fast as before).
    assert fit_calibration(logs).fit == ()


def test_one_flight_gets_gauss_newton_errors_and_few_readings_a_warning() -> None:
    one = _flights(1)
    fitted = fit_calibration(one, quality=True)
    assert {f.se_method for f in fitted.fit} == {"Gauss-Newton"}
    assert all(np.isfinite(f.gain_rel_se) and np.isfinite(f.order_se) for f in fitted.fit)
    # Few readings (only the top of the flight counts): every LED is flagged, naming the cause.
    top = max(float(one[0].truth.values[:, 2].max()) - 0.05, 0.5) if one[0].truth is not None else 0.5
    sparse = fit_calibration(one, quality=True, min_true_height_m=top)
    for i, f in enumerate(sparse.fit):
        assert f.readings < 50
        assert f.warning.startswith(f"LED {i + 1} poorly determined") and "readings" in f.warning


def test_fit_quality_round_trips_through_toml(tmp_path: Path) -> None:
    fitted = fit_calibration(_flights(1), fit_diffuse=True, quality=True)  # every field finite
    path = write_calibration(fitted, tmp_path / "cal.toml")
    text = path.read_text()
    assert text.count("[[fit]]") == 4 and "gain_rel_se" in text
    assert read_calibration(path) == fitted
    gains_only = fit_calibration(_flights(1), fit_order=False, quality=True)
    back = read_calibration(write_calibration(gains_only, tmp_path / "gains.toml"))
    assert all(np.isnan(f.order_se) for f in back.fit)
    (tmp_path / "bad.toml").write_text(text.replace("se_method", "se_mood"))
    with pytest.raises(InputError, match="unknown key 'se_mood'"):
        read_calibration(tmp_path / "bad.toml")


# --- the diffuse term (channel eq. 1b) -------------------------------------------------------------


def test_fit_recovers_a_diffuse_term_and_the_lambertian_fit_mistakes_it_for_a_wider_pattern() -> None:
    nominal = Testbed.paper()
    sim = SimulationParams(testbed=TRUE.apply(nominal), receiver=DirectReadings())
    median_w = float(np.median(simulate_flight(sim, PaperRoute(), np.random.default_rng(9)).power.values))
    diffuse = (0.3 * median_w, 0.2 * median_w, 0.25 * median_w, 0.15 * median_w)  # as on the real logs
    true = Calibration(gains=TRUE.gains, lambertian_orders=TRUE.lambertian_orders, diffuse_w=diffuse)
    lit = true.apply(nominal)
    rngs = np.random.default_rng(5).spawn(2)
    params = SimulationParams(testbed=nominal, true_testbed=lit, receiver=DirectReadings())
    logs = [simulate_flight(params, PaperRoute(), rng, name=f"d{k}") for k, rng in enumerate(rngs)]
    fitted = fit_calibration(logs, fit_diffuse=True)
    np.testing.assert_allclose(fitted.diffuse_w, diffuse, rtol=0.15)
    np.testing.assert_allclose(fitted.gains, TRUE.gains, rtol=0.05)
    np.testing.assert_allclose(fitted.lambertian_orders, TRUE.lambertian_orders, atol=0.6)
    # Without it, the light off the walls reads as a broader pattern: every order comes out low.
    lambertian = fit_calibration(logs)
    assert lambertian.diffuse_w == ()  # not fitted: left as the testbed has them
    assert np.all(np.array(lambertian.lambertian_orders) < np.array(TRUE.lambertian_orders) - 1.0)


def test_a_calibration_with_diffuse_terms_round_trips_and_older_files_still_read(tmp_path: Path) -> None:
    with_diffuse = Calibration(
        gains=TRUE.gains, lambertian_orders=TRUE.lambertian_orders, diffuse_w=(1e-7,) * 4
    )
    assert read_calibration(write_calibration(with_diffuse, tmp_path / "d.toml")) == with_diffuse
    assert with_diffuse.apply(Testbed.paper()).diffuse_powers_w.tolist() == [1e-7] * 4
    older = read_calibration(write_calibration(TRUE, tmp_path / "plain.toml"))  # no diffuse_w keys
    assert older.diffuse_w == () and older.apply(Testbed.paper().with_diffuse_powers((2e-7,) * 4)) == (
        TRUE.apply(Testbed.paper()).with_diffuse_powers((2e-7,) * 4)
    )
    with pytest.raises(InputError, match="diffuse_w must be finite and >= 0"):
        Calibration(gains=TRUE.gains, lambertian_orders=TRUE.lambertian_orders, diffuse_w=(-1e-7,) * 4)


# --- the pattern's shoulder (channel led_pattern) ---------------------------------------------------


def test_fit_recovers_a_pattern_shoulder_and_round_trips_it(tmp_path: Path) -> None:
    shapes = (20.0, 12.0, 0.0, 25.0)  # the real flights' fits are 21-27 at orders 13.5-15
    true = Calibration(gains=TRUE.gains, lambertian_orders=(14.0, 12.0, 10.0, 14.0), pattern_shapes=shapes)
    nominal = Testbed.paper()
    params = SimulationParams(testbed=nominal, true_testbed=true.apply(nominal), receiver=DirectReadings())
    logs = [
        simulate_flight(params, PaperRoute(), rng, name=f"p{k}")
        for k, rng in enumerate(np.random.default_rng(6).spawn(2))
    ]
    fitted = fit_calibration(logs, fit_pattern=True)
    np.testing.assert_allclose(fitted.pattern_shapes, shapes, atol=3.0)
    np.testing.assert_allclose(fitted.gains, TRUE.gains, rtol=0.05)
    # The Lambertian alone takes the shoulder for a broader pattern: the shouldered LEDs' orders low.
    lambertian = fit_calibration(logs)
    assert lambertian.pattern_shapes == ()
    assert lambertian.lambertian_orders[0] < 14.0 - 2 and lambertian.lambertian_orders[3] < 14.0 - 2
    assert read_calibration(write_calibration(fitted, tmp_path / "p.toml")) == fitted
    assert fitted.apply(nominal).pattern_shapes.tolist() == list(fitted.pattern_shapes)
    with pytest.raises(InputError, match="one pattern_shape per LED, each finite and <= 2 x its order"):
        Calibration(gains=(1.0,) * 3, lambertian_orders=(1.0,) * 3, pattern_shapes=(3.0, 0.0, 0.0))


# --- several channel models' fits in one calibration ----------------------------------------------


def test_a_file_carries_each_models_fit_and_gives_each_method_its_own(tmp_path: Path) -> None:
    from firefly_vlp.analysis.testbeds import calibration_label

    logs = _flights(2)
    lambertian = fit_calibration(logs, quality=True)
    pattern = fit_calibration(logs, fit_pattern=True, fit_diffuse=True, quality=True)
    both = dataclasses.replace(lambertian, others=(pattern,))
    assert (both.model, pattern.model) == ("lambertian", "pattern-diffuse")
    assert both.for_model("pattern-diffuse") is pattern and both.for_model("lambertian") is both
    assert both.for_model("diffuse") is both  # a model it has no fit of: its main fit, as before
    path = write_calibration(both, tmp_path / "both.toml")
    back = read_calibration(path)
    assert back.others[0].gains == pattern.gains and back.others[0].fit == pattern.fit
    assert back.gains == lambertian.gains and back.flights == pattern.flights == back.others[0].flights
    scored = calibrated_logs(logs, back, "pattern-diffuse")
    assert scored[0].testbed == pattern.apply(logs[0].testbed)
    assert calibrated_logs(logs, back)[1].testbed == lambertian.apply(logs[1].testbed)
    assert calibration_label(back.for_model("pattern-diffuse")) == "file (pattern-diffuse) fitted on f0, f1"
    renamed = path.read_text().replace('name = "pattern-diffuse"', 'name = "pattern"')
    (tmp_path / "bad.toml").write_text(renamed)
    with pytest.raises(InputError, match=r"model 1: its \[\[model.led\]\] tables fit 'pattern-diffuse'"):
        read_calibration(tmp_path / "bad.toml")
    with pytest.raises(InputError, match="one fit per channel model"):
        dataclasses.replace(lambertian, others=(lambertian,))

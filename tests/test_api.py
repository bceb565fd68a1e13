"""What users of the Python API expect: configured localizers side by side, tables, equality, reprs."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from firefly_vlp.analysis.evaluate import evaluate
from firefly_vlp.errors import InputError
from firefly_vlp.flight import PaperRoute
from firefly_vlp.io import read_estimates, write_estimates
from firefly_vlp.localize import FusionParams, get_localizer
from firefly_vlp.log import FlightLog, Stream
from firefly_vlp.simulate.direct_readings import DirectReadings
from firefly_vlp.simulate.simulator import SimulationParams, simulate_flight
from firefly_vlp.testbed import Testbed


@pytest.fixture(scope="module")
def log() -> FlightLog:
    return simulate_flight(
        SimulationParams(testbed=Testbed.paper(), receiver=DirectReadings(log_std=0.1)),
        PaperRoute(),
        np.random.default_rng(3),
        name="synthetic",
    )


def test_get_localizer_takes_parameters_and_labels_them() -> None:
    default = get_localizer("firefly")
    level = get_localizer("firefly", tilt_correction=False)
    assert default.params.tilt_correction and not level.params.tilt_correction  # type: ignore[attr-defined]
    assert level.name == "firefly(tilt_correction=False)"
    assert get_localizer("firefly", label="level", tilt_correction=False).name == "level"
    assert get_localizer("pso", label="swarm").name == "swarm"
    with pytest.raises(InputError, match=r"has no parameter bogus; its parameters: .*tilt_correction"):
        get_localizer("firefly", bogus=1)
    with pytest.raises(InputError, match="unknown method 'nope'"):
        get_localizer("nope")
    with pytest.raises(InputError, match="label 'indirect-h' is another method's name"):
        get_localizer("firefly", label="indirect-h")
    # The whole parameter object, typed, instead of keyword settings.
    params = dataclasses.replace(default.params, tilt_correction=False)  # type: ignore[attr-defined]
    assert get_localizer("firefly", params=params) == dataclasses.replace(level, name="firefly(custom)")
    assert get_localizer("firefly", params=default.params).name == "firefly"  # the defaults: no label
    with pytest.raises(InputError, match="takes params of type FireflyParams, got FusionParams"):
        get_localizer("firefly", params=FusionParams())


def test_evaluate_scores_two_settings_of_one_method_side_by_side(log: FlightLog) -> None:
    tilted = get_localizer("firefly")
    level = get_localizer("firefly", label="firefly-level", tilt_correction=False)
    result = evaluate([log], [tilted, level, "indirect-h"])
    assert list(result.summary["method"]) == ["firefly", "firefly-level", "indirect-h"]
    means = result.summary.set_index("method")["mean_m"]
    assert means["firefly"] != means["firefly-level"]  # the setting took effect
    assert result.estimates["firefly"][0] == tilted.locate(log)
    with pytest.raises(InputError, match="two methods are labelled 'firefly'"):
        evaluate([log], ["firefly", tilted])


def test_evaluate_takes_one_method_name_or_any_iterable(log: FlightLog) -> None:
    assert list(evaluate([log], "firefly").summary["method"]) == ["firefly"]
    assert list(evaluate([log], get_localizer("pso")).summary["method"]) == ["pso"]
    names = (m for m in ["firefly", "indirect-h"])
    assert list(evaluate([log], names).summary["method"]) == ["firefly", "indirect-h"]
    with pytest.raises(InputError, match="not a method: 3"):
        evaluate([log], ["firefly", 3])  # type: ignore[list-item]


def test_equality_by_value_never_raises(log: FlightLog) -> None:
    same = simulate_flight(
        SimulationParams(testbed=Testbed.paper(), receiver=DirectReadings(log_std=0.1)),
        PaperRoute(),
        np.random.default_rng(3),
        name="synthetic",
    )
    assert same is not log and same.power.values is not log.power.values
    assert log == same and log.power == same.power
    power = log.power.values.copy()
    power[5, 1] = np.nan
    changed = dataclasses.replace(log, power=Stream(log.power.t_s, power))
    assert changed != log and changed == dataclasses.replace(changed)  # NaN equals NaN
    assert log.power != log.barometer and log != "t1"
    estimates = get_localizer("firefly").locate(log)
    assert estimates == get_localizer("firefly").locate(log)
    moved = dataclasses.replace(estimates, position_m=estimates.position_m + 1e-9)
    assert moved != estimates


def test_reprs_are_short(log: FlightLog) -> None:
    text = repr(log)
    assert len(text) < 200 and "synthetic" in text and "power" in text
    assert repr(log.barometer).startswith(f"Stream({len(log.barometer)}×1")
    estimates = get_localizer("firefly").locate(log)
    assert len(repr(estimates)) < 120 and "ok" in repr(estimates)


def test_estimates_table_is_the_estimates_file(log: FlightLog, tmp_path) -> None:
    estimates = get_localizer("firefly").locate(log)
    table = estimates.to_dataframe()
    path = write_estimates(estimates, tmp_path / "e.csv")
    assert list(table.columns) == ["t_s", "x_m", "y_m", "z_m", "status", "n_leds", "evals"]
    assert read_estimates(path) == estimates
    np.testing.assert_array_equal(table[["x_m", "y_m", "z_m"]].to_numpy(), estimates.position_m)


def test_log_table_holds_every_sample_in_time_order(log: FlightLog) -> None:
    table = log.to_dataframe()
    assert np.all(np.diff(table["t_s"].to_numpy()) > 0)
    for name, stream in log.streams.items():
        first = {"power": "pr_tx1_w", "acceleration": "ax_mps2", "attitude": "roll_rad"}.get(name)
        column = first or {"barometer": "altitude_m", "truth": "x_m"}[name]
        rows = table[column].notna().to_numpy()
        np.testing.assert_array_equal(table["t_s"].to_numpy()[rows], stream.t_s)
        np.testing.assert_array_equal(table[column].to_numpy()[rows], stream.values[:, 0])


def test_fusion_estimates_carry_their_standard_deviations(log: FlightLog, tmp_path) -> None:
    result = get_localizer("fusion").run(log)  # type: ignore[attr-defined]
    estimates = result.estimates
    fixed = np.all(np.isfinite(estimates.position_m), axis=1)
    assert estimates.sigma_m is not None and fixed.any()
    np.testing.assert_allclose(
        estimates.sigma_m[fixed] ** 2, np.diagonal(result.position_cov_m2[fixed], axis1=1, axis2=2)
    )
    assert np.all(estimates.sigma_m[fixed] > 0) and np.all(np.isnan(estimates.sigma_m[~fixed]))
    path = write_estimates(estimates, tmp_path / "fusion.csv")
    assert path.read_text().splitlines()[0].endswith(",evals,sx_m,sy_m,sz_m")
    assert read_estimates(path) == estimates
    assert get_localizer("firefly").locate(log).sigma_m is None  # a method without them says so

"""The default calibration is per method: each method is scored in the channel model its own
estimator assumes, each fold fitted once per model and never on the flight it scores."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from firefly_vlp.analysis import testbeds
from firefly_vlp.analysis.calibrate import fit_calibration
from firefly_vlp.analysis.evaluate import (
    LEAVE_ONE_OUT,
    LEAVE_ONE_OUT_LAMBERTIAN,
    LEAVE_ONE_OUT_PATTERN_DIFFUSE,
    calibration_mode,
    campaign_csv_texts,
    evaluate,
)
from firefly_vlp.channel_models import LAMBERTIAN, PATTERN_DIFFUSE, channel_model
from firefly_vlp.errors import InputError
from firefly_vlp.flight import PaperRoute
from firefly_vlp.localize import METHODS, Estimates, get_localizer
from firefly_vlp.log import FlightLog
from firefly_vlp.simulate.direct_readings import DirectReadings
from firefly_vlp.simulate.simulator import SimulationParams, simulate_flight
from firefly_vlp.testbed import Testbed

PAPERS = ("firefly", "indirect-h", "indirect-h-fast", "pso")


@dataclasses.dataclass(frozen=True)
class Own:
    """A user's own method: it says nothing of its channel model."""

    name: str = "own"

    def locate(self, log: FlightLog) -> Estimates:
        return get_localizer("firefly").locate(log)


def test_each_method_declares_its_model_and_a_users_own_is_lambertian() -> None:
    models = {name: channel_model(get_localizer(name)) for name in METHODS}
    assert models == {
        **dict.fromkeys(PAPERS, LAMBERTIAN),
        **dict.fromkeys(("fusion", "fusion-smoother"), PATTERN_DIFFUSE),
    }
    assert channel_model(get_localizer("fusion", baro_states_need_diffuse=False)) == PATTERN_DIFFUSE
    assert channel_model(Own()) == LAMBERTIAN
    with pytest.raises(InputError, match="channel_model 'cosine'"):
        channel_model(type("Odd", (Own,), {"channel_model": "cosine"})())


def test_each_fold_is_fitted_once_per_model_never_on_the_flight_it_scores(
    real_logs: dict[str, FlightLog], monkeypatch: pytest.MonkeyPatch
) -> None:
    logs = [real_logs[f] for f in ("t1", "t2", "t3")]
    calls: list[tuple[tuple[str, ...], tuple[str, ...]]] = []

    def recording(flights: list[FlightLog], **fits: bool) -> object:
        calls.append((tuple(log.name for log in flights), tuple(sorted(fits))))
        return fit_calibration(flights, **fits)

    monkeypatch.setattr(testbeds, "fit_calibration", recording)
    localizers = [get_localizer(name) for name in METHODS]
    scored, labels = testbeds.scored_logs(logs, LEAVE_ONE_OUT, localizers)
    # Two models, three folds: six fits for six methods (fusion's choice of model included), each
    # on the two flights it does not score.
    assert len(calls) == 6 and len(set(calls)) == 6
    for flights, _ in calls:
        assert len(flights) == 2
    for name in METHODS:
        model = channel_model(get_localizer(name))
        assert labels[name] == [f"loo-{model}"] * 3
        assert scored[name] is scored["firefly" if model == LAMBERTIAN else "fusion"]  # one fit shared
        for k, log in enumerate(scored[name]):
            others = [other for j, other in enumerate(logs) if j != k]
            expected = fit_calibration(others, **testbeds.MODEL_FITS[model]).apply(logs[k].testbed)
            assert log.testbed == expected and log.name == logs[k].name
    assert any(tb.testbed.pattern_shapes.any() for tb in scored["fusion"])
    assert not any(
        tb.testbed.pattern_shapes.any() or tb.testbed.diffuse_powers_w.any() for tb in scored["pso"]
    )


def test_per_method_estimates_are_each_models_own_and_the_files_say_which(
    real_logs: dict[str, FlightLog],
) -> None:
    logs = [real_logs[f] for f in ("t2", "t4", "t6")]
    both = evaluate(logs, ["firefly", "fusion"], calibration=LEAVE_ONE_OUT)
    lambertian = evaluate(logs, ["firefly"], calibration=LEAVE_ONE_OUT_LAMBERTIAN)
    pattern = evaluate(logs, ["fusion"], calibration=LEAVE_ONE_OUT_PATTERN_DIFFUSE)
    for method, alone in (("firefly", lambertian), ("fusion", pattern)):
        for mine, theirs in zip(both.estimates[method], alone.estimates[method], strict=True):
            np.testing.assert_array_equal(mine.position_m, theirs.position_m)
            np.testing.assert_array_equal(mine.status, theirs.status)
    assert both.logs == tuple(logs)  # as given; each method's own testbeds apart
    assert [g[0] for g in both.testbed_groups()] == [["firefly"], ["fusion"]]
    texts = campaign_csv_texts(both)
    for name in ("summary.csv", "flights.csv"):
        rows = [line.split(",") for line in texts[name].splitlines()]
        column = rows[0].index("calibration")
        cells = {(r[rows[0].index("method")], r[column]) for r in rows[1:]}
        assert cells == {("firefly", "loo-lambertian"), ("fusion", "loo-pattern-diffuse")}
    phrase = calibration_mode(LEAVE_ONE_OUT, [get_localizer("firefly"), get_localizer("fusion")])
    assert "firefly: Lambertian (gains and orders)" in phrase
    assert "fusion: pattern + diffuse" in phrase


def test_the_report_draws_the_power_in_each_methods_testbed() -> None:
    from firefly_vlp.report.figures import campaign_figures

    lit = Testbed.paper().with_diffuse_powers((0.3e-6,) * 4)  # a room that reflects: fusion's model wins
    params = SimulationParams(testbed=Testbed.paper(), true_testbed=lit, receiver=DirectReadings())
    rngs = np.random.default_rng(3).spawn(2)
    logs = [simulate_flight(params, PaperRoute(), rng, name=f"f{k}") for k, rng in enumerate(rngs)]
    result = evaluate(logs, ["firefly", "fusion"], calibration=LEAVE_ONE_OUT)
    figures = campaign_figures(result.logs, result.estimates, result)
    power = {f.name: f for f in figures if "_power" in f.name}
    assert set(power) == {
        f"{k + 1:02d}-f{k}_power_{label}"
        for k in range(2)
        for label in ("loo-lambertian", "loo-pattern-diffuse")
    }
    assert "by fusion (loo-pattern-diffuse)" in power["01-f0_power_loo-pattern-diffuse"].caption
    one = evaluate(logs, ["firefly"], calibration=LEAVE_ONE_OUT)
    assert [f.name for f in campaign_figures(one.logs, one.estimates, one) if "_power" in f.name] == [
        "01-f0_power",
        "02-f1_power",
    ]


def test_a_fold_keeps_the_richer_model_only_where_its_own_training_flights_ask_for_it() -> None:
    nominal = Testbed.paper()
    gains = (0.7, 1.1, 0.8, 0.5)
    leds = tuple(dataclasses.replace(led, gain=g) for led, g in zip(nominal.leds, gains, strict=True))
    lit = dataclasses.replace(nominal, leds=leds)
    params = SimulationParams(testbed=nominal, true_testbed=lit, receiver=DirectReadings())
    rngs = np.random.default_rng(8).spawn(3)
    logs = [simulate_flight(params, PaperRoute(), rng, name=f"f{k}") for k, rng in enumerate(rngs)]
    # LEDs Lambertian as read: a pattern shoulder and diffuse term explain nothing more.
    assert testbeds.fold_models(logs, PATTERN_DIFFUSE) == [LAMBERTIAN] * 3
    scored, _ = testbeds.scored_logs(logs, LEAVE_ONE_OUT, [get_localizer("firefly"), get_localizer("fusion")])
    assert scored["fusion"] is scored["firefly"]  # the same fits: the same flights
    # The same light with a diffuse term on flights 1 and 2: fold 0 trains on them and keeps it.
    assert logs[0].power is not None
    bright = [
        dataclasses.replace(log, power=dataclasses.replace(log.power, values=log.power.values + 0.3e-6))
        for log in logs
    ]
    mixed = [logs[0], *bright[1:]]
    assert testbeds.fold_models(mixed, PATTERN_DIFFUSE)[0] == PATTERN_DIFFUSE
    # Fold 0's choice and fit never see flight 0: changing it changes neither.
    scored, labels = testbeds.scored_logs(mixed, LEAVE_ONE_OUT, [get_localizer("fusion")])
    again, labels_again = testbeds.scored_logs(
        [bright[0], *bright[1:]], LEAVE_ONE_OUT, [get_localizer("fusion")]
    )
    assert again["fusion"][0].testbed == scored["fusion"][0].testbed
    assert labels_again["fusion"][0] == labels["fusion"][0] == "loo-pattern-diffuse"


def test_a_methods_flights_calibrations_in_one_phrase() -> None:
    assert testbeds.summary_label(["loo-lambertian"] * 3) == "loo-lambertian"
    mixed = ["loo-pattern-diffuse", "loo-lambertian", "loo-pattern-diffuse"]
    assert testbeds.summary_label(mixed) == "loo-pattern-diffuse on 2 flights, loo-lambertian on 1 flight"

"""The consistency figures: NEES over time and each flight's average, for the methods with σ."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from matplotlib.figure import Figure

from firefly_vlp.analysis.consistency import Consistency, consistency, nees_band
from firefly_vlp.analysis.evaluate import CampaignResult, evaluate
from firefly_vlp.flight import PaperRoute
from firefly_vlp.localize import Estimates
from firefly_vlp.log import FlightLog
from firefly_vlp.report.figures import campaign_figures
from firefly_vlp.report.plots_consistency import plot_mean_nees, plot_nees_vs_time
from firefly_vlp.report.plots_style import takeoff_time_s
from firefly_vlp.simulate.direct_readings import DirectReadings
from firefly_vlp.simulate.simulator import SimulationParams, simulate_flight
from firefly_vlp.testbed import Testbed

#: The paper's testbed read by the direct-readings receiver (no receiver chain).
PAPER_DIRECT = SimulationParams(testbed=Testbed.paper(), receiver=DirectReadings())


@pytest.fixture(scope="module")
def flights() -> list[FlightLog]:
    rng = np.random.default_rng(3)
    return [simulate_flight(PAPER_DIRECT, PaperRoute(), rng, name=f"synthetic-{k}") for k in (1, 2)]


@pytest.fixture(scope="module")
def campaign(flights: list[FlightLog]) -> tuple[dict[str, list[Estimates]], CampaignResult]:
    result = evaluate(flights, ["fusion", "firefly"])
    return {m: list(result.estimates[m]) for m in ("fusion", "firefly")}, result


def test_nees_over_time_draws_each_epochs_nees_and_the_average(
    flights: list[FlightLog], campaign: tuple[dict[str, list[Estimates]], CampaignResult]
) -> None:
    estimates, _ = campaign
    c = consistency(estimates["fusion"][0], flights[0])
    assert c is not None and len(c.nees) > 100
    ax = plot_nees_vs_time(Figure().add_subplot(), flights[0], {"fusion": c})
    (line,) = [ln for ln in ax.get_lines() if str(ln.get_label()).startswith("fusion")]
    y, x = np.asarray(line.get_ydata(), float), np.asarray(line.get_xdata(), float)
    np.testing.assert_array_equal(y[np.isfinite(y)], c.nees)
    np.testing.assert_allclose(x[np.isfinite(x)], c.t_s - takeoff_time_s(flights[0]))
    assert line.get_label() == f"fusion (average {c.mean:.3g})"
    assert ax.get_yscale() == "log"
    (band,) = ax.patches
    low, high = nees_band()
    ys = band.get_transform().transform(band.get_path().vertices)[:, 1]
    expected = ax.transData.transform([[0.0, low], [0.0, high]])[:, 1]
    np.testing.assert_allclose([ys.min(), ys.max()], expected, rtol=1e-9)


def test_average_per_flight_is_each_flights_mean_nees() -> None:
    per_flight = [
        Consistency(np.array([1.0, 2.0]), np.array([2.0, 4.0])),
        Consistency(np.zeros(0), np.zeros(0)),
    ]
    ax = plot_mean_nees(Figure().add_subplot(), ["a", "b"], {"fusion": per_flight})
    (line,) = [ln for ln in ax.get_lines() if ln.get_label() == "fusion"]
    np.testing.assert_array_equal(line.get_ydata(), [3.0, np.nan])


def test_a_report_shows_consistency_only_for_methods_with_sigma(
    flights: list[FlightLog], campaign: tuple[dict[str, list[Estimates]], CampaignResult]
) -> None:
    estimates, result = campaign
    names = [f.name for f in campaign_figures(flights, estimates, result)]
    assert "consistency" in names
    assert [n for n in names if n.endswith("_nees")] == ["01-synthetic-1_nees", "02-synthetic-2_nees"]
    without = campaign_figures(flights, {"firefly": estimates["firefly"]}, result)
    assert not [f.name for f in without if "nees" in f.name or f.name == "consistency"]

"""The plot functions (firefly_vlp.report.plots_*): each draws what its data say on the ax it is given.

Figures are plain ``matplotlib.figure.Figure`` objects (no pyplot, no backend state); the
checks read the drawn artists back (bar heights, line data, LED markers) and compare them with
the numbers they came from.  One test runs in a fresh interpreter without matplotlib and
checks that the core, the bounds and even the plots module still import.
"""

from __future__ import annotations

import subprocess
import sys
from dataclasses import replace
from typing import Any

import numpy as np
import pytest

pytest.importorskip("matplotlib", reason="the plots need the plot extra (matplotlib)")

from matplotlib.figure import Figure

from firefly_vlp.analysis.ambiguity import height_ambiguity
from firefly_vlp.analysis.crlb import crlb_map
from firefly_vlp.analysis.evaluate import Errors, evaluate, score
from firefly_vlp.errors import InputError
from firefly_vlp.flight import PaperRoute
from firefly_vlp.localize import Estimates, get_localizer
from firefly_vlp.log import FlightLog, Stream
from firefly_vlp.report import plots_bounds, plots_campaign, plots_flight, plots_style
from firefly_vlp.simulate.direct_readings import DirectReadings
from firefly_vlp.simulate.simulator import SimulationParams, simulate_flight
from firefly_vlp.testbed import Testbed

#: The paper's testbed read by the direct-readings receiver (no receiver chain).
PAPER_DIRECT = SimulationParams(testbed=Testbed.paper(), receiver=DirectReadings())


METHODS = ("firefly", "indirect-h-fast")


@pytest.fixture(scope="module")
def flights() -> list[FlightLog]:
    rng = np.random.default_rng(0)
    return [simulate_flight(PAPER_DIRECT, PaperRoute(), rng, name=f"synthetic-{k}") for k in (1, 2)]


@pytest.fixture(scope="module")
def estimates(flights: list[FlightLog]) -> dict[str, list[Estimates]]:
    return {m: [get_localizer(m).locate(log) for log in flights] for m in METHODS}


@pytest.fixture(scope="module")
def errors(flights: list[FlightLog], estimates: dict[str, list[Estimates]]) -> dict[str, list[Errors]]:
    return {m: [score(e, log) for e, log in zip(ests, flights, strict=True)] for m, ests in estimates.items()}


def _axes(projection: str | None = None) -> Any:
    return Figure().add_subplot(projection=projection)


def test_mean_error_bars_are_the_campaign_tables_means_in_cm(flights: list[FlightLog]) -> None:
    result = evaluate(flights, METHODS)
    ax = _axes()
    assert plots_campaign.plot_mean_error_bars(ax, result.flights) is ax
    bars = ax.patches
    assert len(bars) == len(METHODS) * len(flights)
    expected = [100 * result.flights.set_index(["method", "flight"]).loc[(m, log.name), "mean_m"]
                for m in METHODS for log in flights]  # fmt: skip
    np.testing.assert_allclose([b.get_height() for b in bars], expected)
    assert [t.get_text() for t in ax.get_xticklabels()] == [log.name for log in flights]
    with pytest.raises(InputError, match="no column 'p90_m'"):
        plots_campaign.plot_mean_error_bars(_axes(), result.flights, statistic="p90_m")


def test_height_plot_draws_truth_and_each_method(
    flights: list[FlightLog], estimates: dict[str, list[Estimates]]
) -> None:
    log = flights[0]
    ax = _axes()
    assert plots_flight.plot_height(ax, log, {m: e[0] for m, e in estimates.items()}) is ax
    lines = {line.get_label(): line for line in ax.get_lines()}
    assert log.truth is not None
    np.testing.assert_array_equal(lines["ground truth"].get_ydata(), log.truth.values[:, 2])
    for m in METHODS:
        np.testing.assert_array_equal(lines[m].get_ydata(), estimates[m][0].position_m[:, 2])
    np.testing.assert_allclose(lines["scoring gate"].get_ydata(), 0.25)


def test_attitude_plot_is_roll_and_pitch_in_degrees(flights: list[FlightLog]) -> None:
    log = flights[0]
    ax = plots_flight.plot_attitude(_axes(), log)
    lines = {line.get_label(): line for line in ax.get_lines()}
    np.testing.assert_allclose(lines["roll"].get_ydata(), np.degrees(log.attitude.values[:, 0]))
    np.testing.assert_allclose(lines["pitch"].get_ydata(), np.degrees(log.attitude.values[:, 1]))


def test_trajectory_and_top_view_show_the_paths_and_the_leds(
    flights: list[FlightLog], estimates: dict[str, list[Estimates]]
) -> None:
    log = flights[0]
    chosen = {"firefly": estimates["firefly"][0]}
    ax3 = _axes("3d")
    assert plots_flight.plot_trajectory_3d(ax3, log, chosen) is ax3
    labels = [line.get_label() for line in ax3.get_lines()]
    assert labels == ["ground truth", "firefly"]
    top = _axes()
    assert plots_flight.plot_top_view(top, log, chosen) is top
    xy = {line.get_label(): line.get_xydata() for line in top.get_lines()}
    np.testing.assert_allclose(xy["firefly"], chosen["firefly"].position_m[:, :2])
    led_markers = next(c for c in top.collections if c.get_label() == "LEDs")
    np.testing.assert_allclose(led_markers.get_offsets(), log.testbed.led_positions_m[:, :2])


def test_error_cdf_is_the_empirical_distribution_pooled_over_flights(errors: dict[str, list[Errors]]) -> None:
    ax = _axes()
    assert plots_campaign.plot_error_cdf(ax, errors) is ax
    for line in ax.get_lines():
        pooled = np.sort(100 * np.concatenate([e.error_m for e in errors[line.get_label()]]))
        np.testing.assert_allclose(line.get_xdata(), pooled)
        y = np.asarray(line.get_ydata())
        assert y[-1] == 1.0 and np.all(np.diff(y) > 0)


def test_tilt_is_the_body_axis_angle_from_vertical() -> None:
    att = np.radians([[30.0, 0.0, 80.0], [0.0, -20.0, 0.0], [45.0, 45.0, 0.0], [0.0, 0.0, 0.0]])
    np.testing.assert_allclose(plots_style.tilt_deg(att), [30.0, 20.0, 60.0, 0.0], atol=1e-12)


def test_error_vs_tilt_plots_each_scored_epoch(
    flights: list[FlightLog], errors: dict[str, list[Errors]]
) -> None:
    ax = _axes()
    assert plots_campaign.plot_error_vs_tilt(ax, flights, errors) is ax
    points = ax.collections[0].get_offsets()
    pairs = [
        plots_campaign.errors_with_tilt(log, e) for log, e in zip(flights, errors["firefly"], strict=True)
    ]
    tilt, err = [p[0] for p in pairs], [p[1] for p in pairs]
    np.testing.assert_allclose(points[:, 0], np.concatenate(tilt))
    np.testing.assert_allclose(points[:, 1], 100 * np.concatenate(err))
    with pytest.raises(InputError, match="2 error sets for 1 flights"):
        plots_campaign.plot_error_vs_tilt(_axes(), flights[:1], errors)


def test_bound_maps_mark_the_leds_and_colour_the_grid() -> None:
    testbed = Testbed.paper()
    crlb = crlb_map(testbed, 1.3, grid_step_m=0.1)
    ax = _axes()
    assert plots_bounds.plot_crlb_map(ax, crlb) is ax
    mesh = ax.collections[0]
    np.testing.assert_allclose(
        np.asarray(mesh.get_array()).reshape(crlb.crlb_3d_m.shape), 1e3 * crlb.crlb_3d_m
    )
    leds = next(c for c in ax.collections if c.get_label() == "LEDs")
    np.testing.assert_allclose(leds.get_offsets(), testbed.led_positions_m[:, :2])
    amb = height_ambiguity(testbed, 1.3, grid_step_m=0.2)
    ax = _axes()
    assert plots_bounds.plot_height_ambiguity(ax, amb) is ax
    assert f"{100 * amb.fraction:.0f} %" in ax.get_title()


def test_each_method_has_one_style_whatever_the_figure_or_order() -> None:
    from firefly_vlp.localize import METHODS as REGISTERED

    styles = {m: plots_style.method_style(m) for m in REGISTERED}
    assert len({(s["color"], s["marker"]) for s in styles.values()}) == len(styles)  # distinct
    assert len({s["color"] for s in styles.values()}) == len(styles)
    # The order a figure lists its methods in does not move the colours.
    assert plots_style.method_colors(["fusion", "firefly"]) == {
        "fusion": styles["fusion"]["color"],
        "firefly": styles["firefly"]["color"],
    }
    assert plots_style.method_style("my-labelled-firefly") == plots_style.method_style("my-labelled-firefly")


def _drawn_styles(ax: Any) -> dict[str, tuple[str, str]]:
    from matplotlib.colors import to_hex

    return {
        str(line.get_label()): (to_hex(line.get_color()), str(line.get_marker()))
        for line in ax.get_lines()
        if not str(line.get_label()).startswith("_")
    }


def test_every_figure_draws_a_method_in_its_own_colour_and_marker(
    flights: list[FlightLog], estimates: dict[str, list[Estimates]], errors: dict[str, list[Errors]]
) -> None:
    by_method = {m: e[0] for m, e in estimates.items()}
    axes = [
        plots_flight.plot_height(_axes(), flights[0], by_method),
        plots_flight.plot_top_view(_axes(), flights[0], by_method),
        plots_campaign.plot_error_cdf(_axes(), errors),
        plots_flight.plot_error_vs_time(_axes(), flights[0], by_method, component="horizontal"),
    ]
    for ax in axes:
        drawn = _drawn_styles(ax)
        for m in METHODS:
            style = plots_style.method_style(m)
            assert drawn[m] == (style["color"], style["marker"])


def test_no_line_bridges_epochs_without_a_fix(
    flights: list[FlightLog], estimates: dict[str, list[Estimates]]
) -> None:
    log, est = flights[0], estimates["firefly"][0]
    status = est.status.copy()
    status[40:60] = "held"
    status[:5] = "none"
    held = Estimates(
        t_s=est.t_s, position_m=est.position_m, evals=est.evals, n_leds=est.n_leds, status=status
    )
    for ax in (
        plots_flight.plot_height(_axes(), log, {"firefly": held}),
        plots_flight.plot_top_view(_axes(), log, {"firefly": held}),
    ):
        line = next(line for line in ax.get_lines() if line.get_label() == "firefly")
        y = np.asarray(line.get_ydata(), dtype=float)
        assert np.all(np.isnan(y[40:60])) and np.all(np.isnan(y[:5]))
        assert np.all(np.isfinite(y[5:40])) and np.all(np.isfinite(y[60:]))
    # A gap in time is a gap in the line too.
    t, v = plots_style.broken(np.array([0.0, 0.1, 0.2, 0.3, 2.0, 2.1]), np.arange(6.0))
    assert np.isnan(t[4]) and np.isnan(v[4]) and len(t) == 7
    # A dropped packet or two is not an outage.
    t, _ = plots_style.broken(np.array([0.0, 0.1, 0.2, 0.5, 0.6, 0.7]), np.arange(6.0))
    assert np.all(np.isfinite(t))


def test_time_axes_are_seconds_since_take_off(flights: list[FlightLog]) -> None:
    log = flights[0]
    assert log.truth is not None
    t0 = plots_style.takeoff_time_s(log)
    z = log.truth.values[:, 2]
    first = int(np.flatnonzero(z > z[0] + plots_style.TAKEOFF_RISE_M)[0])
    assert t0 == log.truth.t_s[first]
    ax = plots_flight.plot_attitude(_axes(), log)
    roll = next(line for line in ax.get_lines() if line.get_label() == "roll")
    np.testing.assert_allclose(roll.get_xdata(), log.attitude.t_s - t0)
    assert ax.get_xlabel() == "time since take-off (s)"


def test_a_flip_is_clipped_and_annotated(flights: list[FlightLog]) -> None:
    log = flights[0]
    att = log.attitude.values.copy()
    att[-20:, 0] = np.radians(178.0)  # a landing flip, as real flight t6 ends
    flipped = replace(log, attitude=Stream(log.attitude.t_s, att))
    ax = plots_flight.plot_attitude(_axes(), flipped)
    assert ax.get_ylim() == (-plots_style.ATTITUDE_LIMIT_DEG, plots_style.ATTITUDE_LIMIT_DEG)
    note = " ".join(t.get_text() for t in ax.texts)
    assert "roll off scale" in note and "178°" in note
    # A calm flight keeps its own scale and says nothing.
    calm = plots_flight.plot_attitude(_axes(), log)
    assert len(calm.texts) == 0 and max(abs(v) for v in calm.get_ylim()) < plots_style.ATTITUDE_LIMIT_DEG


def test_mean_error_bars_carry_the_flights_spread(flights: list[FlightLog]) -> None:
    result = evaluate(flights, METHODS)
    ax = plots_campaign.plot_mean_error_bars(_axes(), result.flights)
    whiskers = [c for c in ax.collections if c.get_segments()]
    assert len(whiskers) == len(METHODS)
    table = result.flights.set_index(["method", "flight"])
    for method, collection in zip(METHODS, whiskers, strict=True):
        tops = [seg[:, 1].max() for seg in collection.get_segments()]
        expected = [100 * (table.loc[(method, log.name), "mean_m"] + table.loc[(method, log.name), "std_m"])
                    for log in flights]  # fmt: skip
        np.testing.assert_allclose(tops, expected)


def test_error_against_time_splits_horizontal_and_vertical(
    flights: list[FlightLog], estimates: dict[str, list[Estimates]]
) -> None:
    log, est = flights[0], estimates["firefly"][0]
    e = score(est, log)
    truth = log.truth.interpolate(e.t_s) if log.truth is not None else None
    assert truth is not None
    keep = np.isin(est.t_s, e.t_s)
    diff = est.position_m[keep] - truth
    h = plots_flight.plot_error_vs_time(_axes(), log, {"firefly": est}, component="horizontal").get_lines()[0]
    v = plots_flight.plot_error_vs_time(_axes(), log, {"firefly": est}, component="vertical").get_lines()[0]
    hy, vy = (np.asarray(line.get_ydata(), dtype=float) for line in (h, v))
    np.testing.assert_allclose(hy[np.isfinite(hy)], 100 * np.hypot(diff[:, 0], diff[:, 1]), atol=1e-9)
    np.testing.assert_allclose(vy[np.isfinite(vy)], 100 * diff[:, 2], atol=1e-9)
    with pytest.raises(InputError, match="component"):
        plots_flight.plot_error_vs_time(_axes(), log, {"firefly": est}, component="3d")


def test_power_panel_draws_the_forward_model_at_the_true_pose(flights: list[FlightLog]) -> None:
    from firefly_vlp.analysis.calibrate import model_readings

    log = flights[0]
    assert log.truth is not None
    ax = plots_flight.plot_power_vs_model(_axes(), log)
    t = log.power.t_s
    inside = (t >= log.truth.t_s[0]) & (t <= log.truth.t_s[-1])
    expected = model_readings(log.testbed, log.truth.interpolate(t), log.attitude.interpolate(t))[inside]
    models = [line for line in ax.get_lines() if str(line.get_label()).startswith("_")]
    assert len(models) == log.testbed.n_leds
    for i, line in enumerate(models):
        y = np.asarray(line.get_ydata(), dtype=float)
        np.testing.assert_allclose(y[np.isfinite(y)], 1e6 * expected[:, i])
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels[0].startswith("LED 1 (60 Hz), spread") and "model at the true pose" in labels


def test_legends_sit_outside_the_data(
    flights: list[FlightLog], estimates: dict[str, list[Estimates]]
) -> None:
    from firefly_vlp.report.figures import new_figure

    fig = new_figure(8.0, 4.0)
    ax = plots_flight.plot_height(fig.add_subplot(), flights[0], {m: e[0] for m, e in estimates.items()})
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]
    legend_box = ax.get_legend().get_window_extent(renderer)
    assert legend_box.x0 >= ax.get_window_extent(renderer).x1
    assert legend_box.x1 <= fig.bbox.x1 + 1  # and inside the figure


def test_bound_map_legends_explain_clipped_disks_and_grey_cells() -> None:
    from firefly_vlp.analysis.floor_grid import clipped_cells
    from firefly_vlp.simulate.scenario import load_scenario

    testbed = load_scenario("paper").params.testbed
    crlb = crlb_map(testbed, 1.3, grid_step_m=0.1)
    clipped = clipped_cells(testbed, crlb.x_m, crlb.y_m, 1.3)
    assert clipped.any() and not clipped.all()
    ax = plots_bounds.plot_crlb_map(_axes(), crlb, clipped=clipped)
    text = " ".join(t.get_text() for legend in ax.figure.legends for t in legend.get_texts())
    assert "clipped" in text and "no" in text and "information" in text
    amb = height_ambiguity(testbed, 1.3, grid_step_m=0.2)
    ax = plots_bounds.plot_height_ambiguity(_axes(), amb)
    text = " ".join(t.get_text() for legend in ax.figure.legends for t in legend.get_texts())
    assert "grey: no false height" in text


def test_core_bounds_and_plots_import_without_matplotlib() -> None:
    code = (
        "import sys; sys.modules['matplotlib'] = None\n"  # any import of matplotlib now fails
        "import firefly_vlp, firefly_vlp.analysis.crlb, firefly_vlp.analysis.ambiguity\n"
        "import firefly_vlp.report.plots_flight, firefly_vlp.report.write, firefly_vlp.report.figures\n"
        "from firefly_vlp.errors import InputError\n"
        "try:\n"
        "    firefly_vlp.report.figures.require_matplotlib()\n"
        "except InputError as exc:\n"
        "    print(exc)\n"
    )
    run = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=False
    )
    assert run.returncode == 0, run.stderr
    assert "firefly-vlp[plot]" in run.stdout

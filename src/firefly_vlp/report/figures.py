"""A report's figures: each campaign or bounds figure drawn on its own ``matplotlib.figure.Figure``
(Agg canvas, no pyplot, no global backend switch, nothing shown) and rendered to PNG and SVG bytes
that depend only on the inputs (no time stamps; SVG ids salted with a constant).  matplotlib is
imported only when a report is made.  The drawing is :mod:`~firefly_vlp.report.plots_flight`,
:mod:`~firefly_vlp.report.plots_campaign` and :mod:`~firefly_vlp.report.plots_bounds`.
"""

from __future__ import annotations

import io
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from firefly_vlp.analysis.ambiguity import HeightAmbiguity
from firefly_vlp.analysis.consistency import Consistency, consistency
from firefly_vlp.analysis.crlb import CrlbMap
from firefly_vlp.analysis.evaluate import (
    CampaignResult,
    Errors,
    score,
)
from firefly_vlp.errors import InputError
from firefly_vlp.localize import Estimates
from firefly_vlp.log import FlightLog
from firefly_vlp.report.plots_bounds import plot_crlb_map, plot_height_ambiguity
from firefly_vlp.report.plots_campaign import plot_error_cdf, plot_error_vs_tilt, plot_mean_error_bars
from firefly_vlp.report.plots_consistency import plot_mean_nees, plot_nees_vs_time
from firefly_vlp.report.plots_flight import (
    plot_attitude,
    plot_error_vs_time,
    plot_height,
    plot_power_vs_model,
    plot_top_view,
    plot_trajectory_3d,
)

if TYPE_CHECKING:
    from matplotlib.figure import Figure


#: PNG resolution (dots per inch) of the figures.
PNG_DPI = 110

_SVG_SALT = "firefly-vlp"


@dataclass(frozen=True)
class ReportFigure:
    """One figure of a report: file stem ``name``, a caption, the index of the flight it shows
    in the report's ``logs`` (None for a figure of all flights), and the figure."""

    name: str
    caption: str
    flight_index: int | None
    figure: Figure


def require_matplotlib() -> tuple[type[Figure], Any, Callable[..., Any]]:
    """Figure, the Agg canvas class and rc_context, or an InputError naming the extra to install."""
    try:
        from matplotlib import rc_context
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError:
        raise InputError(
            "reports need matplotlib, which is not installed: pip install matplotlib "
            "(or pip install 'firefly-vlp[plot]')"
        ) from None
    return Figure, FigureCanvasAgg, rc_context


def new_figure(width_in: float, height_in: float) -> Figure:
    figure_type, canvas_type, _ = require_matplotlib()
    fig = figure_type(figsize=(width_in, height_in), layout="constrained")
    canvas_type(fig)  # the Agg canvas: PNGs without any pyplot or GUI backend
    return fig


def slug(text: str) -> str:
    """``text`` made safe as a file name and an HTML id: letters, digits, ``-``, ``_``, ``.``."""
    cleaned = re.sub(r"[^A-Za-z0-9_.-]+", "-", text).strip("-.")
    return cleaned or "flight"


def check_inputs(
    logs: Sequence[FlightLog],
    estimates_by_method: Mapping[str, Sequence[Estimates]],
    settings: Mapping[str, str],
) -> None:
    if not logs:
        raise InputError("report: no flights")
    if not estimates_by_method:
        raise InputError("report: no methods")
    for method, estimates in estimates_by_method.items():
        if len(estimates) != len(logs):
            raise InputError(
                f"report: method {method} has {len(estimates)} estimate sets for {len(logs)} flights"
            )
        for log, est in zip(logs, estimates, strict=True):
            if not isinstance(est, Estimates):
                raise InputError(f"report: method {method}, flight {log.name}: not an Estimates")
    check_settings(settings)


def check_settings(settings: Mapping[str, str]) -> None:
    if not isinstance(settings, Mapping):
        raise InputError(f"report settings must be a mapping of str to str, got {type(settings).__name__}")
    for key, value in settings.items():
        if not isinstance(key, str) or not isinstance(value, str):
            raise InputError(f"report settings must map str to str, got {key!r}: {value!r}")


def campaign_figures(
    logs: Sequence[FlightLog],
    estimates_by_method: Mapping[str, Sequence[Estimates]],
    result: CampaignResult,
    *,
    trajectory_methods: Sequence[str] | None = None,
    per_flight: bool = True,
) -> list[ReportFigure]:
    """The report's figures, in page order (see the module docstring); nothing is written.

    ``estimates_by_method[m][k]`` are method m's estimates on ``logs[k]``;
    ``trajectory_methods`` picks the methods drawn in the trajectory figures (default: all);
    ``per_flight=False`` leaves out each flight's own figures (the all-flight ones only:
    the per-flight ones are most of a report's drawing time).
    """
    check_inputs(logs, estimates_by_method, {})
    methods = list(estimates_by_method)
    chosen = list(trajectory_methods) if trajectory_methods is not None else methods
    unknown = [m for m in chosen if m not in estimates_by_method]
    if unknown:
        raise InputError(f"report: trajectory methods {', '.join(unknown)} have no estimates")
    errors: dict[str, list[Errors]] = {
        m: [score(est, log) for log, est in zip(logs, ests, strict=True)]
        for m, ests in estimates_by_method.items()
    }
    # The methods whose estimates carry σ (on every flight): their NEES (analysis.consistency).
    nees: dict[str, list[Consistency]] = {}
    for m, ests in estimates_by_method.items():
        flight_nees = [consistency(est, log) for log, est in zip(logs, ests, strict=True)]
        if all(c is not None for c in flight_nees):
            nees[m] = [c for c in flight_nees if c is not None]
    out = []

    fig = new_figure(min(9.0, max(6.4, 2.4 + 0.5 * len(logs) * max(1, len(methods)) / 2)), 3.8)
    plot_mean_error_bars(fig.add_subplot(), result.flights, methods=methods)
    out.append(
        ReportFigure(
            "mean_error",
            "Mean 3D error per flight and method; whiskers: ± one standard deviation of the "
            "flight's errors (cut at zero).",
            None,
            fig,
        )
    )

    fig = new_figure(5.2, 3.6)  # two side by side at 1200 px
    plot_error_cdf(fig.add_subplot(), errors)
    out.append(ReportFigure("error_cdf", "Error CDF per method, all flights pooled.", None, fig))

    fig = new_figure(5.2, 3.6)
    plot_error_vs_tilt(fig.add_subplot(), logs, errors)
    out.append(
        ReportFigure(
            "error_vs_tilt",
            "3D error against the receiver's tilt, all flights: dots per epoch, lines the medians "
            "per degree.",
            None,
            fig,
        )
    )

    if nees:
        fig = new_figure(min(9.0, max(6.4, 2.4 + 0.5 * len(logs))), 3.6)
        plot_mean_nees(fig.add_subplot(), [log.name for log in logs], nees)
        out.append(
            ReportFigure(
                "consistency",
                "Consistency of the methods that give σ: each flight's average NEES (e/σ squared, "
                "summed over x, y, z) against 3, a consistent method's; above, overconfident.",
                None,
                fig,
            )
        )

    for k, log in enumerate(logs if per_flight else ()):
        stem = f"{k + 1:02d}-{slug(log.name)}"
        by_method = {m: ests[k] for m, ests in estimates_by_method.items()}
        fig = new_figure(8.0, 5.2)
        ax_h, ax_a = fig.subplots(2, 1, sharex=True, height_ratios=[2, 1])
        plot_height(ax_h, log, by_method)
        if log.attitude is not None:
            plot_attitude(ax_a, log)
        else:
            ax_a.text(0.5, 0.5, "no attitude stream", transform=ax_a.transAxes, ha="center")
        out.append(
            ReportFigure(
                f"{stem}_height",
                "Height against ground truth (gaps: epochs without a fix); roll and pitch, "
                "Firefly's ±3° drift-correction gate dotted.",
                k,
                fig,
            )
        )

        fig = new_figure(8.0, 4.8)
        ax_xy, ax_z = fig.subplots(2, 1, sharex=True)
        plot_error_vs_time(ax_xy, log, by_method, component="horizontal")
        plot_error_vs_time(ax_z, log, by_method, component="vertical")
        ax_xy.set_xlabel("")
        out.append(
            ReportFigure(
                f"{stem}_error",
                "Horizontal and vertical (estimate − truth) error against time, at the scored fixes.",
                k,
                fig,
            )
        )

        if nees:
            fig = new_figure(8.0, 3.4)
            plot_nees_vs_time(fig.add_subplot(), log, {m: series[k] for m, series in nees.items()})
            out.append(
                ReportFigure(
                    f"{stem}_nees",
                    "NEES over time of the methods that give σ, with each one's average: above the "
                    "shaded 95 % band a method is overconfident, below it too cautious.",
                    k,
                    fig,
                )
            )

        for name, caption, scored in _power_figures(result, logs, k, stem):
            if scored.truth is not None and scored.power is not None and scored.attitude is not None:
                fig = new_figure(8.0, 3.8)
                plot_power_vs_model(fig.add_subplot(), scored)
                out.append(ReportFigure(name, caption, k, fig))

        traj = {m: by_method[m] for m in chosen}
        fig = new_figure(11.0, 4.6)
        plot_trajectory_3d(fig.add_subplot(1, 2, 1, projection="3d"), log, traj, legend=False)
        plot_top_view(fig.add_subplot(1, 2, 2), log, traj)
        out.append(ReportFigure(f"{stem}_trajectory", "Trajectory of the fixes: 3D and top view.", k, fig))
    return out


def _power_figures(
    result: CampaignResult, logs: Sequence[FlightLog], k: int, stem: str
) -> list[tuple[str, str, FlightLog]]:
    """Flight k's power figures: (name, caption, the flight in the testbed drawn), one per
    testbed its methods were scored in (methods of different channel models have different ones,
    :mod:`~firefly_vlp.analysis.testbeds`)."""
    caption = (
        "Received power per LED against the model at the true pose, in the testbed the flight is "
        "scored in{}: the evidence for its calibration (gains, orders and what else it fitted)."
    )
    groups = [g for g in result.testbed_groups() if len(g[1]) == len(logs)]
    if len(groups) < 2:
        return [(f"{stem}_power", caption.format(""), groups[0][1][k] if groups else logs[k])]
    labels = dict(zip(result.summary["method"], result.summary.get("calibration", ()), strict=False))
    out = []
    for g, (methods, flights) in enumerate(groups):
        label = str(labels.get(methods[0], g + 1))
        out.append(
            (f"{stem}_power_{slug(label)}", caption.format(f" by {', '.join(methods)} ({label})"), flights[k])
        )
    return out


def render_figure(fig: Figure, svg: bool = True) -> tuple[bytes, bytes | None]:
    """PNG and (unless ``svg=False``) SVG bytes of ``fig``, free of time stamps.

    The figure is laid out once, when the PNG is drawn: the SVG keeps that layout (constrained
    layout works in inches, the same at either resolution) instead of measuring every label
    again, which was a third of its drawing time.  Artists drawn ``rasterized`` (dense point
    clouds, fine grids) are embedded in the SVG at the PNG's resolution."""
    _, _, rc_context = require_matplotlib()
    png, vector = io.BytesIO(), io.BytesIO()
    with rc_context({"svg.hashsalt": _SVG_SALT}):
        fig.savefig(png, format="png", dpi=PNG_DPI, metadata={"Software": None})
        if svg:
            engine = fig.get_layout_engine()
            fig.set_layout_engine("none")
            try:
                fig.savefig(vector, format="svg", dpi=PNG_DPI, metadata={"Date": None, "Creator": None})
            finally:
                fig.set_layout_engine(engine)
    return png.getvalue(), vector.getvalue() if svg else None


def bounds_figures(
    crlb: CrlbMap,
    ambiguity: HeightAmbiguity,
    *,
    clipped: np.ndarray | None = None,
    model_crlb: CrlbMap | None = None,
) -> list[ReportFigure]:
    """The CRLB maps (3D and 2D with known height), the same under the estimators' model error
    when ``model_crlb`` is given, and the Indirect-H ambiguity map.  ``clipped``
    (:func:`firefly_vlp.analysis.floor_grid.clipped_cells`) outlines where an LED's reading clips."""
    out = []
    maps = [(crlb, "", "the receiver's noise only")]
    if model_crlb is not None:
        maps.append((model_crlb, "_model", "the receiver's noise and the estimators' model error"))
    for bound, suffix, what in maps:
        for known, name, caption in (
            (False, "crlb_3d", "Cramér-Rao bound on the 3D position error"),
            (True, "crlb_2d", "Cramér-Rao bound on the horizontal error with the height known"),
        ):
            fig = new_figure(6.4, 5.8)
            plot_crlb_map(fig.add_subplot(), bound, known_height=known, clipped=clipped)
            out.append(ReportFigure(name + suffix, f"{caption}, under {what}.", None, fig))
    fig = new_figure(6.4, 5.8)
    plot_height_ambiguity(fig.add_subplot(), ambiguity)
    out.append(ReportFigure("ambiguity", "Where Indirect-H's cost has a false height minimum.", None, fig))
    return out

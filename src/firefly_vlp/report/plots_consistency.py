"""Figures of the methods' consistency: their NEES against ground truth, over time and per flight.

=========================== ====================================== ============================
function                    draws                                  inputs
=========================== ====================================== ============================
``plot_nees_vs_time``       each method's NEES over one flight     log, {method: Consistency}
``plot_mean_nees``          each flight's average NEES per method  names, {method: [Consistency]}
=========================== ====================================== ============================

Only methods whose estimates carry σ have a NEES (:mod:`firefly_vlp.analysis.consistency`).
Both figures draw the consistent mean (3, the position's degrees of freedom) as a black line on a
log scale; the NEES over time also shades the per-epoch 95 % band of a consistent NEES (χ²₃):
above the band a method is overconfident, below it too cautious.  (The band of an average would
be narrower, were the epochs independent; a filter's are not, so none is drawn.)  Every figure
keeps the rules of :mod:`~firefly_vlp.report.plots_style` (one style per method, gaps where
there is no fix, time since take-off, legends outside).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np

from firefly_vlp.analysis.consistency import POSITION_DOF, Consistency, nees_band
from firefly_vlp.errors import InputError
from firefly_vlp.log import FlightLog
from firefly_vlp.report.plots_style import (
    broken,
    finish_time_axes,
    legend_outside,
    line_style,
    method_style,
    plain_log_ticks,
    takeoff_time_s,
)

if TYPE_CHECKING:
    from matplotlib.axes import Axes


def _consistent_reference(ax: Axes, *, band: bool) -> None:
    """The consistent mean (a line at 3) and, with ``band``, the per-epoch 95 % band (shaded);
    log scale."""
    if band:
        low, high = nees_band()
        label = f"95 % of χ²₃ ({low:.2f}..{high:.2f})"
        ax.axhspan(low, high, color="#999999", alpha=0.15, linewidth=0, label=label)
    ax.axhline(POSITION_DOF, color="black", linewidth=0.8, label=f"consistent mean ({POSITION_DOF})")
    ax.set_yscale("log")
    plain_log_ticks(ax.yaxis)


def plot_nees_vs_time(ax: Axes, log: FlightLog, consistency_by_method: Mapping[str, Consistency]) -> Axes:
    """Each method's NEES at its scored fixes over time since take-off (s), its flight average in
    the legend; gaps where it has no fix (or no σ)."""
    t0 = takeoff_time_s(log)
    for method, c in consistency_by_method.items():
        if not len(c.nees):
            continue
        t, nees = broken(c.t_s - t0, c.nees)
        ax.plot(t, nees, **(line_style(method, len(t)) | {"label": f"{method} (average {c.mean:.3g})"}))
    _consistent_reference(ax, band=True)
    return finish_time_axes(ax, "NEES (position)")


def plot_mean_nees(
    ax: Axes, flight_names: Sequence[str], consistency_by_method: Mapping[str, Sequence[Consistency]]
) -> Axes:
    """Each flight's average NEES, one marker per method and flight (a flight without an epoch
    to score has none)."""
    x = np.arange(len(flight_names))
    for method, per_flight in consistency_by_method.items():
        if len(per_flight) != len(flight_names):
            raise InputError(
                f"method {method}: {len(per_flight)} NEES series for {len(flight_names)} flights"
            )
        style = method_style(method)
        means = np.array([c.mean for c in per_flight])
        ax.plot(
            x,
            means,
            linestyle="none",
            marker=style["marker"],
            color=style["color"],
            markersize=6,
            label=method,
        )
    _consistent_reference(ax, band=False)
    ticks = len(flight_names) > 6
    ax.set_xticks(x, flight_names, rotation=30 if ticks else 0, ha="right" if ticks else "center")
    ax.set_xlabel("flight")
    ax.set_ylabel("average NEES (position)")
    legend_outside(ax)
    ax.grid(alpha=0.3)
    return ax

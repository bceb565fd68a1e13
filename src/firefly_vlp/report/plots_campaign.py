"""Figures of a campaign's errors over its flights: mean error per flight, the error CDF, error vs tilt.

=========================== ====================================== ==========================
function                    draws                                  inputs
=========================== ====================================== ==========================
``plot_mean_error_bars``    mean error per flight and method, ±std ``CampaignResult.flights``
``plot_error_cdf``          empirical CDF of the 3D error          {method: [Errors]}
``plot_error_vs_tilt``      error against tilt, binned medians     logs, {method: [Errors]}
=========================== ====================================== ==========================

Every figure keeps the rules of :mod:`~firefly_vlp.report.plots_style` (one style per method, gaps where
there is no fix, time since take-off, legends outside).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from firefly_vlp.analysis.evaluate import Errors
from firefly_vlp.errors import InputError
from firefly_vlp.log import FlightLog
from firefly_vlp.testbed import FloatArray

if TYPE_CHECKING:
    from matplotlib.axes import Axes
from firefly_vlp.report.plots_style import legend_outside, line_style, method_style, tilt_deg


def plot_mean_error_bars(
    ax: Axes, flights: pd.DataFrame, *, methods: Sequence[str] | None = None, statistic: str = "mean_m"
) -> Axes:
    """Grouped bars: ``statistic`` (default the mean 3D error) per flight, one bar per method (cm),
    with whiskers of ± the flight's error standard deviation (``std_m``, cut at zero).

    ``flights`` is :attr:`CampaignResult.flights` (columns ``method``, ``flight``, ``statistic``);
    this is the paper's mean-error bar plot, with its spread.
    """
    for column in ("method", "flight", statistic):
        if column not in flights.columns:
            raise InputError(f"flights table has no column {column!r}")
    methods = list(methods) if methods is not None else list(dict.fromkeys(flights["method"]))
    names = list(dict.fromkeys(flights["flight"]))
    width = 0.8 / max(len(methods), 1)
    x = np.arange(len(names))
    spread = "std_m" in flights.columns and statistic == "mean_m"
    for k, method in enumerate(methods):
        rows = flights[flights["method"] == method].set_index("flight")
        values = np.array([100 * float(rows[statistic].get(n, np.nan)) for n in names])
        style = method_style(method)
        yerr = None
        if spread:
            std = np.array([100 * float(rows["std_m"].get(n, np.nan)) for n in names])
            yerr = np.vstack([np.minimum(std, values), std])
        ax.bar(
            x + (k - (len(methods) - 1) / 2) * width,
            values,
            width,
            label=method,
            color=style["color"],
            yerr=yerr,
            error_kw={"elinewidth": 0.8, "capsize": 2, "ecolor": "#333333"},
        )
    ax.set_xticks(x, names, rotation=30 if len(names) > 6 else 0, ha="right" if len(names) > 6 else "center")
    ax.set_xlabel("flight")
    label = statistic.removesuffix("_m").replace("_", " ")
    ax.set_ylabel(f"{label} 3D error (cm)" + (", ± std" if spread else ""))
    ax.set_ylim(bottom=0)
    legend_outside(ax)
    ax.grid(axis="y", alpha=0.3)
    return ax


def _pooled(errors: Sequence[Errors]) -> FloatArray:
    return np.concatenate([e.error_m for e in errors]) if errors else np.zeros(0)


def plot_error_cdf(
    ax: Axes,
    errors_by_method: Mapping[str, Sequence[Errors]],
    *,
    colors: Mapping[str, str] | None = None,
) -> Axes:
    """Empirical CDF of the 3D error (cm) per method, pooled over the flights given."""
    for method, errors in errors_by_method.items():
        e = np.sort(100 * _pooled(errors))
        if len(e) == 0:
            continue
        style = line_style(method, len(e))
        if colors and method in colors:
            style["color"] = colors[method]
        ax.step(e, np.arange(1, len(e) + 1) / len(e), where="post", **style)
    ax.set_xlabel("3D error (cm)")
    ax.set_ylabel("fraction of epochs")
    ax.set_ylim(0, 1.02)
    ax.set_xlim(left=0)
    legend_outside(ax)
    ax.grid(alpha=0.3)
    return ax


def errors_with_tilt(log: FlightLog, errors: Errors) -> tuple[FloatArray, FloatArray]:
    """Tilt (deg) at each scored epoch (attitude interpolated to its time) and its error (m)."""
    (attitude,) = log.require("attitude", by="the tilt plot")
    return tilt_deg(attitude.interpolate(errors.t_s)), errors.error_m


def plot_error_vs_tilt(
    ax: Axes,
    logs: Sequence[FlightLog],
    errors_by_method: Mapping[str, Sequence[Errors]],
    *,
    colors: Mapping[str, str] | None = None,
    bin_deg: float = 1.0,
) -> Axes:
    """3D error (cm) against the receiver's tilt (deg): points per epoch, medians per ``bin_deg``
    (bins of at least three epochs).

    ``errors_by_method[m][k]`` are method m's errors on ``logs[k]``.
    """
    if not bin_deg > 0:
        raise InputError(f"bin_deg must be positive, got {bin_deg!r}")
    for method, errors in errors_by_method.items():
        if len(errors) != len(logs):
            raise InputError(f"method {method}: {len(errors)} error sets for {len(logs)} flights")
        pairs = [errors_with_tilt(log, e) for log, e in zip(logs, errors, strict=True)]
        tilt = np.concatenate([p[0] for p in pairs]) if pairs else np.zeros(0)
        err = 100 * np.concatenate([p[1] for p in pairs]) if pairs else np.zeros(0)
        if len(tilt) == 0:
            continue
        style = method_style(method)
        color = colors[method] if colors and method in colors else style["color"]
        # Rasterized: in an SVG, thousands of dots would be thousands of elements.
        ax.scatter(tilt, err, s=4, alpha=0.25, color=color, linewidths=0, rasterized=True)
        edges = np.arange(0.0, math.ceil(tilt.max() / bin_deg + 1e-9) * bin_deg + bin_deg / 2, bin_deg)
        which = np.clip(np.digitize(tilt, edges) - 1, 0, max(len(edges) - 2, 0))
        centres, medians = [], []
        for b in range(max(len(edges) - 1, 1)):
            inside = err[which == b]
            if len(inside) >= 3:
                centres.append(edges[b] + bin_deg / 2)
                medians.append(np.median(inside))
        ax.plot(
            centres, medians, marker=style["marker"], markersize=4, color=color, label=f"{method} (median)"
        )
    ax.set_xlabel("tilt (deg)")
    ax.set_ylabel("3D error (cm)")
    ax.set_xlim(left=0)
    ax.set_ylim(bottom=0)
    legend_outside(ax)
    ax.grid(alpha=0.3)
    return ax

"""Figures of flights, estimates, errors and bounds (matplotlib, the ``plot`` extra).

Every function draws on the ``ax`` it is given and returns it; none creates a figure, picks a
backend or saves a file (:mod:`firefly_vlp.report` does that).  This module imports nothing
from matplotlib at import time, so the core works without it; the few functions that need a
matplotlib object beyond ``ax`` (a log colour scale) import it when called.

=========================== ====================================== ==========================
function                    draws                                  inputs
=========================== ====================================== ==========================
``plot_mean_error_bars``    mean error per flight and method       ``CampaignResult.flights``
``plot_height``             height of each method vs ground truth  log, {method: Estimates}
``plot_attitude``           roll and pitch (deg), the tilt gate    log
``plot_trajectory_3d``      3D path, truth vs methods, LEDs        log, {method: Estimates}
``plot_top_view``           the same seen from above               log, {method: Estimates}
``plot_error_cdf``          empirical CDF of the 3D error          {method: [Errors]}
``plot_error_vs_tilt``      error against tilt, binned medians     logs, {method: [Errors]}
``plot_crlb_map``           the CRLB over the floor plane          ``bounds.CrlbMap``
``plot_height_ambiguity``   Indirect-H's false heights             ``bounds.HeightAmbiguity``
=========================== ====================================== ==========================

Errors come from :func:`firefly_vlp.evaluate.score` (the scored epochs only: truth above the
0.25 m gate).  Lengths on axes are in cm except heights and positions (m); angles in degrees.
Each method keeps its colour across figures when the same ``methods`` order is used
(:func:`method_colors`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from firefly_vlp.bounds import CrlbMap, HeightAmbiguity
from firefly_vlp.errors import InputError
from firefly_vlp.evaluate import MIN_TRUE_HEIGHT_M, Errors
from firefly_vlp.localize.base import Estimates
from firefly_vlp.localize.height import HeightFilterParams
from firefly_vlp.log import FlightLog
from firefly_vlp.testbed import FloatArray

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from mpl_toolkits.mplot3d.axes3d import Axes3D

TRUTH_STYLE: dict[str, Any] = {"color": "black", "linewidth": 1.6, "label": "ground truth"}


def method_colors(methods: Sequence[str]) -> dict[str, str]:
    """A colour per method, in order: matplotlib's default cycle "C0", "C1", … (wrapping at 10)."""
    return {m: f"C{i % 10}" for i, m in enumerate(methods)}


def tilt_deg(attitude_rad: FloatArray) -> FloatArray:
    """Tilt of the body z axis from the vertical (deg) for roll, pitch, yaw (..., 3) -> (...).

    For ZYX angles the body z axis has world z component cos(roll)·cos(pitch); yaw does not tilt.
    """
    att = np.asarray(attitude_rad, dtype=float)
    return np.degrees(np.arccos(np.clip(np.cos(att[..., 0]) * np.cos(att[..., 1]), -1.0, 1.0)))


def plot_mean_error_bars(
    ax: Axes, flights: pd.DataFrame, *, methods: Sequence[str] | None = None, statistic: str = "mean_m"
) -> Axes:
    """Grouped bars: ``statistic`` (default the mean 3D error) per flight, one bar per method (cm).

    ``flights`` is :attr:`CampaignResult.flights` (columns ``method``, ``flight``, ``statistic``);
    this is the paper's mean-error bar plot.
    """
    for column in ("method", "flight", statistic):
        if column not in flights.columns:
            raise InputError(f"flights table has no column {column!r}")
    methods = list(methods) if methods is not None else list(dict.fromkeys(flights["method"]))
    names = list(dict.fromkeys(flights["flight"]))
    colors = method_colors(methods)
    width = 0.8 / max(len(methods), 1)
    x = np.arange(len(names))
    for k, method in enumerate(methods):
        rows = flights[flights["method"] == method].set_index("flight")[statistic]
        values = np.array([100 * float(rows.get(n, np.nan)) for n in names])
        ax.bar(x + (k - (len(methods) - 1) / 2) * width, values, width, label=method, color=colors[method])
    ax.set_xticks(x, names, rotation=30 if len(names) > 6 else 0, ha="right" if len(names) > 6 else "center")
    ax.set_xlabel("flight")
    label = statistic.removesuffix("_m").replace("_", " ")
    ax.set_ylabel(f"{label} 3D error (cm)")
    ax.legend(fontsize="small")
    ax.grid(axis="y", alpha=0.3)
    return ax


def plot_height(
    ax: Axes,
    log: FlightLog,
    estimates_by_method: Mapping[str, Estimates],
    *,
    colors: Mapping[str, str] | None = None,
) -> Axes:
    """Height (m) of each method's estimates against the ground truth, over time (s).

    The scoring gate (true height 0.25 m) is drawn dashed.
    """
    colors = colors or method_colors(list(estimates_by_method))
    if log.truth is not None:
        ax.plot(log.truth.t_s, log.truth.values[:, 2], **TRUTH_STYLE)
    for method, est in estimates_by_method.items():
        ax.plot(est.t_s, est.position_m[:, 2], label=method, color=colors.get(method), linewidth=1.0)
    ax.axhline(MIN_TRUE_HEIGHT_M, color="grey", linestyle="--", linewidth=0.8, label="scoring gate")
    ax.set_ylabel("height (m)")
    ax.set_title(log.name)
    ax.legend(fontsize="small", ncol=2)
    ax.grid(alpha=0.3)
    return ax


def plot_attitude(ax: Axes, log: FlightLog, *, tilt_gate_deg: float | None = None) -> Axes:
    """Roll and pitch (deg) over time (s), with Firefly's drift-correction gate (±3° by default)."""
    gate = HeightFilterParams().tilt_gate_deg if tilt_gate_deg is None else tilt_gate_deg
    (attitude,) = log.require("attitude", by="the attitude plot")
    t, att = attitude.t_s, np.degrees(attitude.values)
    ax.plot(t, att[:, 0], label="roll", linewidth=0.9)
    ax.plot(t, att[:, 1], label="pitch", linewidth=0.9)
    for sign in (-1, 1):
        ax.axhline(sign * gate, color="grey", linestyle=":", linewidth=0.8)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("angle (deg)")
    ax.legend(fontsize="small", ncol=2)
    ax.grid(alpha=0.3)
    return ax


def plot_trajectory_3d(
    ax: Axes3D,
    log: FlightLog,
    estimates_by_method: Mapping[str, Estimates],
    *,
    colors: Mapping[str, str] | None = None,
    show_leds: bool = True,
) -> Axes3D:
    """3D path (m) of the ground truth and each method's estimates; the LEDs as squares.

    ``ax`` must be a 3D axes (``projection="3d"``).
    """
    colors = colors or method_colors(list(estimates_by_method))
    truth = None if log.truth is None else log.truth.values
    if truth is not None:
        ax.plot(truth[:, 0], truth[:, 1], truth[:, 2], **TRUTH_STYLE)
    for method, est in estimates_by_method.items():
        p = est.position_m
        ax.plot(p[:, 0], p[:, 1], p[:, 2], label=method, color=colors.get(method), linewidth=0.9)
    if show_leds:
        leds = log.testbed.led_positions_m
        ax.scatter(leds[:, 0], leds[:, 1], leds[:, 2], marker="s", color="goldenrod", label="LEDs")
    room = log.testbed.room_m
    for axis, size in zip((ax.xaxis, ax.yaxis, ax.zaxis), room, strict=True):
        axis.set_ticks(np.linspace(0.0, size, 5))
    ax.set_xlim(0, room[0])
    ax.set_ylim(0, room[1])
    ax.set_zlim(0, room[2])
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.legend(fontsize="small", loc="upper left")
    return ax


def plot_top_view(
    ax: Axes,
    log: FlightLog,
    estimates_by_method: Mapping[str, Estimates],
    *,
    colors: Mapping[str, str] | None = None,
    show_leds: bool = True,
) -> Axes:
    """The paths seen from above (x, y in m, equal scale), with the LEDs and the room's outline."""
    colors = colors or method_colors(list(estimates_by_method))
    truth = None if log.truth is None else log.truth.values
    if truth is not None:
        ax.plot(truth[:, 0], truth[:, 1], **TRUTH_STYLE)
    for method, est in estimates_by_method.items():
        ax.plot(est.position_m[:, 0], est.position_m[:, 1], label=method, color=colors.get(method), lw=0.9)
    if show_leds:
        _mark_leds(ax, log.testbed.led_positions_m)
    room = log.testbed.room_m
    ax.plot([0, room[0], room[0], 0, 0], [0, 0, room[1], room[1], 0], color="grey", linewidth=0.8)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(fontsize="small", loc="upper left", framealpha=0.8)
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
    colors = colors or method_colors(list(errors_by_method))
    for method, errors in errors_by_method.items():
        e = np.sort(100 * _pooled(errors))
        if len(e) == 0:
            continue
        ax.step(e, np.arange(1, len(e) + 1) / len(e), where="post", label=method, color=colors.get(method))
    ax.set_xlabel("3D error (cm)")
    ax.set_ylabel("fraction of epochs")
    ax.set_ylim(0, 1.02)
    ax.set_xlim(left=0)
    ax.legend(fontsize="small")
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
    """3D error (cm) against the receiver's tilt (deg): points per epoch, medians per ``bin_deg``.

    ``errors_by_method[m][k]`` are method m's errors on ``logs[k]``.
    """
    if not bin_deg > 0:
        raise InputError(f"bin_deg must be positive, got {bin_deg!r}")
    colors = colors or method_colors(list(errors_by_method))
    for method, errors in errors_by_method.items():
        if len(errors) != len(logs):
            raise InputError(f"method {method}: {len(errors)} error sets for {len(logs)} flights")
        pairs = [errors_with_tilt(log, e) for log, e in zip(logs, errors, strict=True)]
        tilt = np.concatenate([p[0] for p in pairs]) if pairs else np.zeros(0)
        err = 100 * np.concatenate([p[1] for p in pairs]) if pairs else np.zeros(0)
        if len(tilt) == 0:
            continue
        color = colors.get(method)
        ax.scatter(tilt, err, s=4, alpha=0.25, color=color, linewidths=0)
        edges = np.arange(0.0, math.ceil(tilt.max() / bin_deg + 1e-9) * bin_deg + bin_deg / 2, bin_deg)
        which = np.clip(np.digitize(tilt, edges) - 1, 0, max(len(edges) - 2, 0))
        centres, medians = [], []
        for b in range(max(len(edges) - 1, 1)):
            inside = err[which == b]
            if len(inside) >= 3:
                centres.append(edges[b] + bin_deg / 2)
                medians.append(np.median(inside))
        ax.plot(centres, medians, marker="o", markersize=3, color=color, label=f"{method} (median)")
    ax.set_xlabel("tilt (deg)")
    ax.set_ylabel("3D error (cm)")
    ax.set_xlim(left=0)
    ax.set_ylim(bottom=0)
    ax.legend(fontsize="small")
    ax.grid(alpha=0.3)
    return ax


def _mark_leds(ax: Axes, leds_m: FloatArray) -> None:
    ax.scatter(
        leds_m[:, 0], leds_m[:, 1], marker="s", s=60, color="gold", edgecolors="black", zorder=5, label="LEDs"
    )
    for i, (x, y) in enumerate(leds_m[:, :2]):
        ax.annotate(f"{i + 1}", (x, y), xytext=(5, 5), textcoords="offset points", fontsize="small")


def plot_crlb_map(ax: Axes, crlb: CrlbMap, *, known_height: bool = False) -> Axes:
    """The CRLB (mm, log colour scale) over the floor plane, LEDs marked.

    ``known_height=True`` draws the horizontal bound with the height known.  Cells where the
    bound is infinite (fewer than three LEDs in view) are left blank.
    """
    from matplotlib.colors import LogNorm

    values = 1e3 * (crlb.crlb_2d_m if known_height else crlb.crlb_3d_m)
    finite = np.isfinite(values) & (values > 0)
    masked = np.ma.masked_where(~finite, values)
    norm = (
        LogNorm(vmin=float(values[finite].min()), vmax=float(values[finite].max())) if finite.any() else None
    )
    # Rasterized: an SVG of a fine grid would otherwise hold one path per cell.
    mesh = ax.pcolormesh(
        crlb.x_m, crlb.y_m, masked, shading="nearest", norm=norm, cmap="viridis", rasterized=True
    )
    ax.figure.colorbar(mesh, ax=ax, label="RMS error bound (mm)")
    _mark_leds(ax, crlb.led_positions_m)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    kind = "2D, height known" if known_height else "3D"
    ax.set_title(f"CRLB ({kind}) at z = {crlb.height_m:g} m, {crlb.testbed_name}")
    return ax


def plot_height_ambiguity(ax: Axes, ambiguity: HeightAmbiguity) -> Axes:
    """Where Indirect-H's cost has a false height: cells coloured by that height (m), others grey."""
    false_h = np.ma.masked_where(~ambiguity.ambiguous, ambiguity.false_height_m)
    grey = np.ma.masked_where(ambiguity.ambiguous, np.zeros_like(ambiguity.false_height_m))
    ax.pcolormesh(
        ambiguity.x_m, ambiguity.y_m, grey, shading="nearest", cmap="Greys", vmin=-1, vmax=3, rasterized=True
    )
    if ambiguity.ambiguous.any():
        mesh = ax.pcolormesh(
            ambiguity.x_m, ambiguity.y_m, false_h, shading="nearest", cmap="plasma", rasterized=True
        )
        ax.figure.colorbar(mesh, ax=ax, label="false height (m)")
    _mark_leds(ax, ambiguity.led_positions_m)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    share = f"{100 * ambiguity.fraction:.0f} % of the floor"
    ax.set_title(f"Indirect-H false heights at z = {ambiguity.height_m:g} m ({share})")
    return ax


__all__ = [
    "errors_with_tilt",
    "method_colors",
    "plot_attitude",
    "plot_crlb_map",
    "plot_error_cdf",
    "plot_error_vs_tilt",
    "plot_height",
    "plot_height_ambiguity",
    "plot_mean_error_bars",
    "plot_top_view",
    "plot_trajectory_3d",
    "tilt_deg",
]

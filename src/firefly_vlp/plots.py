"""Figures of flights, estimates, errors and bounds (matplotlib).

Every function draws on the ``ax`` it is given and returns it; none creates a figure, picks a
backend or saves a file (:mod:`firefly_vlp.report` does that).  This module imports nothing
from matplotlib at import time; the few functions that need a matplotlib object beyond ``ax``
(a log colour scale, legend proxies) import it when called.

=========================== ====================================== ==========================
function                    draws                                  inputs
=========================== ====================================== ==========================
``plot_mean_error_bars``    mean error per flight and method, ±std ``CampaignResult.flights``
``plot_height``             height of each method vs ground truth  log, {method: Estimates}
``plot_attitude``           roll and pitch (deg), the tilt gate    log
``plot_error_vs_time``      horizontal or vertical error vs time   log, {method: Estimates}
``plot_power_vs_model``     readings per LED vs the model at truth log
``plot_trajectory_3d``      3D path, truth vs methods, LEDs        log, {method: Estimates}
``plot_top_view``           the same seen from above               log, {method: Estimates}
``plot_error_cdf``          empirical CDF of the 3D error          {method: [Errors]}
``plot_error_vs_tilt``      error against tilt, binned medians     logs, {method: [Errors]}
``plot_crlb_map``           the CRLB over the floor plane          ``bounds.CrlbMap``
``plot_height_ambiguity``   Indirect-H's false heights             ``bounds.HeightAmbiguity``
=========================== ====================================== ==========================

Rules every figure keeps, so that none misleads:

* one colour and one marker per method, the same in every figure of every report
  (:func:`method_style`: fixed for the registered methods, derived from the name otherwise);
* no line across epochs without a fix: an estimate whose status is not ``ok`` or
  ``degraded`` (held, or none yet) is a gap, and so is an outage in time (:func:`broken`);
* time axes are seconds since take-off (:func:`takeoff_time_s`);
* legends sit outside the axes, right of the data (:func:`legend_outside`);
* an attitude that leaves ±``ATTITUDE_LIMIT_DEG`` (a landing flip) is clipped and annotated.

Errors come from :func:`firefly_vlp.evaluate.score` (the scored epochs only: truth above the
0.25 m gate).  Lengths on axes are in cm except heights and positions (m); angles in degrees.
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from firefly_vlp.bounds import CrlbMap, HeightAmbiguity
from firefly_vlp.calibrate import model_readings
from firefly_vlp.errors import InputError
from firefly_vlp.evaluate import MIN_TRUE_HEIGHT_M, Errors, score
from firefly_vlp.localize import METHODS
from firefly_vlp.localize.base import Estimates
from firefly_vlp.localize.height import HeightFilterParams
from firefly_vlp.log import FlightLog
from firefly_vlp.testbed import FloatArray

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from mpl_toolkits.mplot3d.axes3d import Axes3D

TRUTH_STYLE: dict[str, Any] = {"color": "black", "linewidth": 1.6, "label": "ground truth"}
#: matplotlib's default colour cycle, as hex (the same in every matplotlib style).
PALETTE = (
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd",
    "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf",
)  # fmt: skip
MARKERS = ("o", "s", "^", "D", "v", "P", "X", "<", ">", "*")
#: LED colours (no method uses them: a reading is never mistaken for an estimate).
LED_PALETTE = ("#1b9e77", "#d95f02", "#7570b3", "#e7298a", "#66a61e", "#e6ab02", "#a6761d", "#666666")
#: Statuses whose position is a fix of that epoch (drawn); the others are gaps.
FIXED_STATUSES = ("ok", "degraded")
#: Take-off: the first truth sample this far (m) above the first one.
TAKEOFF_RISE_M = 0.05
#: The attitude panel's range (deg); angles beyond it are clipped and annotated.
ATTITUDE_LIMIT_DEG = 20.0
_MAD_TO_STD = 1.4826
#: Markers on a line: about this many per line, so that lines can be told apart in grey.
_MARKS_PER_LINE = 12


def method_style(method: str) -> dict[str, str]:
    """The colour and marker of ``method`` in every figure: ``{"color": …, "marker": …}``.

    A registered method (:data:`firefly_vlp.localize.METHODS`) has the colour and marker of its
    place in the registry; any other name (a labelled, configured localizer) those of a hash
    of the name, the same in every run.
    """
    names = list(METHODS)
    k = names.index(method) if method in names else zlib.crc32(method.encode()) % len(PALETTE)
    return {"color": PALETTE[k % len(PALETTE)], "marker": MARKERS[k % len(MARKERS)]}


def method_colors(methods: Sequence[str]) -> dict[str, str]:
    """The colour of each method (:func:`method_style`)."""
    return {m: method_style(m)["color"] for m in methods}


def _line_style(method: str, n_points: int) -> dict[str, Any]:
    """Keyword arguments of a method's line: its colour, its marker every few points, its label."""
    style = method_style(method)
    return {
        **style,
        "label": method,
        "markevery": max(n_points // _MARKS_PER_LINE, 1),
        "markersize": 4,
        "linewidth": 1.0,
    }


def legend_outside(ax: Axes, **kwargs: Any) -> None:
    """The legend right of the axes, off the data (constrained layout makes room for it)."""
    if ax.get_legend_handles_labels()[0] or kwargs.get("handles"):
        ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0, fontsize="small", **kwargs)


def _legend_below(ax: Axes, handles: Sequence[Any]) -> None:
    """A map's legend under the figure, outside the map and its colour bar."""
    ax.figure.legend(handles=handles, loc="outside lower center", ncol=len(handles), fontsize="small")


def takeoff_time_s(log: FlightLog) -> float:
    """The take-off time (s, log clock): the first truth sample ``TAKEOFF_RISE_M`` above the
    first one; without truth (or if it never rises), the first sample of the log."""
    if log.truth is not None and len(log.truth) > 0:
        z = log.truth.values[:, 2]
        above = np.flatnonzero(z > z[0] + TAKEOFF_RISE_M)
        if above.size:
            return float(log.truth.t_s[above[0]])
    return min(float(s.t_s[0]) for s in log.streams.values() if len(s))


#: A gap in time longer than this many median steps, and than ``MIN_GAP_S``, breaks a line.
GAP_FACTOR = 5.0
MIN_GAP_S = 1.0


def broken(t_s: FloatArray, *values: FloatArray) -> tuple[FloatArray, ...]:
    """``t_s`` and ``values`` (rows along t) with a NaN row inserted wherever consecutive times
    are more than ``GAP_FACTOR`` median steps and ``MIN_GAP_S`` apart, so that no line bridges
    an outage (the real logs' radio drops single packets all the time: those are not gaps)."""
    t = np.asarray(t_s, dtype=float)
    if len(t) < 3:
        return (t, *(np.asarray(v, dtype=float) for v in values))
    dt = np.diff(t)
    cut = np.flatnonzero(dt > max(GAP_FACTOR * float(np.median(dt)), MIN_GAP_S)) + 1
    return tuple(np.insert(np.asarray(a, dtype=float), cut, np.nan, axis=0) for a in (t, *values))


def fixed_positions(estimates: Estimates) -> FloatArray:
    """Positions (n, 3) with NaN at epochs without a fix of their own (status held or none)."""
    fixed = np.isin(estimates.status, FIXED_STATUSES)
    return np.where(fixed[:, None], estimates.position_m, np.nan)


def tilt_deg(attitude_rad: FloatArray) -> FloatArray:
    """Tilt of the body z axis from the vertical (deg) for roll, pitch, yaw (..., 3) -> (...).

    For ZYX angles the body z axis has world z component cos(roll)·cos(pitch); yaw does not tilt.
    """
    att = np.asarray(attitude_rad, dtype=float)
    return np.degrees(np.arccos(np.clip(np.cos(att[..., 0]) * np.cos(att[..., 1]), -1.0, 1.0)))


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


def plot_height(
    ax: Axes,
    log: FlightLog,
    estimates_by_method: Mapping[str, Estimates],
    *,
    colors: Mapping[str, str] | None = None,
) -> Axes:
    """Height (m) of each method's fixes against the ground truth, over time since take-off (s).

    Epochs without a fix are gaps.  The scoring gate (true height 0.25 m) is drawn dashed.
    ``colors`` overrides :func:`method_style`'s colours (kept for callers that pass them).
    """
    t0 = takeoff_time_s(log)
    if log.truth is not None:
        t, z = broken(log.truth.t_s - t0, log.truth.values[:, 2])
        ax.plot(t, z, **TRUTH_STYLE)
    for method, est in estimates_by_method.items():
        t, p = broken(est.t_s - t0, fixed_positions(est))
        style = _line_style(method, len(t))
        if colors and method in colors:
            style["color"] = colors[method]
        ax.plot(t, p[:, 2], **style)
    ax.axhline(MIN_TRUE_HEIGHT_M, color="grey", linestyle="--", linewidth=0.8, label="scoring gate")
    ax.set_ylabel("height (m)")
    ax.set_title(log.name)
    legend_outside(ax)
    ax.grid(alpha=0.3)
    return ax


def plot_attitude(ax: Axes, log: FlightLog, *, tilt_gate_deg: float | None = None) -> Axes:
    """Roll and pitch (deg) over time since take-off (s), with Firefly's drift-correction gate
    (±3° by default).  Angles beyond ±``ATTITUDE_LIMIT_DEG`` (a landing flip) are off the
    panel's scale: clipped, and the text says how far they go and from when."""
    gate = HeightFilterParams().tilt_gate_deg if tilt_gate_deg is None else tilt_gate_deg
    (attitude,) = log.require("attitude", by="the attitude plot")
    t0 = takeoff_time_s(log)
    t, att = broken(attitude.t_s - t0, np.degrees(attitude.values))
    notes = []
    for k, (name, color) in enumerate((("roll", "#444444"), ("pitch", "#aa7733"))):
        ax.plot(t, att[:, k], label=name, linewidth=0.9, color=color, linestyle="-" if k == 0 else "--")
        off = np.abs(att[:, k]) > ATTITUDE_LIMIT_DEG
        if off.any():
            worst = float(np.nanmax(np.abs(att[:, k])))
            notes.append(
                f"{name} off scale from {float(t[np.flatnonzero(off)[0]]):.1f} s (up to ±{worst:.0f}°)"
            )
    for sign in (-1, 1):
        ax.axhline(sign * gate, color="grey", linestyle=":", linewidth=0.8)
    if notes:
        ax.set_ylim(-ATTITUDE_LIMIT_DEG, ATTITUDE_LIMIT_DEG)
        ax.text(
            0.01, 0.04, "; ".join(notes), transform=ax.transAxes, fontsize="small", color="#aa0000",
            bbox={"facecolor": "white", "edgecolor": "#aa0000", "alpha": 0.9, "pad": 2},
        )  # fmt: skip
    ax.set_xlabel("time since take-off (s)")
    ax.set_ylabel("angle (deg)")
    legend_outside(ax)
    ax.grid(alpha=0.3)
    return ax


def plot_error_vs_time(
    ax: Axes, log: FlightLog, estimates_by_method: Mapping[str, Estimates], *, component: str
) -> Axes:
    """Each method's error (cm) at its scored fixes over time since take-off (s).

    ``component="horizontal"``: the distance in the floor plane; ``"vertical"``: the signed
    height error (estimate − truth).  Held epochs and the unscored ones (truth below the gate)
    are gaps.
    """
    if component not in ("horizontal", "vertical"):
        raise InputError(f"component must be 'horizontal' or 'vertical', got {component!r}")
    t0 = takeoff_time_s(log)
    for method, est in estimates_by_method.items():
        fixes = Estimates(
            t_s=est.t_s,
            position_m=fixed_positions(est),
            evals=est.evals,
            n_leds=est.n_leds,
            status=est.status,
        )
        e = score(fixes, log)
        if component == "vertical":
            value = 100 * e.height_error_m
        else:
            value = 100 * np.sqrt(np.maximum(e.error_m**2 - e.height_error_m**2, 0.0))
        t, v = broken(e.t_s - t0, value)
        ax.plot(t, v, **_line_style(method, len(t)))
    if component == "vertical":
        ax.axhline(0.0, color="black", linewidth=0.6)
        ax.set_ylabel("height error (cm)")
    else:
        ax.set_ylim(bottom=0)
        ax.set_ylabel("horizontal error (cm)")
    ax.set_xlabel("time since take-off (s)")
    legend_outside(ax)
    ax.grid(alpha=0.3)
    return ax


def plot_power_vs_model(ax: Axes, log: FlightLog) -> Axes:
    """Each LED's readings (µW, log scale) against the model's reading at the true pose, over
    time since take-off: the evidence for (or against) the testbed's gains and orders.

    The model is :func:`firefly_vlp.calibrate.model_readings` (the one forward model plus the
    noise floor) in ``log.testbed``, the testbed the flight is scored in (calibrated, when a
    calibration ran).  A reading at or above the receiver's ceiling is a cross; the legend gives
    each LED's spread of log(reading / model) while the true height exceeds 0.25 m (1.4826·MAD,
    robust as the calibration's fit is: a reading of an LED far off its axis, where the model
    is near zero, would otherwise dominate it).
    """
    if log.truth is None:
        raise InputError(f"flight {log.name}: no ground truth to draw the model at")
    from matplotlib.lines import Line2D

    power, attitude = log.require("power", "attitude", by="the power plot")
    t0 = takeoff_time_s(log)
    t = power.t_s
    inside = (t >= log.truth.t_s[0]) & (t <= log.truth.t_s[-1])
    pos = log.truth.interpolate(t)
    model = np.where(inside[:, None], model_readings(log.testbed, pos, attitude.interpolate(t)), np.nan)
    readings = power.values
    usable = log.testbed.noise.usable(readings)
    scored = inside & (pos[:, 2] > MIN_TRUE_HEIGHT_M)
    handles = []
    for i, led in enumerate(log.testbed.leds):
        color = LED_PALETTE[i % len(LED_PALETTE)]
        tt, m = broken(t[inside] - t0, model[inside, i])
        ax.plot(tt, 1e6 * m, color=color, linewidth=1.1)
        good = usable[:, i]
        ax.scatter(t[good] - t0, 1e6 * readings[good, i], s=5, color=color, linewidths=0)
        clipped = np.isfinite(readings[:, i]) & (readings[:, i] > 0) & ~good
        if clipped.any():
            ax.scatter(
                t[clipped] - t0, 1e6 * readings[clipped, i], s=14, marker="x", color=color, linewidths=0.8
            )
        both = scored & good
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.log(readings[both, i] / model[both, i])
        r = r[np.isfinite(r)]
        spread = (
            f", spread {_MAD_TO_STD * float(np.median(np.abs(r - np.median(r)))):.2f}" if len(r) > 2 else ""
        )
        handles.append(
            Line2D(
                [],
                [],
                color=color,
                marker="o",
                markersize=3,
                label=f"LED {i + 1} ({led.frequency_hz:g} Hz){spread}",
            )
        )
    handles += [
        Line2D([], [], color="black", linewidth=1.1, label="model at the true pose"),
        Line2D([], [], color="black", marker="o", markersize=3, linestyle="none", label="reading"),
        Line2D([], [], color="black", marker="x", linestyle="none", label="clipped reading"),
    ]
    ax.set_yscale("log")
    from matplotlib.ticker import NullLocator

    ax.yaxis.set_minor_locator(NullLocator())  # decades only: readable, and a third of the drawing time
    ax.set_xlabel("time since take-off (s)")
    ax.set_ylabel("received power (µW)")
    ax.set_title(f"{log.name}: readings against the model ({log.testbed.name})")
    legend_outside(ax, handles=handles)
    ax.grid(alpha=0.3)
    return ax


def plot_trajectory_3d(
    ax: Axes3D,
    log: FlightLog,
    estimates_by_method: Mapping[str, Estimates],
    *,
    colors: Mapping[str, str] | None = None,
    show_leds: bool = True,
    legend: bool = True,
) -> Axes3D:
    """3D path (m) of the ground truth and each method's fixes; the LEDs as squares.

    ``ax`` must be a 3D axes (``projection="3d"``).  ``legend=False`` leaves the legend to a
    neighbouring panel (the report's top view carries it).
    """
    truth = None if log.truth is None else log.truth.values
    if truth is not None:
        ax.plot(truth[:, 0], truth[:, 1], truth[:, 2], **TRUTH_STYLE)
    for method, est in estimates_by_method.items():
        p = fixed_positions(est)
        style = _line_style(method, len(p))
        if colors and method in colors:
            style["color"] = colors[method]
        ax.plot(p[:, 0], p[:, 1], p[:, 2], **style)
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
    if legend:
        legend_outside(ax)
    return ax


def plot_top_view(
    ax: Axes,
    log: FlightLog,
    estimates_by_method: Mapping[str, Estimates],
    *,
    colors: Mapping[str, str] | None = None,
    show_leds: bool = True,
) -> Axes:
    """The fixes seen from above (x, y in m, equal scale), with the LEDs and the room's outline."""
    truth = None if log.truth is None else log.truth.values
    if truth is not None:
        ax.plot(truth[:, 0], truth[:, 1], **TRUTH_STYLE)
    for method, est in estimates_by_method.items():
        p = fixed_positions(est)
        style = _line_style(method, len(p))
        if colors and method in colors:
            style["color"] = colors[method]
        ax.plot(p[:, 0], p[:, 1], **style)
    if show_leds:
        _mark_leds(ax, log.testbed.led_positions_m)
    room = log.testbed.room_m
    ax.plot([0, room[0], room[0], 0, 0], [0, 0, room[1], room[1], 0], color="grey", linewidth=0.8)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    legend_outside(ax)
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
        style = _line_style(method, len(e))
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
        ax.scatter(tilt, err, s=4, alpha=0.25, color=color, linewidths=0)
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


def _mark_leds(ax: Axes, leds_m: FloatArray) -> None:
    ax.scatter(
        leds_m[:, 0], leds_m[:, 1], marker="s", s=60, color="gold", edgecolors="black", zorder=5, label="LEDs"
    )
    for i, (x, y) in enumerate(leds_m[:, :2]):
        ax.annotate(f"{i + 1}", (x, y), xytext=(5, 5), textcoords="offset points", fontsize="small")


def plot_crlb_map(
    ax: Axes, crlb: CrlbMap, *, known_height: bool = False, clipped: FloatArray | None = None
) -> Axes:
    """The CRLB (mm, log colour scale) over the floor plane, LEDs marked.

    ``known_height=True`` draws the horizontal bound with the height known.  ``clipped``
    ((ny, nx, L) bool, :func:`firefly_vlp.bounds.clipped_cells`) outlines where an LED's reading
    is at the receiver's ceiling: it then says nothing of the position, and the bound rises in a
    disk around that LED.  Cells where the bound is infinite (fewer than three LEDs inform it)
    are white.  The legend says both.
    """
    from matplotlib.colors import LogNorm
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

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
    handles: list[Any] = [
        Line2D([], [], marker="s", color="gold", markeredgecolor="black", linestyle="none", label="LED")
    ]
    if clipped is not None and np.any(clipped):
        for i in range(clipped.shape[-1]):
            if clipped[..., i].any():
                ax.contour(
                    crlb.x_m, crlb.y_m, clipped[..., i].astype(float), levels=[0.5], colors="#ff3333",
                    linestyles="--", linewidths=1.0,
                )  # fmt: skip
        handles.append(
            Line2D(
                [], [], color="#ff3333", linestyle="--",
                label="inside: that LED's reading is clipped\n(receiver ceiling), so it gives no\n"
                "information and the bound rises",
            )
        )  # fmt: skip
    if not finite.all():
        handles.append(
            Patch(
                facecolor="white", edgecolor="grey", label="white: no bound (fewer than\nthree LEDs inform)"
            )
        )
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    kind = "2D, height known" if known_height else "3D"
    noise = "receiver + model error" if crlb.noise.model_log_std else "receiver noise"
    ax.set_title(f"CRLB ({kind}, {noise}) at z = {crlb.height_m:g} m, {crlb.testbed_name}", fontsize="medium")
    _legend_below(ax, handles)
    return ax


def plot_height_ambiguity(ax: Axes, ambiguity: HeightAmbiguity) -> Axes:
    """Where Indirect-H's cost has a false height: cells coloured by that height (m); grey cells
    have none (the cost's only minimum is the true height).  The legend says so."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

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
    handles = [
        Line2D([], [], marker="s", color="gold", markeredgecolor="black", linestyle="none", label="LED"),
        Patch(
            facecolor="#d9d9d9", edgecolor="grey", label="grey: no false height\n(one minimum, the true one)"
        ),
        Patch(facecolor="#cc4778", edgecolor="grey", label="coloured: a false minimum\nat that height"),
    ]
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    share = f"{100 * ambiguity.fraction:.0f} % of the floor"
    ax.set_title(f"Indirect-H false heights at z = {ambiguity.height_m:g} m ({share})", fontsize="medium")
    _legend_below(ax, handles)
    return ax


__all__ = [
    "broken",
    "errors_with_tilt",
    "fixed_positions",
    "legend_outside",
    "method_colors",
    "method_style",
    "plot_attitude",
    "plot_crlb_map",
    "plot_error_cdf",
    "plot_error_vs_tilt",
    "plot_error_vs_time",
    "plot_height",
    "plot_height_ambiguity",
    "plot_mean_error_bars",
    "plot_power_vs_model",
    "plot_top_view",
    "plot_trajectory_3d",
    "takeoff_time_s",
    "tilt_deg",
]

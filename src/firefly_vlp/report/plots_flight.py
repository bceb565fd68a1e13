"""Figures of one flight: height, attitude, error against time, readings against the model, the path.

=========================== ====================================== ==========================
function                    draws                                  inputs
=========================== ====================================== ==========================
``plot_height``             height of each method vs ground truth  log, {method: Estimates}
``plot_attitude``           roll and pitch (deg), the tilt gate    log
``plot_error_vs_time``      horizontal or vertical error vs time   log, {method: Estimates}
``plot_power_vs_model``     readings per LED vs the model at truth log
``plot_trajectory_3d``      3D path, truth vs methods, LEDs        log, {method: Estimates}
``plot_top_view``           the same seen from above               log, {method: Estimates}
=========================== ====================================== ==========================

Every figure keeps the rules of :mod:`~firefly_vlp.report.plots_style` (one style per method, gaps where
there is no fix, time since take-off, legends outside).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING

import numpy as np

from firefly_vlp.analysis.calibrate import model_readings
from firefly_vlp.analysis.evaluate import MIN_TRUE_HEIGHT_M, score
from firefly_vlp.errors import InputError
from firefly_vlp.localize.base import Estimates
from firefly_vlp.localize.height import HeightFilterParams
from firefly_vlp.log import FlightLog

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from mpl_toolkits.mplot3d.axes3d import Axes3D
from firefly_vlp.report.plots_style import (
    ATTITUDE_LIMIT_DEG,
    LED_PALETTE,
    MAD_TO_STD,
    TRUTH_STYLE,
    broken,
    finish_time_axes,
    fixed_positions,
    legend_outside,
    line_style,
    mark_leds,
    plain_log_ticks,
    takeoff_time_s,
)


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
        style = line_style(method, len(t))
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
    return finish_time_axes(ax, "angle (deg)")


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
            value = 100 * np.linalg.norm(e.error_xyz_m[:, :2], axis=-1)
        t, v = broken(e.t_s - t0, value)
        ax.plot(t, v, **line_style(method, len(t)))
    if component == "vertical":
        ax.axhline(0.0, color="black", linewidth=0.6)
        return finish_time_axes(ax, "height error (cm)")
    ax.set_ylim(bottom=0)
    return finish_time_axes(ax, "horizontal error (cm)")


def plot_power_vs_model(ax: Axes, log: FlightLog) -> Axes:
    """Each LED's readings (µW, log scale) against the model's reading at the true pose, over
    time since take-off: the evidence for (or against) the testbed's gains and orders.

    The model is :func:`firefly_vlp.analysis.calibrate.model_readings` (the one forward model plus the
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
            f", spread {MAD_TO_STD * float(np.median(np.abs(r - np.median(r)))):.2f}" if len(r) > 2 else ""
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
    plain_log_ticks(ax.yaxis)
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
        style = line_style(method, len(p))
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
        style = line_style(method, len(p))
        if colors and method in colors:
            style["color"] = colors[method]
        ax.plot(p[:, 0], p[:, 1], **style)
    if show_leds:
        mark_leds(ax, log.testbed.led_positions_m)
    room = log.testbed.room_m
    ax.plot([0, room[0], room[0], 0, 0], [0, 0, room[1], room[1], 0], color="grey", linewidth=0.8)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    legend_outside(ax)
    return ax

"""The style every figure of a report shares, and the helpers the figures draw with.

The figures themselves are :mod:`~firefly_vlp.report.plots_flight` (one flight),
:mod:`~firefly_vlp.report.plots_campaign` (errors over flights) and
:mod:`~firefly_vlp.report.plots_bounds` (CRLB and ambiguity maps).  Every plotting function draws on
the ``ax`` it is given and returns it; none creates a figure, picks a backend or saves a file
(:mod:`firefly_vlp.report.figures` does that).  No module of these imports matplotlib at import
time; the few functions that need a matplotlib object beyond ``ax`` (a log colour scale, legend
proxies) import it when called.

Rules every figure keeps, so that none misleads:

* one colour and one marker per method, the same in every figure of every report
  (:func:`method_style`: fixed for the registered methods, derived from the name otherwise);
* no line across epochs without a fix: an estimate whose status is not ``ok`` or
  ``degraded`` (held, or none yet) is a gap, and so is an outage in time (:func:`broken`);
* time axes are seconds since take-off (:func:`takeoff_time_s`);
* legends sit outside the axes, right of the data (:func:`legend_outside`);
* an attitude that leaves ±``ATTITUDE_LIMIT_DEG`` (a landing flip) is clipped and annotated.

Errors come from :func:`firefly_vlp.analysis.evaluate.score` (the scored epochs only: truth above the
0.25 m gate).  Lengths on axes are in cm except heights and positions (m); angles in degrees.
"""

from __future__ import annotations

import zlib
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from firefly_vlp.localize import METHODS
from firefly_vlp.localize.base import Estimates
from firefly_vlp.log import FlightLog
from firefly_vlp.testbed import FloatArray

if TYPE_CHECKING:
    from matplotlib.axes import Axes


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

MAD_TO_STD = 1.4826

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


def line_style(method: str, n_points: int) -> dict[str, Any]:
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


def finish_time_axes(ax: Axes, ylabel: str) -> Axes:
    """A figure against time's last touches: time since take-off on x, ``ylabel`` on y, the
    legend outside, a light grid."""
    ax.set_xlabel("time since take-off (s)")
    ax.set_ylabel(ylabel)
    legend_outside(ax)
    ax.grid(alpha=0.3)
    return ax


def plain_log_ticks(axis: Any) -> None:
    """Label a base-10 log-scaled ``axis`` (``ax.yaxis``, a colour bar's ``cbar.ax.yaxis``) with
    plain numbers (0.01, 0.5, 2, 30, 1e-05), not matplotlib's default ``2×10¹``; the ticks that
    get a label are matplotlib's choice, as by default.

    The default labels are mathtext, whose layout loads the STIX and Computer Modern fonts: where
    matplotlib's font list lacks them (a font cache written by another matplotlib install) every
    figure printed ``findfont: Font family ['STIXGeneral'] not found`` on stderr, and parsing
    them was a tenth of a log figure's drawing time.  No figure of a report uses mathtext."""
    from matplotlib.ticker import LogFormatter

    class PlainLogFormatter(LogFormatter):
        def __call__(self, x: float, pos: int | None = None) -> str:
            return f"{x:g}" if super().__call__(x, pos) else ""

    axis.set_major_formatter(PlainLogFormatter())
    axis.set_minor_formatter(PlainLogFormatter(labelOnlyBase=False))


def legend_below(ax: Axes, handles: Sequence[Any]) -> None:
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


def mark_leds(ax: Axes, leds_m: FloatArray) -> None:
    ax.scatter(
        leds_m[:, 0], leds_m[:, 1], marker="s", s=60, color="gold", edgecolors="black", zorder=5, label="LEDs"
    )
    for i, (x, y) in enumerate(leds_m[:, :2]):
        ax.annotate(f"{i + 1}", (x, y), xytext=(5, 5), textcoords="offset points", fontsize="small")

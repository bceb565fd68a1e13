"""Figures of the accuracy bounds: the CRLB over the floor plane and Indirect-H's false heights.

=========================== ====================================== ============================
function                    draws                                  inputs
=========================== ====================================== ============================
``plot_crlb_map``           the CRLB over the floor plane          ``crlb.CrlbMap``
``plot_height_ambiguity``   Indirect-H's false heights             ``ambiguity.HeightAmbiguity``
=========================== ====================================== ============================

Every figure keeps the rules of :mod:`~firefly_vlp.report.plots_style` (one style per method, gaps where
there is no fix, time since take-off, legends outside).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from firefly_vlp.analysis.ambiguity import HeightAmbiguity
from firefly_vlp.analysis.crlb import CrlbMap
from firefly_vlp.testbed import FloatArray

if TYPE_CHECKING:
    from matplotlib.axes import Axes
from firefly_vlp.report.plots_style import legend_below, mark_leds, plain_log_ticks


def plot_crlb_map(
    ax: Axes, crlb: CrlbMap, *, known_height: bool = False, clipped: FloatArray | None = None
) -> Axes:
    """The CRLB (mm, log colour scale) over the floor plane, LEDs marked.

    ``known_height=True`` draws the horizontal bound with the height known.  ``clipped``
    ((ny, nx, L) bool, :func:`firefly_vlp.analysis.floor_grid.clipped_cells`) outlines where an LED's reading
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
    bar = ax.figure.colorbar(mesh, ax=ax, label="RMS error bound (mm)")
    if norm is not None:
        plain_log_ticks(bar.ax.yaxis)
    mark_leds(ax, crlb.led_positions_m)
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
    legend_below(ax, handles)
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
    mark_leds(ax, ambiguity.led_positions_m)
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
    legend_below(ax, handles)
    return ax

"""A report's tables: the flights and settings as Markdown (lengths in cm), Markdown tables as HTML,
and the bounds report's CRLB and ambiguity tables and summary.
"""

from __future__ import annotations

import html
import re
from collections.abc import Mapping

import numpy as np
import pandas as pd

from firefly_vlp.analysis.ambiguity import HeightAmbiguity
from firefly_vlp.analysis.crlb import CrlbMap
from firefly_vlp.analysis.evaluate import (
    method_label,
)

_CM_COLUMNS = {
    "mean_m": "mean",
    "median_m": "median",
    "max_m": "max",
    "std_m": "std",
    "height_mae_m": "height MAE",
}


def flights_markdown(flights: pd.DataFrame) -> str:
    """One row per flight and method, errors in cm, as Markdown."""
    # The statuses apart (localize.base): degraded fixes, held fixes, epochs with none yet.
    # The statuses apart (localize.base), in one column to fit a laptop's width: epochs with a
    # degraded fix / the last fix held / no fix yet; availability is the share of ok epochs.
    counts = ("n_degraded", "n_held", "n_none")
    header = ["flight", "method"] + [f"{v} (cm)" for v in _CM_COLUMNS.values()]
    header += ["scored", "degraded / held / none", "ok"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for _, r in flights.iterrows():
        cells = [str(r["flight"]), method_label(r)]
        cells += [f"{100 * float(r[c]):.2f}" for c in _CM_COLUMNS]
        cells.append(str(int(r.get("n_scored", 0))))
        cells.append(" / ".join(str(int(r.get(c, 0))) for c in counts))
        cells.append(f"{100 * float(r.get('availability', float('nan'))):.0f} %")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def settings_markdown(settings: Mapping[str, str]) -> str:
    """The run's settings as a Markdown list."""
    return "".join(f"- **{key}**: {value}\n" for key, value in settings.items())


def markdown_table_html(markdown: str) -> str:
    """A pipe table (as :func:`evaluate.markdown_table` writes it) as an HTML table, in a box
    that scrolls sideways rather than pushing the page wider.  A row whose first cell starts
    with ``paper:`` (:func:`firefly_vlp.analysis.paper.with_reference_rows`) is marked class "ref"."""
    rows = [line.strip().strip("|").split("|") for line in markdown.strip().splitlines() if line.strip()]
    rows = [r for r in rows if not all(set(c.strip()) <= set("-:") for c in r)]
    if not rows:
        return "<table></table>"
    head = "".join(f"<th>{html.escape(c.strip())}</th>" for c in rows[0])
    body = "".join(
        ('<tr class="ref">' if r[0].strip().startswith("paper:") else "<tr>")
        + "".join(_cell_html(c.strip()) for c in r)
        + "</tr>"
        for r in rows[1:]
    )
    return f'<div class="scroll"><table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table></div>'


_NUMBER = re.compile(r"^[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?( ?%)?$|^(nan|inf|-inf)$")


def _cell_html(text: str) -> str:
    """A table cell; numbers right-aligned (class "num"), text left."""
    kind = ' class="num"' if _NUMBER.match(text) else ""
    return f"<td{kind}>{html.escape(text)}</td>"


def crlb_table(crlb: CrlbMap, model_crlb: CrlbMap | None = None) -> pd.DataFrame:
    """The CRLB map as rows x_m, y_m, crlb_3d_m, crlb_2d_m (inf where unbounded), and with
    ``model_crlb`` its columns crlb_3d_model_m, crlb_2d_model_m."""
    xx, yy = np.meshgrid(crlb.x_m, crlb.y_m)
    columns = {
        "x_m": xx.ravel(),
        "y_m": yy.ravel(),
        "crlb_3d_m": crlb.crlb_3d_m.ravel(),
        "crlb_2d_m": crlb.crlb_2d_m.ravel(),
    }
    if model_crlb is not None:
        columns["crlb_3d_model_m"] = model_crlb.crlb_3d_m.ravel()
        columns["crlb_2d_model_m"] = model_crlb.crlb_2d_m.ravel()
    return pd.DataFrame(columns)


def ambiguity_table(ambiguity: HeightAmbiguity) -> pd.DataFrame:
    """The ambiguity map as rows x_m, y_m, ambiguous, false_height_m, false_residual_m."""
    xx, yy = np.meshgrid(ambiguity.x_m, ambiguity.y_m)
    return pd.DataFrame(
        {
            "x_m": xx.ravel(),
            "y_m": yy.ravel(),
            "ambiguous": ambiguity.ambiguous.ravel(),
            "false_height_m": ambiguity.false_height_m.ravel(),
            "false_residual_m": ambiguity.false_residual_m.ravel(),
        }
    )


def bounds_summary(
    crlb: CrlbMap, ambiguity: HeightAmbiguity, model_crlb: CrlbMap | None = None
) -> dict[str, str]:
    """Headline numbers of the maps, as text."""
    out = {}
    maps = [(crlb, "")] + ([(model_crlb, " with model error")] if model_crlb is not None else [])
    for bound, suffix in maps:
        for key, values in (("3D", bound.crlb_3d_m), ("2D, height known", bound.crlb_2d_m)):
            finite = values[np.isfinite(values)]
            if finite.size:
                out[f"CRLB {key}{suffix}: median / max (mm)"] = (
                    f"{1e3 * np.median(finite):.4g} / {1e3 * finite.max():.4g}"
                )
            out[f"CRLB {key}{suffix}: cells without a bound"] = (
                f"{int(np.sum(~np.isfinite(values)))} of {values.size}"
            )
    out["Indirect-H false heights"] = f"{100 * ambiguity.fraction:.1f} % of {ambiguity.ambiguous.size} cells"
    return out

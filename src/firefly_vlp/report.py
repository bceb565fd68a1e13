"""Reports: a campaign's (or a bound's) figures, tables and one self-contained ``index.html``.

:func:`write_report` writes, under one folder::

    index.html            settings, tables, every figure (PNG embedded as data URIs: the page
                          needs no network and no other file; no external CSS or JS)
    table.md              the paper's table (evaluate.markdown_table) and the settings
    flights.md            one row per flight and method, in cm
    summary.csv           CampaignResult.summary
    flights.csv           CampaignResult.flights
    figures/NAME.png/.svg mean_error (with the flights' spread), error_cdf, error_vs_tilt,
                          and per flight NN-FLIGHT_height (height vs truth, roll and pitch
                          below), NN-FLIGHT_error (horizontal and vertical error against
                          time), NN-FLIGHT_power (each LED's readings against the model at the
                          true pose; flights with truth) and NN-FLIGHT_trajectory (3D, top view)

:func:`write_bounds_report` does the same for a CRLB map and an ambiguity map
(:mod:`firefly_vlp.bounds`).  A report is written whole or not at all: into a temporary
sibling folder, renamed into place at the end.  An existing folder is replaced only if it is
empty or our own untouched output (the policy of :mod:`firefly_vlp.io.outputs`), or with
``force``; anything else is refused, so a report never overwrites a user's files.

:func:`write_campaigns_report` (``firefly demo``) puts several campaign reports in one folder,
``NAME/`` each, under an ``index.html`` with each campaign's summary table, its note and its
all-flight figures.  The page is meant to read at a laptop's width: tables scroll inside
their box rather than widen the page, figures shrink to fit.

Figures are drawn with :mod:`firefly_vlp.plots` on ``matplotlib.figure.Figure`` objects rendered
by the Agg canvas: no pyplot, no global backend switch, nothing shown.  matplotlib is imported
only when a report is made.  Output bytes depend only on the inputs (no time stamps; SVG ids
salted with a constant).
"""

from __future__ import annotations

import base64
import html
import io
import re
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from firefly_vlp import plots
from firefly_vlp.bounds import CrlbMap, HeightAmbiguity
from firefly_vlp.errors import InputError
from firefly_vlp.evaluate import (
    CampaignResult,
    Errors,
    campaign_csv_texts,
    markdown_table,
    method_label,
    score,
)
from firefly_vlp.io.outputs import LEGACY_REPORT_MARKER, check_output, staged_folder
from firefly_vlp.localize import Estimates
from firefly_vlp.log import FlightLog

if TYPE_CHECKING:
    from matplotlib.figure import Figure

#: The file that marks a folder as a report this module wrote (besides the output manifest).
REPORT_MARKER = LEGACY_REPORT_MARKER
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


def _require_matplotlib() -> tuple[type[Figure], Any, Callable[..., Any]]:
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


def _new_figure(width_in: float, height_in: float) -> Figure:
    figure_type, canvas_type, _ = _require_matplotlib()
    fig = figure_type(figsize=(width_in, height_in), layout="constrained")
    canvas_type(fig)  # the Agg canvas: PNGs without any pyplot or GUI backend
    return fig


def slug(text: str) -> str:
    """``text`` made safe as a file name and an HTML id: letters, digits, ``-``, ``_``, ``.``."""
    cleaned = re.sub(r"[^A-Za-z0-9_.-]+", "-", text).strip("-.")
    return cleaned or "flight"


def _check_inputs(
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
    _check_settings(settings)


def _check_settings(settings: Mapping[str, str]) -> None:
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
) -> list[ReportFigure]:
    """The report's figures, in page order (see the module docstring); nothing is written.

    ``estimates_by_method[m][k]`` are method m's estimates on ``logs[k]``;
    ``trajectory_methods`` picks the methods drawn in the trajectory figures (default: all).
    """
    _check_inputs(logs, estimates_by_method, {})
    methods = list(estimates_by_method)
    chosen = list(trajectory_methods) if trajectory_methods is not None else methods
    unknown = [m for m in chosen if m not in estimates_by_method]
    if unknown:
        raise InputError(f"report: trajectory methods {', '.join(unknown)} have no estimates")
    errors: dict[str, list[Errors]] = {
        m: [score(est, log) for log, est in zip(logs, ests, strict=True)]
        for m, ests in estimates_by_method.items()
    }
    out = []

    fig = _new_figure(min(9.0, max(6.4, 2.4 + 0.5 * len(logs) * max(1, len(methods)) / 2)), 3.8)
    plots.plot_mean_error_bars(fig.add_subplot(), result.flights, methods=methods)
    out.append(
        ReportFigure(
            "mean_error",
            "Mean 3D error per flight and method; whiskers: ± one standard deviation of the "
            "flight's errors (cut at zero).",
            None,
            fig,
        )
    )

    fig = _new_figure(5.2, 3.6)  # two side by side at 1200 px
    plots.plot_error_cdf(fig.add_subplot(), errors)
    out.append(ReportFigure("error_cdf", "Error CDF per method, all flights pooled.", None, fig))

    fig = _new_figure(5.2, 3.6)
    plots.plot_error_vs_tilt(fig.add_subplot(), logs, errors)
    out.append(
        ReportFigure(
            "error_vs_tilt",
            "3D error against the receiver's tilt, all flights: dots per epoch, lines the medians "
            "per degree.",
            None,
            fig,
        )
    )

    for k, log in enumerate(logs):
        stem = f"{k + 1:02d}-{slug(log.name)}"
        by_method = {m: ests[k] for m, ests in estimates_by_method.items()}
        fig = _new_figure(8.0, 5.2)
        ax_h, ax_a = fig.subplots(2, 1, sharex=True, height_ratios=[2, 1])
        plots.plot_height(ax_h, log, by_method)
        if log.attitude is not None:
            plots.plot_attitude(ax_a, log)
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

        fig = _new_figure(8.0, 4.8)
        ax_xy, ax_z = fig.subplots(2, 1, sharex=True)
        plots.plot_error_vs_time(ax_xy, log, by_method, component="horizontal")
        plots.plot_error_vs_time(ax_z, log, by_method, component="vertical")
        ax_xy.set_xlabel("")
        out.append(
            ReportFigure(
                f"{stem}_error",
                "Horizontal and vertical (estimate − truth) error against time, at the scored fixes.",
                k,
                fig,
            )
        )

        if log.truth is not None and log.power is not None and log.attitude is not None:
            fig = _new_figure(8.0, 3.8)
            plots.plot_power_vs_model(fig.add_subplot(), log)
            out.append(
                ReportFigure(
                    f"{stem}_power",
                    "Received power per LED against the model at the true pose, in the testbed the "
                    "flight is scored in: the evidence for its gains and Lambertian orders.",
                    k,
                    fig,
                )
            )

        traj = {m: by_method[m] for m in chosen}
        fig = _new_figure(11.0, 4.6)
        plots.plot_trajectory_3d(fig.add_subplot(1, 2, 1, projection="3d"), log, traj, legend=False)
        plots.plot_top_view(fig.add_subplot(1, 2, 2), log, traj)
        out.append(ReportFigure(f"{stem}_trajectory", "Trajectory of the fixes: 3D and top view.", k, fig))
    return out


# --- writing --------------------------------------------------------------------------------


def _render(fig: Figure, svg: bool = True) -> tuple[bytes, bytes | None]:
    """PNG and (unless ``svg=False``) SVG bytes of ``fig``, free of time stamps."""
    _, _, rc_context = _require_matplotlib()
    png, vector = io.BytesIO(), io.BytesIO()
    with rc_context({"svg.hashsalt": _SVG_SALT}):
        fig.savefig(png, format="png", dpi=PNG_DPI, metadata={"Software": None})
        if svg:
            fig.savefig(vector, format="svg", metadata={"Date": None, "Creator": None})
    return png.getvalue(), vector.getvalue() if svg else None


def check_report_folder(folder: str | Path, *, force: bool = False) -> Path:
    """Raise :class:`InputError` now if a report cannot go to ``folder``; creates nothing.

    The output policy of :mod:`firefly_vlp.io.outputs` (an existing folder is replaced only if
    it is empty or our own output, or with ``force``).  For callers that compute for a while
    before writing (the CLI checks before it evaluates).  Also checks that matplotlib is installed.
    """
    _require_matplotlib()
    return check_output(folder, "folder", force=force)


@contextmanager
def _staging(folder: Path, force: bool) -> Iterator[Path]:
    """A temporary sibling of ``folder`` to write into, renamed to ``folder`` on success, with the
    marker that lets the next report replace it."""
    with staged_folder(folder, force=force) as tmp:
        yield tmp
        (tmp / REPORT_MARKER).write_text(
            "written by firefly-vlp; the folder may be replaced by the next report\n"
        )


def _write_figures(
    folder: Path, figures: Sequence[ReportFigure], *, per_flight_svg: bool = True
) -> dict[str, str]:
    """Write PNG and SVG of each figure under ``folder/figures`` (per-flight figures PNG only
    when ``per_flight_svg`` is False); return name -> PNG data URI."""
    (folder / "figures").mkdir()
    uris = {}
    for f in figures:
        png, svg = _render(f.figure, svg=per_flight_svg or f.flight_index is None)
        (folder / "figures" / f"{f.name}.png").write_bytes(png)
        if svg is not None:
            (folder / "figures" / f"{f.name}.svg").write_bytes(svg)
        uris[f.name] = "data:image/png;base64," + base64.b64encode(png).decode("ascii")
    return uris


def _write_text(path: Path, text: str) -> None:
    path.write_text(text, encoding="utf-8", newline="\n")


# --- tables ---------------------------------------------------------------------------------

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
    with ``paper:`` (:func:`firefly_vlp.paper.with_reference_rows`) is marked class "ref"."""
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


def _settings_html(settings: Mapping[str, str]) -> str:
    rows = "".join(
        f"<tr><th>{html.escape(k)}</th><td>{html.escape(v)}</td></tr>" for k, v in settings.items()
    )
    return f'<table class="settings"><tbody>{rows}</tbody></table>'


# --- HTML -----------------------------------------------------------------------------------

_CSS = """
body { font-family: system-ui, sans-serif; margin: 1.5em auto; max-width: 1200px; padding: 0 1em;
       color: #222; overflow-wrap: anywhere; }
h1 { font-size: 1.6em; } h2 { border-bottom: 1px solid #ccc; padding-bottom: .2em; margin-top: 2em; }
table { border-collapse: collapse; margin: .5em 0; font-size: .9em; }
th, td { border: 1px solid #ccc; padding: .25em .6em; text-align: left; overflow-wrap: normal; }
th { background: #f3f3f3; } td.num { text-align: right; font-variant-numeric: tabular-nums; }
td { white-space: nowrap; } th { vertical-align: bottom; }
tr.ref td { background: #fbf7e9; font-style: italic; }
.scroll { max-width: 100%; overflow-x: auto; }
.note { max-width: 60em; font-size: .9em; background: #f6f8fa; border-left: 3px solid #8aa;
        padding: .4em .8em; margin: .5em 0; }
table.settings td { white-space: normal; overflow-wrap: anywhere; }
figure { display: inline-block; vertical-align: top; margin: 1em 1em 1em 0; max-width: 100%; }
figure img { max-width: 100%; height: auto; border: 1px solid #eee; }
figcaption { font-size: .9em; color: #555; width: 0; min-width: 100%; }
nav { line-height: 1.8; } nav a { margin-right: 1em; white-space: nowrap; }
"""

# Sets data-report="ok" on <html> once the page has loaded, every image reports complete with
# a natural width, and no error event (script or resource) was seen; "broken" otherwise.  Also
# records the layout at the window's width: data-width, data-overflow (px the page is wider than
# the window) and data-scrolled (tables wider than their box, which then scrolls sideways).
_CHECK_SCRIPT = """
(function () {
  var errors = [];
  window.addEventListener("error", function (e) {
    errors.push(String(e.message || (e.target && (e.target.src || e.target.tagName)) || "error"));
  }, true);
  window.addEventListener("load", function () {
    var images = Array.prototype.slice.call(document.images);
    var loaded = images.filter(function (im) { return im.complete && im.naturalWidth > 0; });
    var root = document.documentElement;
    root.setAttribute("data-images", loaded.length + "/" + images.length);
    root.setAttribute("data-errors", String(errors.length));
    // Layout at this width: the page's horizontal overflow (px) and the tables that scroll.
    root.setAttribute("data-width", String(root.clientWidth));
    root.setAttribute("data-overflow", String(Math.max(0, root.scrollWidth - root.clientWidth)));
    var boxes = Array.prototype.slice.call(document.querySelectorAll(".scroll"));
    root.setAttribute("data-scrolled", String(boxes.filter(function (b) {
      return b.scrollWidth > b.clientWidth + 1; }).length));
    var ok = loaded.length === images.length && errors.length === 0;
    root.setAttribute("data-report", ok ? "ok" : "broken");
  });
})();
"""

# No network: images only from data URIs, styles and the check script only inline.
_CSP = "default-src 'none'; img-src data:; style-src 'unsafe-inline'; script-src 'unsafe-inline'"


def _figure_html(f: ReportFigure, uri: str, *, prefix: str = "", svg: bool = True) -> str:
    caption = html.escape(f.caption)
    links = f'<a href="{prefix}figures/{f.name}.png">PNG</a>'
    if svg:
        links = f'<a href="{prefix}figures/{f.name}.svg">SVG</a> · ' + links
    alt = html.escape(f"{f.name}: {f.caption}")
    return (
        f'<figure id="fig-{slug(prefix)}{f.name}"><img src="{uri}" alt="{alt}">'
        f"<figcaption>{caption} {links}</figcaption></figure>"
    )


def html_page(title: str, body: str) -> str:
    """A complete, self-contained HTML page (inline CSS and check script, strict CSP)."""
    return (
        "<!DOCTYPE html>\n"
        '<html lang="en" data-report="loading">\n<head>\n<meta charset="utf-8">\n'
        f'<meta http-equiv="Content-Security-Policy" content="{_CSP}">\n'
        '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
        '<link rel="icon" href="data:,">\n'
        f"<title>{html.escape(title)}</title>\n<style>{_CSS}</style>\n<script>{_CHECK_SCRIPT}</script>\n"
        f"</head>\n<body>\n{body}\n</body>\n</html>\n"
    )


def summary_html(table_markdown: str, note: str = "") -> str:
    """A summary table with its note (plain text, escaped) right above it: side by side they
    would squeeze the table at a laptop's width."""
    aside = f'<div class="note">{html.escape(note)}</div>' if note else ""
    return f'<div class="summary">{aside}{markdown_table_html(table_markdown)}</div>'


def _campaign_html(
    logs: Sequence[FlightLog],
    result: CampaignResult,
    settings: Mapping[str, str],
    figures: Sequence[ReportFigure],
    uris: Mapping[str, str],
    *,
    title: str,
    summary_table: str,
    note: str,
    per_flight_svg: bool = True,
) -> str:
    flight_ids = [f"flight-{k + 1:02d}-{slug(log.name)}" for k, log in enumerate(logs)]
    nav = "".join(f'<a href="#{flight_ids[k]}">{html.escape(log.name)}</a>' for k, log in enumerate(logs))
    parts = [
        f"<h1>{html.escape(title)}</h1>",
        f"<p>{len(logs)} flight(s), methods: {html.escape(', '.join(result.summary['method']))}."
        ' Files: <a href="table.md">table.md</a> · <a href="flights.md">flights.md</a> · '
        '<a href="summary.csv">summary.csv</a> · <a href="flights.csv">flights.csv</a></p>',
        f"<nav>{nav}</nav>",
        "<h2>Summary</h2>",
        summary_html(summary_table, note),
        "<h2>Settings</h2>",
        _settings_html(settings),
        "<h2>Per flight</h2>",
        markdown_table_html(flights_markdown(result.flights)),
        "<h2>All flights</h2>",
    ]
    parts += [_figure_html(f, uris[f.name]) for f in figures if f.flight_index is None]
    for k, log in enumerate(logs):
        parts.append(f'<h2 id="{flight_ids[k]}">Flight {html.escape(log.name)}</h2>')
        parts += [_figure_html(f, uris[f.name], svg=per_flight_svg) for f in figures if f.flight_index == k]
    return html_page(title, "\n".join(parts))


def _write_campaign(
    tmp: Path,
    logs: Sequence[FlightLog],
    result: CampaignResult,
    settings: Mapping[str, str],
    figures: Sequence[ReportFigure],
    *,
    title: str,
    summary_table: str | None,
    note: str,
    per_flight_svg: bool = True,
) -> dict[str, str]:
    """A campaign report's files under ``tmp`` (an existing, empty folder); name -> PNG URI."""
    uris = _write_figures(tmp, figures, per_flight_svg=per_flight_svg)
    table = summary_table if summary_table is not None else markdown_table(result)
    heading = f"{len(logs)} flight(s)"
    _write_text(tmp / "table.md", f"# {heading}\n\n{settings_markdown(settings)}\n{table}")
    _write_text(tmp / "flights.md", f"# {heading}: per flight\n\n{flights_markdown(result.flights)}")
    for name, text in campaign_csv_texts(result).items():
        _write_text(tmp / name, text)
    page = _campaign_html(
        logs,
        result,
        settings,
        figures,
        uris,
        title=title,
        summary_table=table,
        note=note,
        per_flight_svg=per_flight_svg,
    )
    _write_text(tmp / "index.html", page)
    return uris


def write_report(
    logs: Sequence[FlightLog],
    estimates_by_method: Mapping[str, Sequence[Estimates]],
    result: CampaignResult,
    settings: Mapping[str, str],
    folder: str | Path,
    *,
    trajectory_methods: Sequence[str] | None = None,
    title: str = "firefly-vlp report",
    summary_table: str | None = None,
    note: str = "",
    force: bool = False,
) -> Path:
    """Write the campaign report (module docstring) to ``folder``, whole or not at all.

    ``estimates_by_method[m][k]`` are method m's estimates on ``logs[k]`` (normally
    ``result.estimates`` and ``result.logs`` of the :func:`evaluate.evaluate` run that ``result``
    is); ``settings`` the run's settings to show (name -> text).  ``summary_table`` replaces the
    summary's Markdown (default :func:`evaluate.markdown_table`; e.g. with the paper's rows),
    ``note`` is plain text shown beside it.  Returns the folder.
    """
    folder = Path(folder)
    _check_inputs(logs, estimates_by_method, settings)
    check_report_folder(folder, force=force)  # refuse before the (slow) figures
    figures = campaign_figures(logs, estimates_by_method, result, trajectory_methods=trajectory_methods)
    with _staging(folder, force) as tmp:
        _write_campaign(
            tmp, logs, result, settings, figures, title=title, summary_table=summary_table, note=note
        )
    return folder


@dataclass(frozen=True)
class CampaignPage:
    """One campaign of a multi-campaign report (:func:`write_campaigns_report`): its sub-folder
    ``name``, heading, evaluation, settings, summary table (Markdown; None for the default) and
    the note shown beside it."""

    name: str
    title: str
    result: CampaignResult
    settings: Mapping[str, str]
    summary_table: str | None = None
    note: str = ""


def write_campaigns_report(
    campaigns: Sequence[CampaignPage],
    folder: str | Path,
    *,
    title: str,
    intro: str = "",
    per_flight_svg: bool = False,
    force: bool = False,
) -> Path:
    """Several campaign reports in one folder, whole or not at all: ``NAME/`` per campaign (a
    full report: :func:`write_report`'s files) and ``index.html``, each campaign's summary
    table, note and all-flight figures with a link to its per-flight page.

    Per-flight figures are PNG only unless ``per_flight_svg`` (SVG doubles the rendering time of
    the many per-flight figures; the all-flight figures always get both)."""
    folder = Path(folder)
    if not campaigns:
        raise InputError("report: no campaigns")
    for c in campaigns:
        _check_inputs(c.result.logs, c.result.estimates, c.settings)
    check_report_folder(folder, force=force)
    parts = [f"<h1>{html.escape(title)}</h1>"]
    if intro:
        parts.append(f"<p>{html.escape(intro)}</p>")
    parts.append(
        "<nav>" + "".join(f'<a href="#{slug(c.name)}">{html.escape(c.title)}</a>' for c in campaigns)
    )
    parts[-1] += "</nav>"
    with _staging(folder, force) as tmp:
        for c in campaigns:
            logs = list(c.result.logs)
            figures = campaign_figures(logs, c.result.estimates, c.result)
            sub = tmp / slug(c.name)
            sub.mkdir()
            uris = _write_campaign(
                sub, logs, c.result, c.settings, figures, title=c.title, summary_table=c.summary_table,
                note=c.note, per_flight_svg=per_flight_svg,
            )  # fmt: skip
            table = c.summary_table if c.summary_table is not None else markdown_table(c.result)
            link = f"{slug(c.name)}/index.html"
            parts += [
                f'<h2 id="{slug(c.name)}">{html.escape(c.title)}</h2>',
                summary_html(table, c.note),
                f"<p>Per flight (height, error, received power, trajectory) and the settings: "
                f'<a href="{link}">{html.escape(link)}</a></p>',
            ]
            parts += [
                _figure_html(f, uris[f.name], prefix=f"{slug(c.name)}/")
                for f in figures
                if f.flight_index is None
            ]
        _write_text(tmp / "index.html", html_page(title, "\n".join(parts)))
    return folder


# --- bounds ---------------------------------------------------------------------------------


def bounds_figures(
    crlb: CrlbMap,
    ambiguity: HeightAmbiguity,
    *,
    clipped: np.ndarray | None = None,
    model_crlb: CrlbMap | None = None,
) -> list[ReportFigure]:
    """The CRLB maps (3D and 2D with known height), the same under the estimators' model error
    when ``model_crlb`` is given, and the Indirect-H ambiguity map.  ``clipped``
    (:func:`firefly_vlp.bounds.clipped_cells`) outlines where an LED's reading clips."""
    out = []
    maps = [(crlb, "", "the receiver's noise only")]
    if model_crlb is not None:
        maps.append((model_crlb, "_model", "the receiver's noise and the estimators' model error"))
    for bound, suffix, what in maps:
        for known, name, caption in (
            (False, "crlb_3d", "Cramér-Rao bound on the 3D position error"),
            (True, "crlb_2d", "Cramér-Rao bound on the horizontal error with the height known"),
        ):
            fig = _new_figure(6.4, 5.8)
            plots.plot_crlb_map(fig.add_subplot(), bound, known_height=known, clipped=clipped)
            out.append(ReportFigure(name + suffix, f"{caption}, under {what}.", None, fig))
    fig = _new_figure(6.4, 5.8)
    plots.plot_height_ambiguity(fig.add_subplot(), ambiguity)
    out.append(ReportFigure("ambiguity", "Where Indirect-H's cost has a false height minimum.", None, fig))
    return out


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


def write_bounds_report(
    crlb: CrlbMap,
    ambiguity: HeightAmbiguity,
    settings: Mapping[str, str],
    folder: str | Path,
    *,
    clipped: np.ndarray | None = None,
    model_crlb: CrlbMap | None = None,
    force: bool = False,
) -> Path:
    """Write crlb.csv, ambiguity.csv, summary.md, figures/ and index.html to ``folder``, whole.

    ``model_crlb``: the same bound under the estimators' model error (its maps and columns are
    added); ``clipped``: where each LED's reading clips (outlined on the maps)."""
    folder = Path(folder)
    _check_settings(settings)
    check_report_folder(folder, force=force)
    figures = bounds_figures(crlb, ambiguity, clipped=clipped, model_crlb=model_crlb)
    summary = bounds_summary(crlb, ambiguity, model_crlb)
    shown = {**settings, **summary}
    with _staging(folder, force) as tmp:
        uris = _write_figures(tmp, figures)
        _write_text(tmp / "crlb.csv", crlb_table(crlb, model_crlb).to_csv(index=False, float_format="%.6g"))
        _write_text(
            tmp / "ambiguity.csv", ambiguity_table(ambiguity).to_csv(index=False, float_format="%.6g")
        )
        _write_text(
            tmp / "summary.md", f"# Accuracy bounds at z = {crlb.height_m:g} m\n\n{settings_markdown(shown)}"
        )
        body = "\n".join(
            [
                f"<h1>Accuracy bounds: {html.escape(crlb.testbed_name)} at z = {crlb.height_m:g} m</h1>",
                '<p>Files: <a href="crlb.csv">crlb.csv</a> · <a href="ambiguity.csv">ambiguity.csv</a> · '
                '<a href="summary.md">summary.md</a></p>',
                "<h2>Settings and results</h2>",
                _settings_html(shown),
                "<h2>Maps</h2>",
                *(_figure_html(f, uris[f.name]) for f in figures),
            ]
        )
        _write_text(tmp / "index.html", html_page("firefly-vlp accuracy bounds", body))
    return folder


__all__ = [
    "REPORT_MARKER",
    "CampaignPage",
    "ReportFigure",
    "ambiguity_table",
    "bounds_figures",
    "bounds_summary",
    "campaign_figures",
    "check_report_folder",
    "crlb_table",
    "flights_markdown",
    "html_page",
    "markdown_table_html",
    "settings_markdown",
    "slug",
    "summary_html",
    "write_bounds_report",
    "write_campaigns_report",
    "write_report",
]

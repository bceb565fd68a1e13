"""Reports: a campaign's (or a bound's) figures, tables and one self-contained ``index.html``.

:func:`write_report` writes, under one folder::

    index.html            settings, tables, every figure (PNG embedded as data URIs: the page
                          needs no network and no other file; no external CSS or JS)
    table.md              the paper's table (evaluate.markdown_table) and the settings
    flights.md            one row per flight and method, in cm
    summary.csv           CampaignResult.summary
    flights.csv           CampaignResult.flights
    figures/NAME.png/.svg mean_error (with the flights' spread), error_cdf, error_vs_tilt,
                          consistency (each flight's average NEES of the methods that give
                          σ), and per flight NN-FLIGHT_height (height vs truth, roll and pitch
                          below), NN-FLIGHT_error (horizontal and vertical error against
                          time), NN-FLIGHT_nees (NEES over time; methods with σ),
                          NN-FLIGHT_power (each LED's readings against the model at the true
                          pose; flights with truth) and NN-FLIGHT_trajectory (3D, top view)

:func:`write_bounds_report` does the same for a CRLB map and an ambiguity map
(:mod:`firefly_vlp.analysis.crlb`, :mod:`firefly_vlp.analysis.ambiguity`).  A report is written whole
or not at all: into a temporary sibling folder, renamed into place at the end.  An existing folder
is replaced only if it is empty or our own untouched output (the policy of
:mod:`firefly_vlp.io.outputs`), or with ``force``; anything else is refused,
so a report never overwrites a user's files.

:func:`write_campaigns_report` (``firefly demo``) puts several campaign reports in one folder,
``NAME/`` each, under an ``index.html`` with each campaign's summary table, its note and its
all-flight figures.  The page is meant to read at a laptop's width: tables scroll inside
their box rather than widen the page, figures shrink to fit.

Figures are drawn (:mod:`firefly_vlp.report.figures`) on ``matplotlib.figure.Figure`` objects rendered
by the Agg canvas: no pyplot, no global backend switch, nothing shown.  matplotlib is imported
only when a report is made.  Output bytes depend only on the inputs (no time stamps; SVG ids
salted with a constant).
"""

from __future__ import annotations

import base64
import html
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from firefly_vlp.analysis.ambiguity import HeightAmbiguity
from firefly_vlp.analysis.crlb import CrlbMap
from firefly_vlp.analysis.evaluate import (
    CampaignResult,
    campaign_csv_texts,
    markdown_table,
)
from firefly_vlp.errors import InputError
from firefly_vlp.io.outputs import LEGACY_REPORT_MARKER, check_output, staged_folder
from firefly_vlp.localize import Estimates
from firefly_vlp.log import FlightLog
from firefly_vlp.report.figures import (
    ReportFigure,
    bounds_figures,
    campaign_figures,
    check_inputs,
    check_settings,
    render_figure,
    require_matplotlib,
    slug,
)
from firefly_vlp.report.html import campaign_html, figure_html, html_page, settings_html, summary_html
from firefly_vlp.report.tables import (
    ambiguity_table,
    bounds_summary,
    crlb_table,
    flights_markdown,
    settings_markdown,
)

#: The file that marks a folder as a report this module wrote (besides the output manifest).
REPORT_MARKER = LEGACY_REPORT_MARKER


def check_report_folder(folder: str | Path, *, force: bool = False) -> Path:
    """Raise :class:`InputError` now if a report cannot go to ``folder``; creates nothing.

    The output policy of :mod:`firefly_vlp.io.outputs` (an existing folder is replaced only if
    it is empty or our own output, or with ``force``).  For callers that compute for a while
    before writing (the CLI checks before it evaluates).  Also checks that matplotlib is installed.
    """
    require_matplotlib()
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
        png, svg = render_figure(f.figure, svg=per_flight_svg or f.flight_index is None)
        (folder / "figures" / f"{f.name}.png").write_bytes(png)
        if svg is not None:
            (folder / "figures" / f"{f.name}.svg").write_bytes(svg)
        uris[f.name] = "data:image/png;base64," + base64.b64encode(png).decode("ascii")
    return uris


def _write_text(path: Path, text: str) -> None:
    path.write_text(text, encoding="utf-8", newline="\n")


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
    flight_figures_command: str | None = None,
) -> dict[str, str]:
    """A campaign report's files under ``tmp`` (an existing, empty folder); name -> PNG URI."""
    uris = _write_figures(tmp, figures, per_flight_svg=per_flight_svg)
    table = summary_table if summary_table is not None else markdown_table(result)
    heading = f"{len(logs)} flight(s)"
    _write_text(tmp / "table.md", f"# {heading}\n\n{settings_markdown(settings)}\n{table}")
    _write_text(tmp / "flights.md", f"# {heading}: per flight\n\n{flights_markdown(result.flights)}")
    for name, text in campaign_csv_texts(result).items():
        _write_text(tmp / name, text)
    page = campaign_html(
        logs,
        result,
        settings,
        figures,
        uris,
        title=title,
        summary_table=table,
        note=note,
        per_flight_svg=per_flight_svg,
        flight_figures_command=flight_figures_command,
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
    check_inputs(logs, estimates_by_method, settings)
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
    the note shown beside it.  ``flight_figures_command``: leave each flight's figures out (most
    of a report's drawing time) and name this command, which draws them, instead."""

    name: str
    title: str
    result: CampaignResult
    settings: Mapping[str, str]
    summary_table: str | None = None
    note: str = ""
    flight_figures_command: str | None = None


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
        check_inputs(c.result.logs, c.result.estimates, c.settings)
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
            drawn = c.flight_figures_command is None
            figures = campaign_figures(logs, c.result.estimates, c.result, per_flight=drawn)
            sub = tmp / slug(c.name)
            sub.mkdir()
            uris = _write_campaign(
                sub, logs, c.result, c.settings, figures, title=c.title, summary_table=c.summary_table,
                note=c.note, per_flight_svg=per_flight_svg, flight_figures_command=c.flight_figures_command,
            )  # fmt: skip
            table = c.summary_table if c.summary_table is not None else markdown_table(c.result)
            link = f"{slug(c.name)}/index.html"
            parts += [
                f'<h2 id="{slug(c.name)}">{html.escape(c.title)}</h2>',
                summary_html(table, c.note),
                f"<p>Per flight ({'height, error, received power, trajectory' if drawn else 'the table'}) "
                f'and the settings: <a href="{link}">{html.escape(link)}</a></p>',
            ]
            parts += [
                figure_html(f, uris[f.name], prefix=f"{slug(c.name)}/")
                for f in figures
                if f.flight_index is None
            ]
        _write_text(tmp / "index.html", html_page(title, "\n".join(parts)))
    return folder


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
    check_settings(settings)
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
                settings_html(shown),
                "<h2>Maps</h2>",
                *(figure_html(f, uris[f.name]) for f in figures),
            ]
        )
        _write_text(tmp / "index.html", html_page("firefly-vlp accuracy bounds", body))
    return folder

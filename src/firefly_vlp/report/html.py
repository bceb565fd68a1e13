"""A report's HTML: one self-contained page (no network, no other file, no external CSS or JS; a
strict Content-Security-Policy), its settings table, figures embedded as data URIs, and the
campaign sections of ``firefly demo``'s index.  The page reads at a laptop's width: tables scroll
inside their box rather than widen the page, figures shrink to fit.
"""

from __future__ import annotations

import html
from collections.abc import Mapping, Sequence

from firefly_vlp.analysis.evaluate import (
    CampaignResult,
)
from firefly_vlp.log import FlightLog
from firefly_vlp.report.figures import ReportFigure, slug
from firefly_vlp.report.tables import flights_markdown, markdown_table_html


def settings_html(settings: Mapping[str, str]) -> str:
    rows = "".join(
        f"<tr><th>{html.escape(k)}</th><td>{html.escape(v)}</td></tr>" for k, v in settings.items()
    )
    return f'<table class="settings"><tbody>{rows}</tbody></table>'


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


def figure_html(f: ReportFigure, uri: str, *, prefix: str = "", svg: bool = True) -> str:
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


def campaign_html(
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
    flight_figures_command: str | None = None,
) -> str:
    """A campaign's page; ``flight_figures_command``: the per-flight figures were not drawn, and
    this command draws them (said on the page instead of the per-flight sections)."""
    flight_ids = [f"flight-{k + 1:02d}-{slug(log.name)}" for k, log in enumerate(logs)]
    drawn = flight_figures_command is None
    nav = "".join(f'<a href="#{flight_ids[k]}">{html.escape(log.name)}</a>' for k, log in enumerate(logs))
    parts = [
        f"<h1>{html.escape(title)}</h1>",
        f"<p>{len(logs)} flight(s), methods: {html.escape(', '.join(result.summary['method']))}."
        ' Files: <a href="table.md">table.md</a> · <a href="flights.md">flights.md</a> · '
        '<a href="summary.csv">summary.csv</a> · <a href="flights.csv">flights.csv</a></p>',
        *([f"<nav>{nav}</nav>"] if drawn else []),
        "<h2>Summary</h2>",
        summary_html(summary_table, note),
        "<h2>Settings</h2>",
        settings_html(settings),
        "<h2>Per flight</h2>",
        markdown_table_html(flights_markdown(result.flights)),
        "<h2>All flights</h2>",
    ]
    parts += [figure_html(f, uris[f.name]) for f in figures if f.flight_index is None]
    if not drawn:
        command = html.escape(str(flight_figures_command))
        parts.append(
            "<p>Each flight's figures (height, error against time, received power against the model, "
            f"trajectory) are left out here to keep this quick: <code>{command}</code> draws them.</p>"
        )
    for k, log in enumerate(logs if drawn else ()):
        parts.append(f'<h2 id="{flight_ids[k]}">Flight {html.escape(log.name)}</h2>')
        parts += [figure_html(f, uris[f.name], svg=per_flight_svg) for f in figures if f.flight_index == k]
    return html_page(title, "\n".join(parts))

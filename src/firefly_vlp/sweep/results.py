"""A sweep's results: one table (Parquet and CSV), error against each parameter, the report.

The table holds one row per point, repeat and method: the parameters (lists and tables as
JSON text), the point's id and seed, every statistic of ``summary.csv``, the seconds spent
simulating and evaluating, and the status (``ok`` or ``failed`` with its error).  Its figures
plot, for each swept parameter, the mean error of each method against the parameter's values,
averaged over every other parameter and repeat (bars: the standard deviation of the points'
mean errors).  The report is the campaign report's page (:mod:`firefly_vlp.report`): settings,
a per-method summary, the figures.
"""

from __future__ import annotations

import base64
import io
from pathlib import Path

import numpy as np
import pandas as pd

from firefly_vlp.errors import InputError
from firefly_vlp.io.outputs import check_output, write_file
from firefly_vlp.report.figures import ReportFigure, slug
from firefly_vlp.report.figures import new_figure as _new_figure
from firefly_vlp.report.figures import render_figure as _render
from firefly_vlp.report.html import figure_html as _figure_html
from firefly_vlp.report.html import html_page
from firefly_vlp.report.html import settings_html as _settings_html
from firefly_vlp.report.tables import markdown_table_html, settings_markdown
from firefly_vlp.sweep.spec import SweepSpec
from firefly_vlp.sweep.store import stored_record

#: Columns that differ between two runs of the same point (wall-clock time), left out when two
#: tables are compared for reproducibility.
TIMING_COLUMNS = ("us_per_fix", "simulate_s", "evaluate_s")


def collect(spec: SweepSpec, folder: str | Path) -> pd.DataFrame:
    """The sweep's table from the stored points, in point and repeat order (unfinished points
    have no rows)."""
    rows = []
    for point in spec.all_points():
        record = stored_record(Path(folder), point)
        if record is not None:
            rows.extend(record["rows"])
    if not rows:
        raise InputError(f"{folder}: no finished point of sweep {spec.name!r}")
    table = pd.DataFrame(rows)
    for column in table.columns:  # true/false with a failed point's gap: a nullable boolean
        values = table[column].dropna()
        if table[column].dtype == object and len(values) and all(isinstance(v, bool) for v in values):
            table[column] = table[column].astype("boolean")
    return table


def summary_table(spec: SweepSpec, table: pd.DataFrame) -> str:
    """Markdown: per method, the points scored and failed and the spread of their mean errors."""
    lines = [
        "| method | points ok | failed | mean error (cm), median over points | best (cm) | worst (cm) |",
        "|---|---|---|---|---|---|",
    ]
    for method in spec.methods:
        rows = table[table["method"] == method]
        ok = rows[rows["status"] == "ok"]["mean_m"].to_numpy(dtype=float)
        cells = [method, str(len(ok)), str(int((rows["status"] != "ok").sum()))]
        cells += [f"{100 * f(ok):.2f}" if len(ok) else "-" for f in (np.median, np.min, np.max)]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def parameter_figures(spec: SweepSpec, table: pd.DataFrame) -> list[ReportFigure]:
    """One figure per swept parameter: each method's mean error against its values."""
    figures = []
    ok = table[table["status"] == "ok"]
    for parameter in spec.parameters:
        name = parameter.name
        fig = _new_figure(6.0, 3.6)
        ax = fig.add_subplot()
        numeric = pd.api.types.is_numeric_dtype(ok[name]) if name in ok else False
        for method in spec.methods:
            rows = ok[ok["method"] == method]
            if rows.empty:
                continue
            grouped = rows.groupby(name, sort=True)["mean_m"]
            mean, std = grouped.mean(), grouped.std().fillna(0.0)
            x = mean.index.to_numpy() if numeric else np.arange(len(mean))
            ax.errorbar(
                x, 100 * mean.to_numpy(), yerr=100 * std.to_numpy(), marker="o", capsize=3, label=method
            )
            if not numeric:
                ax.set_xticks(np.arange(len(mean)), [str(v)[:24] for v in mean.index], rotation=20)
        if numeric and parameter.log:
            ax.set_xscale("log")
        ax.set_xlabel(name)
        ax.set_ylabel("mean 3D error (cm)")
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend()
        figures.append(
            ReportFigure(
                name=f"error_vs_{slug(name)}",
                caption=f"Mean error against {name}, over every other parameter and repeat (bars: std).",
                flight_index=None,
                figure=fig,
            )
        )
    return figures


def _settings(spec: SweepSpec, table: pd.DataFrame) -> dict[str, str]:
    ranges = []
    for p in spec.parameters:
        ranges.append(
            f"{p.name}: {len(p.values)} values" if p.values else f"{p.name}: {p.low:g} to {p.high:g}"
        )
    return {
        "sweep": spec.name,
        "scenario": spec.scenario,
        "methods": ", ".join(spec.methods),
        "sampling": spec.sampling + (f", {spec.points} points" if spec.points else ""),
        "repeats": str(spec.repeats),
        "seed": str(spec.seed),
        "parameters": "; ".join(ranges),
        "rows": f"{len(table)} ({int((table['status'] != 'ok').sum())} failed)",
    }


def write_results(spec: SweepSpec, folder: str | Path) -> list[Path]:
    """Write ``results.parquet``, ``results.csv``, ``summary.md``, ``figures/`` and ``index.html``
    into the sweep's folder (:func:`~firefly_vlp.sweep.store.open_sweep_folder`'s, whose
    manifest lists them as its own), each whole, replacing an earlier run's."""
    folder = Path(folder)
    table = collect(spec, folder)
    settings = _settings(spec, table)
    summary = summary_table(spec, table)
    figures = parameter_figures(spec, table)
    files: dict[Path, str | bytes] = {}
    uris = {}
    for f in figures:
        png, svg = _render(f.figure)
        files[folder / "figures" / f"{f.name}.png"] = png
        if svg is not None:
            files[folder / "figures" / f"{f.name}.svg"] = svg
        uris[f.name] = "data:image/png;base64," + base64.b64encode(png).decode("ascii")
    parquet = io.BytesIO()
    table.to_parquet(parquet, engine="pyarrow", index=False)
    files[folder / "results.parquet"] = parquet.getvalue()
    files[folder / "results.csv"] = table.to_csv(index=False, float_format="%.6g")
    files[folder / "summary.md"] = f"# Sweep {spec.name}\n\n{settings_markdown(settings)}\n{summary}"
    body = [
        f"<h1>Sweep {spec.name}</h1>",
        '<p>Files: <a href="results.parquet">results.parquet</a> · <a href="results.csv">results.csv</a> · '
        '<a href="summary.md">summary.md</a></p>',
        "<h2>Settings</h2>",
        _settings_html(settings),
        "<h2>Summary</h2>",
        markdown_table_html(summary),
        "<h2>Error against each parameter</h2>",
        *[_figure_html(f, uris[f.name]) for f in figures],
    ]
    files[folder / "index.html"] = html_page(f"firefly-vlp sweep {spec.name}", "\n".join(body))
    (folder / "figures").mkdir(exist_ok=True)
    for path in files:  # every target checked before any is written (a file, not a folder or link)
        check_output(path, "file", force=True)
    for path, data in files.items():
        write_file(path, data, force=True)
    tables = [folder / name for name in ("results.parquet", "results.csv", "summary.md", "index.html")]
    return [*tables, *(p for p in files if p not in tables)]


__all__ = ["TIMING_COLUMNS", "collect", "parameter_figures", "summary_table", "write_results"]

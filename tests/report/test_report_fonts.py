"""A report draws with the default sans font alone: no mathtext, so no ``findfont`` line on stderr.

matplotlib's default log-axis labels (``2×10¹``) are mathtext, whose layout loads the STIX and
Computer Modern fonts matplotlib ships.  Where its font list lacks them (a font cache written by
another matplotlib install) each figure then printed ``findfont: Font family ['STIXGeneral'] not
found. Falling back to DejaVu Sans.``: 21 lines per ``firefly demo``.  Those are log records of
the ``matplotlib`` logger, not Python warnings, so ``filterwarnings = error`` never saw them.
"""

from __future__ import annotations

import logging
from collections.abc import Iterator
from typing import Any

import pytest

pytest.importorskip("matplotlib", reason="the report needs the plot extra (matplotlib)")

from matplotlib import font_manager, mathtext

from firefly_vlp.analysis.ambiguity import height_ambiguity
from firefly_vlp.analysis.consistency import consistency
from firefly_vlp.analysis.crlb import crlb_map
from firefly_vlp.analysis.evaluate import evaluate
from firefly_vlp.log import FlightLog
from firefly_vlp.report.figures import bounds_figures, campaign_figures, new_figure, render_figure
from firefly_vlp.report.plots_consistency import plot_nees_vs_time
from firefly_vlp.report.plots_flight import plot_power_vs_model
from firefly_vlp.testbed import Testbed


@pytest.fixture
def without_math_fonts(monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    """matplotlib's font list without its STIX and Computer Modern fonts, as this machine's
    stale font cache had it; font look-ups cached under it are forgotten afterwards."""
    kept = [f for f in font_manager.fontManager.ttflist if not f.name.startswith(("STIX", "cm"))]
    monkeypatch.setattr(font_manager.fontManager, "ttflist", kept)
    font_manager.FontManager._findfont_cached.cache_clear()
    yield
    monkeypatch.undo()
    font_manager.FontManager._findfont_cached.cache_clear()


def test_a_reports_figures_use_no_mathtext_and_log_no_font_warning(
    synthetic_log: FlightLog,
    without_math_fonts: None,
    monkeypatch: pytest.MonkeyPatch,
    caplog: pytest.LogCaptureFixture,
) -> None:
    """``firefly demo``'s figures (a campaign's all-flight ones) and every other figure with a log
    axis: each flight's NEES over time and received power, the bounds' log colour bar."""
    parsed: list[str] = []
    parse = mathtext.MathTextParser.parse

    def recording_parse(self: mathtext.MathTextParser, s: str, *args: Any, **kwargs: Any) -> Any:
        parsed.append(s)
        return parse(self, s, *args, **kwargs)

    monkeypatch.setattr(mathtext.MathTextParser, "parse", recording_parse)
    logs = [synthetic_log]
    result = evaluate(logs, ["fusion", "indirect-h-fast"], baseline="indirect-h-fast")
    figures = [f.figure for f in campaign_figures(logs, result.estimates, result, per_flight=False)]
    assert len(figures) == 4  # with the NEES per flight (log axis): fusion gives σ
    nees = consistency(result.estimates["fusion"][0], synthetic_log)
    assert nees is not None
    figures.append(new_figure(8.0, 3.4))
    plot_nees_vs_time(figures[-1].add_subplot(), synthetic_log, {"fusion": nees})
    figures.append(new_figure(8.0, 3.8))
    plot_power_vs_model(figures[-1].add_subplot(), synthetic_log)
    crlb = crlb_map(Testbed.paper(), 1.3, grid_step_m=0.25)
    figures += [
        f.figure for f in bounds_figures(crlb, height_ambiguity(Testbed.paper(), 1.3, grid_step_m=0.5))[:1]
    ]
    assert sum(ax.get_yscale() == "log" for fig in figures for ax in fig.axes) == 4
    with caplog.at_level(logging.WARNING, logger="matplotlib"):
        for k, fig in enumerate(figures):
            render_figure(fig, svg=k < 4)  # the SVG backend lays text out as the PNG's does
    assert parsed == []
    assert [r.getMessage() for r in caplog.records if r.name.startswith("matplotlib")] == []

"""The report (firefly_vlp.report): files, tables, atomic writing, and a real headless browser.

The browser tests open ``index.html`` in Debian's Chromium (skipped with the reason where
``/usr/bin/chromium`` is absent; ``.ci/run`` installs it).  The page carries its own check: on
load it sets ``data-report="ok"`` on ``<html>`` when every image reports ``complete`` with a
natural width and no error event was seen; ``--dump-dom`` after a virtual-time budget reads it
back.  Console messages (``--enable-logging=stderr``) must be absent: the page logs nothing.
"""

from __future__ import annotations

import re
import subprocess
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

pytest.importorskip("matplotlib", reason="the report needs the plot extra (matplotlib)")

from matplotlib.figure import Figure

from firefly_vlp.analysis.ambiguity import height_ambiguity
from firefly_vlp.analysis.crlb import crlb_map
from firefly_vlp.analysis.evaluate import CampaignResult, evaluate, markdown_table
from firefly_vlp.errors import InputError
from firefly_vlp.flight import PaperRoute
from firefly_vlp.localize import Estimates
from firefly_vlp.log import FlightLog
from firefly_vlp.report import figures as report_figures
from firefly_vlp.report import write as report_write
from firefly_vlp.simulate.direct_readings import DirectReadings
from firefly_vlp.simulate.simulator import SimulationParams, simulate_flight
from firefly_vlp.testbed import Testbed

#: The paper's testbed read by the direct-readings receiver (no receiver chain).
PAPER_DIRECT = SimulationParams(testbed=Testbed.paper(), receiver=DirectReadings())


CHROMIUM = Path("/usr/bin/chromium")
METHODS = ("firefly", "indirect-h-fast")
SETTINGS = {"flights": "synthetic seed 0", "calibration": "no calibration", "note": "<b>escaped</b> & shown"}
HEADLESS_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
)

needs_chromium = pytest.mark.skipif(
    not CHROMIUM.is_file(), reason=f"{CHROMIUM} not found (apt-get install chromium; .ci/run installs it)"
)


Campaign = tuple[list[FlightLog], dict[str, list[Estimates]], CampaignResult]


@pytest.fixture(scope="module")
def campaign() -> Campaign:
    logs = [simulate_flight(PAPER_DIRECT, PaperRoute(), np.random.default_rng(0), name="synthetic")]
    result = evaluate(logs, METHODS, baseline="indirect-h-fast")
    return logs, result.estimates, result


@pytest.fixture(scope="module")
def written(campaign: Campaign, tmp_path_factory: pytest.TempPathFactory) -> Path:
    logs, estimates, result = campaign
    return report_write.write_report(
        logs, estimates, result, SETTINGS, tmp_path_factory.mktemp("out") / "report"
    )


@pytest.fixture(scope="module")
def bounds_written(tmp_path_factory: pytest.TempPathFactory) -> Path:
    testbed = Testbed.paper()
    crlb, amb = crlb_map(testbed, 1.3, grid_step_m=0.1), height_ambiguity(testbed, 1.3, grid_step_m=0.2)
    folder = tmp_path_factory.mktemp("out") / "bounds"
    return report_write.write_bounds_report(crlb, amb, {"testbed": "paper", "height": "1.3 m"}, folder)


def _chromium(tmp: Path, *args: str) -> subprocess.CompletedProcess[str]:
    command = [str(CHROMIUM), *HEADLESS_FLAGS, f"--user-data-dir={tmp / 'chromium-profile'}", *args]
    return subprocess.run(command, capture_output=True, text=True, timeout=90, check=False)


def _load(page: Path, tmp: Path, *flags: str) -> tuple[str, list[str]]:
    """The DOM after loading ``page`` (5 s of virtual time) and the console lines on stderr."""
    run = _chromium(
        tmp,
        "--enable-logging=stderr",
        "--v=0",
        "--virtual-time-budget=5000",
        *flags,
        "--dump-dom",
        page.as_uri(),
    )
    assert run.returncode == 0, run.stderr[-2000:]
    return run.stdout, [line for line in run.stderr.splitlines() if ":CONSOLE" in line]


def _html_attribute(dom: str, name: str) -> str:
    match = re.search(rf'<html[^>]*\s{name}="([^"]*)"', dom)
    assert match, f"no {name} on <html> in {dom[:300]!r}"
    return match.group(1)


def test_report_holds_every_figure_table_and_setting(written: Path, campaign: Campaign) -> None:
    logs, _, result = campaign
    names = ["mean_error", "error_cdf", "error_vs_tilt"]
    names += [f"01-synthetic_{kind}" for kind in ("height", "error", "power", "trajectory")]
    for name in names:
        assert (written / "figures" / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert b"<svg" in (written / "figures" / f"{name}.svg").read_bytes()[:2000]
    assert sorted(p.stem for p in (written / "figures").glob("*.png")) == sorted(names)
    summary = pd.read_csv(written / "summary.csv")
    assert list(summary["method"]) == list(METHODS)
    np.testing.assert_allclose(summary["mean_m"], result.summary["mean_m"], rtol=1e-5)
    flights = pd.read_csv(written / "flights.csv")
    np.testing.assert_allclose(flights["mean_m"], result.flights["mean_m"], rtol=1e-5)
    assert markdown_table(result) in (written / "table.md").read_text()
    page = (written / "index.html").read_text()
    assert page.count("<img ") == len(names)
    assert page.count('src="data:image/png;base64,') == len(names)
    assert "&lt;b&gt;escaped&lt;/b&gt; &amp; shown" in page and "<b>escaped</b>" not in page
    for key in SETTINGS:
        assert f"<th>{key}</th>" in page
    # Nothing from the network: no remote URL, no external style sheet or script.
    assert not re.search(r"""(src|href)=["']?(https?:)?//""", page)
    assert '<link rel="stylesheet"' not in page and "<script src" not in page
    assert (written / report_write.REPORT_MARKER).is_file()
    assert logs[0].name in page


@needs_chromium
@pytest.mark.parametrize("which", ["campaign", "bounds"])
def test_report_loads_in_headless_chromium_with_every_image(
    which: str, written: Path, bounds_written: Path, tmp_path: Path
) -> None:
    folder = written if which == "campaign" else bounds_written
    dom, console = _load(folder / "index.html", tmp_path)
    n_images = (folder / "index.html").read_text().count("<img ")
    assert n_images >= 3
    assert _html_attribute(dom, "data-images") == f"{n_images}/{n_images}"
    assert _html_attribute(dom, "data-errors") == "0"
    assert _html_attribute(dom, "data-report") == "ok"
    assert console == []


@needs_chromium
def test_the_page_check_catches_a_broken_image(written: Path, tmp_path: Path) -> None:
    # The negative control: the same page with one image's data cut short must report it.
    page = (written / "index.html").read_text()
    start = page.index('src="data:image/png;base64,') + len('src="data:image/png;base64,')
    broken = tmp_path / "broken.html"
    broken.write_text(page[:start] + "AAAA" + page[start + 5000 :])
    dom, _ = _load(broken, tmp_path)
    assert _html_attribute(dom, "data-report") == "broken"
    n_images = page.count("<img ")
    assert _html_attribute(dom, "data-images") == f"{n_images - 1}/{n_images}"


@pytest.fixture(scope="module")
def demo_written(campaign: Campaign, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A two-campaign report as ``firefly demo`` writes it: one plain, one with the paper's rows."""
    from firefly_vlp.analysis.paper import with_reference_rows

    _, _, result = campaign
    table = with_reference_rows(markdown_table(result), ["firefly"])
    pages = [
        report_write.CampaignPage(
            name="simulated", title="Simulated", result=result, settings=SETTINGS, note="A note."
        ),
        report_write.CampaignPage(
            name="real",
            title="Real",
            result=result,
            settings=SETTINGS,
            summary_table=table,
            note="Paper rows.",
        ),
    ]
    folder = tmp_path_factory.mktemp("out") / "demo"
    return report_write.write_campaigns_report(
        pages, folder, title="firefly-vlp demo", intro="Two campaigns."
    )


def test_campaigns_report_links_full_reports_and_shows_the_papers_rows(demo_written: Path) -> None:
    index = (demo_written / "index.html").read_text()
    for name in ("simulated", "real"):
        assert f'href="{name}/index.html"' in index
        sub = (demo_written / name / "index.html").read_text()
        assert sub.count("<img ") == 7
        # The demo's per-flight figures are PNG only; the all-flight ones PNG and SVG.
        assert not (demo_written / name / "figures" / "01-synthetic_height.svg").exists()
        assert (demo_written / name / "figures" / "mean_error.svg").is_file()
        assert 'href="figures/01-synthetic_height.svg"' not in sub
    assert index.count('<tr class="ref">') == 1 and "paper: firefly" in index
    assert index.index("Paper rows.") < index.index("paper: firefly")  # the note right above its table
    assert index.count("<img ") == 6 and 'href="real/figures/mean_error.svg"' in index
    assert (demo_written / report_write.REPORT_MARKER).is_file()


def test_a_campaign_without_its_flight_figures_names_the_command_that_draws_them(
    campaign: Campaign, tmp_path: Path
) -> None:
    """``firefly demo``'s pages: the all-flight figures and the per-flight table, no per-flight
    figure (most of the drawing time), and the command that draws them, escaped."""
    _, _, result = campaign
    command = "firefly evaluate a*.mat --report r/ && echo <done>"
    page = report_write.CampaignPage(
        name="quick", title="Quick", result=result, settings=SETTINGS, flight_figures_command=command
    )
    folder = report_write.write_campaigns_report([page], tmp_path / "demo", title="demo")
    sub = (folder / "quick" / "index.html").read_text()
    figures = sorted(p.name for p in (folder / "quick" / "figures").iterdir())
    drawn = [f"{n}.{e}" for n in ("mean_error", "error_cdf", "error_vs_tilt") for e in ("png", "svg")]
    assert figures == sorted(drawn)
    assert sub.count("<img ") == 3 and "<h2>Per flight</h2>" in sub and 'id="flight-' not in sub
    assert "firefly evaluate a*.mat --report r/ &amp;&amp; echo &lt;done&gt;" in sub
    assert "Per flight (the table)" in (folder / "index.html").read_text()


@needs_chromium
@pytest.mark.parametrize("width", [1400, 820])
def test_the_demo_report_loads_whole_and_fits_a_laptop_width(
    width: int, demo_written: Path, written: Path, bounds_written: Path, tmp_path: Path
) -> None:
    for page in (
        demo_written / "index.html",
        demo_written / "real" / "index.html",
        written / "index.html",
        bounds_written / "index.html",
    ):
        dom, console = _load(page, tmp_path, f"--window-size={width},2000")
        n_images = page.read_text().count("<img ")
        assert _html_attribute(dom, "data-report") == "ok", page
        assert _html_attribute(dom, "data-images") == f"{n_images}/{n_images}"
        assert int(_html_attribute(dom, "data-width")) <= width
        assert _html_attribute(dom, "data-overflow") == "0", page  # no horizontal scrolling
        assert _html_attribute(dom, "data-scrolled") == "0", page  # every table fits its box
        assert console == []


@needs_chromium
@pytest.mark.parametrize("width", [1400, 820])
def test_screenshot_of_the_report_is_not_blank(width: int, demo_written: Path, tmp_path: Path) -> None:
    shot = tmp_path / "report.png"
    run = _chromium(
        tmp_path,
        f"--screenshot={shot}",
        f"--window-size={width},2000",
        (demo_written / "index.html").as_uri(),
    )
    assert run.returncode == 0, run.stderr[-2000:]
    from matplotlib.image import imread

    pixels = imread(shot)[..., :3]
    assert pixels.shape[:2] == (2000, width)
    assert pixels.std() > 0.05  # text, tables and figures, not one colour
    rgb = np.rint(pixels.reshape(-1, 3) * 255).astype(np.int64)
    assert len(np.unique(rgb @ np.array([65536, 256, 1]))) > 50  # distinct colours


def test_report_replaces_its_previous_version_and_refuses_other_folders(
    campaign: Campaign, tmp_path: Path
) -> None:
    # The bounds report on a coarse grid: the same writer as the campaign's, a third the cost.
    testbed = Testbed.paper()
    crlb, amb = crlb_map(testbed, 1.0, grid_step_m=0.25), height_ambiguity(testbed, 1.0, grid_step_m=0.25)
    folder = tmp_path / "report"
    report_write.write_bounds_report(crlb, amb, {"run": "first"}, folder)
    report_write.write_bounds_report(crlb, amb, {"run": "second"}, folder)
    assert "second" in (folder / "index.html").read_text()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report"]  # no temporary left behind
    # A file the user added to our report makes the folder theirs: kept, unless forced.
    (folder / "notes.txt").write_text("mine")
    with pytest.raises(InputError, match=r"notes\.txt, which firefly-vlp did not write"):
        report_write.write_bounds_report(crlb, amb, {"run": "third"}, folder)
    assert (folder / "notes.txt").read_text() == "mine" and "second" in (folder / "index.html").read_text()
    report_write.write_bounds_report(crlb, amb, {"run": "forced"}, folder, force=True)
    assert not (folder / "notes.txt").exists() and "forced" in (folder / "index.html").read_text()

    logs, estimates, result = campaign
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "thesis.tex").write_text("precious")
    with pytest.raises(InputError, match="not a firefly report"):
        report_write.write_report(logs, estimates, result, {}, foreign)
    with pytest.raises(InputError, match="not a firefly report"):
        report_write.write_bounds_report(crlb, amb, {}, foreign)
    assert [p.name for p in foreign.iterdir()] == ["thesis.tex"]


def test_unwritable_or_invalid_folder_is_a_one_line_input_error(campaign: Campaign, tmp_path: Path) -> None:
    logs, estimates, result = campaign
    a_file = tmp_path / "a-file"
    a_file.write_text("x")
    for folder in (a_file / "report", a_file, Path("/proc/firefly-report")):
        with pytest.raises(InputError) as info:
            report_write.write_report(logs, estimates, result, {}, folder)
        assert "\n" not in str(info.value) and str(folder) in str(info.value)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a-file"]


def test_a_failure_midway_leaves_nothing(
    campaign: Campaign, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    logs, estimates, result = campaign
    calls: list[object] = []
    original = report_write.render_figure

    def render_then_fail(fig: Figure, svg: bool = True) -> tuple[bytes, bytes | None]:
        calls.append(fig)
        if len(calls) == 3:
            raise RuntimeError("disk full")
        return original(fig, svg)

    monkeypatch.setattr(report_write, "render_figure", render_then_fail)
    with pytest.raises(RuntimeError, match="disk full"):
        report_write.write_report(logs, estimates, result, {}, tmp_path / "report")
    assert list(tmp_path.iterdir()) == []


def test_inputs_that_do_not_match_are_input_errors(campaign: Campaign, tmp_path: Path) -> None:
    logs, estimates, result = campaign
    with pytest.raises(InputError, match="1 flights"):
        report_write.write_report(logs, {"firefly": estimates["firefly"] * 2}, result, {}, tmp_path / "r")
    with pytest.raises(InputError, match="str to str"):
        report_write.write_report(logs, estimates, result, {"seed": 0}, tmp_path / "r")
    with pytest.raises(InputError, match="no flights"):
        report_write.write_report([], {}, result, {}, tmp_path / "r")
    with pytest.raises(InputError, match="trajectory methods pso"):
        report_figures.campaign_figures(logs, estimates, result, trajectory_methods=["pso"])
    assert list(tmp_path.iterdir()) == []


def test_figures_render_to_the_same_bytes_twice(campaign: Campaign) -> None:
    logs, estimates, result = campaign
    first = report_figures.campaign_figures(logs, estimates, result)[0]
    again = report_figures.campaign_figures(logs, estimates, result)[0]
    assert report_figures.render_figure(first.figure) == report_figures.render_figure(again.figure)


def test_trajectory_shows_only_the_chosen_methods(campaign: Campaign) -> None:
    logs, estimates, result = campaign
    figures = report_figures.campaign_figures(logs, estimates, result, trajectory_methods=["firefly"])
    trajectory = next(f for f in figures if f.name.endswith("_trajectory"))
    labels = {line.get_label() for ax in trajectory.figure.axes for line in ax.get_lines()}
    assert "firefly" in labels and "indirect-h-fast" not in labels


def test_bounds_report_tables_match_the_maps(bounds_written: Path) -> None:
    crlb = pd.read_csv(bounds_written / "crlb.csv")
    expected = crlb_map(Testbed.paper(), 1.3, grid_step_m=0.1)
    np.testing.assert_allclose(crlb["crlb_3d_m"], expected.crlb_3d_m.ravel(), rtol=1e-5)
    amb = pd.read_csv(bounds_written / "ambiguity.csv")
    assert amb["ambiguous"].any() and not amb["ambiguous"].all()
    assert {"crlb_3d", "crlb_2d", "ambiguity"} == {p.stem for p in (bounds_written / "figures").glob("*.svg")}


def test_report_on_a_real_flight(flight_t2: FlightLog, tmp_path: Path) -> None:
    logs = [flight_t2]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        result = evaluate(logs, ["firefly"])
        estimates = result.estimates
        folder = report_write.write_report(logs, estimates, result, {"flight": "t2"}, tmp_path / "t2")
    page = (folder / "index.html").read_text()
    assert "logcurve_t2" in page and page.count("<img ") == 7
    # The height figure holds the truth and the estimate, both the flight's length.
    fig = next(
        f for f in report_figures.campaign_figures(logs, estimates, result) if f.name.endswith("_height")
    )
    lines = {line.get_label(): line for line in fig.figure.axes[0].get_lines()}
    assert len(lines["firefly"].get_xdata()) == len(flight_t2.power)
    assert flight_t2.truth is not None
    assert len(lines["ground truth"].get_xdata()) == len(flight_t2.truth)


def _cli_main_with(command: str) -> Callable[[Sequence[str] | None], int]:
    """``firefly_vlp.cli.main`` if the CLI has ``command`` (the bounds/--report patch), else skip."""
    from firefly_vlp import cli
    from firefly_vlp.cli.parser import build_parser

    parser = build_parser()
    commands = next(a for a in parser._actions if a.dest == "command").choices or {}
    if command not in commands or "--report" not in commands["evaluate"].format_usage():
        pytest.skip(f"the CLI has no `{command}` command or `evaluate --report` yet (issue 6 patch)")
    return cli.main


def test_cli_bounds_and_evaluate_report(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    main = _cli_main_with("bounds")
    out = tmp_path / "bounds"
    assert (
        main(["bounds", "--testbed", "paper", "--height", "1.2", "--grid-step", "0.25", "--out", str(out)])
        == 0
    )
    assert (out / "index.html").is_file() and "Indirect-H false heights" in capsys.readouterr().out
    assert main(["bounds", "--height", "2.5", "--out", str(tmp_path / "high")]) == 2
    assert "height_m" in capsys.readouterr().err and not (tmp_path / "high").exists()

    from firefly_vlp.io import write_flight

    flight = write_flight(
        simulate_flight(PAPER_DIRECT, PaperRoute(), np.random.default_rng(0)), tmp_path / "flight"
    )
    folder = tmp_path / "report"
    argv = ["evaluate", str(flight), "--method", "firefly", "--report", str(folder), "--quiet"]
    assert main(argv) == 0
    assert capsys.readouterr().out == ""
    assert (folder / "index.html").is_file() and (folder / "figures" / "error_cdf.svg").is_file()

"""The command line for people outside the repository: method lists, a closed pipe, numbers
without float noise, inline TOML arrays, warnings said once, fit quality and bound noise shown."""

from __future__ import annotations

import subprocess
import sys
import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from firefly_vlp.cli import main
from firefly_vlp.cli.common import check_methods
from firefly_vlp.errors import InputError
from firefly_vlp.flight import PaperRoute
from firefly_vlp.io import read_flight, write_estimates, write_flight
from firefly_vlp.io.toml_write import dumps
from firefly_vlp.localize import METHODS, get_localizer
from firefly_vlp.log import Stream
from firefly_vlp.simulate.direct_readings import DirectReadings
from firefly_vlp.simulate.simulator import SimulationParams, simulate_flight
from firefly_vlp.testbed import Testbed

#: The paper's testbed read by the direct-readings receiver (no receiver chain).
PAPER_DIRECT = SimulationParams(testbed=Testbed.paper(), receiver=DirectReadings())


@pytest.fixture(scope="module")
def flight_folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    log = simulate_flight(PAPER_DIRECT, PaperRoute(), np.random.default_rng(3), name="f1")
    return write_flight(log, tmp_path_factory.mktemp("flights") / "f1")


def test_method_lists_names_commas_and_all() -> None:
    assert check_methods(["all"]) == list(METHODS)
    assert check_methods(["fusion,firefly", "firefly", " pso "]) == ["fusion", "firefly", "pso"]
    assert check_methods(["firefly", "all"]) == list(dict.fromkeys(["firefly", *METHODS]))
    with pytest.raises(InputError, match="unknown method 'nope'"):
        check_methods(["firefly,nope"])
    with pytest.raises(InputError, match="empty method name"):
        check_methods(["firefly,"])


def test_locate_takes_one_method(
    flight_folder: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "e.csv"
    assert main(["locate", str(flight_folder), "--method", "firefly,pso", "--out", str(out)]) == 2
    assert "locate runs one method" in capsys.readouterr().err and not out.exists()


def test_a_closed_pipe_ends_quietly(flight_folder: Path) -> None:
    # `firefly evaluate … | head -1`: the reader has gone before the table is written.
    command = [
        sys.executable,
        "-m",
        "firefly_vlp",
        "evaluate",
        str(flight_folder),
        "--method",
        "indirect-h-fast",
    ]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert process.stdout is not None and process.stderr is not None
    process.stdout.close()  # the reader goes away at once
    err = process.stderr.read().decode()
    process.stderr.close()
    assert process.wait(timeout=120) == 141  # as a process ended by SIGPIPE
    assert err == "", err  # no BrokenPipeError traceback, no "Exception ignored" at exit


def test_numbers_are_written_without_float_noise(tmp_path: Path) -> None:
    log = simulate_flight(PAPER_DIRECT, PaperRoute(), np.random.default_rng(0))
    t = np.round(172.0 + 0.1 * np.arange(len(log.power)), 3)  # times as a log's ms clock gives them
    assert repr(float(t[1])) == "172.1" and f"{t[1]:.17g}" == "172.09999999999999"
    log = replace(log, power=Stream(t, log.power.values))
    folder = write_flight(log, tmp_path / "f")
    text = (folder / "power.csv").read_text()
    assert "\n172.1," in text and "172.09999" not in text
    assert read_flight(folder).power == log.power  # still exact
    est = get_localizer("indirect-h-fast").locate(log)
    lines = write_estimates(est, tmp_path / "e.csv").read_text().splitlines()
    assert lines[2].startswith("172.1,")


def test_flight_toml_writes_arrays_inline(flight_folder: Path) -> None:
    text = (flight_folder / "flight.toml").read_text()
    assert "room_m = [2.0, 2.0, 2.0]" in text
    assert "position_m = [0.25, 1.0, 0.0]" in text
    assert "[\n    2.0," not in text
    table = {"a": [1, 2], "m": [[1.0, 2.0], [3.0, 4.0]], "s": {"k": 'x"y', "t": [{"v": []}]}, "w k": True}
    assert tomllib.loads(dumps(table)) == table
    assert "m = [\n    [1.0, 2.0],\n    [3.0, 4.0],\n]" in dumps(table)


def test_calibrate_prints_and_stores_the_fit_quality(
    flight_folder: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "cal.toml"
    assert main(["calibrate", str(flight_folder), "--out", str(out), "--lambertian-only"]) == 0
    printed = capsys.readouterr()
    assert "± one standard error (Gauss-Newton)" in printed.out
    for i in range(1, 5):
        assert f"LED {i}: gain " in printed.out and "residual spread" in printed.out
    assert printed.out.count(" readings") == 4 and "one channel model, for every method" in printed.out
    table = tomllib.loads(out.read_text())
    assert len(table["fit"]) == 4 and table["fit"][0]["readings"] > 0
    assert "diffuse" not in printed.out and "diffuse_w" not in table["led"][0] and "model" not in table
    # By default: the Lambertian for the paper's methods and the pattern + diffuse fit for fusion's.
    assert main(["calibrate", str(flight_folder), "--out", str(out), "--force"]) == 0
    printed = capsys.readouterr()
    assert printed.out.count(" readings") == 8 and "2 channel models" in printed.out
    assert "Lambertian (gains and orders), for firefly, indirect-h, indirect-h-fast, pso:" in printed.out
    assert ", for fusion, fusion-smoother:" in printed.out
    table = tomllib.loads(out.read_text())
    assert "diffuse_w" not in table["led"][0] and [m["name"] for m in table["model"]] == ["pattern-diffuse"]
    assert all({"diffuse_w", "pattern_shape"} <= set(led) for led in table["model"][0]["led"])
    assert len(table["model"][0]["fit"]) == 4
    # --lambertian-only with a fit of another kind: one clear line, exit 2, the file untouched.
    before = out.read_bytes()
    assert (
        main(
            ["calibrate", str(flight_folder), "--out", str(out), "--lambertian-only", "--diffuse", "--force"]
        )
        == 2
    )
    assert "--lambertian-only" in capsys.readouterr().err and out.read_bytes() == before
    # --diffuse: each LED's diffuse term (channel eq. 1b) fitted, printed and stored too.
    assert main(["calibrate", str(flight_folder), "--out", str(out), "--diffuse", "--force"]) == 0
    printed = capsys.readouterr()
    assert printed.out.count(" µW, residual spread") == 4 and "diffuse " in printed.out
    table = tomllib.loads(out.read_text())
    assert all(led["diffuse_w"] >= 0 for led in table["led"]) and "diffuse_se_w" in table["fit"][0]
    # --pattern: each LED's pattern shoulder (channel led_pattern) fitted, printed and stored too.
    assert main(["calibrate", str(flight_folder), "--out", str(out), "--pattern", "--force"]) == 0
    printed = capsys.readouterr()
    assert printed.out.count("pattern shoulder ") == 4 and "diffuse " not in printed.out
    table = tomllib.loads(out.read_text())
    assert all("pattern_shape" in led and "diffuse_w" not in led for led in table["led"])


def test_bounds_states_its_noise_and_adds_the_model_error_bound(
    flight_folder: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cal = tmp_path / "cal.toml"
    assert main(["calibrate", str(flight_folder), "--out", str(cal)]) == 0
    capsys.readouterr()
    out = tmp_path / "bounds"
    argv = ["bounds", "--height", "1.2", "--grid-step", "0.25", "--calibration", str(cal), "--out", str(out)]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "receiver's limit, noise included: shot + thermal noise" in printed
    assert "with model error: log-power spread" in printed and str(cal) in printed
    medians = {
        line.split(":")[0]: float(line.split(": ")[-1].split(" / ")[0])
        for line in printed.splitlines()
        if "median / max" in line
    }
    # The model error dwarfs the receiver's noise: the bound that applies to real LEDs is far above.
    assert medians["CRLB 2D, height known with model error"] > 100 * medians["CRLB 2D, height known"]
    assert {"crlb_3d_model", "crlb_2d_model"} <= {p.stem for p in (out / "figures").glob("*.png")}


def test_trailing_rows_are_said_by_convert_only(
    flights_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    t1 = str(flights_dir / "logcurve_t1.mat")
    assert main(["locate", t1, "--method", "indirect-h-fast", "--out", str(tmp_path / "e.csv")]) == 0
    assert capsys.readouterr().err == ""
    assert main(["convert", t1, str(tmp_path / "t1")]) == 0
    err = capsys.readouterr().err.splitlines()
    assert err == [
        "firefly: warning: stream logcurve_t1.mat:axayaz: dropped 1 trailing row(s) without a time stamp"
    ]

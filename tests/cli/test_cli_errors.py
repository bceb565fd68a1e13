"""The ``firefly`` command on bad input: exit 2, one error line, no traceback, nothing written.

And on awkward but valid input (epochs with fewer than three usable LEDs), and its outputs.
"""

from __future__ import annotations

import csv
import io
import subprocess
import sys
import tomllib
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import scipy.io
import tomli_w

from conftest import expected_data_warnings
from firefly_vlp.cli import main
from firefly_vlp.io import write_flight
from firefly_vlp.io.canonical import METADATA
from firefly_vlp.io.outputs import OUTPUT_MARKER
from firefly_vlp.log import FlightLog, Stream

# pandas 3 deprecates read_csv(float_precision=...), which the canonical reader passes: a known
# source bug recorded in test_io.py; under filterwarnings=error it would raise inside main().

FAST = "indirect-h-fast"
SUMMARY_COLUMNS = ["method", "mean_m", "median_m", "max_m", "std_m", "height_mae_m", "evals_per_fix"]


def snapshot(root: Path) -> dict[str, tuple[bytes | None, int]]:
    """Every path under ``root`` with its bytes (files) and modification time."""
    return {
        str(p.relative_to(root)): (p.read_bytes() if p.is_file() else None, p.stat().st_mtime_ns)
        for p in sorted(root.rglob("*"))
    }


def assert_one_error_line(status: int, out: str, err: str) -> None:
    assert status == 2, err
    assert out == ""
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("firefly: error: "), err
    assert "Traceback" not in err


def _edit_meta(folder: Path, edit: Callable[[dict], None]) -> None:
    meta = tomllib.loads((folder / METADATA).read_text())
    edit(meta)
    (folder / METADATA).write_text(tomli_w.dumps(meta))


# --- bad inputs, each built under tmp_path -----------------------------------------------------


def missing_mat(tmp: Path, log: FlightLog) -> Path:
    return tmp / "no-such-flight.mat"


def missing_folder(tmp: Path, log: FlightLog) -> Path:
    return tmp / "no-such-flight"


def text_file(tmp: Path, log: FlightLog) -> Path:
    path = tmp / "notes.txt"
    path.write_text("time,x,y,z\n1,2,3,4\n")
    return path


def junk_mat(tmp: Path, log: FlightLog) -> Path:
    path = tmp / "junk.mat"
    path.write_bytes(b"\x00\xffnot a MATLAB file\x13\x37" * 20)
    return path


def mat_without_tables(tmp: Path, log: FlightLog) -> Path:
    path = tmp / "calibration.mat"
    scipy.io.savemat(path, {"M1": np.arange(12.0).reshape(3, 4)})
    return path


def folder_without_metadata(tmp: Path, log: FlightLog) -> Path:
    folder = write_flight(log, tmp / "flight")
    (folder / METADATA).unlink()
    return folder


def non_monotonic_time(tmp: Path, log: FlightLog) -> Path:
    folder = write_flight(log, tmp / "flight")
    rows = list(csv.reader(io.StringIO((folder / "power.csv").read_text())))
    rows[10], rows[11] = rows[11], rows[10]
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerows(rows)
    (folder / "power.csv").write_text(buf.getvalue())
    return folder


def pt_w(value: float) -> Callable[[Path, FlightLog], Path]:
    def build(tmp: Path, log: FlightLog) -> Path:
        folder = write_flight(log, tmp / "flight")
        _edit_meta(folder, lambda m: m["testbed"]["leds"][2].__setitem__("pt_w", value))
        return folder

    return build


BAD_INPUTS = {
    "missing-mat": missing_mat,
    "missing-folder": missing_folder,
    "txt-file": text_file,
    "junk-mat": junk_mat,
    "mat-without-tables": mat_without_tables,
    "folder-without-flight-toml": folder_without_metadata,
    "non-monotonic-time": non_monotonic_time,
    "pt_w-zero": pt_w(0),
    "pt_w-negative": pt_w(-1),
}
EXPECTED_MESSAGE = {
    "missing-mat": "no such file",
    "missing-folder": "no such file",
    "txt-file": "not a flight",
    "junk-mat": "not a readable MATLAB file",
    "mat-without-tables": "missing table(s) xyzrpy, pr1234, axayaz, asl",
    "folder-without-flight-toml": "no flight.toml",
    "non-monotonic-time": "not strictly increasing",
    "pt_w-zero": "pt_w must be positive, got 0",
    "pt_w-negative": "pt_w must be positive, got -1",
}


def command(name: str, flight: Path, tmp: Path) -> list[str]:
    return {
        "convert": ["convert", str(flight), str(tmp / "out-flight")],
        "locate": ["locate", str(flight), "--method", FAST, "--out", str(tmp / "out.csv")],
        "evaluate": ["evaluate", str(flight), "--method", FAST, "--out", str(tmp / "out-dir")],
    }[name]


@pytest.mark.parametrize("cmd", ["convert", "locate", "evaluate"])
@pytest.mark.parametrize("case", list(BAD_INPUTS))
def test_bad_flight_gives_one_error_line_and_writes_nothing(
    case: str, cmd: str, synthetic_log: FlightLog, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    inputs = tmp_path / "in"
    inputs.mkdir()
    flight = BAD_INPUTS[case](inputs, synthetic_log)
    before = snapshot(tmp_path)
    status = main(command(cmd, flight, tmp_path))
    out, err = capsys.readouterr()
    assert_one_error_line(status, out, err)
    assert EXPECTED_MESSAGE[case] in err
    assert snapshot(tmp_path) == before  # input untouched, no output, no temporary left behind


@pytest.fixture
def good_flight(synthetic_log: FlightLog, tmp_path: Path) -> Path:
    """A valid canonical flight under ``tmp_path/in``."""
    (tmp_path / "in").mkdir()
    return write_flight(synthetic_log, tmp_path / "in" / "flight")


@pytest.mark.parametrize(
    "argv",
    [
        pytest.param(
            ["locate", "{flight}", "--method", "nope", "--out", "{tmp}/out.csv"], id="locate-method"
        ),
        pytest.param(
            ["evaluate", "{flight}", "--method", "nope", "--out", "{tmp}/out"], id="evaluate-method"
        ),
        pytest.param(
            ["evaluate", "{flight}", "--method", FAST, "--method", "Firefly", "--out", "{tmp}/out"],
            id="evaluate-second-method",
        ),
        pytest.param(
            ["locate", "{flight}", "--method", FAST, "--out", "{tmp}/no/such/out.csv"], id="locate-out"
        ),
    ],
)
def test_bad_option_gives_one_error_line_and_writes_nothing(
    argv: list[str], good_flight: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    before = snapshot(tmp_path)
    status = main([a.format(flight=good_flight, tmp=tmp_path) for a in argv])
    out, err = capsys.readouterr()
    assert_one_error_line(status, out, err)
    assert "unknown method" in err or "does not exist" in err
    assert snapshot(tmp_path) == before


def test_evaluate_without_ground_truth_gives_one_error_line(
    synthetic_log: FlightLog, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    flight = write_flight(replace(synthetic_log, truth=None), tmp_path / "flight")
    before = snapshot(tmp_path)
    status = main(["evaluate", str(flight), "--method", FAST, "--out", str(tmp_path / "out")])
    out, err = capsys.readouterr()
    assert_one_error_line(status, out, err)
    assert "no ground truth" in err
    assert snapshot(tmp_path) == before


def test_convert_refuses_an_existing_output_folder(
    good_flight: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    target = tmp_path / "taken"
    target.mkdir()
    (target / "mine.txt").write_text("keep me")
    before = snapshot(tmp_path)
    status = main(["convert", str(good_flight), str(target)])
    out, err = capsys.readouterr()
    assert_one_error_line(status, out, err)
    assert snapshot(tmp_path) == before


@pytest.mark.parametrize("case", ["missing-mat", "non-monotonic-time"])
def test_error_from_a_real_process_has_no_traceback(
    case: str, synthetic_log: FlightLog, tmp_path: Path
) -> None:
    inputs = tmp_path / "in"
    inputs.mkdir()
    flight = BAD_INPUTS[case](inputs, synthetic_log)
    before = snapshot(tmp_path)
    run = subprocess.run(
        [sys.executable, "-m", "firefly_vlp", *command("locate", flight, tmp_path)],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
        cwd=tmp_path,
    )
    assert_one_error_line(run.returncode, run.stdout, run.stderr)
    assert EXPECTED_MESSAGE[case] in run.stderr
    assert snapshot(tmp_path) == before


# --- too few usable LEDs: held estimates, no crash ---------------------------------------------


@pytest.mark.parametrize("method", [FAST, "firefly"])
def test_locate_holds_the_last_fix_where_fewer_than_three_leds_are_usable(
    method: str, synthetic_log: FlightLog, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    power = synthetic_log.power.values.copy()
    none, held = slice(0, 6), slice(100, 112)
    power[none, 0] = np.nan  # no reading at all before the first fix ...
    power[none, 3] = 0.0
    power[held, 1] = np.nan  # ... and two LEDs lost mid-flight
    power[held, 2] = 0.0
    log = replace(synthetic_log, power=Stream(synthetic_log.power.t_s, power))
    flight = write_flight(log, tmp_path / "flight")
    out_csv = tmp_path / "estimates.csv"

    assert main(["locate", str(flight), "--method", method, "--out", str(out_csv)]) == 0
    out, err = capsys.readouterr()
    assert err == ""
    table = pd.read_csv(out_csv, keep_default_na=False, na_values={c: [""] for c in ("x_m", "y_m", "z_m")})
    counts = {name: int(np.sum(table["status"] == name)) for name in ("ok", "degraded", "held", "none")}
    summary = ", ".join(f"{name} {n}" for name, n in counts.items() if n)
    assert out.strip() == f"wrote {out_csv}: {len(power)} estimates by {method} ({summary})"
    assert counts["none"] == none.stop - none.start

    assert list(table.columns[:4]) == ["t_s", "x_m", "y_m", "z_m"]
    assert np.array_equal(table["t_s"].to_numpy(), log.power.t_s)  # one row per power epoch
    status = table["status"].to_numpy(str)
    xyz = table[["x_m", "y_m", "z_m"]].to_numpy(float)
    expected = np.full(len(power), "ok", dtype=object)
    expected[none], expected[held] = "none", "held"
    # A fresh fix may be "degraded" (Firefly's barometer screen holding a dip out), and during
    # the spin-up dip before take-off (2.3-4 s) Firefly's height, following the barometer down,
    # gives fixes that explain nothing: held too.
    dip = (log.power.t_s > 2.3) & (log.power.t_s < 4.0)
    seen = np.where(status == "degraded", "ok", status)
    seen = np.where(dip & (seen == "held"), "ok", seen)
    assert list(seen) == list(expected)
    assert np.all(table["n_leds"].to_numpy()[none] == 2) and np.all(table["n_leds"].to_numpy()[held] == 2)
    assert np.all(np.isnan(xyz[none]))
    assert np.all(np.isfinite(xyz[none.stop :]))
    assert np.array_equal(xyz[held], np.repeat(xyz[held.start - 1][None], held.stop - held.start, axis=0))


# --- real flights: the estimates file and the evaluation folder -------------------------------


def test_locate_real_flight_writes_one_row_per_power_epoch(
    flight_t2: FlightLog, flights_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out_csv = tmp_path / "t2.csv"
    flight = flights_dir / "logcurve_t2.mat"
    assert main(["locate", str(flight), "--method", FAST, "--out", str(out_csv)]) == 0
    out, err = capsys.readouterr()
    assert err == "" and out.startswith(f"wrote {out_csv}: {len(flight_t2.power)} estimates")
    text = out_csv.read_text()
    assert text.splitlines()[0].startswith("t_s,x_m,y_m,z_m")
    table = pd.read_csv(out_csv)
    assert len(table) == len(flight_t2.power)
    assert np.array_equal(table["t_s"].to_numpy(), flight_t2.power.t_s)
    assert np.all(np.diff(table["t_s"].to_numpy()) > 0)
    assert np.all(np.isfinite(table[["x_m", "y_m", "z_m"]].to_numpy()))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t2.csv"]  # no temporary left behind


def test_evaluate_real_flights_writes_summary_flights_and_table(
    flights_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out_dir = tmp_path / "results"
    flights = [str(flights_dir / f"logcurve_{f}.mat") for f in ("t1", "t2")]
    assert main(["evaluate", *flights, "--method", FAST, "--out", str(out_dir)]) == 0
    out, err = capsys.readouterr()
    # t1's timeless trailing row loses nothing: only `convert` says so (issue 18), not evaluate.
    assert expected_data_warnings("t1") and err == ""
    assert out.startswith("2 flight(s)")
    written = sorted(p.name for p in out_dir.iterdir())
    assert written == sorted([OUTPUT_MARKER, "flights.csv", "summary.csv", "table.md"])

    summary_text = (out_dir / "summary.csv").read_text()
    assert summary_text.startswith(",".join(SUMMARY_COLUMNS))
    summary = pd.read_csv(out_dir / "summary.csv")
    assert list(summary["method"]) == [FAST]
    flights_table = pd.read_csv(out_dir / "flights.csv")
    assert list(flights_table["flight"]) == ["logcurve_t1", "logcurve_t2"]
    assert list(flights_table["method"]) == [FAST, FAST]
    for column in SUMMARY_COLUMNS[1:6]:
        assert summary[column].iloc[0] == pytest.approx(flights_table[column].mean(), rel=1e-5)
    assert 0.05 < summary["mean_m"].iloc[0] < 1.0  # metres
    table_md = (out_dir / "table.md").read_text()
    assert table_md.startswith("# 2 flights")
    assert f"| {FAST} |" in table_md


def test_wrong_typed_room_in_flight_toml_gives_one_error_line(
    good_flight: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _edit_meta(good_flight, lambda m: m["testbed"].__setitem__("room_m", 5))
    status = main(["locate", str(good_flight), "--method", FAST, "--out", str(tmp_path / "out.csv")])
    out, err = capsys.readouterr()
    assert_one_error_line(status, out, err)

"""Issue 11's failures, one test each: a user's files are never lost, nothing is written where
the user did not ask, and every way a write can fail gives one line, exit 2, nothing partial."""

from __future__ import annotations

import os
import resource
import signal
import stat
import subprocess
import sys
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from firefly_vlp.cli import main
from firefly_vlp.errors import InputError
from firefly_vlp.io import write_flight
from firefly_vlp.io.firefly_mat import LOG_ORIGIN_M, STANDARD_GRAVITY_MPS2
from firefly_vlp.io.outputs import OUTPUT_MARKER, check_output, safe_name, staged_folder, write_file
from firefly_vlp.log import FlightLog

FAST = "indirect-h-fast"
WAYPOINTS = "t_s,x_m,y_m,z_m\n0,1,1,0.2\n3,1,1,1.0\n7,1.4,1.2,1.2\n11,0.8,1.0,1.0\n14,1,1,0.2\n"


def tree(root: Path) -> dict[str, tuple[object, ...]]:
    """Every path under ``root`` with its bytes (files), link target (links) and mode."""
    out: dict[str, tuple[object, ...]] = {}
    for path in sorted(root.rglob("*")):
        info = path.lstat()
        if stat.S_ISLNK(info.st_mode):
            out[str(path.relative_to(root))] = ("link", os.readlink(path))
        elif stat.S_ISREG(info.st_mode):
            out[str(path.relative_to(root))] = ("file", path.read_bytes(), info.st_mode)
        else:
            out[str(path.relative_to(root))] = ("other", info.st_mode)
    return out


def one_error_line(status: int, err: str) -> str:
    assert status == 2, err
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("firefly: error: "), err
    return lines[0]


def import_matio() -> Any:
    """mat-io, imported without the pandas deprecation warnings it raises at import."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        import matio
    return matio


def write_firefly_mat(log: FlightLog, path: Path) -> Path:
    """``log`` as a Firefly MATLAB log (the inverse of io.firefly_mat's mapping)."""
    matio = import_matio()
    assert log.truth is not None
    truth = log.truth.values - np.array(LOG_ORIGIN_M)
    att = np.degrees(log.attitude.interpolate(log.truth.t_s))
    rpy = np.stack([-att[:, 1], att[:, 0], att[:, 2] + 90.0], axis=-1)
    ms = 1000.0
    tables = {
        "xyzrpy": pd.DataFrame(
            np.column_stack([log.truth.t_s * ms, truth, rpy]),
            columns=["time", "x", "y", "z", "roll", "pitch", "yaw"],
        ),
        "pr1234": pd.DataFrame(
            np.column_stack([log.power.t_s * ms, log.power.values * 1e6]),
            columns=["time", "Pr1", "Pr2", "Pr3", "Pr4"],
        ),
        "axayaz": pd.DataFrame(
            np.column_stack([log.acceleration.t_s * ms, log.acceleration.values / STANDARD_GRAVITY_MPS2]),
            columns=["time", "ax", "ay", "az"],
        ),
        "asl": pd.DataFrame(
            np.column_stack([log.barometer.t_s * ms, log.barometer.values]), columns=["time", "asl"]
        ),
    }
    matio.save_to_mat(str(path), tables)
    return path


@pytest.fixture
def mat_flight(synthetic_log: FlightLog, tmp_path: Path) -> Path:
    return write_firefly_mat(synthetic_log, tmp_path / "t1.mat")


@pytest.fixture
def flight(synthetic_log: FlightLog, tmp_path: Path) -> Path:
    return write_flight(synthetic_log, tmp_path / "flight")


def tiny_scenario(folder: Path, extra: str = "") -> Path:
    (folder / "wp.csv").write_text(WAYPOINTS)
    path = folder / "tiny.toml"
    path.write_text('flights = 2\n[trajectory]\nkind = "waypoints"\nfile = "wp.csv"\n' + extra)
    return path


# --- a scenario's name is a path: sanitised or refused ------------------------------------------


@pytest.mark.parametrize("name", ["../escape", "/abs/dir/x", "a/b", ".hidden", "tab\there", ".."])
def test_a_scenario_name_that_is_a_path_is_refused_naming_file_and_field(
    name: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "out").mkdir()
    scenario = tmp_path / "e.toml"
    scenario.write_text(f"name = {name!r}\n".replace("'", '"').replace("\t", "\\t"))
    before = tree(tmp_path)
    status = main(
        ["simulate", "--scenario", str(scenario), "--flights", "1", "--out", str(tmp_path / "out/sim")]
    )
    line = one_error_line(status, capsys.readouterr().err)
    assert f"{scenario}.name" in line and ".tmp-" not in line
    assert tree(tmp_path) == before


def test_safe_name_keeps_plain_names() -> None:
    for name in ("paper", "my-room_2", "t1.v2", "salle à manger"):
        assert safe_name(name, "x") == name
    with pytest.raises(InputError, match="path separator"):
        safe_name("a\\b", "x")


# --- the input is never the output ----------------------------------------------------------------


@pytest.mark.parametrize("command", ["locate", "calibrate"])
def test_the_input_is_never_replaced_by_the_output(
    command: str, mat_flight: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    link = tmp_path / "link.mat"
    link.symlink_to(mat_flight)
    hard = tmp_path / "hard.mat"
    os.link(mat_flight, hard)
    for out in (mat_flight, link, hard):
        before = tree(tmp_path)
        argv = {
            "locate": ["locate", str(mat_flight), "--method", FAST, "--out", str(out), "--force"],
            "calibrate": ["calibrate", str(mat_flight), "--out", str(out), "--force"],
        }[command]
        line = one_error_line(main(argv), capsys.readouterr().err)
        assert "input" in line
        assert tree(tmp_path) == before


def test_convert_into_the_current_folder_or_a_parent_of_the_input_is_refused(
    flight: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    before = tree(tmp_path)
    for target in (".", str(tmp_path), "..", str(flight), str(flight / "sub")):
        line = one_error_line(main(["convert", str(flight), target, "--force"]), capsys.readouterr().err)
        assert "Traceback" not in line
        assert tree(tmp_path) == before  # no ..old-XXXX left either


# --- existing files are not replaced without --force ---------------------------------------------


def test_existing_outputs_are_refused_without_force_and_replaced_with_it(
    flight: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    precious = tmp_path / "precious.csv"
    precious.write_text("the user's")
    target = tmp_path / "target.csv"
    target.write_text("the link's target")
    link = tmp_path / "link.csv"
    link.symlink_to(target)
    existing_toml = tmp_path / "existing.toml"
    existing_toml.write_text("mine = 1\n")
    results = tmp_path / "results"
    results.mkdir()
    for name in ("summary.csv", "table.md", "flights.csv"):
        (results / name).write_text("the user's own table")
    cases = [
        ["locate", str(flight), "--method", FAST, "--out", str(precious)],
        ["locate", str(flight), "--method", FAST, "--out", str(link)],
        ["calibrate", str(flight), "--out", str(existing_toml)],
        ["evaluate", str(flight), "--method", FAST, "--out", str(results)],
    ]
    for argv in cases:
        before = tree(tmp_path)
        line = one_error_line(main(argv), capsys.readouterr().err)
        assert "--force" in line
        assert tree(tmp_path) == before
    for argv in cases:
        assert main([*argv, "--force"]) == 0
    capsys.readouterr()
    assert precious.read_text().startswith("t_s,x_m")
    assert target.read_text() == "the link's target"  # --force replaced the link, not its target
    assert not link.is_symlink() and link.read_text().startswith("t_s,x_m")
    assert existing_toml.read_text().startswith("format")
    assert (results / OUTPUT_MARKER).is_file()


def test_demo_refuses_a_folder_of_the_users(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "demo"
    out.mkdir()
    (out / "thesis.tex").write_text("precious")
    before = tree(tmp_path)
    line = one_error_line(main(["demo", "--out", str(out), "--flights", "2"]), capsys.readouterr().err)
    assert "--force" in line and tree(tmp_path) == before


def test_our_own_output_is_replaced_but_not_once_the_user_added_to_it(
    flight: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "results"
    argv = ["evaluate", str(flight), "--method", FAST, "--out", str(out)]
    assert main(argv) == 0
    assert main(argv) == 0  # our own: replaced
    (out / "my-notes.md").write_text("mine")
    capsys.readouterr()
    line = one_error_line(main(argv), capsys.readouterr().err)
    assert "my-notes.md" in line and (out / "my-notes.md").read_text() == "mine"


# --- everything is checked before the work starts ------------------------------------------------


def test_evaluate_out_and_report_the_same_folder_is_refused_before_work(
    flight: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    before = tree(tmp_path)
    for report in ("R", "R/inner"):
        argv = ["evaluate", str(flight), "--method", FAST, "--out", str(tmp_path / "R")]
        status = main([*argv, "--report", str(tmp_path / report)])
        out, err = capsys.readouterr()
        assert "overlap" in one_error_line(status, err) and out == ""
        assert tree(tmp_path) == before


def test_demo_with_a_broken_log_among_the_real_flights_writes_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    flights = tmp_path / "flights"
    flights.mkdir()
    (flights / "logcurve_t1.mat").write_bytes(b"MATLAB 5.0 MAT-file, truncated")
    monkeypatch.setenv("FIREFLY_FLIGHTS_DIR", str(flights))
    before = tree(tmp_path)
    status = main(["demo", "--out", str(tmp_path / "demo"), "--flights", "2", "--quiet"])
    out, err = capsys.readouterr()
    assert "logcurve_t1.mat" in one_error_line(status, err)
    assert out == ""  # refused before any simulation
    assert tree(tmp_path) == before


# --- signals, a full disk, a name too long ------------------------------------------------------


def _start(argv: list[str], cwd: Path, **kwargs: object) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "firefly_vlp", *argv],
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kwargs,  # type: ignore[call-overload]
    )


def _wait_for_temporary(process: subprocess.Popen[str], folder: Path, prefix: str, timeout_s: float) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end and process.poll() is None:
        if any(name.startswith(prefix) for name in os.listdir(folder)):
            return True
        time.sleep(0.0005)
    return False


@pytest.mark.parametrize(
    ("command", "number"),
    [("simulate", signal.SIGTERM), ("evaluate-report", signal.SIGTERM), ("evaluate-report", signal.SIGINT)],
)
def test_a_signal_while_writing_leaves_no_temporary(
    command: str, number: signal.Signals, flight: Path, tmp_path: Path
) -> None:
    # The signal goes as soon as the temporary folder appears: right after it is made, where a
    # handler run in the middle of tempfile.mkdtemp had left it behind (3 runs in 15).
    scenario = tiny_scenario(tmp_path, "")
    work = tmp_path / "work"
    work.mkdir()
    argv = {
        "simulate": ["simulate", "--scenario", str(scenario), "--flights", "60", "--out", "out"],
        "evaluate-report": ["evaluate", str(flight), "--method", FAST, "--report", "out", "--quiet"],
    }[command]
    process = _start(argv, work)
    caught = _wait_for_temporary(process, work, ".out.tmp-", timeout_s=120)
    if caught:
        process.send_signal(number)
    _, err = process.communicate(timeout=120)
    assert caught, f"the command ended before its temporary folder was seen: {err}"
    assert process.returncode == 128 + number, err
    last = "firefly: terminated" if number == signal.SIGTERM else "firefly: interrupted"
    assert err.strip().splitlines()[-1] == last
    assert os.listdir(work) == []  # neither the output nor a hidden temporary


def _limit_file_size(n_bytes: int) -> Callable[[], None]:
    def limit() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails with EFBIG
        resource.setrlimit(resource.RLIMIT_FSIZE, (n_bytes, n_bytes))

    return limit


@pytest.mark.parametrize("command", ["convert", "locate", "calibrate", "evaluate", "simulate"])
def test_a_full_disk_gives_one_line_and_no_partial_output(command: str, flight: Path, tmp_path: Path) -> None:
    scenario = tiny_scenario(tmp_path, "")
    work = tmp_path / "work"
    work.mkdir()
    argv = {
        "convert": ["convert", str(flight), "out"],
        "locate": ["locate", str(flight), "--method", FAST, "--out", "out"],
        "calibrate": ["calibrate", str(flight), "--out", "out"],
        "evaluate": ["evaluate", str(flight), "--method", FAST, "--out", "out"],
        "simulate": ["simulate", "--scenario", str(scenario), "--out", "out"],
    }[command]
    env = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1"}
    run = _start(argv, work, preexec_fn=_limit_file_size(200), env=env)
    _, err = run.communicate(timeout=300)
    line = one_error_line(run.returncode, err)
    assert "cannot write" in line and "File too large" in line
    assert ".tmp-" not in line
    assert os.listdir(work) == []


def test_a_name_too_long_gives_one_line(
    flight: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    before = tree(tmp_path)
    for argv in (
        ["locate", str(flight), "--method", FAST, "--out", str(tmp_path / ("e" * 250))],
        ["convert", str(flight), str(tmp_path / ("f" * 250))],
        ["evaluate", str(flight), "--method", FAST, "--out", str(tmp_path / ("r" * 250))],
    ):
        assert "too long" in one_error_line(main(argv), capsys.readouterr().err)
    assert tree(tmp_path) == before


def test_an_os_error_inside_a_staged_folder_names_the_output_not_the_temporary(tmp_path: Path) -> None:
    with pytest.raises(InputError) as info, staged_folder(tmp_path / "out") as tmp:
        (tmp / ("x" * 300)).write_text("a name no file system takes")
    assert str(tmp_path / "out") in str(info.value) and ".tmp-" not in str(info.value)
    assert os.listdir(tmp_path) == []


# --- permissions follow the umask ---------------------------------------------------------------


@pytest.mark.parametrize("umask", [0o022, 0o002, 0o077])
def test_outputs_follow_the_umask(
    umask: int, flight: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    old = os.umask(umask)
    try:
        assert main(["locate", str(flight), "--method", FAST, "--out", str(tmp_path / "e.csv")]) == 0
        assert main(["calibrate", str(flight), "--out", str(tmp_path / "cal.toml")]) == 0
        assert main(["evaluate", str(flight), "--method", FAST, "--out", str(tmp_path / "R")]) == 0
        write_file(tmp_path / "plain.txt", "x")
    finally:
        os.umask(old)
    capsys.readouterr()
    for name in ("e.csv", "cal.toml", "R/summary.csv", "plain.txt"):
        assert stat.S_IMODE((tmp_path / name).stat().st_mode) == 0o666 & ~umask, name
    assert stat.S_IMODE((tmp_path / "R").stat().st_mode) == 0o777 & ~umask


# --- flights of one name, one file twice --------------------------------------------------------


def test_report_with_two_flights_of_one_name_tells_them_apart(
    synthetic_log: FlightLog, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("matplotlib")
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    a = write_flight(synthetic_log, tmp_path / "a" / "flight")
    b = write_flight(synthetic_log, tmp_path / "b" / "flight")  # another file, the same name inside
    status = main(["evaluate", str(a), str(b), "--method", FAST, "--report", str(tmp_path / "R"), "--quiet"])
    err = capsys.readouterr().err
    assert status == 0, err
    for k, path in ((1, a), (2, b)):
        assert f"{path}: another flight is named 'synthetic' too; this one is 'synthetic-{k}'" in err
    flights = pd.read_csv(tmp_path / "R" / "flights.csv")
    assert list(flights["flight"]) == ["synthetic-1", "synthetic-2"]


def test_one_flight_file_given_twice_is_refused_before_the_evaluation(
    flight: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    before = tree(tmp_path)
    for second in (str(flight), str(flight) + "/", str(tmp_path / "." / "flight")):
        status = main(["evaluate", str(flight), second, "--method", FAST, "--report", str(tmp_path / "R")])
        out, err = capsys.readouterr()
        assert "given twice" in one_error_line(status, err) and out == ""
    assert tree(tmp_path) == before


def test_check_output_names_its_reason_in_one_line(tmp_path: Path) -> None:
    (tmp_path / "f").write_text("x")
    with pytest.raises(InputError, match="already exists; not overwriting it without --force"):
        check_output(tmp_path / "f", "file")
    with pytest.raises(InputError, match="is a folder; give a file name"):
        check_output(tmp_path, "file", force=True)
    assert check_output(tmp_path / "f", "file", force=True) == tmp_path / "f"
    os.mkfifo(tmp_path / "fifo")
    with pytest.raises(InputError, match="not a regular file"):
        check_output(tmp_path / "fifo", "file", force=True)

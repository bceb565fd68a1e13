"""``firefly live`` against ``firefly emulate``: cflib is the client, the emulator a Crazyflie on
127.0.0.1 (a free port each time), both run as the commands a user runs, faster than real time.

Live on an emulated flight must give the estimates of ``locate`` on the flight as the Crazyflie
logs it (whole ms, float32, logged units: :func:`served`) exactly, and those of the original
flight to float32 precision; the external positions the emulator took in must be the good
fixes; ``--record`` must replay to the same estimates; a missing log variable, a silent URI, a
dropped link and Ctrl-C must each end with one line, their exit status and every sample kept.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from conftest import FIREFLY, run_command, spawn, stop_group
from firefly_vlp.cli import main
from firefly_vlp.io import load_flight, read_estimates, write_flight
from firefly_vlp.io.mapped_flight import flight_from_samples
from firefly_vlp.io.mapping import LogMapping
from firefly_vlp.live.crtp import TIMESTAMP_MODULUS
from firefly_vlp.live.emulator import Emulator, logged_flight, served_samples
from firefly_vlp.localize import get_localizer
from firefly_vlp.localize.base import STATUS_OK, Estimates
from firefly_vlp.log import FlightLog, Stream
from firefly_vlp.simulate.scenario import load_scenario

pytest.importorskip("cflib", reason="the live tests need cflib: pip install 'firefly-vlp[crazyflie]'")

#: Wall-clock bound on any one command (they take a few seconds).
TIMEOUT_S = 90
#: Flight time at which the tiny flight's 24-bit ms clock wraps.
WRAP_AT_S = 7.0


def served(log: FlightLog) -> FlightLog:
    """``log`` as live receives it from the emulator (whole ms, float32 in logged units), read
    back through the log mapping as a log file of those variables would be."""
    samples = served_samples(logged_flight(log))
    return flight_from_samples(
        samples, LogMapping.firefly_deck(), name=log.name, where="served", testbed=log.testbed
    )


@pytest.fixture(scope="module")
def tiny_flight(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """10 s of a simulated paper flight whose ms clock wraps (2^24 ms) 7 s in: no data needed."""
    log = load_scenario("paper").simulate(flights=1, seed=1)[0].until(10.0)
    offset_ms = TIMESTAMP_MODULUS - int(WRAP_AT_S * 1000)
    shifted = {
        name: Stream((np.round(s.t_s * 1000.0) + offset_ms) / 1000.0, s.values)
        for name, s in log.streams.items()
    }
    folder = tmp_path_factory.mktemp("flights") / "tiny"
    write_flight(dataclasses.replace(log, name="tiny", **shifted), folder)  # type: ignore[arg-type]
    return folder


class Emulated:
    """A running ``firefly emulate`` and its URI."""

    def __init__(self, flight: Path, folder: Path, *extra: str, speed: float) -> None:
        self.extpos_csv = folder / "extpos.csv"
        self.process = spawn(
            [
                *FIREFLY,
                "emulate",
                str(flight),
                "--port",
                "0",
                "--speed",
                str(speed),
                "--extpos-out",
                str(self.extpos_csv),
                *extra,
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
        )
        assert self.process.stdout is not None
        first = self.process.stdout.readline()
        assert " on udp://127.0.0.1:" in first, first + self.process.stderr.read()  # type: ignore[union-attr]
        self.uri = first.split(" on ")[1].split()[0]

    def stop(self) -> str:
        """Stop it as a user would (Ctrl-C): its closing output."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
        out, err = self.process.communicate(timeout=TIMEOUT_S)
        assert self.process.returncode == 0, err
        return out

    def extpos(self) -> np.ndarray:
        return pd.read_csv(self.extpos_csv).to_numpy(float)


@pytest.fixture
def emulate(tmp_path: Path) -> Iterator[object]:
    started: list[Emulated] = []

    def start(flight: Path, *extra: str, speed: float = 10.0) -> Emulated:
        emulated = Emulated(flight, tmp_path, *extra, speed=speed)
        started.append(emulated)
        return emulated

    yield start
    for emulated in started:
        stop_group(emulated.process)


class InProcess:
    """The emulator as a thread of the test (``Emulated``'s interface), to spare a start-up."""

    def __init__(self, flight: Path, *, speed: float = 10.0, **options: object) -> None:
        log = load_flight(flight)
        self.emulator = Emulator(logged_flight(log), speed=speed, **options)  # type: ignore[arg-type]
        self.uri = self.emulator.uri
        self.emulator.start()

    def stop(self) -> str:
        self.emulator.stop()
        return f"{len(self.emulator.extpos)} external positions"

    def extpos(self) -> np.ndarray:
        return np.array(self.emulator.extpos, dtype=float).reshape(-1, 4)


def live(
    uri: str, out: Path, *extra: str, method: str = "fusion", in_process: bool = False
) -> subprocess.CompletedProcess[str]:
    """``firefly live``: as a command, or through ``cli.main`` in this process."""
    argv = ["live", "--uri", uri, "--method", method, "--out", str(out), *extra]
    if not in_process:
        return run_command([*FIREFLY, *argv], TIMEOUT_S)
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        code = main(argv)
    return subprocess.CompletedProcess(argv, code, stdout.getvalue(), stderr.getvalue())


def one_line(text: str) -> str:
    lines = text.strip().splitlines()
    assert len(lines) == 1, text
    return lines[0]


def assert_same(a: Estimates, b: Estimates) -> None:
    """The same estimates: fusion's batch run is its streaming replay, bit for bit; Firefly's
    vectorised batch kernels agree with its per-epoch steps to rounding (~1e-15 m)."""
    assert np.array_equal(a.t_s, b.t_s)
    assert list(a.status) == list(b.status)
    np.testing.assert_allclose(a.position_m, b.position_m, rtol=0, atol=1e-12)
    assert (a.sigma_m is None) == (b.sigma_m is None)
    if a.sigma_m is not None:
        np.testing.assert_allclose(a.sigma_m, b.sigma_m, rtol=0, atol=1e-12)
    assert np.array_equal(a.n_leds, b.n_leds)


def prefix(e: Estimates, n: int) -> Estimates:
    std = None if e.sigma_m is None else e.sigma_m[:n]
    return Estimates(e.t_s[:n], e.position_m[:n], e.evals[:n], e.n_leds[:n], e.status[:n], std)


def check_live_run(
    emulate: object,
    flight: Path,
    tmp_path: Path,
    method: str,
    testbed: str,
    speed: float,
    *,
    in_process: bool,
    replay: bool,
) -> float:
    """Emulate ``flight``, run live on it with extpos and a record; check it all; return the
    largest difference (m) from ``locate`` on the original flight."""
    log = load_flight(flight)
    emulated = InProcess(flight, speed=speed) if in_process else emulate(flight, speed=speed)  # type: ignore[operator]
    out, record = tmp_path / "est.csv", tmp_path / "rec"
    # The flight is over once no data come for --idle-stop s: 1 s for the emulator in this
    # process; 5 s for the emulator as a command of its own, which a loaded machine can keep
    # from running for over a second (the run then ended before the flight did).
    idle_stop = "1" if in_process else "5"
    run = live(
        emulated.uri, out, "--testbed", testbed, "--send-extpos", "--record", str(record), "--idle-stop",
        idle_stop, method=method, in_process=in_process,
    )  # fmt: skip
    closing = emulated.stop()
    assert run.returncode == 0, run.stderr
    assert one_line(run.stdout).startswith("flight over on udp://127.0.0.1:")
    assert run.stderr == ""
    got = read_estimates(out)
    localizer = get_localizer(method)
    assert_same(got, localizer.locate(served(log)))
    # Every good fix went back to the Crazyflie, in its own frame, and nothing else did.
    good = got.position_m[got.status == STATUS_OK]
    extpos = emulated.extpos()
    assert len(good) > 10 and extpos.shape == (len(good), 4), closing
    origin = np.array(LogMapping.firefly_deck().frame.origin_m)
    np.testing.assert_allclose(extpos[:, 1:] + origin, good, rtol=0, atol=1e-6)
    # The record holds every sample as received, so it replays to the same estimates.
    recorded, expected = load_flight(record), served(log)
    for name, stream in expected.streams.items():
        assert np.array_equal(recorded.streams[name].t_s, stream.t_s), name
        assert np.array_equal(recorded.streams[name].values, stream.values), name
    if replay:
        assert_same(localizer.locate(recorded), got)
    # And against the flight as recorded: float32 inputs.
    original = localizer.locate(log)
    assert list(original.status) == list(got.status)
    return float(np.nanmax(np.abs(original.position_m - got.position_m)))


@pytest.mark.parametrize("method", ["fusion", "firefly"])
def test_live_on_emulated_simulated_flight(
    emulate: object, tiny_flight: Path, tmp_path: Path, method: str
) -> None:
    difference_m = check_live_run(
        emulate, tiny_flight, tmp_path, method, str(tiny_flight), 10.0, in_process=True, replay=True
    )
    assert difference_m < 1e-4


@pytest.mark.parametrize("method", ["fusion", "firefly"])
def test_live_on_emulated_real_flight(
    emulate: object, flights_dir: Path, tmp_path: Path, method: str
) -> None:
    """Fusion through the two commands as a user runs them; Firefly in this process (faster).

    The two commands at 4x real time, not 10x: at 10x a loaded machine kept cflib's thread in
    ``live`` from reading the UDP socket for long enough that its buffer overflowed (16 of t2's
    253 epochs lost in one run at a load average of 9 on 2 cores)."""
    flight = flights_dir / "logcurve_t2.mat"  # t2 reads without a DataWarning
    in_process = method != "fusion"
    speed = 10.0 if in_process else 4.0
    difference_m = check_live_run(
        emulate, flight, tmp_path, method, "firefly-logs", speed, in_process=in_process, replay=False
    )
    assert difference_m < 1e-9  # the paper's logs hold float32 readings: live receives them as they are


def test_missing_log_variable(emulate: object, tiny_flight: Path, tmp_path: Path) -> None:
    emulated = InProcess(tiny_flight, omit=("PD_ADC.Pr_3", "baro.asl"))
    out = tmp_path / "est.csv"
    run = live(emulated.uri, out, "--testbed", str(tiny_flight), in_process=True)
    emulated.stop()
    assert run.returncode == 2
    line = one_line(run.stderr)
    assert "lacks baro.asl (barometer), PD_ADC.Pr_3 (power)" in line and line.startswith("firefly: error:")
    assert not out.exists() and run.stdout == ""


def test_uri_that_does_not_answer(tmp_path: Path) -> None:
    out = tmp_path / "est.csv"
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as silent:
        silent.bind(("127.0.0.1", 0))  # takes the packets, never answers
        port = silent.getsockname()[1]
        started = time.monotonic()
        run = live(
            f"udp://127.0.0.1:{port}", out, "--testbed", "paper", "--connect-timeout", "1", in_process=True
        )
        assert time.monotonic() - started < 30
    assert run.returncode == 3
    assert "no answer within 1 s" in one_line(run.stderr)
    # Nothing listening at all: the link itself fails.
    run = live(
        f"udp://127.0.0.1:{port}", out, "--testbed", "paper", "--connect-timeout", "5", in_process=True
    )
    assert run.returncode == 3 and one_line(run.stderr).startswith("firefly: error: udp://127.0.0.1:")
    # A URI no cflib driver takes.
    run = live("tcp-nonsense", out, "--testbed", "paper", in_process=True)
    assert run.returncode == 3 and "cannot connect" in one_line(run.stderr)
    assert not out.exists()


# cflib's own receiving thread may raise as the link goes (inside cflib, not ours); what this
# test holds is what firefly live does about it.
@pytest.mark.filterwarnings("ignore::pytest.PytestUnhandledThreadExceptionWarning")
def test_link_dropped_mid_flight(emulate: object, tiny_flight: Path, tmp_path: Path) -> None:
    log = load_flight(tiny_flight)
    drop_at = float(log.power.t_s[0]) + 5.0
    emulated = InProcess(tiny_flight, drop_at_s=drop_at)
    out, record = tmp_path / "est.csv", tmp_path / "rec"
    run = live(
        emulated.uri, out, "--testbed", str(tiny_flight), "--record", str(record), "--link-timeout", "0.5",
        in_process=True,
    )  # fmt: skip
    emulated.stop()
    assert run.returncode == 4, run.stderr
    line = one_line(run.stderr)
    assert line.startswith("firefly: link lost (no packet for 0.5 s) on udp://")
    got = read_estimates(out)
    assert 30 < len(got) < len(log.power) and f"{len(got)} estimates" in line
    assert_same(got, prefix(get_localizer("fusion").locate(served(log)), len(got)))
    assert len(load_flight(record).power) == len(got)


def test_duration_ends_cleanly(tiny_flight: Path, tmp_path: Path) -> None:
    log = load_flight(tiny_flight)
    # Real time: at 10x the whole 10 s flight had arrived within a second, before a loaded
    # machine had taken in 3 s of it, and was all written (100 estimates of 100).
    emulated = InProcess(tiny_flight, speed=1.0)
    out = tmp_path / "est.csv"
    run = live(emulated.uri, out, "--testbed", str(tiny_flight), "--duration", "3", in_process=True)
    emulated.stop()
    assert run.returncode == 0 and one_line(run.stdout).startswith("duration reached on udp://")
    got = read_estimates(out)
    # 3 s of log time at 10 Hz; whatever had already arrived when it stopped is written too (on
    # a loaded machine a backlog of several seconds), so only the lower bound is exact.
    assert len(got) >= 25 and len(got) < len(log.power)
    assert_same(got, prefix(get_localizer("fusion").locate(served(log)), len(got)))


def test_ctrl_c_with_the_status_line_on_a_terminal(tiny_flight: Path, tmp_path: Path) -> None:
    """SIGINT to live: exit 130, one line, every estimate so far written.  Its stderr is a
    terminal here, so the status line shows, overwritten in place, and is cleared at the end."""
    log = load_flight(tiny_flight)
    emulated = InProcess(tiny_flight, speed=1.0)  # real time: a loaded machine lags seconds behind
    out = tmp_path / "est.csv"
    terminal, child_side = os.openpty()
    argv = [
        "live",
        "--uri",
        emulated.uri,
        "--method",
        "firefly",
        "--out",
        str(out),
        "--testbed",
        str(tiny_flight),
    ]
    process = spawn([*FIREFLY, *argv], stdout=subprocess.PIPE, stderr=child_side)
    os.close(child_side)
    shown: list[bytes] = []
    reader = threading.Thread(target=_read_all, args=(terminal, shown), daemon=True)
    reader.start()
    deadline = time.monotonic() + TIMEOUT_S
    while (not out.exists() or len(out.read_text().splitlines()) < 11) and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.3)  # a status line is drawn every 0.25 s
    process.send_signal(signal.SIGINT)
    stdout, _ = process.communicate(timeout=TIMEOUT_S)
    reader.join(timeout=10)
    emulated.stop()
    assert process.returncode == 130 and stdout == ""
    screen = b"".join(shown).decode()
    *drawn, last = screen.split("\r\x1b[K")
    assert any(
        re.fullmatch(
            r"live: t [\d.]+ s, [\d.]+ epochs/s, 4 LEDs in view, last fix ok \(.+\) m, \d+ estimates", d
        )
        for d in drawn
    ), drawn
    line = one_line(last)
    assert line.startswith("firefly: interrupted on udp://")
    got = read_estimates(out)
    assert 10 <= len(got) < len(log.require("power")[0]) and f"{len(got)} estimates" in line
    assert_same(got, prefix(get_localizer("firefly").locate(served(log)), len(got)))


def _read_all(fd: int, into: list[bytes]) -> None:
    """Everything a pseudo-terminal shows, until its other side closes."""
    while True:
        try:
            chunk = os.read(fd, 4096)
        except OSError:  # EIO: the child side is closed
            break
        if not chunk:
            break
        into.append(chunk)
    os.close(fd)


def test_emulate_needs_a_flight(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["emulate", "--port", "0"]) == 2
    assert "emulate takes a FLIGHT" in one_line(capsys.readouterr().err)


def test_live_without_cflib_names_the_extra(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    monkeypatch.setitem(sys.modules, "cflib", None)  # as if not installed
    out = tmp_path / "est.csv"
    assert main(["live", "--uri", "udp://127.0.0.1:1", "--method", "fusion", "--out", str(out)]) == 2
    assert one_line(capsys.readouterr().err) == (
        "firefly: error: firefly live needs Bitcraze's cflib: pip install 'firefly-vlp[crazyflie]'"
    )
    assert not out.exists()

"""Issue 11's sizes and smaller failures: every size a file or flag sets is bounded before work,
memory is estimated and refused past the limit, ``bounds`` runs in bounded memory; seeds, names,
column types, take-off heights and numpy numbers as a user would expect."""

from __future__ import annotations

import os
import resource
import subprocess
import sys
import tomllib
import tracemalloc
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import tomli_w
from test_output_failures import WAYPOINTS, import_matio, one_error_line, write_firefly_mat

from firefly_vlp.analysis import ambiguity as ambiguity_module
from firefly_vlp.analysis import crlb as crlb_module
from firefly_vlp.analysis.ambiguity import height_ambiguity
from firefly_vlp.analysis.crlb import crlb_map
from firefly_vlp.analysis.evaluate import evaluate
from firefly_vlp.cli import main
from firefly_vlp.errors import InputError
from firefly_vlp.io import load_flight, write_flight
from firefly_vlp.io.canonical import METADATA
from firefly_vlp.limits import MEMORY_LIMIT_ENV, memory_limit_bytes
from firefly_vlp.log import FlightLog
from firefly_vlp.optics import Led
from firefly_vlp.receiver import SamplingSchedule
from firefly_vlp.simulate.scenario import load_scenario
from firefly_vlp.testbed import Testbed

FAST = "indirect-h-fast"


def run_cli(
    argv: list[str], cwd: Path, env: dict[str, str] | None = None
) -> subprocess.CompletedProcess[str]:
    """``firefly ARGV`` in a process limited to 1.5 GiB of address space and 120 s."""

    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (3 * 2**29, 3 * 2**29))

    return subprocess.run(
        [sys.executable, "-m", "firefly_vlp", *argv],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
        preexec_fn=limit,
        env={**os.environ, **(env or {})},
    )


BIG = {
    "flights-flag": ("", ["--flights", "1000000000"], "--flights: must be between 1 and 10000"),
    "flights-toml": ("flights = 1000000000\n", [], "flights: must be between 1 and 10000"),
    "samples-per-window": (
        "[receiver.sampling]\nsamples_per_window = 1000000000\n",
        [],
        "samples_per_window must be an integer from 4 to 65536",
    ),
    "room-height": (
        "[testbed]\npreset = 'paper'\nroom_m = [2, 2, 1e6]\n",
        [],
        "room_m must be positive and at most",
    ),
    "room-length": (
        "[testbed]\npreset = 'paper'\nroom_m = [1e5, 2, 2]\n",
        [],
        "room_m must be positive and at most",
    ),
    "sample-rate": (
        "[receiver.sampling]\nsample_rate_hz = 1e9\n",
        [],
        "sample_rate_hz must be positive and at most",
    ),
    "long-flight": (
        "flights = 1\n[trajectory]\nkind = 'waypoints'\nfile = 'long.csv'\n",
        [],
        "GiB of memory, more than the limit of 2 GiB",
    ),
}


@pytest.mark.parametrize("case", list(BIG))
@pytest.mark.parametrize("command", ["simulate", "evaluate"])
def test_sizes_are_bounded_before_work_with_one_line(command: str, case: str, tmp_path: Path) -> None:
    text, flags, expected = BIG[case]
    # A waypoint flight of 300 000 s: 2e8 ADC samples at the firmware's rate.
    (tmp_path / "long.csv").write_text(
        "t_s,x_m,y_m,z_m\n0,1,1,0.2\n10,1,1,1.0\n299990,1,1,1.0\n300000,1,1,0.2\n"
    )
    (tmp_path / "big.toml").write_text(text)
    if command == "evaluate" and case not in ("flights-toml", "long-flight"):
        pytest.skip("the same check as simulate's (Scenario); evaluate is run on two cases")
    argv = [command, "--scenario", "big.toml", *flags]
    argv += ["--out", "out"] if command == "simulate" else ["--method", FAST]
    run = run_cli(argv, tmp_path)
    line = one_error_line(run.returncode, run.stderr)
    assert expected in line
    assert "big.toml" in line or case in ("flights-flag", "long-flight")  # a file's field: named
    assert sorted(os.listdir(tmp_path)) == ["big.toml", "long.csv"]


def test_the_memory_limit_is_the_stated_one_and_can_be_changed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.delenv(MEMORY_LIMIT_ENV, raising=False)
    assert memory_limit_bytes() == 2 * 1024**3
    (tmp_path / "wp.csv").write_text(WAYPOINTS)
    (tmp_path / "s.toml").write_text("[trajectory]\nkind = 'waypoints'\nfile = 'wp.csv'\n")
    argv = [
        "simulate",
        "--scenario",
        str(tmp_path / "s.toml"),
        "--flights",
        "1",
        "--out",
        str(tmp_path / "o"),
    ]
    monkeypatch.setenv(MEMORY_LIMIT_ENV, "0.00001")  # 10 kiB: a 14 s flight needs more
    line = one_error_line(main(argv), capsys.readouterr().err)
    assert "more than the limit of 1e-05 GiB" in line
    monkeypatch.setenv(MEMORY_LIMIT_ENV, "lots")
    assert MEMORY_LIMIT_ENV in one_error_line(main(argv), capsys.readouterr().err)
    monkeypatch.setenv(MEMORY_LIMIT_ENV, "1")
    assert main(argv) == 0


def test_the_memory_estimate_covers_what_a_simulation_takes() -> None:
    # tracemalloc sees numpy's buffers: the estimate must not be below the real peak.
    scenario = load_scenario("paper")
    trajectory = scenario.trajectories(0)[0]
    from firefly_vlp.simulate.simulator import simulate_flight, simulation_bytes

    tracemalloc.start()
    try:
        simulate_flight(scenario.params, trajectory, np.random.default_rng(0))
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    estimate = simulation_bytes(scenario.params, [trajectory.end_s - trajectory.start_s])
    assert peak <= estimate <= 3 * peak


def test_bounds_grid_guard_counts_both_room_sides(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    for step in ("0.001", "0.0001"):
        argv = ["bounds", "--height", "1.3", "--grid-step", step, "--out", str(tmp_path / "b")]
        assert "cells" in one_error_line(main(argv), capsys.readouterr().err)
    # A long room: the smaller side gives few cells, the grid has 6000 x 400.
    long_room = replace(Testbed.paper(), room_m=(30.0, 2.0, 2.0))
    with pytest.raises(InputError, match="6000 x 400 = 2400000 cells"):
        crlb_map(long_room, 1.3, grid_step_m=0.005)
    assert os.listdir(tmp_path) == []


def test_bounds_maps_run_in_bounded_memory_and_chunks_change_nothing(monkeypatch: pytest.MonkeyPatch) -> None:
    testbed = Testbed.paper()

    def peak_bytes(step_m: float) -> int:
        tracemalloc.start()
        try:
            crlb_map(testbed, 1.3, grid_step_m=step_m)
            height_ambiguity(testbed, 1.3, grid_step_m=step_m)
            return tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()

    # 4 times the cells, about the same peak: the work arrays are a chunk's, not the grid's
    # (unchunked, the ambiguity sweep held cells x 361 heights x (4 LEDs + 4) floats at once).
    coarse, fine = peak_bytes(0.08), peak_bytes(0.04)  # 25 x 25 and 50 x 50 cells
    assert fine < 1.5 * coarse and fine < 64 * 2**20, (coarse, fine)
    crlb, amb = crlb_map(testbed, 1.3, grid_step_m=0.05), height_ambiguity(testbed, 1.3, grid_step_m=0.05)
    for module in (crlb_module, ambiguity_module):
        monkeypatch.setattr(module, "CHUNK_ELEMENTS", 997)  # small, odd chunks
    small_crlb = crlb_map(testbed, 1.3, grid_step_m=0.05)
    small_amb = height_ambiguity(testbed, 1.3, grid_step_m=0.05)
    np.testing.assert_array_equal(small_crlb.crlb_3d_m, crlb.crlb_3d_m)
    np.testing.assert_array_equal(small_crlb.crlb_2d_m, crlb.crlb_2d_m)
    np.testing.assert_array_equal(small_amb.ambiguous, amb.ambiguous)
    np.testing.assert_array_equal(small_amb.false_height_m, amb.false_height_m)
    assert amb.ambiguous.any()  # the map is not trivially empty


# --- seeds ----------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "argv",
    [
        ["simulate", "--scenario", "paper", "--seed", "-1", "--out", "out"],
        ["evaluate", "--scenario", "paper", "--seed", "-1", "--method", FAST],
        ["demo", "--seed", "-1", "--out", "out"],
        ["simulate", "--scenario", "neg.toml", "--out", "out"],
        ["evaluate", "--scenario", "neg.toml", "--method", FAST],
    ],
)
def test_a_negative_seed_is_one_line(
    argv: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "neg.toml").write_text("seed = -1\n")
    line = one_error_line(main(argv), capsys.readouterr().err)
    assert "seed must be >= 0" in line
    assert sorted(os.listdir(tmp_path)) == ["neg.toml"]


# --- .mat columns, take-off heights, FIFOs, sample rates --------------------------------------------


@pytest.mark.parametrize("dtype", ["complex", "bool"])
def test_complex_or_boolean_mat_columns_are_refused(
    dtype: str, synthetic_log: FlightLog, tmp_path: Path
) -> None:
    matio = import_matio()
    path = write_firefly_mat(synthetic_log, tmp_path / "t1.mat")
    tables = matio.load_from_mat(str(path))
    pr = tables["pr1234"]
    pr["Pr2"] = pr["Pr2"] + 1e-3j if dtype == "complex" else pr["Pr2"] > 0
    matio.save_to_mat(str(path), {name: pd.DataFrame(t) for name, t in tables.items()})
    with pytest.raises(
        InputError, match=f"table pr1234 column Pr2 is {'complex' if dtype == 'complex' else 'boolean'}"
    ):
        load_flight(path)


def test_the_mat_writer_of_these_tests_round_trips(synthetic_log: FlightLog, tmp_path: Path) -> None:
    back = load_flight(write_firefly_mat(synthetic_log, tmp_path / "t1.mat"))
    np.testing.assert_allclose(back.power.values, synthetic_log.power.values, rtol=1e-12)
    assert back.truth is not None and synthetic_log.truth is not None
    np.testing.assert_allclose(back.truth.values, synthetic_log.truth.values, atol=1e-12)


@pytest.mark.parametrize("height", [-5.0, 1e300, 2.5])
def test_a_takeoff_height_outside_the_room_is_refused(
    height: float, synthetic_log: FlightLog, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = write_flight(synthetic_log, tmp_path / "f")
    meta = tomllib.loads((folder / METADATA).read_text())
    meta["takeoff_height_m"] = height
    (folder / METADATA).write_text(tomli_w.dumps(meta))
    line = one_error_line(
        main(["locate", str(folder), "--method", FAST, "--out", str(tmp_path / "e.csv")]),
        capsys.readouterr().err,
    )
    assert "takeoff_height_m must be within the room" in line and str(folder) in line


def test_a_fifo_named_mat_is_not_no_such_file(tmp_path: Path) -> None:
    os.mkfifo(tmp_path / "x.mat")
    with pytest.raises(InputError, match="not a regular file"):
        load_flight(tmp_path / "x.mat")


@pytest.mark.parametrize(
    ("rate", "expected"),
    [("1e9", "sample_rate_hz must be positive and at most"), ("1e5", "bin spacing")],
)
def test_a_sample_rate_out_of_reach_is_named_as_such(
    rate: str, expected: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "s.toml").write_text(f"[receiver.sampling]\nsample_rate_hz = {rate}\n")
    argv = ["simulate", "--scenario", str(tmp_path / "s.toml"), "--out", str(tmp_path / "o")]
    line = one_error_line(main(argv), capsys.readouterr().err)
    assert expected in line and "saturation_w" not in line


# --- the Python API takes numpy numbers, and one method by name ------------------------------------


def test_the_api_takes_numpy_scalars_and_arrays() -> None:
    led = Led(
        position_m=np.array([0.5, 0.5, 0.0]),
        frequency_hz=np.float32(60.0),
        pt_w=np.float32(4.7),
        lambertian_order=np.int64(14),
    )
    assert led.position_m == (0.5, 0.5, 0.0) and isinstance(led.frequency_hz, float)
    schedule = SamplingSchedule(sample_rate_hz=np.float32(1000.0), samples_per_window=np.int64(64))
    assert schedule.samples_per_window == 64 and type(schedule.samples_per_window) is int
    testbed = replace(Testbed.paper(), room_m=np.array([2.0, 2.0, 2.0]))
    crlb = crlb_map(testbed, np.float32(1.25), grid_step_m=np.float32(0.5))
    assert crlb.crlb_3d_m.shape == (4, 4)


def test_evaluate_takes_one_method_by_name(synthetic_log: FlightLog) -> None:
    result = evaluate([synthetic_log], FAST)
    assert list(result.summary["method"]) == [FAST]
    with pytest.raises(InputError, match="more than once"):
        evaluate([synthetic_log, synthetic_log], [FAST])

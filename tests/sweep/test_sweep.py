"""Sweeps: a bad file refused in one line before any work, the folder policy, reproducible and
resumable points, and faults on a Dask LocalCluster (a worker killed, the sweep interrupted)."""

from __future__ import annotations

import concurrent.futures
import json
import os
import signal
import sys
import threading
from pathlib import Path

import pandas as pd
import pytest

from firefly_vlp.cli import main
from firefly_vlp.errors import InputError
from firefly_vlp.io.outputs import OUTPUT_MARKER, staged_folder
from firefly_vlp.sweep import (
    TIMING_COLUMNS,
    PointTask,
    collect,
    dask_executor,
    load_sweep,
    local_cluster,
    open_executor,
    point_scenario,
    run_point,
    run_sweep,
    write_results,
)
from firefly_vlp.sweep.store import MANIFEST, POINTS_DIR

HOP = "t_s,x_m,y_m,z_m\n0,1.0,1.0,0.2\n1.5,1.0,1.0,0.2\n3.5,1.0,1.0,1.2\n5,1.3,1.2,1.3\n6,1.3,1.2,1.3\n"


def _write_sweep(folder: Path, parameters: str, *, repeats: int = 1, methods: str = '["firefly"]') -> Path:
    """A small sweep of the paper room over a 6 s hop (a point takes about a second)."""
    (folder / "hop.csv").write_text(HOP)
    (folder / "base.toml").write_text(
        'preset = "paper"\n[trajectory]\nkind = "waypoints"\nfile = "hop.csv"\n'
    )
    path = folder / "sweep.toml"
    path.write_text(
        f'scenario = "base.toml"\nmethods = {methods}\nrepeats = {repeats}\nseed = 5\n\n'
        f"[parameters]\n{parameters}"
    )
    return path


@pytest.mark.parametrize(
    ("parameters", "extra", "message"),
    [
        ("flights = [1]\n", 'colour = "red"\n', "unknown key 'colour'"),
        ('"receiver.sampling.rate_hz" = [1000.0]\n', "", "receiver.sampling: unknown key 'rate_hz'"),
        ('"leds.colour" = [1]\n', "", "unknown LED field 'colour'"),
        ('"wings" = [1]\n', "", "unknown parameter 'wings'"),
        ("flights = []\n", "", "empty list of values"),
        ('flights = ["two"]\n', "", "flights: expected a int, got 'two'"),
        ('"leds.pt_w" = ["bright"]\n', "", "pt_w"),
        ('"layout.spacing_m" = [true]\n', "", "layout.spacing_m must be a number"),
        ("flights = {low = 1, high = 3}\n", "", "a grid needs a list of values"),
    ],
)
def test_a_bad_sweep_file_is_one_line_and_exit_2_before_any_work(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], parameters: str, extra: str, message: str
) -> None:
    path = _write_sweep(tmp_path, parameters)
    path.write_text(extra + path.read_text())
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--workers", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("firefly: error: ") and "\n" not in err, err
    assert message in err, err
    assert not out.exists()  # no folder, no point: nothing started


def test_a_foreign_folder_is_refused_and_a_sweeps_own_is_resumed(tmp_path: Path) -> None:
    spec = load_sweep(_write_sweep(tmp_path, '"leds.pt_w" = [4.7]\n'))
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("keep me")
    with pytest.raises(InputError, match="not overwriting it without --force"):
        run_sweep(spec, foreign)
    assert sorted(p.name for p in foreign.iterdir()) == ["notes.txt"]
    out = tmp_path / "out"
    first = run_sweep(spec, out)
    assert (first.run, first.skipped) == (1, 0) and (out / MANIFEST).is_file()
    assert (out / OUTPUT_MARKER).is_file()  # the output policy's own manifest
    write_results(spec, out)
    again = run_sweep(spec, out)  # resumed: our own folder, grown by the points and the results
    assert (again.run, again.skipped) == (0, 1)
    write_results(spec, out)  # the results of an earlier run are ours to replace
    # A temporary left by a process killed outright (SIGKILL) is ours too.
    (out / POINTS_DIR / ".abc.json.tmp-12345678").write_text("{")
    assert run_sweep(spec, out).skipped == 1
    # A file the user adds makes the folder theirs: refused, and left as it is.
    (out / POINTS_DIR / "mine.txt").write_text("keep me")
    with pytest.raises(InputError, match=r"holds points/mine.txt, which firefly-vlp did not write"):
        run_sweep(spec, out)
    assert (out / POINTS_DIR / "mine.txt").read_text() == "keep me"


def test_the_sweep_folder_follows_the_output_policy_from_the_command_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _write_sweep(tmp_path, '"leds.pt_w" = [4.7]\n', methods='["indirect-h-fast"]')
    out = tmp_path / "out"
    argv = ["sweep", str(path), "--out", str(out), "--workers", "0", "--quiet"]
    assert main(argv) == 0
    stored = {p.name: p.read_bytes() for p in (out / POINTS_DIR).iterdir()}
    assert main(argv) == 0  # a finished sweep run again: resumed (nothing to run), no --force
    assert {p.name: p.read_bytes() for p in (out / POINTS_DIR).iterdir()} == stored
    # Another output of ours (an evaluation's folder, say) is replaced, as the policy allows.
    ours = tmp_path / "ours"
    with staged_folder(ours) as tmp:
        (tmp / "summary.csv").write_text("old")
    assert main(["sweep", str(path), "--out", str(ours), "--workers", "0", "--quiet"]) == 0
    assert not (ours / "summary.csv").exists() and (ours / "results.csv").is_file()
    # Never an input, nor a folder holding one, even with --force.
    for target in (path, tmp_path / "base.toml", tmp_path):
        capsys.readouterr()
        assert main(["sweep", str(path), "--out", str(target), "--workers", "0", "--force"]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("firefly: error: ") and "\n" not in err, err
    assert (tmp_path / "hop.csv").read_text() == HOP
    # A user's folder: only with --force, which replaces it by the sweep's.
    user = tmp_path / "user"
    user.mkdir()
    (user / "notes.md").write_text("mine")
    assert main(["sweep", str(path), "--out", str(user), "--workers", "0", "--quiet"]) == 2
    assert (user / "notes.md").read_text() == "mine"
    assert main(["sweep", str(path), "--out", str(user), "--workers", "0", "--quiet", "--force"]) == 0
    assert not (user / "notes.md").exists() and (user / MANIFEST).is_file()


def test_a_failed_point_is_run_again_and_its_record_replaced(tmp_path: Path) -> None:
    spec = load_sweep(_write_sweep(tmp_path, '"leds.pt_w" = [4.7]\n'))
    out = tmp_path / "out"
    point = spec.all_points()[0]

    class Failing(concurrent.futures.ThreadPoolExecutor):
        def submit(self, fn, /, *args, **kwargs):  # type: ignore[override]
            future: concurrent.futures.Future = concurrent.futures.Future()
            future.set_exception(RuntimeError("worker lost"))
            return future

    with Failing(1) as failing:
        assert run_sweep(spec, out, executor=failing).failed == 1
    record = json.loads((out / POINTS_DIR / f"{point.point_id}.json").read_text())
    assert record["rows"][0]["status"] == "failed" and record["rows"][0]["error"].startswith("RuntimeError")
    again = run_sweep(spec, out)
    assert (again.run, again.failed, again.skipped) == (1, 0, 0)
    assert collect(spec, out)["status"].tolist() == ["ok"]


def test_a_point_alone_gives_its_row_and_a_failed_point_records_why(tmp_path: Path) -> None:
    # A 3 × 3 grid 1.2 m apart does not fit the paper's 2 m room: that point fails, the others run.
    spec = load_sweep(_write_sweep(tmp_path, '"layout.grid" = [2, 3]\n"layout.spacing_m" = [0.8, 1.2]\n'))
    out = tmp_path / "out"
    run = run_sweep(spec, out)
    assert (run.run, run.failed) == (4, 1)
    table = collect(spec, out)
    failed = table[table["status"] == "failed"]
    assert len(failed) == 1 and "outside the room" in failed["error"].iloc[0]
    assert failed[["layout.grid", "layout.spacing_m"]].iloc[0].tolist() == [3, 1.2]
    # Any point re-run alone gives the same row, timings aside.
    point = spec.all_points()[0]
    alone = pd.DataFrame(run_point(PointTask(spec, point))["rows"]).drop(columns=list(TIMING_COLUMNS))
    stored = (
        table[table["point_id"] == point.point_id].drop(columns=list(TIMING_COLUMNS)).reset_index(drop=True)
    )
    pd.testing.assert_frame_equal(alone, stored, check_dtype=False)  # the failed point's NaN: floats
    # The grid's layout is a grid: 4 LEDs 0.8 m apart, centred in the room, the plan's IDs.
    leds = point_scenario(spec, point.values, "test").params.testbed.led_positions_m
    assert sorted(map(tuple, leds[:, :2].round(9))) == [(0.6, 0.6), (0.6, 1.4), (1.4, 0.6), (1.4, 1.4)]
    written = write_results(spec, out)
    assert (out / "results.parquet") in written and (out / "figures" / "error_vs_layout.grid.svg").is_file()
    pd.testing.assert_frame_equal(pd.read_parquet(out / "results.parquet"), table)


def test_random_and_latin_hypercube_samples_are_reproducible(tmp_path: Path) -> None:
    for sampling in ("random", "lhs"):
        path = _write_sweep(tmp_path, '"leds.pt_w" = {low = 1.0, high = 8.0, log = true}\nflights = [1, 2]\n')
        path.write_text(f'sampling = "{sampling}"\npoints = 6\n' + path.read_text())
        a, b = load_sweep(path).all_points(), load_sweep(path).all_points()
        assert [p.values for p in a] == [p.values for p in b] and len(a) == 6
        assert all(1.0 <= p.values["leds.pt_w"] <= 8.0 for p in a)
        assert len({p.seed for p in a}) == 6


def test_without_pyarrow_the_sweep_names_its_extra_and_exits_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    path = _write_sweep(tmp_path, '"leds.pt_w" = [4.7]\n')
    monkeypatch.setitem(sys.modules, "pyarrow", None)  # import pyarrow raises ImportError
    assert main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "pip install 'firefly-vlp[sweep]'" in err
    assert not (tmp_path / "out").exists()


def test_without_dask_the_sweep_runs_in_local_processes_and_says_so(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    spec = load_sweep(_write_sweep(tmp_path, '"leds.pt_w" = [3.0, 4.7]\n'))
    monkeypatch.setitem(sys.modules, "distributed", None)
    said: list[str] = []
    with open_executor(None, 2, said.append) as executor:
        assert isinstance(executor, concurrent.futures.ProcessPoolExecutor)
        run = run_sweep(spec, tmp_path / "out", executor=executor)
    assert said == [
        "Dask is not installed: running on 2 local processes (pip install 'firefly-vlp[sweep]' for Dask)"
    ]
    assert (run.run, run.failed) == (2, 0)
    with (
        pytest.raises(InputError, match="--scheduler needs Dask"),
        open_executor("tcp://127.0.0.1:1", None, said.append),
    ):
        pass


# --- faults on a Dask LocalCluster -------------------------------------------------------------


@pytest.fixture
def cluster():
    distributed = pytest.importorskip("distributed")
    with local_cluster(2) as local, distributed.Client(local) as client:
        yield local, client


@pytest.mark.slow
def test_the_local_clusters_workers_keep_the_allocators_adaptive_thresholds(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # Dask's nanny sets MALLOC_TRIM_THRESHOLD_, which turns glibc's adaptive mmap threshold off:
    # every large temporary array is then a fresh mmap, and a point costs twice the CPU.  Not
    # in our workers, even where this process's environment has it (an earlier nanny puts it
    # there).
    distributed = pytest.importorskip("distributed")
    monkeypatch.setenv("MALLOC_TRIM_THRESHOLD_", "65536")
    with local_cluster(1) as local, distributed.Client(local) as client:
        seen = client.run(lambda: os.environ.get("MALLOC_TRIM_THRESHOLD_", "unset"))
        assert list(seen.values()) == ["unset"]
        assert list(client.run(lambda: os.environ.get("OMP_NUM_THREADS")).values()) == ["1"]
    assert os.environ["MALLOC_TRIM_THRESHOLD_"] == "65536"  # this process's own, as it was


def _comparable(table: pd.DataFrame) -> pd.DataFrame:
    return table.drop(columns=list(TIMING_COLUMNS)).reset_index(drop=True)


@pytest.mark.slow
def test_a_worker_killed_mid_sweep_loses_no_finished_point(tmp_path: Path, cluster) -> None:
    local, client = cluster
    spec = load_sweep(_write_sweep(tmp_path, '"leds.pt_w" = [3.0, 4.7]\n', repeats=3))
    out = tmp_path / "out"
    killed: list[int] = []
    stored_before_kill: list[str] = []

    def kill_a_worker(done: int, failed: int) -> None:
        if not killed:
            stored_before_kill.extend(sorted(p.name for p in (out / POINTS_DIR).iterdir()))
            nanny = next(iter(local.workers.values()))
            pid = nanny.process.process.pid
            killed.append(pid)
            threading.Thread(target=os.kill, args=(pid, signal.SIGKILL)).start()

    run = run_sweep(spec, out, executor=dask_executor(client), progress=kill_a_worker)
    assert killed and run.failed == 0 and run.run == 6
    stored = sorted(p.name for p in (out / POINTS_DIR).iterdir())
    assert set(stored_before_kill) <= set(stored) and len(stored) == 6
    for name in stored:
        rows = json.loads((out / POINTS_DIR / name).read_text())["rows"]
        assert all(row["status"] == "ok" for row in rows)


@pytest.mark.slow
def test_an_interrupted_sweep_resumed_gives_the_uninterrupted_table(tmp_path: Path, cluster) -> None:
    _, client = cluster
    spec = load_sweep(_write_sweep(tmp_path, '"leds.pt_w" = [3.0, 4.7]\n', repeats=3))
    # Dask's own executor, whose tasks are keyed by their arguments (pure=True): the resumed run
    # submits the points the interrupted run is still cancelling, and must not get them back
    # cancelled (stored as failed: mean_m NaN, about one run in three before PointTask.submission).
    executor = client.get_executor()

    def interrupt(done: int, failed: int) -> None:
        if done == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(spec, tmp_path / "resumed", executor=executor, progress=interrupt)
    # Points already running on the other worker may still be stored as the interrupt lands.
    stored = len(list((tmp_path / "resumed" / POINTS_DIR).iterdir()))
    assert 2 <= stored < 6
    resumed = run_sweep(spec, tmp_path / "resumed", executor=executor)
    assert (resumed.skipped, resumed.run, resumed.failed) == (stored, 6 - stored, 0)
    whole = run_sweep(spec, tmp_path / "whole", executor=executor)
    assert (whole.run, whole.failed) == (6, 0)
    pd.testing.assert_frame_equal(
        _comparable(collect(spec, tmp_path / "resumed")),
        _comparable(collect(spec, tmp_path / "whole")),
        check_exact=True,  # the same points, to the bit
    )


def test_a_parameter_of_mixed_values_is_one_json_column(tmp_path: Path) -> None:
    from firefly_vlp.sweep.point import _cells

    spec = load_sweep(_write_sweep(tmp_path, '"layout.grid" = [2, [2, 3]]\n"leds.pt_w" = [3, 4.5]\n'))
    cells = [_cells(spec, p.values) for p in spec.all_points()]
    assert [c["layout.grid"] for c in cells] == ["2", "2", "[2,3]", "[2,3]"]
    assert [c["leds.pt_w"] for c in cells] == [3, 4.5, 3, 4.5]  # numbers stay numbers

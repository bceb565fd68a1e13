"""Reading the real Firefly logs, and the canonical flight folder: exact round trip, strict refusal."""

from __future__ import annotations

import csv
import io
import math
import subprocess
import sys
import tomllib
import warnings
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from uuid import uuid4

import numpy as np
import pytest
import scipy.io
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from conftest import (
    FLIGHTS,
    TRAILING_NAN_TABLE,
    expected_data_warnings,
)
from firefly_vlp.cli import main
from firefly_vlp.errors import InputError
from firefly_vlp.io import (
    load_flight,
    read_estimates,
    read_firefly_mat,
    read_flight,
    write_estimates,
    write_flight,
)
from firefly_vlp.io.canonical import METADATA, stream_columns
from firefly_vlp.io.firefly_mat import LOG_ORIGIN_M, STANDARD_GRAVITY_MPS2
from firefly_vlp.io.outputs import OUTPUT_MARKER
from firefly_vlp.localize import get_localizer
from firefly_vlp.log import DataWarning, FlightLog, Stream, TrailingRowsWarning
from firefly_vlp.optics import Led, Photodiode
from firefly_vlp.testbed import Noise, Testbed

PROPERTY = settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
# pandas 3 deprecates read_csv(float_precision=...), which the readers pass: a known source bug,
# recorded by test_reading_canonical_and_estimates_files_warns_about_nothing; ignored elsewhere.


def assert_same_flight(a: FlightLog, b: FlightLog) -> None:
    """Every stream bit-for-bit (NaN where NaN), the testbed, name and take-off height."""
    assert a.name == b.name
    assert a.testbed == b.testbed
    assert a.takeoff_height_m == b.takeoff_height_m
    assert a.streams.keys() == b.streams.keys()
    for name, s in a.streams.items():
        t = b.streams[name]
        assert s.values.shape == t.values.shape, name
        assert np.array_equal(s.t_s, t.t_s), name
        assert np.array_equal(s.values, t.values, equal_nan=name == "power"), name


def raw_tables(path: Path) -> dict[str, np.ndarray]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # mat-io's pandas option, at import
        import matio

    return {name: table.to_numpy(dtype=float) for name, table in matio.load_from_mat(str(path)).items()}


# --- the real logs ---------------------------------------------------------------------------


@pytest.mark.parametrize("flight", FLIGHTS)
def test_real_log_reads_in_testbed_frame_and_si_units(flights_dir: Path, flight: str) -> None:
    path = flights_dir / f"logcurve_{flight}.mat"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        log = read_firefly_mat(path)
    assert [(w.category, str(w.message)) for w in caught] == [
        (TrailingRowsWarning, m) for m in expected_data_warnings(flight)
    ]
    assert all(issubclass(w.category, DataWarning) for w in caught)
    assert log.name == f"logcurve_{flight}"
    assert log.testbed == Testbed.firefly_logs()
    assert log.testbed.n_leds == 4 and log.power.values.shape[1] == 4
    assert log.takeoff_height_m == LOG_ORIGIN_M[2] == 0.2
    assert log.truth is not None

    # Exactly the logged numbers, converted: ms -> s, µW -> W, g -> m/s², log frame -> testbed.
    raw = raw_tables(path)
    n = {name: len(s) for name, s in log.streams.items()}
    extra = {table: int(table == TRAILING_NAN_TABLE.get(flight)) for table in raw}
    assert len(raw["pr1234"]) == n["power"] + extra["pr1234"]
    assert len(raw["axayaz"]) == n["acceleration"] + extra["axayaz"]
    assert len(raw["xyzrpy"]) == n["truth"] + extra["xyzrpy"] == n["attitude"] + extra["xyzrpy"]
    assert len(raw["asl"]) == n["barometer"] + extra["asl"]
    pr, acc, xyz, asl = raw["pr1234"], raw["axayaz"], raw["xyzrpy"], raw["asl"]
    assert np.array_equal(log.power.t_s, pr[: n["power"], 0] / 1000.0)
    assert np.array_equal(log.power.values, pr[: n["power"], 1:] * 1e-6, equal_nan=True)
    assert np.array_equal(log.acceleration.values, acc[: n["acceleration"], 1:] * STANDARD_GRAVITY_MPS2)
    assert np.array_equal(log.truth.values, xyz[: n["truth"], 1:4] + np.array(LOG_ORIGIN_M))
    rpy = np.radians(xyz[: n["attitude"], 4:7])
    # The attitude as logged, but stabilizer.pitch's inverted legacy sign (io.mapping).
    assert np.allclose(log.attitude.values[:, 0], rpy[:, 0], rtol=0, atol=1e-12)
    assert np.allclose(log.attitude.values[:, 1], -rpy[:, 1], rtol=0, atol=1e-12)
    assert np.allclose(log.attitude.values[:, 2], rpy[:, 2], rtol=0, atol=1e-12)
    assert np.array_equal(log.barometer.values[:, 0], asl[:, 1])

    # Plausible physical magnitudes in SI units.
    assert 122 <= n["power"] <= 253
    assert 20.0 < log.power.t_s[-1] - log.power.t_s[0] < 30.0  # seconds, not ms
    assert np.median(np.diff(log.power.t_s)) == pytest.approx(0.1, abs=0.002)  # 10 Hz
    assert np.median(np.diff(log.acceleration.t_s)) == pytest.approx(0.02, abs=0.001)  # 50 Hz
    assert 1e-6 < np.nanmax(log.power.values) < 1e-5  # watts: a few µW at most
    assert np.all(np.abs(log.truth.values[0, :2] - 1.0) < 0.1)  # take-off near the room centre
    assert log.truth.values[0, 2] == pytest.approx(0.2, abs=0.01)  # photodiode on the pad
    assert 1.5 < log.truth.values[:, 2].max() < 2.0
    assert np.all(np.abs(log.truth.values[:, :2].mean(axis=0) - 1.0) < 0.3)
    assert np.all(np.abs(log.acceleration.values[:40].mean(axis=0)) < 0.1)  # at rest, gravity removed
    assert np.max(np.abs(log.acceleration.values[:, 2])) > 0.5  # m/s², not g
    assert np.all(np.abs(log.attitude.values[:20, :2]) < np.radians(3))  # level on the pad, radians


def test_flight_t1_fixture_drops_the_trailing_acceleration_row(flight_t1: FlightLog) -> None:
    assert flight_t1.name == "logcurve_t1"
    assert np.all(np.isfinite(flight_t1.acceleration.t_s))
    assert np.all(np.diff(flight_t1.acceleration.t_s) > 0)


def test_load_flight_dispatches_mat_and_folder(
    flight_t2: FlightLog, flights_dir: Path, tmp_path: Path
) -> None:
    assert_same_flight(load_flight(flights_dir / "logcurve_t2.mat"), flight_t2)
    write_flight(flight_t2, tmp_path / "t2")
    assert_same_flight(load_flight(tmp_path / "t2"), flight_t2)
    assert_same_flight(load_flight(str(tmp_path / "t2")), flight_t2)


def test_reading_a_mat_under_w_error_raises_nothing(flights_dir: Path, tmp_path: Path) -> None:
    code = (
        "import sys; from firefly_vlp.io import read_firefly_mat; "
        "log = read_firefly_mat(sys.argv[1]); print(len(log.power))"
    )
    run = subprocess.run(
        [sys.executable, "-W", "error", "-c", code, str(flights_dir / "logcurve_t2.mat")],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
        cwd=tmp_path,
    )
    assert run.returncode == 0, run.stderr[-800:]
    assert run.stdout.strip() == "253"


# --- canonical folder: exact round trip -------------------------------------------------------


def test_canonical_round_trip_real_log(flight_t1: FlightLog, tmp_path: Path) -> None:
    folder = write_flight(flight_t1, tmp_path / "t1")
    streams = ["power.csv", "acceleration.csv", "attitude.csv", "barometer.csv", "truth.csv"]
    assert sorted(p.name for p in folder.iterdir()) == sorted([METADATA, *streams, OUTPUT_MARKER])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t1"]  # no temporary left behind
    back = read_flight(folder)
    assert_same_flight(back, flight_t1)
    assert back.testbed == Testbed.firefly_logs()
    assert back.takeoff_height_m == 0.2


def test_canonical_round_trip_synthetic_log(synthetic_log: FlightLog, tmp_path: Path) -> None:
    back = read_flight(write_flight(synthetic_log, tmp_path / "synthetic"))
    assert_same_flight(back, synthetic_log)
    assert back.testbed == Testbed.paper()
    assert back.takeoff_height_m == synthetic_log.takeoff_height_m == 0.2


def test_canonical_round_trip_keeps_nan_power_and_missing_truth(
    synthetic_log: FlightLog, tmp_path: Path
) -> None:
    power = synthetic_log.power.values.copy()
    power[3:9, 1] = np.nan
    power[::7, 3] = np.nan
    power_stream = Stream(synthetic_log.power.t_s, power)
    log = replace(synthetic_log, power=power_stream, truth=None, takeoff_height_m=None)
    back = read_flight(write_flight(log, tmp_path / "f"))
    assert back.truth is None and back.takeoff_height_m is None
    assert_same_flight(back, log)


def test_canonical_csv_layout(synthetic_log: FlightLog, tmp_path: Path) -> None:
    folder = write_flight(synthetic_log, tmp_path / "f")
    for name in synthetic_log.streams:
        header = (folder / f"{name}.csv").read_text().splitlines()[0]
        assert header.split(",") == ["t_s", *stream_columns(name, 4)]
    meta = tomllib.loads((folder / METADATA).read_text())
    assert meta["format"] == "firefly-vlp flight 1"
    assert meta["name"] == "synthetic"


def test_write_flight_refuses_a_non_empty_folder_and_writes_nothing(
    synthetic_log: FlightLog, tmp_path: Path
) -> None:
    target = tmp_path / "f"
    target.mkdir()
    (target / "keep.txt").write_text("mine")
    with pytest.raises(InputError, match="not overwriting"):
        write_flight(synthetic_log, target)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f"]
    assert [p.name for p in target.iterdir()] == ["keep.txt"]
    with pytest.raises(InputError, match="does not exist"):
        write_flight(synthetic_log, tmp_path / "no" / "such" / "f")
    # An existing empty folder is fine.
    (tmp_path / "empty").mkdir()
    assert_same_flight(read_flight(write_flight(synthetic_log, tmp_path / "empty")), synthetic_log)


def test_convert_mat_to_folder_and_folder_to_folder(
    flight_t1: FlightLog, flights_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    first, second = tmp_path / "t1", tmp_path / "t1-again"
    assert main(["convert", str(flights_dir / "logcurve_t1.mat"), str(first)]) == 0
    out, err = capsys.readouterr()
    assert flight_t1.power is not None
    assert out.startswith(f"wrote {first} (logcurve_t1: {len(flight_t1.power)} power, ")
    assert err.splitlines() == ["firefly: warning: " + m for m in expected_data_warnings("t1")]
    assert_same_flight(read_flight(first), flight_t1)

    assert main(["convert", str(first), str(second)]) == 0
    out, err = capsys.readouterr()
    assert out.startswith(f"wrote {second}") and err == ""
    assert_same_flight(read_flight(second), flight_t1)
    for name in (METADATA, *(f"{s}.csv" for s in flight_t1.streams)):
        assert (first / name).read_bytes() == (second / name).read_bytes(), name


# --- estimates file ---------------------------------------------------------------------------


def test_estimates_round_trip(synthetic_log: FlightLog, tmp_path: Path) -> None:
    est = get_localizer("indirect-h-fast").locate(synthetic_log)
    assert set(est.status) == {"ok"}
    back = read_estimates(write_estimates(est, tmp_path / "e.csv"))
    assert np.array_equal(back.t_s, est.t_s)
    assert np.array_equal(back.position_m, est.position_m)
    assert np.array_equal(back.status, est.status)
    assert np.array_equal(back.n_leds, est.n_leds)
    assert np.array_equal(back.evals, est.evals)


def test_estimates_round_trip_with_epochs_before_the_first_fix(
    synthetic_log: FlightLog, tmp_path: Path
) -> None:
    power = synthetic_log.power.values.copy()
    power[:5, :2] = np.nan
    log = replace(synthetic_log, power=Stream(synthetic_log.power.t_s, power))
    est = get_localizer("indirect-h-fast").locate(log)
    assert list(est.status[:5]) == ["none"] * 5
    back = read_estimates(write_estimates(est, tmp_path / "e.csv"))
    assert np.array_equal(back.position_m, est.position_m, equal_nan=True)
    assert np.array_equal(back.status, est.status)


def test_reading_canonical_and_estimates_files_warns_about_nothing(
    synthetic_log: FlightLog, tmp_path: Path
) -> None:
    folder = write_flight(synthetic_log, tmp_path / "f")
    est = write_estimates(get_localizer("indirect-h-fast").locate(synthetic_log), tmp_path / "e.csv")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        read_flight(folder)
        read_estimates(est)


# --- property: any valid FlightLog round-trips exactly -----------------------------------------

finite = st.floats(allow_nan=False, allow_infinity=False)
positive = st.floats(min_value=1e-6, max_value=1e6, allow_nan=False)


@st.composite
def random_testbeds(draw: st.DrawFn) -> Testbed:
    room = tuple(draw(st.floats(0.5, 50.0)) for _ in range(3))
    leds = tuple(
        Led(
            position_m=tuple(draw(st.floats(0.0, r)) for r in room),  # type: ignore[arg-type]
            frequency_hz=draw(positive),
            pt_w=draw(positive),
            lambertian_order=draw(st.floats(0.0, 100.0)),
            gain=draw(positive),
        )
        for _ in range(draw(st.integers(3, 6)))
    )
    photodiode = Photodiode(
        area_m2=draw(positive), fov_half_angle_rad=draw(st.floats(1e-3, math.pi / 2)), gain=draw(positive)
    )
    noise = Noise(log_std=draw(positive), floor_w=draw(st.floats(0.0, 1.0)))
    name = draw(st.text(max_size=12))
    return Testbed(name=name, leds=leds, photodiode=photodiode, noise=noise, room_m=room)


@st.composite
def streams(draw: st.DrawFn, width: int, *, allow_nan: bool = False) -> Stream:
    n = draw(st.integers(2, 12))
    times = st.floats(-1e12, 1e12)  # any clock, short of overflowing np.diff
    t = np.sort(draw(hnp.arrays(np.float64, n, elements=times, unique=True)))
    elements = st.floats(allow_nan=allow_nan, allow_infinity=False)
    return Stream(t, draw(hnp.arrays(np.float64, (n, width), elements=elements)))


@st.composite
def flight_logs(draw: st.DrawFn) -> FlightLog:
    testbed = draw(random_testbeds())
    return FlightLog(
        name=draw(st.text(max_size=16)),
        testbed=testbed,
        power=draw(streams(testbed.n_leds, allow_nan=True)),
        acceleration=draw(streams(3)),
        attitude=draw(streams(3)),
        barometer=draw(streams(1)),
        truth=draw(st.none() | streams(3)),
        takeoff_height_m=draw(st.none() | st.floats(0.0, testbed.room_m[2])),  # inside the room
    )


@PROPERTY
@given(log=flight_logs())
def test_any_valid_flight_round_trips_exactly(log: FlightLog, tmp_path: Path) -> None:
    folder = write_flight(log, tmp_path / uuid4().hex)
    assert_same_flight(read_flight(folder), log)


def test_tilted_led_normal_round_trips_exactly(synthetic_log: FlightLog, tmp_path: Path) -> None:
    tb = synthetic_log.testbed
    tilted = replace(tb, leds=(replace(tb.leds[0], normal=(0.1, 0.1, 0.8)), *tb.leds[1:]))
    log = synthetic_log.with_testbed(tilted)
    assert read_flight(write_flight(log, tmp_path / "f")).testbed == tilted
    # The cause: (0.12309149097933272, 0.12309149097933272, 0.9847319278346618) is re-normalised
    # to (0.12309149097933274, 0.12309149097933274, 0.9847319278346619).
    assert replace(tilted.leds[0]).normal == tilted.leds[0].normal


# --- property: malformed canonical input is refused with InputError, never anything else --------

_t = np.array([0.0, 0.1, 0.2, 0.3, 0.4])
_BASE = FlightLog(
    name="tiny",
    testbed=Testbed.paper(),
    power=Stream(_t, np.full((5, 4), 2e-6)),
    acceleration=Stream(_t, np.zeros((5, 3))),
    attitude=Stream(_t, np.zeros((5, 3))),
    barometer=Stream(_t, np.arange(5.0)),
    truth=Stream(_t, np.ones((5, 3))),
    takeoff_height_m=0.2,
)
STREAMS = ("power", "acceleration", "attitude", "barometer", "truth")


def _rows(path: Path) -> list[list[str]]:
    return list(csv.reader(io.StringIO(path.read_text())))


def _write_rows(path: Path, rows: list[list[str]]) -> None:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerows(rows)
    path.write_text(buf.getvalue())


def _edit_meta(folder: Path, edit: Callable[[dict], None]) -> None:
    meta = tomllib.loads((folder / METADATA).read_text())
    edit(meta)
    (folder / METADATA).write_text(tomli_w.dumps(meta))


@st.composite
def shuffled_time(draw: st.DrawFn) -> Callable[[Path], None]:
    name = draw(st.sampled_from(STREAMS))
    order = draw(st.permutations(range(5)).filter(lambda p: list(p) != sorted(p)))

    def corrupt(folder: Path) -> None:
        rows = _rows(folder / f"{name}.csv")
        _write_rows(folder / f"{name}.csv", [rows[0], *(rows[1 + i] for i in order)])

    return corrupt


@st.composite
def duplicated_time(draw: st.DrawFn) -> Callable[[Path], None]:
    name, i = draw(st.sampled_from(STREAMS)), draw(st.integers(1, 5))

    def corrupt(folder: Path) -> None:
        rows = _rows(folder / f"{name}.csv")
        _write_rows(folder / f"{name}.csv", [*rows[: i + 1], rows[i], *rows[i + 1 :]])

    return corrupt


@st.composite
def renamed_column(draw: st.DrawFn) -> Callable[[Path], None]:
    name = draw(st.sampled_from(STREAMS))
    columns = ["t_s", *stream_columns(name, 4)]
    j = draw(st.integers(0, len(columns) - 1))
    names = st.from_regex(r"[A-Za-z_][A-Za-z0-9_ ]{0,10}", fullmatch=True)
    new = draw(names.filter(lambda s: s != columns[j]))

    def corrupt(folder: Path) -> None:
        rows = _rows(folder / f"{name}.csv")
        rows[0][j] = new
        _write_rows(folder / f"{name}.csv", rows)

    return corrupt


@st.composite
def non_numeric_cell(draw: st.DrawFn) -> Callable[[Path], None]:
    name = draw(st.sampled_from(STREAMS))
    i, j = draw(st.integers(1, 5)), draw(st.integers(0, len(stream_columns(name, 4))))
    text = "x" + draw(st.text(st.characters(codec="utf-8", exclude_characters="\r\n\x00"), max_size=8))

    def corrupt(folder: Path) -> None:
        rows = _rows(folder / f"{name}.csv")
        rows[i][j] = text
        _write_rows(folder / f"{name}.csv", rows)

    return corrupt


@st.composite
def too_few_rows(draw: st.DrawFn) -> Callable[[Path], None]:
    name, keep = draw(st.sampled_from(STREAMS)), draw(st.integers(0, 1))

    def corrupt(folder: Path) -> None:
        rows = _rows(folder / f"{name}.csv")
        _write_rows(folder / f"{name}.csv", rows[: 1 + keep])

    return corrupt


@st.composite
def missing_file(draw: st.DrawFn) -> Callable[[Path], None]:
    # A missing stream file is a partial log (test_partial_folder_loads); without its metadata
    # or without any stream file a folder is not a flight.
    if draw(st.booleans()):
        return lambda folder: (folder / METADATA).unlink()
    return lambda folder: [(folder / f"{s}.csv").unlink() for s in STREAMS if (folder / f"{s}.csv").exists()]


@st.composite
def junk_file(draw: st.DrawFn) -> Callable[[Path], None]:
    name = draw(st.sampled_from([METADATA, *(f"{s}.csv" for s in STREAMS)]))
    junk = draw(st.binary(max_size=64))
    return lambda folder: (folder / name).write_bytes(junk)


@st.composite
def unknown_key(draw: st.DrawFn) -> Callable[[Path], None]:
    key = draw(st.from_regex(r"[a-z][a-z0-9_]{0,10}", fullmatch=True))
    where = draw(st.sampled_from(["top", "testbed", "photodiode", "noise", "led"]))
    known = {
        "top": {"format", "name", "testbed", "takeoff_height_m"},
        "testbed": {"name", "room_m", "photodiode", "noise", "leds", "preset"},
        "photodiode": {"area_m2", "fov_half_angle_rad", "gain"},
        "noise": {"log_std", "floor_w"},
        "led": {"position_m", "frequency_hz", "pt_w", "lambertian_order", "gain", "normal"},
    }[where]
    if key in known:
        key += "_x"
    value = draw(st.integers(0, 9) | st.text(max_size=5))

    def edit(meta: dict) -> None:
        table = {
            "top": meta,
            "testbed": meta["testbed"],
            "photodiode": meta["testbed"]["photodiode"],
            "noise": meta["testbed"]["noise"],
            "led": meta["testbed"]["leds"][-1],
        }[where]
        table[key] = value

    return lambda folder: _edit_meta(folder, edit)


@st.composite
def non_positive_pt_w(draw: st.DrawFn) -> Callable[[Path], None]:
    i = draw(st.integers(0, 3))
    pt = draw(st.integers(max_value=0) | st.floats(max_value=0.0) | st.just(math.nan))

    def edit(meta: dict) -> None:
        meta["testbed"]["leds"][i]["pt_w"] = pt

    return lambda folder: _edit_meta(folder, edit)


@st.composite
def bad_takeoff(draw: st.DrawFn) -> Callable[[Path], None]:
    value = draw(st.sampled_from([math.nan, math.inf, -math.inf, "0.2", True, [0.2]]))

    def edit(meta: dict) -> None:
        meta["takeoff_height_m"] = value

    return lambda folder: _edit_meta(folder, edit)


@st.composite
def non_finite_value(draw: st.DrawFn) -> Callable[[Path], None]:
    name = draw(st.sampled_from(STREAMS[1:]))  # NaN power is allowed; no other stream may have it
    i, j = draw(st.integers(1, 5)), draw(st.integers(0, len(stream_columns(name, 4))))
    text = draw(st.sampled_from(["", "nan", "NaN", "inf", "-inf", "1e999"]))

    def corrupt(folder: Path) -> None:
        rows = _rows(folder / f"{name}.csv")
        rows[i][j] = text
        _write_rows(folder / f"{name}.csv", rows)

    return corrupt


CORRUPTIONS = st.one_of(
    shuffled_time(),
    duplicated_time(),
    renamed_column(),
    non_numeric_cell(),
    too_few_rows(),
    missing_file(),
    junk_file(),
    unknown_key(),
    non_positive_pt_w(),
    bad_takeoff(),
    non_finite_value(),
)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(corrupt=CORRUPTIONS)
def test_malformed_canonical_folder_is_refused_with_input_error(
    corrupt: Callable[[Path], None], tmp_path: Path
) -> None:
    folder = write_flight(_BASE, tmp_path / uuid4().hex)
    corrupt(folder)
    before = {p.name: p.read_bytes() for p in folder.iterdir()}
    with pytest.raises(InputError) as exc:
        read_flight(folder)
    assert "\n" not in str(exc.value)
    with pytest.raises(InputError):
        load_flight(folder)
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == before  # reading changes nothing


@pytest.mark.parametrize(
    "edit",
    [
        pytest.param(lambda m: m["testbed"].__setitem__("room_m", 5), id="room_m-number"),
        pytest.param(lambda m: m["testbed"].__setitem__("room_m", ["a", "b", "c"]), id="room_m-strings"),
        pytest.param(lambda m: m["testbed"].__setitem__("preset", ["paper"]), id="preset-list"),
    ],
)
def test_wrong_typed_testbed_fields_are_refused_with_input_error(
    edit: Callable[[dict], None], tmp_path: Path
) -> None:
    folder = write_flight(_BASE, tmp_path / "f")
    _edit_meta(folder, edit)
    with pytest.raises(InputError):
        read_flight(folder)


def test_infinite_pt_w_is_refused(tmp_path: Path) -> None:
    folder = write_flight(_BASE, tmp_path / "f")
    _edit_meta(folder, lambda m: m["testbed"]["leds"][0].__setitem__("pt_w", math.inf))
    with pytest.raises(InputError):
        read_flight(folder)


# --- malformed .mat input ---------------------------------------------------------------------


@PROPERTY
@given(junk=st.binary(max_size=256))
def test_junk_mat_is_refused_with_input_error(junk: bytes, tmp_path: Path) -> None:
    path = tmp_path / f"{uuid4().hex}.mat"
    path.write_bytes(junk)
    with pytest.raises(InputError):
        load_flight(path)


def test_mat_without_the_four_tables_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "other.mat"
    scipy.io.savemat(path, {"something_else": np.arange(6.0).reshape(2, 3)})
    with pytest.raises(InputError, match="missing table"):
        load_flight(path)
    # Right names but plain matrices rather than MATLAB tables.
    path = tmp_path / "matrices.mat"
    widths = {"xyzrpy": 7, "pr1234": 5, "axayaz": 4, "asl": 2}
    scipy.io.savemat(path, {name: np.ones((3, k)) for name, k in widths.items()})
    with pytest.raises(InputError, match="columns"):
        load_flight(path)


def _corrupt_mat(tmp_path: Path) -> Path:
    """A MATLAB v5 file with a damaged variable header (found by fuzzing)."""
    buf = io.BytesIO()
    scipy.io.savemat(buf, {"xyzrpy": np.ones((3, 7))})
    data = buf.getvalue()
    assert data[0xB0:0xB6] == b"xyzrpy"
    path = tmp_path / "damaged.mat"
    path.write_bytes(data[:0xB5] + b"G8" + data[0xC5:])
    return path


def test_damaged_mat_gives_an_error_line_not_a_crash(tmp_path: Path) -> None:
    path = _corrupt_mat(tmp_path)
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "firefly_vlp",
            "locate",
            str(path),
            "--method",
            "indirect-h-fast",
            "--out",
            str(tmp_path / "out.csv"),
        ],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert run.returncode == 2, (run.returncode, run.stderr[-500:])
    assert run.stderr.startswith("firefly: error:")

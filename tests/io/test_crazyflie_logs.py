"""Crazyflie logs: the mapping, cfclient CSV exports, uSD-card logs, motion capture, partial logs."""

from __future__ import annotations

import dataclasses
import os
import struct
import warnings
import zlib
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_io import assert_same_flight

from firefly_vlp.analysis.tilt import attitude_motion_correlation
from firefly_vlp.channel import rotation_matrix
from firefly_vlp.cli import main
from firefly_vlp.errors import InputError
from firefly_vlp.flight import PaperRoute
from firefly_vlp.io import load_flight, load_mapping, read_firefly_mat, read_flight
from firefly_vlp.io.crazyflie_logs import cfclient_samples
from firefly_vlp.io.firefly_mat import MAT_VARIABLES, _read_tables
from firefly_vlp.io.mapped_flight import flight_from_samples
from firefly_vlp.io.mapping import STANDARD_GRAVITY_MPS2, LogMapping, default_mapping_toml, mapping_from_table
from firefly_vlp.io.mocap import MocapRecording, align_mocap
from firefly_vlp.io.usd_log import decode_usd_log, encode_usd_log
from firefly_vlp.localize import METHODS, get_localizer
from firefly_vlp.log import DataWarning, FlightLog
from firefly_vlp.simulate.direct_readings import DirectReadings
from firefly_vlp.simulate.simulator import SimulationParams, simulate_flight
from firefly_vlp.testbed import Testbed

#: The paper's testbed read by the direct-readings receiver (no receiver chain).
PAPER_DIRECT = SimulationParams(testbed=Testbed.paper(), receiver=DirectReadings())
#: The logs' testbed read by the direct-readings receiver (no receiver chain).
LOGS_DIRECT = SimulationParams(testbed=Testbed.firefly_logs(), receiver=DirectReadings())


REPO_ROOT = Path(__file__).resolve().parents[2]


def usd_dir() -> Path:
    return Path(os.environ.get("CRAZYFLIE_USD_DIR", str(REPO_ROOT / "../shared/data/crazyflie-usd")))


@pytest.fixture(scope="module")
def usd_folder() -> Path:
    folder = usd_dir()
    if not (folder / "flow_carpet_log01").is_file() or not (folder / "flow_carpet_mocap01.npy").is_file():
        pytest.skip(f"Crazyflie uSD logs not found in {folder} (set CRAZYFLIE_USD_DIR)")
    return folder


def run(args: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    status = main(args)
    out, err = capsys.readouterr()
    return status, out, err


def assert_one_line_error(status: int, err: str, *fragments: str) -> None:
    assert status == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("firefly: error: "), err
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])


# --- the mapping --------------------------------------------------------------------------------


def test_default_mapping_lists_its_variables_and_chooses_the_first_present_source() -> None:
    m = LogMapping.firefly_deck()
    names = m.variables()
    assert names[:4] == ("PD_ADC.Pr_1", "PD_ADC.Pr_2", "PD_ADC.Pr_3", "PD_ADC.Pr_4")
    assert {"baro.asl", "stateEstimate.ax", "acc.x", "stabilizer.pitch", "gyro.z", "stateEstimate.z"} <= set(
        names
    )
    assert len(names) == len(set(names))
    toc = {"acc.x", "acc.y", "acc.z", "stateEstimate.ax", "stateEstimate.ay", "stateEstimate.az", "baro.asl"}
    chosen = m.choose(toc)
    assert set(chosen) == {"acceleration", "barometer"}
    assert chosen["acceleration"].variables[0] == "stateEstimate.ax"  # the first source wins
    assert m.choose(toc - {"stateEstimate.az"})["acceleration"].variables[0] == "acc.x"
    assert m.variables(toc) == ("baro.asl", "stateEstimate.ax", "stateEstimate.ay", "stateEstimate.az")


def test_default_mapping_round_trips_through_its_toml(tmp_path: Path) -> None:
    path = tmp_path / "map.toml"
    path.write_text(default_mapping_toml())
    assert load_mapping(path) == LogMapping.firefly_deck()
    assert load_mapping(None) == LogMapping.firefly_deck()


@pytest.mark.parametrize(
    ("table", "fragment"),
    [
        ({"power": {"variables": ["a.b"], "unit": "furlong"}}, "unit 'furlong' unknown"),
        ({"barometer": {"variables": ["a.b", "a.c"], "unit": "m"}}, "needs 1 variable"),
        ({"frame": {"axes": ["x", "x", "z"]}}, "not a signed order"),
        ({"frame": {"attitude_axes": ["roll", "pitch", "heading"]}}, "not a signed order"),
        ({"frame": {"origin_m": [0, 0]}}, "expected 3 values"),
        ({"testbed": "moon"}, "moon"),
        ({"colour": "red"}, "unknown key 'colour'"),
        ({"acceleration": {"variables": ["a.x", "a.y", "a.z"], "unit": "g", "frame": "sideways"}}, "frame"),
    ],
)
def test_bad_mapping_is_refused_by_name(table: dict, fragment: str) -> None:
    with pytest.raises(InputError, match=fragment):
        mapping_from_table(table, "map.toml")


def test_mapping_toml_through_the_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # A block logging renamed variables, in mW and m/s² with the body frame: a mapping says so.
    folder = tmp_path / "export"
    folder.mkdir()
    t_ms = np.arange(0, 3000, 100.0)
    rows = ["Timestamp,deck.p1,deck.p2,deck.p3,deck.p4,baro.asl"]
    rows += [f"{t:g},0.001,0.002,0.003,0.004,{100 + t / 1e4:g}" for t in t_ms]
    (folder / "block.csv").write_text("\n".join(rows) + "\n")
    mapping = tmp_path / "map.toml"
    mapping.write_text(
        '[[power]]\nvariables = ["deck.p1", "deck.p2", "deck.p3", "deck.p4"]\nunit = "mW"\n'
        "[frame]\norigin_m = [0.0, 0.0, 0.0]\n"
    )
    status, _, err = run(["convert", str(folder), str(tmp_path / "out"), "--mapping", str(mapping)], capsys)
    assert status == 0, err
    log = read_flight(tmp_path / "out")
    assert log.power is not None and log.barometer is not None
    assert np.array_equal(log.power.values[0], np.array([0.001, 0.002, 0.003, 0.004]) * 1e-3)
    assert np.array_equal(log.power.t_s, t_ms / 1000.0)
    assert log.acceleration is None and log.attitude is None and log.truth is None


# --- cfclient CSV: the eight paper flights ------------------------------------------------------


def write_cfclient_export(mat: Path, folder: Path) -> None:
    """The .mat flight as cfclient would have logged it: one CSV per table (a log block),
    ``Timestamp`` in ms, each column under its Crazyflie variable name, numbers in full."""
    folder.mkdir()
    for name, table in _read_tables(mat).items():
        header = ["Timestamp", *MAT_VARIABLES[name]]
        lines = [",".join(header)]
        lines += [",".join(repr(float(v)) for v in row) for row in table if np.isfinite(row[0])]
        (folder / f"{name}.csv").write_text("\n".join(lines) + "\n")


@pytest.mark.slow
def test_cfclient_export_of_the_paper_flights_reproduces_the_mat_results(
    flights_dir: Path, tmp_path: Path
) -> None:
    logs = {}
    for i in range(1, 9):
        mat = flights_dir / f"logcurve_t{i}.mat"
        folder = tmp_path / f"logcurve_t{i}"
        write_cfclient_export(mat, folder)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DataWarning)  # the known trailing rows of the .mat
            from_mat = read_firefly_mat(mat)
        from_csv = load_flight(folder)
        assert_same_flight(from_csv, from_mat)  # every stream bit for bit
        logs[i] = (from_mat, from_csv)
    # And so every method's estimates (all methods on one flight, two on a second).
    for i, methods in ((1, list(METHODS)), (6, ["firefly", "fusion"])):
        for method in methods:
            a = get_localizer(method).locate(logs[i][0])
            b = get_localizer(method).locate(logs[i][1])
            assert np.array_equal(a.position_m, b.position_m, equal_nan=True), (i, method)
            assert np.array_equal(a.status, b.status), (i, method)


def _block(folder: Path, text: str, name: str = "block.csv") -> Path:
    folder.mkdir(exist_ok=True)
    (folder / name).write_text(text)
    return folder


GOOD_BLOCK = "Timestamp,baro.asl\n0,1.0\n20,1.1\n40,1.2\n"


@pytest.mark.parametrize(
    ("text", "fragments"),
    [
        ("Timestamp,baro.asl,baro.asl\n0,1,1\n20,1,1\n", ("column 'baro.asl' appears twice",)),
        ("Timestamp,baro asl\n0,1\n20,1\n", ("'baro asl' is not a log variable name",)),
        ("time,baro.asl\n0,1\n20,1\n", ("first column is 'time'",)),
        ("Timestamp,baro.asl\n0,1\n20,abc\n", ("line 3", "baro.asl is not a number")),
        ("Timestamp,baro.asl\n0,1\n20,1\n20,2\n", ("line 4", "does not increase")),
        ("Timestamp,baro.asl\n0,1\n40,1\n20,2\n", ("line 4", "does not increase")),
        ("Timestamp,baro.asl\n0,1\n20\n", ("line 3", "1 cells")),
        ("Timestamp,PD_ADC.Pr_1,PD_ADC.Pr_2,PD_ADC.Pr_3\n0,1,1,1\n20,1,1,1\n", ("PD_ADC.Pr_4 is missing",)),
        ("Timestamp,pm.vbat\n0,3.7\n20,3.7\n", ("none of the mapping's variables",)),
        ("", ("empty file",)),
    ],
)
def test_malformed_cfclient_csv_gives_one_line_and_exit_2(
    text: str, fragments: tuple[str, ...], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = _block(tmp_path / "export", text)
    before = (folder / "block.csv").read_bytes()
    status, _, err = run(["convert", str(folder), str(tmp_path / "out")], capsys)
    assert_one_line_error(status, err, *fragments)
    assert not (tmp_path / "out").exists()
    assert (folder / "block.csv").read_bytes() == before


def test_cfclient_blocks_keep_their_own_time_stamps_and_a_variable_in_two_blocks_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = _block(tmp_path / "export", GOOD_BLOCK)
    acc = "Timestamp,stateEstimate.ax,stateEstimate.ay,stateEstimate.az\n" + "".join(
        f"{t},0,0,{t / 1000}\n" for t in range(5, 100, 10)
    )
    _block(folder, acc, "acc.csv")
    samples = cfclient_samples(folder)
    assert len(samples["baro.asl"][0]) == 3 and len(samples["stateEstimate.ax"][0]) == 10
    log = load_flight(folder)
    assert log.acceleration is not None and log.barometer is not None
    assert np.array_equal(log.acceleration.t_s, np.arange(5, 100, 10) / 1000.0)
    assert np.array_equal(log.barometer.t_s, np.array([0.0, 0.02, 0.04]))
    assert np.allclose(log.acceleration.values[:, 2], np.arange(5, 100, 10) / 1000 * STANDARD_GRAVITY_MPS2)
    _block(folder, "Timestamp,baro.asl\n0,1\n20,1\n", "again.csv")
    status, _, err = run(["convert", str(folder), str(tmp_path / "out")], capsys)
    assert_one_line_error(status, err, "baro.asl is also logged in")


# --- partial logs ---------------------------------------------------------------------------------


def test_a_flight_with_powers_only_runs_the_methods_that_need_only_powers(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    full = simulate_flight(LOGS_DIRECT, PaperRoute(), np.random.default_rng(3))
    powers_only = FlightLog(name="powers", testbed=full.testbed, power=full.power, truth=full.truth)
    for name in METHODS:
        localizer = get_localizer(name)
        try:
            estimates = localizer.locate(powers_only)
        except InputError as exc:
            assert "stream" in str(exc) and "\n" not in str(exc), (name, exc)
            assert name not in ("indirect-h", "indirect-h-fast", "pso"), exc
        else:
            assert name in ("indirect-h", "indirect-h-fast", "pso"), name
            assert len(estimates) == len(full.power)  # type: ignore[arg-type]

    from firefly_vlp.io import write_flight

    folder = write_flight(powers_only, tmp_path / "powers")
    from firefly_vlp.io.outputs import OUTPUT_MARKER  # the folder's manifest (io.outputs)

    assert sorted(p.name for p in folder.iterdir()) == sorted(
        [OUTPUT_MARKER, "flight.toml", "power.csv", "truth.csv"]
    )
    status, _, err = run(
        ["locate", str(folder), "--method", "firefly", "--out", str(tmp_path / "e.csv")], capsys
    )
    assert_one_line_error(status, err, "has no attitude stream", "firefly")
    assert not (tmp_path / "e.csv").exists()
    status, _, err = run(["locate", str(folder), "--method", "pso", "--out", str(tmp_path / "e.csv")], capsys)
    assert status == 0, err

    no_power = dataclasses.replace(full, power=None)
    folder = write_flight(no_power, tmp_path / "no-power")
    status, _, err = run(
        ["locate", str(folder), "--method", "indirect-h", "--out", str(tmp_path / "f.csv")], capsys
    )
    assert_one_line_error(status, err, "has no power stream")


# --- uSD-card logs: synthetic -------------------------------------------------------------------

EVENTS = (
    ("estBarometer", (("baro.asl", "f"), ("baro.temp", "f"))),
    ("estTOF", (("distance", "f"),)),
    ("counter", (("n", "H"), ("flag", "B"))),
)


def small_log(version: int = 2) -> bytes:
    scale = 1000 if version == 2 else 1
    records = []
    for k in range(30):
        records.append(("estBarometer", (1000 + 20 * k) * scale, (100.0 + 0.01 * k, 25.0)))
        if k % 3 == 0:
            records.append(("estTOF", (1005 + 20 * k) * scale, (0.5,)))
        records.append(("counter", (1007 + 20 * k) * scale, (k, k % 2)))
    return encode_usd_log(version, list(EVENTS), records)


@pytest.mark.parametrize("version", [1, 2])
def test_usd_log_decodes_each_event_at_its_own_rate(version: int, tmp_path: Path) -> None:
    data = small_log(version)
    log = decode_usd_log(data)
    assert log.version == version
    baro = log.tables["estBarometer"]
    assert len(baro.t_s) == 30 and len(log.tables["estTOF"].t_s) == 10
    assert np.allclose(baro.t_s, (1000 + 20 * np.arange(30)) / 1000.0, rtol=0, atol=1e-12)
    assert np.array_equal(baro.values["baro.asl"], np.float32(100.0 + 0.01 * np.arange(30)).astype(float))
    path = tmp_path / "log00"
    path.write_bytes(data)
    flight = load_flight(path)  # a barometer-only flight
    assert flight.streams.keys() == {"barometer"}


def _cli_on(data: bytes, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    path = tmp_path / "log00"
    path.write_bytes(data)
    status, out, err = run(["convert", str(path), str(tmp_path / "out")], capsys)
    assert path.read_bytes() == data
    return status, out, err


def _with_crc(body: bytes) -> bytes:
    return body + struct.pack("<I", zlib.crc32(body))


@pytest.mark.parametrize(
    ("make", "fragments"),
    [
        (lambda d: b"", ("empty file",)),
        (lambda d: b"\x00" + d[1:], ("not a flight",)),
        (lambda d: bytes([0xBC]) + b"\x07\x00" + d[3:], ("version 7 unknown",)),
        (lambda d: d[: len(encode_usd_log(2, list(EVENTS), [])) - 4], ("only a header",)),
        (lambda d: d[:20], ("header cut short",)),
        (lambda d: d[:-10] + bytes([d[-10] ^ 0xFF]) + d[-9:], ("CRC-32 check failed", "damaged")),
        (lambda d: _with_crc(d[:-4] + b"\x01"), ("do not fit the header",)),
        (lambda d: encode_usd_log(2, [], []), ("none of the mapping's variables",)),
    ],
    ids=[
        "zero-length",
        "wrong-magic",
        "unknown-version",
        "header-only",
        "header-cut",
        "crc",
        "trailing",
        "no-events",
    ],
)
def test_bad_usd_log_gives_one_line_and_exit_2(
    make, fragments: tuple[str, ...], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    status, _, err = _cli_on(make(small_log()), tmp_path, capsys)
    assert_one_line_error(status, err, *fragments)
    assert not (tmp_path / "out").exists()


def test_cut_short_usd_log_keeps_every_complete_event_and_warns(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data = small_log()
    whole = decode_usd_log(data)
    cut = data[: -4 - 5]  # the CRC gone and 5 bytes into the last event (a counter: 2+8+3 bytes)
    with pytest.warns(
        DataWarning,
        match=r"cut short.*kept 69 complete events, dropped the last 8 byte\(s\) \(part of counter\)",
    ):
        log = decode_usd_log(cut)
    for name, table in whole.tables.items():
        kept = log.tables[name]
        n = len(kept.t_s)
        assert n == len(table.t_s) - (name == "counter")
        assert np.array_equal(kept.t_s, table.t_s[:n])
    status, _, err = _cli_on(cut, tmp_path, capsys)
    assert status == 0, err
    assert err.startswith("firefly: warning: ") and "cut short" in err
    assert len(read_flight(tmp_path / "out").barometer) == 30  # type: ignore[arg-type]


TYPE_VALUES = {
    "b": st.integers(-128, 127),
    "B": st.integers(0, 255),
    "h": st.integers(-(2**15), 2**15 - 1),
    "H": st.integers(0, 2**16 - 1),
    "i": st.integers(-(2**31), 2**31 - 1),
    "I": st.integers(0, 2**32 - 1),
    "f": st.floats(width=32, allow_nan=False),
    "e": st.floats(width=16, allow_nan=False),
    "d": st.floats(allow_nan=False),
}


@st.composite
def event_tables(draw: st.DrawFn) -> tuple[int, list, list]:
    version = draw(st.sampled_from([1, 2]))
    n_types = draw(st.integers(1, 4))
    events = []
    for k in range(n_types):
        n_vars = draw(st.integers(0, 4))
        chars = draw(st.lists(st.sampled_from(sorted(TYPE_VALUES)), min_size=n_vars, max_size=n_vars))
        events.append((f"ev{k}", tuple((f"g{k}.v{j}", c) for j, c in enumerate(chars))))
    records = []
    stamp = draw(st.integers(0, 1000))
    for _ in range(draw(st.integers(0, 40))):
        k = draw(st.integers(0, n_types - 1))
        stamp += draw(st.integers(0, 50))
        values = tuple(draw(TYPE_VALUES[c]) for _, c in events[k][1])
        records.append((f"ev{k}", stamp, values))
    return version, events, records


@settings(max_examples=80, deadline=None)
@given(table=event_tables())
def test_usd_reader_round_trips_any_event_table(table: tuple[int, list, list]) -> None:
    version, events, records = table
    log = decode_usd_log(encode_usd_log(version, events, records))
    assert log.version == version
    per_second = 1e3 if version == 1 else 1e6
    for name, variables in events:
        mine = [r for r in records if r[0] == name]
        decoded = log.tables[name]
        assert np.array_equal(decoded.t_s, np.array([r[1] for r in mine], dtype=float) / per_second)
        for j, (var, _) in enumerate(variables):
            assert np.array_equal(decoded.values[var], np.array([r[2][j] for r in mine], dtype=float))


@settings(max_examples=300, deadline=None)
@given(
    data=st.one_of(
        st.binary(max_size=200),
        st.binary(max_size=200).map(lambda b: bytes([0xBC, 2, 0]) + b),
        st.binary(max_size=200).map(lambda b: small_log()[: len(b) * 3] + b),
    )
)
def test_random_bytes_never_raise_anything_but_input_error(data: bytes) -> None:
    only_input_errors(lambda: decode_usd_log(data))


def only_input_errors(read: Callable[[], object]) -> None:
    """``read()`` succeeds (a cut log's warning aside) or raises a one-line InputError; any
    other exception fails the test."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DataWarning)
        try:
            read()
        except InputError as exc:
            assert "\n" not in str(exc)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    cut=st.integers(0, 2000), flips=st.lists(st.tuples(st.integers(0, 2000), st.integers(1, 255)), max_size=3)
)
def test_damaged_usd_files_load_or_give_input_error(cut: int, flips: list, tmp_path: Path) -> None:
    # Through the whole reader (decode, samples, mapping, FlightLog): only InputError, or a flight.
    data = bytearray(small_log())[: max(len(small_log()) - cut, 0)]
    for at, bits in flips:
        if at < len(data):
            data[at] ^= bits
    path = tmp_path / f"log-{cut}-{len(flips)}"
    path.write_bytes(bytes(data))
    only_input_errors(lambda: load_flight(path))


# --- uSD-card log + motion capture: the real flight ------------------------------------------


def raw_events(path: Path) -> dict[str, np.ndarray]:
    """An independent decode of the format (a plain struct loop): event name -> (n, 1 + k)."""
    data = path.read_bytes()
    version, count = struct.unpack_from("<HH", data, 1)
    offset, types = 5, {}
    for _ in range(count):
        (eid,) = struct.unpack_from("<H", data, offset)
        end = data.index(b"\0", offset + 2)
        name, offset = data[offset + 2 : end].decode(), end + 1
        (nv,) = struct.unpack_from("<H", data, offset)
        offset += 2
        chars = ""
        for _ in range(nv):
            end = data.index(b"\0", offset)
            chars += data[offset:end].decode()[-2]
            offset = end + 1
        types[eid] = (name, struct.Struct("<H" + ("I" if version == 1 else "Q") + chars))
    rows: dict[str, list] = {name: [] for name, _ in types.values()}
    while offset < len(data) - 4:
        name, s = types[struct.unpack_from("<H", data, offset)[0]]
        rows[name].append(s.unpack_from(data, offset)[1:])
        offset += s.size
    return {name: np.array(r, dtype=float) for name, r in rows.items()}


@pytest.fixture(scope="module")
def flow_flight(usd_folder: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    out = tmp_path_factory.mktemp("flow") / "OUT"
    args = [
        "convert",
        str(usd_folder / "flow_carpet_log01"),
        "--mocap",
        str(usd_folder / "flow_carpet_mocap01.npy"),
    ]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        import contextlib
        import io

        buffer = io.StringIO()
        with contextlib.redirect_stdout(buffer):
            assert main([*args, str(out)]) == 0
    return out, buffer.getvalue()


def test_usd_flight_attitudes_tilt_where_it_accelerates(flow_flight: tuple[Path, str]) -> None:
    """Bitcraze's uSD flight: the attitude from its IMU and the motion capture's both tilt the
    thrust where the motion capture's second derivative says it accelerates (+0.97 / +0.98 and
    +0.98 / +0.99 in x / y; the paper's attitude mapping mirrored y: −0.98)."""
    log = read_flight(flow_flight[0])
    for attitude in (log.attitude, log.truth_attitude):
        cx, cy = attitude_motion_correlation(log, attitude)
        assert cx > 0.9 and cy > 0.9, (cx, cy)


def test_converted_usd_flight_keeps_the_raw_samples(usd_folder: Path, flow_flight: tuple[Path, str]) -> None:
    out, printed = flow_flight
    assert "motion capture aligned" in printed and "residual RMS" in printed
    log = read_flight(out)
    raw = raw_events(usd_folder / "flow_carpet_log01")
    baro, acc, gyro = raw["estBarometer"], raw["estAcceleration"], raw["estGyroscope"]
    assert log.barometer is not None and log.gyroscope is not None and log.acceleration is not None
    assert log.attitude is not None
    # Barometer: baro.asl in m, as logged; gyroscope: deg/s -> rad/s.
    assert np.array_equal(log.barometer.t_s, baro[:, 0] / 1e6)
    assert np.array_equal(log.barometer.values[:, 0], baro[:, 1])
    assert np.array_equal(log.gyroscope.t_s, gyro[:, 0] / 1e6)
    assert np.array_equal(log.gyroscope.values, np.radians(gyro[:, 1:4]))
    # Acceleration: body frame in g with gravity -> world frame m/s² without; undo it with the
    # log's own attitude (the default mapping's frame leaves it as it is).
    assert np.array_equal(log.acceleration.t_s, acc[:, 0] / 1e6)
    att = log.attitude.values
    k = np.maximum(np.searchsorted(log.attitude.t_s, log.acceleration.t_s, side="right") - 1, 0)
    att_log = att[k]
    world = log.acceleration.values + np.array([0.0, 0.0, STANDARD_GRAVITY_MPS2])
    body_g = np.einsum("nji,nj->ni", rotation_matrix(att_log), world) / STANDARD_GRAVITY_MPS2
    assert np.allclose(body_g, acc[:, 1:4], rtol=0, atol=1e-12)
    assert len(log.acceleration) == len(acc) and len(log.barometer) == len(baro)


def test_motion_capture_truth_follows_the_range_sensor(
    usd_folder: Path, flow_flight: tuple[Path, str]
) -> None:
    log = read_flight(flow_flight[0])
    assert log.truth is not None and log.truth_attitude is not None and log.attitude is not None
    tof = raw_events(usd_folder / "flow_carpet_log01")["estTOF"]
    t, distance = tof[:, 0] / 1e6, tof[:, 1]
    height = np.interp(t, log.truth.t_s, log.truth.values[:, 2], left=np.nan, right=np.nan)
    height = height - LogMapping().frame.origin_m[2]  # the log's frame: 0 on the floor
    airborne = np.isfinite(height) & (height > 0.2)
    assert airborne.sum() > 1000
    assert np.median(np.abs(height[airborne] - distance[airborne])) < 0.05
    # The markers' attitude and the IMU's complementary filter agree (both through one mapping).
    imu = log.attitude.interpolate(log.truth_attitude.t_s)
    tilt_error = np.degrees(np.abs(imu[:, :2] - log.truth_attitude.values[:, :2]))
    assert np.all(np.median(tilt_error, axis=0) < 3.0)
    # The world-frame acceleration (IMU rotated by its attitude, gravity removed) is the truth's
    # second derivative, axis by axis, in the testbed frame (both smoothed over 0.5 s).
    assert log.acceleration is not None
    t = np.arange(log.truth.t_s[0] + 1, log.truth.t_s[-1] - 1, 0.05)
    second = np.gradient(np.gradient(log.truth.interpolate(t), t, axis=0), t, axis=0)
    kernel = np.ones(10) / 10

    def smooth(x: np.ndarray) -> np.ndarray:
        return np.stack([np.convolve(x[:, j], kernel, mode="same") for j in range(3)], axis=-1)

    measured, expected = smooth(log.acceleration.interpolate(t)), smooth(second)
    for axis in range(3):
        assert np.corrcoef(measured[:, axis], expected[:, axis])[0, 1] > 0.9, axis
        assert abs(np.mean(measured[:, axis] - expected[:, axis])) < 0.05, axis


@pytest.mark.parametrize("events", [True, False], ids=["marker-events", "heights-only"])
def test_mocap_alignment_recovers_a_known_clock_and_frame(events: bool) -> None:
    # A synthetic flight as truth; the "mocap" sees it in a turned, shifted frame on a clock
    # 2.5 s late running 800 ppm fast; the log has the truth as its estimate and a range sensor.
    flight = simulate_flight(PAPER_DIRECT, PaperRoute(), np.random.default_rng(5))
    truth = flight.truth
    assert truth is not None and flight.attitude is not None
    t = np.arange(truth.t_s[0], truth.t_s[-1], 1 / 300)
    p = truth.interpolate(t)
    yaw = np.radians(30.0)
    rot = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
    shift = np.array([0.4, -1.2, 0.05])
    p_mocap = (p - shift) @ rot  # so that rot·p_mocap + shift = p
    att = flight.attitude.interpolate(t)
    r_mocap = np.einsum("ji,njk->nik", rot, rotation_matrix(att))
    t0, drift, offset = 100.0, 800e-6, 2.5
    t_mocap = t0 + (t - t[0] + offset) / (1 + drift)
    rec = MocapRecording(t_mocap, p_mocap, r_mocap)
    samples = {f"stateEstimate.{a}": (truth.t_s, truth.values[:, j]) for j, a in enumerate("xyz")}
    samples["estTOF:distance"] = (truth.t_s, truth.values[:, 2] - 0.03)
    if events:
        samples["activeMarkerModeChanged:mode"] = (np.array([t[0] + 0.4, t[-1]]), np.array([1.0, 0.0]))
    fit = align_mocap(rec, samples, LogMapping(), "synthetic")
    assert abs(fit.drift_ppm - 800) < 20
    assert abs(fit.rotation_deg - 30.0) < 0.05
    assert fit.residual_m < 2e-3
    inside = (truth.t_s > fit.t_s[0] + 0.1) & (truth.t_s < fit.t_s[-1] - 0.1)
    back = np.stack([np.interp(truth.t_s[inside], fit.t_s, fit.position_m[:, j]) for j in range(3)], axis=-1)
    assert np.max(np.abs(back - truth.values[inside])) < 5e-3
    assert np.max(np.abs(fit.attitude_rad - att)) < 1e-9
    # A recording whose heights are not this flight's (mirrored) does not fit, and says so.
    mirrored = p_mocap.copy()
    mirrored[:, 2] = 2 * mirrored[:, 2].mean() - mirrored[:, 2]
    wrong = MocapRecording(rec.t_s, mirrored, r_mocap)
    with pytest.warns(DataWarning, match="fits the log's estTOF:distance only to"):
        align_mocap(wrong, samples, LogMapping(), "synthetic")


def test_body_frame_acceleration_with_gravity_becomes_world_frame_without() -> None:
    # A tilted, resting IMU: the world-frame acceleration is zero, whatever the attitude.
    t = np.arange(0, 1, 0.01)
    attitude_deg = np.array([10.0, -5.0, 40.0])
    legacy = attitude_deg * np.array([1, -1, 1])  # as stabilizer.* logs it
    g_body = rotation_matrix(np.radians(attitude_deg)).T @ np.array([0, 0, 1.0])
    samples = {f"acc.{a}": (t, np.full_like(t, g_body[j])) for j, a in enumerate("xyz")}
    samples |= {
        f"stabilizer.{a}": (t, np.full_like(t, legacy[j])) for j, a in enumerate(("roll", "pitch", "yaw"))
    }
    log = flight_from_samples(samples, LogMapping(), name="rest", where="test")
    assert log.acceleration is not None and log.attitude is not None
    assert np.allclose(log.acceleration.values, 0.0, atol=1e-12)
    # The true attitude: stabilizer.pitch's legacy sign undone, the frame's attitude as it is.
    assert np.allclose(np.degrees(log.attitude.values[0]), attitude_deg)


def test_convert_refuses_an_output_named_like_an_input(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = _block(tmp_path / "export", GOOD_BLOCK)
    for name in ("out.mat", "out.csv", "out.npy"):
        status, _, err = run(["convert", str(folder), str(tmp_path / name)], capsys)
        assert_one_line_error(status, err, "looks like an input file")
        assert not (tmp_path / name).exists()


def test_the_readme_s_mapping_is_the_default(tmp_path: Path) -> None:
    readme = (REPO_ROOT / "README.md").read_text()
    section = readme[readme.index("## Bring your own Crazyflie") :]
    block = section[section.index("```toml\n") + 8 :]
    path = tmp_path / "map.toml"
    path.write_text(block[: block.index("```")])
    assert load_mapping(path) == LogMapping.firefly_deck()


@pytest.mark.parametrize("form", ["csv", "npy", "pose"])
def test_mocap_files_give_the_body_s_position_and_attitude(form: str, tmp_path: Path) -> None:
    from firefly_vlp.io.mocap import read_mocap

    rng = np.random.default_rng(1)
    n = 50
    t_s = np.arange(n) / 100.0
    p = rng.uniform(-1, 1, (n, 3))
    att = rng.uniform(-0.3, 0.3, (n, 3))
    rot = rotation_matrix(att)
    offsets = {
        "centre": (0, 0, 0),
        "-x": (-0.035, 0, 0),
        "+x": (0.035, 0, 0),
        "-y": (0, -0.035, 0),
        "+y": (0, 0.035, 0),
    }
    markers = np.concatenate([p + rot @ np.array(offsets[m]) for m in LogMapping().mocap.markers], axis=1)
    mapping = LogMapping()
    if form == "csv":
        path = tmp_path / "mocap.csv"
        header = ["t_s", *(f"m{k}_{a}" for k in range(5) for a in "xyz")]
        rows = [",".join(header)] + [
            ",".join(repr(float(v)) for v in (t, *row)) for t, row in zip(t_s, markers, strict=True)
        ]
        path.write_text("\n".join(rows) + "\n")
    elif form == "npy":
        path = tmp_path / "mocap.npy"
        table = np.column_stack([t_s * 1000.0, markers])
        table[7, 4] = np.nan  # a row where a marker was not seen: dropped
        np.save(path, table)
    else:
        path = tmp_path / "pose.npy"
        np.save(path, np.column_stack([t_s * 1000.0, p, np.degrees(att)]))
        mapping = dataclasses.replace(mapping, mocap=dataclasses.replace(mapping.mocap, layout="pose"))
    rec = read_mocap(path, mapping)
    keep = np.arange(n) != 7 if form == "npy" else np.ones(n, dtype=bool)
    assert np.allclose(rec.t_s, t_s[keep], rtol=0, atol=1e-12)
    assert np.allclose(rec.position_m, p[keep], rtol=0, atol=1e-12)
    assert np.allclose(rec.rotation, rot[keep], rtol=0, atol=1e-9)
    bad = tmp_path / "bad.npy"
    np.save(bad, np.zeros((20, 4)))
    with pytest.raises(InputError, match="4 columns, expected 16"):
        read_mocap(bad, LogMapping())


def test_convert_names_the_logged_variables_the_mapping_does_not_use(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = _block(tmp_path / "export", "Timestamp,baro.asl,pm.vbat,PD_ADC.Pr1\n0,1,3.7,2\n20,1.1,3.7,2\n")
    status, out, err = run(["convert", str(folder), str(tmp_path / "out")], capsys)
    assert status == 0, err
    assert "not in the mapping, not converted: PD_ADC.Pr1, pm.vbat" in out  # a typo shows
    assert read_flight(tmp_path / "out").streams.keys() == {"barometer"}


def test_the_mat_reader_takes_a_mapping_s_frame(flight_t1: FlightLog, flights_dir: Path) -> None:
    frame = dataclasses.replace(LogMapping().frame, origin_m=(0.0, 0.0, 0.0), axes=("-y", "x", "z"))
    mapping = dataclasses.replace(LogMapping(), frame=frame)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DataWarning)
        log = read_firefly_mat(flights_dir / "logcurve_t1.mat", mapping=mapping)
    assert log.truth is not None and flight_t1.truth is not None
    p_log = flight_t1.truth.values - np.array([1.0, 1.0, 0.2])  # the default's origin undone
    assert np.allclose(
        log.truth.values, np.stack([-p_log[:, 1], p_log[:, 0], p_log[:, 2]], axis=-1), atol=1e-12
    )
    assert log.acceleration is not None and flight_t1.acceleration is not None
    a = flight_t1.acceleration.values
    assert np.array_equal(log.acceleration.values, np.stack([-a[:, 1], a[:, 0], a[:, 2]], axis=-1))

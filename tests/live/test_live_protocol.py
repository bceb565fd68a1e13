"""The live pieces one by one: time stamps, block planning, merging, the mapping, and the
emulator's answers to raw CRTP packets (as the firmware gives them)."""

from __future__ import annotations

import socket
import struct

import numpy as np
import pytest

from firefly_vlp.errors import InputError
from firefly_vlp.io.mapped_flight import flight_from_samples
from firefly_vlp.io.mapping import LogMapping
from firefly_vlp.live import crtp
from firefly_vlp.live.blocks import BlockPlan, SampleMerger, plan_blocks
from firefly_vlp.live.emulator import Emulator, logged_flight, served_samples
from firefly_vlp.live.outcome import LiveResult, status_line
from firefly_vlp.live.variables import (
    live_sources,
    missing_variables,
    position_to_log_frame,
    to_flight,
    to_logged,
)
from firefly_vlp.localize import EpochEstimate
from firefly_vlp.simulate.scenario import load_scenario

M = crtp.TIMESTAMP_MODULUS


def test_unwrap_follows_the_clock_across_the_24_bit_wrap() -> None:
    # Interleaved blocks (a stamp a little older than the last), wrapping twice.
    truth = [M - 30, M - 10, M - 12, M + 5, M + 3, M + 40, M + M // 3, M + 2 * M // 3, 2 * M + 1, 2 * M - 2]
    reference = None
    for t in truth:
        full = crtp.unwrap_ms(t % M, reference)
        assert full == t
        reference = full if reference is None else max(reference, full)


def test_log_data_packet_carries_a_24_bit_stamp() -> None:
    payload = crtp.log_data(3, M + 0x123456, struct.pack("<f", 1.5))  # the clock past one wrap
    assert payload[0] == 3 and payload[1:4] == bytes([0x56, 0x34, 0x12])
    with pytest.raises(ValueError, match="at most 26"):
        crtp.log_data(1, 0, bytes(27))


def test_blocks_stay_within_26_bytes_and_10_ms_steps() -> None:
    power = tuple(f"PD_ADC.Pr_{i}" for i in range(1, 10))  # 9 LEDs: 36 bytes, two blocks
    plans = plan_blocks({"power": power, "barometer": ("baro.asl",)}, {"power": 100, "barometer": 50})
    assert [p.name for p in plans] == ["power.0", "power.1", "barometer.0"]
    assert all(4 * len(p.variables) <= crtp.MAX_LOG_VALUES for p in plans)
    assert plans[0].variables + plans[1].variables == power
    for period in (25, 0, 2550):
        with pytest.raises(InputError, match="10 ms steps"):
            plan_blocks({"barometer": ("baro.asl",)}, {"barometer": period})
    many = {f"s{i}": (f"g.v{i}",) for i in range(17)}
    with pytest.raises(InputError, match="holds 16"):
        plan_blocks(many, dict.fromkeys(many, 10))


def test_merger_orders_equal_stamps_as_the_batch_path_and_joins_split_streams() -> None:
    power = [BlockPlan("power", 0, ("a",), 100), BlockPlan("power", 1, ("b",), 100)]
    acc = BlockPlan("acceleration", 0, ("x", "y", "z"), 20)
    merger = SampleMerger([*power, acc])
    out = merger.add(power[0], 100, [1.0], 0.0)
    out += merger.add(power[1], 100, [2.0], 0.0)  # the power row is whole: held, acc at 100 may come
    assert out == []
    out += merger.add(acc, 100, [0.0, 0.0, 1.0], 0.0)  # same stamp: acceleration goes first
    assert out == []
    out += merger.add(acc, 120, [0.0, 0.0, 2.0], 0.0)  # a later stamp releases everything before it
    assert [(s.stream, s.t_ms) for s in out] == [("acceleration", 100), ("power", 100)]
    assert out[1].values.tolist() == [1.0, 2.0]
    late = merger.add(acc, 90, [0.0, 0.0, 3.0], 0.0) + merger.flush()
    assert [(s.stream, s.t_ms, s.late) for s in late] == [
        ("acceleration", 90, True),
        ("acceleration", 120, False),
    ]
    assert merger.late == 1


def test_sample_conversion_is_the_mappings_and_inverts() -> None:
    """Live's sample-by-sample conversion equals flight_from_samples on the whole recording, and
    the emulator's inverse brings a flight back (float32 aside)."""
    log = load_scenario("paper").simulate(flights=1, seed=3)[0]
    mapping = LogMapping.firefly_deck()
    flight = logged_flight(log, mapping)
    whole = flight_from_samples(served_samples(flight), mapping, name="x", where="x", testbed=log.testbed)
    sources = live_sources(mapping)
    for stream, values in flight.values.items():
        rows = np.concatenate([to_flight(mapping, stream, sources[stream], row[None, :]) for row in values])
        assert np.array_equal(rows, whole.streams[stream].values), stream
        exact = to_flight(
            mapping,
            stream,
            sources[stream],
            to_logged(mapping, stream, sources[stream], getattr(log, stream).values),
        )
        np.testing.assert_allclose(exact, getattr(log, stream).values, rtol=0, atol=1e-12)
    roll, pitch, yaw = 0.1, 0.2, 0.3
    logged = to_logged(mapping, "attitude", sources["attitude"], np.array([[roll, pitch, yaw]]))[0]
    # The Firefly logs' frame: the attitude as logged, but stabilizer.pitch's inverted sign.
    np.testing.assert_allclose(logged, np.degrees([roll, -pitch, yaw]))
    np.testing.assert_allclose(position_to_log_frame(mapping, np.array([1.5, 0.5, 1.2])), [0.5, -0.5, 1.0])


def test_missing_variables_are_named() -> None:
    mapping = LogMapping.firefly_deck()
    everything = set(mapping.variables())
    assert missing_variables(mapping, everything) == []
    assert missing_variables(mapping, everything - {"PD_ADC.Pr_2", "stabilizer.yaw"}) == [
        "stabilizer.yaw (attitude)",
        "PD_ADC.Pr_2 (power)",
    ]
    # Only the body-frame accelerometer: live needs the world-frame one.
    world = {"stateEstimate.ax", "stateEstimate.ay", "stateEstimate.az"}
    assert missing_variables(mapping, everything - world) == [f"{v} (acceleration)" for v in sorted(world)]


def test_status_line_says_rate_leds_and_last_fix() -> None:
    fix = EpochEstimate(12.5, np.array([1.0, 1.25, 0.5]), 10, 3, "ok")
    line = status_line(LiveResult(estimates=7), 9.8, fix)
    assert (
        line == "live: t 12.50 s, 9.8 epochs/s, 3 LEDs in view, last fix ok (1.00, 1.25, 0.50) m, 7 estimates"
    )


@pytest.fixture
def raw_link():
    log = load_scenario("paper").simulate(flights=1, seed=3)[0].until(3.0)
    emulator = Emulator(logged_flight(log), omit=("pm.vbat",))
    emulator.start()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.settimeout(5)
    sock.connect((emulator.host, emulator.port))

    def ask(port: int, channel: int, payload: bytes) -> tuple[int, int, bytes]:
        sock.send(bytes([crtp.header(port, channel)]) + payload)
        answer = sock.recv(64)
        return (*crtp.split_header(answer[0]), answer[1:])

    yield ask, emulator
    sock.close()
    emulator.stop()


def test_emulator_answers_as_the_firmware(raw_link) -> None:
    ask, emulator = raw_link
    assert ask(15, 1, b"\0")[2].startswith(b"Bitcraze Crazyflie\0")
    assert ask(13, 1, b"\0")[2] == bytes([0, crtp.PROTOCOL_VERSION])
    _, _, info = ask(5, 0, bytes([crtp.TOC_INFO_V2]))
    count = struct.unpack("<H", info[1:3])[0]
    names = []
    for ident in range(count):
        _, _, item = ask(5, 0, bytes([crtp.TOC_ITEM_V2]) + struct.pack("<H", ident))
        assert struct.unpack("<H", item[1:3])[0] == ident and item[3] in (crtp.LOG_FLOAT, 1)
        group, name, _ = item[4:].split(b"\0")
        names.append(f"{group.decode()}.{name.decode()}")
    assert "PD_ADC.Pr_4" in names and "baro.asl" in names and "pm.vbat" not in names
    assert info[7:9] == bytes([crtp.LOG_MAX_BLOCKS, crtp.LOG_MAX_OPS])
    # A block of seven floats is 28 bytes: refused as the firmware does (E2BIG).
    settings = b"".join(bytes([crtp.LOG_FLOAT]) + struct.pack("<H", i) for i in range(7))
    assert ask(5, 1, bytes([crtp.LOG_CREATE_V2, 1]) + settings)[2] == bytes(
        [crtp.LOG_CREATE_V2, 1, crtp.E2BIG]
    )
    assert ask(5, 1, bytes([crtp.LOG_START, 9, 10]))[2] == bytes([crtp.LOG_START, 9, crtp.ENOENT])
    # Six floats fit; started, the block streams samples with the flight's ms stamps.
    power = [names.index(f"PD_ADC.Pr_{i}") for i in range(1, 5)]
    settings = b"".join(bytes([crtp.LOG_FLOAT]) + struct.pack("<H", i) for i in power)
    assert ask(5, 1, bytes([crtp.LOG_CREATE_V2, 1]) + settings)[2] == bytes([crtp.LOG_CREATE_V2, 1, 0])
    assert ask(5, 1, bytes([crtp.LOG_START, 1, 10]))[2] == bytes([crtp.LOG_START, 1, 0])
    port, channel, data = ask(15, 0, b"ping")  # echo, then the first log packet once playing
    assert (port, channel, data) == (15, 0, b"ping")
    port, channel, data = ask(6, 0, struct.pack("<fff", 1.0, 2.0, 0.5))  # extpos: no answer but data
    assert (port, channel, data[0]) == (5, 2, 1)
    stamp = data[1] | data[2] << 8 | data[3] << 16
    flight = emulator.flight
    assert stamp == flight.t_ms["power"][0]
    assert np.array_equal(np.frombuffer(data[4:], "<f4"), flight.values["power"][0])
    assert emulator.extpos[0][1:] == (1.0, 2.0, 0.5)

"""Faults flagged, not reported as ``ok``: readings below the floor, fixes outside the room,
degenerate LED layouts, implausible sensor samples, and the status vocabulary (issue 11, 12).

Synthetic flights only (fast); the real-flight recovery tests are in ``test_faults.py``.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from pathlib import Path

import numpy as np
import pytest

from firefly_vlp.analysis.evaluate import campaign_csv_texts, evaluate
from firefly_vlp.channel import received_power
from firefly_vlp.cli import main
from firefly_vlp.errors import InputError
from firefly_vlp.flight import PaperRoute
from firefly_vlp.io import load_flight, write_flight
from firefly_vlp.localize import METHODS, get_localizer
from firefly_vlp.localize.barometer_screen import screen_readings
from firefly_vlp.localize.base import (
    ROOM_MARGIN_M,
    STATUS_DEGRADED,
    STATUS_HELD,
    STATUS_NONE,
    STATUS_OK,
    STATUSES,
    status_summary,
)
from firefly_vlp.localize.height import HeightFilterParams
from firefly_vlp.localize.indirect_h import indirect_h_fix
from firefly_vlp.localize.streaming import locate_per_epoch, streaming_localizer
from firefly_vlp.log import FlightLog, Stream
from firefly_vlp.optics import Led
from firefly_vlp.plausibility import check_units
from firefly_vlp.simulate.direct_readings import DirectReadings
from firefly_vlp.simulate.simulator import SimulationParams, simulate_flight
from firefly_vlp.testbed import Testbed

MEMORYLESS = ("firefly", "indirect-h-fast", "pso")


def _flight(testbed: Testbed, seed: int = 1) -> FlightLog:
    return simulate_flight(
        SimulationParams(testbed=testbed, receiver=DirectReadings()),
        PaperRoute(),
        np.random.default_rng(seed),
    )


def _with_power(log: FlightLog, power: np.ndarray) -> FlightLog:
    return dataclasses.replace(log, power=Stream(log.power.t_s, power))


@pytest.fixture(scope="module")
def logs_flight() -> FlightLog:
    """A synthetic flight in the real logs' testbed (a noise floor of 40 nW)."""
    return _flight(Testbed.firefly_logs())


@pytest.mark.parametrize("method", [*MEMORYLESS, "indirect-h"])
@pytest.mark.parametrize("preset", ["paper", "firefly-logs"])
def test_readings_far_below_the_floor_are_never_a_fix(method: str, preset: str) -> None:
    """Every reading 1e-30 W: on the real logs' testbed that is far below its noise floor (not a
    reading at all); on the paper's (no floor) the distances it implies put every fix outside
    the room.  Either way no fix is "ok" (it was, for all three methods)."""
    testbed = Testbed.paper() if preset == "paper" else Testbed.firefly_logs()
    log = _flight(testbed)
    dead = _with_power(log, np.full_like(log.power.values, 1e-30))
    estimates = get_localizer(method).locate(dead)
    assert not np.any(estimates.status == STATUS_OK)
    assert set(estimates.status) <= {STATUS_NONE, STATUS_HELD}


@pytest.mark.parametrize("method", MEMORYLESS)
def test_a_dead_spell_holds_the_last_fix_then_fixes_again(logs_flight: FlightLog, method: str) -> None:
    power = logs_flight.power.values.copy()
    t = logs_flight.power.t_s
    dead = (t > 8.0) & (t < 9.0)
    power[dead] = 1e-30
    estimates = get_localizer(method).locate(_with_power(logs_flight, power))
    assert np.all(estimates.status[dead] == STATUS_HELD)
    clean = get_localizer(method).locate(logs_flight)
    np.testing.assert_array_equal(estimates.status[~dead], clean.status[~dead])


@pytest.mark.parametrize("method", ["indirect-h-fast", "indirect-h"])
def test_no_fix_outside_the_room(method: str) -> None:
    """Readings that the forward model gives 1.5 m beyond the room's wall: the fixes that
    explain them lie outside the room and are not "ok" (Indirect-H's were)."""
    log = _flight(Testbed.paper())
    outside = np.array([3.5, 1.0, 1.0])
    power = np.repeat(received_power(log.testbed, outside)[None], len(log.power), axis=0)
    raw, _ = indirect_h_fix(log.testbed, power)
    assert np.nanmin(raw[:, 0]) > 2.0 + ROOM_MARGIN_M  # Indirect-H's own fixes are out there
    estimates = get_localizer(method).locate(_with_power(log, power))
    assert not np.any(estimates.status == STATUS_OK)


def _leds(xy: list[tuple[float, float]]) -> tuple[Led, ...]:
    """The paper's LED at each of the positions (on the floor), at 60, 120, 240, ... Hz."""
    led = Testbed.paper().leds[0]
    return tuple(
        dataclasses.replace(led, position_m=(x, y, 0.0), frequency_hz=60.0 * 2**k)
        for k, (x, y) in enumerate(xy)
    )


@pytest.mark.parametrize(
    "xy",
    [[(1.0, 1.0)] * 4, [(0.25, 0.5), (0.75, 0.75), (1.25, 1.0), (1.75, 1.25)]],
    ids=["coincident", "collinear"],
)
@pytest.mark.parametrize("method", [*METHODS, "streaming"])
def test_localizing_among_leds_on_one_line_is_refused(xy: list[tuple[float, float]], method: str) -> None:
    """All four LEDs at one point, or on one line: every method refuses with one line (they gave
    "ok" fixes 0.5-0.9 m off).  The testbed itself stands: it is a channel model all the same."""
    testbed = dataclasses.replace(Testbed.paper(), leds=_leds(xy))
    with pytest.raises(InputError, match=r"LEDs lie on one line \(or at one point\) seen from above") as err:
        if method == "streaming":
            streaming_localizer(get_localizer("firefly"), testbed)
        else:
            get_localizer(method).locate(_flight(testbed))
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("method", [*MEMORYLESS, "fusion"])
def test_fixes_from_leds_on_one_line_are_degraded(method: str) -> None:
    """Five LEDs, four of them on one line: while the fifth is not read, every fix comes from
    collinear LEDs (mirror-ambiguous) and is "degraded" (firefly and fusion said "ok", 0.5-0.9 m off)."""
    line = [(0.25, 1.0), (0.75, 1.0), (1.25, 1.0), (1.75, 1.0), (1.0, 1.75)]
    testbed = dataclasses.replace(Testbed.paper(), leds=_leds(line))
    log = _flight(testbed, seed=3)
    power = log.power.values.copy()
    t = log.power.t_s
    lost = (t > 8.0) & (t < 10.0)
    power[lost, 4] = np.nan
    estimates = get_localizer(method).locate(_with_power(log, power))
    assert np.all(np.isin(estimates.status[lost], [STATUS_DEGRADED, STATUS_HELD]))
    assert np.mean(estimates.status[~lost] == STATUS_OK) > 0.5


@pytest.mark.parametrize("method", ["firefly", "fusion"])
def test_an_implausible_acceleration_is_not_integrated_and_is_flagged(method: str) -> None:
    """A 0.5 s burst of +50 g: not taken in (the height does not run off), the fixes "degraded"
    during it and for ``max_hold_s`` after; the same estimates batch and streamed."""
    log = _flight(Testbed.paper())
    a = log.acceleration
    burst = (a.t_s >= 10.0) & (a.t_s < 10.5)
    values = a.values.copy()
    values[burst, 2] += 50 * 9.80665
    faulty = dataclasses.replace(log, acceleration=Stream(a.t_s, values))
    localizer = get_localizer(method)
    clean, estimates = localizer.locate(log), localizer.locate(faulty)
    t = estimates.t_s
    during = (t >= 10.0) & (t < 10.5)
    assert np.all(estimates.status[during] == STATUS_DEGRADED)
    assert np.all(estimates.status[(t > 11.1) & (t < 20.0)] == clean.status[(t > 11.1) & (t < 20.0)])
    height_gap = np.abs(estimates.position_m[:, 2] - clean.position_m[:, 2])
    assert np.nanmax(height_gap) < 0.25  # clipped at 1 g and integrated, it ran more than 1 m off
    streamed = locate_per_epoch(localizer, faulty)
    np.testing.assert_array_equal(streamed.status, estimates.status)
    np.testing.assert_allclose(streamed.position_m, estimates.position_m, atol=1e-9)


def _screen_all(
    readings: np.ndarray, heights: np.ndarray, params: HeightFilterParams
) -> tuple[np.ndarray, np.ndarray]:
    """Accepted (n,) and the re-anchored readings (n,), reading by reading, against the filter's
    heights (n,) at each."""
    return screen_readings(readings, heights, params)


def test_the_barometer_screen_tells_a_step_from_a_spike_and_from_a_climb() -> None:
    """The screen compares the barometer with the filter's (accelerometer-carried) height: a
    step in its zero, a wild reading, and a climb it does or does not share with the height."""
    params = HeightFilterParams()
    rng = np.random.default_rng(5)
    t = np.arange(400) * 0.05
    height = 1.0 + 0.3 * np.sin(t / 2)
    noise = rng.normal(0.0, 0.1, len(t))
    step = height + noise + np.where(t >= 10.0, 1.0, 0.0)
    accepted, reading = _screen_all(step, height, params)
    at = int(np.searchsorted(t, 10.0))
    assert accepted[:at].all()
    assert not accepted[at : at + params.baro_step_after - 1].any()  # the spell, held out
    after = at + params.baro_step_after
    assert accepted[after:].all()
    np.testing.assert_allclose(reading[after:] - (height + noise)[after:], 0.0, atol=0.1)  # re-anchored

    spike = height + noise
    spike[200] += 1e6
    accepted, reading = _screen_all(spike, height, params)
    assert not accepted[200] and accepted[201 + params.baro_clear_after :].all()
    np.testing.assert_array_equal(reading[205:], spike[205:])  # a transient: no offset

    # A climb at 2 m/s that the height shares (the accelerometer felt it) is never held out;
    # the same climb against a height that stays put (the barometer alone moving: the air) is,
    # for a while, and then taken in as it reads (its level moved on: not a step).
    fast = np.where(t < 10.0, 0.2, np.minimum(0.2 + 2.0 * (t - 10.0), 3.2))
    assert _screen_all(fast + noise, fast, params)[0].all()
    accepted, reading = _screen_all(fast + noise, np.full(len(t), 0.2), params)
    assert not accepted.all()
    np.testing.assert_array_equal(reading, fast + noise)  # never re-anchored
    assert accepted[-50:].all()


def test_firefly_flags_a_barometer_step_and_streams_the_same() -> None:
    log = _flight(Testbed.paper())
    b = log.barometer
    faulty = dataclasses.replace(
        log, barometer=Stream(b.t_s, b.values + np.where(b.t_s >= 12.0, 1.0, 0.0)[:, None])
    )
    localizer = get_localizer("firefly")
    clean, estimates = localizer.locate(log), localizer.locate(faulty)
    t = estimates.t_s
    assert np.all(estimates.status[(t > 12.1) & (t < 12.9)] == STATUS_DEGRADED)
    late = t > 14.0
    # Re-anchored: the step's estimate carries the barometer's own error over the spell (0.1 to
    # 0.3 m here), which the drift correction then pulls out slowly; followed, the step had
    # put the height 1 m off, and the drift correction takes 17 s to halve that.
    gap = np.abs(estimates.position_m[late, 2] - clean.position_m[late, 2])
    assert np.nanmax(gap) < 0.4 and np.nanmean(gap) < 0.25
    streamed = locate_per_epoch(localizer, faulty)
    np.testing.assert_array_equal(streamed.status, estimates.status)
    np.testing.assert_allclose(streamed.position_m, estimates.position_m, atol=1e-9)


def test_firefly_is_not_pinned_at_the_ceiling_by_a_wild_barometer_step() -> None:
    """+1e6 m from 12 s on (issue 11: it pinned Firefly's height at the ceiling, status "ok"):
    flagged while the screen holds it out, then re-anchored, and the height stays the clean
    flight's, in batch and streaming alike."""
    log = _flight(Testbed.paper())
    b = log.barometer
    faulty = dataclasses.replace(
        log, barometer=Stream(b.t_s, b.values + np.where(b.t_s >= 12.0, 1e6, 0.0)[:, None])
    )
    localizer = get_localizer("firefly")
    clean, estimates = localizer.locate(log), localizer.locate(faulty)
    t = estimates.t_s
    assert np.all(estimates.status[(t > 12.1) & (t < 12.9)] == STATUS_DEGRADED)
    assert np.nanmax(estimates.position_m[t > 12.0, 2]) < log.testbed.room_m[2] - 0.2
    gap = np.abs(estimates.position_m[t > 14.0, 2] - clean.position_m[t > 14.0, 2])
    assert np.nanmax(gap) < 0.2
    streamed = locate_per_epoch(localizer, faulty)
    np.testing.assert_array_equal(streamed.status, estimates.status)
    np.testing.assert_allclose(streamed.position_m, estimates.position_m, atol=1e-9)


def test_statuses_are_one_vocabulary(logs_flight: FlightLog) -> None:
    assert STATUSES == ("ok", "degraded", "held", "none")
    for name in METHODS:
        assert set(get_localizer(name).locate(logs_flight).status) <= set(STATUSES)
    assert status_summary(np.array(["ok", "held", "ok", "none"])) == "ok 2, held 1, none 1"


def test_the_summary_gives_availability_and_the_statuses_apart(logs_flight: FlightLog) -> None:
    power = logs_flight.power.values.copy()
    t = logs_flight.power.t_s
    power[(t > 8.0) & (t < 9.0)] = np.nan
    log = _with_power(logs_flight, power)
    result = evaluate([log], ["indirect-h-fast"])
    row = result.flights.iloc[0]
    estimates = result.estimates["indirect-h-fast"][0]
    assert row["availability"] == pytest.approx(np.mean(estimates.status == STATUS_OK))
    assert row["n_held"] == np.sum(estimates.status == STATUS_HELD) >= 9
    assert result.summary["availability"].iloc[0] == row["availability"] < 1.0
    assert "availability" in campaign_csv_texts(result)["summary.csv"].splitlines()[0]


@pytest.mark.parametrize("case", ["all NaN", "all saturated", "truth elsewhere", "truth below the gate"])
def test_an_evaluation_with_nothing_to_score_says_so(logs_flight: FlightLog, case: str) -> None:
    log = logs_flight
    assert log.truth is not None
    if case == "all NaN":
        log = _with_power(log, np.full_like(log.power.values, np.nan))
        why = "no method made a single fix"
    elif case == "all saturated":  # every reading at the receiver's rail
        rail = np.asarray(log.testbed.noise.saturation_w, dtype=float)
        log = _with_power(log, np.broadcast_to(rail, log.power.values.shape).copy())
        why = "no method made a single fix"
    elif case == "truth elsewhere":
        log = dataclasses.replace(log, truth=Stream(log.truth.t_s + 1000.0, log.truth.values))
        why = "never overlaps its power epochs"
    else:
        low = log.truth.values.copy()
        low[:, 2] = 0.1
        log = dataclasses.replace(log, truth=Stream(log.truth.t_s, low))
        why = "never exceeds the 0.25 m gate"
    with pytest.raises(InputError, match=f"flight {log.name}: nothing to score: .*{why}"):
        evaluate([log], ["indirect-h-fast"])


# --- unit plausibility --------------------------------------------------------------------------


def _scaled(log: FlightLog, stream: str, scale: float) -> FlightLog:
    s = getattr(log, stream)
    return check_units(dataclasses.replace(log, **{stream: Stream(s.t_s, s.values * scale)}))


@pytest.mark.parametrize(
    ("mistake", "message"),
    [
        ("barometer in mm", r"stream barometer: moves at a median .* m/s .*not metres \(millimetres\?\)"),
        ("attitude in degrees", r"stream attitude: .*not radians \(degrees\?\)"),
        ("acceleration in mm/s²", r"stream acceleration: .*not m/s² \(mm/s²\?\)"),
        ("power in µW", r"stream power: median reading .* W .*not watts \(µW or mW\?\)"),
        ("time in ms", r"stream acceleration: median time step .*milliseconds, not seconds"),
        ("truth in mm", r"stream truth: .*not metres \(millimetres\?\)"),
    ],
)
def test_a_unit_mistake_is_refused_naming_the_stream(
    logs_flight: FlightLog, mistake: str, message: str
) -> None:
    log = logs_flight
    with pytest.raises(InputError, match=message) as err:
        if mistake == "barometer in mm":
            _scaled(log, "barometer", 1000.0)
        elif mistake == "attitude in degrees":
            _scaled(log, "attitude", 180 / math.pi)
        elif mistake == "acceleration in mm/s²":
            _scaled(log, "acceleration", 1000.0)
        elif mistake == "power in µW":
            _scaled(log, "power", 1e6)
        elif mistake == "truth in mm":
            _scaled(log, "truth", 1000.0)
        else:
            streams = {n: Stream(s.t_s * 1000, s.values) for n, s in log.streams.items()}
            check_units(dataclasses.replace(log, **streams))
    assert str(err.value).startswith(f"flight {log.name}: stream ")
    assert "\n" not in str(err.value)


def test_short_faults_are_not_unit_mistakes(logs_flight: FlightLog) -> None:
    """A 1e6 m barometer step, a 0.5 s burst of 50 g, one wild attitude and one wild reading are
    faults for the estimators, not unit errors: the log is built."""
    log = logs_flight
    b, a, att, p = log.barometer, log.acceleration, log.attitude, log.power
    acc = a.values.copy()
    acc[(a.t_s >= 10.0) & (a.t_s < 10.5)] += 50 * 9.80665
    attitude = att.values.copy()
    attitude[100] = 40.0
    power = p.values.copy()
    power[50] = 5.0
    faulty = dataclasses.replace(
        log,
        barometer=Stream(b.t_s, b.values + np.where(b.t_s >= 10.0, 1e6, 0.0)[:, None]),
        acceleration=Stream(a.t_s, acc),
        attitude=Stream(att.t_s, attitude),
        power=Stream(p.t_s, power),
    )
    assert check_units(faulty) is faulty


def test_the_real_and_simulated_flights_pass(flights_dir: Path) -> None:
    """Every real flight (t6's landing flip reaches 9.7 g and 3.1 rad) and both presets' simulated
    flights are plausible; a file in millimetres is refused by ``firefly locate`` (exit 2)."""
    for path in sorted(flights_dir.glob("logcurve_t*.mat")):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            load_flight(path)
    for preset in (Testbed.paper(), Testbed.firefly_logs()):
        check_units(_flight(preset))


def test_locate_refuses_a_flight_in_millimetres(
    logs_flight: FlightLog, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    b = logs_flight.barometer
    folder = write_flight(
        dataclasses.replace(logs_flight, barometer=Stream(b.t_s, 1000 * b.values)), tmp_path / "f"
    )
    assert main(["locate", str(folder), "--method", "firefly", "--out", str(tmp_path / "e.csv")]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1 and "stream barometer" in err and "millimetres" in err
    assert not (tmp_path / "e.csv").exists()

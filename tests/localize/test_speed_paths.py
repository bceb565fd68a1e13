"""Batch, per-epoch and streaming paths: the same estimates, and streaming memory that stays flat.

The batch path (``locate``) is vectorised over epochs; the per-epoch path
(:func:`~firefly_vlp.localize.locate_per_epoch`) replays a log through a streaming localizer;
the streaming path here is a separate, independent replay: the samples of each stream merged in
arrival order by ``heapq`` and pushed one by one, as a drone would.  Speed itself is measured in
``benchmarks/``, not here.
"""

from __future__ import annotations

import dataclasses
import heapq
import math
import tracemalloc
from collections.abc import Iterator

import numpy as np
import pytest

from firefly_vlp.channel import parallel_distance
from firefly_vlp.errors import InputError
from firefly_vlp.flight import PaperRoute
from firefly_vlp.localize import (
    METHODS,
    Estimates,
    Firefly,
    IndirectHParams,
    get_localizer,
    indirect_h_fix,
    is_causal,
    linear_ls_2d,
    locate_per_epoch,
    streaming_localizer,
)
from firefly_vlp.localize.base import STATUS_OK
from firefly_vlp.localize.fusion import STATUS_DEGRADED, Fusion, FusionFilter, FusionParams
from firefly_vlp.localize.height import HeightFilter, HeightFilterParams
from firefly_vlp.localize.inputs import debiased_acceleration
from firefly_vlp.log import FlightLog, Stream
from firefly_vlp.simulate.direct_readings import DirectReadings
from firefly_vlp.simulate.simulator import SimulationParams, simulate_flight
from firefly_vlp.testbed import Testbed

#: The paper's testbed read by the direct-readings receiver (no receiver chain).
PAPER_DIRECT = SimulationParams(testbed=Testbed.paper(), receiver=DirectReadings())


STREAMING_METHODS = [m for m in METHODS if is_causal(get_localizer(m))]
#: The order the batch path takes samples in at equal time stamps.
_ARRIVAL_RANK = {"acceleration": 0, "attitude": 1, "barometer": 2, "power": 3}


def _arrivals(log: FlightLog, shift_s: float = 0.0) -> Iterator[tuple[float, int, str, np.ndarray]]:
    """Every sample of ``log`` as it would arrive: (t_s + shift_s, rank, stream, values), in order."""
    streams = {
        "acceleration": log.acceleration,
        "attitude": log.attitude,
        "barometer": log.barometer,
        "power": log.power,
    }
    iterators = [_samples(name, s, shift_s) for name, s in streams.items()]
    return heapq.merge(*iterators, key=lambda sample: (sample[0], sample[1]))


def _samples(name: str, stream: Stream, shift_s: float) -> Iterator[tuple[float, int, str, np.ndarray]]:
    for t, values in zip(stream.t_s.tolist(), stream.values, strict=True):
        yield t + shift_s, _ARRIVAL_RANK[name], name, values


def _streamed(method: str, log: FlightLog) -> Estimates:
    """Estimates from pushing ``log``'s samples one by one into a streaming localizer."""
    stream = streaming_localizer(get_localizer(method), log.testbed, log.takeoff_height_m)
    push = {
        "acceleration": stream.push_acceleration,
        "attitude": stream.push_attitude,
        "barometer": stream.push_barometer,
    }
    fixes = []
    for t, _, name, values in _arrivals(log):
        if name == "power":
            fixes.append(stream.push_power(t, values))
        else:
            push[name](t, values)
    return Estimates(
        t_s=np.array([f.t_s for f in fixes]),
        position_m=np.array([f.position_m for f in fixes]),
        evals=np.array([f.evals for f in fixes]),
        n_leds=np.array([f.n_leds for f in fixes]),
        status=np.array([f.status for f in fixes]),
        sigma_m=None if fixes[0].sigma_m is None else np.array([f.sigma_m for f in fixes]),
    )


def _assert_same(estimates: Estimates, batch: Estimates) -> None:
    # The batch height filter is a product of linear maps, the streaming one steps them one by
    # one: heights agree to ~1e-13 m, and the 2D solve, which stops once its step is below
    # 0.1 µm, can end a step apart.  So positions agree to that tolerance, not to the last bit.
    np.testing.assert_array_equal(estimates.t_s, batch.t_s)
    np.testing.assert_allclose(estimates.position_m, batch.position_m, atol=2e-7, rtol=0)
    np.testing.assert_array_equal(estimates.status, batch.status)
    np.testing.assert_array_equal(estimates.evals, batch.evals)
    np.testing.assert_array_equal(estimates.n_leds, batch.n_leds)
    assert (estimates.sigma_m is None) == (batch.sigma_m is None)
    if batch.sigma_m is not None:
        np.testing.assert_allclose(estimates.sigma_m, batch.sigma_m, atol=1e-12, rtol=0)


def _check_paths(method: str, log: FlightLog) -> None:
    batch = get_localizer(method).locate(log)
    # A flight with fixes, not a vacuous comparison (fusion marks its pad epochs "degraded").
    assert np.mean(np.isin(batch.status, [STATUS_OK, STATUS_DEGRADED])) > 0.8
    _assert_same(locate_per_epoch(get_localizer(method), log), batch)
    _assert_same(_streamed(method, log), batch)


@pytest.mark.parametrize("method", STREAMING_METHODS)
def test_batch_per_epoch_and_streaming_agree_on_a_synthetic_flight(method: str) -> None:
    _check_paths(method, simulate_flight(PAPER_DIRECT, PaperRoute(), np.random.default_rng(0)))


@pytest.mark.parametrize("method", ["firefly", "indirect-h", "pso", "fusion"])
def test_batch_per_epoch_and_streaming_agree_on_a_real_flight(method: str, flight_t2: FlightLog) -> None:
    _check_paths(method, flight_t2)


def test_streaming_memory_stays_flat_over_a_long_flight() -> None:
    """Half an hour of Firefly streaming: what is held after the first chunk does not grow.

    The synthetic loop flight (25 s) repeated 72 times with shifted times, each repeat replayed
    from the one chunk's samples so that the test itself holds nothing that grows; the IMU and barometer
    at their full rates (about 160 000 samples), power every 50th epoch (one each 5 s) to keep
    the test short under ``tracemalloc``.  Anything kept per sample or per epoch (a list of
    readings or of estimates) would exceed the bounds.
    """
    chunk = simulate_flight(PAPER_DIRECT, PaperRoute(), np.random.default_rng(0))
    chunk = dataclasses.replace(chunk, power=_every(chunk.power, 50))
    span = max(s.t_s[-1] for s in chunk.streams.values()) + 0.1
    repeats = 72
    stream = streaming_localizer(Firefly(), chunk.testbed, chunk.takeoff_height_m)
    push = {
        "acceleration": stream.push_acceleration,
        "attitude": stream.push_attitude,
        "barometer": stream.push_barometer,
    }
    samples = list(_arrivals(chunk))  # one repeat's samples, in arrival order
    fixed = 0
    tracemalloc.start()
    try:
        for k in range(repeats):
            for t, _, name, values in samples:
                if name == "power":
                    fixed += stream.push_power(t + k * span, values).status in (STATUS_OK, STATUS_DEGRADED)
                else:
                    push[name](t + k * span, values)
            if k == 0:
                first_current, first_peak = tracemalloc.get_traced_memory()
        last_current, last_peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert repeats * span >= 1800  # half an hour of flight
    # Four of each repeat's five epochs: its first, on the pad just after the jump back from the
    # previous repeat's landing, finds the height filter still below the pad and its fix on the
    # LED plane explains no reading (localize.base.screened_fixes: held).
    assert fixed >= 0.79 * repeats * len(chunk.power)
    assert last_peak - first_peak < 1_000_000
    assert last_current - first_current < 100_000


def _every(stream: Stream, k: int) -> Stream:
    return Stream(stream.t_s[::k], stream.values[::k])


def test_the_height_filters_running_bias_is_the_vectorised_one() -> None:
    """The streaming bias (sum and count in the state) equals :func:`debiased_acceleration`."""
    acc_z = np.random.default_rng(3).normal(0.1, 0.3, 100)
    params = HeightFilterParams(acc_bias_samples=40)
    height = HeightFilter(params, 3.0, 0.2)
    streamed = []
    for i, a in enumerate(acc_z):
        height.acceleration(0.01 * i, float(a))
        streamed.append(height.a_z_mps2)
    np.testing.assert_array_equal(streamed, debiased_acceleration(acc_z[:, None], 40)[:, 0])
    assert height.acc_bias_count == 40


def _height_step_by_step(log: FlightLog, ih_m: np.ndarray, params: HeightFilterParams) -> np.ndarray:
    """The height filter's event functions stepped one sample at a time over the log's events."""
    height = HeightFilter(params, float(log.testbed.room_m[2]), log.takeoff_height_m)
    out = np.full(len(log.power), np.nan)
    for t, name, i, values in log.events(("acceleration", "attitude", "barometer", "power")):
        if name == "acceleration":
            height.acceleration(t, float(values[2]))
        elif name == "attitude":
            height.attitude(t, float(values[0]), float(values[1]))
        elif name == "barometer":
            height.barometer(t, float(values[0]))
        else:
            out[i] = height.epoch(t, float(ih_m[i]))[0]
    return out


def _without(stream: Stream, start_s: float, end_s: float) -> Stream:
    keep = (stream.t_s < start_s) | (stream.t_s >= end_s)
    return Stream(stream.t_s[keep], stream.values[keep])


def _faulty(log: FlightLog) -> FlightLog:
    """Gaps in the acceleration and barometer streams, a knock, and a 2 s drop-out of everything."""
    acc = _without(log.acceleration, 6.0, 7.5)
    knock = (acc.t_s >= 9.0) & (acc.t_s < 9.1)
    acc = _without(Stream(acc.t_s, acc.values + np.where(knock, 40.0, 0.0)[:, None]), 16.0, 18.0)
    return dataclasses.replace(
        log,
        acceleration=acc,
        attitude=_without(log.attitude, 16.0, 18.0),
        barometer=_without(_without(log.barometer, 12.0, 14.0), 16.0, 18.0),
        power=_without(log.power, 16.0, 18.0),
    )


@pytest.mark.parametrize("method", STREAMING_METHODS)
def test_batch_per_epoch_and_streaming_agree_through_gaps_a_knock_and_a_drop_out(method: str) -> None:
    """Inputs going stale, an implausible acceleration and every stream silent for 2 s."""
    log = _faulty(simulate_flight(PAPER_DIRECT, PaperRoute(), np.random.default_rng(6)))
    batch = get_localizer(method).locate(log)
    _assert_same(locate_per_epoch(get_localizer(method), log), batch)
    _assert_same(_streamed(method, log), batch)


@pytest.mark.parametrize("coarse", [None, 0.01])
def test_indirect_h_sweep_matches_a_height_by_height_oracle(coarse: float | None) -> None:
    """The vectorised sweep against eq. 3, 5 and 6 evaluated one candidate height at a time."""
    testbed = Testbed.paper()
    log = simulate_flight(
        SimulationParams(testbed=testbed, receiver=DirectReadings()), PaperRoute(), np.random.default_rng(4)
    )
    power = log.power.values[40:200:8]
    usable = np.isfinite(power) & (power > 0)
    fix, _ = indirect_h_fix(testbed, power, IndirectHParams(coarse_step_m=coarse))
    anchors = testbed.led_positions_m
    heights = np.arange(anchors[:, 2].max() + 0.001, testbed.room_m[2] + 0.0005, 0.001)
    best_cost = np.full(len(power), np.inf)
    best = np.full((len(power), 3), np.nan)
    for h in heights:
        d = parallel_distance(testbed, power, np.full(len(power), h))
        xy = linear_ls_2d(anchors[:, :2], d**2 - (h - anchors[:, 2]) ** 2, usable)
        p = np.concatenate([xy, np.full((len(power), 1), h)], axis=-1)
        fit = np.linalg.norm(p[:, None, :] - anchors, axis=-1)
        cost = np.sum(np.where(usable, (d - fit) ** 2, 0.0), -1) / usable.sum(-1)
        better = cost < best_cost
        best_cost = np.where(better, cost, best_cost)
        best[better] = p[better]
    if coarse is None:
        np.testing.assert_allclose(fix, best, atol=1e-9)
    else:  # the fast search finds the exhaustive minimum at nearly every epoch
        assert np.mean(np.all(np.abs(fix - best) < 1e-9, axis=-1)) >= 0.9


def test_streaming_refuses_samples_out_of_time_order_and_bad_shapes() -> None:
    testbed = Testbed.paper()
    stream = streaming_localizer(Firefly(), testbed, 0.2)
    stream.push_acceleration(1.0, np.zeros(3))
    stream.push_barometer(1.0, 0.0)  # equal times are fine
    with pytest.raises(InputError, match=r"streaming attitude: sample at t_s 0\.5 is older"):
        stream.push_attitude(0.5, np.zeros(3))
    with pytest.raises(InputError, match="streaming power: expected 4 value"):
        stream.push_power(2.0, np.ones(3))
    with pytest.raises(InputError, match="streaming acceleration: non-finite"):
        stream.push_acceleration(2.0, [0.0, math.inf, 0.0])

    class Custom:  # a user's localizer: it has locate, but no streaming form
        name = "custom"

        def locate(self, log: FlightLog) -> Estimates:
            raise NotImplementedError

    with pytest.raises(InputError, match="no streaming path"):
        streaming_localizer(Custom(), testbed)


@pytest.mark.parametrize(("t_a", "hold_s"), [(31.99, 0.5), (31.9, 0.3), (31.67, 0.5)])
def test_a_stale_acceleration_is_integrated_for_exactly_max_hold(t_a: float, hold_s: float) -> None:
    """One upward 2 m/s² sample at t_a, then nothing: v gains 2·hold, z 2·hold²/2 and then
    coasts.  The barometer (two samples at the start) is long stale, so nothing else moves it.
    Against the exact answer (the first two t_a are where (t_a + hold) − t_a < hold
    in floating point, which a freshness test written as now − t < hold gets wrong)."""
    log = simulate_flight(PAPER_DIRECT, PaperRoute(), np.random.default_rng(6))
    acc_t = np.append(np.arange(0.0, t_a - 0.01, 0.02), t_a)
    acc = np.zeros((len(acc_t), 3))
    acc[-1, 2] = 2.0
    att_t = np.arange(0.013, t_a + 1.5, 0.05)  # events that do not fall on t_a + hold
    log = dataclasses.replace(
        log,
        acceleration=Stream(acc_t, acc),
        attitude=Stream(att_t, np.zeros((len(att_t), 3))),
        barometer=Stream(np.array([0.0, 0.05]), np.zeros((2, 1))),
        takeoff_height_m=0.2,
    )
    params = HeightFilterParams(max_hold_s=hold_s)
    query = np.array([t_a - 0.1, t_a + hold_s, t_a + 1.0])
    expected = 0.2 + np.array([0.0, 2.0 * hold_s**2 / 2, 2.0 * hold_s**2 / 2 + 2.0 * hold_s * (1.0 - hold_s)])
    log = dataclasses.replace(log, power=Stream(query, np.ones((3, 4))))
    np.testing.assert_allclose(_height_step_by_step(log, np.full(3, np.nan), params), expected, atol=1e-9)


@pytest.mark.parametrize("takeoff_m", [0.2, None])
def test_fusion_integrates_a_stale_acceleration_for_exactly_max_hold(takeoff_m: float | None) -> None:
    # Without the lift-off detector: it would hold a drone that never spun up at rest (speed 0),
    # and the rule under test is the stale input's.  With no pad (None) the samples are the
    # compiled event functions' from the first on.
    prm = FusionParams(acc_bias_samples=1, use_liftoff_detector=False)
    flt = FusionFilter(Testbed.paper(), prm, takeoff_height_m=takeoff_m)
    flt.acceleration(0.0, np.zeros(3))  # the bias: zero
    flt.acceleration(31.9, np.array([0.0, 0.0, 2.0]))
    flt.attitude(33.9, np.zeros(3))  # 2 s later, nothing in between
    assert flt.x[5] == pytest.approx(2.0 * prm.max_hold_s, abs=1e-9)  # v_z


def test_fusion_driven_by_the_horizontal_acceleration_agrees_batch_and_per_epoch() -> None:
    """``use_horizontal_acceleration``, whose acceleration samples the filter takes in itself
    rather than through the compiled IMU run: the batch and per-epoch paths still agree."""
    fusion = Fusion(params=FusionParams(use_horizontal_acceleration=True))
    log = simulate_flight(PAPER_DIRECT, PaperRoute(), np.random.default_rng(0))
    batch = fusion.locate(log)
    assert np.mean(np.isin(batch.status, [STATUS_OK, STATUS_DEGRADED])) > 0.8
    _assert_same(locate_per_epoch(fusion, log), batch)


def test_the_screens_median_is_numpys_bit_for_bit() -> None:
    """The barometer screen's compiled median (of a window, or of a spell's 190 slopes) equals
    ``np.median`` exactly, NaN included, for every window length."""
    from firefly_vlp.localize.compiled.barometer_screen import median as _median

    rng = np.random.default_rng(3)
    for n in (*range(1, 12), 190):
        for _ in range(300):
            values = rng.normal(0.0, 10.0 ** rng.integers(-3, 4), n)
            assert _median(values, 0, n) == float(np.median(values))
        with_nan = np.append(values[:-1], math.nan)
        assert math.isnan(_median(with_nan, 0, n)) and math.isnan(float(np.median(with_nan)))
        padded = np.concatenate([[7.0], values, [-7.0]])  # a window inside a longer array
        assert _median(padded, 1, n) == float(np.median(values))


def test_the_height_filters_event_kinds_are_its_kernels() -> None:
    """The stream names' codes the batch path hands the compiled dispatch are its own."""
    from firefly_vlp.localize.compiled import height_state as layout
    from firefly_vlp.localize.height import EVENT_KINDS

    assert EVENT_KINDS == {
        "acceleration": layout.ACCELERATION,
        "attitude": layout.ATTITUDE,
        "barometer": layout.BAROMETER,
        "power": layout.EPOCH,
    }

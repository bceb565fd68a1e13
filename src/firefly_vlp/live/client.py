"""``firefly live``: a Crazyflie's log streamed through cflib into a streaming localizer.

:func:`run_live` connects with Bitcraze's cflib, checks the mapping's log variables against the
Crazyflie's log TOC (naming every one missing), starts the log blocks of
:func:`~firefly_vlp.live.blocks.plan_blocks`, and then, for each sample in time order, pushes
it into the method's :func:`~firefly_vlp.localize.streaming_localizer`.  Each power epoch's
estimate is written at once (one CSV row, flushed); with ``send_extpos`` each fix of status
"ok" goes back to the Crazyflie as an external position in its own frame.  Everything
received is kept, for :func:`recorded_flight` (``--record``).

It ends, always with every received sample taken in and written, when the log data stop for
``idle_stop_s`` (the flight is over), after ``duration_s`` of log time, on Ctrl-C, or when the
link is lost (no packet at all for ``link_timeout_s``, or a link error).  It raises
:class:`~firefly_vlp.live.outcome.LinkError` when the Crazyflie does not answer, and an
:class:`~firefly_vlp.errors.InputError` when its TOC lacks a variable the method needs.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import queue
import signal
import threading
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from firefly_vlp.errors import InputError
from firefly_vlp.io.mapped_flight import flight_from_samples
from firefly_vlp.io.mapping import LogMapping, Source
from firefly_vlp.io.outputs import check_output
from firefly_vlp.live.blocks import FETCH_AS, BlockPlan, Sample, SampleMerger, plan_blocks
from firefly_vlp.live.estimates_writer import EstimatesWriter
from firefly_vlp.live.outcome import (
    DURATION,
    IDLE,
    INTERRUPTED,
    LINK_LOST,
    LinkError,
    LiveResult,
    status_line,
)
from firefly_vlp.live.variables import (
    PERIODS_MS,
    REQUIRED,
    check_power_width,
    live_sources,
    missing_variables,
    position_to_log_frame,
    to_flight,
)
from firefly_vlp.localize import EpochEstimate, Localizer, streaming_localizer
from firefly_vlp.localize.base import STATUS_OK
from firefly_vlp.log import FlightLog
from firefly_vlp.testbed import Testbed


def check_toc(toc: Any, mapping: LogMapping, uri: str) -> dict[str, Source]:
    """The sources to log per stream: every required stream must have one whose variables are
    all in the TOC (else an InputError naming the missing ones); truth and the gyroscope are
    logged when the TOC has them."""
    available = {f"{group}.{name}" for group, names in toc.toc.items() for name in names}
    missing = missing_variables(mapping, available)
    if missing:
        raise InputError(
            f"{uri}: the Crazyflie's log TOC lacks {', '.join(missing)}; its firmware (the "
            "deck's driver) must log these"
        )
    return live_sources(mapping, available)


def run_live(
    uri: str,
    localizer: Localizer,
    testbed: Testbed,
    out: Path,
    *,
    mapping: LogMapping | None = None,
    takeoff_height_m: float | None = None,
    send_extpos: bool = False,
    force: bool = False,
    connect_timeout_s: float = 5.0,
    link_timeout_s: float = 1.0,
    idle_stop_s: float | None = None,
    duration_s: float | None = None,
    keep_received: bool = False,
    status: Callable[[str], None] | None = None,
) -> LiveResult:
    """Run ``localizer`` live on the Crazyflie at ``uri``; estimates to ``out`` (see the module
    docstring).  ``testbed`` is the room (calibrated if so wished); ``mapping`` defaults to the
    Firefly deck's; ``keep_received`` keeps every sample in :attr:`LiveResult.received` (for a
    record: memory then grows with the flight)."""
    import cflib.crtp
    from cflib.crazyflie import Crazyflie
    from cflib.crazyflie.log import LogConfig

    mapping = mapping or LogMapping.firefly_deck()
    check_power_width(mapping.power[0], testbed.n_leds, uri)
    stream = streaming_localizer(localizer, testbed, takeoff_height_m)  # refuses a non-streaming method
    check_output(out, "file", force=force)  # before connecting: the output policy (io/outputs.py)

    inbox: queue.Queue[tuple[Any, ...]] = queue.Queue()
    heard = {"packet": time.monotonic(), "data": time.monotonic()}
    connected = threading.Event()

    def on_packet(_pk: object) -> None:
        heard["packet"] = time.monotonic()

    cflib.crtp.init_drivers()
    cf = Crazyflie(rw_cache=None)
    cf.connected.add_callback(lambda _uri: connected.set())
    cf.connection_failed.add_callback(lambda _uri, msg: inbox.put(("failed", msg)))
    cf.connection_lost.add_callback(lambda _uri, msg: inbox.put(("lost", msg)))
    cf.packet_received.add_callback(on_packet)
    result = LiveResult()
    writer: EstimatesWriter | None = None
    try:
        cf.open_link(uri)
        if cf.link is None and not connected.is_set():
            reason = _failure(inbox) or "no link driver for this URI"
            raise LinkError(
                f"{uri}: cannot connect ({_first_line(reason)}; URIs look like udp://127.0.0.1:19850, "
                "radio://0/80/2M/E7E7E7E7E7)"
            )
        deadline = time.monotonic() + connect_timeout_s
        while not connected.wait(0.05):
            failure = _failure(inbox)
            if failure is not None:
                raise LinkError(f"{uri}: cannot connect ({_first_line(failure)})")
            if time.monotonic() > deadline:
                raise LinkError(f"{uri}: no answer within {connect_timeout_s:g} s (is the Crazyflie on?)")
        sources = check_toc(cf.log.toc, mapping, uri)
        result.sources = sources
        plans = plan_blocks({s: src.variables for s, src in sources.items()}, PERIODS_MS)
        writer = EstimatesWriter(out, force=force)
        result.wrote_estimates = True
        merger = SampleMerger(plans)
        for plan in plans:
            config = LogConfig(plan.name, plan.period_ms)
            for name in plan.variables:
                config.add_variable(name, FETCH_AS)

            def on_data(stamp: int, data: dict[str, float], _conf: object, plan: BlockPlan = plan) -> None:
                inbox.put(("data", plan, stamp, [data[n] for n in plan.variables], time.perf_counter()))

            config.data_received_cb.add_callback(on_data)
            config.error_cb.add_callback(
                lambda conf, msg: inbox.put(("failed", f"log block {conf.name}: {msg}"))
            )
            cf.log.add_config(config)
            config.start()
        heard["data"] = time.monotonic()
        last_status = 0.0
        last_fix: EpochEstimate | None = None
        epochs_at: deque[float] = deque(maxlen=50)  # when the last epochs were answered

        def take(samples: list[Sample]) -> None:
            nonlocal last_fix
            for sample in samples:
                t_s = sample.t_ms / 1000.0
                if keep_received:
                    result.received[sample.stream].append((sample.t_ms, sample.values))
                result.samples[sample.stream] += 1
                if math.isnan(result.first_t_s):
                    result.first_t_s = t_s
                result.last_t_s = t_s
                if sample.late:
                    continue
                if sample.stream not in REQUIRED:
                    continue
                values = to_flight(mapping, sample.stream, sources[sample.stream], sample.values[None, :])[0]
                if sample.stream == "acceleration":
                    stream.push_acceleration(t_s, values)
                elif sample.stream == "attitude":
                    stream.push_attitude(t_s, values)
                elif sample.stream == "barometer":
                    stream.push_barometer(t_s, values)
                else:
                    started = time.perf_counter()
                    fix = stream.push_power(t_s, values)
                    done = time.perf_counter()
                    writer.write(fix)
                    result.push_to_fix_s.append(done - started)
                    result.arrival_to_fix_s.append(time.perf_counter() - sample.arrived_s)
                    result.estimates += 1
                    epochs_at.append(done)
                    last_fix = fix
                    if fix.status == STATUS_OK:
                        result.good_fixes += 1
                        if send_extpos:
                            x, y, z = position_to_log_frame(mapping, fix.position_m).tolist()
                            cf.extpos.send_extpos(x, y, z)
                            result.extpos_sent += 1

        # Ctrl-C ends the loop between samples, never inside one: a KeyboardInterrupt raised in
        # the middle of take() lost the rest of the samples released with the one it cut, and
        # the epochs after them (written at the end, from the drained inbox) were computed
        # without those samples: not the estimates of the flight as received.
        interrupted = threading.Event()
        previous = _catch_sigint(interrupted)
        try:
            while not interrupted.is_set():
                try:
                    message = inbox.get(timeout=0.05)
                except queue.Empty:
                    message = None
                now = time.monotonic()
                if message is not None and message[0] == "data":
                    _, plan, stamp, values, arrived = message
                    heard["data"] = now
                    take(merger.add(plan, stamp, values, arrived))
                elif message is not None and message[0] in ("lost", "failed"):
                    result.reason, result.detail = LINK_LOST, _first_line(message[1])
                    break
                if now - heard["packet"] > link_timeout_s:
                    result.reason, result.detail = LINK_LOST, f"no packet for {link_timeout_s:g} s"
                    break
                if idle_stop_s is not None and now - heard["data"] > idle_stop_s:
                    result.reason = IDLE
                    break
                if duration_s is not None and result.last_t_s - result.first_t_s >= duration_s:
                    result.reason = DURATION
                    break
                if status is not None and now - last_status > 0.25:
                    recent = [t for t in epochs_at if t > time.perf_counter() - 2.0]
                    status(status_line(result, len(recent) / 2.0, last_fix))
                    last_status = now
            else:
                result.reason = INTERRUPTED
        except KeyboardInterrupt:
            result.reason = INTERRUPTED
        finally:
            _restore_sigint(previous)
        _drain(inbox, merger, take)
        take(merger.flush())
        result.late = merger.late
        return result
    except KeyboardInterrupt:
        result.reason = INTERRUPTED
        return result
    finally:
        if writer is not None:
            writer.close()
        _close(cf)


def _catch_sigint(flag: threading.Event) -> Any:
    """SIGINT sets ``flag`` instead of raising KeyboardInterrupt; returns what to restore with
    :func:`_restore_sigint` (nothing off the main thread, where Python takes no signals)."""
    if threading.current_thread() is not threading.main_thread():
        return None
    previous = signal.getsignal(signal.SIGINT)
    signal.signal(signal.SIGINT, lambda _signum, _frame: flag.set())
    return signal.default_int_handler if previous is None else previous


def _restore_sigint(previous: Any) -> None:
    if previous is not None:
        signal.signal(signal.SIGINT, previous)


def _drain(
    inbox: queue.Queue[tuple[Any, ...]], merger: SampleMerger, take: Callable[[list[Sample]], None]
) -> None:
    """Take in the data packets already received (after the run was told to end)."""
    while True:
        try:
            message = inbox.get_nowait()
        except queue.Empty:
            return
        if message[0] == "data":
            _, plan, stamp, values, arrived = message
            take(merger.add(plan, stamp, values, arrived))


def _failure(inbox: queue.Queue[tuple[Any, ...]]) -> str | None:
    try:
        message = inbox.get_nowait()
    except queue.Empty:
        return None
    return str(message[1]) if message[0] in ("failed", "lost") else None


def _first_line(text: str) -> str:
    lines = [line.strip() for line in str(text).splitlines() if line.strip()]
    return "; ".join(lines[:2]) if lines else "no reason given"


def _close(cf: Any) -> None:
    """Close the link, whatever state it is in (cflib's threads are daemons)."""

    def close() -> None:
        with contextlib.suppress(Exception):  # a link its driver tore down: nothing to close
            cf.close_link()

    # cflib's close joins its receiving threads, each waking once a second: let them go on
    # closing in the background rather than make the user wait for them.
    closer = threading.Thread(target=close, name="close-link", daemon=True)
    closer.start()
    closer.join(timeout=0.2)


def recorded_flight(
    result: LiveResult,
    mapping: LogMapping,
    testbed: Testbed,
    *,
    name: str,
    where: str,
    takeoff_height_m: float | None,
) -> FlightLog:
    """Everything a live run received as a FlightLog, for ``--record``: the received variables
    through :func:`~firefly_vlp.io.mapped_flight.flight_from_samples`, as a log file of them would be.

    A sample whose time stamp repeats its stream's last one is left out (a FlightLog's times
    increase strictly).  An :class:`InputError` says which stream has too few samples.
    """
    samples: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for stream, rows in result.received.items():
        if not rows:
            continue
        keep = [rows[0]]
        for row in rows[1:]:
            if row[0] > keep[-1][0]:
                keep.append(row)
        t_s = np.array([t for t, _ in keep], dtype=float) / 1000.0
        logged = np.stack([v for _, v in keep])
        for k, variable in enumerate(result.sources[stream].variables):
            samples[variable] = (t_s, logged[:, k])
    short = [s for s in REQUIRED if len(result.received[s]) < 2]
    if short:
        raise InputError(f"nothing to record: stream {short[0]} has fewer than two samples")
    log = flight_from_samples(samples, mapping, name=name, where=where, testbed=testbed)
    return dataclasses.replace(log, takeoff_height_m=takeoff_height_m)

"""An emulated Crazyflie: a recorded or simulated flight served over cflib's UDP link.

It answers what a client needs on connect (link source, protocol version, log and parameter
TOCs, memory count, parameter reads and writes, echo pings: see :mod:`firefly_vlp.live.crtp`),
creates and starts log blocks as the firmware does (26 bytes of values at most, 16 blocks), and
then plays the flight: every sample of a stream goes out, in every started block that logs one
of its variables, at the sample's own time stamp on the Crazyflie's 24-bit ms clock.  A
recording is what the firmware sent, so its samples keep their times whatever period a block
asks for (the period is checked, not used).  It takes external positions (``6:0``) in and keeps
them, with the flight time they arrived at.

Playback begins once the client has been quiet on the log control channel for ``settle_s``
(it has created and started all its blocks), at ``speed`` times real time; a client connecting
again (cflib resets the log on connect) gets the flight from its start.  ``drop_at_s``
(flight time) makes the link fall silent there, as a Crazyflie flying out of radio range.
"""

from __future__ import annotations

import math
import socket
import struct
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from firefly_vlp.errors import InputError
from firefly_vlp.io.mapping import LogMapping
from firefly_vlp.live import crtp
from firefly_vlp.live.variables import STREAMS, check_power_width, live_sources, to_logged
from firefly_vlp.log import FlightLog

#: Variables a Crazyflie logs besides the flight's: (name, type id, constant value).
OTHER_LOG_VARIABLES = (("pm.vbat", crtp.LOG_FLOAT, 3.95), ("sys.canfly", 1, 1.0))
#: Its parameters: (name, type byte, value).  cflib reads every one on connect.
PARAMETERS = (
    ("stabilizer.estimator", 0x08, 2),  # 2: the Kalman filter, which takes external positions
    ("locSrv.extPosStdDev", 0x06, 0.01),
    ("firmware.revision0", 0x0A | crtp.PARAM_READ_ONLY, 0),
)


@dataclass(frozen=True)
class LoggedFlight:
    """A flight as a Crazyflie logs it: per stream, ms time stamps (n,) and float32 values
    (n, k) in the logged units, with the variable names (see :func:`logged_flight`)."""

    name: str
    t_ms: dict[str, np.ndarray]
    values: dict[str, np.ndarray]
    variables: dict[str, tuple[str, ...]]


def logged_flight(log: FlightLog, mapping: LogMapping | None = None) -> LoggedFlight:
    """``log``'s streams as the Crazyflie's log variables of ``mapping`` (default: the Firefly
    deck's): whole ms, float32, logged units.  Streams the mapping has no variables for (a motion
    capture's attitude) are not served."""
    mapping = mapping or LogMapping.firefly_deck()
    sources = live_sources(mapping)
    t_ms, values, variables = {}, {}, {}
    for stream, s in log.streams.items():
        if stream not in sources:
            continue
        source = sources[stream]
        if stream == "power":
            check_power_width(source, log.testbed.n_leds, f"flight {log.name}")
        ms = np.round(s.t_s * 1000.0)
        if np.any(np.diff(ms) <= 0):
            i = int(np.flatnonzero(np.diff(ms) <= 0)[0])
            raise InputError(
                f"flight {log.name}: stream {stream} has two samples in one millisecond "
                f"(t_s {s.t_s[i]:.6f}); a Crazyflie time-stamps its log in whole ms"
            )
        if ms[0] < 0:
            raise InputError(f"flight {log.name}: stream {stream} starts before time 0")
        t_ms[stream] = ms.astype(np.int64)
        values[stream] = to_logged(mapping, stream, source, s.values).astype(np.float32)
        variables[stream] = source.variables
    return LoggedFlight(log.name, t_ms, values, variables)


def served_samples(flight: LoggedFlight) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """The flight as a recording of its variables, ``name -> (t_s, values)``: what a client
    receives (for :func:`~firefly_vlp.io.mapped_flight.flight_from_samples`)."""
    return {
        name: (flight.t_ms[stream] / 1000.0, flight.values[stream][:, k].astype(float))
        for stream, names in flight.variables.items()
        for k, name in enumerate(names)
    }


@dataclass
class _Block:
    ops: list[tuple[int, int]] = field(default_factory=list)  # (fetch type id, TOC index)
    period_ms: int = 0


class Emulator:
    """The emulated Crazyflie on ``host``:``port`` (0: any free port; see :attr:`port`).

    :meth:`start` serves in a thread, :meth:`stop` ends it; or call :meth:`serve` until
    ``stop_event`` is set.  :attr:`extpos` holds the external positions received:
    (flight time s, x, y, z) in the Crazyflie's frame.
    """

    def __init__(
        self,
        flight: LoggedFlight,
        *,
        host: str = "127.0.0.1",
        port: int = 0,
        speed: float = 1.0,
        omit: tuple[str, ...] = (),
        drop_at_s: float | None = None,
        settle_s: float = 0.3,
    ) -> None:
        if not (math.isfinite(speed) and speed > 0):
            raise InputError(f"emulate: speed must be a positive number, got {speed!r}")
        self.flight = flight
        self.speed = speed
        self.drop_at_ms = None if drop_at_s is None else drop_at_s * 1000.0
        self.settle_s = settle_s
        # The log TOC: the flight's variables, then the others; omitted names left out.
        entries: list[tuple[str, int, str | None, int]] = []  # name, type, stream, column
        for stream in STREAMS:
            for column, name in enumerate(flight.variables.get(stream, ())):
                entries.append((name, crtp.LOG_FLOAT, stream, column))
        entries += [(name, t, None, 0) for name, t, _ in OTHER_LOG_VARIABLES]
        unknown = sorted(set(omit) - {e[0] for e in entries})
        if unknown:
            raise InputError(f"emulate: --omit {unknown[0]!r} is not one of the emulated log variables")
        self._toc = [e for e in entries if e[0] not in omit]
        self._constants = {name: value for name, _, value in OTHER_LOG_VARIABLES}
        self._params: list[tuple[str, int, float]] = list(PARAMETERS)
        self._blocks: dict[int, _Block] = {}
        self._started: set[int] = set()
        # Playback: every (time, stream) sample in time order.
        events = [(int(t), s) for s, ts in flight.t_ms.items() for t in ts.tolist()]
        order = {s: i for i, s in enumerate(STREAMS)}
        events.sort(key=lambda e: (e[0], order[e[1]]))
        self._events = events
        self._row = dict.fromkeys(flight.t_ms, -1)  # latest sample index per stream
        self._next = 0
        self._t0_ms = events[0][0] if events else 0
        self._play_wall: float | None = None
        self._last_control_wall: float | None = None
        self._client: tuple[str, int] | None = None
        self._silent = False
        self.extpos: list[tuple[float, float, float, float]] = []
        self.packets_sent = 0
        self.finished = threading.Event()
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.bind((host, port))
        except OSError as exc:
            self._sock.close()
            raise InputError(f"emulate: cannot listen on udp://{host}:{port} ({exc.strerror})") from None
        self.host, self.port = self._sock.getsockname()[:2]
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    @property
    def uri(self) -> str:
        """The URI to give cflib (``firefly live --uri``)."""
        return f"udp://{self.host}:{self.port}"

    def start(self) -> Emulator:
        """Serve in a background thread."""
        self._thread = threading.Thread(target=self.serve, args=(self._stop,), daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop serving and close the socket."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
        self._sock.close()

    def __enter__(self) -> Emulator:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def flight_time_ms(self) -> float | None:
        """The flight clock now (ms), or None before playback."""
        if self._play_wall is None:
            return None
        return self._t0_ms + (time.monotonic() - self._play_wall) * 1000.0 * self.speed

    def serve(self, stop_event: threading.Event) -> None:
        """Answer packets and play the flight until ``stop_event`` is set."""
        while not stop_event.is_set():
            self._maybe_begin()
            timeout = 0.05
            now_ms = self.flight_time_ms()
            if now_ms is not None and self._next < len(self._events):
                due_ms = self._events[self._next][0]
                timeout = min(timeout, max(0.0, (due_ms - now_ms) / 1000.0 / self.speed))
            self._sock.settimeout(timeout)
            try:
                data, address = self._sock.recvfrom(64)
            except TimeoutError:
                data = b""
            except OSError:
                if stop_event.is_set():
                    return
                data = b""
            if data:
                self._client = address
                if not self._silent:
                    self._handle(data)
            self._play_due()

    # -- playback ---------------------------------------------------------------------------

    def _rewind(self) -> None:
        self._play_wall = None
        self._next = 0
        self._row = dict.fromkeys(self.flight.t_ms, -1)
        self._silent = False
        self.finished.clear()

    def _maybe_begin(self) -> None:
        if self._play_wall is not None or not self._started or self._last_control_wall is None:
            return
        if time.monotonic() - self._last_control_wall >= self.settle_s:
            self._play_wall = time.monotonic()

    def _play_due(self) -> None:
        now_ms = self.flight_time_ms()
        if now_ms is None:
            return
        if self.drop_at_ms is not None and now_ms >= self.drop_at_ms:
            self._silent = True
        while self._next < len(self._events) and self._events[self._next][0] <= now_ms:
            t_ms, stream = self._events[self._next]
            self._next += 1
            self._row[stream] += 1
            if self._silent:
                continue
            for block_id in sorted(self._started):
                block = self._blocks[block_id]
                if any(self._toc[i][2] == stream for _, i in block.ops):
                    self._send_block(block_id, block, t_ms)
        if self._next >= len(self._events):
            self.finished.set()

    def _value(self, index: int) -> float:
        name, _, stream, column = self._toc[index]
        if stream is None:
            return self._constants[name]
        row = self._row[stream]
        return float(self.flight.values[stream][max(row, 0), column])

    def _send_block(self, block_id: int, block: _Block, t_ms: int) -> None:
        values = b""
        for fetch, index in block.ops:
            v = self._value(index)
            code = crtp.LOG_TYPES[fetch][1]
            values += struct.pack(code, v if code in ("<f", "<e") else int(v))
        self._send(crtp.PORT_LOG, crtp.CHANNEL_LOG_DATA, crtp.log_data(block_id, t_ms, values))

    # -- requests ---------------------------------------------------------------------------

    def _send(self, port: int, channel: int, payload: bytes) -> None:
        if self._client is None:
            return
        try:
            self._sock.sendto(bytes([crtp.header(port, channel)]) + payload, self._client)
            self.packets_sent += 1
        except OSError:
            pass  # the client went away: a radio would not know either

    def _handle(self, packet: bytes) -> None:
        if crtp.is_null(packet[0]):
            self._send(15, 3, b"")  # answer cflib's UDP scan probe
            return
        port, channel = crtp.split_header(packet[0])
        data = packet[1:]
        if port == crtp.PORT_LINK and channel == crtp.CHANNEL_LINK_SOURCE:
            self._send(port, channel, crtp.LINK_MAGIC.ljust(crtp.MAX_PAYLOAD, b"\0"))
        elif port == crtp.PORT_LINK and channel == crtp.CHANNEL_LINK_ECHO:
            self._send(port, channel, data)
        elif port == crtp.PORT_PLATFORM and channel == crtp.CHANNEL_PLATFORM_VERSION and data[:1] == b"\0":
            self._send(port, channel, bytes([crtp.VERSION_GET_PROTOCOL, crtp.PROTOCOL_VERSION]))
        elif port == crtp.PORT_MEM and channel == 0 and data[:1] == bytes([crtp.MEM_INFO_COUNT]):
            self._send(port, channel, bytes([crtp.MEM_INFO_COUNT, 0]))
        elif port == crtp.PORT_LOG and channel == crtp.CHANNEL_TOC and data:
            entries = [(name, t) for name, t, _, _ in self._toc]
            self._toc_request(port, data, entries, with_limits=True)
        elif port == crtp.PORT_LOG and channel == crtp.CHANNEL_LOG_CONTROL and data:
            self._log_control(data)
        elif port == crtp.PORT_PARAM and channel == crtp.CHANNEL_TOC and data:
            self._toc_request(port, data, [(p[0], p[1]) for p in self._params], with_limits=False)
        elif port == crtp.PORT_PARAM and channel in (crtp.CHANNEL_PARAM_READ, crtp.CHANNEL_PARAM_WRITE):
            self._param(channel, data)
        elif port == crtp.PORT_LOCALIZATION and channel == crtp.CHANNEL_EXTPOS and len(data) == 12:
            x, y, z = struct.unpack("<fff", data)
            now_ms = self.flight_time_ms()
            self.extpos.append((math.nan if now_ms is None else now_ms / 1000.0, x, y, z))
        # Anything else (setpoints, console, ...) is taken in silently, as a grounded Crazyflie.

    def _toc_request(
        self, port: int, data: bytes, entries: list[tuple[str, int]], *, with_limits: bool
    ) -> None:
        command = data[0]
        if command == crtp.TOC_INFO_V2:
            body = struct.pack("<BHI", command, len(entries), crtp.toc_crc(entries))
            if with_limits:
                body += bytes([crtp.LOG_MAX_BLOCKS, crtp.LOG_MAX_OPS])
            self._send(port, crtp.CHANNEL_TOC, body)
        elif command == crtp.TOC_ITEM_V2 and len(data) >= 3:
            ident = struct.unpack("<H", data[1:3])[0]
            if ident < len(entries):
                name, type_id = entries[ident]
                self._send(port, crtp.CHANNEL_TOC, crtp.toc_item_v2(ident, type_id & 0x7F, name))
            else:
                self._send(port, crtp.CHANNEL_TOC, bytes([command]))

    def _param(self, channel: int, data: bytes) -> None:
        if len(data) < 2:
            return
        ident = struct.unpack("<H", data[:2])[0]
        if ident >= len(self._params):
            self._send(crtp.PORT_PARAM, channel, data[:2] + bytes([crtp.ENOENT]))
            return
        name, type_byte, value_now = self._params[ident]
        code = crtp.PARAM_TYPES[type_byte & 0x3F][1]
        if channel == crtp.CHANNEL_PARAM_WRITE and not type_byte & crtp.PARAM_READ_ONLY:
            value_now = struct.unpack(code, data[2 : 2 + struct.calcsize(code)])[0]
            self._params[ident] = (name, type_byte, value_now)
        value = struct.pack(code, value_now)
        if channel == crtp.CHANNEL_PARAM_READ:
            self._send(crtp.PORT_PARAM, channel, data[:2] + b"\0" + value)
        else:
            self._send(crtp.PORT_PARAM, channel, data[:2] + value)

    def _log_control(self, data: bytes) -> None:
        command = data[0]
        block_id = data[1] if len(data) > 1 else 0
        self._last_control_wall = time.monotonic()
        status = crtp.ENOEXEC
        if command == crtp.LOG_RESET:  # a client connecting: it gets the flight from the start
            self._blocks.clear()
            self._started.clear()
            self._rewind()
            status = 0
        elif command in (crtp.LOG_CREATE_V2, crtp.LOG_APPEND_V2):
            if command == crtp.LOG_CREATE_V2 and block_id in self._blocks:
                status = crtp.EEXIST
            elif command == crtp.LOG_CREATE_V2 and len(self._blocks) >= crtp.LOG_MAX_BLOCKS:
                status = crtp.ENOMEM
            elif command == crtp.LOG_APPEND_V2 and block_id not in self._blocks:
                status = crtp.ENOENT
            else:
                status = self._append(self._blocks.get(block_id, _Block()), block_id, data[2:])
        elif command in (crtp.LOG_START, crtp.LOG_START_V2):
            if block_id not in self._blocks:
                status = crtp.ENOENT
            else:
                if command == crtp.LOG_START:
                    period = crtp.PERIOD_STEP_MS * (data[2] if len(data) > 2 else 0)
                else:
                    period = struct.unpack("<H", data[2:4])[0] if len(data) >= 4 else 0
                self._blocks[block_id].period_ms = period
                self._started.add(block_id)
                status = 0
        elif command == crtp.LOG_STOP:
            status = 0 if block_id in self._blocks else crtp.ENOENT
            self._started.discard(block_id)
        elif command == crtp.LOG_DELETE:
            status = 0 if self._blocks.pop(block_id, None) is not None else crtp.ENOENT
            self._started.discard(block_id)
        self._send(crtp.PORT_LOG, crtp.CHANNEL_LOG_CONTROL, bytes([command, block_id, status]))

    def _append(self, block: _Block, block_id: int, settings: bytes) -> int:
        """Add ``(type, id:u16)`` settings to a block, as the firmware's logAppendBlockV2."""
        ops = list(block.ops)
        size = sum(crtp.LOG_TYPES[f][2] for f, _ in ops)
        for k in range(0, len(settings) - 2, 3):
            type_byte, ident = settings[k], struct.unpack("<H", settings[k + 1 : k + 3])[0]
            fetch = type_byte & 0x0F
            if fetch not in crtp.LOG_TYPES or ident >= len(self._toc):
                return crtp.ENOENT
            size += crtp.LOG_TYPES[fetch][2]
            if size > crtp.MAX_LOG_VALUES:
                return crtp.E2BIG
            ops.append((fetch, ident))
        block.ops = ops
        self._blocks[block_id] = block
        return 0

"""Crazyflie uSD-card event logs (binary, versions 1 and 2): reader and writer.

The format (the firmware's uSD-card deck, event-based logging), all integers little-endian:

1. one byte ``0xBC``; ``uint16`` version (1 or 2); ``uint16`` number of event types;
2. per event type: ``uint16`` id, its name NUL-terminated, ``uint16`` number of variables, each
   variable NUL-terminated as ``name(T)`` with ``T`` a Python ``struct`` type character;
3. events until 4 bytes before the end: ``uint16`` id, the time stamp (version 1: ``uint32`` ms;
   version 2: ``uint64`` µs), the variables packed without padding;
4. a ``uint32`` CRC-32 (zlib's) of everything before it.

A file whose CRC matches is read whole.  One whose CRC fails but whose events run to the end of
the file, the last one incomplete, was cut short (power lost, card pulled): every complete event
is kept and a :class:`~firefly_vlp.log.DataWarning` names what was dropped.  A CRC failure in a
complete file, an unknown event id in the middle, a bad header: :class:`InputError`.

Each event type keeps its own time stamps (its own rate).  :func:`usd_samples` gives the
variables as ``name -> (t_s, values)`` for :func:`~firefly_vlp.io.mapped_flight.flight_from_samples`:
each under ``event:variable`` and, unqualified, under ``variable`` from the event type that
logged it most often (``acc.x`` is in both ``fixedFrequency`` at 100 Hz and ``estAcceleration``
at 1 kHz: the 1 kHz one).
"""

from __future__ import annotations

import re
import struct
import warnings
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from firefly_vlp.errors import InputError
from firefly_vlp.log import DataWarning

MAGIC = 0xBC
VERSIONS = (1, 2)
#: struct type character -> numpy dtype (little-endian).
TYPES = {
    "b": "i1",
    "B": "u1",
    "h": "<i2",
    "H": "<u2",
    "i": "<i4",
    "I": "<u4",
    "l": "<i4",
    "L": "<u4",
    "q": "<i8",
    "Q": "<u8",
    "e": "<f2",
    "f": "<f4",
    "d": "<f8",
    "?": "u1",
}
_VARIABLE = re.compile(r"^(.+)\(([A-Za-z?])\)$")


@dataclass(frozen=True)
class EventType:
    """One declared event type: id, name, variable names and their struct type characters."""

    id: int
    name: str
    variables: tuple[str, ...]
    types: str

    def dtype(self, version: int) -> np.dtype:
        """The packed record of one event: id, time stamp, variables."""
        fields = [("id", "<u2"), ("t", "<u4" if version == 1 else "<u8")]
        fields += [(f"v{i}", TYPES[c]) for i, c in enumerate(self.types)]
        return np.dtype(fields)


@dataclass(frozen=True)
class EventTable:
    """The events of one type: ``t_s`` (n,) on the Crazyflie clock, ``values`` name -> (n,)."""

    event: EventType
    t_s: np.ndarray
    values: dict[str, np.ndarray]


@dataclass(frozen=True)
class UsdLog:
    """A decoded log: its version and one table per declared event type (possibly empty)."""

    version: int
    tables: dict[str, EventTable]


def _string(data: bytes, offset: int, where: str) -> tuple[str, int]:
    end = data.find(b"\0", offset)
    if end < 0:
        raise InputError(f"{where}: header cut short (a name has no terminating NUL)")
    try:
        return data[offset:end].decode("ascii"), end + 1
    except UnicodeDecodeError:
        raise InputError(f"{where}: header holds a name that is not ASCII at byte {offset}") from None


def _u16(data: bytes, offset: int, where: str) -> tuple[int, int]:
    if offset + 2 > len(data):
        raise InputError(f"{where}: header cut short at byte {offset}")
    return struct.unpack_from("<H", data, offset)[0], offset + 2


def _header(data: bytes, where: str) -> tuple[int, dict[int, EventType], int]:
    if not data:
        raise InputError(f"{where}: empty file (0 bytes), not a uSD-card log")
    if data[0] != MAGIC:
        raise InputError(f"{where}: not a Crazyflie uSD-card log (first byte 0x{data[0]:02X}, expected 0xBC)")
    version, offset = _u16(data, 1, where)
    if version not in VERSIONS:
        raise InputError(f"{where}: uSD-card log version {version} unknown (reads versions 1 and 2)")
    count, offset = _u16(data, offset, where)
    types: dict[int, EventType] = {}
    for _ in range(count):
        event_id, offset = _u16(data, offset, where)
        name, offset = _string(data, offset, where)
        n_vars, offset = _u16(data, offset, where)
        names, chars = [], []
        for _ in range(n_vars):
            spec, offset = _string(data, offset, where)
            match = _VARIABLE.match(spec)
            if match is None or match.group(2) not in TYPES:
                raise InputError(
                    f"{where}: event {name!r}: variable {spec!r} is not name(T) with a known type"
                )
            names.append(match.group(1))
            chars.append(match.group(2))
        if event_id in types:
            raise InputError(f"{where}: event id {event_id} declared twice")
        if len(set(names)) != len(names):
            raise InputError(f"{where}: event {name!r} declares a variable twice")
        if name in {t.name for t in types.values()}:
            raise InputError(f"{where}: event name {name!r} declared twice")
        types[event_id] = EventType(event_id, name, tuple(names), "".join(chars))
    return version, types, offset


def _scan(data: bytes, start: int, end: int, sizes: dict[int, int]) -> tuple[list[int], list[int], int, str]:
    """Walk events from ``start``: their ids and offsets, where the walk stopped and why
    ("end", "partial" or "unknown")."""
    ids: list[int] = []
    offsets: list[int] = []
    offset = start
    while offset < end:
        if offset + 2 > end:
            return ids, offsets, offset, "partial"
        event_id = data[offset] | (data[offset + 1] << 8)
        size = sizes.get(event_id)
        if size is None:
            return ids, offsets, offset, "unknown"
        if offset + size > end:
            return ids, offsets, offset, "partial"
        ids.append(event_id)
        offsets.append(offset)
        offset += size
    return ids, offsets, offset, "end"


def read_usd_log(path: str | Path) -> UsdLog:
    """Decode a uSD-card event log (see the module docstring)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    return decode_usd_log(path.read_bytes(), str(path))


def decode_usd_log(data: bytes, where: str = "uSD log") -> UsdLog:
    """Decode the bytes of a uSD-card event log; ``where`` names it in messages."""
    version, types, start = _header(data, where)
    sizes = {i: t.dtype(version).itemsize for i, t in types.items()}
    if len(data) < start + 4:
        raise InputError(f"{where}: holds only a header ({len(data)} bytes): no events and no CRC")
    body_end = len(data) - 4
    crc_ok = zlib.crc32(data[:body_end]) == struct.unpack_from("<I", data, body_end)[0]
    if crc_ok:
        ids, offsets, stop, why = _scan(data, start, body_end, sizes)
        if why != "end":
            raise InputError(f"{where}: CRC matches but the events do not fit the header (at byte {stop})")
    else:
        # Walk to the very end: a cut log has no CRC, its last event is incomplete.
        ids, offsets, stop, why = _scan(data, start, len(data), sizes)
        complete = stop == body_end or body_end in set(offsets)  # the events fill the body exactly
        if why == "unknown" and not complete:
            raise InputError(f"{where}: CRC-32 check failed: damaged (unknown event id at byte {stop})")
        if complete:
            raise InputError(f"{where}: CRC-32 check failed: the file is complete but its content is damaged")
        dropped = len(data) - stop
        name = types[data[stop] | (data[stop + 1] << 8)].name if dropped >= 2 else "an event"
        warnings.warn(
            f"{where}: log cut short (CRC-32 check failed, no complete final event): kept "
            f"{len(ids)} complete events, dropped the last {dropped} byte(s) (part of {name})",
            DataWarning,
            stacklevel=2,
        )
    id_arr = np.asarray(ids, dtype=np.int64)
    off_arr = np.asarray(offsets, dtype=np.int64)
    buffer = np.frombuffer(data, dtype=np.uint8)
    tables: dict[str, EventTable] = {}
    for event_id, event in types.items():
        dtype = event.dtype(version)
        at = off_arr[id_arr == event_id]
        rows = buffer[at[:, None] + np.arange(dtype.itemsize)].reshape(-1).tobytes()
        records = np.frombuffer(rows, dtype=dtype)
        t_s = records["t"].astype(float) / (1e3 if version == 1 else 1e6)  # ms or µs, exactly rounded
        values = {v: records[f"v{i}"].astype(float) for i, v in enumerate(event.variables)}
        tables[event.name] = EventTable(event, t_s, values)
    return UsdLog(version, tables)


def encode_usd_log(
    version: int,
    events: list[tuple[str, tuple[tuple[str, str], ...]]],
    records: list[tuple[str, int, tuple[float | int, ...]]],
) -> bytes:
    """The bytes of a log: ``events`` declares (name, ((variable, type char), ...)) in order
    (ids 0, 1, ...); ``records`` are (event name, time stamp in ms (v1) or µs (v2), values)."""
    if version not in VERSIONS:
        raise InputError(f"uSD log version {version} unknown")
    out = bytearray(struct.pack("<BHH", MAGIC, version, len(events)))
    ids: dict[str, tuple[int, struct.Struct]] = {}
    for i, (name, variables) in enumerate(events):
        out += struct.pack("<H", i) + name.encode("ascii") + b"\0" + struct.pack("<H", len(variables))
        for var, char in variables:
            out += f"{var}({char})".encode("ascii") + b"\0"
        fmt = "<H" + ("I" if version == 1 else "Q") + "".join(c for _, c in variables)
        ids[name] = (i, struct.Struct(fmt))
    for name, stamp, values in records:
        event_id, packer = ids[name]
        out += packer.pack(event_id, stamp, *values)
    out += struct.pack("<I", zlib.crc32(bytes(out)))
    return bytes(out)


def usd_samples(log: UsdLog, where: str) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """The log's variables as ``name -> (t_s, values)`` (see the module docstring).

    Within one event type the time stamps must increase strictly (an InputError otherwise).
    """
    samples: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    best: dict[str, int] = {}
    for table in log.tables.values():
        if len(table.t_s) == 0:
            continue
        step = np.diff(table.t_s)
        if np.any(step <= 0):
            i = int(np.flatnonzero(step <= 0)[0]) + 1
            raise InputError(
                f"{where}: event {table.event.name}: time stamps not increasing at event {i + 1} "
                f"({table.t_s[i - 1]:.6f} s then {table.t_s[i]:.6f} s)"
            )
        for variable, values in table.values.items():
            samples[f"{table.event.name}:{variable}"] = (table.t_s, values)
            if len(table.t_s) > best.get(variable, 0):
                best[variable] = len(table.t_s)
                samples[variable] = (table.t_s, values)
    return samples


__all__ = [
    "EventTable",
    "EventType",
    "UsdLog",
    "decode_usd_log",
    "encode_usd_log",
    "read_usd_log",
    "usd_samples",
]

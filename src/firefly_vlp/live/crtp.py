"""The pieces of the Crazyflie's CRTP protocol that ``live`` and the emulator need.

A CRTP packet is one header byte, ``port << 4 | channel`` (bits 2-3 are set by cflib for the
bootloader's sake and ignored by the firmware), then at most 30 bytes of payload.  Over cflib's
UDP link (``udp://HOST:PORT``, its software-in-the-loop transport) one datagram carries one
packet, nothing else.

What a client does on connect, and what answers it (cflib 0.1.34, firmware ``crtpservice.c``,
``platformservice.c``, ``log.c``, ``param.c``, ``mem.c``):

=========================== ================================= =====================================
client sends                port:channel payload             the Crazyflie answers
=========================== ================================= =====================================
link source                 15:1 ``00``                      30 bytes, ``"Bitcraze Crazyflie"``, 0s
protocol version            13:1 ``00``                      ``00 VERSION``
log reset                   5:1 ``05``                       ``05 ID 00``
log TOC info (v2)           5:0 ``03``                       ``03 COUNT:u16 CRC:u32 BLOCKS OPS``
log TOC item (v2)           5:0 ``02 ID:u16``                ``02 ID:u16 TYPE GROUP\\0 NAME\\0``
memory count                4:0 ``01``                       ``01 N``
param TOC info/items (v2)   2:0 as the log TOC               as the log TOC (info has no max bytes)
param read (v2)             2:1 ``ID:u16``                   ``ID:u16 00 VALUE``
echo (latency ping)         15:0 any                         the same bytes back
=========================== ================================= =====================================

Logging: create a block ``5:1 06 BLOCK (TYPE ID:u16)*`` (append ``07``), answered
``06 BLOCK ERRNO``; start it ``5:1 03 BLOCK PERIOD/10ms``; the Crazyflie then sends
``5:2 BLOCK T0 T1 T2 VALUES`` every period, where ``T`` is its clock in ms, 24 bits little
endian (it wraps every 2^24 ms, 4.66 h), and ``VALUES`` at most 26 bytes.  An external position
is ``6:0 X:f32 Y:f32 Z:f32`` (m, the Crazyflie's own frame), unanswered.
"""

from __future__ import annotations

import struct
import zlib

# Ports and channels.
PORT_PARAM, PORT_COMMANDER, PORT_MEM, PORT_LOG, PORT_LOCALIZATION = 2, 3, 4, 5, 6
PORT_PLATFORM, PORT_LINK = 13, 15
CHANNEL_TOC, CHANNEL_LOG_CONTROL, CHANNEL_LOG_DATA = 0, 1, 2
CHANNEL_PARAM_READ, CHANNEL_PARAM_WRITE = 1, 2
CHANNEL_LINK_ECHO, CHANNEL_LINK_SOURCE = 0, 1
CHANNEL_PLATFORM_VERSION = 1
CHANNEL_EXTPOS = 0

# TOC commands (v2: 16-bit ids) and log control commands.
TOC_ITEM_V2, TOC_INFO_V2 = 2, 3
LOG_CREATE, LOG_APPEND, LOG_DELETE, LOG_START, LOG_STOP, LOG_RESET = 0, 1, 2, 3, 4, 5
LOG_CREATE_V2, LOG_APPEND_V2, LOG_START_V2 = 6, 7, 8
MEM_INFO_COUNT = 1
VERSION_GET_PROTOCOL = 0

#: The CRTP protocol version we answer: >= 4 makes cflib use the v2 (16-bit id) TOC commands.
PROTOCOL_VERSION = 10
LINK_MAGIC = b"Bitcraze Crazyflie"
MAX_PAYLOAD = 30
#: Bytes of values in one log data packet (30 less the block id and the 3-byte time stamp).
MAX_LOG_VALUES = 26
LOG_MAX_BLOCKS, LOG_MAX_OPS = 16, 128
#: Log periods are sent in 10 ms steps, in one byte.
PERIOD_STEP_MS, MAX_PERIOD_STEPS = 10, 255
TIMESTAMP_MODULUS = 1 << 24

#: Log variable types: id -> (C name, struct code, bytes), as in the firmware's log.h.
LOG_TYPES = {
    1: ("uint8_t", "<B", 1),
    2: ("uint16_t", "<H", 2),
    3: ("uint32_t", "<L", 4),
    4: ("int8_t", "<b", 1),
    5: ("int16_t", "<h", 2),
    6: ("int32_t", "<i", 4),
    7: ("float", "<f", 4),
    8: ("FP16", "<e", 2),
}
LOG_FLOAT = 7
#: Parameter types: id -> (C name, struct code); bit 0x40 marks read-only.
PARAM_TYPES = {0x08: ("uint8_t", "<B"), 0x0A: ("uint32_t", "<L"), 0x06: ("float", "<f")}
PARAM_READ_ONLY = 0x40

# errno values the firmware answers with.
ENOENT, ENOEXEC, E2BIG, ENOMEM, EEXIST = 2, 8, 7, 12, 17


def header(port: int, channel: int) -> int:
    """The header byte of a packet on ``port``:``channel``."""
    return (port & 0x0F) << 4 | 0x0C | (channel & 0x03)


def split_header(byte: int) -> tuple[int, int]:
    """(port, channel) of a header byte."""
    return (byte >> 4) & 0x0F, byte & 0x03


def is_null(byte: int) -> bool:
    """A null packet (port 15, channel 3): cflib's UDP scan probe, and the radio's keep-alive."""
    return (byte & 0xF3) == 0xF3


def toc_item_v2(ident: int, type_id: int, complete_name: str) -> bytes:
    """The payload answering TOC item ``ident``: ``02 ID:u16 TYPE GROUP\\0 NAME\\0``."""
    group, name = complete_name.split(".", 1)
    body = struct.pack("<BHB", TOC_ITEM_V2, ident, type_id) + group.encode() + b"\0" + name.encode() + b"\0"
    if len(body) > MAX_PAYLOAD:
        raise ValueError(f"TOC entry {complete_name!r} is too long for one packet")
    return body


def toc_crc(entries: list[tuple[str, int]]) -> int:
    """A CRC32 over the TOC's names and types: what cflib's TOC cache is keyed on."""
    return zlib.crc32(b"".join(name.encode() + b"\0" + bytes([t]) for name, t in entries))


def log_data(block_id: int, t_ms: int, values: bytes) -> bytes:
    """The payload of one log data packet: block id, 24-bit ms time stamp, the values."""
    if len(values) > MAX_LOG_VALUES:
        raise ValueError(f"log block {block_id}: {len(values)} bytes of values, at most {MAX_LOG_VALUES}")
    stamp = int(t_ms) % TIMESTAMP_MODULUS
    return bytes([block_id, stamp & 0xFF, (stamp >> 8) & 0xFF, (stamp >> 16) & 0xFF]) + values


def unwrap_ms(stamp_ms: int, reference_ms: int | None) -> int:
    """The full clock reading (ms) of a 24-bit time stamp: the one nearest ``reference_ms``.

    ``reference_ms`` is the last full reading (None for the first packet, taken as it is).
    Packets of different log blocks interleave, so a stamp may be a little older than the
    reference; nearest-to-reference handles both that and the wrap at 2^24 ms.
    """
    if reference_ms is None:
        return int(stamp_ms)
    base = reference_ms - reference_ms % TIMESTAMP_MODULUS
    candidates = (base - TIMESTAMP_MODULUS + stamp_ms, base + stamp_ms, base + TIMESTAMP_MODULUS + stamp_ms)
    return min(candidates, key=lambda c: abs(c - reference_ms))

"""Crazyflie logs as users have them: cfclient CSV exports and uSD-card event logs, with an
optional motion-capture truth, through a :class:`~firefly_vlp.io.mapping.LogMapping`.

**cfclient CSV.**  A folder of CSV files, one per log block (or one such file): a header
``Timestamp,group.var,...``, then one row per sample of that block, ``Timestamp`` in ms on the
Crazyflie clock.  Blocks keep their own time stamps (a stream takes the times of the block that
logged it; nothing assumes one row per sample across blocks).  A column the mapping does not use
is ignored; a column whose name is not ``group.var``, a variable in two columns or two blocks, a
non-numeric cell or a time that does not increase is refused, with the file and line.

**uSD-card log.**  See :mod:`firefly_vlp.io.usd_log`.

**Motion capture.**  With ``mocap``, the truth (position and attitude) comes from the recording,
aligned to the log (:mod:`firefly_vlp.io.mocap`), instead of the on-board position estimate.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from firefly_vlp.errors import InputError
from firefly_vlp.flight.trajectory import parse_numbers, read_csv_lines
from firefly_vlp.io.mapped_flight import flight_from_samples
from firefly_vlp.io.mapping import LogMapping, Samples
from firefly_vlp.io.mocap import MocapAlignment, align_mocap, read_mocap
from firefly_vlp.io.usd_log import MAGIC, read_usd_log, usd_samples
from firefly_vlp.log import FlightLog

TIMESTAMP = "Timestamp"
_VARIABLE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*\.[A-Za-z0-9_.\[\]]+$")


@dataclass(frozen=True)
class LoadedFlight:
    """A flight read from a raw log, the motion-capture alignment when one was made, and the
    logged variables the mapping did not use (a typo in a mapping shows here)."""

    log: FlightLog
    alignment: MocapAlignment | None = None
    unused_variables: tuple[str, ...] = ()


def _csv_block(path: Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    lines = read_csv_lines(path, "a cfclient log CSV")
    if not lines or not any(lines[0][1]):
        raise InputError(f"{path}: empty file, expected a header Timestamp,group.var,...")
    header = lines[0][1]
    if header[0] != TIMESTAMP:
        raise InputError(f"{path}: first column is {header[0]!r}, expected {TIMESTAMP!r} (ms)")
    for name in header[1:]:
        if not _VARIABLE.match(name):
            raise InputError(f"{path}: column {name!r} is not a log variable name (group.var)")
    seen: set[str] = set()
    for name in header:
        if name in seen:
            raise InputError(f"{path}: column {name!r} appears twice")
        seen.add(name)
    rows = [(n, f) for n, f in lines[1:] if any(f)]
    if len(rows) < 2:
        raise InputError(f"{path}: needs at least two rows of samples, has {len(rows)}")
    table = np.empty((len(rows), len(header)))
    for k, (n, fields) in enumerate(rows):
        if len(fields) != len(header):
            raise InputError(f"{path}: line {n}: {len(fields)} cells, the header has {len(header)}")
        table[k] = parse_numbers(path, n, fields, tuple(header))
    t = table[:, 0]
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        raise InputError(
            f"{path}: line {rows[i][0]}: {TIMESTAMP} {t[i]:g} ms does not increase (previous {t[i - 1]:g})"
        )
    t_s = t / 1000.0
    return {name: (t_s, table[:, j + 1]) for j, name in enumerate(header[1:])}


def cfclient_samples(path: str | Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """The variables of a cfclient export (a folder of block CSVs, or one CSV): name -> (t_s, values)."""
    path = Path(path)
    files = sorted(path.glob("*.csv")) if path.is_dir() else [path]
    if not files:
        raise InputError(f"{path}: no .csv files (expects a cfclient export: one CSV per log block)")
    samples: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    origin: dict[str, Path] = {}
    for file in files:
        for name, series in _csv_block(file).items():
            if name in samples:
                raise InputError(f"{file}: variable {name} is also logged in {origin[name].name}")
            samples[name] = series
            origin[name] = file
    return samples


def _is_usd_log(path: Path) -> bool:
    with path.open("rb") as f:
        head = f.read(1)
    return len(head) == 1 and head[0] == MAGIC


def raw_samples(path: Path) -> Samples:
    """The variables of a raw Crazyflie log: a cfclient export, a uSD-card log, a Firefly .mat."""
    from firefly_vlp.io.firefly_mat import mat_samples

    if path.is_dir() or path.suffix.lower() == ".csv":
        return cfclient_samples(path)
    if path.suffix.lower() == ".mat":
        return mat_samples(path)
    if path.stat().st_size == 0:
        raise InputError(f"{path}: empty file (0 bytes), not a flight")
    if _is_usd_log(path):
        return usd_samples(read_usd_log(path), str(path))
    raise InputError(
        f"{path}: not a flight (expects a Firefly .mat log, a canonical flight folder, a cfclient CSV "
        "export or a Crazyflie uSD-card log)"
    )


def read_crazyflie_log(
    path: str | Path, mapping: LogMapping | None = None, mocap: str | Path | None = None
) -> LoadedFlight:
    """A raw Crazyflie log (see the module docstring) as a FlightLog, with ``mocap`` as truth."""
    path = Path(path)
    mapping = mapping or LogMapping.firefly_deck()
    samples = raw_samples(path)
    alignment = None
    truth = truth_attitude = None
    if mocap is not None:
        alignment = align_mocap(read_mocap(mocap, mapping), samples, mapping, f"{path} with {mocap}")
        truth = (alignment.t_s, alignment.position_m)
        truth_attitude = (alignment.t_s, alignment.attitude_rad)
    name = path.stem if path.is_file() else path.name
    log = flight_from_samples(
        samples, mapping, name=name, where=str(path), truth_log=truth, truth_attitude_log=truth_attitude
    )
    used = set(mapping.variables(samples))
    if mocap is not None:
        used |= {n.split(":", 1)[-1] for n in (mapping.mocap.height_reference, mapping.mocap.marker_event)}
    unused = tuple(sorted(n for n in samples if ":" not in n and n not in used))
    return LoadedFlight(log, alignment, unused)


__all__ = ["LoadedFlight", "cfclient_samples", "raw_samples", "read_crazyflie_log"]

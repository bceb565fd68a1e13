"""Reading and writing flights and estimates.

* :func:`load_flight` — a Firefly MATLAB log (``.mat``), a canonical flight folder, a cfclient
  CSV export or a Crazyflie uSD-card log (through a :class:`LogMapping`, with an optional
  motion-capture truth: :func:`read_crazyflie_log`);
* :func:`write_flight` / :func:`read_flight` — the canonical folder (exact round trip);
* :func:`write_estimates` / :func:`read_estimates` — the estimates CSV of DESIGN.md.
"""

from __future__ import annotations

from pathlib import Path

from firefly_vlp.errors import InputError
from firefly_vlp.io.canonical import METADATA, read_flight, write_flight
from firefly_vlp.io.crazyflie_logs import LoadedFlight, read_crazyflie_log
from firefly_vlp.io.estimates import read_estimates, write_estimates
from firefly_vlp.io.firefly_mat import read_firefly_mat
from firefly_vlp.io.mapped_flight import flight_from_samples
from firefly_vlp.io.mapping import LogMapping, load_mapping
from firefly_vlp.log import FlightLog
from firefly_vlp.plausibility import check_units


def _first_cell(path: Path) -> str:
    try:
        with path.open(newline="") as f:
            return f.readline().split(",", 1)[0].strip()
    except (OSError, UnicodeDecodeError):
        return ""


def open_flight(
    path: str | Path, *, mapping: LogMapping | None = None, mocap: str | Path | None = None
) -> LoadedFlight:
    """A flight from any supported input, with the motion-capture alignment when ``mocap``."""
    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: no such file or folder")
    if not path.is_dir() and not path.is_file():
        raise InputError(f"{path}: not a regular file nor a folder (a FIFO or a device?)")
    if path.is_dir() and (path / METADATA).exists():
        if mapping is not None or mocap is not None:
            raise InputError(
                f"{path}: a canonical flight folder is already mapped; --mapping and --mocap are for raw logs"
            )
        return _checked(LoadedFlight(read_flight(path)))
    if path.is_dir() and not any(path.glob("*.csv")):
        raise InputError(f"{path}: not a flight folder (no {METADATA}, no cfclient .csv files)")
    if path.is_dir() and any(_first_cell(csv) == "t_s" for csv in path.glob("*.csv")):
        raise InputError(f"{path}: not a flight folder (no {METADATA}; its CSVs are a canonical folder's)")
    if path.suffix.lower() == ".mat" and mocap is None:
        return _checked(LoadedFlight(read_firefly_mat(path, mapping=mapping)))
    return _checked(read_crazyflie_log(path, mapping, mocap))


def _checked(loaded: LoadedFlight) -> LoadedFlight:
    """``loaded``, once its streams are plausible in their units (:mod:`firefly_vlp.plausibility`)."""
    check_units(loaded.log)
    return loaded


def load_flight(
    path: str | Path, *, mapping: LogMapping | None = None, mocap: str | Path | None = None
) -> FlightLog:
    """A flight from any supported input (see the module docstring)."""
    return open_flight(path, mapping=mapping, mocap=mocap).log


__all__ = [
    "LoadedFlight",
    "LogMapping",
    "flight_from_samples",
    "load_flight",
    "load_mapping",
    "open_flight",
    "read_crazyflie_log",
    "read_estimates",
    "read_firefly_mat",
    "read_flight",
    "write_estimates",
    "write_flight",
]

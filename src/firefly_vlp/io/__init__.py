"""Reading and writing flights and estimates.

* :func:`load_flight` — a Firefly MATLAB log (``.mat``) or a canonical flight folder;
* :func:`write_flight` / :func:`read_flight` — the canonical folder (exact round trip);
* :func:`write_estimates` / :func:`read_estimates` — the estimates CSV of DESIGN.md.
"""

from __future__ import annotations

from pathlib import Path

from firefly_vlp.errors import InputError
from firefly_vlp.io.canonical import read_flight, write_flight
from firefly_vlp.io.estimates import read_estimates, write_estimates
from firefly_vlp.io.firefly_mat import read_firefly_mat
from firefly_vlp.log import FlightLog


def load_flight(path: str | Path) -> FlightLog:
    """A flight from either form: a ``.mat`` Firefly log or a canonical flight folder."""
    path = Path(path)
    if path.is_dir():
        return read_flight(path)
    if not path.exists():
        raise InputError(f"{path}: no such file or folder")
    if not path.is_file():
        raise InputError(f"{path}: not a regular file nor a folder (a FIFO or a device?)")
    if path.suffix.lower() == ".mat":
        return read_firefly_mat(path)
    raise InputError(f"{path}: not a flight (expects a Firefly .mat log or a canonical flight folder)")


__all__ = [
    "load_flight",
    "read_estimates",
    "read_firefly_mat",
    "read_flight",
    "write_estimates",
    "write_flight",
]

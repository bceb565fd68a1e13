"""The canonical flight folder: one CSV per stream, plus ``flight.toml``.

::

    flight/
      flight.toml       format, name, take-off height, the full testbed
      power.csv         t_s, pr_tx1_w, …, pr_txL_w
      acceleration.csv  t_s, ax_mps2, ay_mps2, az_mps2      (world frame, gravity removed)
      attitude.csv      t_s, roll_rad, pitch_rad, yaw_rad
      barometer.csv     t_s, altitude_m
      truth.csv         t_s, x_m, y_m, z_m                  (optional, testbed frame)
      .firefly-output   the manifest of what was written (io.outputs: marks the folder as ours)
      gyroscope.csv     t_s, gx_radps, gy_radps, gz_radps   (optional, body frame)
      truth_attitude.csv t_s, true_roll_rad, true_pitch_rad, true_yaw_rad  (optional, e.g. mocap)

Every stream file is optional (a log without a photodiode deck has no ``power.csv``), but a
folder holds at least one.

Numbers are written as the shortest decimal that reads back to the same double (Python's
``repr``), so a FlightLog round-trips exactly and a time of 172.118 s reads ``172.118``, not
the 17-digit ``172.11799999999999``.  A folder is
written whole or not at all: into a temporary sibling, then renamed (:mod:`firefly_vlp.io.outputs`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from firefly_vlp.errors import InputError
from firefly_vlp.io.outputs import staged_folder
from firefly_vlp.io.tables import read_toml
from firefly_vlp.io.testbed_toml import testbed_from_table, testbed_to_table
from firefly_vlp.io.toml_write import dumps as toml_dumps
from firefly_vlp.log import STREAM_NAMES, FlightLog, Stream, stream_columns

FORMAT = "firefly-vlp flight 1"
#: pandas 3 parses 17-digit floats exactly by default and deprecates the option that older
#: versions need for it.
ROUND_TRIP: dict[str, Any] = (
    {} if int(pd.__version__.split(".")[0]) >= 3 else {"float_precision": "round_trip"}
)
METADATA = "flight.toml"


def write_flight(log: FlightLog, folder: str | Path, *, force: bool = False) -> Path:
    """Write ``log`` as a canonical flight folder (an existing folder only if it is empty or our
    own output, or with ``force``: the policy of :mod:`firefly_vlp.io.outputs`)."""
    with staged_folder(Path(folder), force=force) as tmp:
        meta: dict[str, Any] = {"format": FORMAT, "name": log.name, "testbed": testbed_to_table(log.testbed)}
        if log.takeoff_height_m is not None:
            meta["takeoff_height_m"] = log.takeoff_height_m
        (tmp / METADATA).write_text(toml_dumps(meta))  # arrays inline
        for name, stream in log.streams.items():
            columns = ["t_s", *stream_columns(name, log.testbed.n_leds)]
            table = pd.DataFrame(np.column_stack([stream.t_s, stream.values]), columns=columns)
            table.to_csv(tmp / f"{name}.csv", index=False)  # shortest round-trip repr
    return Path(folder)


def _read_stream(path: Path, columns: list[str]) -> Stream:
    try:
        table = pd.read_csv(path, **ROUND_TRIP)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: not a readable CSV ({str(exc).splitlines()[0]})") from None
    expected = ["t_s", *columns]
    if list(table.columns) != expected:
        raise InputError(f"{path}: columns {list(table.columns)}, expected {expected}")
    try:
        values = table.to_numpy(dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{path}: non-numeric values") from None
    return Stream(values[:, 0], values[:, 1:])


def read_flight(folder: str | Path) -> FlightLog:
    """Read a canonical flight folder written by :func:`write_flight` (or by hand)."""
    folder = Path(folder)
    meta_path = folder / METADATA
    meta = read_toml(meta_path, missing=f"{folder}: not a flight folder (no {METADATA})", format_name=FORMAT)
    unknown = sorted(set(meta) - {"format", "name", "testbed", "takeoff_height_m"})
    if unknown:
        raise InputError(f"{meta_path}: unknown key {unknown[0]!r}")
    if "testbed" not in meta:
        raise InputError(f"{meta_path}: no [testbed] table")
    testbed = testbed_from_table(meta["testbed"], f"{meta_path}: testbed")
    if not any((folder / f"{name}.csv").is_file() for name in STREAM_NAMES):
        raise InputError(f"{folder}: no stream file (expects some of {', '.join(STREAM_NAMES)} as .csv)")
    streams = {}
    for name in STREAM_NAMES:
        path = folder / f"{name}.csv"
        if not path.is_file():
            continue
        streams[name] = _read_stream(path, stream_columns(name, testbed.n_leds))
    takeoff = meta.get("takeoff_height_m")
    if takeoff is not None and (isinstance(takeoff, bool) or not isinstance(takeoff, int | float)):
        raise InputError(f"{meta_path}: takeoff_height_m must be a number")
    try:
        return FlightLog(
            name=str(meta.get("name", folder.name)),
            testbed=testbed,
            takeoff_height_m=None if takeoff is None else float(takeoff),
            **streams,
        )
    except InputError as exc:
        raise InputError(f"{folder}: {exc}") from None

"""Reader for the Firefly MATLAB table files (``logcurve_t*.mat``).

Each file holds four MATLAB ``table`` objects (read with ``mat-io``; scipy cannot decode them):

========== ================================== ======= ==========================================
table      columns                            rate    meaning
========== ================================== ======= ==========================================
``xyzrpy`` time, x, y, z, roll, pitch, yaw    20 Hz   on-board state estimate (m, deg): truth
``pr1234`` time, Pr1 … Pr4                    10 Hz   received power per LED from the FFT, µW
``axayaz`` time, ax, ay, az                   50 Hz   world-frame acceleration, gravity removed, g
``asl``    time, asl                          20 Hz   barometer altitude, m, arbitrary offset
========== ================================== ======= ==========================================

Time is the Crazyflie clock in ms.  Each column is the Crazyflie log variable it records
(:data:`MAT_VARIABLES`: ``Pr1`` is ``PD_ADC.Pr_1``, ``asl`` is ``baro.asl``, ...), and the
variables reach the FlightLog through a :class:`~firefly_vlp.io.mapping.LogMapping`, by
default the Firefly deck's: the log reaches the testbed frame as p = (1 + x, 1 + y, 0.2 + z), as
the paper's analysis maps it, so the take-off pad is at 0.2 m, and the attitude is the log's own
(``stabilizer.pitch``'s legacy sign undone; the log's yaw starts near 90°).  The paper's analysis
mapped the attitude as roll' = pitch, pitch' = −roll, yaw' = yaw − 90°, a mirror of the tilt that
the flights' own motion contradicts (:mod:`~firefly_vlp.io.mapping`).
"""

from __future__ import annotations

import contextlib
import faulthandler
import multiprocessing
import types
import warnings
from collections.abc import Iterator
from multiprocessing.connection import Connection
from pathlib import Path

import numpy as np

from firefly_vlp.errors import InputError
from firefly_vlp.io.mapped_flight import flight_from_samples
from firefly_vlp.io.mapping import STANDARD_GRAVITY_MPS2, FrameMapping, LogMapping
from firefly_vlp.log import FlightLog, drop_trailing_nan_rows
from firefly_vlp.testbed import Testbed

#: Offset of the log's position frame (origin at take-off) in the testbed frame (m): the
#: default mapping's.
LOG_ORIGIN_M = FrameMapping().origin_m
#: The Crazyflie log variable behind each table's columns after ``time``.
MAT_VARIABLES = {
    "xyzrpy": (
        "stateEstimate.x",
        "stateEstimate.y",
        "stateEstimate.z",
        "stabilizer.roll",
        "stabilizer.pitch",
        "stabilizer.yaw",
    ),
    "pr1234": ("PD_ADC.Pr_1", "PD_ADC.Pr_2", "PD_ADC.Pr_3", "PD_ADC.Pr_4"),
    "axayaz": ("stateEstimate.ax", "stateEstimate.ay", "stateEstimate.az"),
    "asl": ("baro.asl",),
}
TABLE_COLUMNS = {
    "xyzrpy": ("time", "x", "y", "z", "roll", "pitch", "yaw"),
    "pr1234": ("time", "Pr1", "Pr2", "Pr3", "Pr4"),
    "axayaz": ("time", "ax", "ay", "az"),
    "asl": ("time", "asl"),
}


def _parse_tables(path: Path) -> dict[str, np.ndarray] | str:
    """The four tables as arrays, or a one-line reason why the file is not a Firefly flight."""
    try:
        with warnings.catch_warnings():
            # mat-io sets a pandas option that pandas 3 deprecates, at import: not the user's concern.
            warnings.simplefilter("ignore", DeprecationWarning)
            warnings.simplefilter("ignore", FutureWarning)
            contents = _matio().load_from_mat(str(path))
    except Exception as exc:  # mat-io raises many types for a file that is not MATLAB
        return f"not a readable MATLAB file ({type(exc).__name__}: {exc})"
    missing = [name for name in TABLE_COLUMNS if name not in contents]
    if missing:
        return (
            f"not a Firefly flight: missing table(s) {', '.join(missing)} "
            f"(expects {', '.join(TABLE_COLUMNS)})"
        )
    tables = {}
    for name, columns in TABLE_COLUMNS.items():
        table = contents[name]
        have = tuple(str(c) for c in getattr(table, "columns", ()))
        if have != columns:
            return f"table {name} has columns {have}, expected {columns}"
        kinds = {str(c): getattr(dtype, "kind", "O") for c, dtype in getattr(table, "dtypes", {}).items()}
        odd = [c for c, kind in kinds.items() if kind in "cb"]  # complex, boolean
        if odd:
            what = "complex" if kinds[odd[0]] == "c" else "boolean"
            return f"table {name} column {odd[0]} is {what}, expected real numbers"
        try:
            tables[name] = table.to_numpy(dtype=float)
        except (TypeError, ValueError):
            return f"table {name} has non-numeric values"
    return tables


def _matio() -> types.ModuleType:
    """mat-io, the reader for MATLAB table objects, imported on first use (it pulls in pandas)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # see _parse_tables
        warnings.simplefilter("ignore", FutureWarning)
        import matio

    return matio


def _parse_in_child(conn: Connection) -> None:
    """The forked reader: parses each path it is sent and sends the result back, until None.  A
    crash of it is one error line (:class:`_Reader`), without a fault handler's stack dump."""
    faulthandler.disable()
    while (path := conn.recv()) is not None:
        conn.send(_parse_tables(path))
    conn.close()


class _Reader:
    """A forked child that parses the files it is sent, one at a time."""

    def __init__(self) -> None:
        _matio()  # imported once, here: the forked child has it loaded already
        ctx = multiprocessing.get_context("fork")
        self.conn, theirs = ctx.Pipe()
        self.child = ctx.Process(target=_parse_in_child, args=(theirs,), daemon=True)
        self.child.start()
        theirs.close()
        self.closed = False

    def parse(self, path: Path) -> dict[str, np.ndarray] | str:
        """The child's :func:`_parse_tables` of ``path``; an InputError if it crashed on it."""
        try:
            self.conn.send(path)
            return self.conn.recv()
        except (EOFError, BrokenPipeError):
            self.close()
            raise InputError(
                f"{path}: not a readable MATLAB file (the reader crashed, exit {self.child.exitcode}): "
                "damaged or truncated"
            ) from None

    def close(self, *, kill: bool = False) -> None:
        """End the child: asked to when it is idle, killed when the caller is unwinding."""
        if self.closed:
            return
        self.closed = True
        if kill:
            self.child.kill()
        else:
            with contextlib.suppress(OSError):
                self.conn.send(None)
        self.conn.close()
        self.child.join()


class _Shared:
    """:func:`reading_mat_files`' state: the blocks open and the child they share (once forked)."""

    blocks = 0
    reader: _Reader | None = None


@contextlib.contextmanager
def reading_mat_files() -> Iterator[None]:
    """Inside the block, the files are parsed by one forked child (forked at the first file, again
    after a crash), not each by a child of its own: forking the whole interpreter per file was
    most of the time it took to read the eight real flights (0.3 of 0.4 s CPU)."""
    _Shared.blocks += 1
    unwinding = True
    try:
        yield
        unwinding = False
    finally:
        _Shared.blocks -= 1
        if not _Shared.blocks and _Shared.reader is not None:
            _Shared.reader.close(kill=unwinding)
            _Shared.reader = None


def _read_tables(path: Path) -> dict[str, np.ndarray]:
    """Parse in a forked child where the platform allows: the MATLAB readers (mat-io and scipy
    alike) can crash the interpreter on a damaged file, and a crash must become an error line.
    One child per file, or one for every file of a :func:`reading_mat_files` block."""
    if "fork" not in multiprocessing.get_all_start_methods():
        result = _parse_tables(path)
    elif _Shared.blocks:
        if _Shared.reader is None or _Shared.reader.closed:
            _Shared.reader = _Reader()
        result = _Shared.reader.parse(path)
    else:
        reader = _Reader()
        try:
            result = reader.parse(path)
        finally:
            reader.close()
    if isinstance(result, str):
        raise InputError(f"{path}: {result}")
    return result


def mat_samples(path: str | Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """The file's columns as Crazyflie log variables: name -> (t_s, values) (see MAT_VARIABLES)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: {'not a regular file' if path.exists() else 'no such file'}")
    tables = _read_tables(path)
    samples: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for name, variables in MAT_VARIABLES.items():
        table = tables[name]
        stream = drop_trailing_nan_rows(table[:, 0] / 1000.0, table[:, 1:], f"{path.name}:{name}")
        for j, variable in enumerate(variables):
            samples[variable] = (stream.t_s, stream.values[:, j])
    return samples


def read_firefly_mat(
    path: str | Path, testbed: Testbed | None = None, mapping: LogMapping | None = None
) -> FlightLog:
    """Read one Firefly flight log into a :class:`FlightLog` in the testbed frame, SI units,
    through ``mapping`` (default: the Firefly deck's, the paper's own frame)."""
    path = Path(path)
    mapping = mapping or LogMapping.firefly_deck()
    samples = mat_samples(path)
    return flight_from_samples(
        samples, mapping, name=path.stem, where=str(path), testbed=testbed or Testbed.firefly_logs()
    )


__all__ = ["LOG_ORIGIN_M", "STANDARD_GRAVITY_MPS2", "read_firefly_mat"]

"""The estimates CSV of a live run, written as the fixes come: one row per power epoch, flushed."""

from __future__ import annotations

import contextlib
import math
import os
from pathlib import Path
from typing import IO

import numpy as np

from firefly_vlp.errors import InputError
from firefly_vlp.io.estimates import COLUMNS
from firefly_vlp.io.outputs import check_output
from firefly_vlp.localize import EpochEstimate
from firefly_vlp.localize.base import STD_COLUMNS


class EstimatesWriter:
    """The estimates CSV (DESIGN.md columns, and ``sx_m,sy_m,sz_m`` for a method that gives
    standard deviations, as ``locate`` writes them) written row by row, each row flushed.

    The header goes with the first row (the first fix says whether there are deviations), or
    alone when the file is closed without any."""

    def __init__(self, path: Path, *, force: bool = False) -> None:
        check_output(path, "file", force=force)  # the output policy (io/outputs.py)
        if force and os.path.lexists(path):
            # Replaced, not written through: a link goes (never its target), and a file's other
            # hard links keep their contents.
            with contextlib.suppress(FileNotFoundError):
                os.unlink(path)
        try:
            self._file: IO[str] = open(path, "x", newline="")  # noqa: SIM115
        except FileExistsError:
            raise InputError(f"{path}: already exists; not overwriting it (--force to replace)") from None
        except OSError as exc:
            raise InputError(f"{path}: cannot write there ({exc.strerror})") from None
        self._with_std: bool | None = None

    def write(self, fix: EpochEstimate) -> None:
        if self._with_std is None:
            self._header(fix.sigma_m is not None)
        row = [
            _number(fix.t_s),
            *map(_number, fix.position_m.tolist()),
            fix.status,
            str(fix.n_leds),
            str(fix.evals),
        ]
        if self._with_std:
            std = fix.sigma_m if fix.sigma_m is not None else np.full(3, np.nan)
            row += [_number(v) for v in std.tolist()]
        self._file.write(",".join(row) + "\n")
        self._file.flush()

    def close(self) -> None:
        if self._with_std is None:
            self._header(False)
        self._file.close()

    def _header(self, with_std: bool) -> None:
        self._with_std = with_std
        self._file.write(",".join([*COLUMNS, *(STD_COLUMNS if with_std else ())]) + "\n")
        self._file.flush()


def _number(value: float) -> str:
    """The shortest decimal that reads back to the same double (as io.estimates writes it)."""
    return repr(float(value)) if math.isfinite(value) else "nan"

"""The MATLAB reader's child: one per file, or one shared by every file of a reading_mat_files
block, and a crash of it is an error line naming the file either way."""

from __future__ import annotations

import io
import multiprocessing
from pathlib import Path

import numpy as np
import pytest
import scipy.io

from firefly_vlp.errors import InputError
from firefly_vlp.io.firefly_mat import _read_tables, _Shared, reading_mat_files

pytestmark = pytest.mark.skipif(
    "fork" not in multiprocessing.get_all_start_methods(), reason="the reader forks only where it can"
)


def _mat_files(tmp_path: Path) -> tuple[Path, Path]:
    """A MATLAB file that is not a Firefly flight (the reader says so), and one that crashes the
    reader (a damaged variable header, found by fuzzing: test_io's)."""
    buf = io.BytesIO()
    scipy.io.savemat(buf, {"xyzrpy": np.ones((3, 7))})
    data = buf.getvalue()
    plain, damaged = tmp_path / "plain.mat", tmp_path / "damaged.mat"
    plain.write_bytes(data)
    damaged.write_bytes(data[:0xB5] + b"G8" + data[0xC5:])
    return plain, damaged


def test_one_child_reads_every_file_of_a_block_and_a_crash_names_its_file(tmp_path: Path) -> None:
    plain, damaged = _mat_files(tmp_path)
    children = []
    with reading_mat_files():
        for path in (plain, plain, damaged, plain):
            with pytest.raises(InputError) as caught:
                _read_tables(path)
            assert _Shared.reader is not None
            children.append(_Shared.reader.child)
            assert str(caught.value).startswith(f"{path}: ")
            crashed = "the reader crashed" in str(caught.value)
            assert crashed == (path == damaged), caught.value
            assert crashed or "not a Firefly flight: missing table(s)" in str(caught.value)
    # The first three files went to one child; the crash ended it, the last file forked another.
    assert children[0] is children[1] is children[2] and children[3] is not children[2]
    assert children[2].exitcode != 0 and children[3].exitcode == 0  # asked to stop, and stopped
    assert _Shared.reader is None and _Shared.blocks == 0


def test_outside_a_block_each_file_has_its_own_child(tmp_path: Path) -> None:
    plain, damaged = _mat_files(tmp_path)
    for path, reason in ((damaged, "the reader crashed"), (plain, "not a Firefly flight")):
        with pytest.raises(InputError, match=reason):
            _read_tables(path)
    assert _Shared.reader is None

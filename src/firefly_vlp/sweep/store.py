"""A sweep's folder: our own output under the one output policy (:mod:`firefly_vlp.io.outputs`),
resumable, with each finished point stored in it as one file.

The folder is made whole before any point runs, by :func:`~firefly_vlp.io.outputs.staged_folder`
(so the policy decides where: never an input, the current folder, a file, nor a user's folder or
a link without ``--force``), holding the sweep's marker :data:`MANIFEST` and ``points/``.  Its
manifest lists, as patterns, what the sweep adds as it runs (:data:`GROWS`: the points, the
results, our temporaries), so that a folder the sweep has grown stays ours: running the command
again resumes it, without ``--force``.  A file the user adds to it makes it theirs (refused
without ``--force``, which replaces it by a new sweep's folder).

Each point is written whole (:func:`~firefly_vlp.io.outputs.write_file`) to
``points/<id>.json`` as it finishes; a point is keyed by what it is (its parameters, repeat and
seed), so any sweep's folder may be resumed by any sweep: the points it shares are skipped.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from firefly_vlp.io.outputs import check_output, is_our_output, staged_folder, write_file
from firefly_vlp.sweep.point import finished
from firefly_vlp.sweep.spec import Point, SweepSpec

POINTS_DIR = "points"
#: The marker of a sweep's folder (its name and writer), beside the policy's manifest.
MANIFEST = ".firefly-sweep.json"
#: What a sweep adds to its folder as it runs (manifest patterns, see io.outputs): the points,
#: the results (sweep.results) and the temporaries of their writes, which a process killed
#: outright (SIGKILL) may leave behind.
GROWS = (
    f"{POINTS_DIR}/*.json",
    f"{POINTS_DIR}/.*.tmp-*",
    "results.parquet",
    "results.csv",
    "summary.md",
    "index.html",
    ".*.tmp-*",
    "figures",
    "figures/*.png",
    "figures/*.svg",
    "figures/.*.tmp-*",
)


def is_sweep_folder(folder: str | Path) -> bool:
    """Whether ``folder`` is a sweep's own folder (ours, with the sweep's marker), to resume."""
    folder = Path(folder)
    marker = folder / MANIFEST
    return is_our_output(folder) and marker.is_file() and not marker.is_symlink()


def open_sweep_folder(
    folder: str | os.PathLike[str],
    spec: SweepSpec,
    *,
    force: bool = False,
    inputs: Iterable[str | os.PathLike[str] | None] = (),
) -> Path:
    """``folder`` ready for the sweep's points (module docstring): a sweep's own folder as it is
    (resumed), else a new one made whole where the output policy allows (an InputError names
    why not).  ``inputs``: the files the sweep reads (never an output)."""
    target = check_output(folder, "folder", inputs=inputs, force=force)
    if is_sweep_folder(target):
        return target
    with staged_folder(target, force=force, inputs=inputs, grows=GROWS) as tmp:
        (tmp / POINTS_DIR).mkdir()
        text = json.dumps({"written_by": "firefly-vlp sweep", "name": spec.name}, indent=2) + "\n"
        (tmp / MANIFEST).write_text(text, encoding="utf-8")
    return target


def _point_path(folder: Path, point: Point) -> Path:
    return Path(folder) / POINTS_DIR / f"{point.point_id}.json"


def store_record(folder: str | Path, point: Point, record: dict[str, Any]) -> None:
    """Write a point's record whole into the sweep's folder (replacing a failed attempt's)."""
    write_file(_point_path(Path(folder), point), json.dumps(record, allow_nan=True) + "\n", force=True)


def stored_record(folder: str | Path, point: Point) -> dict[str, Any] | None:
    """The point's stored record, or None if it has not finished (or its file is unreadable)."""
    path = _point_path(Path(folder), point)
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return record if isinstance(record, dict) and isinstance(record.get("rows"), list) else None


def pending_points(spec: SweepSpec, folder: str | Path) -> list[Point]:
    """The points of ``spec`` not stored as finished in ``folder`` (failed ones run again)."""
    return [p for p in spec.all_points() if not finished(stored_record(Path(folder), p))]


__all__ = [
    "GROWS",
    "MANIFEST",
    "POINTS_DIR",
    "is_sweep_folder",
    "open_sweep_folder",
    "pending_points",
    "store_record",
    "stored_record",
]

"""A receiver chain's measurements (:mod:`~firefly_vlp.receiver.characterise`) remembered on disk,
so that a scenario deriving its noise from its receiver (``Scenario.paper()``: the floor, the
crosstalk and the ceilings, 513 runs of the chain, 0.7-1.3 s) measures it once per install, not
once per process.

An entry is keyed by what the measurement reads: its name, the chain's parameters, the
receiver's view of the testbed and the measurement's own arguments (their ``repr``, complete
and exact for these frozen dataclasses of floats), and is kept only for the sources it was made
from (a hash of the package's ``.py`` files) and the same numpy, numba and machine: a cached
value is the value the code would compute, to the bit (floats are written as ``repr``, which
reads back exactly).

The file is our own: :data:`FILE` in the folder that holds the package's compiled kernels
(:func:`~firefly_vlp.localize.compiled.cache.cache_folder`), written whole (a temporary file
renamed over it) and never where that folder cannot be written; a file that cannot be read or
parsed is a miss, never an error.  At most :data:`MAX_ENTRIES` entries are kept.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.util
import json
import os
import platform
import sys
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

T = TypeVar("T")

#: The file's name in the cache folder.
FILE = "firefly-receiver-measurements.json"
#: Entries kept (the newest); a user with more receivers than this measures some again.
MAX_ENTRIES = 64

_SOURCES: list[str] = []


def _sources() -> str:
    """What a cached value was computed with: the package's sources, numpy, numba, Python, the
    machine (its architecture, the CPU features numpy picks its kernels by, the C library: a
    cache folder shared between hosts keeps each host's values apart)."""
    if not _SOURCES:
        try:
            from numpy._core._multiarray_umath import __cpu_features__ as features
        except ImportError:  # another numpy's layout: its version and the machine's name only
            features = {}
        cpu = ",".join(sorted(name for name, on in features.items() if on))
        machine = f"{platform.machine()} {cpu} {platform.libc_ver()} {sys.version}"
        digest = hashlib.sha256(f"{np.__version__} {machine}".encode())
        spec = importlib.util.find_spec("numba")  # numba's version, without importing it
        if spec is not None and spec.origin is not None:
            version = Path(spec.origin).with_name("_version.py")
            digest.update(version.read_bytes() if version.is_file() else spec.origin.encode())
        from firefly_vlp.localize.compiled.cache import _PACKAGE, sources_digest

        digest.update(sources_digest(sorted(_PACKAGE.rglob("*.py")), _PACKAGE).encode())
        _SOURCES.append(digest.hexdigest())
    return _SOURCES[0]


#: Set within :func:`afresh`: every measurement made, none read or written.
_AFRESH: list[bool] = []


@contextlib.contextmanager
def afresh() -> Iterator[None]:
    """Within the block, measure as on a first run: the file neither read nor written (the
    warm-up's recording of a first run's kernel calls, :mod:`firefly_vlp.cli.warmup_kernels`)."""
    _AFRESH.append(True)
    try:
        yield
    finally:
        _AFRESH.pop()


def _path() -> Path | None:
    from firefly_vlp.localize.compiled.cache import cache_folder

    folder = None if _AFRESH else cache_folder()
    return None if folder is None else folder / FILE


def _read(path: Path) -> dict[str, Any]:
    try:
        stored = json.loads(path.read_text(encoding="ascii"))
    except (OSError, ValueError):
        return {}
    if not isinstance(stored, dict) or stored.get("sources") != _sources():
        return {}
    entries = stored.get("entries")
    return entries if isinstance(entries, dict) else {}


def remembered(name: str, key: tuple[Any, ...], measure: Callable[[], T], decode: Callable[[Any], T]) -> T:
    """The measurement ``name`` of ``key`` (its inputs): from the file if it is there, else
    ``measure()``, stored (as JSON; ``decode`` turns the JSON back into its value)."""
    path = _path()
    entry = hashlib.sha256(repr((name, *key)).encode()).hexdigest()
    if path is None:
        return measure()
    entries = _read(path)
    if entry in entries:
        try:
            return decode(entries[entry])
        except (TypeError, ValueError):
            pass  # not what this version stores: measured again and replaced
    value = measure()
    entries.pop(entry, None)
    entries[entry] = value
    kept = dict(list(entries.items())[-MAX_ENTRIES:])
    tmp: Path | None = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        handle, name = tempfile.mkstemp(prefix=f"{path.name}.", suffix=".tmp", dir=path.parent)
        tmp = Path(name)  # a name of its own for each writer (processes and threads alike)
        with os.fdopen(handle, "w", encoding="ascii") as out:
            out.write(json.dumps({"sources": _sources(), "entries": kept}))
        os.replace(tmp, path)
    except OSError:  # a cache not written only means measuring again next time
        pass
    finally:  # however it ends (an error, an interrupt): no temporary file left behind
        if tmp is not None:
            tmp.unlink(missing_ok=True)
    return value


__all__ = ["FILE", "MAX_ENTRIES", "afresh", "remembered"]

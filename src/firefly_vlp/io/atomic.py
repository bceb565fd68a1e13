"""Writing files and folders whole or not at all: the names older writers use.

The policy itself (what may be written where, temporaries, signals, permissions) is
:mod:`firefly_vlp.io.outputs`; these are thin wrappers kept for the writers that call them.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from firefly_vlp.io import outputs


def write_texts_atomic(texts: dict[Path, str], *, force: bool = False) -> list[Path]:
    """Write several files as a set: every target checked first, then each written whole."""
    for path in texts:
        outputs.check_output(path, "file", force=force)
    return [outputs.write_file(path, text, force=force) for path, text in texts.items()]


def write_text_atomic(path: Path, text: str, *, force: bool = False) -> Path:
    """Write ``text`` to ``path`` whole or not at all (see :func:`outputs.write_file`)."""
    return outputs.write_file(path, text, force=force)


@contextmanager
def staged_folder(folder: Path, *, replace: bool = False) -> Iterator[Path]:
    """:func:`outputs.staged_folder`; ``replace`` is its ``force``."""
    with outputs.staged_folder(folder, force=replace) as tmp:
        yield tmp

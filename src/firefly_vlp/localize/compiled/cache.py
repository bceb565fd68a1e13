"""Numba's on-disk cache kept true to the source.

numba checks a cached kernel against the file that defines it only, yet a kernel inlines the
compiled functions it calls from other files (the channel's equations, :func:`.model.led_power`):
after an edit of :mod:`~firefly_vlp.channel` alone, a kernel of :mod:`.solve` would load machine
code built from the old equations.  So the sources of every compiled function are hashed
together, and a cache written from other sources is removed before any kernel loads.
"""

from __future__ import annotations

import hashlib
import os
import re
from pathlib import Path

_PACKAGE = Path(__file__).resolve().parents[2]  # src/firefly_vlp

#: The modules whose functions are compiled by name elsewhere (``jit(channel.lambertian_w)``,
#: ``jit(inputs.debias_step)``); every other compiled function lives in a module that uses the
#: compiler (the word ``jit``; "jitter" is not it).
COMPILED_FROM = ("channel.py", "testbed.py", "localize/inputs.py", "localize/base.py")

_USES_THE_COMPILER = re.compile(r"\bjit\b")


def kernel_sources(package: Path = _PACKAGE) -> list[Path]:
    """The package's files that hold compiled functions, sorted."""
    found = {package / name for name in COMPILED_FROM if (package / name).exists()}
    for path in package.rglob("*.py"):
        if _USES_THE_COMPILER.search(path.read_text(encoding="utf-8")):
            found.add(path)
    return sorted(found)


def sources_digest(sources: list[Path], package: Path = _PACKAGE) -> str:
    """One hash of the files' paths (relative to ``package``) and contents."""
    digest = hashlib.sha256()
    for path in sources:
        digest.update(str(path.relative_to(package)).encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


def purge_stale_kernels(package: Path = _PACKAGE) -> bool:
    """Remove ``package``'s cached kernels (``__pycache__/*.nbi``, ``*.nbc`` beside each source)
    when they were written from other sources than today's; True when it removed them.  A cache
    that cannot be written (a read-only install) is left to numba: an install's files are
    replaced whole, never edited in place."""
    sources = kernel_sources(package)
    digest = sources_digest(sources, package)
    stamp = package / "__pycache__" / "kernel-sources.sha256"
    try:
        if stamp.read_text(encoding="ascii") == digest:
            return False
    except OSError:
        pass
    try:
        for source in sources:
            for cached in (source.parent / "__pycache__").glob(f"{source.stem}.*.nb[ic]"):
                cached.unlink(missing_ok=True)
        stamp.parent.mkdir(exist_ok=True)
        tmp = stamp.with_name(f"{stamp.name}.{os.getpid()}.tmp")
        tmp.write_text(digest, encoding="ascii")
        os.replace(tmp, stamp)
    except OSError:
        return False
    return True

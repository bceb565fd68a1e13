"""Numba's on-disk cache kept true to the source.

numba checks a cached kernel against the file that defines it only, yet a kernel inlines the
compiled functions it calls from other files (the channel's equations, :func:`.model.led_power`):
after an edit of :mod:`~firefly_vlp.channel` alone, a kernel of :mod:`.solve` would load machine
code built from the old equations.  So each file of compiled functions is checked against the
files of compiled functions it imports, directly or through other modules (its top-level
``import`` statements: a compiled function sees its module's globals only, so whatever it calls
was imported there): a cache written from other sources of these is removed before any kernel
loads, and the caches of the files that import none of the edited ones are kept.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
from pathlib import Path

_PACKAGE = Path(__file__).resolve().parents[2]  # src/firefly_vlp

#: The modules whose functions are compiled by name elsewhere (``jit(channel.lambertian_w)``,
#: ``jit(inputs.debias_step)``, ``jit(base.counts)``) or inside other modules' kernels
#: (:mod:`.pcg64`'s intrinsics); every other compiled function lives in a module that uses the
#: compiler (the word ``jit`` or ``jitable``; "jitter" is not it).
COMPILED_FROM = (
    "channel.py",
    "testbed.py",
    "localize/inputs.py",
    "localize/base.py",
    "localize/compiled/pcg64.py",
    "localize/fusion/bounds.py",
)

_USES_THE_COMPILER = re.compile(r"\bjit(?:able)?\b")


def kernel_sources(package: Path = _PACKAGE, texts: dict[Path, str] | None = None) -> list[Path]:
    """The package's files that hold compiled functions, sorted (``texts``: filled with every
    file's text, read once)."""
    texts = {} if texts is None else texts
    found = {package / name for name in COMPILED_FROM if (package / name).exists()}
    for path in package.rglob("*.py"):
        texts[path] = path.read_text(encoding="utf-8")
        if _USES_THE_COMPILER.search(texts[path]):
            found.add(path)
    return sorted(found)


_TOP_LEVEL_IMPORT = re.compile(
    r"^(?:from\s+(\.*[\w.]*)\s+import\s+(\([^)]*\)|[^\n]*)|import\s+([^\n]*))", re.M
)


def _module_files(package: Path, dotted: str) -> list[Path]:
    """The package's file of module ``dotted`` (``firefly_vlp.a.b``), as a module or a package."""
    parts = dotted.split(".")
    if parts[0] != package.name:
        return []
    rel = Path(*parts[1:]) if parts[1:] else None
    candidates = (
        (package / "__init__.py",)
        if rel is None
        else (package / rel.with_suffix(".py"), package / rel / "__init__.py")
    )
    return [path for path in candidates if path.is_file()]


def imported_modules(path: Path, package: Path = _PACKAGE, text: str | None = None) -> set[Path]:
    """The package's files that the file ``path`` (its ``text``) imports at its top level
    (``import a.b``, ``from a.b import c``, where c may itself be a module; relative imports too)."""
    found: set[Path] = set()
    text = path.read_text(encoding="utf-8") if text is None else text
    for match in _TOP_LEVEL_IMPORT.finditer(text):
        origin, names, plain = match.groups()
        if plain is not None:
            for name in plain.split(","):
                found.update(_module_files(package, name.split(" as ")[0].strip()))
            continue
        dots = len(origin) - len(origin.lstrip("."))
        if dots:  # relative: from the file's own package, one level up per extra dot
            base = path.relative_to(package).parent.parts[
                : len(path.relative_to(package).parent.parts) - (dots - 1)
            ]
            origin = ".".join((package.name, *base, *filter(None, [origin.lstrip(".")])))
        found.update(_module_files(package, origin))
        for name in names.strip("()").replace("\n", " ").split(","):
            name = name.split("#")[0].split(" as ")[0].strip()
            if name:
                found.update(_module_files(package, f"{origin}.{name}"))
    found.discard(path)
    return found


def kernel_dependencies(package: Path = _PACKAGE) -> dict[Path, list[Path]]:
    """For each file of compiled functions, itself and the files of compiled functions it
    imports, directly or through any of the package's modules (sorted)."""
    texts: dict[Path, str] = {}
    sources = kernel_sources(package, texts)
    kernels = set(sources)
    imports: dict[Path, set[Path]] = {}
    dependencies = {}
    for source in sources:
        seen, todo = {source}, [source]
        while todo:
            path = todo.pop()
            if path not in imports:
                imports[path] = imported_modules(path, package, texts.get(path))
            for module in imports[path] - seen:
                seen.add(module)
                todo.append(module)
        dependencies[source] = sorted(seen & kernels)
    return dependencies


def sources_digest(sources: list[Path], package: Path = _PACKAGE) -> str:
    """One hash of the files' paths (relative to ``package``) and contents."""
    digest = hashlib.sha256()
    for path in sources:
        digest.update(str(path.relative_to(package)).encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


def _stamp_file(package: Path) -> Path:
    """Where the digests the cache was last checked against are kept: beside the cache it
    checks (``package``'s ``__pycache__``, or ``NUMBA_CACHE_DIR``, one stamp per package there)."""
    chosen = os.environ.get("NUMBA_CACHE_DIR", "")
    if not chosen:
        return package / "__pycache__" / "kernel-sources.json"
    tree = hashlib.sha1(str(package).encode()).hexdigest()[:16]
    return Path(chosen) / f"kernel-sources-{tree}.json"


def _cached_files(source: Path) -> list[Path]:
    """numba's cache files of the functions of ``source`` (``*.nbi``, ``*.nbc``): in the
    ``__pycache__`` beside it, or with ``NUMBA_CACHE_DIR`` in numba's folder for its directory
    there (named by numba's own rule)."""
    chosen = os.environ.get("NUMBA_CACHE_DIR", "")
    if chosen:
        from numba.core.caching import _CacheLocator  # numba's naming of its folders there

        folder = Path(chosen) / _CacheLocator.get_suitable_cache_subpath(str(source))
    else:
        folder = source.parent / "__pycache__"
    return list(folder.glob(f"{source.stem}.*.nb[ic]"))


def purge_stale_kernels(package: Path = _PACKAGE) -> bool:
    """Remove the cached kernels (``*.nbi``, ``*.nbc``: beside each source, or under
    ``NUMBA_CACHE_DIR``) of each of ``package``'s files of compiled functions that was cached
    from other sources of itself or of the files of compiled functions it imports
    (:func:`kernel_dependencies`) than today's; True when it removed any.  Each cache folder
    keeps its own record of the sources it was checked against.  A cache that cannot be written
    (a read-only install) is left to numba: an install's files are replaced whole, never edited
    in place."""
    digests = {
        str(source.relative_to(package)): sources_digest(depends, package)
        for source, depends in kernel_dependencies(package).items()
    }
    _CHECKED[package] = digests
    stamp = _stamp_file(package)
    try:
        stamped = json.loads(stamp.read_text(encoding="ascii"))
    except (OSError, ValueError):
        stamped = {}  # none yet: whatever is cached came from unknown sources
    if stamped == digests:
        return False
    stale = [name for name, digest in digests.items() if stamped.get(name) != digest]
    tmp = stamp.with_name(f"{stamp.name}.{os.getpid()}.tmp")
    try:
        for name in stale:
            for cached in _cached_files(package / name):
                cached.unlink(missing_ok=True)
        stamp.parent.mkdir(parents=True, exist_ok=True)
        tmp.write_text(json.dumps(digests, indent=0, sort_keys=True), encoding="ascii")
        os.replace(tmp, stamp)
    except OSError:
        return False
    finally:  # however it ends: no temporary file left beside the record
        tmp.unlink(missing_ok=True)
    return bool(stale)


#: Per package, the digests (file: hash of it and its kernel dependencies) its last
#: :func:`purge_stale_kernels` in this process checked the cache against.
_CHECKED: dict[Path, dict[str, str]] = {}


def checked_sources(package: Path = _PACKAGE) -> dict[str, str]:
    """:func:`purge_stale_kernels` once per process (before any kernel loads); the digests of
    ``package``'s files of compiled functions that it checked (name relative to ``package``:
    hash of its sources and its kernel dependencies')."""
    if package not in _CHECKED:
        purge_stale_kernels(package)
    return _CHECKED[package]


def cache_folder(package: Path = _PACKAGE) -> Path | None:
    """Where numba caches ``package``'s kernels (``NUMBA_CACHE_DIR``, else the ``__pycache__``
    beside each source: the package's own), or None where it cannot be written (numba then
    falls back to a per-user folder this module does not track)."""
    chosen = os.environ.get("NUMBA_CACHE_DIR", "")
    folder = Path(chosen) if chosen else package / "__pycache__"
    probe = folder if folder.is_dir() else package
    return folder if os.access(probe, os.W_OK) else None


def cached_indexes(package: Path = _PACKAGE) -> int:
    """How many of numba's cache index files (one per compiled function: ``*.nbi``) the cache
    holds for ``package``'s files of compiled functions."""
    stems = {Path(name).stem for name in checked_sources(package)}
    chosen = os.environ.get("NUMBA_CACHE_DIR", "")
    if chosen:
        found = Path(chosen).rglob("*.nbi")
    else:
        folders = {(package / name).parent / "__pycache__" for name in checked_sources(package)}
        found = (path for folder in folders for path in folder.glob("*.nbi"))
    return sum(1 for path in found if path.name.split(".", 1)[0] in stems)

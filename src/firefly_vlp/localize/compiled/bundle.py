"""The prebuilt kernels: numba's machine code for every recorded kernel, built for a portable CPU
target and shipped as package data (:data:`BUNDLE`), so that a fresh install's first run loads
its kernels instead of compiling them (about 30 s of one core's CPU otherwise).

Each kernel (made by :mod:`.model`'s decorator) looks a new signature up in numba's on-disk
cache first, as before; where that misses, :class:`BundledCache` takes the kernel's compiled
library from the bundle, where the bundle holds it and this host can run it:

- the bundle was built with this install's numba, llvmlite, Python (implementation, version,
  ABI) and numpy (major.minor), for this process's target triple, and with numba's code
  settings of this process (optimisation level, bounds checks, debug info, fastmath, AVX);
- the CPU the bundle was built for asks only for features this host's CPU has (llvmlite's host
  features; AVX not turned off in numba), and numba is not told another CPU
  (``NUMBA_CPU_NAME``/``NUMBA_CPU_FEATURES``);
- the kernel's file and the files of compiled functions it imports hash as when the bundle was
  built (:func:`.cache.checked_sources`, the digests the on-disk cache is checked against) and
  its function's byte code and closure hash as numba's own cache key has them.

Otherwise the kernel compiles as it always did (and numba caches it on disk): a bundle that
does not match this install or CPU is ignored whole, a kernel built from other sources is
compiled (the bundle's others, from today's sources, still load), and a bundle or a member
that cannot be read is the same as none.
Code from the bundle is not written to numba's cache, which keeps code compiled on this host.
``FIREFLY_KERNEL_BUNDLE=0`` (``no``, ``off``, ``false``) turns the bundle off; a path in it
loads that file instead of the package's (for tests).  :func:`refusal` says why a bundle is
not used.

The bundle is rebuilt by ``python -m firefly_vlp.localize.compiled.build_bundle`` after any
kernel change (a kernel, a signature, a compiled function's source, the list of recorded kernels
``cli/warmup_kernels.json``) and after an upgrade of numba, llvmlite, numpy or Python;
``tests/localize/test_kernel_bundle.py`` fails when it is not current.  A stale bundle costs
only the first run's speed: its kernels are refused and compiled.
"""

from __future__ import annotations

import functools
import inspect
import json
import os
import pickle
import sys
import zipfile
from pathlib import Path
from typing import Any

import llvmlite
import llvmlite.binding as ll
import numba
import numpy as np
from numba.core import config, sigutils
from numba.core.caching import FunctionCache

from firefly_vlp.localize.compiled.cache import _PACKAGE, checked_sources

#: The bundle shipped with the package.
BUNDLE = Path(__file__).with_name("kernels.zip")
#: The bundle's member that describes it (JSON); each kernel is a member of its own.
MANIFEST = "manifest.json"
#: The layout of the manifest and members this module reads.
FORMAT = 1
#: The variable that turns the bundle off (or names another file).
ENVIRONMENT = "FIREFLY_KERNEL_BUNDLE"
_OFF = ("0", "no", "off", "false")
#: numba's settings that change the code it makes (and that its own cache does not key on).
_SETTINGS = ("OPT", "BOUNDSCHECK", "DEBUGINFO_DEFAULT", "FASTMATH", "ENABLE_AVX", "USING_SVML")


def built_with() -> dict[str, Any]:
    """What a bundle built in this process is built with (but its CPU target), and what a bundle
    must have been built with to load here."""
    return {
        "numba": numba.__version__,
        "llvmlite": llvmlite.__version__,
        "python": f"{sys.implementation.name}-{sys.version_info[0]}.{sys.version_info[1]}{sys.abiflags}",
        "numpy": ".".join(np.__version__.split(".")[:2]),
        "triple": ll.get_process_triple(),
        "numba_settings": {name: str(getattr(config, name, None)) for name in _SETTINGS},
    }


def kernel_file(py_func: Any) -> str:
    """The file of a kernel's function, relative to the package (as :func:`.cache.checked_sources`
    names it), or its absolute path where it is not the package's."""
    path = Path(inspect.getfile(py_func)).resolve()
    try:
        return str(path.relative_to(_PACKAGE))
    except ValueError:
        return str(path)


def chosen_file() -> Path | None:
    """The bundle this process loads from, or None where :data:`ENVIRONMENT` turns it off."""
    chosen = os.environ.get(ENVIRONMENT, "").strip()
    if chosen.lower() in _OFF:
        return None
    return Path(chosen) if chosen else BUNDLE


@functools.cache
def read_manifest(path: Path) -> dict[str, Any] | None:
    try:
        with zipfile.ZipFile(path) as bundle:
            manifest = json.loads(bundle.read(MANIFEST).decode("utf-8"))
    except (OSError, ValueError, KeyError, zipfile.BadZipFile):
        return None
    return manifest if isinstance(manifest, dict) else None


def missing_features(features: str) -> list[str]:
    """The CPU features a target string (``+avx2,+fma,...``) asks for that this host lacks."""
    try:
        host = ll.get_host_cpu_features()
    except RuntimeError:  # LLVM cannot tell: assume nothing
        host = {}
    wanted = [name[1:] for name in features.split(",") if name.startswith("+")]
    missing = [name for name in wanted if not host.get(name, False)]
    if not getattr(config, "ENABLE_AVX", True):  # numba told not to use AVX on this host
        missing += [name for name in wanted if name.startswith("avx") and name not in missing]
    return missing


def refusal_of(manifest: dict[str, Any] | None) -> str | None:
    """Why a bundle's manifest cannot serve this process (None: it can)."""
    if manifest is None:
        return "no bundle (or it cannot be read)"
    if manifest.get("format") != FORMAT:
        return f"bundle format {manifest.get('format')!r}, not {FORMAT}"
    here = built_with()
    there = manifest.get("built_with", {})
    for key, value in here.items():
        if there.get(key) != value:
            return f"built with {key} {there.get(key)!r}, this process has {value!r}"
    if getattr(config, "CPU_NAME", None) is not None or getattr(config, "CPU_FEATURES", None) is not None:
        return "numba is told which CPU to compile for (NUMBA_CPU_NAME / NUMBA_CPU_FEATURES)"
    target = manifest.get("target", {})
    missing = missing_features(str(target.get("features", "")))
    if missing:
        return f"this CPU lacks {', '.join(missing)} (the bundle's target {target.get('name')!r})"
    return None


@functools.cache
def _served(path: Path) -> dict[tuple[str, tuple[str, ...]], dict[str, Any]]:
    """The bundle's kernels (function name, argument types) whose sources are today's, where the
    bundle can serve this process; empty otherwise."""
    manifest = read_manifest(path)
    if refusal_of(manifest) is not None:
        return {}
    assert manifest is not None
    digests = checked_sources()
    built = manifest.get("sources", {})
    return {
        (entry["function"], tuple(entry["args"])): entry
        for entry in manifest.get("kernels", [])
        if digests.get(entry["file"]) is not None and built.get(entry["file"]) == digests[entry["file"]]
    }


def refusal() -> str | None:
    """Why this process does not load kernels from the bundle (None: it does, for those whose
    sources are today's)."""
    path = chosen_file()
    if path is None:
        return f"turned off ({ENVIRONMENT})"
    return refusal_of(read_manifest(path))


def serves(function: str, args: tuple[str, ...]) -> bool:
    """The bundle holds this kernel (``module.qualname``) for these argument types (numba's
    ``repr``), from today's sources, and this process can load it."""
    path = chosen_file()
    return path is not None and (function, tuple(args)) in _served(path)


class BundledCache(FunctionCache):
    """numba's on-disk cache of a kernel, then the bundle where the disk cache misses."""

    def load_overload(self, sig: Any, target_context: Any) -> Any:
        found = super().load_overload(sig, target_context)
        if found is None and self._enabled:
            found = self._from_bundle(sig, target_context)
        return found

    def _from_bundle(self, sig: Any, target_context: Any) -> Any:
        path = chosen_file()
        if path is None:
            return None
        py_func = self._py_func
        function = f"{py_func.__module__}.{py_func.__qualname__}"
        args = tuple(repr(arg) for arg in sigutils.normalize_signature(sig)[0])
        entry = _served(path).get((function, args))
        if entry is None or entry.get("file") != kernel_file(py_func):
            return None
        try:
            if list(self._index_key(sig, target_context.codegen())[2]) != entry["code"]:
                return None  # another function of that name (or another closure)
            with zipfile.ZipFile(path) as bundle:
                payload = pickle.loads(bundle.read(entry["member"]))  # our own package's data
            return self._impl.rebuild(target_context, payload)
        except Exception:  # unreadable: compile it, as without a bundle
            return None


def serve(dispatcher: Any) -> Any:
    """A kernel's dispatcher (``cache=True``) with :class:`BundledCache` as its cache; a plain
    function (numba's ``NUMBA_DISABLE_JIT=1``: nothing is compiled) as it is."""
    if hasattr(dispatcher, "py_func"):
        dispatcher._cache = BundledCache(dispatcher.py_func)
    return dispatcher

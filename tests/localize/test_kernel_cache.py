"""numba's cache is kept true to the source: a cache written from other sources of any compiled
function's file is removed before a kernel loads (numba itself checks one file only)."""

from __future__ import annotations

import importlib
from pathlib import Path

import numba
import pytest

from firefly_vlp.localize.compiled.cache import kernel_dependencies, kernel_sources, purge_stale_kernels
from firefly_vlp.localize.compiled.model import HELPERS


def _compiled(value: object) -> bool:
    """A kernel (a dispatcher) or a helper compiled inside kernels (``model.jitable``)."""
    return isinstance(value, numba.core.registry.CPUDispatcher) or (callable(value) and value in HELPERS)


def _function(value: object):  # type: ignore[no-untyped-def]
    return getattr(value, "py_func", value)


KERNEL_MODULES = (
    "firefly_vlp.localize.compiled.model",
    "firefly_vlp.localize.compiled.solve",
    "firefly_vlp.localize.compiled.sweep",
    "firefly_vlp.localize.compiled.swarm",
    "firefly_vlp.localize.compiled.screen",
    "firefly_vlp.localize.compiled.height",
    "firefly_vlp.localize.compiled.height_state",
    "firefly_vlp.localize.compiled.barometer_screen",
    "firefly_vlp.localize.compiled.linalg",
    "firefly_vlp.localize.compiled.rts",
    "firefly_vlp.localize.fusion.kernels",
    "firefly_vlp.localize.fusion.events",
)


def test_every_compiled_function_is_in_a_hashed_source() -> None:
    sources = {p.resolve() for p in kernel_sources()}
    seen = 0
    for name in KERNEL_MODULES:
        module = importlib.import_module(name)
        for value in vars(module).values():
            if _compiled(value):
                seen += 1
                assert Path(_function(value).__code__.co_filename).resolve() in sources, value
    assert seen >= 20


def _callees(function: object) -> set[object]:
    """The compiled functions ``function`` names: its globals, and their attributes (``model.f``)."""
    found = set()
    scope = _function(function).__globals__
    names = _function(function).__code__.co_names
    for name in names:
        value = scope.get(name)
        candidates = [value] + [getattr(value, n, None) for n in names if isinstance(value, type(numba))]
        found.update(c for c in candidates if _compiled(c))
    return found


def test_every_compiled_function_it_calls_is_among_a_kernel_files_dependencies() -> None:
    dependencies = kernel_dependencies()
    checked = 0
    for name in (*KERNEL_MODULES, "firefly_vlp.flight.kernels", "firefly_vlp.simulate.compiled"):
        module = importlib.import_module(name)
        for value in vars(module).values():
            if not _compiled(value):
                continue
            if _function(value).__module__ != name:
                continue  # compiled here from another file's function: that file's
            own = Path(_function(value).__code__.co_filename).resolve()
            for callee in _callees(value):
                where = Path(_function(callee).__code__.co_filename).resolve()
                assert where in {p.resolve() for p in dependencies[own]}, (value, callee)
                checked += 1
    assert checked >= 40


def _package(root: Path) -> Path:
    """A package ``pkg``: the channel (compiled by name), a model that compiles it, two kernel
    files on the model (one by a relative import), one kernel file on neither, a plain file."""
    (root / "__pycache__").mkdir(parents=True)
    (root / "channel.py").write_text("def f(x):\n    return x\n")
    (root / "testbed.py").write_text("")
    (root / "model.py").write_text("from pkg import (\n    channel,  # compiled by name\n)\n\njit = 1\n")
    (root / "kernels.py").write_text("from pkg.model import jit\n")
    (root / "leaf.py").write_text("from .model import jit\n")
    (root / "alone.py").write_text("import numba\n\njit = numba.njit\n")
    (root / "plain.py").write_text("x = 1\n")
    return root


def _cache(root: Path) -> dict[str, list[Path]]:
    files = {
        stem: [
            root / "__pycache__" / f"{stem}.k-1.py311.nbi",
            root / "__pycache__" / f"{stem}.k-1.py311.1.nbc",
        ]
        for stem in ("channel", "model", "kernels", "leaf", "alone")
    }
    for pair in files.values():
        for f in pair:
            f.write_bytes(b"cached")
    return files


def _kept(files: dict[str, list[Path]]) -> set[str]:
    return {stem for stem, pair in files.items() if all(f.exists() for f in pair)}


def test_a_cache_from_other_sources_is_removed_and_one_from_these_kept(tmp_path: Path) -> None:
    root = _package(tmp_path / "pkg")
    other = root / "__pycache__" / "plain.cpython-311.pyc"
    other.write_bytes(b"python's own")
    everything = {"channel", "model", "kernels", "leaf", "alone"}
    stale = _cache(root)
    assert purge_stale_kernels(root)  # no stamp yet: whatever is cached came from unknown sources
    assert not _kept(stale) and other.exists()
    fresh = _cache(root)
    assert not purge_stale_kernels(root)  # the same sources: the cache is kept
    assert _kept(fresh) == everything
    (root / "plain.py").write_text("x = 2\n")  # no compiled function there: still kept
    assert not purge_stale_kernels(root) and _kept(fresh) == everything
    (root / "plain.py").write_text("jitter = 3\n")  # a word that holds "jit" is not the compiler
    assert not purge_stale_kernels(root) and _kept(fresh) == everything
    (root / "leaf.py").write_text("from .model import jit\n\ny = 1\n")  # a kernel file alone
    assert purge_stale_kernels(root)
    assert _kept(fresh) == everything - {"leaf"}
    fresh = _cache(root)
    (root / "channel.py").write_text("def f(x):\n    return 2 * x\n")  # a callee edited alone
    assert purge_stale_kernels(root)
    assert _kept(fresh) == {"alone"}  # every file that imports the channel, through the model too


def test_a_cache_under_numba_cache_dir_is_checked_in_that_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """With ``NUMBA_CACHE_DIR`` numba caches a file's functions in its own folder for the file's
    directory there: a stale one is removed there, and that folder keeps its own record (a run
    without the variable, which checks the package's ``__pycache__``, does not vouch for it)."""
    from numba.core.caching import _CacheLocator

    root = _package(tmp_path / "pkg")
    numba_dir = tmp_path / "numba-cache"
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(numba_dir))
    folder = numba_dir / _CacheLocator.get_suitable_cache_subpath(str(root / "kernels.py"))
    folder.mkdir(parents=True)
    cached = [folder / f"{stem}.k-1.py311.nbi" for stem in ("kernels", "leaf", "alone")]
    assert purge_stale_kernels(root)  # no record there yet
    for f in cached:
        f.write_bytes(b"cached")
    assert not purge_stale_kernels(root) and all(f.exists() for f in cached)
    monkeypatch.delenv("NUMBA_CACHE_DIR")
    (root / "leaf.py").write_text("from .model import jit\n\ny = 1\n")
    assert purge_stale_kernels(root)  # the package's own cache, checked without the variable
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(numba_dir))
    assert purge_stale_kernels(root)  # the folder's record is its own: the edit is seen there too
    assert [f.exists() for f in cached] == [True, False, True]

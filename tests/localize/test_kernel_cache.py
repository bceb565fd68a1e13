"""numba's cache is kept true to the source: a cache written from other sources of any compiled
function's file is removed before a kernel loads (numba itself checks one file only)."""

from __future__ import annotations

import importlib
from pathlib import Path

import numba

from firefly_vlp.localize.compiled.cache import kernel_sources, purge_stale_kernels

KERNEL_MODULES = (
    "firefly_vlp.localize.compiled.model",
    "firefly_vlp.localize.compiled.solve",
    "firefly_vlp.localize.compiled.sweep",
    "firefly_vlp.localize.compiled.swarm",
    "firefly_vlp.localize.compiled.screen",
    "firefly_vlp.localize.compiled.height",
    "firefly_vlp.localize.compiled.height_state",
    "firefly_vlp.localize.compiled.barometer_screen",
    "firefly_vlp.localize.fusion.kernels",
)


def test_every_compiled_function_is_in_a_hashed_source() -> None:
    sources = {p.resolve() for p in kernel_sources()}
    seen = 0
    for name in KERNEL_MODULES:
        module = importlib.import_module(name)
        for value in vars(module).values():
            if isinstance(value, numba.core.registry.CPUDispatcher):
                seen += 1
                assert Path(value.py_func.__code__.co_filename).resolve() in sources, value
    assert seen >= 20


def _package(root: Path) -> Path:
    (root / "__pycache__").mkdir(parents=True)
    (root / "channel.py").write_text("def f(x):\n    return x\n")
    (root / "testbed.py").write_text("")
    (root / "kernels.py").write_text("from m import jit\n")
    (root / "plain.py").write_text("x = 1\n")
    return root


def _cache(root: Path) -> list[Path]:
    files = [
        root / "__pycache__" / n
        for n in ("kernels.k-1.py311.nbi", "kernels.k-1.py311.1.nbc", "channel.f-1.py311.nbi")
    ]
    for f in files:
        f.write_bytes(b"cached")
    return files


def test_a_cache_from_other_sources_is_removed_and_one_from_these_kept(tmp_path: Path) -> None:
    root = _package(tmp_path / "pkg")
    other = root / "__pycache__" / "plain.cpython-311.pyc"
    other.write_bytes(b"python's own")
    stale = _cache(root)
    assert purge_stale_kernels(root)  # no stamp yet: whatever is cached came from unknown sources
    assert not any(f.exists() for f in stale) and other.exists()
    fresh = _cache(root)
    assert not purge_stale_kernels(root)  # the same sources: the cache is kept
    assert all(f.exists() for f in fresh)
    (root / "plain.py").write_text("x = 2\n")  # no compiled function there: still kept
    assert not purge_stale_kernels(root) and all(f.exists() for f in fresh)
    (root / "plain.py").write_text("jitter = 3\n")  # a word that holds "jit" is not the compiler
    assert not purge_stale_kernels(root) and all(f.exists() for f in fresh)
    (root / "channel.py").write_text("def f(x):\n    return 2 * x\n")  # a callee edited alone
    assert purge_stale_kernels(root)
    assert not any(f.exists() for f in fresh)

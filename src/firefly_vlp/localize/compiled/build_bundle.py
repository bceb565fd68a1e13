"""Build the prebuilt kernel bundle that a fresh install loads instead of compiling (:mod:`.bundle`).

    python -m firefly_vlp.localize.compiled.build_bundle          # rewrite localize/compiled/kernels.zip
    python -m firefly_vlp.localize.compiled.build_bundle --check  # is it current, and used here?

Rebuild it after any kernel change, as the recorded list (``python -m
firefly_vlp.cli.warmup_kernels`` first, when a kernel, a signature or the call order changed,
then this), and after an upgrade of numba, llvmlite, numpy or Python: the bundle serves only
the versions it was built with and the sources it was built from (``tests/localize/
test_kernel_bundle.py`` fails when it is stale; at run time a stale kernel is compiled, as
without a bundle).  It takes about 40 s of one core.

A fresh Python process, with numba told the portable CPU target (``NUMBA_CPU_NAME`` and
``NUMBA_CPU_FEATURES``), an empty numba cache of its own and the bundle off, compiles every
(kernel, signature) pair of the recorded list (:mod:`firefly_vlp.cli.warmup_kernels`) in the
list's order, and writes each one's library as numba's own cache would (``CompileResult``
reduced: object code and the bitcode for inlining), with what it was built from: numba,
llvmlite, Python and numpy versions, the target triple, CPU name and features, and the
digests of the compiled functions' sources (:func:`.cache.checked_sources`).  The file is a
zip archive (deflate), its members in a fixed order with fixed dates, so the same sources,
versions and target give the same bytes.

The target (:data:`TARGETS`): ``x86-64-v3`` (AVX2, FMA, BMI1/2: x86-64 CPUs since about 2013-15),
chosen by measurement against code compiled for the host (see README's developer section);
hosts without it compile as before.  Without fastmath, LLVM neither contracts a multiply and
an add into an FMA nor reorders a sum, so code for another CPU of the same ISA gives the same
bits.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
import zipfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

#: This module, as ``python -m`` runs it.
MODULE = "firefly_vlp.localize.compiled.build_bundle"

_V2 = "+64bit,+cmov,+cx8,+fxsr,+mmx,+sse,+sse2,+cx16,+sahf,+popcnt,+crc32,+sse3,+ssse3,+sse4.1,+sse4.2"
_V3 = _V2 + ",+avx,+avx2,+bmi,+bmi2,+f16c,+fma,+lzcnt,+movbe,+xsave"
#: The CPU targets (LLVM's CPU name, and every feature that name implies, spelled out so the
#: loader can check them against the host's: the x86-64 micro-architecture levels of LLVM's
#: X86.td).  ``host`` (this machine's CPU as numba compiles for it) is for measurements only.
TARGETS: dict[str, tuple[str, str]] = {
    "x86-64-v3": ("x86-64-v3", _V3),
    "x86-64-v2": ("x86-64-v2", _V2),
}
DEFAULT_TARGET = "x86-64-v3"
#: Where a reduced ``CompileResult`` (numba's cache payload) holds its typed source's text.
_TYPE_ANNOTATION = 6
#: The archive's fixed member date (zip's earliest).
_DATE = (1980, 1, 1, 0, 0, 0)


def _host_target() -> tuple[str, str]:
    import llvmlite.binding as ll
    from numba.core.codegen import get_host_cpu_features

    return ll.get_host_cpu_name(), get_host_cpu_features()


def compile_all(out: Path, target: str) -> dict[str, Any]:
    """(In the fresh process the builder starts.)  Compile every recorded pair, write the
    bundle to ``out`` (whole), and return its manifest."""
    from numba.core.serialize import dumps

    from firefly_vlp.cli import warmup_kernels
    from firefly_vlp.localize.compiled import bundle
    from firefly_vlp.localize.compiled.cache import checked_sources

    name, features = TARGETS[target] if target in TARGETS else _host_target()
    kernels, members = [], []
    for number, entry in enumerate(warmup_kernels.order(warmup_kernels.jobs())):
        dispatcher, sig = warmup_kernels.resolve(entry)
        dispatcher.compile(sig)
        cres = dispatcher.overloads[sig]
        cache = dispatcher._cache
        triple, cpu, built_features = cres.codegen.magic_tuple()
        if (cpu, built_features) != (name, features):
            raise RuntimeError(f"{entry[1]} was compiled for {cpu} {built_features}, not {name}")
        if not isinstance(cache, bundle.BundledCache) or not cache._impl.check_cachable(cres):
            raise RuntimeError(f"{entry[0]} cannot be cached (numba says why above)")
        member = f"kernels/{number:03d}.pickle"
        kernels.append(
            {
                "kernel": entry[0],
                "function": entry[1],
                "args": list(entry[2]),
                "file": bundle.kernel_file(dispatcher.py_func),
                "code": list(cache._index_key(sig, cres.codegen)[2]),
                "member": member,
            }
        )
        payload = list(cache._impl.reduce(cres))
        if len(payload) <= _TYPE_ANNOTATION or not isinstance(payload[_TYPE_ANNOTATION], str):
            raise RuntimeError("numba's cache payload changed its layout: update this module")
        # The typed source's text (``inspect_types``: object addresses, this tree's path) would
        # make the bundle differ from build to build; nothing runs on it.
        payload[_TYPE_ANNOTATION] = f"(prebuilt for {name}: compile it to inspect its types)"
        members.append((member, dumps(tuple(payload))))
    manifest = {
        "format": bundle.FORMAT,
        "built_with": bundle.built_with(),
        "target": {"name": name, "features": features, "triple": triple},
        "sources": checked_sources(),
        "kernels": kernels,
    }
    text = json.dumps(manifest, indent=1, sort_keys=True).encode("utf-8")
    tmp = out.with_name(f"{out.name}.{os.getpid()}.tmp")
    try:
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=9) as archive:
            for member, data in [(bundle.MANIFEST, text), *members]:
                info = zipfile.ZipInfo(member, date_time=_DATE)
                info.compress_type = zipfile.ZIP_DEFLATED
                info.external_attr = 0o644 << 16
                archive.writestr(info, data, compresslevel=9)
        os.replace(tmp, out)
    finally:  # written whole or not at all: no half file left beside it
        tmp.unlink(missing_ok=True)
    return manifest


def build(out: Path, target: str = DEFAULT_TARGET) -> float:
    """Build the bundle at ``out`` in a fresh process; its CPU seconds (the child's)."""
    name, features = TARGETS.get(target, ("", ""))
    with tempfile.TemporaryDirectory(prefix="firefly-bundle-") as cache:
        env = {key: value for key, value in os.environ.items() if not key.startswith("NUMBA_")}
        env.update(
            NUMBA_CACHE_DIR=cache,  # nothing found on disk: every pair compiled here
            FIREFLY_KERNEL_BUNDLE="0",
            FIREFLY_WARMUP="0",
            OPENBLAS_NUM_THREADS="1",
            PYTHONHASHSEED="0",
        )
        if name:
            env.update(NUMBA_CPU_NAME=name, NUMBA_CPU_FEATURES=features)
        before = os.times()
        subprocess.run(
            [sys.executable, "-m", MODULE, "--compile", str(out), "--target", target], env=env, check=True
        )
        after = os.times()
    return (after.children_user - before.children_user) + (after.children_system - before.children_system)


def problems(path: Path | None = None) -> list[str]:
    """Why the bundle at ``path`` (the package's) is not current for today's sources and
    recorded list of kernels (empty: it is)."""
    from firefly_vlp.cli import warmup_kernels
    from firefly_vlp.localize.compiled import bundle
    from firefly_vlp.localize.compiled.cache import checked_sources

    path = bundle.BUNDLE if path is None else path
    manifest = bundle.read_manifest(path)
    if manifest is None:
        return [f"{path} is missing or unreadable"]
    found = []
    listed = [(entry[1], list(entry[2])) for entry in warmup_kernels.order(warmup_kernels.jobs())]
    if [(kernel["function"], kernel["args"]) for kernel in manifest.get("kernels", [])] != listed:
        found.append("its kernels are not the recorded list's (cli/warmup_kernels.json)")
    built, today = manifest.get("sources", {}), checked_sources()
    changed = sorted(name for name in built.keys() | today.keys() if built.get(name) != today.get(name))
    if changed:
        found.append(f"built from other sources of {', '.join(changed)}")
    return found


def _say(line: str) -> None:
    sys.stdout.write(line + "\n")


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog=f"python -m {MODULE}",
        description="Rebuild the prebuilt kernel bundle (package data) from today's kernels.",
    )
    parser.add_argument("--target", default=DEFAULT_TARGET, choices=[*TARGETS, "host"])
    parser.add_argument("--out", type=Path, default=None, help="where to write it (default: the package's)")
    parser.add_argument("--check", action="store_true", help="say whether it is current and used here")
    parser.add_argument("--force", action="store_true", help="replace an existing --out file")
    parser.add_argument("--compile", type=Path, help=argparse.SUPPRESS)  # (the fresh process)
    args = parser.parse_args(argv)
    if args.compile:
        manifest = compile_all(args.compile, args.target)
        _say(f"compiled {len(manifest['kernels'])} kernel signatures for {manifest['target']['name']}")
        return 0
    from firefly_vlp.localize.compiled import bundle

    out = bundle.BUNDLE if args.out is None else args.out
    if args.check:
        found = problems(out)
        _say(f"{out}: " + ("; ".join(found) if found else "current"))
        os.environ.setdefault(bundle.ENVIRONMENT, str(out))
        _say(f"used here: {bundle.refusal() or 'yes'}")
        return 1 if found else 0
    if out.resolve() != bundle.BUNDLE.resolve() and out.exists() and not args.force:
        sys.stderr.write(f"{out}: exists and is not the package's bundle: give --force to replace it\n")
        return 2
    started = time.monotonic()
    cpu = build(out, args.target)
    size = out.stat().st_size
    _say(f"wrote {out} ({size / 1e6:.2f} MB) in {time.monotonic() - started:.1f} s ({cpu:.1f} s CPU)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

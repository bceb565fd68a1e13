"""What a first run compiles: ``firefly demo`` in a fresh process on a temporary copy of the
package (so an empty compiled-kernel cache beside its sources, as on a fresh clone), with a
listener on numba's compile events that charges each compile's CPU time, less that of the
compiles nested in it, to the module of the function compiled (numba's own library code, such as
its ``np.linalg`` or ``np.sort``, under numba's modules).

With ``--verbose``, also where the compile goes: per phase (numba's passes; LLVM's IR text and
parsing, function passes, linking, module passes and machine code, split between kernels'
libraries, which have an entry from Python, and helpers'), the LLVM time of each library, and
per compiled function with the signatures it was compiled for inside kernels.

Run alone: ``python benchmarks/_compile_times.py [TREE] [--verbose]`` (TREE: another checkout's
root, to compare; by default this one), or through ``bench_speed.py --only jit``.
"""

from __future__ import annotations

import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def child(out_json: str, argv: list[str]) -> None:
    """(In the fresh process.)  Run the CLI with ``argv`` under the compile listeners; write to
    ``out_json`` the CPU seconds per module, per function and per phase (numba's passes and
    LLVM's: each less the time of what is nested in it), each compiled function's signature
    count (a kernel's entry from Python, or a helper compiled inside kernels), the total."""
    import numba.core.codegen as codegen
    import numba.core.event as event

    by_module: dict[str, float] = defaultdict(float)
    by_function: dict[str, float] = defaultdict(float)
    signatures: dict[str, int] = defaultdict(int)
    helper_signatures: dict[str, list[str]] = defaultdict(list)
    phases: dict[str, float] = defaultdict(float)
    libraries: dict[str, float] = defaultdict(float)  # LLVM's module passes and machine code, per library
    stack: list[list[float]] = []  # [start CPU, CPU of the compiles nested in it]
    phase_stack: list[list] = []  # [phase, start CPU, CPU of the phases nested in it]

    def enter(phase: str) -> None:
        phase_stack.append([phase, time.process_time(), 0.0])

    def leave(library: str | None = None) -> None:
        phase, start, nested = phase_stack.pop()
        spent = time.process_time() - start
        phases[phase] += spent - nested
        if library is not None:
            libraries[library] += spent - nested
        if phase_stack:
            phase_stack[-1][2] += spent

    class Listener(event.Listener):
        def on_start(self, ev: event.Event) -> None:
            stack.append([time.process_time(), 0.0])

        def on_end(self, ev: event.Event) -> None:
            start, nested = stack.pop()
            spent = time.process_time() - start
            function = ev.data["dispatcher"].py_func
            name = f"{function.__module__}.{function.__qualname__}"
            by_module[function.__module__] += spent - nested
            by_function[name] += spent - nested
            if stack:
                stack[-1][1] += spent
                helper_signatures[name].append(str(ev.data["args"]))
            else:  # called from Python: a kernel's entry, one compile per signature
                signatures[name] += 1

    class Passes(event.Listener):
        def on_start(self, ev: event.Event) -> None:
            enter(ev.data["name"].split(" [")[0])

        def on_end(self, ev: event.Event) -> None:
            leave()

    def kind(library: object) -> str:
        """A kernel's library (it has an entry from Python) or a helper's (linked into kernels)."""
        module = library._final_module  # type: ignore[attr-defined]
        entry = any(
            f.name.startswith(("_ZN7cpython", "cfunc.")) for f in module.functions if not f.is_declaration
        )
        return "kernel" if entry else "helper"

    def timed(cls: type, method: str, phase: str, by_kind: bool = False) -> None:
        original = getattr(cls, method)

        def wrapper(self: object, *args: object, **kwargs: object) -> object:
            enter(f"{phase} ({kind(self)}s)" if by_kind else phase)
            try:
                return original(self, *args, **kwargs)
            finally:
                leave(f"{self.name} ({kind(self)})" if by_kind else None)  # type: ignore[attr-defined]

        setattr(cls, method, wrapper)

    timed(codegen.CPUCodeLibrary, "add_ir_module", "llvm: IR text, parse, function passes")
    timed(codegen.CPUCodeLibrary, "_optimize_functions", "llvm: function passes")
    timed(codegen.CPUCodeLibrary, "finalize", "llvm: link, verify", by_kind=True)
    timed(codegen.CPUCodeLibrary, "_optimize_final_module", "llvm: module passes (O3)", by_kind=True)
    timed(codegen.JITCodeLibrary, "_finalize_specific", "llvm: machine code", by_kind=True)
    event.register("numba:compile", Listener())
    event.register("numba:run_pass", Passes())
    from firefly_vlp.cli import main

    status = main(argv)
    Path(out_json).write_text(
        json.dumps(
            {
                "modules": by_module,
                "functions": by_function,
                "signatures": signatures,
                "helper_signatures": helper_signatures,
                "phases": phases,
                "libraries": libraries,
                "status": status,
            }
        )
    )


def first_run_compile(root: Path = ROOT) -> dict:
    """``firefly demo --quiet`` on a fresh copy of ``root``'s package: the child's CPU and wall
    seconds, and :func:`child`'s figures."""
    with tempfile.TemporaryDirectory() as folder:
        copy = Path(folder) / "src"
        shutil.copytree(
            root / "src" / "firefly_vlp",
            copy / "firefly_vlp",
            ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"),
        )
        out = Path(folder) / "compile.json"
        env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}  # the cache beside the copy
        env["PYTHONPATH"] = str(copy)
        env["FIREFLY_KERNEL_BUNDLE"] = "0"  # the compile itself (what the prebuilt bundle spares)
        flights = (ROOT / "../shared/data/firefly-flights").resolve()  # the demo's default, from here
        if "FIREFLY_FLIGHTS_DIR" not in env and flights.is_dir():
            env["FIREFLY_FLIGHTS_DIR"] = str(flights)
        demo = ["demo", "--quiet", "--out", str(Path(folder) / "demo")]
        cmd = [sys.executable, str(Path(__file__).resolve()), "--child", str(out), *demo]
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        start = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True, env=env, cwd=folder)
        wall = time.perf_counter() - start
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        figures = json.loads(out.read_text())
    figures["cpu"] = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    figures["wall"] = wall
    return figures


def print_first_run_compile(root: Path = ROOT, verbose: bool = False) -> None:
    figures = first_run_compile(root)
    ours: dict[str, float] = {}
    numba_own = 0.0
    for module, seconds in figures["modules"].items():
        if module.startswith("firefly_vlp"):
            ours[module] = seconds
        else:
            numba_own += seconds
    total = sum(ours.values()) + numba_own
    print(
        f"firefly demo --quiet, fresh copy of the package (empty kernel cache): {figures['cpu']:.2f} s CPU, "
        f"{figures['wall']:.2f} s wall, of which compiling {total:.2f} s CPU:"
    )
    for module, seconds in sorted(ours.items(), key=lambda item: -item[1]):
        print(f"  {seconds:6.2f} s  {module}")
    print(f"  {numba_own:6.2f} s  numba's own library code (np.linalg, np.sort, array helpers, ...)")
    several = {name: n for name, n in figures["signatures"].items() if n > 1}
    kernels = len(figures["signatures"])
    print(
        f"  {kernels} kernels entered from Python; compiled for more than one signature: {several or 'none'}"
    )
    if verbose:
        print("by phase (CPU s, each less what is nested in it):")
        for phase, seconds in sorted(figures["phases"].items(), key=lambda item: -item[1]):
            if seconds >= 0.05:
                print(f"  {seconds:6.2f} s  {phase}")
        print("LLVM's link, module passes and machine code by library (CPU s):")
        for name, seconds in sorted(figures["libraries"].items(), key=lambda item: -item[1])[:30]:
            print(f"  {seconds:6.2f} s  {name}")
        print("by function (CPU s; signatures compiled inside kernels, where more than one):")
        for name, seconds in sorted(figures["functions"].items(), key=lambda item: -item[1]):
            inner = figures["helper_signatures"].get(name, [])
            if seconds >= 0.1 or len(inner) > 1:
                print(
                    f"  {seconds:6.2f} s  {name}  [{len(inner)} inside]"
                    if inner
                    else f"  {seconds:6.2f} s  {name}"
                )
                for args in sorted(set(inner)) if len(set(inner)) > 1 else ():
                    print(f"             {args}")


if __name__ == "__main__":
    if sys.argv[1:2] == ["--child"]:
        child(sys.argv[2], sys.argv[3:])
    else:
        trees = [arg for arg in sys.argv[1:] if arg != "--verbose"]
        print_first_run_compile(Path(trees[0]) if trees else ROOT, verbose="--verbose" in sys.argv)

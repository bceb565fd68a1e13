"""A first run's kernels compiled on the other cores while the command runs.

On a first run (no kernel cache yet, or one a source edit made stale) numba compiles each kernel
when the command first calls it, one after the other on one core: ``firefly demo`` spends four
fifths of its first run so.  Where the process may use more than one core, :func:`warming`
starts up to :data:`MAX_CHILDREN` child processes (one per other core) that compile the
command's kernels from the other end: the (kernel, signature) pairs the command will call, in
the order of its first calls, are a recorded list (:mod:`.warmup_kernels`, kept true to the
real calls by a test), and each child compiles (``dispatcher.compile``) the last pair that
nobody has taken, while the command works from the first.  numba caches each on disk, and
when the command reaches a pair a child has cached, its dispatcher finds it there (a
dispatcher with ``cache=True`` looks a new signature up on disk at its first call) and loads
it instead of compiling it.  The command marks each pair it reaches, and waits for a child
that is compiling it (:mod:`.warmup_claims`); a child ends when nothing is left beyond the
command: no pair is compiled twice, and a kernel two methods share once.  The children write
nothing but numba's cache; the command, once done, a stamp in it (:data:`STAMP`) that says
which jobs' kernels are cached for these sources, so a later run starts none for them.  The
command's results do not depend on them: a kernel loaded from the cache is the machine code
numba would have compiled.

The kernels the prebuilt bundle serves (:mod:`firefly_vlp.localize.compiled.bundle`: loaded,
not compiled, where it matches this install and CPU) are left out of the list: on an install
whose bundle serves every kernel no child starts.  Off on one core, when every job is stamped,
where the cache cannot be written, and with ``FIREFLY_WARMUP=0``.  A child ends with the
command: it is stopped when the command ends, however it ends; it ends itself if the command's
process dies (Linux ``PR_SET_PDEATHSIG``, and its standard input, a pipe from the command,
closing); and it runs at a lower priority (:data:`NICE`) with one BLAS thread, so it takes only
a core that is free.  It dies at once on SIGTERM or SIGINT except while numba writes a cache
file (a few milliseconds), so it never leaves half a file.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from firefly_vlp.cli.warmup_claims import Claims
    from firefly_vlp.cli.warmup_kernels import Entry

#: The variable that turns the warm-up off (``0``, ``no``, ``off``, ``false``).
ENVIRONMENT = "FIREFLY_WARMUP"
#: At most this many children, whatever the cores.
MAX_CHILDREN = 3
#: The children's niceness: they take a core only where it is free.
NICE = 10
#: The variables that set the children's BLAS and OpenMP threads.
_THREADS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
#: While the command waits for a child's kernel: the children count as starved (the command
#: compiles the kernel itself) where they get less than this fraction of the CPU the command
#: itself got before it waited, over :data:`WINDOW_S`.
BUSY = 0.5
WINDOW_S = 0.5
#: The stamp's name in the cache folder.
STAMP = "firefly-warm.json"


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def _cpu_s(pid: int) -> float | None:
    """A process's CPU seconds so far (user and system), or None where /proc cannot tell."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return None


def _off() -> bool:
    return os.environ.get(ENVIRONMENT, "").strip().lower() in ("0", "no", "off", "false")


def _state() -> tuple[Path, str, int] | None:
    """(the stamp's path, a hash of the kernels' sources, the cached index files), or None where
    the cache cannot be written."""
    from firefly_vlp.localize.compiled import cache

    folder = cache.cache_folder()
    if folder is None:
        return None
    sources = hashlib.sha256(json.dumps(cache.checked_sources(), sort_keys=True).encode()).hexdigest()
    return folder / STAMP, sources, cache.cached_indexes()


def _read_stamp(path: Path) -> dict:
    try:
        stamp = json.loads(path.read_text(encoding="ascii"))
    except (OSError, ValueError):
        return {}
    return stamp if isinstance(stamp, dict) else {}


def is_warm(key: str, state: tuple[Path, str, int]) -> bool:
    """The kernels of the stamp's entry ``key`` are cached: the entry names today's sources,
    and the cache holds as many index files as when it was written."""
    path, sources, indexes = state
    entry = _read_stamp(path).get(key)
    if not isinstance(entry, dict) or entry.get("sources") != sources:
        return False
    return indexes >= entry.get("indexes", 1 << 30)


def mark_warm(keys: Sequence[str]) -> None:
    """Stamp the entries ``keys`` as cached (best effort: a stamp not written only means a
    warm-up that finds everything cached)."""
    state = _state()
    if state is None:
        return
    path, sources, indexes = state
    stamp = _read_stamp(path)
    stamp.update({key: {"sources": sources, "indexes": indexes} for key in keys})
    tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
    with contextlib.suppress(OSError):
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp.write_text(json.dumps(stamp, indent=0, sort_keys=True), encoding="ascii")
        os.replace(tmp, path)
    with contextlib.suppress(OSError):
        tmp.unlink(missing_ok=True)


class Warmup:
    """The running children of one command's warm-up, and the stamp's entries of its jobs."""

    def __init__(
        self,
        keys: list[str],
        children: list[subprocess.Popen[bytes]],
        claims: Claims,
        hooks: contextlib.ExitStack,
    ) -> None:
        self.keys = keys
        self.children = children
        self.claims = claims
        self._hooks = hooks
        self._sample: tuple[float, float] | None = None  # (when, the children's CPU seconds)
        self._ran: tuple[float, float] | None = None  # (when, the command's CPU seconds)
        self._share = 1.0  # the share of a core the command got between its last two kernels

    def reaching(self) -> None:
        """(The command, at the first call of a listed kernel.)  Note the share of a core it got
        since the previous one: what a child should get while the command waits for it."""
        now, cpu = time.monotonic(), time.process_time()
        if self._ran is not None and now - self._ran[0] >= WINDOW_S:
            self._share = min(1.0, (cpu - self._ran[1]) / (now - self._ran[0]))
        self._ran = (now, cpu)
        self._sample = None

    def helping(self) -> bool:
        """A child still runs, and (where the kernel tells, Linux) the children have had at
        least :data:`BUSY` of the command's own share of a core over the last :data:`WINDOW_S`.
        On a loaded machine, where each session gets its share (Linux's autogroups), a child
        gets the command's while the command waits; where the child's low priority counts
        against every other process instead, it may get almost none, and the command then
        compiles the kernel it waits for itself."""
        running = [child for child in self.children if child.poll() is None]
        if not running:
            return False
        now = time.monotonic()
        times = [_cpu_s(child.pid) for child in running]
        if None in times:
            return True
        cpu = sum(t for t in times if t is not None)
        if self._sample is None or cpu < self._sample[1]:
            self._sample = (now, cpu)
        elif now - self._sample[0] >= WINDOW_S:
            busy = (cpu - self._sample[1]) / (now - self._sample[0])
            self._sample = (now, cpu)
            return busy >= BUSY * self._share
        return True

    def stop(self) -> None:
        """End every child still running (SIGTERM; SIGKILL if one has not ended 5 s later)."""
        for child in self.children:
            if child.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    child.terminate()
        for child in self.children:
            try:
                child.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                child.kill()
                child.wait()
            with contextlib.suppress(OSError):
                if child.stdin is not None:
                    child.stdin.close()
        self._hooks.close()


def to_compile(jobs: Sequence[str]) -> list[Entry]:
    """The pairs of ``jobs`` in the command's order (:func:`.warmup_kernels.order`) but those the
    prebuilt bundle serves (the command and its children agree on it: the same install)."""
    from firefly_vlp.cli import warmup_kernels
    from firefly_vlp.localize.compiled import bundle

    return [entry for entry in warmup_kernels.order(jobs) if not bundle.serves(entry[1], entry[2])]


def start(methods: Sequence[str], *, calibrated: bool, simulates: bool = False) -> Warmup | None:
    """Start the children that compile the kernels of a command that runs ``methods`` (in this
    order, on flights with leave-one-out calibration if ``calibrated``; on the paper scenario
    it first simulates if ``simulates``), or None where the warm-up is off or cannot help: one
    core, every job stamped, fewer than two kernels to compile."""
    if _off() or _cores() < 2:
        return None
    try:
        from firefly_vlp.cli.warmup_claims import Claims
    except ImportError:  # no POSIX record locks
        return None
    from firefly_vlp.cli import warmup_kernels

    jobs = [warmup_kernels.SIMULATE] if simulates else []
    jobs += [warmup_kernels.job(m, calibrated) for m in dict.fromkeys(methods)]
    state = _state()
    if state is None or all(is_warm(name, state) for name in jobs):
        return None
    entries = to_compile(jobs)
    extra = min(_cores() - 1, MAX_CHILDREN, len(entries) - 1)
    if extra < 1:
        return None
    hooks = contextlib.ExitStack()
    claims = Claims.create(len(entries), state[0].parent)
    hooks.callback(claims.close)
    # One thread each (a core's worth): no BLAS thread that could take a signal held in a write.
    env = {**os.environ, **dict.fromkeys(_THREADS, "1")}
    argv = [sys.executable, "-m", "firefly_vlp.cli.warmup", "--parent", str(os.getpid())]
    argv += ["--claims", str(claims.fd), *jobs]
    children = []
    for _ in range(extra):
        with contextlib.suppress(OSError):
            children.append(
                subprocess.Popen(
                    argv,
                    stdin=subprocess.PIPE,
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.DEVNULL,
                    env=env,
                    pass_fds=(claims.fd,),
                )
            )
    if not children:
        hooks.close()
        return None
    warmup = Warmup(jobs, children, claims, hooks)
    where = {(function, args): index for index, (_, function, args) in enumerate(entries)}

    def reach(dispatcher: object, args: tuple) -> None:
        index = where.get((warmup_kernels.function_name(dispatcher), tuple(repr(arg) for arg in args)))
        if index is not None:
            warmup.reaching()
            claims.reach(index, warmup.helping)

    hooks.enter_context(warmup_kernels.first_calls(reach))
    hooks.enter_context(_cache_writes_whole(claims))
    return warmup


@contextlib.contextmanager
def warming(methods: Sequence[str], *, calibrated: bool, simulates: bool = False) -> Iterator[Warmup | None]:
    """:func:`start`, the children stopped when the block ends however it ends; a block that
    ends normally has called every kernel of its jobs, so they are stamped."""
    warmup = start(methods, calibrated=calibrated, simulates=simulates)
    try:
        yield warmup
    finally:
        if warmup is not None:
            warmup.stop()
    if warmup is not None:
        mark_warm(warmup.keys)


# --- the child ------------------------------------------------------------------------------

_ENDING = (signal.SIGTERM, signal.SIGINT)


def _die_with(parent: int) -> None:
    """End this process when ``parent`` dies: the kernel's parent-death signal (Linux) and a
    thread that waits for the end of standard input (the parent's pipe)."""
    if sys.platform.startswith("linux"):
        import ctypes

        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    if os.getppid() != parent:
        os._exit(0)  # the parent died before the signal was asked for

    def watch() -> None:
        with contextlib.suppress(OSError, ValueError):
            sys.stdin.buffer.read()
        os.kill(os.getpid(), signal.SIGTERM)

    threading.Thread(target=watch, daemon=True).start()


@contextlib.contextmanager
def _cache_writes_whole(claims: Claims) -> Iterator[None]:
    """Within the block, numba writes each cache entry under the claims' lock (one process at
    a time: numba rewrites a kernel's index file whole, and two writing at once could each
    drop the other's new signature) and with SIGTERM and SIGINT held (their default action,
    death, comes right after it); numba writes each file under a temporary name and renames it."""
    from numba.core import caching

    save = caching.Cache.save_overload

    def save_whole(self: object, sig: object, data: object) -> None:
        signal.pthread_sigmask(signal.SIG_BLOCK, _ENDING)
        try:
            with claims.locked():
                save(self, sig, data)  # type: ignore[arg-type]
        finally:
            signal.pthread_sigmask(signal.SIG_UNBLOCK, _ENDING)

    caching.Cache.save_overload = save_whole  # type: ignore[method-assign]
    try:
        yield
    finally:
        caching.Cache.save_overload = save  # type: ignore[method-assign]


def child(argv: Sequence[str]) -> int:
    """(The child.)  Compile the last entry of the jobs' list nobody has taken, until none is
    left beyond the command's."""
    parser = argparse.ArgumentParser(prog="firefly_vlp.cli.warmup")
    parser.add_argument("--parent", type=int, required=True)
    parser.add_argument("--claims", type=int, required=True)
    parser.add_argument("jobs", nargs="+")
    args = parser.parse_args(argv)
    # Every thread started from here on (numpy's, the watcher) holds the ending signals: they
    # reach this main thread, which takes their default action but while numba writes.
    signal.pthread_sigmask(signal.SIG_BLOCK, _ENDING)
    for number in _ENDING:
        signal.signal(number, signal.SIG_DFL)
    _die_with(args.parent)
    with contextlib.suppress(OSError):
        os.nice(NICE)
    from firefly_vlp.cli import warmup_kernels
    from firefly_vlp.cli.warmup_claims import Claims

    entries = to_compile(args.jobs)
    claims = Claims(args.claims, len(entries))
    with _cache_writes_whole(claims):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, _ENDING)
        while (index := claims.take()) is not None:
            with contextlib.suppress(Exception):  # not there any more: the command compiles what it calls
                dispatcher, sig = warmup_kernels.resolve(entries[index])
                dispatcher.compile(sig)
            claims.done(index)
    return 0


if __name__ == "__main__":
    sys.exit(child(sys.argv[1:]))

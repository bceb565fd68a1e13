"""The first run's warm-up (cli.warmup): off where it cannot help, on where it can, and its
children end with the command, however the command ends."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from conftest import run_command, spawn
from firefly_vlp.cli import warmup
from firefly_vlp.localize.compiled import bundle

METHODS = ["firefly", "pso"]


def _gone(pid: int, within_s: float) -> bool:
    """The process ``pid`` has ended (or is a zombie) within ``within_s``."""
    deadline = time.monotonic() + within_s
    while time.monotonic() < deadline:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0]
        except FileNotFoundError:
            return True
        if state in ("Z", "X"):
            return True
        time.sleep(0.05)
    return False


@pytest.fixture
def cold(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """An empty kernel cache (``NUMBA_CACHE_DIR``), the warm-up not turned off, two cores, and no
    prebuilt bundle (whose kernels the warm-up leaves out)."""
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv(bundle.ENVIRONMENT, "0")
    monkeypatch.delenv(warmup.ENVIRONMENT, raising=False)
    monkeypatch.setattr(warmup, "_cores", lambda: 2)
    return tmp_path


class _Child:
    """A child that was never started (subprocess.Popen replaced)."""

    def __init__(self, argv: list[str], **options: object) -> None:
        self.argv, self.stdin, self.pid = argv, None, 0

    def poll(self) -> int:
        return 0

    def wait(self, timeout: float | None = None) -> int:
        return 0


def test_off_on_one_core_with_the_variable_and_once_stamped(
    cold: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    started: list[list[str]] = []

    def start(methods: list[str], calibrated: bool, simulates: bool = False) -> list[str] | None:
        running = warmup.start(methods, calibrated=calibrated, simulates=simulates)
        if running is None:
            return None
        running.stop()
        started.append(running.children[0].argv)  # type: ignore[attr-defined]
        return started[-1][started[-1].index("--claims") + 2 :]  # the jobs

    monkeypatch.setattr(warmup.subprocess, "Popen", _Child)
    monkeypatch.setattr(warmup, "_cores", lambda: 1)
    assert start(METHODS, True) is None
    monkeypatch.setattr(warmup, "_cores", lambda: 2)
    for value in ("0", "off", "no"):
        monkeypatch.setenv(warmup.ENVIRONMENT, value)
        assert start(METHODS, True) is None
    assert started == []
    monkeypatch.delenv(warmup.ENVIRONMENT)
    assert start(["firefly"], True) == ["firefly loo"]  # one method: several kernels still
    assert start(METHODS, True, simulates=True) == ["simulate", "firefly loo", "pso loo"]
    warmup.mark_warm(["firefly loo", "pso loo"])  # a command that ended normally
    assert start(METHODS, True) is None  # stamped for these sources
    assert start(METHODS, False) == ["firefly none", "pso none"]  # uncalibrated: not stamped
    assert start(["fusion", *METHODS], True) == ["fusion loo", "firefly loo", "pso loo"]
    (cold / "compiled_x").mkdir()
    (cold / "compiled_x" / "solve.k-1.py311.nbi").write_text("")
    warmup.mark_warm(["firefly loo", "pso loo"])  # stamped with one index file cached
    assert start(METHODS, True) is None
    (cold / "compiled_x" / "solve.k-1.py311.nbi").unlink()  # a cache emptied by hand: cold again
    assert start(METHODS, True) is not None
    assert set(cold.iterdir()) == {cold / warmup.STAMP, cold / "compiled_x"}  # the claims: in memory


def test_the_command_and_a_child_share_the_list_without_compiling_a_kernel_twice(
    cold: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The command's part (the simulator's kernels, called in the list's order as the demo does)
    # in a fresh process on the empty cache; it waits for a child's kernel rather than compile it.
    command = """
import json
from firefly_vlp.cli import warmup, warmup_kernels
warmup.BUSY = 0.0
running = warmup.start([], calibrated=True, simulates=True)
entries = warmup_kernels.order(["simulate"])
for entry in entries:
    dispatcher, sig = warmup_kernels.resolve(entry)
    dispatcher.compile(sig)
states = running.claims.states().decode()
running.stop()
counts = []
for entry in entries:
    dispatcher, sig = warmup_kernels.resolve(entry)
    counts.append([dispatcher._cache_misses[sig], dispatcher._cache_hits[sig]])
print(json.dumps([states, counts]))
"""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cold), warmup.ENVIRONMENT: "1"}
    done = run_command([sys.executable, "-c", command], timeout_s=600.0, env=env)
    assert done.returncode == 0, done.stderr
    states, counts = json.loads(done.stdout)
    assert len(states) == len(counts) >= 2 and set(states) <= {"p", "d"}  # each the command's or a child's
    for state, (compiled, loaded) in zip(states, counts, strict=True):
        assert (compiled, loaded) == ((1, 0) if state == "p" else (0, 1))  # a child's: loaded, not compiled
    assert states[0] == "p"  # the command starts at the start


def test_the_claims_meet_in_the_middle() -> None:
    from firefly_vlp.cli.warmup_claims import Claims

    claims = Claims.create(6, Path("/nonexistent"))
    try:
        claims.reach(0, lambda: True)  # the command's first kernel
        assert [claims.take(), claims.take()] == [5, 4]  # two children, from the end
        claims.done(5)
        claims.reach(1, lambda: True)
        claims.reach(4, lambda: False)  # a child's, but it ended: the command goes on
        assert claims.take() is None  # nothing left beyond the command's last kernel
        assert claims.states() == b"pp\0\0cd" and claims.reached() == 4
        waiting = threading.Timer(0.2, claims.done, (4,))
        waiting.start()
        begun = time.monotonic()
        claims.reach(4, lambda: True)  # the child still works on it: the command waits for it
        assert time.monotonic() - begun >= 0.15 and claims.states()[4:5] == b"d"
    finally:
        claims.close()


def test_the_children_stop_when_the_command_ends_however_it_ends(cold: Path) -> None:
    with pytest.raises(KeyboardInterrupt), warmup.warming(METHODS, calibrated=False) as running:
        assert running is not None
        (child,) = running.children
        raise KeyboardInterrupt
    assert child.returncode is not None and _gone(child.pid, 1.0)
    assert not (cold / warmup.STAMP).exists()  # interrupted: the job's kernels are not all cached
    with warmup.warming(METHODS, calibrated=False) as running:
        assert running is not None
        (child,) = running.children
    assert child.returncode is not None
    assert (cold / warmup.STAMP).is_file()  # ended normally: every kernel of the job was called
    leftovers = [p for p in cold.rglob("*") if ".tmp." in p.name]
    assert leftovers == []


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="one core: no warm-up")
def test_a_child_ends_when_the_commands_process_is_killed(cold: Path) -> None:
    parent = spawn(
        [
            sys.executable,
            "-c",
            "import time; from firefly_vlp.cli import warmup; w = warmup.start(['firefly', 'pso'], "
            "calibrated=False); print(w.children[0].pid, flush=True); time.sleep(60)",
        ],
        stdout=subprocess.PIPE,
        env={**os.environ, "NUMBA_CACHE_DIR": str(cold), warmup.ENVIRONMENT: "1"},
    )
    assert parent.stdout is not None
    pid = int(parent.stdout.readline())
    assert not _gone(pid, 0.5)  # it runs while the command does
    parent.send_signal(signal.SIGKILL)  # no clean-up of its own
    assert _gone(pid, 5.0)

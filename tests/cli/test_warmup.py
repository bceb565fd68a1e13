"""The first run's warm-up (cli.warmup): off where it cannot help, on where it can, and its
children end with the command, however the command ends."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import spawn
from firefly_vlp.cli import warmup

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
    """An empty kernel cache (``NUMBA_CACHE_DIR``), the warm-up not turned off, two cores."""
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    monkeypatch.delenv(warmup.ENVIRONMENT, raising=False)
    monkeypatch.setattr(warmup, "_cores", lambda: 2)
    return tmp_path


def test_off_on_one_core_with_one_method_with_the_variable_and_once_stamped(
    cold: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    started: list[list[str]] = []
    monkeypatch.setattr(warmup.subprocess, "Popen", lambda argv, **kw: started.append(argv))
    assert warmup.start(["firefly"], calibrated=True) is None  # nothing to do in the other order
    monkeypatch.setattr(warmup, "_cores", lambda: 1)
    assert warmup.start(METHODS, calibrated=True) is None
    monkeypatch.setattr(warmup, "_cores", lambda: 2)
    for value in ("0", "off", "no"):
        monkeypatch.setenv(warmup.ENVIRONMENT, value)
        assert warmup.start(METHODS, calibrated=True) is None
    assert started == []
    monkeypatch.delenv(warmup.ENVIRONMENT)
    assert warmup.start(METHODS, calibrated=True) is not None  # cold: a child, the others backwards
    assert len(started) == 1 and started[0][-2:] == ["--calibrated", "pso"]
    warmup.mark_warm([warmup._key("pso", True)])  # the first method's kernels the command compiles
    assert warmup.start(METHODS, calibrated=True) is None  # stamped for these sources
    assert warmup.start(METHODS, calibrated=False) is not None  # uncalibrated: not stamped
    assert warmup.start(["fusion", *METHODS], calibrated=True) is not None
    assert started[-1][-2:] == ["--calibrated", "firefly"]  # the stamped one left out
    (cold / "compiled_x").mkdir()
    (cold / "compiled_x" / "solve.k-1.py311.nbi").write_text("")
    warmup.mark_warm([warmup._key("pso", True)])  # stamped with one index file cached
    assert warmup.start(METHODS, calibrated=True) is None
    (cold / "compiled_x" / "solve.k-1.py311.nbi").unlink()  # a cache emptied by hand: cold again
    assert warmup.start(METHODS, calibrated=True) is not None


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

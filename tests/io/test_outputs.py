"""The output policy (io/outputs.py) under every command: nothing outside the output changes.

The property test builds, for each command, random files, folders and links around its output
(the output itself missing, a file, a folder of the user's, our own output, a link, an input, the
current folder ...), runs the command (in-process; ``emulate`` as a command of its own, ``live``
against an emulated Crazyflie on 127.0.0.1) and compares a hash of the whole tree before and
after: outside the output nothing may change, and the command succeeds exactly when the policy
says it may write there.
"""

from __future__ import annotations

import contextlib
import io
import os
import shutil
import signal
import stat
import subprocess
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import FIREFLY, spawn
from firefly_vlp.cli import main
from firefly_vlp.cli import simulate as cli_simulate
from firefly_vlp.io import load_flight, write_flight
from firefly_vlp.io.outputs import OUTPUT_MARKER, is_our_output, staged_folder
from firefly_vlp.simulate import scenario as scenario_module
from firefly_vlp.simulate.scenario import load_scenario
from firefly_vlp.sweep import store as sweep_store

FAST = "indirect-h-fast"
WAYPOINTS = "t_s,x_m,y_m,z_m\n0,1,1,0.2\n3,1,1,1.0\n7,1.4,1.2,1.2\n11,0.8,1.0,1.0\n14,1,1,0.2\n"
TINY = 'name = "tiny"\nflights = 2\n[trajectory]\nkind = "waypoints"\nfile = "wp.csv"\n'
#: A one-point sweep of the tiny scenario (run in this process: --workers 0).
SWEEP = f'scenario = "tiny.toml"\nmethods = ["{FAST}"]\n[parameters]\nflights = [1]\n'


@dataclass(frozen=True)
class Inputs:
    """A tiny simulated campaign written once per session: two flight folders, its scenario."""

    root: Path

    def copy_to(self, folder: Path) -> Path:
        shutil.copytree(self.root, folder / "in", symlinks=True)
        return folder / "in"


@pytest.fixture(scope="session")
def inputs(tmp_path_factory: pytest.TempPathFactory) -> Inputs:
    root = tmp_path_factory.mktemp("inputs") / "in"
    root.mkdir()
    (root / "wp.csv").write_text(WAYPOINTS)
    (root / "tiny.toml").write_text(TINY)
    (root / "sweep.toml").write_text(SWEEP)
    for log in load_scenario(str(root / "tiny.toml")).simulate(seed=3):
        write_flight(log, root / log.name)
    return Inputs(root)


def tree(root: Path) -> dict[str, tuple[object, ...]]:
    """Every path under ``root``: links by target, files by bytes and mode, folders by mode."""
    out: dict[str, tuple[object, ...]] = {}
    for folder, dirs, files in os.walk(root):
        for name in dirs + files:
            path = Path(folder) / name
            rel = path.relative_to(root).as_posix()
            info = path.lstat()
            if stat.S_ISLNK(info.st_mode):
                out[rel] = ("link", os.readlink(path))
            elif stat.S_ISREG(info.st_mode):
                out[rel] = ("file", path.read_bytes(), stat.S_IMODE(info.st_mode))
            elif stat.S_ISDIR(info.st_mode):
                out[rel] = ("dir", stat.S_IMODE(info.st_mode))
            else:
                out[rel] = ("other", stat.S_IFMT(info.st_mode))
    return out


def outside(snapshot: dict[str, tuple[object, ...]], output: str) -> dict[str, tuple[object, ...]]:
    return {k: v for k, v in snapshot.items() if k != output and not k.startswith(output + "/")}


# What the output path is before the command runs.
STATES = [
    "absent",
    "parent-missing",
    "empty-folder",
    "file",
    "user-folder",
    "our-output",
    "our-output-plus-user-file",
    "a-sweeps-grown-folder",
    "link-to-user-file",
    "link-to-user-folder",
    "dangling-link",
    "fifo",
    "the-input",
    "link-to-the-input",
    "holds-the-input",
    "the-current-folder",
]

#: Where live's URI goes in its argv (the emulator's port is known once it is started).
URI = "{uri}"
LIVE = ["live", "--uri", URI, "--method", FAST]
#: command -> (kind of output, argv builder(in folder, output), the input an output may not be)
COMMANDS = {
    "convert": ("folder", lambda i, o: ["convert", f"{i}/tiny-1", o], "tiny-1"),
    "locate": ("file", lambda i, o: ["locate", f"{i}/tiny-1", "--method", FAST, "--out", o], "tiny-1"),
    "calibrate": ("file", lambda i, o: ["calibrate", f"{i}/tiny-1", "--out", o], "tiny-1"),
    "evaluate-out": (
        "folder",
        lambda i, o: ["evaluate", f"{i}/tiny-1", "--method", FAST, "--out", o],
        "tiny-1",
    ),
    "evaluate-report": (
        "folder",
        lambda i, o: ["evaluate", f"{i}/tiny-1", "--method", FAST, "--report", o, "--quiet"],
        "tiny-1",
    ),
    "simulate": ("folder", lambda i, o: ["simulate", "--scenario", f"{i}/tiny.toml", "--out", o], "wp.csv"),
    "bounds": (
        "folder",
        lambda i, o: (
            ["bounds", "--scenario", f"{i}/tiny.toml", "--height", "1.5", "--grid-step", "0.5", "--out", o]
        ),
        "tiny.toml",
    ),
    # A sweep's folder: made new, our own output replaced, or a sweep's own resumed in place.
    "sweep": (
        "folder",
        lambda i, o: ["sweep", f"{i}/sweep.toml", "--out", o, "--workers", "0", "--quiet"],
        "sweep.toml",
    ),
    # demo reads no file of in/ (no real flights here): in/tiny-1 is just our output to it.
    "demo": ("folder", lambda i, o: ["demo", "--flights", "2", "--quiet", "--out", o], None),
    # live against an emulated Crazyflie on 127.0.0.1 (in this process, started and stopped by
    # the example), its room from in/tiny-1; emulate as the command of its own a user runs,
    # stopped with Ctrl-C once it serves (its --extpos-out is written on exit).
    "live": (
        "file",
        lambda i, o: [*LIVE, "--out", o, "--testbed", f"{i}/tiny-1", "--idle-stop", "1"],
        "tiny-1",
    ),
    "emulate": (
        "file",
        lambda i, o: ["emulate", f"{i}/tiny-1", "--port", "0", "--speed", "50", "--extpos-out", o],
        "tiny-1",
    ),
}

#: Fewer examples where a successful run renders figures or simulates.
EXAMPLES = {
    "evaluate-report": 5,
    "bounds": 5,
    "demo": 6,
    "simulate": 10,
    "sweep": 10,
    "live": 8,
    "emulate": 6,
}


def prepare(root: Path, state: str, kind: str, siblings: list[tuple[str, str]], source: str | None) -> str:
    """Build the tree for one example under ``root`` (cwd: root/work); the output's path,
    relative to ``root``."""
    work = root / "work"
    work.mkdir()
    (root / "elsewhere").mkdir()
    (root / "elsewhere" / "precious.txt").write_text("mine")
    (root / "elsewhere" / "folder").mkdir()
    (root / "elsewhere" / "folder" / "thesis.tex").write_text("mine too")
    for name, what in siblings:
        path = work / name
        if path.exists():
            continue
        if what == "file":
            path.write_text(f"sibling {name}")
        else:
            path.mkdir()
            (path / "inside.txt").write_text("x")
    if state == "parent-missing":
        return "work/no-such-folder/out"
    source = source or "tiny-1"
    if state == "the-input":
        return f"in/{source}"
    if state == "holds-the-input":
        return "in"
    if state == "the-current-folder":
        return "work"
    out = work / "out"
    if state == "empty-folder":
        out.mkdir()
    elif state == "file":
        out.write_text("a file of the user's")
    elif state == "user-folder":
        out.mkdir()
        (out / "notes.md").write_text("mine")
    elif state in ("our-output", "our-output-plus-user-file"):
        with staged_folder(out) as tmp:
            (tmp / "old.csv").write_text("from an earlier run")
        if state == "our-output-plus-user-file":
            (out / "added.txt").write_text("the user's")
    elif state == "a-sweeps-grown-folder":  # ours, grown after it was made: what a sweep resumes
        with staged_folder(out, grows=sweep_store.GROWS) as tmp:
            (tmp / sweep_store.POINTS_DIR).mkdir()
            (tmp / sweep_store.MANIFEST).write_text("{}")
        (out / sweep_store.POINTS_DIR / "0123456789abcdef0123.json").write_text('{"rows": []}')
        (out / "results.csv").write_text("from an earlier run")
    elif state == "link-to-user-file":
        out.symlink_to(root / "elsewhere" / "precious.txt")
    elif state == "link-to-user-folder":
        out.symlink_to(root / "elsewhere" / "folder")
    elif state == "dangling-link":
        out.symlink_to(root / "elsewhere" / "nothing")
    elif state == "fifo":
        os.mkfifo(out)
    elif state == "link-to-the-input":
        out.symlink_to(root / "in" / source)
    return "work/out"


def may_write(state: str, kind: str, force: bool, source: str | None) -> bool:
    """The policy of io/outputs.py, restated."""
    if state in ("parent-missing", "the-current-folder", "fifo"):
        return False
    if state in ("the-input", "link-to-the-input", "holds-the-input"):
        if source is not None:
            return False  # never an input, nor a link to one, nor a folder holding one
        # demo reads none of in/: in/tiny-1 is our output, in/ a folder of the user's
        state = {"the-input": "our-output", "holds-the-input": "user-folder"}.get(state, "link")
    is_file = state in ("file", "the-input") and (source or "").endswith((".toml", ".csv"))
    folders = ("empty-folder", "user-folder", "our-output", "our-output-plus-user-file")
    if kind == "file" and state in (*folders, "a-sweeps-grown-folder"):
        return False  # a file never replaces a folder
    if kind == "folder" and (state == "file" or is_file):
        return False  # nor a folder a file
    if state in ("absent", "empty-folder", "our-output", "a-sweeps-grown-folder"):
        return True
    return force


@contextlib.contextmanager
def inside(folder: Path) -> Iterator[None]:
    old = os.getcwd()
    os.chdir(folder)
    try:
        yield
    finally:
        os.chdir(old)


@contextlib.contextmanager
def quick_demo(monkeypatch_env: dict[str, str], scenario: str) -> Iterator[None]:
    """``demo`` on the tiny scenario with the fast method only, no real flights."""
    # The CLI imports the scenario module where a command needs it: patch it there.
    saved_load, saved_methods = scenario_module.load_scenario, cli_simulate.METHODS
    saved_env = {k: os.environ.get(k) for k in monkeypatch_env}
    scenario_module.load_scenario = lambda name: load_scenario(scenario)  # type: ignore[assignment]
    cli_simulate.METHODS = {FAST: cli_simulate.METHODS[FAST]}  # type: ignore[assignment]
    os.environ.update(monkeypatch_env)
    try:
        yield
    finally:
        scenario_module.load_scenario, cli_simulate.METHODS = saved_load, saved_methods  # type: ignore[assignment]
        for k, v in saved_env.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


siblings = st.lists(
    st.tuples(
        st.sampled_from(["a", "b.csv", "notes", ".hidden", ".out.tmp-x", "out-2"]),
        st.sampled_from(["file", "folder"]),
    ),
    max_size=4,
)


def run_example(inputs: Inputs, command: str, state: str, force: bool, around: list[tuple[str, str]]) -> None:
    kind, argv_of, source = COMMANDS[command]
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        in_folder = inputs.copy_to(root)
        output = prepare(root, state, kind, around, source)
        before = tree(root)
        argv = argv_of(str(in_folder), str(root / output)) + (["--force"] if force else [])
        if command == "emulate":
            status, out, err = run_emulate(argv, root / "work")
        else:
            status, out, err = run_in_process(command, argv, root, in_folder)
        after = tree(root)
        expected = may_write(state, kind, force, source)
        assert status in (0, 2), err.getvalue()
        assert outside(after, output) == outside(before, output), (state, force, err.getvalue())
        if not expected:
            assert status == 2, (state, force, out.getvalue())
            assert after == before
            lines = err.getvalue().splitlines()
            assert len(lines) == 1 and lines[0].startswith("firefly: error: "), lines
            return
        assert status == 0, (state, force, err.getvalue())
        written = root / output
        assert not written.is_symlink()
        if kind == "file":
            assert written.is_file() and stat.S_IMODE(written.stat().st_mode) == 0o666 & ~_umask()
        else:
            assert (written / OUTPUT_MARKER).is_file()
            assert stat.S_IMODE(written.stat().st_mode) == 0o777 & ~_umask()


def run_in_process(
    command: str, argv: list[str], root: Path, in_folder: Path
) -> tuple[int, io.StringIO, io.StringIO]:
    """``cli.main(argv)`` in ``root/work``: exit status, stdout, stderr.  ``live`` gets an
    emulated Crazyflie serving in/tiny-1 on 127.0.0.1 for the run."""
    out, err = io.StringIO(), io.StringIO()
    demo = quick_demo({"FIREFLY_FLIGHTS_DIR": str(root / "no-flights")}, str(in_folder / "tiny.toml"))
    with contextlib.ExitStack() as stack:
        if command == "live":
            from firefly_vlp.live.emulator import Emulator, logged_flight

            emulator = Emulator(logged_flight(load_flight(in_folder / "tiny-1")), speed=20.0)
            emulator.start()
            stack.callback(emulator.stop)
            argv = [emulator.uri if a == URI else a for a in argv]
        stack.enter_context(inside(root / "work"))
        stack.enter_context(contextlib.redirect_stdout(out))
        stack.enter_context(contextlib.redirect_stderr(err))
        stack.enter_context(demo if command == "demo" else contextlib.nullcontext())
        status = main(argv)
    return status, out, err


def run_emulate(argv: list[str], work: Path) -> tuple[int, io.StringIO, io.StringIO]:
    """``firefly emulate`` as a command of its own (:func:`conftest.spawn`: it cannot outlive
    the test run), stopped with Ctrl-C once it serves: exit status, stdout, stderr."""
    process = spawn([*FIREFLY, *argv], cwd=work, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert process.stdout is not None
    first = process.stdout.readline()  # "emulating ... on udp://127.0.0.1:PORT ...", or EOF on a refusal
    if " on udp://" in first:
        process.send_signal(signal.SIGINT)
    rest, err = process.communicate(timeout=120)
    return process.returncode, io.StringIO(first + rest), io.StringIO(err)


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


@pytest.mark.parametrize("command", list(COMMANDS))
def test_nothing_outside_the_output_changes(command: str, inputs: Inputs) -> None:
    if command in ("live", "emulate"):
        pytest.importorskip(
            "cflib", reason="live and emulate need cflib: pip install 'firefly-vlp[crazyflie]'"
        )

    @settings(
        max_examples=EXAMPLES.get(command, 20),
        deadline=None,
        suppress_health_check=[HealthCheck.too_slow],
        database=None,
    )
    @given(state=st.sampled_from(STATES), force=st.booleans(), around=siblings)
    def check(state: str, force: bool, around: list[tuple[str, str]]) -> None:
        run_example(inputs, command, state, force, around)

    check()


@pytest.mark.parametrize("state", STATES)
def test_every_state_once_for_a_file_and_a_folder_output(state: str, inputs: Inputs) -> None:
    # The examples above are random: each state is also run once, forced and not.
    for command in ("locate", "convert"):
        for force in (False, True):
            run_example(inputs, command, state, force, [])


@pytest.mark.parametrize("force", [False, True])
def test_a_sweeps_own_folder_is_resumed_in_place(force: bool, inputs: Inputs) -> None:
    # The random examples may not draw it: a sweep's folder, grown since it was made, resumed.
    run_example(inputs, "sweep", "a-sweeps-grown-folder", force, [("b.csv", "file")])


def test_an_output_that_grows_stays_ours_only_where_its_patterns_say(tmp_path: Path) -> None:
    out = tmp_path / "out"
    with staged_folder(out, grows=["points/*.json"]) as tmp:
        (tmp / "points").mkdir()
    assert is_our_output(out)
    (out / "points" / "a1.json").write_text("{}")  # what it adds as it runs: still ours
    assert is_our_output(out)
    for added in ("points/sub/a2.json", "points/a3.txt", "a4.json"):  # anything else: the user's
        path = out / added
        path.parent.mkdir(exist_ok=True)
        path.write_text("mine")
        assert not is_our_output(out), added
        path.unlink()
    assert not is_our_output(out)  # a folder points/sub is not what it adds either
    (out / "points" / "sub").rmdir()
    assert is_our_output(out)

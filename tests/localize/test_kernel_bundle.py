"""The prebuilt kernel bundle (localize.compiled.bundle): current for today's kernels, loaded by a
fresh process on an empty cache without compiling, and refused, the kernel compiled with the
same bits, where it was built from other sources or for a CPU this host is not."""

from __future__ import annotations

import json
import os
import sys
import zipfile
from pathlib import Path
from typing import Any

import pytest

from conftest import run_command
from firefly_vlp.cli import warmup, warmup_kernels
from firefly_vlp.localize.compiled import build_bundle, bundle

#: The simulator's channel (the one forward model, compiled): the kernel compiled in these tests
#: (about a second), its file's digest changed in a bundle "for other sources".
CHANNEL_FILE = "simulate/compiled.py"

#: (In a fresh process.)  Call the listed kernels (``all``) or the simulator's channel on fixed
#: poses (``channel``) and print what numba compiled and the channel's output bytes.
_PROBE = """
import hashlib, json, sys
import numpy as np
from numba.core import event
from firefly_vlp.cli import warmup_kernels

compiled = []

class Compiles(event.Listener):
    def on_start(self, ev):
        compiled.append(ev.data["dispatcher"].py_func.__qualname__)

    def on_end(self, ev):
        pass

event.register("numba:compile", Compiles())
out = {}
if sys.argv[1] == "all":
    entries = warmup_kernels.order(warmup_kernels.jobs())
    hits = 0
    for entry in entries:
        dispatcher, sig = warmup_kernels.resolve(entry)
        dispatcher.compile(sig)
        hits += dispatcher.stats.cache_hits[sig]
    out["entries"], out["hits"] = len(entries), hits
else:
    from firefly_vlp.simulate.compiled import channel_powers
    from firefly_vlp.testbed import Testbed

    rng = np.random.default_rng(3)
    position = rng.uniform([0.0, 0.0, 0.2], [2.0, 2.0, 1.6], (500, 3))
    attitude = rng.normal(0.0, 0.2, (500, 3))
    powers = channel_powers(Testbed.paper(), position, attitude)
    out["digest"] = hashlib.sha256(powers.tobytes()).hexdigest()
out["compiled"] = compiled
print(json.dumps(out))
"""


def _probe(what: str, cache: Path, bundle_file: str | None = None) -> dict[str, Any]:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache), warmup.ENVIRONMENT: "0"}
    env.pop(bundle.ENVIRONMENT, None)
    if bundle_file is not None:
        env[bundle.ENVIRONMENT] = bundle_file
    done = run_command([sys.executable, "-c", _PROBE, what], timeout_s=300.0, env=env)
    assert done.returncode == 0, done.stderr
    return dict(json.loads(done.stdout))


def _shipped() -> dict[str, Any]:
    manifest = bundle.read_manifest(bundle.BUNDLE)
    assert manifest is not None, f"no kernel bundle: build it with `python -m {build_bundle.MODULE}`"
    built, here = manifest.get("built_with", {}), bundle.built_with()
    if built != here:
        other = {key: (built.get(key), value) for key, value in here.items() if built.get(key) != value}
        pytest.skip(f"the bundle was built with other versions (bundle, here): {other}; it serves none here")
    return manifest


def _tampered(tmp_path: Path, change: Any, broken: str = "") -> Path:
    """A copy of the shipped bundle whose manifest ``change(manifest)`` edited, and whose member
    ``broken`` (if any) is cut short."""
    path = tmp_path / "kernels.zip"
    with zipfile.ZipFile(bundle.BUNDLE) as original, zipfile.ZipFile(path, "w") as copy:
        for info in original.infolist():
            data = original.read(info)
            if info.filename == bundle.MANIFEST:
                manifest = json.loads(data)
                change(manifest)
                data = json.dumps(manifest).encode()
            if info.filename == broken:
                data = data[: len(data) // 2]
            copy.writestr(info, data)
    return path


def test_the_bundle_is_built_from_todays_kernels_and_list() -> None:
    _shipped()
    assert build_bundle.problems() == [], f"rebuild it: `python -m {build_bundle.MODULE}`"


def test_a_fresh_process_on_an_empty_cache_loads_every_kernel_and_compiles_none(tmp_path: Path) -> None:
    _shipped()
    if bundle.refusal() is not None:
        pytest.skip(f"the bundle is refused here: {bundle.refusal()}")
    found = _probe("all", tmp_path)
    assert found["compiled"] == [], "compiled although the bundle holds them: is it current?"
    assert found["hits"] == found["entries"] >= 20
    assert list(tmp_path.rglob("*.nb[ic]")) == []  # the bundle's code is not written to the cache


def test_a_kernel_from_other_sources_or_unreadable_is_compiled_to_the_same_bits(tmp_path: Path) -> None:
    manifest = _shipped()
    if bundle.refusal() is not None:
        pytest.skip(f"the bundle is refused here: {bundle.refusal()}")
    assert manifest["sources"][CHANNEL_FILE]

    def edit(manifest: dict[str, Any]) -> None:
        manifest["sources"][CHANNEL_FILE] = "0" * 64

    (member,) = [k["member"] for k in manifest["kernels"] if k["function"].endswith("._channel_powers")]
    other = _tampered(tmp_path, edit)
    (tmp_path / "broken").mkdir()
    broken = _tampered(tmp_path / "broken", lambda manifest: None, broken=member)
    served = _probe("channel", tmp_path / "served")
    compiled = _probe("channel", tmp_path / "compiled", str(other))
    unreadable = _probe("channel", tmp_path / "unreadable", str(broken))
    assert served["compiled"] == []  # from the bundle: built for its portable target
    for found in (compiled, unreadable):
        assert found["compiled"][0] == "_channel_powers"  # refused: compiled here, as before (and
        # the functions numba compiles inside it: numpy's, the channel's)
        assert found["digest"] == served["digest"]  # the same bits
    assert list((tmp_path / "compiled").rglob("*.nbi"))  # and cached on disk as before


def test_a_bundle_is_refused_for_other_versions_a_cpu_it_lacks_or_a_broken_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    manifest = _shipped()
    import llvmlite.binding as ll

    lacking = sorted(name for name, present in ll.get_host_cpu_features().items() if not present)
    assert lacking  # (every CPU lacks some feature LLVM knows)
    cases = {  # what is changed: what the refusal names
        lacking[0]: lambda m: m["target"].update(features=m["target"]["features"] + f",+{lacking[0]}"),
        "numba": lambda m: m["built_with"].update(numba="0.1.0"),
        "numba_settings": lambda m: m["built_with"]["numba_settings"].update(OPT="0"),
    }
    jobs = warmup_kernels.jobs()
    for name, change in cases.items():
        (tmp_path / name).mkdir()
        monkeypatch.setenv(bundle.ENVIRONMENT, str(_tampered(tmp_path / name, change)))
        assert name in str(bundle.refusal())
        assert warmup.to_compile(jobs) == warmup_kernels.order(jobs)  # the children compile all
    broken = tmp_path / "broken.zip"
    broken.write_bytes(b"not a zip")
    monkeypatch.setenv(bundle.ENVIRONMENT, str(broken))
    assert bundle.refusal() == "no bundle (or it cannot be read)"
    monkeypatch.setenv(bundle.ENVIRONMENT, "0")
    assert not bundle.serves(manifest["kernels"][0]["function"], tuple(manifest["kernels"][0]["args"]))


def test_the_warm_up_starts_no_child_for_kernels_the_bundle_serves(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    _shipped()
    if bundle.refusal() is not None:
        pytest.skip(f"the bundle is refused here: {bundle.refusal()}")
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))  # empty: nothing stamped
    monkeypatch.delenv(warmup.ENVIRONMENT, raising=False)
    monkeypatch.delenv(bundle.ENVIRONMENT, raising=False)
    monkeypatch.setattr(warmup, "_cores", lambda: 4)
    assert warmup.to_compile(warmup_kernels.jobs()) == []
    assert warmup.start(["firefly", "fusion"], calibrated=True, simulates=True) is None


def test_kernels_run_as_plain_python_with_numba_off(tmp_path: Path) -> None:
    """``NUMBA_DISABLE_JIT=1`` (numba's switch for debugging and coverage) gives plain functions,
    which the bundle leaves as they are: the kernels import and run."""
    code = (
        "import numpy as np\n"
        "from firefly_vlp.localize.fusion import kernels\n"
        "x = np.array([0.0, 0.0, 2.5, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]); cov = np.eye(9) * 0.01\n"
        "kernels.keep_in_room(x, cov, np.zeros(3), np.full(3, 2.0))\n"
        "print(type(kernels.keep_in_room).__name__, x[2] <= 2.0, x[5])\n"
    )
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1", "NUMBA_CACHE_DIR": str(tmp_path)}
    done = run_command([sys.executable, "-c", code], timeout_s=120, env=env)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["function", "True", "0.0"]

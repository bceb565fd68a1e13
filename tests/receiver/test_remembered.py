"""The receiver's measurements remembered on disk: the value read back is the value measured, to
the bit; a new key, new sources or a broken file measure again; the file is written whole."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest

from firefly_vlp.receiver import ChainParams, characterise, remembered
from firefly_vlp.receiver.characterise import receiver_view
from firefly_vlp.simulate.scenario import DECK_ELECTRONICS_STD_V
from firefly_vlp.testbed import Testbed


@pytest.fixture
def folder(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """An empty cache folder of our own (the kernels' cache folder, NUMBA_CACHE_DIR)."""
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    return tmp_path


def test_a_measurement_is_read_back_exactly_and_not_measured_again(folder: Path) -> None:
    calls = []

    def measure() -> tuple[float, ...]:
        calls.append(1)
        return (0.1 + 0.2, 1 / 3, 2.5e-05)

    first = remembered.remembered("m", ("key", 1), measure, characterise._row)
    again = remembered.remembered("m", ("key", 1), measure, characterise._row)
    assert first == again == (0.1 + 0.2, 1 / 3, 2.5e-05) and len(calls) == 1
    remembered.remembered("m", ("key", 2), measure, characterise._row)  # another key
    assert len(calls) == 2
    stored = json.loads((folder / remembered.FILE).read_text(encoding="ascii"))
    assert len(stored["entries"]) == 2 and not list(folder.glob("*.tmp"))


def test_new_sources_or_a_broken_file_measure_again(folder: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    calls = []

    def measure() -> float:
        calls.append(1)
        return 0.5

    remembered.remembered("m", (1,), measure, float)
    monkeypatch.setattr(remembered, "_SOURCES", ["other sources"])
    assert remembered.remembered("m", (1,), measure, float) == 0.5 and len(calls) == 2
    (folder / remembered.FILE).write_text("{not json", encoding="ascii")
    assert remembered.remembered("m", (1,), measure, float) == 0.5 and len(calls) == 3
    assert remembered.remembered("m", (1,), measure, float) == 0.5 and len(calls) == 3


def test_the_chains_crosstalk_and_floor_from_the_file_equal_the_measured(
    folder: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    chain = ChainParams.firmware()
    params = replace(chain, noise=replace(chain.noise, electronics_std_v=DECK_ELECTRONICS_STD_V))
    view = receiver_view(Testbed.paper())
    # The functions behind the in-memory caches, so that the second call reaches the file.
    measured = characterise._crosstalk.__wrapped__(params, view, 4)
    floor = characterise._dark_floor_w.__wrapped__(params, view, 1.0, 3)

    def no_chain(*args: object) -> None:
        raise AssertionError("measured again")

    monkeypatch.setattr(characterise, "demodulated_power", no_chain)
    assert characterise._crosstalk.__wrapped__(params, view, 4) == measured
    assert characterise._dark_floor_w.__wrapped__(params, view, 1.0, 3) == floor
    assert floor > 0 and measured[0][1] > 0
    with pytest.raises(AssertionError, match="measured again"):  # another chain is not in the file
        characterise._crosstalk.__wrapped__(ChainParams.coherent(), view, 4)


def test_afresh_measures_as_a_first_run_and_writes_nothing(folder: Path) -> None:
    calls = []

    def measure() -> float:
        calls.append(1)
        return 2.0

    remembered.remembered("m", (1,), measure, float)
    before = (folder / remembered.FILE).read_bytes()
    with remembered.afresh():
        assert remembered.remembered("m", (1,), measure, float) == 2.0
        remembered.remembered("m", (2,), measure, float)
    assert len(calls) == 3 and (folder / remembered.FILE).read_bytes() == before

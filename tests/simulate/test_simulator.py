"""One simulator, the receiver chosen by its type: the bytes of both receivers as they were before
the two simulators became one, and the typed choice through scenario files, the sweep and the CLI."""

from __future__ import annotations

import dataclasses
import hashlib
from pathlib import Path

import numpy as np
import pytest

from firefly_vlp.channel import received_power
from firefly_vlp.cli import main
from firefly_vlp.errors import InputError
from firefly_vlp.flight import PaperRoute
from firefly_vlp.log import FlightLog
from firefly_vlp.receiver import ChainParams
from firefly_vlp.simulate.compiled import channel_powers
from firefly_vlp.simulate.direct_readings import DirectReadings
from firefly_vlp.simulate.scenario import Scenario, load_scenario
from firefly_vlp.simulate.simulator import SimulationParams, simulate_flight, simulation_bytes
from firefly_vlp.sweep import load_sweep, point_scenario
from firefly_vlp.testbed import Testbed

STREAMS = ("power", "acceleration", "attitude", "barometer", "truth")

#: sha256 (first 16 hex digits) of each stream's times and values, recorded on main at b463f9e,
#: before the simulators became one: the full chain by ``Scenario.X().simulate(flights=1,
#: seed=S)``, the direct readings by the old ``synthetic_flight(testbed, default_rng(S),
#: SyntheticFlight(...))``.  A change that alters them must say why, and record them again.
RECORDED = {
    "chain, paper, seed 1": (
        "edc216fb76177327",
        "57f11ac0559b3b44",
        "c81ad4a5220db830",
        "2e983c5f147063f8",
        "07dfb10376fe5b0c",
    ),
    "chain, firefly-logs (true testbed), seed 3": (
        "98eebdf8bd3c742b",
        "c1fd1b65000a4989",
        "63f55d38da8f77c9",
        "9f9ef3e4346bc820",
        "6782b91241a15bab",
    ),
    "direct, paper, seed 0": (
        "b25050b14282c60d",
        "db8fa391638840db",
        "3fa2b3b8f8d5927b",
        "0345ad5ced65cf65",
        "cce2e3c993797a72",
    ),
    "direct, firefly-logs, log_std 0.1, seed 3": (
        "9d7d1cf9d690ec49",
        "4216495465b25e48",
        "a993e9a72e0cfce2",
        "377b9b3d404b19b7",
        "cce2e3c993797a72",
    ),
    "direct, paper, noiseless, seed 0": (
        "eedf6332d5081bb2",
        "5eeed73f5a86c7d5",
        "76355759069bff16",
        "743628f9dac8a04b",
        "cce2e3c993797a72",
    ),
}


def _digests(log: FlightLog) -> tuple[str, ...]:
    out = []
    for name in STREAMS:
        stream = getattr(log, name)
        h = hashlib.sha256(np.ascontiguousarray(stream.t_s, dtype=float).tobytes())
        h.update(np.ascontiguousarray(stream.values, dtype=float).tobytes())
        out.append(h.hexdigest()[:16])
    return tuple(out)


def _direct(testbed: Testbed, **readings: float) -> SimulationParams:
    return SimulationParams(testbed=testbed, receiver=DirectReadings(**readings))


def _simulated(case: str) -> FlightLog:
    if case == "chain, paper, seed 1":
        return Scenario.paper().simulate(flights=1, seed=1)[0]
    if case == "chain, firefly-logs (true testbed), seed 3":
        return Scenario.firefly_logs().simulate(flights=1, seed=3)[0]
    params = {
        "direct, paper, seed 0": (_direct(Testbed.paper()), 0),
        "direct, firefly-logs, log_std 0.1, seed 3": (_direct(Testbed.firefly_logs(), log_std=0.1), 3),
        "direct, paper, noiseless, seed 0": (_direct(Testbed.paper()).noiseless(), 0),
    }[case]
    return simulate_flight(params[0], PaperRoute(), np.random.default_rng(params[1]))


@pytest.mark.parametrize("case", sorted(RECORDED))
def test_both_receivers_give_the_bytes_the_two_simulators_gave(case: str) -> None:
    log = _simulated(case)
    assert log.takeoff_height_m == 0.2
    assert dict(zip(STREAMS, _digests(log), strict=True)) == dict(zip(STREAMS, RECORDED[case], strict=True))


def test_the_receiver_is_chosen_by_its_type_and_only_the_power_differs() -> None:
    """Same seed, same flight: the two receivers read the same motion and sensors."""
    chain = SimulationParams(testbed=Testbed.paper())
    assert isinstance(chain.receiver, ChainParams)
    direct = simulate_flight(_direct(Testbed.paper()), PaperRoute(), np.random.default_rng(0))
    full = simulate_flight(chain, PaperRoute(), np.random.default_rng(0))
    for name in STREAMS[1:]:
        assert getattr(direct, name) == getattr(full, name)
    assert np.median(np.diff(direct.power.t_s)) == pytest.approx(0.1)
    assert len(full.power) != len(direct.power)  # the chain's own epoch clock
    with pytest.raises(InputError, match="ChainParams or a DirectReadings"):
        SimulationParams(receiver="direct")  # type: ignore[arg-type]
    with pytest.raises(InputError, match="log_std >= 0"):
        DirectReadings(log_std=-0.1)
    # The direct receiver's work is one pose per reading, the chain's one per ADC sample.
    assert simulation_bytes(_direct(Testbed.paper()), [600.0]) < simulation_bytes(chain, [600.0]) / 2


def test_a_scenario_file_picks_the_direct_readings_by_its_preset(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "direct.toml"
    path.write_text('preset = "paper"\n[receiver]\npreset = "direct-readings"\nlog_std = 0.1\n')
    scenario = load_scenario(str(path))
    assert scenario.params.receiver == DirectReadings(log_std=0.1)
    # No chain: no floor, crosstalk or ceilings measured on it.
    noise = scenario.params.testbed.noise
    assert (noise.floor_w, noise.crosstalk, noise.saturation_w) == (0.0, (), ())
    (log,) = scenario.simulate(flights=1, seed=4)
    (trajectory,) = dataclasses.replace(scenario, flights=1).trajectories(4)
    rng = np.random.default_rng(4).spawn(1)[0]
    same = simulate_flight(_direct(Testbed.paper(), log_std=0.1), trajectory, rng, name=log.name)
    assert log == same
    # A chain's scenario refuses the direct receiver's fields, naming the key.
    (tmp_path / "wrong.toml").write_text('preset = "paper"\n[receiver]\nlog_std = 0.1\n')
    with pytest.raises(InputError, match=r"receiver: unknown key 'log_std'"):
        load_scenario(str(tmp_path / "wrong.toml"))
    # The CLI follows: simulate writes its flights, bounds refuses in one line.
    assert main(["simulate", "--scenario", str(path), "--flights", "1", "--out", str(tmp_path / "sim")]) == 0
    assert main(["bounds", "--scenario", str(path), "--height", "1.0", "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "reads the channel directly" in err
    assert not (tmp_path / "b").exists()


def test_a_sweep_grid_on_direct_readings_gets_distinct_frequency_ids(tmp_path: Path) -> None:
    (tmp_path / "base.toml").write_text('preset = "paper"\n[receiver]\npreset = "direct-readings"\n')
    (tmp_path / "sweep.toml").write_text(
        'scenario = "base.toml"\nmethods = ["firefly"]\n[parameters]\n"layout.grid" = [3]\n'
    )
    spec = load_sweep(tmp_path / "sweep.toml")
    testbed = point_scenario(spec, {"layout.grid": 3}, "test").params.testbed
    frequencies = [led.frequency_hz for led in testbed.leds]
    assert len(set(frequencies)) == 9 and min(frequencies) == 60.0


def test_the_compiled_channel_is_the_channels_forward_model() -> None:
    """The chain's channel at every ADC sample is the one forward model compiled: its bits for a
    level receiver; tilted, the last bits of numpy's einsum (the readings above stay the bytes
    recorded on main: a last-bit change of the light moves no ADC code there)."""
    rng = np.random.default_rng(0)
    for testbed in (Testbed.paper(), Testbed.ceiling()):
        position = rng.uniform(0.05, 1.0, (500, 3)) * np.asarray(testbed.room_m)
        attitude = np.column_stack([rng.normal(0.0, 0.2, (500, 2)), rng.uniform(-np.pi, np.pi, 500)])
        level = np.zeros((500, 3))
        assert (
            channel_powers(testbed, position, level).tobytes()
            == received_power(testbed, position, level).tobytes()
        )
        np.testing.assert_allclose(
            channel_powers(testbed, position, attitude),
            received_power(testbed, position, attitude),
            rtol=1e-13,
        )

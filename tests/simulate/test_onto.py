"""Light synthesised onto a real flight (firefly simulate --onto)."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np
import pytest

from firefly_vlp.analysis.evaluate import evaluate
from firefly_vlp.channel import received_power
from firefly_vlp.cli import main
from firefly_vlp.errors import InputError
from firefly_vlp.flight import PaperRoute
from firefly_vlp.io import read_flight, write_flight
from firefly_vlp.localize import METHODS
from firefly_vlp.log import FlightLog, Stream
from firefly_vlp.receiver import ChainParams, discrete_square_wave_gain
from firefly_vlp.simulate.direct_readings import DirectReadings
from firefly_vlp.simulate.onto import placement_shift_m, simulate_onto
from firefly_vlp.simulate.simulator import SimulationParams, simulate_flight
from firefly_vlp.testbed import Testbed

#: The paper's testbed read by the direct-readings receiver (no receiver chain).
PAPER_DIRECT = SimulationParams(testbed=Testbed.paper(), receiver=DirectReadings())


REPO_ROOT = Path(__file__).resolve().parents[2]


def same(a: Stream | None, b: Stream | None) -> bool:
    assert a is not None and b is not None
    return bool(np.array_equal(a.t_s, b.t_s) and np.array_equal(a.values, b.values))


def hover(position_m: tuple[float, float, float], attitude_rad: tuple[float, float, float]) -> FlightLog:
    """A 3 s hover at one pose, with a barometer and an attitude stream of its own."""
    t = np.arange(0.0, 3.0, 0.01)
    return FlightLog(
        name="hover",
        testbed=Testbed.paper(),
        truth=Stream(t, np.broadcast_to(position_m, (len(t), 3))),
        attitude=Stream(t, np.broadcast_to(attitude_rad, (len(t), 3))),
        barometer=Stream(t, 5.0 + 0.01 * np.sin(t)),
    )


def test_a_hover_reads_the_channel_at_its_placed_pose_through_the_ideal_chain() -> None:
    testbed = Testbed.paper()
    params = SimulationParams(testbed=testbed, receiver=ChainParams.ideal())
    log = hover((0.3, -0.4, 1.2), (0.05, -0.03, 0.4))
    onto = simulate_onto(log, params, np.random.default_rng(0))
    # Placed: the hover point over the LEDs' centre, its height kept.
    placed = np.array([*testbed.led_positions_m[:, :2].mean(axis=0), 1.2])
    assert np.allclose(onto.truth.values, placed, atol=1e-12)  # type: ignore[union-attr]
    expected = received_power(testbed, placed[None], np.array([[0.05, -0.03, 0.4]]))[0]
    sampling = params.receiver.sampling
    gain = discrete_square_wave_gain(
        sampling.sample_rate_hz / np.array([led.frequency_hz for led in testbed.leds])
    )
    assert onto.power is not None and len(onto.power) > 20
    np.testing.assert_allclose(
        onto.power.values / expected, np.broadcast_to(gain, onto.power.values.shape), rtol=1e-9
    )
    # Every other stream as logged; the new testbed.
    assert same(onto.barometer, log.barometer) and same(onto.attitude, log.attitude)
    assert onto.testbed == testbed


def test_the_true_attitude_is_the_motion_capture_s_when_there_is_one() -> None:
    params = SimulationParams(testbed=Testbed.paper(), receiver=ChainParams.ideal())
    log = hover((1.0, 1.0, 1.0), (0.0, 0.0, 0.0))
    tilted = Stream(log.truth.t_s, np.broadcast_to([0.2, 0.0, 0.0], (len(log.truth), 3)))  # type: ignore[union-attr]
    level = simulate_onto(log, params, np.random.default_rng(0)).power
    mocap = simulate_onto(
        dataclasses.replace(log, truth_attitude=tilted), params, np.random.default_rng(0)
    ).power
    assert level is not None and mocap is not None
    assert not np.allclose(level.values, mocap.values, rtol=1e-3)


def test_placement_centres_the_track_over_the_leds_and_refuses_a_track_too_big_for_the_room() -> None:
    flight = simulate_flight(PAPER_DIRECT, PaperRoute(), np.random.default_rng(2), name="synthetic")
    far = dataclasses.replace(
        flight, truth=Stream(flight.truth.t_s, flight.truth.values + np.array([5.0, -3.0, 0.0]))
    )  # type: ignore[union-attr]
    params = SimulationParams(testbed=Testbed.firefly_logs())
    shift = placement_shift_m(far, params)
    moved = far.truth.values + shift  # type: ignore[union-attr]
    centre = (moved.min(axis=0) + moved.max(axis=0)) / 2
    assert np.allclose(centre[:2], params.testbed.led_positions_m[:, :2].mean(axis=0))
    assert shift[2] == 0.0
    wide = Stream(flight.truth.t_s, flight.truth.values * np.array([4.0, 1.0, 1.0]))  # type: ignore[union-attr]
    with pytest.raises(InputError, match="outside the room"):
        simulate_onto(dataclasses.replace(flight, truth=wide), params, np.random.default_rng(0))
    with pytest.raises(InputError, match="has no truth stream"):
        simulate_onto(dataclasses.replace(flight, truth=None), params, np.random.default_rng(0))


def test_simulate_onto_through_the_cli_writes_one_canonical_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    flight = simulate_flight(PAPER_DIRECT, PaperRoute(), np.random.default_rng(4), name="synthetic")
    bare = write_flight(dataclasses.replace(flight, power=None), tmp_path / "bare")
    status = main(
        ["simulate", "--onto", str(bare), "--testbed", "paper", "--seed", "3", "--out", str(tmp_path / "lit")]
    )
    out, err = capsys.readouterr()
    assert status == 0, err
    assert "placed synthetic over testbed paper" in out
    lit = read_flight(tmp_path / "lit")
    assert lit.power is not None and same(lit.acceleration, flight.acceleration)
    # Same seed, same bytes.
    assert (
        main(
            [
                "simulate",
                "--onto",
                str(bare),
                "--testbed",
                "paper",
                "--seed",
                "3",
                "--out",
                str(tmp_path / "b"),
            ]
        )
        == 0
    )
    assert (tmp_path / "lit" / "power.csv").read_bytes() == (tmp_path / "b" / "power.csv").read_bytes()
    status = main(["simulate", "--onto", str(bare), "--scenario", "paper", "--out", str(tmp_path / "c")])
    _, err = capsys.readouterr()
    assert status == 2 and "takes --testbed" in err


@pytest.mark.slow
def test_every_method_runs_on_light_synthesised_onto_the_real_usd_flight(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = Path(os.environ.get("CRAZYFLIE_USD_DIR", str(REPO_ROOT / "../shared/data/crazyflie-usd")))
    if not (folder / "flow_carpet_log01").is_file():
        pytest.skip(f"Crazyflie uSD logs not found in {folder} (set CRAZYFLIE_USD_DIR)")
    out = tmp_path / "OUT"
    args = ["convert", str(folder / "flow_carpet_log01"), "--mocap", str(folder / "flow_carpet_mocap01.npy")]
    assert main([*args, str(out)]) == 0
    assert (
        main(["simulate", "--onto", str(out), "--testbed", "firefly-logs", "--out", str(tmp_path / "lit")])
        == 0
    )
    capsys.readouterr()
    lit = read_flight(tmp_path / "lit")
    assert lit.power is not None and lit.gyroscope is not None
    # A 25 s stretch of it keeps the test affordable (the evaluate command runs the whole flight).
    start = float(lit.power.t_s[0])
    part = lit.until(start + 25.0)
    result = evaluate([part], list(METHODS))
    assert list(result.summary["method"]) == list(METHODS)
    for method in METHODS:
        estimates = result.estimates[method][0]
        assert len(estimates) == len(part.power)  # type: ignore[arg-type]
        # (fusion waits on the pad for its first fix; the others fix from the first epoch)
        assert np.mean(np.isfinite(estimates.position_m[:, 0])) > 0.7, method
    # Every method scores inside the room; Firefly's fused height beats Indirect-H's sweep, as on
    # the paper's flights (measured on this stretch: 32 against 44 cm median).
    median = dict(zip(result.summary["method"], result.summary["median_m"], strict=True))
    assert all(np.isfinite(m) and m < 2.0 for m in median.values()), median
    assert median["firefly"] < median["indirect-h"], median

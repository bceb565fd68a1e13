"""The simulator end to end: determinism, scenario files, and logs the localizers read."""

from __future__ import annotations

import filecmp
from pathlib import Path

import numpy as np
import pytest

from firefly_vlp.analysis.evaluate import evaluate
from firefly_vlp.cli import main
from firefly_vlp.io import read_flight, testbed_toml, write_flight
from firefly_vlp.receiver import crosstalk, dark_floor_w, saturation_reading_w
from firefly_vlp.simulate.scenario import Scenario, load_scenario
from firefly_vlp.testbed import Testbed


def _folders_equal(a: Path, b: Path) -> bool:
    names = sorted(p.name for p in a.iterdir())
    if names != sorted(p.name for p in b.iterdir()):
        return False
    return all(filecmp.cmp(a / n, b / n, shallow=False) for n in names)


def test_same_seed_same_bytes_and_different_seeds_differ(tmp_path: Path) -> None:
    scenario = Scenario.paper()
    one, two, other = (scenario.simulate(flights=2, seed=s) for s in (5, 5, 6))
    for k, log in enumerate(one):
        write_flight(log, tmp_path / f"a{k}")
        write_flight(two[k], tmp_path / f"b{k}")
        write_flight(other[k], tmp_path / f"c{k}")
        assert _folders_equal(tmp_path / f"a{k}", tmp_path / f"b{k}")
        assert not _folders_equal(tmp_path / f"a{k}", tmp_path / f"c{k}")


def test_simulated_logs_look_like_the_real_ones() -> None:
    (log,) = Scenario.firefly_logs().simulate(flights=1, seed=3)
    rates = {name: 1 / np.median(np.diff(s.t_s)) for name, s in log.streams.items()}
    assert rates["power"] == pytest.approx(10, rel=0.05)
    assert rates["acceleration"] == pytest.approx(50, rel=0.05)
    assert rates["barometer"] == pytest.approx(20, rel=0.05)
    np.testing.assert_allclose(np.round(log.power.t_s * 1000), log.power.t_s * 1000, atol=1e-6)  # ms clock
    truth = log.truth.interpolate(log.power.t_s)
    flying = truth[:, 2] > 1.0
    # Readings of the same size as the real logs' (0.2-5 µW in flight).
    assert 0.1e-6 < np.median(log.power.values[flying]) < 5e-6
    assert log.takeoff_height_m == pytest.approx(0.2)


def test_simulated_campaign_is_localized_like_a_real_one(tmp_path: Path) -> None:
    args = [
        "simulate",
        "--scenario",
        "paper",
        "--flights",
        "2",
        "--seed",
        "1",
        "--out",
        str(tmp_path / "sim"),
    ]
    assert main(args) == 0
    folders = sorted(p for p in (tmp_path / "sim").iterdir() if p.is_dir())
    assert len(folders) == 2
    logs = [read_flight(f) for f in folders]
    result = evaluate(logs, ["firefly", "indirect-h-fast"])
    assert np.all(result.summary["mean_m"] < 0.5)
    out = tmp_path / "est.csv"
    assert main(["locate", str(folders[0]), "--method", "firefly", "--out", str(out)]) == 0
    assert out.read_text().startswith("t_s,x_m,y_m,z_m")


BAD_SCENARIOS = {
    "unknown-key": ("colour = 'red'\n", "unknown key 'colour'"),
    "wrong-unit": ("[receiver.sampling]\npause_ms = 20\n", "unknown key 'pause_ms'"),
    "wrong-type": ("[receiver.sampling]\npause_s = 'long'\n", "pause_s: expected a number"),
    "led-outside": (
        "[testbed]\npreset = 'paper'\nroom_m = [1.0, 1.0, 2.0]\n",
        "outside the room",
    ),
    "trajectory-outside": (
        "[trajectory]\nkind = 'waypoints'\nfile = 'wp.csv'\n",
        "trajectory",
    ),
    "bad-kind": ("[trajectory]\nkind = 'spiral'\n", "trajectory.kind"),
    "bad-preset": ("preset = 'moon'\n", "preset"),
}


@pytest.mark.parametrize("case", sorted(BAD_SCENARIOS))
def test_bad_scenario_files_get_one_line_naming_the_key(
    case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text, expected = BAD_SCENARIOS[case]
    (tmp_path / "wp.csv").write_text("t_s,x_m,y_m,z_m\n0,1,1,0.2\n3,1,1,1.0\n6,2.5,1,1.0\n9,1,1,0.2\n")
    path = tmp_path / "bad.toml"
    path.write_text(text)
    status = main(["simulate", "--scenario", str(path), "--flights", "1", "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert status == 2
    assert len(err.strip().splitlines()) == 1 and err.startswith("firefly: error:")
    assert expected in err
    assert not (tmp_path / "out").exists()


def test_a_scenario_file_with_every_noise_off_gives_clean_streams(tmp_path: Path) -> None:
    path = tmp_path / "quiet.toml"
    path.write_text("preset = 'firefly-logs'\nname = 'quiet'\n[noise]\nenabled = false\n")

    def barometer_spread(scenario: Scenario) -> float:
        (log,) = scenario.simulate(flights=1, seed=0)
        # The barometer minus the true height (the 20 Hz truth interpolated to its times).
        offset = log.barometer.values[:, 0] - log.truth.interpolate(log.barometer.t_s)[:, 2]
        return float(np.ptp(offset))

    # No noise, no drift, no propwash dip: a constant offset, to the truth's interpolation error.
    assert barometer_spread(load_scenario(str(path))) < 2e-3
    assert barometer_spread(Scenario.firefly_logs()) > 0.5


def test_evaluate_simulates_a_scenario_when_asked(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    args = [
        "evaluate",
        "--scenario",
        "paper",
        "--seed",
        "2",
        "--method",
        "indirect-h-fast",
        "--out",
        str(tmp_path),
    ]
    assert main(args) == 0
    summary = (tmp_path / "summary.csv").read_text().splitlines()
    assert summary[0].startswith("method,mean_m") and summary[1].startswith("indirect-h-fast,")
    assert "8 flight(s)" in capsys.readouterr().out
    assert main(["evaluate", "--method", "firefly"]) == 2
    assert main(["evaluate", "x.mat", "--scenario", "paper"]) == 2


def test_the_pad_reads_the_real_noise_floor_and_nothing_without_noise(tmp_path: Path) -> None:
    def pad_floor_w(scenario: Scenario) -> float:
        (log,) = scenario.simulate(flights=1, seed=0)
        t = log.power.t_s
        on_pad = (log.truth.interpolate(t)[:, 2] < 0.21) & (t < t[0] + 2.5)
        return float(log.power.values[on_pad].mean())

    # The real logs read 0.03-0.06 µW on the pad, where no LED is in view.
    assert 0.02e-6 < pad_floor_w(Scenario.firefly_logs()) < 0.08e-6
    quiet = tmp_path / "quiet.toml"
    quiet.write_text("preset = 'firefly-logs'\n[noise]\nenabled = false\n")
    assert pad_floor_w(load_scenario(str(quiet))) < 1e-9


def test_the_believed_noise_is_the_receivers_unless_the_testbed_states_it(tmp_path: Path) -> None:
    """The paper's table states no floor, crosstalk or ceilings: the scenario believes its
    receiver's.  A testbed that states them (the real logs', or a file's own) keeps them, unless
    the file brings a receiver of its own: then what the file does not state is measured on it."""
    paper = Scenario.paper().params
    assert paper.testbed.noise.floor_w == pytest.approx(dark_floor_w(paper.receiver, paper.testbed))
    assert paper.testbed.noise.crosstalk == crosstalk(paper.receiver, paper.testbed)
    assert paper.testbed.noise.saturation_w == saturation_reading_w(paper.receiver, paper.testbed)
    logs = Testbed.firefly_logs().noise
    files = {
        "room": 'preset = "firefly-logs"\n[testbed]\npreset = "firefly-logs"\nroom_m = [2.5, 2.5, 2.0]\n',
        "zero": 'preset = "paper"\n[testbed]\npreset = "paper"\n[testbed.noise]\ncrosstalk = '
        + str([[0.0] * 4] * 4)
        + "\n",
        "quiet": 'preset = "paper"\n[noise]\nenabled = false\n',
        "gain": 'preset = "firefly-logs"\n[receiver.amplifier]\ntransimpedance_ohm = 50000.0\n'
        + '[testbed]\npreset = "firefly-logs"\n[testbed.noise]\nfloor_w = 4e-8\n',
    }
    loaded = {}
    for name, text in files.items():
        (tmp_path / f"{name}.toml").write_text(text)
        loaded[name] = load_scenario(str(tmp_path / f"{name}.toml")).params.testbed.noise
    assert loaded["room"].floor_w == logs.floor_w and loaded["room"].crosstalk == logs.crosstalk
    assert loaded["room"].saturation_w == logs.saturation_w
    assert loaded["zero"].crosstalk == ((0.0,) * 4,) * 4  # stated: kept
    assert loaded["zero"].floor_w == paper.testbed.noise.floor_w  # not stated: the receiver's
    assert loaded["quiet"].floor_w == 0.0  # every noise source off: no floor; the window still leaks
    assert loaded["quiet"].crosstalk == paper.testbed.noise.crosstalk
    # The real logs' testbed with a receiver of half the gain: its ceilings double; the floor
    # the file states stays.
    assert loaded["gain"].floor_w == 4e-8
    np.testing.assert_allclose(loaded["gain"].saturation_w, 2 * np.array(logs.saturation_w), rtol=0.02)


def test_a_testbed_with_its_own_leds_drops_the_presets_per_led_noise() -> None:
    """The preset's crosstalk and ceilings describe its four LEDs: a table that gives its own
    LEDs (here three) does not inherit them, unless it states them too."""
    leds = [
        {"position_m": [0.5, 0.5, 0.0], "frequency_hz": 60.0, "pt_w": 1.0, "lambertian_order": 1.0},
        {"position_m": [1.5, 0.5, 0.0], "frequency_hz": 120.0, "pt_w": 1.0, "lambertian_order": 1.0},
        {"position_m": [1.0, 1.5, 0.0], "frequency_hz": 240.0, "pt_w": 1.0, "lambertian_order": 1.0},
    ]
    own = testbed_toml.testbed_from_table({"preset": "firefly-logs", "leds": leds})
    assert own.n_leds == 3 and own.noise.crosstalk == () and own.noise.saturation_w == ()
    assert own.noise.floor_w == Testbed.firefly_logs().noise.floor_w  # not per LED: kept
    stated = testbed_toml.testbed_from_table(
        {"preset": "firefly-logs", "leds": leds, "noise": {"saturation_w": [1e-5, 2e-5, 3e-5]}}
    )
    assert stated.noise.saturation_w == (1e-5, 2e-5, 3e-5)


def test_permuting_the_leds_permutes_their_ceilings_and_crosstalk() -> None:
    testbed = Testbed.firefly_logs()
    order = [2, 0, 3, 1]
    permuted = testbed.permuted(order).noise
    assert permuted.saturation_w == tuple(testbed.noise.saturation_w[i] for i in order)
    assert permuted.crosstalk[0][1] == testbed.noise.crosstalk[2][0]

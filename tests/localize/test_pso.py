"""The 3D PSO baseline: noiseless recovery, determinism, causality, invariances, held epochs.

On the paper's testbed (Lambertian order 14) the fitness Σ(H − Pr/Pt)² is a long, nearly flat
valley: the strongest LED dominates the sum and the weak ones, 10–1000 times fainter, barely
move it, so points decimetres from the truth score within rounding of it (a random search of
100 times the swarm's budget finds such points too).  The swarm finds that valley, not the
exact truth: noiseless epochs come back decimetres off, a larger swarm gets closer, and only a
well-conditioned channel (wide-beam LEDs, m = 1) gives centimetres with the defaults.
"""

from __future__ import annotations

import dataclasses
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from conftest import gapped_flight
from firefly_vlp.analysis.evaluate import flight_stats, score
from firefly_vlp.channel import received_power
from firefly_vlp.errors import InputError
from firefly_vlp.flight import PaperRoute
from firefly_vlp.localize.base import STATUS_HELD, STATUS_OK
from firefly_vlp.localize.pso import Pso, PsoParams, _raw_uniform, fitness, pso_fix, search_box
from firefly_vlp.log import FlightLog, Stream
from firefly_vlp.simulate.direct_readings import DirectReadings
from firefly_vlp.simulate.simulator import SimulationParams, simulate_flight
from firefly_vlp.testbed import Testbed

#: The paper's testbed read by the direct-readings receiver (no receiver chain).
PAPER_DIRECT = SimulationParams(testbed=Testbed.paper(), receiver=DirectReadings())


FLIGHTS = Path(
    os.environ.get("FIREFLY_FLIGHTS_DIR", Path(__file__).parents[2] / "../shared/data/firefly-flights")
)
PATHS = sorted(FLIGHTS.glob("logcurve_t*.mat")) if FLIGHTS.is_dir() else []
needs_flights = pytest.mark.skipif(
    len(PATHS) != 8, reason=f"the eight real Firefly logs are not in {FLIGHTS}"
)


def _positions(n: int, seed: int) -> np.ndarray:
    """Random positions well inside the paper's room, every LED in view."""
    return np.random.default_rng(seed).uniform([0.4, 0.4, 0.6], [1.6, 1.6, 1.8], size=(n, 3))


def _wide_beam(testbed: Testbed) -> Testbed:
    """The same room with Lambertian order 1 LEDs (60° half-power semi-angle)."""
    leds = tuple(dataclasses.replace(led, lambertian_order=1.0) for led in testbed.leds)
    return dataclasses.replace(testbed, leds=leds)


def _errors(testbed: Testbed, pos: np.ndarray, params: PsoParams) -> tuple[np.ndarray, np.ndarray]:
    """Position errors (n,) and fitness at the fix (n,) on noiseless level epochs at ``pos``."""
    power = received_power(testbed, pos)
    fix, evals = pso_fix(testbed, power, params, np.random.default_rng(params.seed))
    assert np.all(evals == params.n_particles * (params.iterations + 1))
    pt_w = np.array([led.pt_w for led in testbed.leds])
    f = fitness(testbed, fix[:, None, :], power / pt_w, testbed.noise.usable(power))[:, 0]
    return np.linalg.norm(fix - pos, axis=-1), f


def test_fitness_is_zero_at_the_truth_and_uses_every_gain_of_the_forward_model() -> None:
    testbed = Testbed.firefly_logs().with_led_gains((1.0, 0.8, 0.7, 0.6))  # read-out gain 4/π too
    pos = _positions(20, 0)
    power = received_power(testbed, pos)
    pt_w = np.array([led.pt_w for led in testbed.leds])
    usable = testbed.noise.usable(power)
    at_truth = fitness(testbed, pos[:, None, :], power / pt_w, usable)[:, 0]
    # Zero but for the rounding of eq. 1's pattern (the swarm's vectorised power is within
    # ~30 ulp of the channel's pow, so each H_i within ~1e-14 of it, relatively).
    scale = np.sum((power / pt_w) ** 2, axis=-1)
    assert np.all(at_truth <= 1e-26 * scale)
    moved = fitness(testbed, pos[:, None, :] + [0.01, 0.0, 0.0], power / pt_w, usable)[:, 0]
    assert np.all(moved > 1e-8 * scale)  # 1 cm off: a relative residual above 1e-4


def test_noiseless_epochs_in_a_well_conditioned_channel_come_back_within_centimetres() -> None:
    testbed = _wide_beam(Testbed.paper())
    pos = _positions(100, 1)
    err, _ = _errors(testbed, pos, PsoParams())
    assert np.median(err) < 0.01  # measured 0.8 cm
    assert np.percentile(err, 90) < 0.05  # measured 3.5 cm
    big, _ = _errors(testbed, pos, PsoParams(n_particles=2000))
    assert np.median(big) < 0.5 * np.median(err)  # measured 0.2 cm


def test_noiseless_level_epochs_on_the_paper_testbed_land_in_the_fitness_valley() -> None:
    testbed = Testbed.paper()
    pos = _positions(200, 4)
    err, f = _errors(testbed, pos, PsoParams())
    # Decimetres, not centimetres (the module docstring says why): measured median 0.29 m,
    # mean 0.41 m, a quarter of the epochs within 5 cm.
    assert np.median(err) < 0.40
    assert np.mean(err < 0.05) > 0.15
    # ... but the swarm does optimise: it beats a uniform random search of the same budget.
    lower, upper = search_box(testbed, PsoParams())
    draws = lower + (upper - lower) * np.random.default_rng(5).random((len(pos), 200 * 21, 3))
    power = received_power(testbed, pos)
    pt_w = np.array([led.pt_w for led in testbed.leds])
    random_best = fitness(testbed, draws, power / pt_w, testbed.noise.usable(power)).min(-1)
    assert np.mean(f < random_best) > 0.9  # measured 0.95
    # A much larger swarm gets closer (measured median 0.22 m, mean 0.33 m).
    big_err, big_f = _errors(testbed, pos, PsoParams(n_particles=2000))
    assert np.median(big_err) < 0.85 * np.median(err)
    assert np.mean(big_err) < 0.9 * np.mean(err)
    assert np.median(big_f) < np.median(f)


def test_same_seed_same_bytes_other_seed_differs() -> None:
    log = simulate_flight(PAPER_DIRECT, PaperRoute(), np.random.default_rng(0))
    a = Pso().locate(log)
    b = Pso().locate(log)
    assert a.position_m.tobytes() == b.position_m.tobytes()
    c = Pso(params=PsoParams(seed=1)).locate(log)
    assert not np.array_equal(a.position_m, c.position_m)


def test_pso_is_causal() -> None:
    log = simulate_flight(PAPER_DIRECT, PaperRoute(), np.random.default_rng(0))
    full = Pso().locate(log)
    for cut in (0.25, 6.05, 11.3):
        part = Pso().locate(log.until(cut))
        n = len(part)
        assert n == np.sum(log.power.t_s <= cut)
        np.testing.assert_array_equal(part.position_m, full.position_m[:n])
        np.testing.assert_array_equal(part.status, full.status[:n])
        np.testing.assert_array_equal(part.evals, full.evals[:n])


def _permuted(log: FlightLog, order: list[int]) -> FlightLog:
    return dataclasses.replace(
        log, testbed=log.testbed.permuted(order), power=Stream(log.power.t_s, log.power.values[:, order])
    )


@pytest.mark.parametrize("order", [[3, 1, 0, 2], [1, 2, 3, 0]])
def test_permuting_leds_changes_nothing(order: list[int]) -> None:
    log = simulate_flight(PAPER_DIRECT, PaperRoute(), np.random.default_rng(7))
    est = Pso().locate(log)
    other = Pso().locate(_permuted(log, order))
    np.testing.assert_allclose(other.position_m, est.position_m, atol=1e-9)


def test_held_epochs_cost_nothing_and_leave_the_other_epochs_draws_alone() -> None:
    """PSO's side of the held-epoch rule (the rule itself: test_localize, for every method)."""
    log, gapped, t, gap = gapped_flight()
    est = Pso().locate(gapped)
    assert np.all(est.status[gap] == STATUS_HELD)
    assert np.all(est.evals[gap] == 0)
    # In the air (on the pad after landing the swarm's best explains no reading: held).
    fresh = (t >= 9.0) & (log.truth.latest(t)[:, 2] > 0.25)
    assert np.all(est.status[fresh] == STATUS_OK)
    assert np.all(est.evals[fresh] == 200 * 21)
    # The held epochs do not disturb the others: each epoch has its own draws.
    np.testing.assert_array_equal(est.position_m[fresh], Pso().locate(log).position_m[fresh])


def test_fixes_stay_in_the_box_above_the_leds() -> None:
    log = simulate_flight(PAPER_DIRECT, PaperRoute(), np.random.default_rng(3))
    est = Pso(params=PsoParams(n_particles=20, iterations=5)).locate(log)
    lower, upper = search_box(log.testbed, PsoParams())
    made = np.all(np.isfinite(est.position_m), axis=-1)  # on the pad the small swarm's are not
    assert made.mean() > 0.7
    assert np.all((est.position_m[made] >= lower) & (est.position_m[made] <= upper))
    assert lower[2] > log.testbed.led_positions_m[:, 2].max()


@pytest.mark.parametrize(
    "bad",
    [
        {"n_particles": 0},
        {"n_particles": 2.5},
        {"n_particles": True},
        {"iterations": -1},
        {"inertia": 1.0},
        {"inertia": -0.1},
        {"inertia": float("nan")},
        {"cognitive": -1.0},
        {"social": float("inf")},
        {"min_height_m": 0.0},
        {"seed": -1},
        {"seed": 1.5},
    ],
)
def test_bad_params_raise_input_error(bad: dict[str, Any]) -> None:
    with pytest.raises(InputError, match="pso"):
        PsoParams(**bad)


def test_no_room_above_the_leds_raises_input_error() -> None:
    paper = Testbed.paper()
    leds = tuple(dataclasses.replace(led, position_m=(*led.position_m[:2], 2.0)) for led in paper.leds)
    ceiling = dataclasses.replace(paper, leds=leds)
    with pytest.raises(InputError, match="no room above the LEDs"):
        pso_fix(ceiling, np.full((2, 4), 1e-6), PsoParams(), np.random.default_rng(0))


@needs_flights
@pytest.mark.slow
def test_real_flights_match_the_papers_pso_figure(real_logs: dict[str, FlightLog]) -> None:
    logs = list(real_logs.values())
    start = time.perf_counter()
    stats = [flight_stats(score(Pso().locate(log), log)) for log in logs]
    elapsed = time.perf_counter() - start
    macro_mean = float(np.mean([s["mean_m"] for s in stats]))
    # The paper: 94.54 cm.  Measured here: 84.6 cm (median 75.7, max 174.2), about 3 s.
    assert 0.70 <= macro_mean <= 1.10, (macro_mean, elapsed)


@pytest.mark.parametrize(
    "bit_generator",
    [np.random.PCG64, np.random.PCG64DXSM, np.random.Philox, np.random.SFC64, np.random.MT19937],
)
def test_the_swarms_draws_are_the_generators_own(bit_generator: type) -> None:
    """The swarm's uniform draws of each step (made in the kernel from a PCG64 state, else from
    raw 64-bit outputs drawn beforehand) equal ``Generator.random``'s, and leave the generator
    where it would have been."""
    from firefly_vlp.localize.compiled import pcg64
    from firefly_vlp.localize.compiled.swarm import draws

    shape = (3, 2, 5, 3)  # (steps, 2, particles, 3)
    ours = [np.random.Generator(bit_generator(seed)) for seed in (7, 8)]
    numpy_own = [np.random.Generator(bit_generator(seed)) for seed in (7, 8)]
    bits = [g.bit_generator for g in ours]
    pcg = bit_generator is np.random.PCG64
    states = pcg64.states_of(bits) if pcg else np.empty((0, 4), dtype=np.uint64)
    raw = np.empty((0, *shape), np.uint64) if pcg else np.stack([_raw_uniform(g, shape) for g in ours])
    units = np.empty((2, 3, 5))
    for e, generator in enumerate(numpy_own):
        for step, expected in enumerate(generator.random(shape)):
            draws(states, raw, e, step, units)
            np.testing.assert_array_equal(units, expected.transpose(0, 2, 1))
    if pcg:
        pcg64.set_states(bits, states)
    for mine, theirs in zip(ours, numpy_own, strict=True):
        np.testing.assert_array_equal(mine.random(4), theirs.random(4))


def test_the_compiled_pcg64_stream_is_numpys_and_keeps_the_buffered_half() -> None:
    """A long stream from states numpy's own generators made (spawned, one with a buffered 32-bit
    half), and each generator moved on by exactly the draws made."""
    from firefly_vlp.localize.compiled import pcg64
    from firefly_vlp.localize.compiled.swarm import draws

    ours, numpy_own = (np.random.default_rng(3).spawn(3) for _ in range(2))
    for g in (ours[1], numpy_own[1]):
        g.integers(0, 2**32, dtype=np.uint32)  # leaves half of a 64-bit output buffered
    bits = [g.bit_generator for g in ours]
    states = pcg64.states_of(bits)
    units = np.empty((2, 3, 400))
    for e, generator in enumerate(numpy_own):
        expected = generator.random((5, 2, 400, 3))
        for step in range(5):
            draws(states, np.empty((0, 5, 2, 400, 3), np.uint64), e, step, units)
            np.testing.assert_array_equal(units, expected[step].transpose(0, 2, 1))
    pcg64.set_states(bits, states)
    for mine, theirs in zip(ours, numpy_own, strict=True):
        assert mine.bit_generator.state == theirs.bit_generator.state
        mine_next, theirs_next = (g.integers(0, 2**32, 3, dtype=np.uint32) for g in (mine, theirs))
        np.testing.assert_array_equal(mine_next, theirs_next)

"""fusion-smoother: the RTS pass against a batch least-squares oracle, and its place in the registry."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from firefly_vlp.analysis.evaluate import evaluate, markdown_table
from firefly_vlp.errors import InputError
from firefly_vlp.flight import PaperRoute
from firefly_vlp.layout import height_range
from firefly_vlp.localize import FusionParams, get_localizer, is_causal, streaming_localizer
from firefly_vlp.localize.fusion import Fusion, FusionFilter, FusionStream, transition_matrix
from firefly_vlp.localize.smoother import rts_smooth
from firefly_vlp.localize.streaming import replay
from firefly_vlp.log import Stream
from firefly_vlp.simulate.direct_readings import DirectReadings
from firefly_vlp.simulate.simulator import SimulationParams, simulate_flight
from firefly_vlp.testbed import Testbed

#: The paper's testbed read by the direct-readings receiver (no receiver chain).
PAPER_DIRECT = SimulationParams(testbed=Testbed.paper(), receiver=DirectReadings())


def _kalman(f, q, h, r, x0, p0, y):
    """A plain linear Kalman filter: priors and posteriors of every step."""
    n, d = len(y), len(x0)
    xp, pp, xs, ps = (np.zeros((n, d)), np.zeros((n, d, d)), np.zeros((n, d)), np.zeros((n, d, d)))
    x, p = x0, p0
    for k in range(n):
        if k:
            x, p = f @ x, f @ p @ f.T + q
        xp[k], pp[k] = x, p
        s = h @ p @ h.T + r
        gain = p @ h.T @ np.linalg.inv(s)
        x, p = x + gain @ (y[k] - h @ x), p - gain @ h @ p
        xs[k], ps[k] = x, p
    return xp, pp, xs, ps


def test_rts_is_the_batch_least_squares_solution_of_a_linear_gaussian_model() -> None:
    # A constant-velocity track observed in position: the smoothed states are the maximiser of
    # the joint Gaussian of all states given all observations, solved here in one linear system.
    rng = np.random.default_rng(1)
    n, dt = 30, 0.1
    f = np.array([[1.0, dt], [0.0, 1.0]])
    q = 0.3**2 * np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])
    h, r = np.array([[1.0, 0.0]]), np.array([[0.05**2]])
    x0, p0 = np.array([0.0, 1.0]), np.diag([0.5**2, 0.5**2])
    y = (np.arange(n) * dt + 0.05 * rng.standard_normal(n))[:, None]
    xp, pp, xs, ps = _kalman(f, q, h, r, x0, p0, y)
    x_s, p_s = rts_smooth(xp, pp, xs, ps, np.repeat(f[None], n, 0))
    # Oracle: information form over the stacked states.
    d = 2
    info = np.zeros((n * d, n * d))
    vec = np.zeros(n * d)
    qi, ri, p0i = np.linalg.inv(q), np.linalg.inv(r), np.linalg.inv(p0)
    info[:d, :d] += p0i
    vec[:d] += p0i @ x0
    for k in range(n):
        sk = slice(k * d, (k + 1) * d)
        info[sk, sk] += h.T @ ri @ h
        vec[sk] += (h.T @ ri @ y[k]).ravel()
        if k:
            sp = slice((k - 1) * d, k * d)
            info[sp, sp] += f.T @ qi @ f
            info[sk, sk] += qi
            info[sp, sk] -= f.T @ qi
            info[sk, sp] -= qi @ f
    oracle = np.linalg.solve(info, vec).reshape(n, d)
    cov = np.linalg.inv(info)
    np.testing.assert_allclose(x_s, oracle, atol=1e-9)
    for k in range(n):
        np.testing.assert_allclose(p_s[k], cov[k * d : (k + 1) * d, k * d : (k + 1) * d], atol=1e-12)
    # The last step is the filter's own; a break leaves the step before it filtered.
    np.testing.assert_allclose(x_s[-1], xs[-1])
    breaks = np.zeros(n, bool)
    breaks[10] = True
    x_b, _ = rts_smooth(xp, pp, xs, ps, np.repeat(f[None], n, 0), breaks)
    np.testing.assert_allclose(x_b[9], xs[9])
    np.testing.assert_allclose(x_b[10:], x_s[10:])


def test_fusion_transition_composes_over_time() -> None:
    # Why samples that only predict can be folded into the next prior.
    prm = FusionParams()
    composed = transition_matrix(0.013, prm) @ transition_matrix(0.021, prm)
    np.testing.assert_allclose(composed, transition_matrix(0.034, prm), atol=1e-15)


def test_the_filter_counts_the_decisions_the_smoother_does_not_cross() -> None:
    # A 2 s gap in the power stream: past max_coast_s, the next fix re-initialises the
    # horizontal state.
    log = simulate_flight(PAPER_DIRECT, PaperRoute(), np.random.default_rng(5))
    keep = (log.power.t_s < 10.0) | (log.power.t_s > 12.0)
    gapped = dataclasses.replace(log, power=Stream(log.power.t_s[keep], log.power.values[keep]))
    counts = []
    for run in (log, gapped):
        flt = FusionFilter(run.testbed, FusionParams(), run.takeoff_height_m)
        replay(run, FusionStream(Fusion(), run.testbed, flt))
        counts.append(flt.resets)
    assert counts[0] >= 1 and counts[1] == counts[0] + 1  # the first fix, then the one after the gap


def test_smoother_is_labelled_non_causal_and_does_not_stream() -> None:
    smoother = get_localizer("fusion-smoother")
    assert not is_causal(smoother) and is_causal(get_localizer("fusion"))
    with pytest.raises(InputError, match="not causal"):
        streaming_localizer(smoother, Testbed.paper())


@pytest.fixture(scope="module")
def flights():
    params = SimulationParams(testbed=Testbed.paper(), receiver=DirectReadings(log_std=0.3))
    rngs = [np.random.default_rng(s) for s in range(3)]
    return [simulate_flight(params, PaperRoute(), rng, name=f"s{k}") for k, rng in enumerate(rngs)]


def test_smoother_improves_on_the_filter_where_the_model_holds(flights) -> None:
    result = evaluate(flights, ["fusion", "fusion-smoother"])
    mean = result.summary.set_index("method")["mean_m"]
    assert mean["fusion-smoother"] < 0.95 * mean["fusion"]
    assert "| fusion-smoother (non-causal) |" in markdown_table(result)
    assert list(result.summary["causal"]) == [True, False]
    # Its last estimate is the filter's when nothing comes after it to smooth with.
    log = flights[0].until(float(flights[0].power.t_s[-1]))
    fusion = get_localizer("fusion").locate(log)
    smoothed = get_localizer("fusion-smoother").locate(log)
    np.testing.assert_allclose(smoothed.position_m[-1], fusion.position_m[-1], atol=1e-9)
    np.testing.assert_array_equal(smoothed.status, fusion.status)


def test_smoother_does_not_cross_the_room_bound(monkeypatch: pytest.MonkeyPatch) -> None:
    # A landing's impact integrated from the accelerometer (here 9 m/s² down over the last
    # second) takes the height below the floor: the filter brings it back into the room, a
    # truncation the model does not contain, and the pass stops there: the smoothed estimates
    # before it are those of the flight cut just before it (on t6 the pass across it took the
    # height 15-60 cm low over the last 15 s).
    log = simulate_flight(PAPER_DIRECT, PaperRoute(), np.random.default_rng(5))
    acc = log.acceleration
    values = acc.values.copy()
    values[acc.t_s > acc.t_s[-1] - 1.0, 2] -= 9.0
    hit = dataclasses.replace(log, acceleration=Stream(acc.t_s, values))
    low_z = height_range(hit.testbed, 0.01, "fusion")[0]
    # (Without the touch-down detector, which would put the drone back on its pad first.)
    off = {"use_touchdown_detector": False}
    below: list[float] = []  # the filter's times at which its height had gone below the floor
    keep = FusionFilter._keep_in_room

    def watched(self: FusionFilter) -> None:
        if self.x[2] < low_z:
            below.append(self._t)
        keep(self)

    monkeypatch.setattr(FusionFilter, "_keep_in_room", watched)
    estimates = get_localizer("fusion", **off).locate(hit)
    assert below  # the impact reached the floor
    first = int(np.searchsorted(estimates.t_s, below[0]))
    assert estimates.position_m[first, 2] > low_z  # truncated at the floor, not pinned to it
    monkeypatch.setattr(FusionFilter, "_keep_in_room", keep)
    full = get_localizer("fusion-smoother", **off).locate(hit).position_m
    cut = get_localizer("fusion-smoother", **off).locate(hit.until(below[0] - 1e-6)).position_m
    np.testing.assert_array_equal(full[:first], cut)

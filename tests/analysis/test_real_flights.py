"""The eight real Firefly flights: the figures the paper reports, reproduced causally."""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np
import pytest

from firefly_vlp.analysis.evaluate import LEAVE_ONE_OUT, evaluate
from firefly_vlp.io import read_firefly_mat
from firefly_vlp.localize import get_localizer, indirect_h_fix
from firefly_vlp.localize.indirect_h import IndirectHParams

FLIGHTS = Path(
    os.environ.get("FIREFLY_FLIGHTS_DIR", Path(__file__).parents[2] / "../shared/data/firefly-flights")
)
PATHS = sorted(FLIGHTS.glob("logcurve_t*.mat")) if FLIGHTS.is_dir() else []
needs_flights = pytest.mark.skipif(
    len(PATHS) != 8, reason=f"the eight real Firefly logs are not in {FLIGHTS}"
)


def _load(path: Path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # known trailing rows; tested in test_io
        return read_firefly_mat(path)


@pytest.fixture(scope="module")
def campaign(real_logs):
    logs = list(real_logs.values())
    return logs, evaluate(logs, ["firefly", "indirect-h"]).summary.set_index("method")


@needs_flights
@pytest.mark.slow
def test_indirect_h_matches_the_paper(campaign) -> None:
    _, summary = campaign
    assert 0.36 <= summary.loc["indirect-h", "mean_m"] <= 0.44  # paper: 40.01 cm


@needs_flights
@pytest.mark.slow
def test_causal_firefly_beats_the_papers_offline_figure(campaign) -> None:
    _, summary = campaign
    assert summary.loc["firefly", "mean_m"] <= 0.2319  # paper: 23.19 cm, with look-ahead filtering
    assert summary.loc["firefly", "height_mae_m"] < 0.14
    assert summary.loc["firefly", "mean_m"] < 0.7 * summary.loc["indirect-h", "mean_m"]


@needs_flights
@pytest.mark.slow
def test_fast_search_finds_the_exhaustive_height_with_far_fewer_evaluations(campaign) -> None:
    logs, _ = campaign
    for log in logs:
        power = log.power.values
        full, full_evals = indirect_h_fix(log.testbed, power)
        fast, fast_evals = indirect_h_fix(log.testbed, power, IndirectHParams(coarse_step_m=0.01))
        ok = np.isfinite(full[:, 2])
        agree = np.abs(fast[ok, 2] - full[ok, 2]) <= 0.001 + 1e-9
        assert agree.mean() >= 0.98, log.name
        assert full_evals.max() >= 5 * fast_evals.max()


@needs_flights
def test_real_flight_is_localized_causally() -> None:
    log = _load(PATHS[0])
    localizer = get_localizer("firefly")
    full = localizer.locate(log)
    cut = float(log.power.t_s[120])
    part = localizer.locate(log.until(cut))
    np.testing.assert_array_equal(part.position_m, full.position_m[: len(part)])


@pytest.fixture(scope="module")
def calibrated_campaign(real_logs):
    logs = list(real_logs.values())
    result = evaluate(logs, ["firefly", "fusion"], calibration=LEAVE_ONE_OUT)
    return result.summary.set_index("method")


@needs_flights
@pytest.mark.slow
def test_fusion_beats_firefly_and_the_papers_offline_figures(calibrated_campaign) -> None:
    """Leave-one-flight-out calibrated, causal: issue 5's targets are 16 cm mean and 35 cm max."""
    summary = calibrated_campaign
    assert summary.loc["fusion", "mean_m"] <= 0.16  # paper's Firefly, offline: 23.19 cm
    assert summary.loc["fusion", "max_m"] <= 0.35  # paper: 42.52 cm
    assert summary.loc["fusion", "mean_m"] < 0.85 * summary.loc["firefly", "mean_m"]
    assert summary.loc["fusion", "max_m"] < summary.loc["firefly", "max_m"]
    assert summary.loc["fusion", "height_mae_m"] < summary.loc["firefly", "height_mae_m"]

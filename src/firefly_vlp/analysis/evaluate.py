"""Scoring: errors against ground truth, per-flight statistics, the campaign table.

The error of an estimate is its 3D Euclidean distance to the ground truth linearly interpolated
to the estimate's time, counted only while the true height exceeds ``min_true_height_m``
(0.25 m, the paper's gate) and the truth covers that time.  A flight's statistics are the mean,
median, max and std of those errors plus the mean absolute height error; a campaign row
averages each statistic over flights (a macro mean), and the improvement of A over B is
(B − A) / B.  Each row also gives the availability, the share of epochs with an ``ok``
estimate (:mod:`firefly_vlp.localize.base`), and the epochs of each status.

An evaluation in which a flight has nothing to score (no truth at the estimates' times, a
truth always below the gate, or no method with a single fix) is refused with one line saying
which flight and why, rather than a table of NaN.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import pandas as pd

from firefly_vlp.analysis.calibrate import Calibration
from firefly_vlp.analysis.testbeds import (  # the calibration modes, here where evaluate takes them
    LEAVE_ONE_OUT,
    LEAVE_ONE_OUT_DIFFUSE,
    LEAVE_ONE_OUT_LAMBERTIAN,
    LEAVE_ONE_OUT_MODES,
    LEAVE_ONE_OUT_NAMES,
    LEAVE_ONE_OUT_PATTERN,
    LEAVE_ONE_OUT_PATTERN_DIFFUSE,
    calibrated_logs,
    calibration_mode,
    scored_logs,
    summary_label,
)
from firefly_vlp.errors import InputError
from firefly_vlp.localize import Estimates, Localizer, get_localizer
from firefly_vlp.localize.base import STATUS_DEGRADED, STATUS_HELD, STATUS_NONE, fresh, is_causal
from firefly_vlp.log import FlightLog
from firefly_vlp.testbed import FloatArray

#: The paper's scoring gate on the true height (m, testbed frame).
MIN_TRUE_HEIGHT_M = 0.25


@dataclass(frozen=True)
class Errors:
    """Scored epochs of one flight: times (k,), signed errors estimate − truth (k, 3) m, and the
    epochs' places (k,) in the estimates scored; the 3D and height errors (k,) follow."""

    t_s: FloatArray
    error_xyz_m: FloatArray
    index: np.ndarray

    @cached_property
    def error_m(self) -> FloatArray:
        """3D errors (k,) m."""
        return np.linalg.norm(self.error_xyz_m, axis=-1)

    @property
    def height_error_m(self) -> FloatArray:
        """Signed height errors (k,) m, estimate − truth."""
        return self.error_xyz_m[:, 2]


def score(estimates: Estimates, log: FlightLog, min_true_height_m: float = MIN_TRUE_HEIGHT_M) -> Errors:
    """Errors of ``estimates`` against ``log``'s ground truth (see the module docstring)."""
    if log.truth is None:
        raise InputError(f"flight {log.name}: no ground truth to score against")
    t = estimates.t_s
    truth = log.truth.interpolate(t)
    inside = (t >= log.truth.t_s[0]) & (t <= log.truth.t_s[-1])
    keep = inside & (truth[:, 2] > min_true_height_m) & np.all(np.isfinite(estimates.position_m), -1)
    return Errors(
        t_s=t[keep], error_xyz_m=estimates.position_m[keep] - truth[keep], index=np.flatnonzero(keep)
    )


FLIGHT_COLUMNS = [
    "mean_m",
    "median_m",
    "max_m",
    "std_m",
    "height_mae_m",
    "evals_per_fix",
    "us_per_fix",
    "availability",
]


def flight_stats(errors: Errors) -> dict[str, float]:
    """Mean, median, max, std of the 3D error and the mean absolute height error (m)."""
    e = errors.error_m
    if len(e) == 0:
        nan = float("nan")
        return {"mean_m": nan, "median_m": nan, "max_m": nan, "std_m": nan, "height_mae_m": nan}
    return {
        "mean_m": float(e.mean()),
        "median_m": float(np.median(e)),
        "max_m": float(e.max()),
        "std_m": float(e.std()),
        "height_mae_m": float(np.abs(errors.height_error_m).mean()),
    }


@dataclass(frozen=True)
class CampaignResult:
    """``flights``: one row per flight and method; ``summary``: one row per method (macro means);
    each row's ``calibration`` says which calibration its method had
    (:func:`~firefly_vlp.analysis.testbeds.scored_logs`; the summary's: every flight's).

    ``logs`` are the flights as given (what every method's scoring shares: names, streams,
    truth); ``scored[method][k]`` is ``logs[k]`` in the testbed that method was scored in
    (calibrated, when a calibration ran: methods of different channel models are scored in
    different testbeds, :mod:`~firefly_vlp.analysis.testbeds`; methods of one calibration share
    the flight objects), and ``estimates[method][k]`` that method's estimates of it: what
    figures are drawn from (:meth:`scored_logs`).
    """

    flights: pd.DataFrame
    summary: pd.DataFrame
    logs: tuple[FlightLog, ...] = ()
    estimates: dict[str, list[Estimates]] = field(default_factory=dict)
    scored: dict[str, tuple[FlightLog, ...]] = field(default_factory=dict)

    def scored_logs(self, method: str) -> tuple[FlightLog, ...]:
        """The flights in the testbeds ``method`` was scored in (``logs`` where not recorded)."""
        return self.scored.get(method, self.logs)

    def testbed_groups(self) -> list[tuple[list[str], tuple[FlightLog, ...]]]:
        """The methods grouped by the testbeds they were scored in, with those flights, in the
        methods' order: one group when every method had the same calibration."""
        groups: list[tuple[list[str], tuple[FlightLog, ...]]] = []
        for method in self.estimates:
            flights = self.scored_logs(method)
            group = next((g for g in groups if g[1] is flights), None)
            if group is None:
                groups.append(([method], flights))
            else:
                group[0].append(method)
        return groups


def evaluate(
    logs: Sequence[FlightLog],
    methods: Iterable[str | Localizer] | str | Localizer,
    baseline: str = "indirect-h",
    calibration: Calibration | str | None = None,
    progress: Callable[[str], None] | None = None,
) -> CampaignResult:
    """Run every method on every flight, score, and build the paper's table.

    ``methods`` are registered names or configured localizers (:func:`get_localizer` with
    parameters), one or several; each is labelled in the tables by its ``name``, which must be
    unique; every flight needs a name of its own.  ``calibration``: the testbeds each method is
    scored in (:mod:`~firefly_vlp.analysis.testbeds`; ``LEAVE_ONE_OUT``: each flight calibrated on
    the others, each method in the channel model it assumes).  ``progress``, if given, is called with a short
    label after each flight and method is done (``len(logs) · len(methods)`` calls): the CLI draws
    a progress bar with it.
    """
    if not logs:
        raise InputError("no flights to evaluate")
    flight_names = [log.name for log in logs]
    twice = sorted({name for name in flight_names if flight_names.count(name) > 1})
    if twice:
        raise InputError(
            f"flights named {', '.join(map(repr, twice))} more than once: the tables could not tell "
            "them apart; give each flight its own name"
        )
    localizers = resolve_localizers(methods)
    names = [localizer.name for localizer in localizers]
    rows = []
    scored, labels = scored_logs(logs, calibration, localizers)
    estimates: dict[str, list[Estimates]] = {name: [] for name in names}
    for k, given in enumerate(logs):
        for name, localizer in zip(names, localizers, strict=True):
            log = scored[name][k]
            start = time.perf_counter()
            est = localizer.locate(log)
            elapsed = time.perf_counter() - start
            estimates[name].append(est)
            errors = score(est, log)
            if progress is not None:
                progress(f"{log.name} {name}")
            stats = flight_stats(errors)
            fixes = max(int(np.sum(fresh(est.status))), 1)
            rows.append(
                {
                    "method": name,
                    "flight": log.name,
                    **stats,
                    "evals_per_fix": est.evals_per_fix,
                    "us_per_fix": 1e6 * elapsed / fixes,
                    "availability": est.availability,
                    "n_scored": len(errors.error_m),
                    "n_degraded": int(np.sum(est.status == STATUS_DEGRADED)),
                    "n_held": int(np.sum(est.status == STATUS_HELD)),
                    "n_none": int(np.sum(est.status == STATUS_NONE)),
                    "causal": is_causal(localizer),
                    "calibration": labels[name][k],
                }
            )
        _check_scorable(given, rows[-len(names) :], [estimates[name][-1] for name in names])
    flights = pd.DataFrame(rows)
    summary = flights.groupby("method", sort=False)[FLIGHT_COLUMNS].mean().reset_index()
    # The time per fix is the median over flights: a method's first flight also loads its
    # compiled kernels (on a first run, compiles them: 40 ms a fix against 0.03 ms after).
    summary["us_per_fix"] = flights.groupby("method", sort=False)["us_per_fix"].median().to_numpy()
    summary["n_flights"] = flights.groupby("method", sort=False).size().to_numpy()
    summary["causal"] = flights.groupby("method", sort=False)["causal"].all().to_numpy()
    summary["calibration"] = [summary_label(labels[name]) for name in summary["method"]]
    if baseline in set(summary["method"]):
        base = float(summary.loc[summary["method"] == baseline, "mean_m"].iloc[0])
        summary[f"improvement_over_{baseline.replace('-', '_')}"] = (base - summary["mean_m"]) / base
    return CampaignResult(
        flights=flights, summary=summary, logs=tuple(logs), estimates=estimates, scored=scored
    )


def resolve_localizers(methods: Iterable[str | Localizer] | str | Localizer) -> list[Localizer]:
    """Localizers from registered names and/or configured localizers; their names unique."""
    single = isinstance(methods, str) or hasattr(methods, "locate")
    items: list[object] = [methods] if single else list(methods)  # type: ignore[arg-type]
    if not items:
        raise InputError("no methods to evaluate")
    localizers: list[Localizer] = []
    for m in items:
        if isinstance(m, str):
            localizers.append(get_localizer(m))
        elif isinstance(getattr(m, "name", None), str) and callable(getattr(m, "locate", None)):
            localizers.append(m)  # type: ignore[arg-type]
        else:
            raise InputError(f"not a method: {m!r} (give a registered name or a localizer)")
    names = [localizer.name for localizer in localizers]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        labels = ", ".join(map(repr, repeated))
        raise InputError(f"two methods are labelled {labels}: give each its own label")
    return localizers


def _check_scorable(log: FlightLog, rows: list[dict], estimates: list[Estimates]) -> None:
    """Refuse a flight no method could be scored on, saying why (InputError)."""
    if any(r["n_scored"] for r in rows):
        return
    assert log.truth is not None and log.power is not None  # score() has checked
    t, truth = log.power.t_s, log.truth
    overlap = (t >= truth.t_s[0]) & (t <= truth.t_s[-1])
    if not overlap.any():
        why = (
            f"its truth ({truth.t_s[0]:g}-{truth.t_s[-1]:g} s) never overlaps its power epochs "
            f"({t[0]:g}-{t[-1]:g} s)"
        )
    elif not (truth.interpolate(t[overlap])[:, 2] > MIN_TRUE_HEIGHT_M).any():
        why = f"its true height never exceeds the {MIN_TRUE_HEIGHT_M} m gate while there are power epochs"
    elif not any(fresh(e.status).any() for e in estimates):
        why = "no method made a single fix (no epoch with three usable readings above the noise floor)"
    else:
        why = "no estimate falls where the truth is above the gate"
    raise InputError(f"flight {log.name}: nothing to score: {why}")


def campaign_csv_texts(result: CampaignResult) -> dict[str, str]:
    """The campaign's tables as CSV text: ``{"summary.csv": …, "flights.csv": …}`` (6 digits)."""
    return {
        "summary.csv": result.summary.to_csv(index=False, float_format="%.6g"),
        "flights.csv": result.flights.to_csv(index=False, float_format="%.6g"),
    }


def method_label(row: pd.Series) -> str:
    """A table row's method name, marked "(non-causal)" where its estimates look ahead."""
    causal = row.get("causal", True)
    return str(row["method"]) if causal else f"{row['method']} (non-causal)"


def markdown_table(result: CampaignResult) -> str:
    """The summary as the paper's table, in cm, as Markdown."""
    s = result.summary
    improvement = [c for c in s.columns if c.startswith("improvement_over_")]
    header = ["method", "mean (cm)", "median (cm)", "max (cm)", "std (cm)", "height MAE (cm)"]
    header += ["evals/fix", "µs/fix"]
    if improvement:
        header.append(
            f"improvement over {improvement[0].removeprefix('improvement_over_').replace('_', '-')}"
        )
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for _, r in s.iterrows():
        cells = [method_label(r)]
        cells += [f"{100 * r[c]:.2f}" for c in ("mean_m", "median_m", "max_m", "std_m", "height_mae_m")]
        cells += [f"{r['evals_per_fix']:.0f}", f"{r['us_per_fix']:.0f}"]
        if improvement:
            cells.append(f"{round(100 * r[improvement[0]], 1) + 0.0:.1f} %")  # no "-0.0"
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


__all__ = [
    "FLIGHT_COLUMNS",
    "LEAVE_ONE_OUT",
    "LEAVE_ONE_OUT_DIFFUSE",
    "LEAVE_ONE_OUT_LAMBERTIAN",
    "LEAVE_ONE_OUT_MODES",
    "LEAVE_ONE_OUT_NAMES",
    "LEAVE_ONE_OUT_PATTERN",
    "LEAVE_ONE_OUT_PATTERN_DIFFUSE",
    "MIN_TRUE_HEIGHT_M",
    "CampaignResult",
    "Errors",
    "calibrated_logs",
    "calibration_mode",
    "campaign_csv_texts",
    "evaluate",
    "flight_stats",
    "markdown_table",
    "method_label",
    "resolve_localizers",
    "score",
]

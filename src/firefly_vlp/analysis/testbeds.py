"""The testbeds a campaign's methods are scored in: which calibration each method gets.

``calibration`` (of :func:`~firefly_vlp.analysis.evaluate.evaluate`; the CLI's ``--calibration``):

* ``None``: the flights as they are;
* a :class:`~firefly_vlp.analysis.calibrate.Calibration` (a CAL.toml): applied to every flight,
  each method given the fit of its own channel model where the file carries it (``firefly
  calibrate`` writes the Lambertian and the pattern + diffuse fits), else the file's one fit;
* :data:`LEAVE_ONE_OUT` (``loo``, the default of the demo and the benchmarks): each flight
  calibrated on all the others, never on itself, and **each method in the channel model its own
  estimator assumes** (:func:`~firefly_vlp.channel_models.channel_model`): the paper's methods
  (firefly, indirect-h, indirect-h-fast, pso) the paper's Lambertian eq. 1 (each LED's gain and
  order), fusion and fusion-smoother the pattern's shoulder and the diffuse term besides (channel
  ``led_pattern``, eq. 1b; what their barometer states need), each fold keeping that richer
  model only where it beats the Lambertian on the fold's own training flights (the residual
  spread at the true pose: :func:`fold_models`), else the Lambertian (and fusion's barometer
  states off with it);
* one model for every method: :data:`LEAVE_ONE_OUT_LAMBERTIAN` (``loo-lambertian``: what ``loo``
  was before it was per method), :data:`LEAVE_ONE_OUT_DIFFUSE` (``loo-diffuse``),
  :data:`LEAVE_ONE_OUT_PATTERN` (``loo-pattern``), :data:`LEAVE_ONE_OUT_PATTERN_DIFFUSE`
  (``loo-pattern-diffuse``).

Why per method: each estimator is scored on the model it inverts.  On the eight real flights
(``benchmarks/bench_height.py --part real``) the pattern + diffuse fit takes fusion from 14.26 to
12.39 cm mean, but Firefly from 18.74 to 26.55: its height is the barometer pulled toward a
Lambertian Indirect-H, whose bias (28-33 cm low) cancels the barometer's rise, and that pull
cannot follow the rise a truer channel exposes.  So ``loo`` scores each on its own model.

A fold is fitted once per model, whatever the number of methods that share it
(:func:`scored_logs`): methods of one model are scored on the very same flights.  The choice of
a fold's model never sees the flight it scores and costs no fit beyond the fold's two: on the
eight real flights every fold keeps pattern + diffuse, as on the simulated campaigns (their
receiver chain's leakage reads as a diffuse term); on LEDs that are Lambertian as read, the
Lambertian.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from firefly_vlp.analysis.calibrate import Calibration, fit_calibration, robust_spread
from firefly_vlp.analysis.residuals import power_residuals
from firefly_vlp.channel_models import (
    CHANNEL_MODELS,
    DIFFUSE,
    LAMBERTIAN,
    PATTERN,
    PATTERN_DIFFUSE,
    channel_model,
)
from firefly_vlp.errors import InputError
from firefly_vlp.localize.base import Localizer
from firefly_vlp.log import FlightLog

#: Leave-one-flight-out, each method in the channel model it assumes (see the module docstring).
LEAVE_ONE_OUT = "leave-one-flight-out"
#: Leave-one-flight-out, every method in the paper's Lambertian eq. 1 (gains and orders).
LEAVE_ONE_OUT_LAMBERTIAN = "leave-one-flight-out-lambertian"
#: The same, with each LED's diffuse term (channel eq. 1b) fitted beside its gain and order.
LEAVE_ONE_OUT_DIFFUSE = "leave-one-flight-out-diffuse"
#: The same, with each LED's pattern shoulder (channel ``led_pattern``) fitted beside its gain
#: and order.
LEAVE_ONE_OUT_PATTERN = "leave-one-flight-out-pattern"
#: The same, with both each LED's pattern shoulder and its diffuse term fitted.
LEAVE_ONE_OUT_PATTERN_DIFFUSE = "leave-one-flight-out-pattern-diffuse"
#: What :func:`~firefly_vlp.analysis.calibrate.fit_calibration` fits for each channel model,
#: beside each LED's gain and order.
MODEL_FITS: dict[str, dict[str, bool]] = {
    LAMBERTIAN: {},
    DIFFUSE: {"fit_diffuse": True},
    PATTERN: {"fit_pattern": True},
    PATTERN_DIFFUSE: {"fit_pattern": True, "fit_diffuse": True},
}
#: The channel models in words (what is fitted for each LED).
MODEL_WORDS = {
    LAMBERTIAN: "Lambertian (gains and orders)",
    DIFFUSE: "Lambertian + diffuse (gains, orders and diffuse terms)",
    PATTERN: "pattern (gains, orders and pattern shoulders)",
    PATTERN_DIFFUSE: "pattern + diffuse (gains, orders, pattern shoulders and diffuse terms)",
}
#: The leave-one-flight-out mode that puts every method in one channel model.
MODEL_MODES = {
    LAMBERTIAN: LEAVE_ONE_OUT_LAMBERTIAN,
    DIFFUSE: LEAVE_ONE_OUT_DIFFUSE,
    PATTERN: LEAVE_ONE_OUT_PATTERN,
    PATTERN_DIFFUSE: LEAVE_ONE_OUT_PATTERN_DIFFUSE,
}
#: The leave-one-flight-out modes and the channel model each fits (None: each method's own).
LEAVE_ONE_OUT_MODES: dict[str, str | None] = {
    LEAVE_ONE_OUT: None,
    **{mode: model for model, mode in MODEL_MODES.items()},
}
#: The command line's short names of the leave-one-flight-out modes.
LEAVE_ONE_OUT_NAMES = {
    "loo": LEAVE_ONE_OUT,
    **{f"loo-{model}": mode for model, mode in MODEL_MODES.items()},
}
_SHORT = {mode: name for name, mode in LEAVE_ONE_OUT_NAMES.items()}
assert set(MODEL_FITS) == set(MODEL_WORDS) == set(CHANNEL_MODELS)

#: A fold keeps a method's richer channel model only where, on the fold's own training flights,
#: it fits the readings with a residual spread at least this fraction below the Lambertian's
#: (:func:`fold_models`).  Measured, fitted on all flights but one, Lambertian -> pattern +
#: diffuse, the spread on the fitted flights (on the one left out): the real flights 0.511 ->
#: 0.286, -44 % (0.511 -> 0.288); the simulated paper campaign 0.445 -> 0.182, -59 % (0.503 ->
#: 0.191: its receiver chain's leakage from the other LEDs reads as an additive term);
#: firefly-logs simulated 0.130 -> 0.080, -38 % (the same); LEDs that are Lambertian as read
#: (simulated, read directly) 0.0510 -> 0.0510, -0 % (0.0512 -> 0.0515).  The richer model's
#: two more parameters per LED over hundreds of readings buy nothing where the LEDs are
#: Lambertian.  10 % was set between the two without tuning on any flight: every margin from
#: 1 % to 38 % makes the same choice on every campaign above (and every fold).
RICHER_MARGIN = 0.10


@dataclass(frozen=True)
class Chosen:
    """Leave-one-flight-out for a method assuming ``model`` (richer than the Lambertian): each
    fold fits ``model`` or the Lambertian, whichever its training flights choose."""

    model: str


Setting = Calibration | str | None
Resolved = Setting | Chosen


def method_calibration(calibration: Setting, localizer: Localizer) -> Resolved:
    """The calibration ``localizer`` is scored with under ``calibration``: ``None``, a one-model
    :class:`Calibration` or leave-one-flight-out mode, or (:data:`LEAVE_ONE_OUT`, a method of a
    richer model) :class:`Chosen`."""
    if calibration is None:
        return None
    if isinstance(calibration, Calibration):
        return calibration.for_model(channel_model(localizer))
    if calibration not in LEAVE_ONE_OUT_MODES:
        raise InputError(f"unknown calibration mode {calibration!r}")
    fixed = LEAVE_ONE_OUT_MODES[calibration]
    model = fixed or channel_model(localizer)
    return Chosen(model) if fixed is None and model != LAMBERTIAN else MODEL_MODES[model]


def fold_models(
    logs: Sequence[FlightLog], model: str, fits: dict[tuple[int, str], Calibration] | None = None
) -> list[str]:
    """Per flight k, the channel model its leave-one-flight-out fold fits for a method assuming
    ``model``: ``model`` where it wins on the other flights alone, else the Lambertian.

    It wins where, fitted on those flights (the fold's own fit), it leaves a pooled robust
    residual spread at the true pose on them below (1 − :data:`RICHER_MARGIN`) times the
    Lambertian's.  Flight k is in no fit and no residual of its own choice.  ``fits``: the
    folds' fits by (flight, model), shared with the folds' own calibration (made where missing)."""
    if model == LAMBERTIAN:
        return [model] * len(logs)
    fits = {} if fits is None else fits
    out = []
    for k in range(len(logs)):
        others = [other for j, other in enumerate(logs) if j != k]
        spread = {}
        for m in (LAMBERTIAN, model):
            fit = _fold_fit(logs, k, m, fits)
            scored = [log.with_testbed(fit.apply(log.testbed)) for log in others]
            spread[m] = robust_spread(power_residuals(scored).residual)
        out.append(model if spread[model] < (1 - RICHER_MARGIN) * spread[LAMBERTIAN] else LAMBERTIAN)
    return out


def _fold_fit(
    logs: Sequence[FlightLog], k: int, model: str, fits: dict[tuple[int, str], Calibration]
) -> Calibration:
    """Fold k's fit of ``model``: on every flight but k (made once, kept in ``fits``)."""
    if (k, model) not in fits:
        others = [log for j, log in enumerate(logs) if j != k]
        fits[k, model] = fit_calibration(others, **MODEL_FITS[model])
    return fits[k, model]


def calibrated_logs(
    logs: Sequence[FlightLog], calibration: Resolved, model: str = LAMBERTIAN
) -> list[FlightLog]:
    """The flights in the testbeds a method assuming channel ``model`` is scored in.

    ``None``: as they are; a :class:`Calibration`: applied to every flight (its ``model`` fit
    where it carries several); a leave-one-flight-out mode: each flight calibrated on all the
    others, never on itself, in the mode's channel model (:data:`LEAVE_ONE_OUT`: ``model``, or
    the Lambertian where the fold's training flights choose it, :func:`fold_models`).
    """
    return _calibrated(logs, calibration, model, {})[0]


def _calibrated(
    logs: Sequence[FlightLog], calibration: Resolved, model: str, fits: dict[tuple[int, str], Calibration]
) -> tuple[list[FlightLog], list[str]]:
    """:func:`calibrated_logs` and each flight's label; ``fits`` holds the folds' fits made so
    far, by (flight, model), and gets those made here."""
    if calibration is None:
        return list(logs), ["none"] * len(logs)
    if isinstance(calibration, Calibration):
        one = calibration.for_model(model)
        scored = [log.with_testbed(one.apply(log.testbed)) for log in logs]
        return scored, [calibration_label(one)] * len(logs)
    if isinstance(calibration, Chosen):
        model, calibration = calibration.model, LEAVE_ONE_OUT
    if calibration not in LEAVE_ONE_OUT_MODES:
        raise InputError(f"unknown calibration mode {calibration!r}")
    if model not in MODEL_FITS:
        raise InputError(f"unknown channel model {model!r}; known: {', '.join(MODEL_FITS)}")
    if len(logs) < 2:
        raise InputError("leave-one-flight-out calibration needs at least two flights")
    fixed = LEAVE_ONE_OUT_MODES[calibration]
    models = [fixed] * len(logs) if fixed is not None else fold_models(logs, model, fits)
    out = [
        log.with_testbed(_fold_fit(logs, k, m, fits).apply(log.testbed))
        for k, (log, m) in enumerate(zip(logs, models, strict=True))
    ]
    return out, [_SHORT[MODEL_MODES[m]] for m in models]


def scored_logs(
    logs: Sequence[FlightLog], calibration: Setting, localizers: Sequence[Localizer]
) -> tuple[dict[str, tuple[FlightLog, ...]], dict[str, list[str]]]:
    """Per method (by name): the flights in the testbeds it is scored in, and each flight's
    calibration in a few words (``none``, ``loo-lambertian``, ``loo-pattern-diffuse``, …, or a
    file's ``file (lambertian) fitted on t1, t2``).  Each calibration is made once, however many
    methods share it (those methods get the same flight objects), and each fold's fit once per
    channel model."""
    made: list[tuple[Resolved, tuple[FlightLog, ...], list[str]]] = []
    fits: dict[tuple[int, str], Calibration] = {}
    flights: dict[str, tuple[FlightLog, ...]] = {}
    labels: dict[str, list[str]] = {}
    for localizer in localizers:
        setting = method_calibration(calibration, localizer)
        done = next((m for m in made if m[0] is setting or m[0] == setting), None)
        if done is None:
            scored, named = _calibrated(logs, setting, LAMBERTIAN, fits)
            # The same fits (e.g. every fold of fusion's choosing the Lambertian): the same flights.
            same = next((m for m in made if m[2] == named), None)
            done = (setting, tuple(scored) if same is None else same[1], named)
            made.append(done)
        flights[localizer.name], labels[localizer.name] = done[1], done[2]
    return flights, labels


def summary_label(labels: Sequence[str]) -> str:
    """A method's flights' calibrations in one phrase: ``loo-pattern-diffuse``, or where its
    folds chose differently ``loo-pattern-diffuse on 6 flights, loo-lambertian on 2``."""
    counts = {label: list(labels).count(label) for label in dict.fromkeys(labels)}
    if len(counts) == 1:
        return next(iter(counts))
    return ", ".join(f"{label} on {n} flight{'s' * (n > 1)}" for label, n in counts.items())


def _fitted_on(calibration: Calibration) -> str:
    """The flights a file's fit was made on, in words: ``t1, t2`` (or ``unnamed flights``)."""
    return ", ".join(calibration.flights) or "unnamed flights"


def calibration_label(calibration: Calibration) -> str:
    """A file's fit in a few words, for tables: ``file (lambertian) fitted on t1, t2``."""
    return f"file ({calibration.model}) fitted on {_fitted_on(calibration)}"


def calibration_mode(calibration: Setting, localizers: Sequence[Localizer] = ()) -> str:
    """A phrase saying which calibration an evaluation ran with (and, where methods differ, which
    method had which: give the ``localizers``)."""
    if calibration is None:
        return "no calibration"
    if isinstance(calibration, Calibration):
        return f"calibration fitted on {_fitted_on(calibration)}{_per_method(calibration, localizers)}"
    if calibration not in LEAVE_ONE_OUT_MODES:
        raise InputError(f"unknown calibration mode {calibration!r}")
    model = LEAVE_ONE_OUT_MODES[calibration]
    loo = "leave-one-flight-out calibration (each flight calibrated on the others)"
    if model is not None:
        return f"{loo}, every method: {MODEL_WORDS[model]}"
    per_method = _per_method(calibration, localizers)
    choice = (
        f" (a richer model than the Lambertian only where it beats it on the fold's own training "
        f"flights: a residual spread at the true pose {100 * RICHER_MARGIN:.0f} % lower)"
    )
    return f"{loo}, each method in the channel model it assumes{per_method}{choice}"


def _per_method(calibration: Setting, localizers: Sequence[Localizer]) -> str:
    """'': one model for all; else ': firefly, pso Lambertian (gains and orders); fusion …'."""
    models: dict[str, list[str]] = {}
    for localizer in localizers:
        setting = method_calibration(calibration, localizer)
        if isinstance(setting, Calibration | Chosen):
            model: str | None = setting.model
        else:
            model = LEAVE_ONE_OUT_MODES[str(setting)]
        models.setdefault(str(model), []).append(localizer.name)
    if not models or (isinstance(calibration, Calibration) and len(models) < 2):
        return ""
    return ": " + "; ".join(f"{', '.join(names)}: {MODEL_WORDS[m]}" for m, names in models.items())

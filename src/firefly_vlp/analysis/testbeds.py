"""The testbeds a campaign's methods are scored in: which calibration each method gets.

``calibration`` (of :func:`~firefly_vlp.analysis.evaluate.evaluate`; the CLI's ``--calibration``):

* ``None``: the flights as they are;
* a :class:`~firefly_vlp.analysis.calibrate.Calibration` (a CAL.toml): applied to every flight,
  each method given the fit of its own channel model where the file carries it (``firefly
  calibrate`` writes the Lambertian and the pattern + diffuse fits), else the file's one fit;
* :data:`LEAVE_ONE_OUT` (``loo``, the default of the demo and the benchmarks): each flight
  calibrated on all the others, never on itself, and **each method in the channel model its own
  estimator assumes** (:func:`~firefly_vlp.localize.base.channel_model`): the paper's methods
  (firefly, indirect-h, indirect-h-fast, pso) the paper's Lambertian eq. 1 (each LED's gain and
  order), fusion and fusion-smoother the pattern's shoulder and the diffuse term besides (channel
  ``led_pattern``, eq. 1b; what their barometer states need);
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
(:func:`scored_logs`): methods of one model are scored on the very same flights.
"""

from __future__ import annotations

from collections.abc import Sequence

from firefly_vlp.analysis.calibrate import Calibration, fit_calibration
from firefly_vlp.channel import CHANNEL_MODELS, DIFFUSE, LAMBERTIAN, PATTERN, PATTERN_DIFFUSE
from firefly_vlp.errors import InputError
from firefly_vlp.localize.base import Localizer, channel_model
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

Setting = Calibration | str | None


def method_calibration(calibration: Setting, localizer: Localizer) -> Setting:
    """The calibration ``localizer`` is scored with under ``calibration``: one channel model's
    (``None``, a single-model leave-one-flight-out mode, or a one-model :class:`Calibration`)."""
    if calibration is None:
        return None
    if isinstance(calibration, Calibration):
        return calibration.for_model(channel_model(localizer))
    if calibration not in LEAVE_ONE_OUT_MODES:
        raise InputError(f"unknown calibration mode {calibration!r}")
    return MODEL_MODES[LEAVE_ONE_OUT_MODES[calibration] or channel_model(localizer)]


def calibrated_logs(
    logs: Sequence[FlightLog], calibration: Setting, model: str = LAMBERTIAN
) -> list[FlightLog]:
    """The flights in the testbeds a method assuming channel ``model`` is scored in.

    ``None``: as they are; a :class:`Calibration`: applied to every flight (its ``model`` fit
    where it carries several); a leave-one-flight-out mode: each flight calibrated on all the
    others, never on itself, in the mode's channel model (:data:`LEAVE_ONE_OUT`: in ``model``).
    """
    if calibration is None:
        return list(logs)
    if isinstance(calibration, Calibration):
        one = calibration.for_model(model)
        return [log.with_testbed(one.apply(log.testbed)) for log in logs]
    if calibration not in LEAVE_ONE_OUT_MODES:
        raise InputError(f"unknown calibration mode {calibration!r}")
    if model not in MODEL_FITS:
        raise InputError(f"unknown channel model {model!r}; known: {', '.join(MODEL_FITS)}")
    fits = MODEL_FITS[LEAVE_ONE_OUT_MODES[calibration] or model]
    if len(logs) < 2:
        raise InputError("leave-one-flight-out calibration needs at least two flights")
    out = []
    for k, log in enumerate(logs):
        others = [other for j, other in enumerate(logs) if j != k]
        out.append(log.with_testbed(fit_calibration(others, **fits).apply(log.testbed)))
    return out


def scored_logs(
    logs: Sequence[FlightLog], calibration: Setting, localizers: Sequence[Localizer]
) -> tuple[dict[str, tuple[FlightLog, ...]], dict[str, str]]:
    """Per method (by name): the flights in the testbeds it is scored in, and its calibration
    in words (:func:`calibration_label`).  Each calibration is made once, however many methods
    share it: those methods get the same flight objects."""
    made: dict[int, tuple[FlightLog, ...]] = {}
    chosen: list[Setting] = []
    flights: dict[str, tuple[FlightLog, ...]] = {}
    labels: dict[str, str] = {}
    for localizer in localizers:
        setting = method_calibration(calibration, localizer)
        key = next((i for i, c in enumerate(chosen) if c is setting or c == setting), len(chosen))
        if key == len(chosen):
            chosen.append(setting)
            made[key] = tuple(calibrated_logs(logs, setting))
        flights[localizer.name] = made[key]
        labels[localizer.name] = calibration_label(setting)
    return flights, labels


def calibration_label(calibration: Setting) -> str:
    """A one-model calibration in a few words, for tables: ``none``, ``loo-lambertian``,
    ``loo-pattern-diffuse``, …, or a file's ``file (lambertian) fitted on t1, t2``."""
    if calibration is None:
        return "none"
    if isinstance(calibration, Calibration):
        fitted = ", ".join(calibration.flights) or "unnamed flights"
        return f"file ({calibration.model}) fitted on {fitted}"
    return _SHORT.get(calibration, calibration)


def calibration_mode(calibration: Setting, localizers: Sequence[Localizer] = ()) -> str:
    """A phrase saying which calibration an evaluation ran with (and, where methods differ, which
    method had which: give the ``localizers``)."""
    if calibration is None:
        return "no calibration"
    if isinstance(calibration, Calibration):
        fitted = ", ".join(calibration.flights) or "unnamed flights"
        return f"calibration fitted on {fitted}{_per_method(calibration, localizers)}"
    if calibration not in LEAVE_ONE_OUT_MODES:
        raise InputError(f"unknown calibration mode {calibration!r}")
    model = LEAVE_ONE_OUT_MODES[calibration]
    loo = "leave-one-flight-out calibration (each flight calibrated on the others)"
    if model is not None:
        return f"{loo}, every method: {MODEL_WORDS[model]}"
    return f"{loo}, each method in the channel model it assumes{_per_method(calibration, localizers)}"


def _per_method(calibration: Setting, localizers: Sequence[Localizer]) -> str:
    """'': one model for all; else ': firefly, pso Lambertian (gains and orders); fusion …'."""
    models: dict[str, list[str]] = {}
    for localizer in localizers:
        setting = method_calibration(calibration, localizer)
        model = setting.model if isinstance(setting, Calibration) else LEAVE_ONE_OUT_MODES[str(setting)]
        models.setdefault(str(model), []).append(localizer.name)
    if not models or (isinstance(calibration, Calibration) and len(models) < 2):
        return ""
    return ": " + "; ".join(f"{', '.join(names)}: {MODEL_WORDS[m]}" for m, names in models.items())

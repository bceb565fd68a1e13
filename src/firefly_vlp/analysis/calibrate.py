"""Per-LED calibration from flights with ground truth: gain, Lambertian order, diffuse term,
pattern shoulder.

Real LEDs are not the datasheet's Lambertian emitters, the on-board FFT reads the higher
frequency IDs low (DESIGN.md; the logs' README), and a real room reflects.  For each LED i we
fit, at the true positions and attitudes of the calibration flights, the gain g_i and
(optionally) the order m_i and the diffuse term D_i (channel eq. 1b) of the one forward model,
robustly in log space::

    min over (log g_i, m_i, D_i ≥ 0) of  Σ_k ρ( log P_ik − log E_i(p_k, att_k; g_i, m_i, D_i) )  (eq. 13)

where E is the expected reading (the model plus the noise floor,
:meth:`~firefly_vlp.testbed.Noise.expected_reading_w`) and ρ the soft-L1 loss, so that the few
readings spoiled by occlusion or a landing flip do not drive the fit.  Only epochs whose true
height exceeds ``min_true_height_m`` (well above the pad, where every LED is in good view) count.

On the real Firefly flights the diffuse term is what the data ask for (``channel`` eq. 1b;
``benchmarks/bench_pattern.py``): leave-one-flight-out, it takes the residuals' spread at the
true pose from 0.51 to 0.30 on t1-t4 (where the model was chosen) and from 0.52 to 0.28 on t5-t8
(where it was checked), and the swing of the residual with the emission angle away (D_i
0.28-0.32 µW, orders 16-22, fitted on t1-t4 or on t5-t8 alike).  The
localizers, whose parameters were chosen with the Lambertian calibration, do not all gain from
it yet (README, "Real flights"), so it is fitted only when asked for (``fit_diffuse``,
``firefly calibrate --diffuse``, ``--calibration loo-diffuse``); the pattern's shoulder (channel
``led_pattern``; ``fit_pattern``, ``--pattern``, ``loo-pattern``, ``loo-pattern-diffuse``) too.

A :class:`Calibration` applies to any testbed with the same number of LEDs and is stored as TOML.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from firefly_vlp.channel import geometry, leds_power_from_geometry, received_power
from firefly_vlp.channel_models import DIFFUSE, LAMBERTIAN, PATTERN, PATTERN_DIFFUSE
from firefly_vlp.errors import InputError
from firefly_vlp.log import FlightLog
from firefly_vlp.optics import power_constant_w
from firefly_vlp.testbed import FloatArray, Testbed

#: A gain whose standard error exceeds this fraction of it is "poorly determined".
POOR_GAIN_REL_SE = 0.10
#: A Lambertian order whose standard error exceeds this fraction of it is "poorly determined".
POOR_ORDER_REL_SE = 0.25
#: Fewer readings than this for one LED make its fit "poorly determined" whatever the errors say.
POOR_READINGS = 50
#: Standard errors by jackknife over flights need at least this many flights.
JACKKNIFE_MIN_FLIGHTS = 3
#: 1.4826 · MAD estimates the standard deviation of a normal sample, robust to outliers.
MAD_TO_STD = 1.4826


def robust_spread(residuals: FloatArray) -> float:
    """1.4826 · MAD of ``residuals``: their standard deviation if normal, robust to outliers."""
    r = np.asarray(residuals, dtype=float)
    return MAD_TO_STD * float(np.median(np.abs(r - np.median(r))))


@dataclass(frozen=True, kw_only=True)
class LedFit:
    """How well one LED's gain and order are determined by the calibration flights.

    * ``readings`` — the readings the fit used (usable, true height above the fit's gate);
    * ``residual_log_spread`` — the spread of log(reading / model) at the fit, 1.4826 · MAD
      (robust, as the fit is): the model error the estimators face with this calibration;
    * ``gain_rel_se`` — the standard error of log(gain), i.e. of the gain relative to itself;
    * ``order_se`` — the standard error of the Lambertian order (NaN when it was not fitted);
    * ``diffuse_se_w`` — the standard error of the diffuse term (W; NaN when it was not fitted);
    * ``se_method`` — ``"jackknife over N flights"`` (refits leaving each flight out: it counts
      what varies from flight to flight), or ``"Gauss-Newton"`` with fewer than three flights
      (it treats readings 0.1 s apart as independent, which they are not: optimistic);
    * ``warning`` — why a parameter is poorly determined, or "".
    """

    readings: int
    residual_log_spread: float
    gain_rel_se: float
    order_se: float
    se_method: str
    warning: str = ""
    diffuse_se_w: float = float("nan")


@dataclass(frozen=True, kw_only=True)
class Calibration:
    """Per-LED gains, Lambertian orders and diffuse terms (W, channel eq. 1b; empty: a
    calibration that leaves them as the testbed has them), the flights they were fitted on, and
    (when asked for, :func:`fit_calibration` ``quality=True``) each LED's fit quality.

    ``others``: fits of other channel models on the same flights (``firefly calibrate`` fits
    the pattern + diffuse model beside the Lambertian), each for the methods whose estimator
    assumes that model (:meth:`for_model`); :meth:`apply` applies this one's."""

    gains: tuple[float, ...]
    lambertian_orders: tuple[float, ...]
    flights: tuple[str, ...] = ()
    fit: tuple[LedFit, ...] = ()
    diffuse_w: tuple[float, ...] = ()
    pattern_shapes: tuple[float, ...] = ()
    others: tuple[Calibration, ...] = ()

    @property
    def model(self) -> str:
        """The channel model fitted (``channel_models.CHANNEL_MODELS``): by what this fit sets
        beside the gains and orders."""
        return {(False, False): LAMBERTIAN, (True, False): DIFFUSE, (False, True): PATTERN}.get(
            (bool(self.diffuse_w), bool(self.pattern_shapes)), PATTERN_DIFFUSE
        )

    def for_model(self, model: str) -> Calibration:
        """The fit of channel ``model`` (a method's ``channel_models.channel_model``): this one's
        or one of ``others``; this one where it carries none of that model."""
        return next((c for c in (self, *self.others) if c.model == model), self)

    def __post_init__(self) -> None:
        fits = (self, *self.others)
        if any(c.others for c in self.others) or len({c.model for c in fits}) != len(fits):
            raise InputError("calibration: one fit per channel model, none nested")
        if any(len(c.gains) != len(self.gains) for c in self.others):
            raise InputError("calibration: every channel model's fit has one entry per LED")
        if len(self.gains) != len(self.lambertian_orders):
            raise InputError("calibration: gains and lambertian_orders differ in length")
        if not all(np.isfinite(self.gains)) or min(self.gains) <= 0:
            raise InputError(f"calibration: gains must be finite and positive, got {self.gains}")
        if not all(np.isfinite(self.lambertian_orders)) or min(self.lambertian_orders) < 0:
            raise InputError("calibration: lambertian_orders must be finite and >= 0")
        if self.fit and len(self.fit) != len(self.gains):
            raise InputError("calibration: one fit entry per LED, or none")
        if self.diffuse_w and len(self.diffuse_w) != len(self.gains):
            raise InputError("calibration: one diffuse_w per LED, or none")
        if not all(np.isfinite(self.diffuse_w)) or min(self.diffuse_w, default=0.0) < 0:
            raise InputError(f"calibration: diffuse_w must be finite and >= 0, got {self.diffuse_w}")
        shapes = zip(self.pattern_shapes, self.lambertian_orders, strict=False)
        if self.pattern_shapes and (
            len(self.pattern_shapes) != len(self.gains)
            or not all(np.isfinite(a) and a <= 2 * m for a, m in shapes)
        ):
            raise InputError("calibration: one pattern_shape per LED, each finite and <= 2 x its order")

    def apply(self, testbed: Testbed) -> Testbed:
        """``testbed`` with these gains, orders and (if any) diffuse terms and pattern shoulders
        (the LED count must match)."""
        if len(self.gains) != testbed.n_leds:
            raise InputError(
                f"calibration is for {len(self.gains)} LEDs, the testbed {testbed.name!r} has "
                f"{testbed.n_leds}"
            )
        diffuse = self.diffuse_w or testbed.diffuse_powers_w
        shapes = self.pattern_shapes or testbed.pattern_shapes
        leds = tuple(
            dataclasses.replace(led, gain=g, lambertian_order=m, diffuse_w=float(d), pattern_shape=float(a))
            for led, g, m, d, a in zip(
                testbed.leds, self.gains, self.lambertian_orders, diffuse, shapes, strict=True
            )
        )
        return dataclasses.replace(testbed, leds=leds)


def model_readings(testbed: Testbed, position_m: FloatArray, attitude_rad: FloatArray) -> FloatArray:
    """The mean reading (W) the estimators expect at a pose, (..., 3) -> (..., L): the one
    forward model (:func:`~firefly_vlp.channel.received_power`) plus the noise floor."""
    return testbed.noise.expected_reading_w(received_power(testbed, position_m, attitude_rad))


def truth_samples(
    log: FlightLog, min_true_height_m: float
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """The power epochs a calibration uses: times (k,), true positions and attitudes (k, 3) and
    readings (k, L), where the truth covers the epoch and its height exceeds the gate."""
    if log.truth is None:
        raise InputError(f"flight {log.name}: calibration needs ground truth")
    power, attitude = log.require("power", "attitude", by="calibration")
    t = power.t_s
    inside = (t >= log.truth.t_s[0]) & (t <= log.truth.t_s[-1])
    pos = log.truth.interpolate(t)
    keep = inside & (pos[:, 2] > min_true_height_m)
    return t[keep], pos[keep], attitude.interpolate(t)[keep], power.values[keep]


#: The diffuse term's unit inside the fit (W): θ's entries of order one.
_DIFFUSE_UNIT_W = 1e-6


def _fit_led(
    base: Testbed,
    i: int,
    pos: FloatArray,
    att: FloatArray,
    power: FloatArray,
    fit_order: bool,
    fit_diffuse: bool,
    fit_pattern: bool = False,
) -> tuple[FloatArray, FloatArray, Callable[[FloatArray], FloatArray]]:
    """Eq. 13 for LED i on the usable readings given: (θ = [log g, (m), (a), (D / µW)],
    residuals, residual fn); a, the pattern's shoulder, is kept at most 2m (``Led.pattern_shape``)."""
    ok = base.noise.usable(power)[:, i]
    if ok.sum() < 10:
        raise InputError(f"calibration: LED {i + 1} has only {int(ok.sum())} usable readings")
    log_p = np.log(power[ok, i])
    led = base.leds[i]
    # The gain and order do not move the geometry: LED i's, once (model_readings' own numbers).
    _, d, cos_psi, cos_theta = geometry(base, pos[ok], att[ok])
    column = slice(i, i + 1)
    d, cos_psi, cos_theta = d[:, column], cos_psi[:, column], cos_theta[:, column]

    photodiode, noise = base.photodiode, base.noise

    def residual(theta: FloatArray) -> FloatArray:
        # LED i with the trial gain, order and diffuse term, through the one model (no trial
        # Led or Testbed: made and checked at every call, they were half of the fit's time).
        gain = float(np.exp(theta[0]))
        order = float(theta[1]) if fit_order else led.lambertian_order
        diffuse = max(float(theta[-1]) * _DIFFUSE_UNIT_W if fit_diffuse else led.diffuse_w, 0.0)
        shape = _shape(theta, order, fit_order) if fit_pattern else led.pattern_shape
        k_w = np.array([power_constant_w(led.pt_w, gain, order, photodiode)])
        pr = leds_power_from_geometry(
            photodiode, k_w, np.array([order]), np.array([diffuse]), d, cos_psi, cos_theta, np.array([shape])
        )
        model = noise.expected_reading_w(pr)[:, 0]
        return np.log(np.maximum(model, 1e-300)) - log_p

    start = [np.log(led.gain)] + ([led.lambertian_order] if fit_order else [])
    start += [led.pattern_shape] if fit_pattern else []
    start += [led.diffuse_w / _DIFFUSE_UNIT_W] if fit_diffuse else []
    lower = [-np.inf] + [0.0] * fit_order + [-np.inf] * fit_pattern + [0.0] * fit_diffuse
    fit = least_squares(residual, np.array(start), loss="soft_l1", f_scale=0.3, bounds=(lower, np.inf))
    return fit.x, fit.fun, residual


def _shape(theta: FloatArray, order: float, fit_order: bool) -> float:
    """The pattern's shoulder a in θ (after log g and, if fitted, m), at most 2m."""
    return min(float(theta[2 if fit_order else 1]), 2.0 * order)


def _gauss_newton_se(
    theta: FloatArray, r: FloatArray, residual: Callable[[FloatArray], FloatArray]
) -> FloatArray:
    """Standard errors of θ from the residuals' Jacobian (forward differences) and their robust
    spread, readings taken as independent."""
    steps = 1e-6 * np.maximum(1.0, np.abs(theta))
    jac = np.column_stack(
        [(residual(theta + h * e) - r) / h for h, e in zip(steps, np.eye(len(theta)), strict=True)]
    )
    spread = robust_spread(r)
    try:
        cov = spread**2 * np.linalg.inv(jac.T @ jac)
    except np.linalg.LinAlgError:
        return np.full(len(theta), np.inf)
    return np.sqrt(np.maximum(np.diag(cov), 0.0))


def _led_fit(
    i: int,
    theta: FloatArray,
    r: FloatArray,
    se: FloatArray,
    se_method: str,
    fit_order: bool,
    fit_diffuse: bool,
) -> LedFit:
    gain_rel_se = float(se[0])
    order_se = float(se[1]) if fit_order else float("nan")
    diffuse_se_w = float(se[-1]) * _DIFFUSE_UNIT_W if fit_diffuse else float("nan")
    reasons = []
    if len(r) < POOR_READINGS:
        reasons.append(f"only {len(r)} readings")
    if not gain_rel_se <= POOR_GAIN_REL_SE:
        reasons.append(f"gain ±{100 * gain_rel_se:.0f} %")
    if fit_order and not order_se <= POOR_ORDER_REL_SE * max(float(theta[1]), 1e-9):
        reasons.append(f"Lambertian order {theta[1]:.2f} ± {order_se:.2f}")
    warning = f"LED {i + 1} poorly determined: {'; '.join(reasons)}" if reasons else ""
    return LedFit(
        readings=len(r),
        residual_log_spread=robust_spread(r),
        gain_rel_se=gain_rel_se,
        order_se=order_se,
        se_method=se_method,
        warning=warning,
        diffuse_se_w=diffuse_se_w,
    )


def _without(
    per_flight: Sequence[tuple[FloatArray, FloatArray, FloatArray]], out: int
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Positions, attitudes and readings of every flight but flight ``out``, concatenated."""
    kept = [f for j, f in enumerate(per_flight) if j != out]
    return (
        np.concatenate([f[0] for f in kept]),
        np.concatenate([f[1] for f in kept]),
        np.concatenate([f[2] for f in kept]),
    )


def fit_calibration(
    logs: Sequence[FlightLog],
    *,
    fit_order: bool = True,
    fit_diffuse: bool = False,
    fit_pattern: bool = False,
    min_true_height_m: float = 0.5,
    quality: bool = False,
) -> Calibration:
    """Eq. 13 on ``logs`` (which need ground truth and share one testbed layout): each LED's
    gain, its Lambertian order unless ``fit_order`` is false, and its diffuse term (channel
    eq. 1b) if ``fit_diffuse``, and its pattern's shoulder (channel :func:`led_pattern`) if
    ``fit_pattern``; what is not fitted is kept as the testbed has it.

    ``quality=True`` also measures each LED's fit (:class:`LedFit`): the residual spread, and
    standard errors by jackknife over the flights (refitting once per flight left out) when
    there are at least three, else Gauss-Newton ones.
    """
    if not logs:
        raise InputError("calibration needs at least one flight")
    base = logs[0].testbed
    per_flight: list[tuple[FloatArray, FloatArray, FloatArray]] = []
    for log in logs:
        if log.testbed.n_leds != base.n_leds:
            raise InputError(f"flight {log.name}: has {log.testbed.n_leds} LEDs, not {base.n_leds}")
        _, pos_k, att_k, power_k = truth_samples(log, min_true_height_m)
        per_flight.append((pos_k, att_k, power_k))
    pos, att, power = _without(per_flight, -1)
    gains, orders, diffuse, shapes, fits = [], [], [], [], []
    how = (fit_order, fit_diffuse, fit_pattern)
    jackknife = quality and len(logs) >= JACKKNIFE_MIN_FLIGHTS
    for i, led in enumerate(base.leds):
        theta, r, residual = _fit_led(base, i, pos, att, power, *how)
        gains.append(float(np.exp(theta[0])))
        orders.append(float(theta[1]) if fit_order else float(led.lambertian_order))
        shapes.append(_shape(theta, orders[-1], fit_order) if fit_pattern else float(led.pattern_shape))
        diffuse.append(float(theta[-1]) * _DIFFUSE_UNIT_W if fit_diffuse else float(led.diffuse_w))
        if not quality:
            continue
        if jackknife:
            n = len(logs)
            thetas = np.array([_fit_led(base, i, *_without(per_flight, out), *how)[0] for out in range(n)])
            se = np.sqrt((n - 1) / n * np.sum((thetas - thetas.mean(0)) ** 2, axis=0))
            method = f"jackknife over {n} flights"
        else:
            se, method = _gauss_newton_se(theta, r, residual), "Gauss-Newton"
        fits.append(_led_fit(i, theta, r, se, method, fit_order, fit_diffuse))
    return Calibration(
        gains=tuple(gains),
        lambertian_orders=tuple(orders),
        flights=tuple(log.name for log in logs),
        fit=tuple(fits),
        diffuse_w=tuple(diffuse) if fit_diffuse else (),
        pattern_shapes=tuple(shapes) if fit_pattern else (),
    )

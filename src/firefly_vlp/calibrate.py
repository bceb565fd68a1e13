"""Per-LED calibration from flights with ground truth: gain and effective Lambertian order.

Real LEDs are not the datasheet's Lambertian emitters, and the on-board FFT reads the higher
frequency IDs low (DESIGN.md; the logs' README).  For each LED i we fit, at the true positions
and attitudes of the calibration flights, the gain g_i and (optionally) the order m_i of the one
forward model, robustly in log space::

    min over (log g_i, m_i) of  Σ_k ρ( log P_ik − log E_i(p_k, attitude_k; g_i, m_i) )       (eq. 13)

where E is the expected reading (the model plus the noise floor,
:meth:`~firefly_vlp.testbed.Noise.expected_reading_w`) and ρ the soft-L1 loss, so that the few
readings spoiled by occlusion or a landing flip do not drive the fit.  Only epochs whose true
height exceeds ``min_true_height_m`` (well above the pad, where every LED is in good view) count.

A :class:`Calibration` applies to any testbed with the same number of LEDs and is stored as TOML.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import tomli_w
from scipy.optimize import least_squares

from firefly_vlp.channel import received_power
from firefly_vlp.errors import InputError
from firefly_vlp.io.atomic import write_text_atomic
from firefly_vlp.io.tables import read_toml
from firefly_vlp.log import FlightLog
from firefly_vlp.testbed import Testbed

FORMAT = "firefly-vlp calibration 1"


@dataclass(frozen=True, kw_only=True)
class Calibration:
    """Per-LED gains and Lambertian orders, and the flights they were fitted on."""

    gains: tuple[float, ...]
    lambertian_orders: tuple[float, ...]
    flights: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if len(self.gains) != len(self.lambertian_orders):
            raise InputError("calibration: gains and lambertian_orders differ in length")
        if not all(np.isfinite(self.gains)) or min(self.gains) <= 0:
            raise InputError(f"calibration: gains must be finite and positive, got {self.gains}")
        if not all(np.isfinite(self.lambertian_orders)) or min(self.lambertian_orders) < 0:
            raise InputError("calibration: lambertian_orders must be finite and >= 0")

    def apply(self, testbed: Testbed) -> Testbed:
        """``testbed`` with these gains and orders (the LED count must match)."""
        if len(self.gains) != testbed.n_leds:
            raise InputError(
                f"calibration is for {len(self.gains)} LEDs, the testbed {testbed.name!r} has "
                f"{testbed.n_leds}"
            )
        leds = tuple(
            dataclasses.replace(led, gain=g, lambertian_order=m)
            for led, g, m in zip(testbed.leds, self.gains, self.lambertian_orders, strict=True)
        )
        return dataclasses.replace(testbed, leds=leds)


def fit_calibration(
    logs: Sequence[FlightLog],
    *,
    fit_order: bool = True,
    min_true_height_m: float = 0.5,
) -> Calibration:
    """Eq. 13 on ``logs`` (which need ground truth and share one testbed layout)."""
    if not logs:
        raise InputError("calibration needs at least one flight")
    base = logs[0].testbed
    positions, attitudes, powers = [], [], []
    for log in logs:
        if log.truth is None:
            raise InputError(f"flight {log.name}: calibration needs ground truth")
        if log.testbed.n_leds != base.n_leds:
            raise InputError(f"flight {log.name}: has {log.testbed.n_leds} LEDs, not {base.n_leds}")
        power_stream, attitude = log.require("power", "attitude", by="calibration")
        t = power_stream.t_s
        inside = (t >= log.truth.t_s[0]) & (t <= log.truth.t_s[-1])
        pos = log.truth.interpolate(t)
        keep = inside & (pos[:, 2] > min_true_height_m)
        positions.append(pos[keep])
        attitudes.append(attitude.interpolate(t)[keep])
        powers.append(power_stream.values[keep])
    pos, att, power = (np.concatenate(a) for a in (positions, attitudes, powers))
    gains, orders = [], []
    usable = base.noise.usable(power)
    for i, led in enumerate(base.leds):
        ok = usable[:, i]
        if ok.sum() < 10:
            raise InputError(f"calibration: LED {i + 1} has only {int(ok.sum())} usable readings")
        p_i, a_i, log_p = pos[ok], att[ok], np.log(power[ok, i])

        def residual(theta: np.ndarray, i: int = i, p_i=p_i, a_i=a_i, log_p=log_p) -> np.ndarray:
            order = theta[1] if fit_order else base.leds[i].lambertian_order
            led_i = dataclasses.replace(base.leds[i], gain=float(np.exp(theta[0])), lambertian_order=order)
            trial = dataclasses.replace(base, leds=(*base.leds[:i], led_i, *base.leds[i + 1 :]))
            model = base.noise.expected_reading_w(received_power(trial, p_i, a_i)[:, i])
            return np.log(np.maximum(model, 1e-300)) - log_p

        start = np.array([np.log(led.gain), led.lambertian_order][: 2 if fit_order else 1])
        lower = [-np.inf, 0.0][: len(start)]
        fit = least_squares(residual, start, loss="soft_l1", f_scale=0.3, bounds=(lower, np.inf))
        gains.append(float(np.exp(fit.x[0])))
        orders.append(float(fit.x[1]) if fit_order else float(led.lambertian_order))
    return Calibration(
        gains=tuple(gains), lambertian_orders=tuple(orders), flights=tuple(log.name for log in logs)
    )


def write_calibration(calibration: Calibration, path: str | Path, *, force: bool = False) -> Path:
    """Write ``calibration`` as TOML (whole or not at all; an existing file only with ``force``)."""
    table = {
        "format": FORMAT,
        "flights": list(calibration.flights),
        "led": [
            {"gain": g, "lambertian_order": m}
            for g, m in zip(calibration.gains, calibration.lambertian_orders, strict=True)
        ],
    }
    return write_text_atomic(Path(path), tomli_w.dumps(table), force=force)


def read_calibration(path: str | Path) -> Calibration:
    """Read a calibration written by :func:`write_calibration`."""
    path = Path(path)
    table = read_toml(path, missing=f"{path}: no such calibration file", format_name=FORMAT)
    unknown = sorted(set(table) - {"format", "flights", "led"})
    if unknown:
        raise InputError(f"{path}: unknown key {unknown[0]!r}")
    leds = table.get("led")
    if not isinstance(leds, list) or not all(isinstance(led, dict) for led in leds):
        raise InputError(f"{path}: needs [[led]] tables with gain and lambertian_order")
    for k, led in enumerate(leds):
        if set(led) != {"gain", "lambertian_order"}:
            raise InputError(f"{path}: led {k + 1} must have exactly gain and lambertian_order")
        if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in led.values()):
            raise InputError(f"{path}: led {k + 1}: gain and lambertian_order must be numbers")
    return Calibration(
        gains=tuple(float(led["gain"]) for led in leds),
        lambertian_orders=tuple(float(led["lambertian_order"]) for led in leds),
        flights=tuple(str(f) for f in table.get("flights", [])),
    )

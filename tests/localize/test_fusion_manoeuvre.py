"""Fusion's horizontal motion model scaled to the flight's manoeuvring (fusion.manoeuvre)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from firefly_vlp.localize import get_localizer
from firefly_vlp.localize.fusion.manoeuvre import LONG_S, SHORT_S, ManoeuvreLevel
from firefly_vlp.log import FlightLog

G = 9.80665


def run(tilt_rad: np.ndarray, step_s: float = 0.1, reference: float = 0.2) -> float:
    """The level ÷ reference after a pitch series (one sample per step)."""
    level = ManoeuvreLevel(reference)
    ratio = 1.0
    for k, pitch in enumerate(tilt_rad):
        ratio = level.update(k * step_s, np.array([0.0, float(pitch), 0.3]))
    return ratio


def test_a_hovering_drone_reads_no_manoeuvre_whatever_its_constant_tilt() -> None:
    # A constant tilt is the attitude estimate's offset (or a steady wind), not a manoeuvre; the
    # level starts at the reference and forgets it over MEAN_S.
    assert run(np.zeros(1200)) < 0.01
    assert run(np.full(1200, math.radians(5.0))) < 0.01


def test_the_level_is_the_band_passed_sideways_acceleration() -> None:
    # Pitch swinging with period T: the sideways acceleration g·tan θ through the first-order
    # band-pass (low-pass SHORT_S less low-pass LONG_S) has rms amplitude·|H(ω)|/√2.
    period, amplitude = 4.0, math.radians(3.0)
    t = np.arange(0.0, 120.0, 0.1)
    pitch = amplitude * np.sin(2 * np.pi * t / period)
    w = 2 * np.pi / period
    gain = abs(1 / (1 + 1j * w * SHORT_S) - 1 / (1 + 1j * w * LONG_S))
    expected = G * math.tan(amplitude) * gain / math.sqrt(2)
    assert run(pitch, reference=1.0) == pytest.approx(expected, rel=0.05)
    # Twice the manoeuvre, twice the level.
    assert run(2 * pitch) == pytest.approx(2 * run(pitch), rel=0.02)


def test_a_reference_the_flight_never_reaches_changes_no_estimate(synthetic_log: FlightLog) -> None:
    off = get_localizer("fusion", manoeuvre_ref_mps2=0.0).locate(synthetic_log)
    unreached = get_localizer("fusion", manoeuvre_ref_mps2=100.0).locate(synthetic_log)
    np.testing.assert_array_equal(off.position_m, unreached.position_m)
    # A reference it exceeds widens the horizontal model: the estimates move.
    reached = get_localizer("fusion", manoeuvre_ref_mps2=0.01).locate(synthetic_log)
    assert not np.array_equal(off.position_m, reached.position_m)

"""Unit plausibility: a flight read whose stream is impossible in its SI unit is refused.

A log's streams are in SI units (:mod:`firefly_vlp.log`); the likely mistakes at the edges are
milliseconds for seconds, degrees for radians, mm/s² or g-scaled values for m/s², mm for m and
mW or µW for W.  Each gives values no drone can produce, and left alone they give ``ok`` fixes
metres off.  :func:`check_units` says which stream, which value and which mistake it looks
like, as one :class:`~firefly_vlp.errors.InputError` (exit 2 at the command line).

Each test looks at what a stream does *most of the time* (a median or a high percentile, never
a single sample), so that a short fault (a barometer step of 1e6 m, a burst of 50 g samples, a
wild reading) stays a fault for the estimators to flag (:mod:`firefly_vlp.localize.base`)
rather than a unit error.  The bounds are far outside what the eight real Firefly flights do:
their barometers move at a median 0.9-1.0 m/s sample to sample (noise), their accelerations'
95th percentile is 0.8-1.4 m/s² (t6's landing flip reaches 9.7 g for a few samples), the 95th
percentile of |roll| and |pitch| is below 0.08 rad (t6's flip reaches 3.1 rad), their sensor
streams are sampled every 20-50 ms and their median reading is 0.3-0.5 µW (their brightest
LED gives 2 mW at 10 cm).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from firefly_vlp.errors import InputError

if TYPE_CHECKING:
    from firefly_vlp.log import FlightLog

G_MPS2 = 9.80665
#: Median barometer speed sample to sample (m/s) beyond which the stream is not in metres.
MAX_BARO_SPEED_MPS = 30.0
#: 95th percentile of |acceleration| (m/s²) beyond which the stream is not in m/s².
MAX_ACCELERATION_MPS2 = 50 * G_MPS2
#: Share of attitude samples beyond ±2π, and 95th percentile of |roll|, |pitch| beyond π/2,
#: past which the attitude is not in radians.
MAX_SHARE_BEYOND_2PI = 0.01
#: Median step (s) of a sensor stream, and a log's span (s), past which times are not seconds.
MAX_SENSOR_STEP_S = 2.0
MAX_SPAN_S = 1.0e5
#: Median received power past which readings are not watts: 1 W, or what the testbed's
#: brightest LED gives at ``MIN_LED_DISTANCE_M`` on its axis (K / d², 2-6 mW in the presets),
#: whichever is less.  A photodiode on a drone reads µW; µW given as W is refused, mW given
#: as W (a median of a few mW) is not always told apart.
MAX_POWER_W = 1.0
MIN_LED_DISTANCE_M = 0.1
#: Median true position beyond this multiple of the room's size: not metres.
MAX_ROOM_MULTIPLE = 10.0


def check_units(log: FlightLog) -> FlightLog:
    """``log`` itself, or :class:`InputError` naming the stream, the value and the likely unit
    mistake if one of its streams is impossible in its SI unit (see the module docstring).

    :func:`~firefly_vlp.io.load_flight` checks every flight it reads (the edge where units
    come in); a log built in code may be checked with it too."""
    where = f"flight {log.name}"
    for name in ("acceleration", "attitude", "barometer", "power"):
        stream = getattr(log, name)
        if stream is None:  # a stream the log does not have
            continue
        steps = np.diff(stream.t_s)
        if name != "power" and len(steps) and float(np.median(steps)) > MAX_SENSOR_STEP_S:
            raise InputError(
                f"{where}: stream {name}: median time step {float(np.median(steps)):g} s "
                "(a sensor sampled every few seconds?): time stamps look like milliseconds, not seconds"
            )
        span = float(stream.t_s[-1] - stream.t_s[0])
        if span > MAX_SPAN_S:
            raise InputError(
                f"{where}: stream {name}: spans {span:g} s ({span / 3600:.0f} h): "
                "time stamps look like milliseconds, not seconds"
            )
    baro = log.barometer
    speed = np.abs(np.diff(baro.values[:, 0])) / np.diff(baro.t_s) if baro is not None else np.zeros(1)
    if float(np.median(speed)) > MAX_BARO_SPEED_MPS:
        raise InputError(
            f"{where}: stream barometer: moves at a median {float(np.median(speed)):g} m/s sample "
            "to sample: not metres (millimetres?)"
        )
    acc = np.linalg.norm(log.acceleration.values, axis=-1) if log.acceleration is not None else np.zeros(1)
    p95 = float(np.percentile(acc, 95))
    if p95 > MAX_ACCELERATION_MPS2:
        raise InputError(
            f"{where}: stream acceleration: |a| is above {p95:g} m/s² ({p95 / G_MPS2:.0f} g) in 5 % "
            "of the samples: not m/s² (mm/s²?)"
        )
    att = log.attitude.values if log.attitude is not None else np.zeros((1, 3))
    beyond = float(np.mean(np.abs(att) > 2 * math.pi))
    tilt95 = float(np.percentile(np.abs(att[:, :2]), 95))
    if beyond > MAX_SHARE_BEYOND_2PI or tilt95 > math.pi / 2:
        worst = float(np.max(np.abs(att)))
        raise InputError(
            f"{where}: stream attitude: values up to {worst:g} (roll/pitch above {tilt95:g} in 5 % "
            "of the samples): not radians (degrees?)"
        )
    power = log.power.values if log.power is not None else np.zeros((1, 1))
    readings = power[np.isfinite(power) & (power > 0)]
    brightest = float(np.max(log.testbed.power_constants_w)) / MIN_LED_DISTANCE_M**2
    limit = min(MAX_POWER_W, brightest)
    if readings.size and float(np.median(readings)) > limit:
        raise InputError(
            f"{where}: stream power: median reading {float(np.median(readings)):g} W on a photodiode "
            f"(the brightest LED gives {brightest:.3g} W at {MIN_LED_DISTANCE_M} m): not watts (µW or mW?)"
        )
    if log.truth is not None:
        room = float(max(log.testbed.room_m))
        size = float(np.median(np.max(np.abs(log.truth.values), axis=-1)))
        if size > MAX_ROOM_MULTIPLE * room:
            raise InputError(
                f"{where}: stream truth: positions a median {size:g} from the origin in a room of "
                f"{room:g} m: not metres (millimetres?)"
            )
    return log

"""A log's named variables made into a FlightLog through a :class:`~firefly_vlp.io.mapping.LogMapping`.

:func:`flight_from_samples` takes ``{name: (t_s, values)}`` (a cfclient CSV export, a uSD-card event
log, the paper's MATLAB tables, a live cflib session) and the mapping, picks each stream's first
source whose variables are all there, and converts.  Conversions, in this order:

* values × unit scale (µW → W, g → m/s², deg → rad, ...);
* attitude: ``legacy_pitch`` negates the logged pitch (the Crazyflie's ``stabilizer.pitch`` has
  the inverted legacy sign), giving the true ZYX attitude in the log's frame;
* acceleration in the ``body`` frame is rotated to the log's world frame with that attitude
  (sample-and-hold of the latest attitude sample), and gravity is removed where it is included;
* ``[frame]``: a position (truth, world-frame acceleration) becomes ``origin_m + A·p`` with A the
  signed axis permutation ``axes``; an attitude becomes ``attitude_axes`` (a signed permutation
  of roll, pitch, yaw) with ``yaw_offset_deg`` added to the yaw.
"""

from __future__ import annotations

import numpy as np

from firefly_vlp.attitude import STANDARD_GRAVITY_MPS2, complementary_attitude
from firefly_vlp.channel import rotation_matrix
from firefly_vlp.errors import InputError
from firefly_vlp.io.mapping import (
    UNITS,
    WIDTHS,
    AccelerationSource,
    AttitudeSource,
    LogMapping,
    Samples,
    Source,
)
from firefly_vlp.log import FlightLog, Stream
from firefly_vlp.testbed import FloatArray, Testbed, preset


def _to_si(values: FloatArray, stream: str, unit: str) -> FloatArray:
    if unit in ("deg", "deg/s"):
        return np.radians(values)
    scale = UNITS[stream][unit]
    return values if scale == 1.0 else values * scale


def _stream_samples(
    samples: Samples, source: Source, stream: str, where: str
) -> tuple[FloatArray, FloatArray]:
    """One source's variables as (t_s (n,), values (n, k)); they must share their time stamps."""
    t0 = np.asarray(samples[source.variables[0]][0], dtype=float)
    columns = []
    for v in source.variables:
        t, values = samples[v]
        t = np.asarray(t, dtype=float)
        if t.shape != t0.shape or not np.array_equal(t, t0):
            raise InputError(
                f"{where}: stream {stream}: variables {source.variables[0]} and {v} are logged at "
                "different times (log a stream's variables in one log block)"
            )
        columns.append(np.asarray(values, dtype=float))
    return t0, np.stack(columns, axis=-1)


def _latest(t_s: FloatArray, stream_t: FloatArray, stream_v: FloatArray) -> FloatArray:
    """The latest sample at or before each time (the first one before the stream starts)."""
    k = np.maximum(np.searchsorted(stream_t, t_s, side="right") - 1, 0)
    return stream_v[k]


def flight_from_samples(
    samples: Samples,
    mapping: LogMapping,
    *,
    name: str,
    where: str,
    testbed: Testbed | None = None,
    truth_log: tuple[FloatArray, FloatArray] | None = None,
    truth_attitude_log: tuple[FloatArray, FloatArray] | None = None,
) -> FlightLog:
    """A FlightLog from raw samples (``name -> (t_s, values)``) through ``mapping``.

    ``truth_log`` / ``truth_attitude_log`` (t_s, (n, 3)) replace the truth source with an
    external one (motion capture) in the log's own frame: metres, and true ZYX radians.
    ``where`` names the input in error messages.
    """
    testbed = testbed or preset(mapping.testbed)
    chosen = mapping.choose(samples)
    frame = mapping.frame
    streams: dict[str, Stream] = {}

    partial = [
        (stream, [v for v in s.variables if v not in samples])
        for stream in ("power", *WIDTHS)
        if stream not in chosen
        for s in getattr(mapping, stream)
        if any(v in samples for v in s.variables)
    ]
    if partial:
        stream, missing = partial[0]
        raise InputError(
            f"{where}: stream {stream}: variable {missing[0]} is missing (the others are logged)"
        )

    def raw(stream: str) -> tuple[FloatArray, FloatArray]:
        source = chosen[stream]
        t, v = _stream_samples(samples, source, stream, where)
        return t, _to_si(v, stream, source.unit)

    if "power" in chosen:
        t, v = raw("power")
        if v.shape[1] != testbed.n_leds:
            raise InputError(
                f"{where}: {v.shape[1]} power variables for testbed {testbed.name} of {testbed.n_leds} LEDs"
            )
        streams["power"] = Stream(t, v)
    if "barometer" in chosen:
        streams["barometer"] = Stream(*raw("barometer"))
    gyro = raw("gyroscope") if "gyroscope" in chosen else None
    if gyro is not None:
        streams["gyroscope"] = Stream(*gyro)

    # The true attitude in the log's frame (rad): logged, or estimated from the IMU.
    attitude_log: tuple[FloatArray, FloatArray] | None = None
    acc_source = chosen.get("acceleration")
    if "attitude" in chosen:
        t, v = raw("attitude")
        source = chosen["attitude"]
        assert isinstance(source, AttitudeSource)
        if source.legacy_pitch:
            v = v * np.array([1.0, -1.0, 1.0])
        attitude_log = (t, v)
        if source.unit == "deg":  # convert the degrees as logged, exactly as the paper did
            _, deg = _stream_samples(samples, source, "attitude", where)
            if source.legacy_pitch:
                deg = deg * np.array([1.0, -1.0, 1.0])
            streams["attitude"] = Stream(t, np.radians(frame.attitude_deg(deg)))
        else:
            streams["attitude"] = Stream(t, frame.attitude_rad(v))
    elif (
        mapping.attitude_from_imu
        and gyro is not None
        and isinstance(acc_source, AccelerationSource)
        and acc_source.frame == "body"
    ):
        t_acc, acc = raw("acceleration")
        attitude_log = (gyro[0], complementary_attitude(gyro[0], gyro[1], _latest(gyro[0], t_acc, acc)))
        streams["attitude"] = Stream(attitude_log[0], frame.attitude_rad(attitude_log[1]))

    if isinstance(acc_source, AccelerationSource):
        t, a = raw("acceleration")
        if acc_source.frame == "body":
            if attitude_log is None:
                raise InputError(
                    f"{where}: stream acceleration: body-frame variables need an attitude to reach "
                    "the world frame (log one, or the gyroscope)"
                )
            rot = rotation_matrix(_latest(t, *attitude_log))
            a = np.einsum("nij,nj->ni", rot, a)
        if acc_source.gravity:
            a = a - np.array([0.0, 0.0, STANDARD_GRAVITY_MPS2])
        streams["acceleration"] = Stream(t, frame.vector(a))

    if truth_log is not None:
        streams["truth"] = Stream(truth_log[0], frame.position(truth_log[1]))
    elif "truth" in chosen:
        t, p = raw("truth")
        streams["truth"] = Stream(t, frame.position(p))
    if truth_attitude_log is not None:
        streams["truth_attitude"] = Stream(truth_attitude_log[0], frame.attitude_rad(truth_attitude_log[1]))

    if not streams:
        raise InputError(
            f"{where}: none of the mapping's variables is in the log "
            f"(expects some of {', '.join(mapping.variables()[:8])}, ...)"
        )
    try:
        return FlightLog(name=name, testbed=testbed, takeoff_height_m=frame.takeoff_height_m, **streams)
    except InputError as exc:
        raise InputError(f"{where}: {exc}") from None

"""The log mapping: which logged variable is which FlightLog stream, in what unit and frame.

A Crazyflie log (a cfclient CSV export, a uSD-card event log, the paper's MATLAB tables, a live
cflib session) is a set of named variables, each a time series on the Crazyflie clock:
``{"PD_ADC.Pr_1": (t_s, values), "baro.asl": (t_s, values), ...}``.  A :class:`LogMapping`
says which of them make each stream of a :class:`~firefly_vlp.log.FlightLog`, their units, and
how the log's frame reaches the testbed frame.  It is loaded from TOML at the edge
(:func:`load_mapping`); :meth:`LogMapping.firefly_deck` is the built-in default.

Each stream lists one or more *sources*, tried in order: the first whose variables are all in
the log is used (a cfclient export of the Firefly deck logs ``stateEstimate.ax/ay/az``, a uSD
log ``acc.x/y/z``).  A stream none of whose sources is in the log is absent (a partial log).

How samples become the streams (units, attitude sign, body-frame acceleration, the
frame) is :mod:`~firefly_vlp.io.mapped_flight`.

The Firefly logs' frame is this default: origin (1, 1, 0.2), axes unchanged, and so the
attitude unchanged too (the true ZYX roll, pitch, yaw of the log's frame, once ``legacy_pitch``
has undone the Crazyflie's inverted ``stabilizer.pitch``).  The paper's analysis mapped the
attitude as roll' = pitch, pitch' = −roll, yaw' = yaw − 90° (as logged): that turns the tilt by
90° *and mirrors it*, and a mirror is no rotation.  The data say so: a quadrotor accelerates
sideways by tilting its thrust, g·(u_x, u_y)/u_z with u its up axis, and against the truth's
second derivative that acceleration correlates +0.91 to +0.96 in x and +0.86 to +0.95 in y on
the eight real flights with the attitude unchanged, but −0.91 to −0.95 in x under the paper's
mapping; on Bitcraze's uSD flight +0.97 / +0.98 (the attitude from its IMU; the motion capture's
own +0.98 / +0.99) unchanged, +0.97 / −0.98 under it (``benchmarks/bench_attitude.py``).

The tilts are a few degrees, so the powers cannot tell the two apart (the calibrated model's
residual spread at the true pose on epochs tilted beyond 3° is the same to three decimals either
way), and the estimates move by tenths of a centimetre, mostly against the correct sign: the old,
mirrored tilt was the lucky one.  Same run (``benchmarks/bench_height.py``, mean / macro-max /
height MAE cm, old mapping -> this one): fusion under ``--calibration loo-pattern-diffuse``
12.39 / 29.22 / 7.61 -> 12.50 / 29.37 / 7.66, ``loo`` 14.26 -> 14.33, uncalibrated 19.75 ->
19.88; the smoother 13.28 -> 13.50, 14.40 -> 14.71, 17.89 -> 18.07; Firefly 26.55 -> 26.51,
18.74 -> 18.88, 22.03 -> 22.17; Indirect-H 29.07 -> 28.90, 39.88 -> 40.26, uncalibrated equal;
the uSD flight lit (``--part usd``, seeds 1-3, mean / height MAE) uncalibrated fusion 29.44 /
17.40 -> 29.61 / 17.44, Firefly 30.70 -> 30.85; LEDs known, fusion 22.43 -> 22.47, Firefly
21.07 -> 21.16; issue 17's faults within ±0.04 of their ratios.  With the tilt zeroed instead,
fusion's calibrations give 12.46 (``loo-pattern-diffuse``) and 14.32 (``loo``): between the
two signs.  It is kept for what it is, the drone's true tilt: a Crazyflie of one's own would
otherwise get a mirrored one, and a model that uses the tilt as the thrust's direction (the
sideways acceleration) needs its sign.

For a live session::

    mapping = load_mapping(path_or_None)            # the Firefly deck's default for None
    mapping.variables()                             # every variable it may use
    to_log = mapping.variables(toc_names)           # those of the sources the TOC can serve
    ...                                             # log them; collect name -> (t_s, values)
    log = flight_from_samples(samples, mapping, name="live", where="cflib session")
"""

from __future__ import annotations

import dataclasses
from collections.abc import Collection, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from firefly_vlp.attitude import STANDARD_GRAVITY_MPS2
from firefly_vlp.errors import InputError
from firefly_vlp.io.tables import build_dataclass, read_toml
from firefly_vlp.testbed import FloatArray, preset

#: Unit -> scale to SI, per kind of stream ("deg" and "deg/s" are converted with np.radians).
UNITS: dict[str, dict[str, float]] = {
    "power": {"W": 1.0, "mW": 1e-3, "uW": 1e-6, "µW": 1e-6, "nW": 1e-9},
    "barometer": {"m": 1.0},
    "acceleration": {"g": STANDARD_GRAVITY_MPS2, "m/s^2": 1.0},
    "attitude": {"deg": np.pi / 180.0, "rad": 1.0},
    "gyroscope": {"deg/s": np.pi / 180.0, "rad/s": 1.0},
    "truth": {"m": 1.0, "mm": 1e-3},
}

#: How many variables each stream takes (power: any number, one per LED).
WIDTHS = {"barometer": 1, "acceleration": 3, "attitude": 3, "gyroscope": 3, "truth": 3}

#: A raw recording: variable name -> (t_s (n,), values (n,)), on the log's clock in seconds.
Samples = Mapping[str, tuple[FloatArray, FloatArray]]


@dataclass(frozen=True, kw_only=True)
class Source:
    """Variables (in stream column order) and the unit they are logged in."""

    variables: tuple[str, ...]
    unit: str


@dataclass(frozen=True, kw_only=True)
class AccelerationSource(Source):
    """Acceleration variables: ``frame`` "world" (the state estimate) or "body" (the IMU), and
    whether they include gravity (an accelerometer reads +1 g up at rest)."""

    frame: Literal["world", "body"] = "world"
    gravity: bool = False


@dataclass(frozen=True, kw_only=True)
class AttitudeSource(Source):
    """Roll, pitch, yaw variables; ``legacy_pitch`` when the logged pitch has the inverted sign."""

    legacy_pitch: bool = True


@dataclass(frozen=True, kw_only=True)
class FrameMapping:
    """The log's frame in the testbed frame (see the module docstring).

    ``axes[i]`` is the log axis (``x``, ``-y``, ...) that becomes testbed axis i;
    ``attitude_axes[i]`` the log angle (``roll``, ``-pitch``, ...) that becomes angle i, and
    ``yaw_offset_deg`` is added to the yaw: axes turned by a yaw θ keep roll and pitch as they
    are and add θ to the yaw (R' = Rz(θ)·R), so the attitude axes stay ``roll, pitch, yaw``
    unless the log's own angles follow another convention (a swap of roll and pitch is a turn of
    the body frame, true to first order in the tilt only; a single sign flip is a mirror);
    ``takeoff_height_m`` is the photodiode's height on the take-off pad, when known.
    """

    origin_m: tuple[float, float, float] = (1.0, 1.0, 0.2)
    axes: tuple[str, str, str] = ("x", "y", "z")
    attitude_axes: tuple[str, str, str] = ("roll", "pitch", "yaw")
    yaw_offset_deg: float = 0.0
    takeoff_height_m: float | None = 0.2

    def __post_init__(self) -> None:
        _signed_permutation(self.axes, ("x", "y", "z"), "frame.axes")
        _signed_permutation(self.attitude_axes, ("roll", "pitch", "yaw"), "frame.attitude_axes")

    def position(self, p_log: FloatArray) -> FloatArray:
        """Log-frame positions (n, 3) in the testbed frame."""
        return _apply_axes(p_log, self.axes, ("x", "y", "z")) + np.asarray(self.origin_m)

    def vector(self, v_log: FloatArray) -> FloatArray:
        """Log-frame vectors (n, 3) (an acceleration) in the testbed frame's axes."""
        return _apply_axes(v_log, self.axes, ("x", "y", "z"))

    def attitude_deg(self, att_deg: FloatArray) -> FloatArray:
        """True log-frame roll, pitch, yaw (n, 3) in degrees -> testbed convention, degrees."""
        out = _apply_axes(att_deg, self.attitude_axes, ("roll", "pitch", "yaw"))
        out[:, 2] = out[:, 2] + self.yaw_offset_deg
        return out

    def attitude_rad(self, att_rad: FloatArray) -> FloatArray:
        """As :meth:`attitude_deg`, in radians."""
        out = _apply_axes(att_rad, self.attitude_axes, ("roll", "pitch", "yaw"))
        out[:, 2] = out[:, 2] + np.radians(self.yaw_offset_deg)
        return out


@dataclass(frozen=True, kw_only=True)
class MocapMapping:
    """Columns of a motion-capture file after its time column (in ``time_unit``).

    ``layout = "markers"``: one (x, y, z) per marker, named by ``markers`` (``centre``, ``+x``,
    ``-x``, ``+y``, ``-y``: where it sits on the body; the body's axes come from the ±x and ±y
    pairs).  ``layout = "pose"``: x, y, z (m) and roll, pitch, yaw (deg).  ``height_reference`` is
    the logged range sensor (downward distance, m) the clocks are aligned on when present; else
    the truth source's z.  ``marker_event`` is the log's marker on/off event variable.
    """

    layout: Literal["markers", "pose"] = "markers"
    markers: tuple[str, ...] = ("centre", "-x", "+x", "-y", "+y")
    time_unit: Literal["ms", "s"] = "ms"
    height_reference: str = "estTOF:distance"
    marker_event: str = "activeMarkerModeChanged:mode"


def _sources(*specs: tuple[str, ...], unit: str) -> tuple[Source, ...]:
    return tuple(Source(variables=v, unit=unit) for v in specs)


@dataclass(frozen=True, kw_only=True)
class LogMapping:
    """Which logged variables make which stream (see the module docstring)."""

    testbed: str = "firefly-logs"
    power: tuple[Source, ...] = _sources(tuple(f"PD_ADC.Pr_{i}" for i in range(1, 5)), unit="uW")
    barometer: tuple[Source, ...] = _sources(("baro.asl",), unit="m")
    acceleration: tuple[AccelerationSource, ...] = (
        AccelerationSource(variables=("stateEstimate.ax", "stateEstimate.ay", "stateEstimate.az"), unit="g"),
        AccelerationSource(variables=("acc.x", "acc.y", "acc.z"), unit="g", frame="body", gravity=True),
    )
    attitude: tuple[AttitudeSource, ...] = (
        AttitudeSource(variables=("stabilizer.roll", "stabilizer.pitch", "stabilizer.yaw"), unit="deg"),
    )
    #: Without an attitude source in the log: estimate it from the gyroscope and a body-frame
    #: accelerometer (a complementary filter, as the Crazyflie's own default estimator).
    attitude_from_imu: bool = True
    gyroscope: tuple[Source, ...] = _sources(("gyro.x", "gyro.y", "gyro.z"), unit="deg/s")
    truth: tuple[Source, ...] = _sources(("stateEstimate.x", "stateEstimate.y", "stateEstimate.z"), unit="m")
    frame: FrameMapping = field(default_factory=FrameMapping)
    mocap: MocapMapping = field(default_factory=MocapMapping)

    def __post_init__(self) -> None:
        preset(self.testbed)  # an unknown preset is refused now, by name
        for stream in ("power", *WIDTHS):
            for i, source in enumerate(getattr(self, stream)):
                where = f"mapping {stream}[{i}]"
                if source.unit not in UNITS[stream]:
                    raise InputError(
                        f"{where}: unit {source.unit!r} unknown (known: {', '.join(UNITS[stream])})"
                    )
                width = WIDTHS.get(stream)
                if width is not None and len(source.variables) != width:
                    raise InputError(f"{where}: needs {width} variable(s), got {len(source.variables)}")
                if not source.variables or len(set(source.variables)) != len(source.variables):
                    raise InputError(f"{where}: variables must be distinct and not empty")

    @classmethod
    def firefly_deck(cls) -> LogMapping:
        """The built-in default: the Firefly photodiode deck on a Crazyflie (module docstring)."""
        return cls()

    def variables(self, available: Collection[str] | None = None) -> tuple[str, ...]:
        """Every logged variable name this mapping can use, each once, in stream order; with
        ``available`` (a log TOC's names), only those of the sources :meth:`choose` picks: the
        variables a live session should log."""
        if available is not None:
            names = [v for s in self.choose(available).values() for v in s.variables]
        else:
            names = [v for stream in ("power", *WIDTHS) for s in getattr(self, stream) for v in s.variables]
        return tuple(dict.fromkeys(names))

    def choose(self, available: Collection[str]) -> dict[str, Source]:
        """Per stream, the first source whose variables are all in ``available`` (streams with
        none are left out).  For a live session, ``available`` is the log TOC's names and the
        chosen sources' variables are the ones to log."""
        have = set(available)
        chosen: dict[str, Source] = {}
        for stream in ("power", *WIDTHS):
            for source in getattr(self, stream):
                if all(v in have for v in source.variables):
                    chosen[stream] = source
                    break
        return chosen


def _signed_permutation(axes: tuple[str, ...], names: tuple[str, ...], where: str) -> None:
    bare = [a.lstrip("+-") for a in axes]
    if sorted(bare) != sorted(names) or any(a.count("-") + a.count("+") > 1 for a in axes):
        raise InputError(f"mapping {where}: {list(axes)} is not a signed order of {', '.join(names)}")


def _apply_axes(values: FloatArray, axes: tuple[str, ...], names: tuple[str, ...]) -> FloatArray:
    v = np.asarray(values, dtype=float)
    columns = []
    for a in axes:
        column = v[:, names.index(a.lstrip("+-"))]
        columns.append(-column if a.startswith("-") else column)
    return np.stack(columns, axis=-1)


_SOURCE_TYPES: dict[str, type[Source]] = {
    "power": Source,
    "barometer": Source,
    "acceleration": AccelerationSource,
    "attitude": AttitudeSource,
    "gyroscope": Source,
    "truth": Source,
}


def mapping_from_table(table: Any, where: str) -> LogMapping:
    """A LogMapping from a TOML table: keys replace the default's (a stream's list of sources
    replaces the default's whole list; ``power = []`` drops the stream)."""
    if not isinstance(table, dict):
        raise InputError(f"{where}: expected a table")
    table = dict(table)
    base = LogMapping.firefly_deck()
    values: dict[str, Any] = {}
    for stream, cls in _SOURCE_TYPES.items():
        if stream not in table:
            continue
        raw = table.pop(stream)
        raw = [raw] if isinstance(raw, dict) else raw
        if not isinstance(raw, list):
            raise InputError(f"{where}.{stream}: expected a table or a list of tables")
        values[stream] = tuple(build_dataclass(cls, s, f"{where}.{stream}[{i}]") for i, s in enumerate(raw))
    try:
        rest = build_dataclass(LogMapping, table, where, base)
        return dataclasses.replace(rest, **values)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{where}: {exc}") from None


def load_mapping(path: str | Path | None) -> LogMapping:
    """The mapping in the TOML file ``path`` (None: the built-in Firefly-deck default)."""
    if path is None:
        return LogMapping.firefly_deck()
    path = Path(path)
    table = read_toml(path, missing=f"{path}: no such mapping file")
    return mapping_from_table(table, str(path))


def default_mapping_toml() -> str:
    """The built-in mapping as a TOML text (what the README shows)."""
    from firefly_vlp.io.toml_write import dumps as toml_dumps

    m = LogMapping.firefly_deck()
    table: dict[str, Any] = {"testbed": m.testbed, "attitude_from_imu": m.attitude_from_imu}
    for stream in ("power", *WIDTHS):
        table[stream] = [
            {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(s).items()}
            for s in getattr(m, stream)
        ]
    for key in ("frame", "mocap"):
        table[key] = {
            k: list(v) if isinstance(v, tuple) else v
            for k, v in dataclasses.asdict(getattr(m, key)).items()
            if v is not None
        }
    return toml_dumps(table)  # arrays inline


__all__ = [
    "STANDARD_GRAVITY_MPS2",
    "AccelerationSource",
    "AttitudeSource",
    "FrameMapping",
    "LogMapping",
    "MocapMapping",
    "Samples",
    "Source",
    "default_mapping_toml",
    "load_mapping",
    "mapping_from_table",
]

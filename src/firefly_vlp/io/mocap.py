"""Motion-capture truth: read a recording, align it to the Crazyflie's clock and frame.

A recording (``.npy`` array or CSV) is a time column, then per row either the markers'
positions (``layout = "markers"``: x, y, z per marker, in the order the mapping's ``mocap.markers``
names them) or a pose (``layout = "pose"``: x, y, z m, roll, pitch, yaw deg).  A CSV has a header
whose first name is ``t_ms`` or ``t_s``; a ``.npy`` array's time is in the mapping's
``mocap.time_unit``.  Rows with a NaN (markers not seen) are dropped.

Alignment, in the log's own frame (before the mapping's ``[frame]``):

1. **Clock.**  t_log = t0 + (t_mocap − t_mocap,0)·(1 + drift) − offset.  A first guess from the
   log's marker on/off events (the first and last rows the mocap saw are the markers switching
   on and off: offset, and drift when both are there); then a grid over ±3 s around the guess
   (without events: over every start that overlaps half the shorter recording, 0.05 s steps)
   and a robust least-squares fit of (offset, drift, height bias) that lines the mocap height up
   with the log's downward range sensor (``estTOF``), or its position estimate's z when it has
   none.  Drift is fitted when the recording spans more than 10 s.  A height fit worse than
   10 cm RMS is warned about (DataWarning).
2. **Space.**  A rigid fit (Kabsch, rotation about the vertical only: both frames have z up,
   gravity, so a tilt between them would only fit the on-board estimate's drift) of the mocap
   positions onto the log's position estimate (the mapping's ``truth`` source) at the same
   times.  The residual (RMS, m) is how well the two agree: it includes the on-board estimate's
   own drift.

The body's attitude comes from its markers: x along the (−x → +x) pair, y along (−y → +y),
orthogonalised; with a pose, from the pose's angles.
"""

from __future__ import annotations

import csv
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from firefly_vlp.attitude import attitude_from_rotation
from firefly_vlp.channel import rotation_matrix
from firefly_vlp.errors import InputError
from firefly_vlp.io.mapping import LogMapping
from firefly_vlp.log import DataWarning
from firefly_vlp.testbed import FloatArray

#: Below this span (s) only the clock offset is fitted, not its drift.
MIN_DRIFT_SPAN_S = 10.0
#: Half-width (s) of the grid search for the clock offset around the first guess.
SEARCH_S = 3.0
#: A height fit worse than this (m RMS) is said to be poor (a DataWarning).
POOR_HEIGHT_RMS_M = 0.10


@dataclass(frozen=True)
class MocapRecording:
    """Rows seen by the mocap: ``t_s`` (n,) on its own clock, ``position_m`` (n, 3) of the body
    and ``rotation`` (n, 3, 3) body to mocap world."""

    t_s: FloatArray
    position_m: FloatArray
    rotation: FloatArray


@dataclass(frozen=True)
class MocapAlignment:
    """The truth on the log's clock and in its frame, and how well it fits."""

    t_s: FloatArray
    position_m: FloatArray
    attitude_rad: FloatArray
    offset_s: float
    drift_ppm: float
    rotation_deg: float
    residual_m: float
    height_residual_m: float
    height_reference: str

    def describe(self) -> str:
        """One line for the user."""
        return (
            f"motion capture aligned: clock offset {self.offset_s:.3f} s, drift {self.drift_ppm:.0f} ppm, "
            f"height RMS {100 * self.height_residual_m:.2f} cm against {self.height_reference}; "
            f"rigid fit (yaw {self.rotation_deg:.1f}°) residual RMS {100 * self.residual_m:.2f} cm "
            "against the on-board position estimate"
        )


def _table(path: Path, default_unit: str) -> tuple[np.ndarray, str]:
    if path.suffix.lower() == ".npy":
        try:
            array = np.load(path, allow_pickle=False)
        except (ValueError, OSError, EOFError) as exc:
            raise InputError(f"{path}: not a readable .npy array ({exc})") from None
        if array.ndim != 2 or not np.issubdtype(array.dtype, np.number):
            raise InputError(f"{path}: expected a 2D numeric array, got shape {array.shape} of {array.dtype}")
        return np.asarray(array, dtype=float), default_unit
    try:
        with path.open(newline="") as f:
            rows = list(csv.reader(f))
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: not a readable CSV ({exc})") from None
    if not rows or rows[0][:1] not in (["t_ms"], ["t_s"]):
        raise InputError(f"{path}: the header's first column must be t_ms or t_s")
    unit = rows[0][0][2:]
    try:
        array = np.array([[float(c) for c in row] for row in rows[1:]], dtype=float)
    except ValueError:
        raise InputError(f"{path}: non-numeric cell") from None
    if array.ndim != 2 or array.shape[1] != len(rows[0]):
        raise InputError(f"{path}: every row needs {len(rows[0])} cells")
    return array, unit


def read_mocap(path: str | Path, mapping: LogMapping) -> MocapRecording:
    """The rows the mocap saw, as positions and body rotations (see the module docstring)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such motion-capture file")
    spec = mapping.mocap
    array, unit = _table(path, spec.time_unit)
    width = 1 + (3 * len(spec.markers) if spec.layout == "markers" else 6)
    if array.shape[1] != width:
        rest = (
            "x, y, z of " + ", ".join(spec.markers)
            if spec.layout == "markers"
            else "x, y, z, roll, pitch, yaw"
        )
        raise InputError(f"{path}: {array.shape[1]} columns, expected {width} (time, then {rest})")
    seen = np.all(np.isfinite(array), axis=1)
    array = array[seen]
    if len(array) < 10:
        raise InputError(f"{path}: fewer than 10 rows with every marker seen")
    t = array[:, 0] * (1e-3 if unit == "ms" else 1.0)
    if np.any(np.diff(t) <= 0):
        raise InputError(f"{path}: time is not strictly increasing")
    if spec.layout == "pose":
        return MocapRecording(t, array[:, 1:4], rotation_matrix(np.radians(array[:, 4:7])))
    markers = array[:, 1:].reshape(len(array), len(spec.markers), 3)
    names = list(spec.markers)
    missing = [m for m in ("centre", "+x", "-x", "+y", "-y") if m not in names]
    if missing:
        raise InputError(f"mapping mocap.markers: needs centre, +x, -x, +y and -y (no {missing[0]})")
    x = markers[:, names.index("+x")] - markers[:, names.index("-x")]
    y = markers[:, names.index("+y")] - markers[:, names.index("-y")]
    x = x / np.linalg.norm(x, axis=-1, keepdims=True)
    z = np.cross(x, y)
    z = z / np.linalg.norm(z, axis=-1, keepdims=True)
    y = np.cross(z, x)
    return MocapRecording(t, markers[:, names.index("centre")], np.stack([x, y, z], axis=-1))


def _map_time(t: FloatArray, t0: float, offset: float, drift: float) -> FloatArray:
    return t0 + (t - t0) * (1.0 + drift) - offset


def _height_residuals(
    params: np.ndarray, rec: MocapRecording, ref_t: FloatArray, ref_z: FloatArray, t0: float
) -> np.ndarray:
    offset, drift_ppm, bias = params
    t = _map_time(rec.t_s, t0, offset, drift_ppm * 1e-6)
    z = np.interp(ref_t, t, rec.position_m[:, 2], left=np.nan, right=np.nan)
    r = z + bias - ref_z
    return np.where(np.isfinite(r), r, 0.0)


def align_mocap(
    rec: MocapRecording, samples: Mapping[str, tuple[FloatArray, FloatArray]], mapping: LogMapping, where: str
) -> MocapAlignment:
    """Align ``rec`` to the log's clock and frame (see the module docstring)."""
    chosen = mapping.choose(samples)
    if "truth" not in chosen:
        raise InputError(
            f"{where}: aligning motion capture needs the log's position estimate "
            f"({', '.join(mapping.truth[0].variables) if mapping.truth else 'a truth source'})"
        )
    est_vars = chosen["truth"].variables
    est_t = np.asarray(samples[est_vars[0]][0], dtype=float)
    est_p = np.stack([np.asarray(samples[v][1], dtype=float) for v in est_vars], axis=-1)
    ref_name = mapping.mocap.height_reference
    if ref_name in samples:
        ref_t, ref_z = (np.asarray(a, dtype=float) for a in samples[ref_name])
    else:
        ref_name, ref_t, ref_z = est_vars[2], est_t, est_p[:, 2]
    t0 = float(rec.t_s[0])
    span = float(rec.t_s[-1] - t0)

    # First guess: the marker events, else the start of the log.
    offset, drift, guessed = t0 - float(ref_t[0]), 0.0, False
    event = samples.get(mapping.mocap.marker_event)
    if event is not None:
        ev_t, ev_v = (np.asarray(a, dtype=float) for a in event)
        on = ev_t[ev_v != 0]
        if len(on):
            off = ev_t[(ev_v == 0) & (ev_t > on[0])]
            offset, guessed = t0 - float(on[0]), True
            if len(off) and span > MIN_DRIFT_SPAN_S:
                drift = (float(off[0]) - float(on[0])) / span - 1.0
    # Grid over the offset (the events and the mocap's first row need not coincide); without
    # events, over every start that overlaps half the shorter recording.
    ref_span = float(ref_t[-1] - ref_t[0])
    needed = max(20.0, 0.5 * min(span, ref_span) * len(ref_t) / max(ref_span, 1e-9))
    if guessed:
        grid = offset + np.arange(-SEARCH_S, SEARCH_S, 0.01)
    else:
        starts = np.arange(ref_t[0] - span / 2, ref_t[-1] - min(span, ref_span) / 2, 0.05)
        grid = t0 - starts

    def spread(o: float) -> float:
        r = _height_residuals(np.array([o, drift * 1e6, 0.0]), rec, ref_t, ref_z, t0)
        used = r != 0
        if used.sum() < needed:
            return np.inf
        d = r[used]
        return float(np.median(np.abs(d - np.median(d))))

    spreads = np.array([spread(o) for o in grid])
    if not np.isfinite(spreads).any():
        raise InputError(
            f"{where}: the motion capture's heights never overlap the log's {ref_name} enough to align"
        )
    offset = float(grid[int(np.argmin(spreads))])
    r0 = _height_residuals(np.array([offset, drift * 1e6, 0.0]), rec, ref_t, ref_z, t0)
    bias0 = -float(np.median(r0[r0 != 0])) if np.any(r0 != 0) else 0.0
    fit_drift = span > MIN_DRIFT_SPAN_S

    def residuals(p: np.ndarray) -> np.ndarray:
        full = p if fit_drift else np.array([p[0], 0.0, p[1]])
        return _height_residuals(full, rec, ref_t, ref_z, t0)

    x0 = np.array([offset, drift * 1e6, bias0]) if fit_drift else np.array([offset, bias0])
    scale = np.array([0.01, 100.0, 0.01]) if fit_drift else np.array([0.01, 0.01])
    fit = least_squares(residuals, x0, loss="soft_l1", f_scale=0.02, x_scale=scale)
    p = fit.x if fit_drift else np.array([fit.x[0], 0.0, fit.x[1]])
    offset, drift = float(p[0]), float(p[1]) * 1e-6
    height_r = residuals(fit.x)
    height_rms = float(np.sqrt(np.mean(height_r[height_r != 0] ** 2)))
    if height_rms > POOR_HEIGHT_RMS_M:
        warnings.warn(
            f"{where}: the motion capture's height fits the log's {ref_name} only to "
            f"{100 * height_rms:.1f} cm RMS: check the clocks and the recording",
            DataWarning,
            stacklevel=2,
        )
    t_log = _map_time(rec.t_s, t0, offset, drift)

    # Space: yaw + translation (Kabsch in the horizontal plane, translation in 3D).
    inside = (est_t >= t_log[0]) & (est_t <= t_log[-1])
    if inside.sum() < 10:
        raise InputError(f"{where}: the motion capture and the log overlap in fewer than 10 samples")
    m = np.stack([np.interp(est_t[inside], t_log, rec.position_m[:, j]) for j in range(3)], axis=-1)
    e = est_p[inside]
    mc, ec = m.mean(axis=0), e.mean(axis=0)
    h = (m[:, :2] - mc[:2]).T @ (e[:, :2] - ec[:2])
    u, _, vt = np.linalg.svd(h)
    r2 = vt.T @ u.T
    if np.linalg.det(r2) < 0:
        vt[-1] *= -1
        r2 = vt.T @ u.T
    rot = np.eye(3)
    rot[:2, :2] = r2
    shift = ec - rot @ mc
    fitted = m @ rot.T + shift
    residual = float(np.sqrt(np.mean(np.sum((fitted - e) ** 2, axis=-1))))
    position = rec.position_m @ rot.T + shift
    attitude = attitude_from_rotation(np.einsum("ij,njk->nik", rot, rec.rotation))
    return MocapAlignment(
        t_s=t_log,
        position_m=position,
        attitude_rad=attitude,
        offset_s=offset,
        drift_ppm=drift * 1e6,
        rotation_deg=float(np.degrees(np.arctan2(r2[1, 0], r2[0, 0]))),
        residual_m=residual,
        height_residual_m=height_rms,
        height_reference=ref_name,
    )


__all__ = ["MocapAlignment", "MocapRecording", "align_mocap", "read_mocap"]

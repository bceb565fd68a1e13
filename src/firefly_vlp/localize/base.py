"""What every localizer returns, and the helpers they share.

A localizer is a frozen dataclass of its parameters with one method,
``locate(log: FlightLog) -> Estimates``: one estimate per received-power epoch, on the log's
clock, causal (the estimate at t uses only samples with time stamps ≤ t).

Every estimate carries one status, the same vocabulary for every method, the CLI and the report:

=============== ===================================================================================
``ok``          a fresh fix, no fault suspected
``degraded``    a fresh fix made while a sensor fault (a barometer spell, an implausible
                acceleration) or weak geometry (the usable LEDs on one line seen from above,
                too few LEDs, fusion's covariance too wide) is suspected: a position, less trusted
``held``        no new fix at this epoch (too few readings above the noise floor, a fix outside
                the room): the last fix, held
``none``        no fix yet: position NaN
=============== ===================================================================================

A fix is made from at least three readings that measure their LED (``Noise.usable``) and stand
above a tenth of the noise floor (:data:`FAINT_FRACTION`: a reading far below the floor is not
noise either, but a dead receiver or a unit mistake), lies in the room widened by
:data:`ROOM_MARGIN_M` and explains the readings within :data:`MAX_MODEL_MISS`; otherwise the
epoch holds the last fix (:func:`screened_fixes`).
Availability, in the evaluation's summary, is the share of epochs with an ``ok`` estimate.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from firefly_vlp.channel import line_of_sight_power
from firefly_vlp.errors import InputError
from firefly_vlp.log import FlightLog
from firefly_vlp.testbed import FloatArray, Testbed

if TYPE_CHECKING:
    import pandas as pd

#: Status of an estimate (see the module docstring): a fresh fix, a fresh fix under a suspected
#: fault or weak geometry, the last fix held, or none yet.
STATUS_OK, STATUS_DEGRADED, STATUS_HELD, STATUS_NONE = "ok", "degraded", "held", "none"
STATUSES = (STATUS_OK, STATUS_DEGRADED, STATUS_HELD, STATUS_NONE)
#: A reading below this fraction of the noise floor (``Noise.floor_w``) does not count towards
#: a fix: the bin of an LED that is not seen reads about the floor (noise), so far below it the
#: receiver is dead or the unit wrong (1e-30 W, or µW given as W would not read so).
FAINT_FRACTION = 0.1
#: A fix further than this (m) outside the room (``Testbed.room_m``) is no fix.
ROOM_MARGIN_M = 0.5
#: A fix at which the forward model misses the readings by more than this factor (the median
#: over the LEDs that count; one it does not see at all is missed without bound) explains
#: nothing: no fix (1e-30 W readings in a testbed without a noise floor put a fix at the
#: room's centre, all LEDs read alike).  The real flights' uncalibrated residuals are within a
#: factor of 2-3.
MAX_MODEL_MISS = 1e3


#: The estimates file's columns of the standard deviations, where a method gives them.
STD_COLUMNS = ("sx_m", "sy_m", "sz_m")


@dataclass(frozen=True, eq=False, repr=False)
class Estimates:
    """Time-stamped position estimates of one flight.

    t_s (n,); position_m (n, 3) testbed frame (NaN where status is "none"); evals (n,) model
    evaluations spent on each fix; n_leds (n,) usable LEDs; status (n,) one of :data:`STATUSES`;
    sigma_m (n, 3) the method's own standard deviations σx, σy, σz (m) of each estimate, or None
    for a method that has none (NaN at epochs without one).  Equal when every field is (NaN
    equal to NaN); :meth:`to_dataframe` is the estimates file's table.
    """

    t_s: FloatArray
    position_m: FloatArray
    evals: np.ndarray
    n_leds: np.ndarray
    status: np.ndarray
    sigma_m: FloatArray | None = None

    def __len__(self) -> int:
        return len(self.t_s)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Estimates):
            return NotImplemented
        return all(
            np.shape(a) == np.shape(b) and bool(np.array_equal(a, b, equal_nan=a.dtype.kind == "f"))
            for a, b in (
                (np.asarray(getattr(self, f.name)), np.asarray(getattr(other, f.name))) for f in fields(self)
            )
        )

    def __repr__(self) -> str:
        statuses, numbers = np.unique(self.status, return_counts=True)
        counts = ", ".join(f"{s} {n}" for s, n in zip(statuses, numbers, strict=True))
        span = f", t_s {self.t_s[0]:g}..{self.t_s[-1]:g}" if len(self) else ""
        return f"Estimates({len(self)} epochs{span}; {counts or 'empty'})"

    def to_dataframe(self) -> pd.DataFrame:
        """The estimates as the estimates file's table: t_s, x_m, y_m, z_m, status, n_leds,
        evals, and sx_m, sy_m, sz_m where the method gives standard deviations."""
        import pandas as pd

        columns = {
            "t_s": self.t_s,
            "x_m": self.position_m[:, 0],
            "y_m": self.position_m[:, 1],
            "z_m": self.position_m[:, 2],
            "status": self.status,
            "n_leds": self.n_leds,
            "evals": self.evals,
        }
        if self.sigma_m is not None:
            columns |= {name: self.sigma_m[:, k] for k, name in enumerate(STD_COLUMNS)}
        return pd.DataFrame(columns)

    @property
    def evals_per_fix(self) -> float:
        """Mean model evaluations per epoch that produced a fix (``ok`` or ``degraded``)."""
        fixed = fresh(self.status)
        return float(self.evals[fixed].mean()) if fixed.any() else 0.0

    @property
    def availability(self) -> float:
        """Share of the epochs with an ``ok`` estimate (0 for no epochs)."""
        return float(np.mean(self.status == STATUS_OK)) if len(self) else 0.0


def fresh(status: np.ndarray) -> np.ndarray:
    """Epochs whose estimate is a fresh fix: "ok" or "degraded" (n,) bool."""
    return (status == STATUS_OK) | (status == STATUS_DEGRADED)


def status_counts(status: np.ndarray) -> dict[str, int]:
    """How many estimates have each status, in :data:`STATUSES` order."""
    return {name: int(np.sum(status == name)) for name in STATUSES}


def status_summary(status: np.ndarray) -> str:
    """One phrase: "ok 200, degraded 3, held 5, none 2" (the statuses with no estimate left out)."""
    counts = status_counts(status)
    return ", ".join(f"{name} {n}" for name, n in counts.items() if n) or "no estimates"


class Localizer(Protocol):
    """Anything with a ``name`` and a causal ``locate``."""

    @property
    def name(self) -> str: ...

    def locate(self, log: FlightLog) -> Estimates: ...


def is_causal(localizer: Localizer) -> bool:
    """Whether ``localizer``'s estimate at t uses only samples at or before t (every method but
    those that say ``causal = False``, such as ``fusion-smoother``)."""
    return bool(getattr(localizer, "causal", True))


def measured(testbed: Testbed, power_w: FloatArray) -> np.ndarray:
    """Readings (n, L) that count towards a fix: usable, and their line of sight (the reading
    less the room's diffuse light, channel eq. 1b) not far below the noise floor."""
    power = np.asarray(power_w, dtype=float)
    with np.errstate(invalid="ignore"):
        return counts(testbed.noise.usable(power), line_of_sight_power(testbed, power), testbed.noise.floor_w)


def counts(usable: Any, line_of_sight_w: Any, floor_w: Any) -> Any:
    """:func:`measured`'s rule: a usable reading whose line-of-sight part is at least
    :data:`FAINT_FRACTION` of the floor (arrays or, compiled, scalars: the compiled screen
    compiles it from this source)."""
    return usable & (line_of_sight_w >= FAINT_FRACTION * floor_w)


def screened_fixes(testbed: Testbed, power_w: FloatArray, position_m: FloatArray) -> FloatArray:
    """Fixes (n, 3) with NaN where the epoch is no fix: fewer than three readings that count
    (:func:`measured`), a position outside the room by more than :data:`ROOM_MARGIN_M`, or one
    at which the forward model (level receiver) misses the readings by :data:`MAX_MODEL_MISS`."""
    from firefly_vlp.localize.compiled import screen  # numba: imported on first use

    power = np.asarray(power_w, dtype=float)
    fix = np.empty((len(position_m), 3))
    screen.screen_rows(*_screen_inputs(testbed, power, testbed.noise.usable(power), position_m), fix)
    return fix


def _screen_inputs(
    testbed: Testbed, power_w: FloatArray, usable: np.ndarray, position_m: FloatArray
) -> tuple[tuple, float, FloatArray, np.ndarray, FloatArray, FloatArray, float, float]:
    """The compiled screen's inputs (:func:`~firefly_vlp.localize.compiled.screen.screen_rows`):
    the forward model (level receiver), the floor, the readings and which are usable (the
    screen counts them by :func:`counts`), the positions, the room and its margin, the largest
    miss in log.  (Compiled: numpy's per-call cost on one row was most of a streamed epoch's.)"""
    from firefly_vlp.localize.compiled import model  # numba: imported on first use

    return (
        model.model_arrays(testbed, 0.0),
        float(testbed.noise.floor_w),
        np.ascontiguousarray(power_w, dtype=float),
        np.ascontiguousarray(usable, dtype=bool),
        np.ascontiguousarray(position_m, dtype=float),
        np.asarray(testbed.room_m, dtype=float),
        ROOM_MARGIN_M,
        _MAX_LOG_MISS,
    )


_MAX_LOG_MISS = float(np.log(MAX_MODEL_MISS))
#: Status codes of the compiled hold (:func:`~firefly_vlp.localize.compiled.screen.hold_rows`).
_STATUS_NAMES = np.array(STATUSES)


#: LEDs are on one line seen from above when the smaller spread of their horizontal positions
#: (the square root of the smaller eigenvalue of their covariance, m) is at most this fraction of
#: the larger: a 2D solve's normal matrix is then (nearly) singular, and a fix mirrored across
#: the line fits as well as the fix.  (All at one point: both spreads 0, on one line too.)
COLLINEAR_RATIO = 0.05


def on_one_line(xy_m: FloatArray, use: np.ndarray) -> np.ndarray:
    """Whether the used LEDs (..., L) of horizontal positions ``xy_m`` (L, 2) are (nearly) on one
    line seen from above (see :data:`COLLINEAR_RATIO`), (...) bool."""
    use = np.asarray(use, dtype=bool)
    w = use.astype(float)
    count = np.maximum(w.sum(-1), 1.0)[..., None]
    mean = (w @ xy_m) / count  # (..., 2)
    centred = xy_m - mean[..., None, :]  # (..., L, 2)
    cov = np.einsum("...l,...li,...lj->...ij", w, centred, centred) / count[..., None]
    eig = np.linalg.eigvalsh(cov)  # ascending
    return np.sqrt(np.maximum(eig[..., 0], 0.0)) <= COLLINEAR_RATIO * np.sqrt(np.maximum(eig[..., 1], 0.0))


def check_layout(testbed: Testbed) -> None:
    """Refuse to localize in a testbed whose LEDs all lie on one line (or at one point) seen
    from above: no fix could tell a position from its mirror image (InputError, one line).
    (The testbed itself is fine for the channel: one LED, or LEDs on a line, are models too.)"""
    if on_one_line(testbed.led_positions_m[:, :2], np.ones(testbed.n_leds, dtype=bool)):
        raise InputError(
            f"testbed {testbed.name!r}: its {testbed.n_leds} LEDs lie on one line (or at one point) "
            "seen from above: no 2D fix can tell a position from its mirror image"
        )


def weak_geometry(testbed: Testbed, usable: np.ndarray) -> np.ndarray:
    """Epochs (n,) whose usable LEDs (n, L) are (nearly) on one line seen from above
    (:func:`on_one_line`): a 2D solve from them is ill-conditioned, and its
    fix is "degraded".  (A testbed whose LEDs all lie so is refused when it is built.)"""
    use = np.atleast_2d(np.asarray(usable, dtype=bool))
    if len(use) == 1:  # a streamed epoch: one of few patterns, each decided once
        return np.array([_weak_pattern(testbed, use[0].tobytes())])
    if use.ndim == 2 and use.shape[1] <= 62:  # a flight: its few patterns, each decided once
        codes = use @ (1 << np.arange(use.shape[1], dtype=np.int64))
        _, first, inverse = np.unique(codes, return_index=True, return_inverse=True)
        return np.array([_weak_pattern(testbed, use[i].tobytes()) for i in first], dtype=bool)[inverse]
    return on_one_line(testbed.led_positions_m[:, :2], use)


#: :func:`_weak_pattern`'s answers for the last testbed (found by identity: hashing a testbed
#: at every streamed epoch cost more than the answer), by pattern.
_weak_patterns: list[tuple[Testbed, dict[bytes, bool]]] = []


def _weak_pattern(testbed: Testbed, usable: bytes) -> bool:
    """:func:`weak_geometry` of one epoch's usable LEDs (as the bytes of an (L,) bool array)."""
    if not _weak_patterns or _weak_patterns[0][0] is not testbed:
        _weak_patterns[:] = [(testbed, {})]
    known = _weak_patterns[0][1]
    weak = known.get(usable)
    if weak is None:
        if len(known) >= 1024:  # bounded, whatever the LEDs' count
            known.clear()
        use = np.frombuffer(usable, dtype=bool)[None, :]
        weak = known[usable] = bool(on_one_line(testbed.led_positions_m[:, :2], use)[0])
    return weak


def estimates_from_fixes(log: FlightLog, position_m: FloatArray, evals: np.ndarray) -> Estimates:
    """Estimates of a memoryless localizer: per-epoch fixes (n, 3), NaN where none, screened
    (:func:`screened_fixes`), flagged degraded on weak geometry, held over."""
    (power_stream,) = log.require("power")
    check_layout(log.testbed)
    return screened_estimates(log.testbed, power_stream.t_s, power_stream.values, position_m, evals)


def screened_estimates(
    testbed: Testbed,
    t_s: FloatArray,
    power_w: FloatArray,
    position_m: FloatArray,
    evals: np.ndarray,
    degraded: np.ndarray | None = None,
    before_m: FloatArray | None = None,
    *,
    usable: np.ndarray | None = None,
) -> Estimates:
    """Estimates of epochs (n,) from their fixes (n, 3), NaN where none: screened
    (:func:`screened_fixes`), flagged degraded on weak geometry or where ``degraded`` (n,),
    held over epochs without one (from ``before_m``, the last fix before them, if any).
    ``usable`` (n, L) is the readings' ``Noise.usable`` when the caller has it."""
    from firefly_vlp.localize.compiled import screen  # numba: imported on first use

    power = np.asarray(power_w, dtype=float)
    if usable is None:
        usable = testbed.noise.usable(power)
    flagged = weak_geometry(testbed, usable)
    if degraded is not None:
        flagged = flagged | degraded
    before = np.full(3, np.nan) if before_m is None else np.asarray(before_m, dtype=float)
    fix, held, status = (
        np.empty((len(power), 3)),
        np.empty((len(power), 3)),
        np.empty(len(power), dtype=np.int64),
    )
    screen.screen_rows(*_screen_inputs(testbed, power, usable, position_m), fix)
    screen.hold_rows(fix, np.ascontiguousarray(flagged), before, held, status)
    return Estimates(
        t_s=t_s, position_m=held, evals=evals, n_leds=usable.sum(-1), status=_STATUS_NAMES[status]
    )

"""Firefly step 1: height from barometer and vertical acceleration (paper §III-A).

A second-order complementary filter: the barometer height h_bar enters through a low-pass, the
world-frame vertical acceleration a_z through a double integration (high-pass).  Over a time
step dt, with e = h_bar − z::

    z  ← z + v·dt + k1·e·dt + (k2·e + a_z)·dt²/2                                 (eq. 7)
    v  ← v + (k2·e + a_z)·dt                                                      (eq. 8)

The barometer's zero drift is pulled toward the Indirect-H height h_ih with a small weight ε at
each barometer sample, only while the drone is nearly level (|roll|, |pitch| < gate), since
Indirect-H assumes a level receiver::

    h_bar ← (h_bar + Δbaro)·(1 − ε) + ε·h_ih     if level and h_ih is known        (eq. 9)
    h_bar ← h_bar + Δbaro                         otherwise

Δbaro is the change of the barometer's trailing moving average.  The accelerometer bias is the
running mean of the first samples (causal: at any time only samples already seen count).

The filter is event-driven and its recursive state is explicit: a :class:`HeightFilter` holds
it in arrays (a handful of numbers, the barometer windows and an open spell's replay, so O(1)
memory however long the flight), and one compiled function per kind of event
(:mod:`~firefly_vlp.localize.compiled.height`: acceleration, attitude, barometer, power epoch)
steps eq. 7-8 from the state's time to the event's with the latest inputs held and then takes
the event in; an epoch takes the Indirect-H height in and reports z.  These functions are the
filter's one definition: Firefly's streaming form
(:class:`~firefly_vlp.localize.firefly.FireflyStream`) calls them one sample at a time as samples
arrive (:meth:`HeightFilter.acceleration`, ...), and its batch path hands them the log's whole
event table (:meth:`HeightFilter.take_table`, from :func:`~firefly_vlp.localize.streaming.replay`,
in :data:`~firefly_vlp.log.EVENT_ORDER`), through the same compiled dispatch, one event after
another.  A sample at the same time as an epoch is used by it (causal: ≤ t).

Robustness, beyond the paper (see :class:`HeightFilterParams`): the debiased acceleration is
clipped at ``max_acceleration_mps2``, and an input is held for ``max_hold_s`` only: after that
the acceleration counts as zero and the barometer stops pulling (k1 = k2 = 0), a step being
split where an input goes stale (:func:`~firefly_vlp.localize.inputs.stale_split`).  So a gap
in a stream, or in all of them, neither integrates a stale acceleration nor pulls toward a stale barometer.

Faults, beyond the paper (see :class:`HeightFilterParams`; tested on the real flights t1 and t3
with a ±1 m barometer step and a 0.5 s 50 g burst):

* A vertical acceleration beyond ``implausible_acceleration_mps2`` (3 g; a Crazyflie's thrust
  gives at most about 1 g, the real flights stay below 0.75 g in the air) is a knock or a
  sensor fault: it is not taken in at all (neither integrated nor counted in the bias), and the
  epochs within ``max_hold_s`` of it are flagged.
* The barometer is screened sample by sample (:mod:`~firefly_vlp.localize.barometer_screen`)
  against the height the filter carries on without it: a reading that disagrees with the
  accelerometer opens a *suspect spell* in which readings are held out (eq. 7-8 do not pull
  toward the barometer, k1 = k2 = 0), ended as a transient, as motion, or as a step in the
  barometer's zero, after which the spell's samples are *replayed* from the state before it
  with the barometer re-anchored.  The epochs of an open spell are flagged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from firefly_vlp.errors import InputError
from firefly_vlp.localize.compiled.arguments import read_only
from firefly_vlp.localize.inputs import InputParams
from firefly_vlp.testbed import FloatArray


@dataclass(frozen=True, kw_only=True)
class HeightFilterParams(InputParams):
    """Complementary filter and drift-correction settings (paper's defaults).

    The accelerometer's bias, clip, fault and stale-input rules and their parameters
    (``acc_bias_samples``, ``max_acceleration_mps2``, ``max_hold_s``,
    ``implausible_acceleration_mps2``) are :class:`~firefly_vlp.localize.inputs.InputParams`,
    shared with fusion; without fresh barometer samples eq. 7-8 stop pulling toward the stale
    h_bar after ``max_hold_s`` too.
    """

    gains: tuple[float, float] = (1.4, 1.0)
    epsilon: float = 0.003
    tilt_gate_deg: float = 3.0
    baro_average_samples: int = 5
    #: Faults (see the module docstring): a barometer reading this far (m) from the median of
    #: the last ``baro_average_samples`` readings taken in opens a suspect spell, ended as a
    #: transient by ``baro_clear_after`` readings in a row back inside it or, after
    #: ``baro_step_after`` readings (1 s at the real logs' 20 Hz), as a step in the barometer's
    #: zero (re-anchored).  Chosen on the real flights t1-t4, checked on t5-t8.
    baro_fault_m: float = 0.5
    baro_clear_after: int = 3
    baro_step_after: int = 20
    #: The screen opens spells only this long (s) after the first trusted Indirect-H height
    #: and once the barometer is quiet (:func:`arm_screen`): before, the spin-up dip runs into
    #: the take-off climb on t3 and t7 (the readings rise at 2 m/s out of it), which no test of
    #: the readings alone tells from a step.  A step on the pad is left to the drift correction
    #: (eq. 9).
    baro_screen_after_s: float = 2.0

    def __post_init__(self) -> None:
        super().__post_init__()
        if not all(g > 0 for g in self.gains):
            raise InputError(f"height filter gains must be positive, got {self.gains}")
        if not 0 <= self.epsilon < 1:
            raise InputError(f"height filter epsilon must be in [0, 1), got {self.epsilon}")
        if self.baro_average_samples < 1:
            raise InputError("height filter sample counts must be at least 1")
        if not self.baro_fault_m > 0:
            raise InputError("height filter baro_fault_m must be positive")
        if not 1 <= self.baro_clear_after < self.baro_step_after:
            raise InputError("height filter needs 1 <= baro_clear_after < baro_step_after")


def kernel_params(params: HeightFilterParams, ceiling_m: float) -> FloatArray:
    """``params`` (and the room's ceiling, where the reported height is clipped) as the compiled
    kernels take them (:mod:`~firefly_vlp.localize.compiled.height`'s ``P_*`` places)."""
    return np.array(
        [
            params.gains[0],
            params.gains[1],
            params.epsilon,
            math.radians(params.tilt_gate_deg),
            params.baro_average_samples,
            params.baro_fault_m,
            params.baro_clear_after,
            params.baro_step_after,
            params.baro_screen_after_s,
            params.acc_bias_samples,
            params.max_acceleration_mps2,
            params.max_hold_s,
            params.implausible_acceleration_mps2,
            ceiling_m,
        ],
        dtype=float,
    )


class HeightFilter:
    """The height filter's state (arrays), stepped by the compiled event functions.

    Started at the take-off height when it is known; otherwise at the first Indirect-H height an
    epoch brings (:meth:`epoch`).  Events must come in time order (the caller keeps it: the
    streaming form checks every pushed sample).  One call per event (:meth:`acceleration`,
    :meth:`attitude`, :meth:`barometer`, :meth:`epoch`), or a whole event table at once
    (:meth:`take_table`): the same compiled dispatch either way.
    """

    def __init__(
        self, params: HeightFilterParams, ceiling_m: float, takeoff_height_m: float | None = None
    ) -> None:
        from firefly_vlp.localize.compiled import height as kernels  # numba: imported on first use
        from firefly_vlp.localize.compiled import height_state as layout

        self._k, self._layout = kernels, layout
        self.params = params
        self._params = kernel_params(params, ceiling_m)
        size = layout.window_starts(self._params)[-1]
        self._state = np.zeros((2, size))
        state = self._state[0]
        nan = math.nan
        z, v = (nan, nan) if takeoff_height_m is None else (float(takeoff_height_m), 0.0)
        for place, value in (
            (layout.T, nan),
            (layout.Z, z),
            (layout.V, v),
            (layout.H_BAR, z),
            (layout.H_IH, nan),
            (layout.BARO_AVERAGE, nan),
            (layout.ACC_T, nan),
            (layout.BARO_T, nan),
            (layout.ACC_FAULT_T, nan),
            (layout.LIT_T, nan),
            (layout.BARO_SEEN_T, nan),
        ):
            state[place] = value
        self._record = np.zeros((layout.MAX_REPLAY_EVENTS + 1, 4))
        self._meta = np.zeros(3, dtype=np.int64)

    def acceleration(self, t_s: float, a_z_mps2: float) -> None:
        """A raw vertical acceleration sample (m/s², world frame, gravity removed)."""
        self._take(self._layout.ACCELERATION, t_s, a_z_mps2, 0.0)

    def attitude(self, t_s: float, roll_rad: float, pitch_rad: float) -> None:
        """An attitude sample (its roll and pitch open or close eq. 9's tilt gate)."""
        self._take(self._layout.ATTITUDE, t_s, roll_rad, pitch_rad)

    def barometer(self, t_s: float, altitude_m: float) -> None:
        """A barometer altitude (m, any offset)."""
        self._take(self._layout.BAROMETER, t_s, altitude_m, 0.0)

    def epoch(self, t_s: float, indirect_h_m: float) -> tuple[float, bool]:
        """A power epoch with its Indirect-H height (NaN if none): (the fused height, clipped to
        [0, ceiling], NaN until the filter has started; whether a sensor fault is suspected: a
        barometer spell open, or an implausible acceleration within ``max_hold_s``)."""
        return self._take(self._layout.EPOCH, t_s, indirect_h_m, 0.0)

    def _take(self, kind: int, t_s: float, value: float, other: float) -> tuple[float, bool]:
        height, fault = self._k.take(
            self._state, self._record, self._meta, kind, t_s, value, other, self._params
        )
        return height, fault

    def take_table(
        self,
        kinds: np.ndarray,
        index: np.ndarray,
        times: FloatArray,
        acceleration_z_mps2: FloatArray,
        attitude_rad: FloatArray,
        barometer_m: FloatArray,
        indirect_h_m: FloatArray,
        last_attitude_rad: FloatArray,
    ) -> tuple[FloatArray, np.ndarray, FloatArray]:
        """Every event of a time-ordered table (``kinds`` (m,) as :data:`EVENT_KINDS` name them,
        ``index`` (m,) each one's row in its stream, ``times`` (m,)) taken in, one after
        another: the streams' vertical accelerations (a,), attitudes (r, 3), barometer
        altitudes (b,) and the epochs' Indirect-H heights (n,).  Per epoch: (fused heights (n,),
        fault flags (n,), the latest attitude (n, 3)); ``last_attitude_rad`` (3,) is the latest
        attitude before the table, updated."""
        n = len(indirect_h_m)
        height, fault, attitude = np.full(n, np.nan), np.zeros(n, dtype=bool), np.zeros((n, 3))
        self._k.take_table(
            self._state,
            self._record,
            self._meta,
            self._params,
            read_only(kinds, np.int64),  # read-only views: one specialisation for every caller's arrays
            read_only(index, np.int64),
            read_only(times),
            read_only(acceleration_z_mps2),
            read_only(attitude_rad).reshape(-1, 3),
            read_only(barometer_m),
            read_only(indirect_h_m),
            last_attitude_rad,
            height,
            fault,
            attitude,
        )
        return height, fault, attitude

    @property
    def z_m(self) -> float:
        """The fused height (m) at the last event taken in (NaN before the filter has started)."""
        return float(self._state[0, self._layout.Z])

    @property
    def a_z_mps2(self) -> float:
        """The latest debiased vertical acceleration (m/s²), held between samples."""
        return float(self._state[0, self._layout.A_Z])

    @property
    def acc_bias_count(self) -> int:
        """How many samples the accelerometer's bias is the mean of so far."""
        return int(self._state[0, self._layout.ACC_BIAS_COUNT])


#: The event kinds of :meth:`HeightFilter.take_table`, by stream name (the compiled
#: dispatch's codes: acceleration, attitude, barometer, power epoch).
EVENT_KINDS = {"acceleration": 0, "attitude": 1, "barometer": 2, "power": 3}

"""The height filter's barometer screen (:mod:`~firefly_vlp.localize.height`; issue 11's
faults, beyond the paper), one raw reading at a time.

The barometer is screened sample by sample against the height the
filter carries on without it: each reading's *zero*, the reading less the filter's height z
at its time, is compared with the median zero of the last readings taken in.  Between two
readings z moves by the integrated acceleration (and a small pull toward the last barometer
level), so a drone that climbs or descends moves both alike and the zero stays put, to the
barometer's noise (a few cm sample to sample on the real logs); a zero further than
``baro_fault_m`` from it is the barometer disagreeing with the accelerometer, and opens a
*suspect spell* in which readings are held out: eq. 7-8 do not pull toward the barometer
(k1 = k2 = 0), so z is the accelerometer's alone and the spell's residuals are the
barometer against the accelerometer-integrated height.  ``baro_clear_after`` readings in a
row back inside end it as a transient (a wild value; the propellers' spin-up dip on the pad,
−1 to −1.8 m for 10-15 samples in every real flight); ``baro_step_after`` readings end it as
a step in the barometer's zero if its level held: the step, a robust line through the
spell's residuals taken back to its first reading (before the coasting drifted), is taken
off that reading and every later one, and the spell's samples are *replayed* from the state
before it with the barometer so re-anchored (causal, the spell's own fixes
stay degraded), so the filter leaves the spell as if the step had been taken off from its
start.  A spell whose level moved on is taken in as it reads (t3's and t7's spin-up dips run
straight into the climb).  The light-derived height does not vote: Indirect-H is off the
truth by −0.2 to −0.35 m with a spread of 0.25 m on t1-t4, too coarse to refine a step.
The epochs of an open spell are flagged.  The screen is armed ``baro_screen_after_s`` after
the LEDs first give a trusted Indirect-H height, once the drone is clear of the pad, at the
first quiet second of the barometer (armed on the pad, it read t7's slowly deepening spin-up
dip as a step and put t7's mean error at 74 cm instead of 25).
Settings chosen on the real flights t1-t4, checked on t5-t8 (steps of ±1 m injected every
second of each flight, both calibrations): against the screen on the barometer's own readings
it had before, the height over the 3 s after the step moves from the clean flight's by a mean
6.0 cm instead of 9.3 (t1-t4) and 8.1 instead of 8.6 (t5-t8), at most 22 cm instead of 89
and 67.

Its settings are :class:`~firefly_vlp.localize.height.HeightFilterParams`'.  The screen is
compiled beside the filter's event functions (:mod:`~firefly_vlp.localize.compiled.barometer_screen`:
``screen_barometer``, ``arm_screen``, the median and the Theil-Sen step), its one definition;
:func:`screen_readings` runs it alone over a series of readings.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from firefly_vlp.testbed import FloatArray

if TYPE_CHECKING:
    from firefly_vlp.localize.height import HeightFilterParams


def screen_readings(
    readings_m: FloatArray, heights_m: FloatArray, params: HeightFilterParams, *, armed: bool = True
) -> tuple[np.ndarray, FloatArray]:
    """The screen alone over raw barometer readings (n,), each against the filter's height at
    it (n,) (m; NaN: the filter not started): (taken in (n,), each reading in the re-anchored
    zero (n,)).  ``armed``: whether the screen opens spells (in the filter, the compiled ``arm_screen``'s
    rule decides).  The filter's own compiled screen, called reading by reading with no gaps."""
    from firefly_vlp.localize.compiled import barometer_screen as kernels  # numba: on first use
    from firefly_vlp.localize.compiled.height_state import window_starts
    from firefly_vlp.localize.height import kernel_params

    p = kernel_params(params, math.inf)
    state = np.zeros(window_starts(p)[-1])
    readings = np.asarray(readings_m, dtype=float)
    heights = np.asarray(heights_m, dtype=float)
    accepted, out = np.zeros(len(readings), dtype=bool), np.empty(len(readings))
    for k, (value, z) in enumerate(zip(readings.tolist(), heights.tolist(), strict=True)):
        accepted[k], out[k] = kernels.screen_barometer(state, value, z, armed, False, p)
    return accepted, out

"""The compiled height filter's state layout (:mod:`.height`, :mod:`.barometer_screen`): the
arrays it lives in, the places of the settings and of the state's numbers and windows in them.

* ``state`` (2, S) float: row 0 the filter's state, row 1 the state before the open suspect
  spell's first reading (what a spell that ends as a step is replayed from);
* ``record`` (MAX_REPLAY_EVENTS + 1, 4) float: the events taken in since that reading (kind,
  time, two values), the spell's replay;
* ``meta`` (3,) int: whether a replay is recorded, where it starts in ``record``, and how many
  rows of ``record`` are in use;
* ``params`` (P,) float: the settings (:func:`~firefly_vlp.localize.height.kernel_params`).
"""

from __future__ import annotations

import numpy as np

from firefly_vlp.localize.compiled.model import jitable

#: Event kinds (the record's first column; the dispatch's ``kind``).
ACCELERATION, ATTITUDE, BAROMETER, EPOCH = 0, 1, 2, 3
#: At most this many events are kept for a spell's replay (a barometer that stops mid-spell):
#: past it the spell, if it ends as a step, is re-anchored from the coasting state instead.
MAX_REPLAY_EVENTS = 4096

# The settings' places in ``params``.
P_K1, P_K2, P_EPSILON, P_GATE, P_AVERAGE_N, P_FAULT, P_CLEAR_AFTER, P_STEP_AFTER = 0, 1, 2, 3, 4, 5, 6, 7
P_SCREEN_AFTER, P_BIAS_N, P_MAX_ACC, P_HOLD, P_IMPLAUSIBLE, P_CEILING = 8, 9, 10, 11, 12, 13
N_PARAMS = 14

# The state's places in a row of ``state``: scalars (NaN where not known yet; flags 0/1), then
# the counts of the windows, then the windows themselves (see :func:`window_starts`).
T, Z, V, H_BAR, A_Z, LEVEL, H_IH, BARO_AVERAGE = 0, 1, 2, 3, 4, 5, 6, 7
ACC_BIAS_SUM, ACC_BIAS_COUNT, ACC_T, BARO_T, ACC_FAULT_T, BARO_OFFSET, BARO_CLEARED = 8, 9, 10, 11, 12, 13, 14
LIT_T, BARO_ARMED, BARO_SEEN_T = 15, 16, 17
N_WINDOW, N_ZEROS, N_SPELL, N_RECENT = 18, 19, 20, 21
N_SCALARS = 22


@jitable
def window_starts(params: np.ndarray) -> tuple[int, int, int, int, int, int]:
    """Where the windows start in a state row, and the row's length: the barometer window and
    its zeros (``baro_average_samples`` each), the open spell's residuals and readings and the
    screen's recent raw readings (``baro_step_after`` each)."""
    n, m = int(params[P_AVERAGE_N]), int(params[P_STEP_AFTER])
    window = N_SCALARS
    zeros = window + n
    spell = zeros + n
    readings = spell + m
    recent = readings + m
    return window, zeros, spell, readings, recent, recent + m


@jitable
def push_window(s: np.ndarray, count_at: int, start: int, size: int, value: float) -> None:
    """Append ``value`` to the window at ``start`` (capacity ``size``, count at ``count_at``),
    keeping its last ``size`` values: ``(*window, value)[-size:]``."""
    count = int(s[count_at])
    if count < size:
        s[start + count] = value
        s[count_at] = count + 1
        return
    for k in range(size - 1):
        s[start + k] = s[start + k + 1]
    s[start + size - 1] = value


@jitable
def copy_row(source: np.ndarray, target: np.ndarray) -> None:
    for k in range(source.shape[0]):
        target[k] = source[k]

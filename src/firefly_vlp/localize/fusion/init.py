"""The fusion filter's initialisation: the prior state, and the horizontal state set from an
epoch's own Firefly 2D fix (at the start, after a gap, and when the filter is lost).

A linearised update from a far-off guess would be unsafe in the strongly curved power model,
so the horizontal position is never found by the filter's updates alone: it is (re-)set from
the tilt-aware 2D trilateration Firefly uses (:func:`~firefly_vlp.localize.firefly.trilaterate_twice`)
at the filter's height.
"""

from __future__ import annotations

import numpy as np

from firefly_vlp.localize.firefly import trilaterate_twice
from firefly_vlp.localize.fusion.models import P, state_dim
from firefly_vlp.localize.fusion.params import FusionParams
from firefly_vlp.testbed import Testbed


def initial_state(
    room_m: np.ndarray, z0_m: float, takeoff_known: bool, prm: FusionParams
) -> tuple[np.ndarray, np.ndarray]:
    """The prior: at rest mid-room at the take-off height ``z0_m`` (known to
    ``initial_z_std_m`` when the log gives it, to the room's height when not)."""
    z0_std = prm.initial_z_std_m if takeoff_known else room_m[2]
    x = np.zeros(state_dim(prm))
    x[P] = [*(0.5 * room_m[:2]), z0_m]
    common = [prm.power_gain_std**2, prm.power_order_std**2]  # the LEDs' common errors' priors
    # The barometer's drift rate and wander, where the state has them: their stationary spreads.
    baro = [prm.baro_rate_std_mps**2, prm.baro_wander_std_m**2] if prm.baro_states else []
    cov = np.diag([prm.initial_xy_std_m**2] * 2 + [z0_std**2] + [0.1**2] * 3 + [0.05**2] + common + baro)
    return x, cov


def fixes_at(
    testbed: Testbed, heights_m: np.ndarray, power: np.ndarray, usable: np.ndarray, attitude: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One epoch's Firefly 2D fixes (k, 2) at each of the heights (k,), their model evaluations
    (k,) and costs (k,)."""
    k = len(heights_m)
    return trilaterate_twice(
        testbed,
        np.repeat(power[None], k, 0),
        np.repeat(usable[None], k, 0),
        np.asarray(heights_m, dtype=float),
        np.repeat(attitude[None], k, 0),
    )


def fix_xy(
    testbed: Testbed, x: np.ndarray, power: np.ndarray, usable: np.ndarray, attitude: np.ndarray
) -> tuple[np.ndarray, int]:
    """This epoch's own Firefly 2D fix at the filter's height, and its model evaluations."""
    xy, evals, _ = fixes_at(testbed, x[2:3], power, usable, attitude)
    return xy[0], int(evals[0])


def initialise_xy(
    x: np.ndarray, cov: np.ndarray, fix: np.ndarray, prm: FusionParams
) -> tuple[np.ndarray, np.ndarray]:
    """Horizontal state set to ``fix`` (σ ``fix_xy_std_m``); its velocity zeroed and its
    correlations reset."""
    x = x.copy()
    x[:2] = fix
    x[3:5] = 0.0
    cov = cov.copy()
    horizontal = [0, 1, 3, 4]
    cov[horizontal, :] = 0.0
    cov[:, horizontal] = 0.0
    cov[0, 0] = cov[1, 1] = prm.fix_xy_std_m**2
    cov[3, 3] = cov[4, 4] = 0.3**2
    return x, cov


__all__ = ["fix_xy", "fixes_at", "initial_state", "initialise_xy"]

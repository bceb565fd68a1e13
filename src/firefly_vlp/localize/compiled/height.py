"""The height filter's scan, compiled (:mod:`~firefly_vlp.localize.height_scan`)."""

from __future__ import annotations

import numpy as np

from firefly_vlp.localize.compiled.model import jit


@jit
def affine_states(maps: np.ndarray, start: np.ndarray, states_out: np.ndarray) -> None:
    """The height filter's states (:mod:`~firefly_vlp.localize.height_scan`): x_k = M_k·x_(k−1)
    from x_(−1) = ``start`` (4,), for the event maps ``maps`` (m, 4, 4), written into (m, 4)."""
    s0, s1, s2, s3 = start[0], start[1], start[2], start[3]
    for k in range(maps.shape[0]):
        m = maps[k]
        t0 = m[0, 0] * s0 + m[0, 1] * s1 + m[0, 2] * s2 + m[0, 3] * s3
        t1 = m[1, 0] * s0 + m[1, 1] * s1 + m[1, 2] * s2 + m[1, 3] * s3
        t2 = m[2, 0] * s0 + m[2, 1] * s1 + m[2, 2] * s2 + m[2, 3] * s3
        t3 = m[3, 0] * s0 + m[3, 1] * s1 + m[3, 2] * s2 + m[3, 3] * s3
        s0, s1, s2, s3 = t0, t1, t2, t3
        states_out[k, 0], states_out[k, 1], states_out[k, 2], states_out[k, 3] = s0, s1, s2, s3

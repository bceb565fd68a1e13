"""The Rauch–Tung–Striebel backward pass, compiled (numba, cached on disk): the one definition
that :func:`~firefly_vlp.localize.smoother.rts_smooth` documents and calls.

Its matrix products are numba's ``@`` (the BLAS numpy's ``@`` calls) and its solve
:func:`~firefly_vlp.localize.compiled.linalg.solve` (``np.linalg.solve``'s ``dgesv``), so that it
gives the bits the pass gave in numpy; it saves numpy's per-call overhead on 9 × 9 matrices,
three to five calls per filter step.  Its element-wise sums are loops (a slice copy or an array
expression compiles seconds of numba's generic machinery for a few additions).
"""

from __future__ import annotations

import numpy as np

from firefly_vlp.localize.compiled.linalg import solve
from firefly_vlp.localize.compiled.model import jit


@jit
def rts_pass(
    x_prior: np.ndarray,
    p_prior: np.ndarray,
    x_post: np.ndarray,
    p_post: np.ndarray,
    f: np.ndarray,
    breaks: np.ndarray,
    x_s: np.ndarray,
    p_s: np.ndarray,
) -> None:
    """Into ``x_s`` (n, d) and ``p_s`` (n, d, d), holding the posteriors on entry: the smoothed
    states and covariances (see ``rts_smooth``: the arguments' meanings and shapes are its)."""
    n, d = x_post.shape
    active = np.empty(d, dtype=np.int64)
    dx = np.empty(d)
    dp = np.empty((d, d))
    for k in range(n - 2, -1, -1):
        if breaks[k + 1]:
            continue
        # C = P_k|k Fᵀ P_k+1|k⁻¹ on the states the prediction holds uncertain (rts_smooth).
        m = 0
        for i in range(d):
            if p_prior[k + 1, i, i] > 0:
                active[m] = i
                m += 1
        fp = f[k + 1] @ p_post[k]
        a = np.empty((m, m))
        b = np.empty((m, d))
        for i in range(m):
            for j in range(m):
                a[i, j] = p_prior[k + 1, active[i], active[j]]
            for j in range(d):
                b[i, j] = fp[active[i], j]
        gain_t = solve(a, b)  # (m, d): Cᵀ's active rows
        c = np.zeros((d, d))
        for i in range(d):
            for j in range(m):
                c[i, active[j]] = gain_t[j, i]
        for i in range(d):
            dx[i] = x_s[k + 1, i] - x_prior[k + 1, i]
            for j in range(d):
                dp[i, j] = p_s[k + 1, i, j] - p_prior[k + 1, i, j]
        step = c @ dx
        spread = c @ dp @ c.T
        for i in range(d):
            x_s[k, i] = x_post[k, i] + step[i]
            for j in range(d):
                spread[i, j] += p_post[k, i, j]  # P_k|k + C (P_k+1|N − P_k+1|k) Cᵀ
        for i in range(d):
            for j in range(d):
                p_s[k, i, j] = 0.5 * (spread[i, j] + spread[j, i])

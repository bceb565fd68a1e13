"""PSO's swarm, compiled (:mod:`~firefly_vlp.localize.pso`, eq. 7-9): the fitness and the
swarm of each epoch."""

from __future__ import annotations

import numpy as np

from firefly_vlp.localize.compiled.model import jit, led_power


@jit
def _fitness(
    model: tuple,
    x: float,
    y: float,
    z: float,
    target: np.ndarray,
    usable: np.ndarray,
    pt: np.ndarray,
    level: np.ndarray,
) -> float:
    """PSO's eq. 7 at (x, y, z), level receiver: Σ over the usable LEDs of (H_i − Pr_i/Pt_i)²."""
    f = 0.0
    for i in range(target.shape[0]):
        if usable[i]:  # (the others add 0)
            diff = led_power(model, i, x, y, z, level)[0] / pt[i] - target[i]
            f += diff * diff
    return f


@jit
def swarm_rows(
    model: tuple,
    target: np.ndarray,
    usable: np.ndarray,
    pt: np.ndarray,
    draws: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    inertia: float,
    cognitive: float,
    social: float,
    best_out: np.ndarray,
) -> None:
    """The particle swarm of :func:`~firefly_vlp.localize.pso._swarm` (eq. 8-9), epoch by epoch:
    targets Pr/Pt (m, L), usable LEDs (m, L), transmit powers (L,), each epoch's uniform draws
    (m, iterations + 1, 2, P, 3) (the start's, then each iteration's), the box.  Writes the swarm
    bests (m, 3)."""
    n_particles = draws.shape[3]
    x = np.empty((n_particles, 3))
    v = np.empty((n_particles, 3))
    best_x = np.empty((n_particles, 3))
    best_f = np.empty(n_particles)
    v_max = upper - lower  # Vmax = Xmax (Eberhart & Shi 2000)
    level = np.array([0.0, 0.0, 1.0])
    for e in range(target.shape[0]):
        start = draws[e, 0]
        for j in range(n_particles):
            for k in range(3):
                x[j, k] = lower[k] + (upper[k] - lower[k]) * start[0, j, k]
                v[j, k] = v_max[k] * (2.0 * start[1, j, k] - 1.0)
                best_x[j, k] = x[j, k]
            best_f[j] = _fitness(model, x[j, 0], x[j, 1], x[j, 2], target[e], usable[e], pt, level)
        g = np.argmin(best_f)
        sb0, sb1, sb2 = best_x[g, 0], best_x[g, 1], best_x[g, 2]
        for it in range(1, draws.shape[1]):
            r = draws[e, it]
            for j in range(n_particles):
                for k in range(3):
                    sb = sb0 if k == 0 else (sb1 if k == 1 else sb2)
                    vk = (
                        inertia * v[j, k]
                        + cognitive * r[0, j, k] * (best_x[j, k] - x[j, k])
                        + social * r[1, j, k] * (sb - x[j, k])
                    )  # (eq. 8)
                    vk = min(max(vk, -v_max[k]), v_max[k])  # (eq. 9)
                    v[j, k] = vk
                    x[j, k] = min(max(x[j, k] + vk, lower[k]), upper[k])
            # Synchronous update: every particle moves before the bests change.
            for j in range(n_particles):
                f = _fitness(model, x[j, 0], x[j, 1], x[j, 2], target[e], usable[e], pt, level)
                if f < best_f[j]:
                    best_f[j] = f
                    best_x[j, 0], best_x[j, 1], best_x[j, 2] = x[j, 0], x[j, 1], x[j, 2]
            g = np.argmin(best_f)
            sb0, sb1, sb2 = best_x[g, 0], best_x[g, 1], best_x[g, 2]
        best_out[e, 0], best_out[e, 1], best_out[e, 2] = sb0, sb1, sb2


@jit
def fitness_rows(
    model: tuple,
    positions: np.ndarray,
    target: np.ndarray,
    usable: np.ndarray,
    pt: np.ndarray,
    out: np.ndarray,
) -> None:
    """:func:`_fitness` at positions (n, P, 3) for the epochs' targets and usable LEDs (n, L) into (n, P)."""
    level = np.array([0.0, 0.0, 1.0])
    for e in range(positions.shape[0]):
        for j in range(positions.shape[1]):
            p = positions[e, j]
            out[e, j] = _fitness(model, p[0], p[1], p[2], target[e], usable[e], pt, level)

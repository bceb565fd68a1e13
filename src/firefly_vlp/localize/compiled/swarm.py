"""PSO's swarm, compiled (:mod:`~firefly_vlp.localize.pso`, eq. 7-9): the fitness and the
swarm of each epoch.

The swarm's state is kept by axis, (3, P), and eq. 7 is evaluated LED by LED over the whole
swarm (one LED's channel at every particle, then the next LED's), so that the inner loops run
over particles; each particle's sum still adds its LEDs in order, so the same bits as one
particle at a time.  The uniform draws come in as the bit generator's raw 64-bit outputs and are
made doubles here, as :meth:`numpy.random.Generator.random` makes them: (raw >> 11)·2⁻⁵³.
"""

from __future__ import annotations

import numpy as np

from firefly_vlp.localize.compiled.model import jit, led_geometry, power_from_geometry

#: 2⁻⁵³: a 53-bit integer to a double in [0, 1), exactly (numpy's ``random`` of a 64-bit generator).
_TO_UNIT = 1.0 / 9007199254740992.0


@jit
def _unit(raw: np.uint64) -> float:
    """numpy's ``Generator.random`` from one raw 64-bit output: (raw >> 11)·2⁻⁵³."""
    return float(raw >> np.uint64(11)) * _TO_UNIT


@jit
def _fitness(
    model: tuple,
    position: np.ndarray,
    target: np.ndarray,
    usable: np.ndarray,
    pt: np.ndarray,
    level: np.ndarray,
    out: np.ndarray,
    scratch: np.ndarray,
) -> None:
    """PSO's eq. 7 at positions (3, P), level receiver, into ``out`` (P,): Σ over the usable
    LEDs, in order, of (H_i − Pr_i/Pt_i)².  ``scratch`` (3, P) holds one LED's geometry at every
    particle: its loop has no branch and no call, so the compiler vectorises it (the square
    roots and divisions four at a time, each still correctly rounded: the same bits), and the
    powers (eq. 1's power, a libm call) follow in a loop of their own."""
    n = position.shape[1]
    orders, constants, fov_cos, diffuse = model[2], model[3], model[4], model[8]
    d, cos_psi, cos_theta = scratch[0], scratch[1], scratch[2]
    for j in range(n):
        out[j] = 0.0
    for i in range(target.shape[0]):
        if usable[i]:  # (the others add 0)
            for j in range(n):
                g = led_geometry(model, i, position[0, j], position[1, j], position[2, j], level)
                d[j], cos_psi[j], cos_theta[j] = g[3], g[4], g[5]
            for j in range(n):
                d[j] = power_from_geometry(
                    constants[i], orders[i], diffuse[i], fov_cos, d[j], cos_psi[j], cos_theta[j]
                )[0]
            for j in range(n):
                diff = d[j] / pt[i]
                diff -= target[i]
                out[j] += diff * diff


@jit
def swarm_rows(
    model: tuple,
    target: np.ndarray,
    usable: np.ndarray,
    pt: np.ndarray,
    raw_draws: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    inertia: float,
    cognitive: float,
    social: float,
    best_out: np.ndarray,
) -> None:
    """The particle swarm of :func:`~firefly_vlp.localize.pso._swarm` (eq. 8-9), epoch by epoch:
    targets Pr/Pt (m, L), usable LEDs (m, L), transmit powers (L,), each epoch's uniform draws
    as raw 64-bit outputs (m, iterations + 1, 2, P, 3) (the start's, then each iteration's),
    the box.  Writes the swarm bests (m, 3)."""
    n_particles = raw_draws.shape[3]
    x = np.empty((3, n_particles))
    v = np.empty((3, n_particles))
    best_x = np.empty((3, n_particles))
    best_f = np.empty(n_particles)
    f = np.empty(n_particles)
    scratch = np.empty((3, n_particles))
    v_max = upper - lower  # Vmax = Xmax (Eberhart & Shi 2000)
    level = np.array([0.0, 0.0, 1.0])
    for e in range(target.shape[0]):
        start = raw_draws[e, 0]
        for j in range(n_particles):
            for k in range(3):
                x[k, j] = lower[k] + (upper[k] - lower[k]) * _unit(start[0, j, k])
                v[k, j] = v_max[k] * (2.0 * _unit(start[1, j, k]) - 1.0)
                best_x[k, j] = x[k, j]
        _fitness(model, x, target[e], usable[e], pt, level, best_f, scratch)
        g = np.argmin(best_f)
        sb0, sb1, sb2 = best_x[0, g], best_x[1, g], best_x[2, g]
        for it in range(1, raw_draws.shape[1]):
            r = raw_draws[e, it]
            for j in range(n_particles):
                for k in range(3):
                    sb = sb0 if k == 0 else (sb1 if k == 1 else sb2)
                    vk = (
                        inertia * v[k, j]
                        + cognitive * _unit(r[0, j, k]) * (best_x[k, j] - x[k, j])
                        + social * _unit(r[1, j, k]) * (sb - x[k, j])
                    )  # (eq. 8)
                    vk = min(max(vk, -v_max[k]), v_max[k])  # (eq. 9)
                    v[k, j] = vk
                    x[k, j] = min(max(x[k, j] + vk, lower[k]), upper[k])
            # Synchronous update: every particle moves before the bests change.
            _fitness(model, x, target[e], usable[e], pt, level, f, scratch)
            for j in range(n_particles):
                if f[j] < best_f[j]:
                    best_f[j] = f[j]
                    best_x[0, j], best_x[1, j], best_x[2, j] = x[0, j], x[1, j], x[2, j]
            g = np.argmin(best_f)
            sb0, sb1, sb2 = best_x[0, g], best_x[1, g], best_x[2, g]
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
    scratch = np.empty((3, positions.shape[1]))
    for e in range(positions.shape[0]):
        _fitness(
            model, np.ascontiguousarray(positions[e].T), target[e], usable[e], pt, level, out[e], scratch
        )

"""PSO's swarm, compiled (:mod:`~firefly_vlp.localize.pso`, eq. 7-9): the fitness and the
swarm of each epoch.

The swarm's state is kept by axis, (3, P), and eq. 7 is evaluated LED by LED over the whole
swarm (one LED's channel at every particle, then the next LED's), so that the inner loops run
over particles; each particle's sum still adds its LEDs in order, so the same bits as one
particle at a time.  The uniform draws are made here, step by step, from each epoch's PCG64
state (:mod:`.pcg64`: numpy's stream, without numpy's call per draw or a flight's worth of draws
in memory) or, for another bit generator, from its raw 64-bit outputs drawn beforehand, and made
doubles as :meth:`numpy.random.Generator.random` makes them: (raw >> 11)·2⁻⁵³.
"""

from __future__ import annotations

import numpy as np

from firefly_vlp.localize.compiled.model import (
    jit,
    jitable,
    lambertian_w,
    led_geometry,
    pattern_shoulder,
    total_power_w,
    visible,
)
from firefly_vlp.localize.compiled.pcg64 import step as pcg64_step
from firefly_vlp.localize.compiled.vector_pow import pow_positive

#: 2⁻⁵³: a 53-bit integer to a double in [0, 1), exactly (numpy's ``random`` of a 64-bit generator).
_TO_UNIT = 1.0 / 9007199254740992.0


@jitable
def _unit(raw: np.uint64) -> float:
    """numpy's ``Generator.random`` from one raw 64-bit output: (raw >> 11)·2⁻⁵³."""
    return float(raw >> np.uint64(11)) * _TO_UNIT


@jitable
def _fitness(
    model: tuple,
    position: np.ndarray,
    target: np.ndarray,
    usable: np.ndarray,
    pt: np.ndarray,
    level: np.ndarray,
    out: np.ndarray,
) -> None:
    """PSO's eq. 7 at positions (3, P), level receiver, into ``out`` (P,): Σ over the usable
    LEDs, in order, of (H_i − Pr_i/Pt_i)².  One loop over the particles per LED, with no call
    and no branch, so the compiler vectorises it (four particles at a time): the geometry
    (:func:`~.model.led_geometry`); eq. 1's pattern |cos ψ|^m (``channel.lambertian_pattern``,
    raised by :func:`~.vector_pow.pow_positive` (libm's ``pow``, a call, kept the loop scalar
    and was 60 % of its time; this one is within ~30 ulp of it, not to the bit), times its
    shoulder where the LED has one (``channel.led_pattern``: computed in a loop of its own
    before, 1 elsewhere, so that the vectorised loop keeps no call and no branch); the cut as a
    select (the pattern is computed at every particle, used where the LED is seen); eq. 1b and
    the residual."""
    n = position.shape[1]
    orders, constants, fov_cos, diffuse, shapes = model[2], model[3], model[4], model[8], model[9]
    shoulder = np.ones(n)
    for j in range(n):
        out[j] = 0.0
    for i in range(target.shape[0]):
        if usable[i]:  # (the others add 0)
            k_w, m, diffuse_w, pt_w, target_i = constants[i], orders[i], diffuse[i], pt[i], target[i]
            shaped = shapes[i] != 0.0
            if shaped:
                for j in range(n):
                    cos_psi = led_geometry(model, i, position[0, j], position[1, j], position[2, j], level)[4]
                    shoulder[j] = pattern_shoulder(shapes[i], cos_psi)
            for j in range(n):
                _, _, _, d, cos_psi, cos_theta = led_geometry(
                    model, i, position[0, j], position[1, j], position[2, j], level
                )
                seen = visible(cos_psi, cos_theta, fov_cos)
                # (eq. 1: a pattern where the LED is not seen, even NaN, is not used)
                direct = lambertian_w(k_w, pow_positive(abs(cos_psi), m) * shoulder[j], cos_theta, d)
                diff = total_power_w(direct if seen else 0.0, diffuse_w) / pt_w  # (eq. 1b)
                diff -= target_i
                out[j] += diff * diff  # (eq. 7)
            if shaped:
                for j in range(n):
                    shoulder[j] = 1.0


@jitable
def epoch_draws(states: np.ndarray, raw_draws: np.ndarray, e: int, step: int, units: np.ndarray) -> None:
    """Epoch e's uniform draws of one step (the start's, step 0, or an iteration's) into
    ``units`` (2, 3, P), [half, axis, particle], from the epoch's PCG64 state (``states`` (m, 4),
    :func:`~.pcg64.states_of`; advanced in place) when ``states`` has rows, else from its raw
    64-bit outputs ``raw_draws`` (m, steps, 2, P, 3).  Either way in the generator's order:
    ``Generator.random((2, P, 3))`` of the step, here by axis so that the swarm's loops over
    particles run along memory."""
    n = units.shape[2]
    if states.shape[0] > 0:
        hi, lo, inc_hi, inc_lo = states[e, 0], states[e, 1], states[e, 2], states[e, 3]
        for half in range(2):
            for j in range(n):
                for k in range(3):
                    hi, lo, raw = pcg64_step(hi, lo, inc_hi, inc_lo)
                    units[half, k, j] = _unit(raw)
        states[e, 0], states[e, 1] = hi, lo
    else:
        r = raw_draws[e, step]
        for half in range(2):
            for j in range(n):
                for k in range(3):
                    units[half, k, j] = _unit(r[half, j, k])


#: :func:`epoch_draws` with an entry from Python (its test).
draws = jit(epoch_draws)


@jit
def swarm_rows(
    model: tuple,
    target: np.ndarray,
    usable: np.ndarray,
    pt: np.ndarray,
    states: np.ndarray,
    raw_draws: np.ndarray,
    n_particles: int,
    iterations: int,
    lower: np.ndarray,
    upper: np.ndarray,
    inertia: float,
    cognitive: float,
    social: float,
    best_out: np.ndarray,
) -> None:
    """The particle swarm of :func:`~firefly_vlp.localize.pso._swarm` (eq. 8-9), epoch by epoch:
    targets Pr/Pt (m, L), usable LEDs (m, L), transmit powers (L,), each epoch's uniform draws
    (:func:`epoch_draws`: its PCG64 state (m, 4), or its raw outputs (m, iterations + 1, 2, P, 3)),
    the box.  Writes the swarm bests (m, 3)."""
    x = np.empty((3, n_particles))
    v = np.empty((3, n_particles))
    best_x = np.empty((3, n_particles))
    best_f = np.empty(n_particles)
    f = np.empty(n_particles)
    units = np.empty((2, 3, n_particles))
    v_max = upper - lower  # Vmax = Xmax (Eberhart & Shi 2000)
    level = np.array([0.0, 0.0, 1.0])
    swarm_best = np.empty(3)
    for e in range(target.shape[0]):
        epoch_draws(states, raw_draws, e, 0, units)
        for k in range(3):
            for j in range(n_particles):
                x[k, j] = lower[k] + (upper[k] - lower[k]) * units[0, k, j]
                v[k, j] = v_max[k] * (2.0 * units[1, k, j] - 1.0)
                best_x[k, j] = x[k, j]
        _fitness(model, x, target[e], usable[e], pt, level, best_f)
        g = np.argmin(best_f)
        for k in range(3):
            swarm_best[k] = best_x[k, g]
        for it in range(1, iterations + 1):
            epoch_draws(states, raw_draws, e, it, units)
            for k in range(3):
                sb, lo, hi, vm = swarm_best[k], lower[k], upper[k], v_max[k]
                for j in range(n_particles):
                    vk = (
                        inertia * v[k, j]
                        + cognitive * units[0, k, j] * (best_x[k, j] - x[k, j])
                        + social * units[1, k, j] * (sb - x[k, j])
                    )  # (eq. 8)
                    vk = min(max(vk, -vm), vm)  # (eq. 9)
                    v[k, j] = vk
                    x[k, j] = min(max(x[k, j] + vk, lo), hi)
            # Synchronous update: every particle moves before the bests change.
            _fitness(model, x, target[e], usable[e], pt, level, f)
            for j in range(n_particles):
                if f[j] < best_f[j]:
                    best_f[j] = f[j]
                    best_x[0, j], best_x[1, j], best_x[2, j] = x[0, j], x[1, j], x[2, j]
            g = np.argmin(best_f)
            for k in range(3):
                swarm_best[k] = best_x[k, g]
        best_out[e, 0], best_out[e, 1], best_out[e, 2] = swarm_best[0], swarm_best[1], swarm_best[2]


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
        _fitness(model, np.ascontiguousarray(positions[e].T), target[e], usable[e], pt, level, out[e])

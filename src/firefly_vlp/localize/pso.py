"""3D particle swarm (Cai et al. 2017; Carreño et al. 2020): the Firefly paper's 3D baseline.

Each received-power epoch is a 3D search over the testbed box for the position whose
line-of-sight channel gains best explain the readings, the receiver assumed level::

    f(p) = Σ_i (H_i(p) − Pr_i / Pt_i)²,   H_i(p) = received_power(p)_i / Pt_i           (eq. 7)

summed over the usable LEDs only (finite, positive readings).  H_i(p)·Pt_i is the one forward
model, :func:`~firefly_vlp.channel.received_power` with ``attitude_rad=None``: it carries every
gain of the testbed (the LED's, and the photodiode's read-out gain, e.g. 4/π in
:meth:`~firefly_vlp.testbed.Testbed.firefly_logs`), so H is the channel gain in the units the
readings are logged in.

The optimiser is the global-best particle swarm with Clerc's constriction coefficients in their
inertia form (Clerc & Kennedy 2002, IEEE Trans. Evol. Comput. 6(1); the settings Eberhart &
Shi 2000, CEC, recommend: χ = 0.7298, c1 = c2 = χ·2.05 = 1.49618, Vmax = Xmax).  For particle j
with position x, velocity v, personal best b_j and swarm best g, at each iteration::

    v ← χ·v + c1·r1 ⊙ (b_j − x) + c2·r2 ⊙ (g − x),   r1, r2 ~ U(0, 1)³                  (eq. 8)
    v ← clip(v, −Vmax, Vmax),   x ← clip(x + v, lower, upper)                           (eq. 9)

then f is evaluated at every x and b_j, g updated (synchronous update).  Positions start
uniform in the box and velocities uniform in [−Vmax, Vmax] (as MATLAB's ``particleswarm``,
which the paper's own analysis used); Vmax is the box's extent per axis.  The box is the room,
[0, room_m] in x and y and, in z, from ``min_height_m`` above the highest LED (the channel is
zero, and its geometry undefined, on the LED plane) to the ceiling; below ceiling LEDs facing
down, from the floor to ``min_height_m`` below the lowest; with LEDs on the walls, the room.
The estimate is g after ``iterations`` updates: ``n_particles × (iterations + 1)`` evaluations
of eq. 7 per fix.

Vectorised over epochs and particles (arrays (n, P, 3)), a few epochs at a time.  Epoch k draws
its random numbers from the k-th generator spawned from the caller's
(:meth:`numpy.random.Generator.spawn`), so its fix does not depend on how many epochs come after
it: the localizer is causal, and :func:`pso_epochs` swarms any subset of epochs (one at a time
when streaming) to the same fixes.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from firefly_vlp.errors import InputError
from firefly_vlp.layout import height_range
from firefly_vlp.localize.base import Estimates, estimates_from_fixes
from firefly_vlp.localize.streaming import EpochwiseStreaming
from firefly_vlp.log import FlightLog
from firefly_vlp.testbed import FloatArray, Testbed


@dataclass(frozen=True, kw_only=True)
class PsoParams:
    """Swarm settings: size, iterations, Clerc's constriction coefficients (eq. 8), seed.

    ``inertia`` is χ, ``cognitive`` and ``social`` are c1 and c2 (Clerc & Kennedy 2002).
    ``min_height_m`` keeps the particles this far above the highest LED.
    """

    n_particles: int = 200
    iterations: int = 20
    inertia: float = 0.7298
    cognitive: float = 1.49618
    social: float = 1.49618
    min_height_m: float = 0.001
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("n_particles", "iterations", "seed"):
            value = getattr(self, name)
            if not isinstance(value, int | np.integer) or isinstance(value, bool):
                raise InputError(f"pso {name} must be an integer, got {value!r}")
        if self.n_particles < 1:
            raise InputError(f"pso n_particles must be >= 1, got {self.n_particles}")
        if self.iterations < 0:
            raise InputError(f"pso iterations must be >= 0, got {self.iterations}")
        if self.seed < 0:
            raise InputError(f"pso seed must be >= 0, got {self.seed}")
        if not (math.isfinite(self.inertia) and 0 <= self.inertia < 1):
            raise InputError(f"pso inertia must be in [0, 1), got {self.inertia}")
        for name in ("cognitive", "social"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise InputError(f"pso {name} must be finite and >= 0, got {value}")
        if not (math.isfinite(self.min_height_m) and self.min_height_m > 0):
            raise InputError(f"pso min_height_m must be positive, got {self.min_height_m}")


def search_box(testbed: Testbed, params: PsoParams) -> tuple[FloatArray, FloatArray]:
    """Lower and upper corners (3,) of the box the particles fly in (m, testbed frame): the room,
    in z on the LEDs' lit side, ``min_height_m`` off their plane
    (:func:`~firefly_vlp.layout.height_range`)."""
    room = np.asarray(testbed.room_m, dtype=float)
    low_z, high_z = height_range(testbed, params.min_height_m, "pso")
    return np.array([0.0, 0.0, low_z]), np.array([room[0], room[1], high_z])


def fitness(testbed: Testbed, position_m: FloatArray, target: FloatArray, usable: np.ndarray) -> FloatArray:
    """Eq. 7 at positions (n, P, 3) for targets Pr/Pt (n, L) over usable LEDs (n, L) -> (n, P).

    The swarm's own compiled fitness (:func:`~firefly_vlp.localize.compiled.swarm.swarm_rows` evaluates
    it at every particle), a level receiver: the channel's eq. 1 and its cut.
    """
    from firefly_vlp.localize.compiled import model, swarm  # numba: imported on first use
    from firefly_vlp.localize.trilateration import TINY_W

    position = np.ascontiguousarray(position_m, dtype=float)
    out = np.empty(position.shape[:2])
    swarm.fitness_rows(
        model.model_arrays(testbed, TINY_W),
        position,
        np.ascontiguousarray(target, dtype=float),
        np.ascontiguousarray(usable, dtype=bool),
        testbed.transmit_powers_w,
        out,
    )
    return out


#: Epochs swarmed at once: keeps the (epochs, particles, LEDs, 3) arrays of the forward model
#: small enough to stay in cache (faster than one pass over a whole flight, and bounded memory).
_CHUNK_EPOCHS = 16


def pso_fix(
    testbed: Testbed, power_w: FloatArray, params: PsoParams, rng: np.random.Generator
) -> tuple[FloatArray, np.ndarray]:
    """PSO positions (n, 3) and evaluations per epoch (n,) from powers (n, L) in W.

    Epoch k uses the k-th generator spawned from ``rng`` (consumed: spawning advances it), so
    a fresh ``np.random.default_rng(seed)`` gives every epoch the same draws whatever ``n``.
    Epochs with fewer than three usable LEDs give NaN and zero evaluations.
    """
    power_w = np.atleast_2d(np.asarray(power_w, dtype=float))
    return pso_epochs(testbed, power_w, params, rng.spawn(len(power_w)))


def pso_epochs(
    testbed: Testbed, power_w: FloatArray, params: PsoParams, epoch_rngs: Sequence[np.random.Generator]
) -> tuple[FloatArray, np.ndarray]:
    """:func:`pso_fix` with each epoch's generator given: ``epoch_rngs[k]`` swarms epoch k.

    Epochs are independent, so any split of a flight into calls gives the same fixes.
    """
    lower, upper = search_box(testbed, params)
    power_w = np.atleast_2d(np.asarray(power_w, dtype=float))
    n = power_w.shape[0]
    usable = testbed.noise.usable(power_w)
    good = usable.sum(-1) >= 3
    pos = np.full((n, 3), np.nan)
    evals = np.where(good, params.n_particles * (params.iterations + 1), 0)
    rows = np.flatnonzero(good)
    for lo in range(0, len(rows), _CHUNK_EPOCHS):
        part = rows[lo : lo + _CHUNK_EPOCHS]
        pos[part] = _swarm(
            testbed, power_w[part], usable[part], params, [epoch_rngs[k] for k in part], lower, upper
        )
    return pos, evals


def _swarm(
    testbed: Testbed,
    power_w: FloatArray,
    usable: np.ndarray,
    params: PsoParams,
    epoch_rngs: list[np.random.Generator],
    lower: FloatArray,
    upper: FloatArray,
) -> FloatArray:
    """Eq. 8-9 for epochs (m, L) that each have three usable LEDs: swarm bests (m, 3)."""
    from firefly_vlp.localize.compiled import model, pcg64, swarm  # numba: imported on first use
    from firefly_vlp.localize.trilateration import TINY_W

    target = np.where(usable, power_w, 0.0) / testbed.transmit_powers_w  # Pr/Pt (m, L)
    # Each epoch's uniform draws, the start's then each iteration's, from its own generator in
    # the order the swarm uses them (one call draws what consecutive calls would): made in the
    # kernel from the generators' states where they are PCG64 (what ``spawn`` makes of
    # ``default_rng``'s), else drawn here as the raw 64-bit outputs the kernel makes them from.
    shape = (params.iterations + 1, 2, params.n_particles, 3)
    bit_generators = [rng.bit_generator for rng in epoch_rngs]
    pcg = all(type(b) is np.random.PCG64 for b in bit_generators)
    if pcg:
        states, raw = pcg64.states_of(bit_generators), np.empty((0, *shape), dtype=np.uint64)
    else:
        states = np.empty((0, 4), dtype=np.uint64)
        raw = np.stack([_raw_uniform(rng, shape) for rng in epoch_rngs])
    best = np.empty((len(epoch_rngs), 3))
    swarm.swarm_rows(
        model.model_arrays(testbed, TINY_W),
        np.ascontiguousarray(target),
        np.ascontiguousarray(usable),
        testbed.transmit_powers_w,
        states,
        raw,
        params.n_particles,
        params.iterations,
        np.asarray(lower, dtype=float),
        np.asarray(upper, dtype=float),
        float(params.inertia),
        float(params.cognitive),
        float(params.social),
        best,
    )
    if pcg:
        pcg64.set_states(bit_generators, states)  # where drawing them here would have left them
    return best


#: Bit generators whose ``Generator.random`` is (next 64 bits >> 11) · 2⁻⁵³, one output per draw.
_DOUBLE_FROM_RAW = (np.random.PCG64, np.random.PCG64DXSM, np.random.Philox, np.random.SFC64)


def _raw_uniform(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    """64-bit integers (uint64, ``shape``) whose (value >> 11)·2⁻⁵³ are ``rng.random(shape)``,
    leaving the generator where ``rng.random(shape)`` would: the bit generator's own raw outputs
    where its doubles are made from them (numpy's per-draw call makes those 2-3 times slower),
    else its doubles (53-bit multiples of 2⁻⁵³, so exactly) scaled back to such integers."""
    if isinstance(rng.bit_generator, _DOUBLE_FROM_RAW):
        return rng.bit_generator.random_raw(math.prod(shape)).reshape(shape)
    return (rng.random(shape) * 9007199254740992.0).astype(np.uint64) << np.uint64(11)


@dataclass(frozen=True, kw_only=True)
class Pso:
    """The 3D PSO localizer (see the module docstring); deterministic given ``params.seed``."""

    params: PsoParams = field(default_factory=PsoParams)
    name: str = "pso"

    def locate(self, log: FlightLog) -> Estimates:
        rng = np.random.default_rng(self.params.seed)
        pos, evals = pso_fix(log.testbed, log.require("power", by=self.name)[0].values, self.params, rng)
        return estimates_from_fixes(log, pos, evals)

    def streaming(self, testbed: Testbed, takeoff_height_m: float | None = None) -> EpochwiseStreaming:
        """Memoryless: epoch k swarms with the k-th generator spawned from the seed (as the
        batch path does; the generator keeps a count of its children, not the children)."""
        rng = np.random.default_rng(self.params.seed)
        return EpochwiseStreaming(
            testbed,
            self.name,
            lambda power, usable: pso_epochs(testbed, power, self.params, rng.spawn(len(power))),
        )

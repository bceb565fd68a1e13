"""The room's bounds on fusion's state: a position found outside them is the state's Gaussian
truncated at the bound it crossed (the moments of a truncated normal), not a measurement that
the drone sits on the bound.

The drone cannot be above the ceiling, below the floor or beyond a wall: that is an inequality,
z ≤ h.  Until issue 17's faults it was applied as an equality, a measurement "z = h" of spread
``pad_std_m`` (5 mm), whenever the estimate crossed h.  That pins the height to the bound and
collapses its variance to millimetres, although the bound says only on which side the drone is:
on the real flights a barometer fault that lifted the estimate into the 2 m ceiling (a 0.3 m
drift in 2 s mid-flight on t2, t4, t5 and t8; a ±0.5 m step in the climb on t3) left the height
"known" to 4 cm at the ceiling, so that the LEDs could no longer pull it down and the barometer's
offset took the fault instead of the height: t4's height stayed 0.3 m high for the 8 s to its
landing (``benchmarks/bench_height.py --part faults``).

The Bayes answer to "x ~ N(μ, σ²) and x ≤ h" is the normal truncated at h, whose mean and
variance are, with α = (μ − h)/σ the distance outside in σ and λ = φ(α)/Φ(−α) (the inverse
Mills ratio)::

    mean = μ − σ·λ,   var = σ²·(1 + α·λ − λ²)

(at a lower bound, mirrored).  The state takes them as the scalar update that brings the
coordinate's marginal to those moments (:func:`bound_update`), so that the states correlated
with it (its speed, the barometer's offset) move with it, as any measurement moves them.  Only
a state found outside is truncated, once: the bound is no new information about a state inside
it, and truncating at every epoch would push the estimate off a bound it merely approaches.

A state found beyond a bound is also not moving further into it: its speed into that bound is
zeroed, as the projection's clip did (without it, a knock integrated upward, 2 m/s into the
ceiling, kept climbing into it epoch after epoch and gated the barometer out:
``tests/simulate/test_faults.py``'s knock, 1.4 x the clean error 7-11 s after it, against the
test's 1.1 x that the clip met).

Its effect (``benchmarks/bench_height.py --part real,faults``, fusion, same-run A/B against
2b39607; the mechanism found on t3 and t4, no parameter): issue 17's faults under
``--calibration loo-pattern-diffuse``, average (worst flight) ratio to the clean mean, the
0.3 m drift 1.28 (1.69, t4) -> 1.11 (1.24, t3), the +0.5 m climb step 1.07 (1.52, t3) -> 1.02
(1.16, t3), the -0.5 m one 1.12 (1.43, t5) -> 1.07 (1.43, t5; t3 1.41 -> 1.06), the rest
unchanged (at most 1.11); on t5-t8 (checked on) the drift 1.23 (1.48) -> 1.07 (1.13).  The clean
flights leave the room only at t2's landing (through the floor): LOFO unchanged under
``loo-pattern-diffuse`` (12.39 / 29.22 / 7.61 cm mean / macro-max / height MAE) and ``loo``
(14.26 / 32.94 / 9.69), uncalibrated 19.97 / 42.47 / 12.15 -> 19.75 / 41.83 / 11.83 (the
smoother 18.16 / 40.88 / 8.62 -> 17.89 / 39.89 / 8.14); Bitcraze's uSD flight (``--part usd``,
seeds 1-3) unchanged but fusion learning the LEDs uncalibrated, 28.02 / 16.04 -> 27.75 / 15.66.
"""

from __future__ import annotations

import math

#: Beyond this many σ outside the bound, λ and the variance's shrink from their asymptotic
#: series (φ and the tail's erfc underflow near 37 σ; at 30 σ the series is within 1e-5).
_ASYMPTOTIC_SIGMA = 30.0


def bound_update(value: float, var: float, low: float, high: float) -> tuple[float, float]:
    """The scalar update (innovation, innovation variance s) that brings a coordinate of mean
    ``value`` and variance ``var`` (> 0), found outside [``low``, ``high``], to the moments of
    its normal truncated at the bound it crossed: with the gain var/s it moves the mean by
    σ·λ back inside, past the bound, and the variance to var·(1 + α·λ − λ²).  (Compiled as a
    helper of :func:`~firefly_vlp.localize.fusion.kernels.keep_in_room`.)"""
    sigma = math.sqrt(var)
    below = value < low
    alpha = (low - value) / sigma if below else (value - high) / sigma  # σ outside, >= 0
    if alpha > _ASYMPTOTIC_SIGMA:
        ratio, shrink = alpha + 1.0 / alpha - 2.0 / alpha**3, 1.0 / alpha**2 - 6.0 / alpha**4
    else:  # λ = φ(α)/Φ(−α), the inverse Mills ratio; var after ÷ var before, in (0, 1)
        density = math.exp(-0.5 * alpha * alpha) / math.sqrt(2.0 * math.pi)
        ratio = density / (0.5 * math.erfc(alpha / math.sqrt(2.0)))
        shrink = max(1.0 + alpha * ratio - ratio * ratio, 1e-12)
    s = var / (1.0 - shrink)  # var − var²/s = var·shrink
    move = sigma * ratio if below else -sigma * ratio  # mean after − mean before
    return move * s / var, s


__all__ = ["bound_update"]

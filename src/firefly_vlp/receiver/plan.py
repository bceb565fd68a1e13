"""Frequency plans: N frequency IDs a receiver chain can tell apart, and which leak into which.

The paper's plan (2^n multiples of a base, :func:`~firefly_vlp.receiver.frequency_ids_hz`) keeps
every odd harmonic of one LED off the others' fundamentals, but it runs out of room below the
Nyquist frequency after a handful of LEDs (60 … 480 Hz at 1 kHz).  A room of nine or 36
luminaires needs another plan.  :func:`frequency_plan` builds one for a given chain (its sample
rate fs, window N, bin picking and room flicker):

1. Candidates: every FFT bin k·fs/N from ``min_frequency_hz`` up whose searched bins
   (``BinPicking.search``) stay inside 1 … N/2 − 1 and keep one bin clear of the ambient
   flicker's (``AmbientLight.flicker_hz``).
2. Their leakage, measured as the chain produces it: :func:`~firefly_vlp.receiver.crosstalk` on
   a testbed holding one LED per candidate (each lit alone, its square wave's aliased
   harmonics and the window's side lobes read in every other candidate's bins).  Leakage is a
   property of a pair (the chain is linear below saturation), so one table serves every plan.
3. Greedy selection, lowest frequency first: a candidate joins if it leaks into, and takes from,
   every chosen one at most ``max_crosstalk``; if fewer than N qualify, the rest are those whose
   worst leakage against the chosen is least, and the plan says so (:attr:`FrequencyPlan.leaks`).

The plan's table is the chosen IDs' rows and columns of the candidates' one, measured as
:attr:`~firefly_vlp.testbed.Noise.crosstalk` defines it, so it can go straight into a testbed's
noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from firefly_vlp.errors import InputError
from firefly_vlp.optics import Led, Photodiode
from firefly_vlp.receiver.chain import ChainParams
from firefly_vlp.receiver.characterise import crosstalk
from firefly_vlp.receiver.demodulate import nominal_bins, search_bins
from firefly_vlp.testbed import FloatArray, Testbed


@dataclass(frozen=True, kw_only=True)
class FrequencyPlan:
    """N frequency IDs (Hz) and their crosstalk on the chain they were planned for.

    ``crosstalk`` (N × N): entry (i, j) is LED i's RMS reading per watt of LED j alone
    (:func:`~firefly_vlp.receiver.crosstalk`); ``max_crosstalk`` the leakage the plan aimed at.
    """

    frequencies_hz: tuple[float, ...]
    crosstalk: tuple[tuple[float, ...], ...]
    max_crosstalk: float

    @property
    def leaks(self) -> tuple[tuple[int, int, float], ...]:
        """(i, j, κ_ij) for every pair where LED i reads more than ``max_crosstalk`` of LED j,
        worst first (0-based LED indices in plan order)."""
        pairs = [
            (i, j, value)
            for i, row in enumerate(self.crosstalk)
            for j, value in enumerate(row)
            if i != j and value > self.max_crosstalk
        ]
        return tuple(sorted(pairs, key=lambda p: -p[2]))

    def describe(self) -> str:
        """One line per leak ("LED 3 (200 Hz) reads 4.1 % of LED 5 (300 Hz)"), or that none leaks."""
        f = self.frequencies_hz
        if not self.leaks:
            return f"no LED reads more than {100 * self.max_crosstalk:.3g} % of another"
        return "\n".join(
            f"LED {i + 1} ({f[i]:g} Hz) reads {100 * k:.3g} % of LED {j + 1} ({f[j]:g} Hz)"
            for i, j, k in self.leaks
        )


def _probe_testbed(frequencies_hz: FloatArray) -> Testbed:
    """A testbed whose LEDs carry the given frequency IDs: crosstalk reads the frequencies only."""
    leds = tuple(
        Led(position_m=(1.0, 1.0, 0.0), frequency_hz=float(f), pt_w=1.0, lambertian_order=1.0)
        for f in frequencies_hz
    )
    pd = Photodiode(area_m2=1e-6, fov_half_angle_rad=math.pi / 2)
    return Testbed(name="frequency-plan", leds=leds, photodiode=pd)


def candidate_frequencies_hz(params: ChainParams, min_frequency_hz: float = 0.0) -> FloatArray:
    """The on-bin frequencies (Hz) from ``min_frequency_hz`` up whose searched bins stay inside
    1 … N/2 − 1 and keep one bin clear of the ambient flicker's."""
    sampling = params.sampling
    n = sampling.samples_per_window
    spacing = sampling.bin_spacing_hz
    lo, hi = params.bins.search
    bins = np.arange(1, n // 2)
    frequencies: FloatArray = np.asarray(bins * spacing, dtype=float)
    searched = search_bins(
        params.bins, nominal_bins(frequencies, sampling.sample_rate_hz, n, params.bins.nominal), n
    )
    inside = (bins + lo >= 1) & (bins + hi <= n // 2 - 1)
    flicker = params.ambient.flicker_hz / spacing
    clear = np.all(np.abs(searched - flicker) > 1.0, axis=-1)
    return frequencies[inside & clear & (frequencies >= min_frequency_hz)]


def frequency_plan(
    params: ChainParams,
    n_leds: int,
    *,
    max_crosstalk: float = 0.02,
    min_frequency_hz: float = 0.0,
    phases: int = 64,
) -> FrequencyPlan:
    """``n_leds`` frequency IDs for ``params``'s chain (see the module docstring).

    ``min_frequency_hz``: the lowest ID allowed (lamps for people flicker visibly below about
    100 Hz; IEEE 1789 asks for more than 1.25 kHz at full modulation depth); ``phases``: of
    each square wave, in the candidates' table and the plan's
    (as :func:`~firefly_vlp.receiver.crosstalk`).
    """
    if isinstance(n_leds, bool) or not isinstance(n_leds, int) or n_leds < 3:
        raise InputError(f"frequency plan: need at least 3 LEDs, got {n_leds!r}")
    if not (math.isfinite(max_crosstalk) and max_crosstalk >= 0):
        raise InputError(f"frequency plan: max_crosstalk must be >= 0, got {max_crosstalk!r}")
    candidates = candidate_frequencies_hz(params, min_frequency_hz)
    if len(candidates) < n_leds:
        s = params.sampling
        raise InputError(
            f"frequency plan: {n_leds} LEDs need {n_leds} bins, the chain has {len(candidates)} usable "
            f"({s.samples_per_window} samples at {s.sample_rate_hz:g} Hz); lengthen the window or "
            f"raise the rate"
        )
    table = np.array(crosstalk(params, _probe_testbed(candidates), phases=phases))
    pair = np.maximum(table, table.T)  # a pair's worst leakage, either way
    chosen: list[int] = []
    for k in range(len(candidates)):
        if len(chosen) < n_leds and all(pair[k, c] <= max_crosstalk for c in chosen):
            chosen.append(k)
    while len(chosen) < n_leds:
        rest = [k for k in range(len(candidates)) if k not in chosen]
        chosen.append(min(rest, key=lambda k: max(pair[k, c] for c in chosen)))
    chosen.sort()
    return FrequencyPlan(
        frequencies_hz=tuple(float(f) for f in candidates[chosen]),
        crosstalk=tuple(tuple(float(table[i, j]) for j in chosen) for i in chosen),
        max_crosstalk=max_crosstalk,
    )


__all__ = ["FrequencyPlan", "candidate_frequencies_hz", "frequency_plan"]

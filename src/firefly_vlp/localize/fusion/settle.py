"""The barometer's zero settling in flight: fusion's barometer-offset random walk by the time
airborne (``FusionParams.baro_settle_s``, ``baro_settled_drift_std_m_per_sqrt_s``).

The offset b is a random walk of density σ_b (``baro_drift_std_m_per_sqrt_s``) because the real
flights' barometers move their zero fast once the drone is up: 20-50 cm within 10-15 s of lift-off
on t2, t4, t5 and t8 (up to 5 cm/s over the first 10 s), which the powers must correct.  Those
flights are 20-24 s airborne, and on 7 of the 8 that motion has ended within them (the mean rate
over 10-20 s after lift-off is within ±1.1 cm/s; t4 alone still climbs at 3 cm/s at its end,
20 s up).  Bitcraze's uSD flight, 68 s airborne on another barometer, does the same: its zero moves
~30 cm in the first 20 s, then wanders ±15 cm about a flat level (rates −0.1 and +0.6 cm/s over
20-40 and 40-80 s).  A random walk at the early density over a long flight lets any bias of the
powers' height into b: on that flight lit with the nominal LED model (Lambertian order 14 against
the lit LEDs' 6.5-7.7) b walked to +0.65 m and the height 0.5 m low over the last 20 s.  So after
``baro_settle_s`` airborne the offset walks at the settled density: the barometer, whose wander
the per-sample noise ``baro_std_m`` covers, then holds the height's low frequencies, as Firefly's
height filter does all flight.

The clock starts at the lift-off detector's lift-off (:mod:`~firefly_vlp.localize.liftoff`; after
a touch-down, at the pad's new detector's next lift-off).  Without a take-off height (a log, or a
live session, that starts in the air) there is no lift-off to start it from, and the barometer's
offset is then learnt from the powers alone: it keeps the early density all flight.  The rates: ``python
benchmarks/bench_usd.py --part settle``.

Its effect (mean / height MAE cm, before → after; ``benchmarks/bench_height.py --part usd --seeds
1,2,3``, with ``--set baro_settle_s=inf`` for before): the uSD flight uncalibrated, fusion
39.48 / 28.54 → 29.44 / 17.40 (Firefly 30.70 / 18.20), fusion-smoother 40.36 / 29.05 → 27.08 /
14.18; with the LEDs known, fusion 22.81 / 14.78 → 22.43 / 13.16 (Firefly 21.07 / 13.71), the
smoother 19.55 / 11.91 → 18.20 / 11.02.  The real flights change only in their last 0-4 s
(mean / max / height MAE, leave-one-flight-out): fusion 14.26 / 33.26 / 9.68 → 14.26 / 32.94 /
9.69, the smoother 14.91 / 28.93 / 8.81 → 14.40 / 28.17 / 8.48; uncalibrated, fusion 20.36 /
43.22 / 12.43 → 19.97 / 42.47 / 12.15, the smoother 18.70 / 41.53 / 9.00 → 18.16 / 40.88 / 8.62;
the barometer faults (``--part faults``) within ±0.02 of their ratios.  It is no check of a
long flight on a barometer that keeps drifting: none of the flights at hand is one.  What it
cannot do: an offset already wrong when the zero settles stays wrong, and a fast change of the
LED model the barometer guard's arbitration still takes in (``tests/localize/test_fusion_settle.py``:
a climbing flight over the nominal LED model, 55 → 35 cm late, not to the barometer's 0).
"""

from __future__ import annotations

import math

from firefly_vlp.localize.fusion.params import FusionParams


def offset_walk_density(prm: FusionParams, airborne_s: float) -> float:
    """σ_b (m/√s) ``airborne_s`` seconds after lift-off (NaN: not known to be airborne): the
    early density until ``baro_settle_s``, the settled one from then on."""
    if airborne_s >= prm.baro_settle_s:
        return prm.baro_settled_drift_std_m_per_sqrt_s
    return prm.baro_drift_std_m_per_sqrt_s


def settles(prm: FusionParams) -> bool:
    """Whether the barometer's zero is taken to settle at all (a finite ``baro_settle_s``)."""
    return math.isfinite(prm.baro_settle_s)


__all__ = ["offset_walk_density", "settles"]

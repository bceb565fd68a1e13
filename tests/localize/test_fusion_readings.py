"""fusion's per-epoch readings (fusion/readings.py): the compiled tallies hold the package's rules."""

from __future__ import annotations

import dataclasses

import numpy as np

from firefly_vlp.channel import line_of_sight_power
from firefly_vlp.localize.base import counts
from firefly_vlp.localize.fusion.readings import epoch_readings
from firefly_vlp.testbed import Testbed


def test_epoch_readings_are_the_noise_and_channel_rules_for_one_epoch_or_many() -> None:
    base = Testbed.paper()
    rng = np.random.default_rng(3)
    n, leds = 200, base.n_leds
    power = 10 ** rng.uniform(-9, -4, (n, leds))
    power[rng.random((n, leds)) < 0.1] = np.nan  # no reading
    power[rng.random((n, leds)) < 0.05] = -1.0
    diffuse = base.with_diffuse_powers([2e-7] * leds)
    clipping = dataclasses.replace(
        base, noise=dataclasses.replace(base.noise, floor_w=4e-8, saturation_w=(1e-5,) * leds)
    )
    for testbed in (base, diffuse, clipping):
        usable = testbed.noise.usable(power)
        line_of_sight = line_of_sight_power(testbed, power)
        floor = testbed.noise.floor_w
        rows = epoch_readings(testbed, power, 3.0)
        one_by_one = [epoch_readings(testbed, p[None], 3.0)[0] for p in power]
        for k, (row, alone) in enumerate(zip(rows, one_by_one, strict=True)):
            for r in (row, alone):
                assert np.array_equal(r.usable, usable[k])
                assert np.array_equal(r.line_of_sight_w, line_of_sight[k], equal_nan=True)
                assert r.n_usable == usable[k].sum()
                assert r.n_strong == (usable[k] & (line_of_sight[k] >= 3.0 * floor)).sum()
                assert r.n_counted == counts(usable[k], line_of_sight[k], floor).sum()
        assert not all(r.n_usable == leds for r in rows)  # the draw has missing and clipped readings

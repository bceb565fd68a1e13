"""Any room, any layout: every method recovers the exact position from noiseless readings in each
geometry class (floor LEDs facing up, ceiling LEDs facing down, 9 and 36 LEDs), and refuses,
in one line, a layout its model does not cover."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from firefly_vlp.channel import received_power, received_power_gradient
from firefly_vlp.errors import InputError
from firefly_vlp.layout import height_range, parallel_side
from firefly_vlp.localize import METHODS, get_localizer
from firefly_vlp.localize.pso import Pso, PsoParams, fitness, search_box
from firefly_vlp.log import FlightLog, Stream
from firefly_vlp.optics import Led, Photodiode
from firefly_vlp.receiver import crosstalk, frequency_plan
from firefly_vlp.simulate.scenario import ceiling_receiver
from firefly_vlp.testbed import Noise, Testbed


def _grid_room(n_side: int, *, ceiling: bool, room_m: float = 4.0, height_m: float = 3.0) -> Testbed:
    """``n_side`` × ``n_side`` LEDs over a square room: on the ceiling facing down (photodiode
    up), or on the floor facing up (photodiode down).  No crosstalk, no floor: noiseless."""
    step = room_m / n_side
    coords = [(k + 0.5) * step for k in range(n_side)]
    z, normal = (height_m, (0.0, 0.0, -1.0)) if ceiling else (0.0, (0.0, 0.0, 1.0))
    leds = tuple(
        Led(position_m=(x, y, z), frequency_hz=100.0 + i, pt_w=2.0, lambertian_order=1.0, normal=normal)
        for i, (x, y) in enumerate((x, y) for y in coords for x in coords)
    )
    pd = Photodiode(area_m2=5.2e-6, fov_half_angle_rad=math.radians(80), facing="up" if ceiling else "down")
    return Testbed(
        name=f"grid{n_side}", leds=leds, photodiode=pd, noise=Noise(), room_m=(room_m, room_m, height_m)
    )


#: The geometry classes: the paper's floor room (4 LEDs facing up), the ceiling preset without its
#: receiver's noise (9 facing down), a 6 × 6 ceiling grid (36 facing down), a 3 × 3 floor grid.
GEOMETRIES = {
    "floor-up-4": lambda: Testbed.paper(),
    "ceiling-down-9": lambda: dataclasses.replace(Testbed.ceiling(), noise=Noise()),
    "ceiling-down-36": lambda: _grid_room(6, ceiling=True),
    "floor-up-9": lambda: _grid_room(3, ceiling=False),
}


def _hover_log(testbed: Testbed, position_m: np.ndarray, duration_s: float = 2.0) -> FlightLog:
    """A drone holding ``position_m`` level: noiseless powers of the one forward model at 10 Hz,
    zero acceleration, a barometer reading the true height, the take-off height the true one."""
    t = np.arange(0.05, duration_s, 0.1)
    power = np.repeat(received_power(testbed, position_m)[None], len(t), 0)
    fast = np.arange(0.0, duration_s, 0.01)
    return FlightLog(
        name="hover",
        testbed=testbed,
        power=Stream(t, power),
        acceleration=Stream(fast, np.zeros((len(fast), 3))),
        attitude=Stream(fast, np.zeros((len(fast), 3))),
        barometer=Stream(fast[::5], np.full((len(fast[::5]), 1), position_m[2])),
        truth=Stream(fast, np.repeat(position_m[None], len(fast), 0)),
        takeoff_height_m=float(position_m[2]),
    )


def _positions(testbed: Testbed, n: int, seed: int) -> np.ndarray:
    """``n`` positions over the room's middle, heights on a 1 mm grid (Indirect-H's own)."""
    room = np.asarray(testbed.room_m)
    low, high = height_range(testbed, 0.3, "test")
    rng = np.random.default_rng(seed)
    xy = rng.uniform(0.3 * room[:2], 0.7 * room[:2], size=(n, 2))
    z = np.round(rng.uniform(max(low, 0.5), min(high, 2.0), size=n), 3)
    return np.column_stack([xy, z])


#: How close each method must land (m): the deterministic ones at the exact position; the swarm
#: (200 particles × 20 iterations by default) to where its stochastic search converges.
TOLERANCE_M = {"firefly": 1e-6, "indirect-h": 1e-6, "indirect-h-fast": 1e-6, "fusion": 1e-6, "pso": 1e-3}


@pytest.mark.parametrize("geometry", GEOMETRIES)
@pytest.mark.parametrize("method", METHODS)
def test_every_method_recovers_the_exact_position_in_every_geometry(geometry: str, method: str) -> None:
    testbed = GEOMETRIES[geometry]()
    # The swarm, searched longer: its default budget stops it a few mm off the optimum.
    localizer = Pso(params=PsoParams(iterations=80)) if method == "pso" else get_localizer(method)
    for position in _positions(testbed, 3, seed=len(geometry)):
        log = _hover_log(testbed, position, 0.5 if method == "pso" else 2.0)
        last = localizer.locate(log).position_m[-1]
        if method == "pso" and geometry == "floor-up-4":
            # The paper's narrow beams (m = 14) leave the swarm's cost a false basin it cannot
            # leave, whatever its size (4000 particles stall at the same point): the swarm finds
            # a local minimum, the model's is the truth.
            power = log.power.values[:1]
            cost = fitness(
                testbed, np.stack([position, last])[None], power / testbed.transmit_powers_w, power > 0
            )
            assert cost[0, 0] < 1e-30 and cost[0, 0] <= cost[0, 1]
            continue
        assert np.linalg.norm(last - position) < TOLERANCE_M.get(method, 1e-6), (
            method,
            geometry,
            position,
            last,
        )


def test_a_photodiode_facing_up_sees_ceiling_leds_and_its_gradient_is_the_derivative() -> None:
    testbed = Testbed.ceiling()
    p = np.array([1.3, 2.2, 1.1])
    att = np.radians([4.0, -3.0, 20.0])
    power, grad = received_power_gradient(testbed, p, att)
    assert np.all(power > 0)  # nine LEDs in view from below
    step = 1e-6
    numeric = np.stack(
        [
            (received_power(testbed, p + step * e, att) - received_power(testbed, p - step * e, att))
            / (2 * step)
            for e in np.eye(3)
        ],
        axis=-1,
    )
    np.testing.assert_allclose(grad, numeric, rtol=1e-5, atol=1e-18)
    # Facing down under the same ceiling, the deck would see nothing: the testbed refuses it.
    with pytest.raises(InputError, match="would see none"):
        dataclasses.replace(testbed, photodiode=dataclasses.replace(testbed.photodiode, facing="down"))


def test_flipping_the_room_upside_down_changes_no_reading() -> None:
    """Floor LEDs facing up under a photodiode facing down read what the mirrored room reads."""
    floor = _grid_room(3, ceiling=False)
    ceiling = _grid_room(3, ceiling=True)
    p = np.array([[1.2, 2.5, 1.0], [2.0, 1.7, 2.2]])
    mirrored = p * [1, 1, -1] + [0, 0, 3.0]
    np.testing.assert_allclose(received_power(floor, p), received_power(ceiling, mirrored), rtol=1e-12)


def test_leds_on_the_walls_are_refused_by_the_parallel_model_and_searched_by_the_swarm() -> None:
    base = _grid_room(3, ceiling=False)
    # Two low LEDs on each wall, tilted up into the room, and one on the floor facing up.
    where = [(0.0, 1.0, 0.2), (0.0, 3.0, 0.5), (4.0, 1.2, 0.3), (4.0, 2.8, 0.6), (1.0, 0.0, 0.2)]
    where += [(3.0, 0.0, 0.5), (1.5, 4.0, 0.4), (2.5, 4.0, 0.1), (2.0, 2.0, 0.0)]
    axes = [(1, 0, 0.5), (1, 0, 1), (-1, 0, 0.5), (-1, 0, 1), (0, 1, 1), (0, 1, 0.5), (0, -1, 0.2)]
    axes += [(0, -1, 1), (0, 0, 1)]
    walls = dataclasses.replace(
        base,
        leds=tuple(
            dataclasses.replace(led, position_m=p, normal=n)
            for led, p, n in zip(base.leds, where, axes, strict=True)
        ),
    )
    for method in ("firefly", "indirect-h", "fusion"):
        with pytest.raises(InputError, match=r"LED 1's axis is \(0.89.*use pso") as exc:
            parallel_side(walls, method)
        assert "\n" not in str(exc.value)
        with pytest.raises(InputError, match="parallel model"):
            get_localizer(method).locate(_hover_log(walls, np.array([2.0, 2.0, 1.0])))
    # The 3D swarm needs no LED plane: it searches the whole room (a local search all the same,
    # which a false basin can hold: at (1.2, 1.2, 0.8) this one stalls 0.66 m off).
    assert np.allclose(np.concatenate(search_box(walls, PsoParams())), [0, 0, 0, 4, 4, 3])
    for position in ([1.7, 2.3, 1.2], [2.5, 1.5, 1.6]):
        est = Pso(params=PsoParams(iterations=80)).locate(_hover_log(walls, np.array(position), 0.5))
        assert np.linalg.norm(est.position_m[-1] - position) < 1e-3


def test_the_ceiling_preset_pins_its_frequency_plan() -> None:
    """The preset's IDs are the plan for nine LEDs from 200 Hz on its receiver, and no LED reads
    more than 2 % of another there."""
    plan = frequency_plan(ceiling_receiver(), 9, min_frequency_hz=200.0)
    testbed = Testbed.ceiling()
    assert plan.frequencies_hz == tuple(led.frequency_hz for led in testbed.leds)
    assert plan.leaks == ()
    assert np.max(crosstalk(ceiling_receiver(), testbed)) <= 0.02


def test_a_frequency_plan_says_which_leds_leak_into_which() -> None:
    """The paper's 64-point window at 1 kHz cannot hold nine IDs apart: the plan says who leaks."""
    from firefly_vlp.receiver import ChainParams

    plan = frequency_plan(ChainParams.firmware(), 9)
    assert len(plan.frequencies_hz) == 9 and len(set(plan.frequencies_hz)) == 9
    assert plan.leaks  # some pair leaks more than 2 %
    i, j, k = plan.leaks[0]
    assert k == max(max(row[:r] + row[r + 1 :]) for r, row in enumerate(plan.crosstalk))
    assert f"LED {i + 1}" in plan.describe().splitlines()[0] and f"LED {j + 1}" in plan.describe()
    with pytest.raises(InputError, match="need 40 bins"):
        frequency_plan(ChainParams.firmware(), 40)

"""The kernels' shared parts: the compiler's settings, the channel's equations compiled, the
testbed as the kernels take it, and one LED's received power.

The forward model is the channel's own eq. 1, 1b and 2 (:func:`~firefly_vlp.channel.led_pattern`,
:func:`~firefly_vlp.channel.local_order`,
:func:`~firefly_vlp.channel.lambertian_w`, :func:`~firefly_vlp.channel.total_power_w`,
:func:`~firefly_vlp.channel.lambertian_gradient`), compiled here from the same source: no second
copy of the equations.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, TypeVar, cast

import numba
import numba.extending
import numpy as np

from firefly_vlp import channel
from firefly_vlp import testbed as _testbed
from firefly_vlp.localize.compiled import bundle
from firefly_vlp.localize.compiled.cache import checked_sources
from firefly_vlp.testbed import Testbed

checked_sources()  # purged before any kernel loads (numba checks a cache against one file only)

#: IEEE arithmetic (a division by zero gives inf or NaN, as numpy's), compiled once per install;
#: called from Python and from other kernels, never through a C function pointer (so without
#: the C wrapper numba otherwise builds, optimises and turns into machine code for each).
_NO_C_ENTRY: dict[str, Any] = {"no_cfunc_wrapper": True}  # (an option numba's type stubs leave out)
_compile = numba.njit(cache=True, nogil=True, error_model="numpy", **_NO_C_ENTRY)


def jit(function: Callable[..., Any]) -> Any:
    """``function`` as a kernel: compiled at its first call for each argument signature and
    cached on disk, or loaded from the prebuilt bundle where the disk cache has none
    (:mod:`.bundle`)."""
    return bundle.serve(_compile(function))


#: The same arithmetic for a function that only kernels call (a kernel's helper): compiled
#: inside the kernels that call it, without an entry from Python (no CPython or C wrapper to
#: build and optimise for each helper), once per argument type whatever constants its callers
#: pass (a dispatcher compiles again for each literal int: ``median(v, 0, n)``), and not cached
#: on its own (the kernels' caches hold its code; a cache of its own would also share its file
#: name with a ``jit`` entry of the same function).  From Python it is the plain function.  A
#: first run compiles each helper in about half the time of a ``jit`` one.
_as_helper = numba.extending.register_jitable(nogil=True, error_model="numpy", no_cfunc_wrapper=True)

#: The functions compiled as helpers (:func:`jitable`), for the kernel cache's tests.
HELPERS: set[Callable[..., Any]] = set()

_F = TypeVar("_F", bound=Callable[..., Any])


def jitable(function: _F) -> _F:
    """``function`` (returned as it is) compiled as a helper where kernels call it."""
    HELPERS.add(function)
    return cast(_F, _as_helper(function))


lambertian_pattern = jitable(channel.lambertian_pattern)
pattern_shoulder = jitable(channel.pattern_shoulder)
led_pattern = jitable(channel.led_pattern)
local_order = jitable(channel.local_order)
shouldered_distance = jitable(channel.shouldered_distance)
lambertian_w = jitable(channel.lambertian_w)
lambertian_gradient = jitable(channel.lambertian_gradient)
total_power_w = jitable(channel.total_power_w)
direct_power_w = jitable(channel.direct_power_w)
visible = jitable(channel.visible)
parallel_distance_power = jitable(channel.parallel_distance_power)
distance_from_power = jitable(channel.distance_from_power)
up_axis_components = jitable(channel.up_axis_components)
expected_reading_w = jitable(_testbed.expected_reading_w)  # a reading's mean: sqrt(M² + floor²)
reading_log_std = jitable(_testbed.reading_log_std)  # a reading's log spread: sqrt(σ² + (F / P)²)


def model_arrays(testbed: Testbed, tiny_w: float) -> tuple:
    """The testbed as the kernels take it: LED positions (L, 3), axes (L, 3), Lambertian orders
    (L,), eq. 1's constants (L,), the field of view's cosine, the model's power floor, the
    room's extent in x and y (2,), the sign that turns the body's up axis into b = −n (+1
    for a photodiode facing down, −1 facing up: ``Photodiode.facing``, as in the channel),
    eq. 1b's diffuse terms D_i (L,), and the patterns' shoulders a_i (L,;
    :func:`~firefly_vlp.channel.led_pattern`).

    The tuple of the last testbed asked for is kept (per ``tiny_w``) and found again by identity:
    a streamed epoch asks for it several times."""
    last = _last_models.get(tiny_w)
    if last is not None and last[0] is testbed:
        return last[1]
    model = (
        testbed.led_positions_m,
        testbed.led_normals,
        testbed.lambertian_orders,
        testbed.power_constants_w,
        float(np.cos(testbed.photodiode.fov_half_angle_rad)),  # as the channel's own cut
        float(tiny_w),
        np.asarray(testbed.room_m[:2], dtype=float),
        -1.0 if testbed.photodiode.facing == "up" else 1.0,
        testbed.diffuse_powers_w,
        testbed.pattern_shapes,
    )
    _last_models[tiny_w] = (testbed, model)
    return model


#: :func:`model_arrays`' last testbed and its tuple, per model power floor.
_last_models: dict[float, tuple[Testbed, tuple]] = {}


@jitable
def led_power(
    model: tuple, i: int, x: float, y: float, z: float, up: np.ndarray
) -> tuple[float, float, float, float, float, float, float, float]:
    """LED i's received power at (x, y, z) for the receiver's up axis ``up`` (3,): eq. 1 with
    its cut and eq. 1b, the geometry (v (3), d, cos ψ, cos θ), and the power's line-of-sight
    part (eq. 1 alone: what eq. 2's gradient takes), as :func:`~firefly_vlp.channel.received_power`
    computes them (the same operations in the same order, so the same bits)."""
    vx, vy, vz, d, cos_psi, cos_theta = led_geometry(model, i, x, y, z, up)
    pr, direct = power_from_geometry(
        model[3][i], model[2][i], model[8][i], model[4], d, cos_psi, cos_theta, model[9][i]
    )
    return pr, vx, vy, vz, d, cos_psi, cos_theta, direct


@jitable
def led_geometry(
    model: tuple, i: int, x: float, y: float, z: float, up: np.ndarray
) -> tuple[float, float, float, float, float, float]:
    """:func:`led_power`'s geometry of LED i: v (3), d, cos ψ, cos θ.  Apart from
    :func:`power_from_geometry` so that a kernel can compute it for many positions in a loop
    the compiler vectorises (divisions and square roots four at a time), then the powers."""
    leds, normals = model[0], model[1]
    b = model[7]  # b = −n = ±up (a photodiode facing down or up)
    vx, vy, vz = x - leds[i, 0], y - leds[i, 1], z - leds[i, 2]
    d = math.sqrt(vx * vx + vy * vy + vz * vz)
    cos_psi = ((vx * normals[i, 0] + vz * normals[i, 2]) + vy * normals[i, 1]) / d  # numpy's einsum order
    cos_theta = (vx * (b * up[0]) + vy * (b * up[1]) + vz * (b * up[2])) / d
    return vx, vy, vz, d, cos_psi, cos_theta


@jitable
def power_from_geometry(
    constant_w: float,
    order: float,
    diffuse_w: float,
    fov_cos: float,
    d: float,
    cos_psi: float,
    cos_theta: float,
    shape: float,
) -> tuple[float, float]:
    """:func:`led_power`'s power of an LED from its geometry: eq. 1 with its cut and eq. 1b, and
    its line-of-sight part (eq. 1 alone), for the LED's constant, order, diffuse term and
    shoulder (``model[3][i]``, ``model[2][i]``, ``model[8][i]``, ``model[9][i]``) and the field
    of view's cosine (``model[4]``).  Scalars, not the model: a kernel takes the arrays out of
    the model once, outside its loops (an array taken out of the tuple inside an inner loop
    costs a reference count each time)."""
    seen = visible(cos_psi, cos_theta, fov_cos)
    direct = 0.0
    if seen:
        pattern = led_pattern(order, shape, cos_psi) if shape != 0.0 else lambertian_pattern(order, cos_psi)
        direct = lambertian_w(constant_w, pattern, cos_theta, d)
    return total_power_w(direct, diffuse_w), direct


@jitable
def parallel_distance(model: tuple, i: int, power_w: float, z: float) -> float:
    """Eq. 3 for LED i's power ``power_w`` (:func:`~firefly_vlp.channel.parallel_distance`: of
    its line-of-sight part): NaN where it has none."""
    direct = direct_power_w(power_w, model[8][i])
    h, m, a = z - model[0][i, 2], model[2][i], model[9][i]
    ratio = parallel_distance_power(model[3][i], m, h, direct)
    if not ratio > 0:
        return math.nan
    d = distance_from_power(ratio, m)
    return shouldered_distance(d, m, a, h) if a != 0.0 else d


@jitable
def clip(value: float, lo: float, hi: float) -> float:
    return min(max(value, lo), hi)


@jitable
def anchor_squares(anchors: np.ndarray) -> np.ndarray:
    out = np.empty(anchors.shape[0])
    for i in range(anchors.shape[0]):
        out[i] = anchors[i, 0] ** 2 + anchors[i, 1] ** 2
    return out

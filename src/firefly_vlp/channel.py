"""The channel: the one forward model, its derivatives, and its inversions.

Lambertian emitter of order m, photodiode of area Ar (DESIGN.md, "Channel"): the line of sight::

    P_LOS = Pt·g_i·g_pd · (m+1)/(2π) · f(ψ) · Ar · cos(θ) / d²          (eq. 1)

with the LED's radiation pattern f(ψ) = cos^m(ψ) · exp(a·(1 − cos ψ)²) (:func:`led_pattern`): the
Lambertian cos^m(ψ) when its shoulder a is 0 (``Led.pattern_shape``, the default; then the same
bits, no exp taken).  The shoulder is what the real LEDs' pattern asks for off the axis
(``benchmarks/bench_pattern.py --calibration loo-pattern``, leave-one-flight-out): fitted with
each LED's gain and order (``fit_calibration(fit_pattern=True)``), a = 21-27 at m = 13.5-15 (the
datasheet's 14, where the Lambertian fit puts 6.5-7.7), the mean residual at the true pose within
±0.12 at 0-40° (the Lambertian's +0.46 at 0-10°, −0.19 at 20-30°) and its robust spread 0.505 →
0.411 on t1-t4 (chosen on), 0.520 → 0.418 on t5-t8 (checked on).  What the pattern leaves (+0.35
at 40-50°, a trend with distance at a fixed angle) is the diffuse term's below; fitted together
(``loo-pattern-diffuse``) they are the model the fusion's barometer states need.  a ≤ 2m keeps the
pattern falling off the axis (its local order :func:`local_order` ≥ 0).

zero when the receiver is behind the LED (cos ψ ≤ 0) or outside its field of view (θ > Θc),
plus the LED's light off the room's surfaces, a power D_i the same wherever the drone is
(``Led.diffuse_w``, 0 by default: the plain Lambertian channel)::

    Pr = P_LOS + D_i                                                    (eq. 1b)

On the real Firefly flights D_i is what the data ask for (``benchmarks/bench_pattern.py``,
leave-one-flight-out): with the Lambertian channel alone, the log-power residual at the true pose
swings with the emission angle (+0.46 at 0-10°, −0.19 at 20-30°, +0.32 at 40-50°, +0.46 at
50-60° on t1-t4) and, at a fixed angle, falls as the power rises: the mark of an additive term,
not of a pattern.  Fitted beside each LED's gain and order (``fit_calibration(fit_diffuse=True)``),
D_i comes out 0.28-0.32 µW for every LED (fitted on t1-t4 or on t5-t8 alike; about half the
median reading), the order 16-22 (the datasheet's 14, where the Lambertian fit puts 6.5-7.7), and
the residual's robust spread falls from 0.51 to 0.30 on t1-t4 (where the model was chosen) and
from 0.52 to 0.28 on t5-t8 (where it was checked), its part common to an epoch's LEDs from
0.30 to 0.18 and from 0.34 to 0.20; a second
Lambertian lobe or a receiver response other than cos θ adds nothing beside it.  What it leaves:
part of D_i is the other LEDs' leakage into the bin (``Noise.crosstalk``), which the mean reading
does not model; and on the pad the photodiode reads less than D_i (its view is blocked).

With v = p_r − p_led, a the LED axis and b = −n the reversed photodiode normal in the world,
cos ψ = v·a/d and cos θ = v·b/d (b = R·e_z for a photodiode facing down, along body −z;
b = −R·e_z for one facing up, along body +z: ``Photodiode.facing``), so eq. 1 is
K·(v·a)^m·(v·b)/d^(m+3) (times the shoulder) and its gradient is::

    ∇_p Pr = Pr · [μ·a/(v·a) + b/(v·b) − (μ+3)·v/d²]                 (eq. 2)

with μ the pattern's local order cos ψ·d log f/d cos ψ (:func:`local_order`; m for the Lambertian).

Distance inversions used by the trilateration steps of Firefly (paper §III), of a reading's
line-of-sight part Pr − D_i (:func:`direct_power_w`; no distance where it is not positive):

* parallel model (receiver level and facing the LED, LED axis vertical, cos ψ = cos θ = |h|/d
  with h the vertical distance to the LED: floor LEDs facing up under a photodiode facing
  down, or ceiling LEDs facing down over one facing up; :mod:`~firefly_vlp.layout`)::

      d = [K·|h|^(m+1) / Pr]^(1/(m+3))                                (eq. 3)

  for the Lambertian; with a shoulder, refined from it by a few Newton steps
  (:func:`shouldered_distance`);

* tilt-corrected, with cos ψ and cos θ known from a previous estimate::

      d = sqrt(K·f(ψ)·cos(θ) / Pr)                                    (eq. 4)

Attitude is roll, pitch, yaw (rad), intrinsic ZYX: R = Rz(yaw)·Ry(pitch)·Rx(roll), body to world.
The photodiode looks along body −z or body +z (``Photodiode.facing``); "up axis" below is body
+z in the world, R·e_z.  All functions are vectorised over leading axes.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from firefly_vlp.optics import Photodiode
from firefly_vlp.testbed import FloatArray, Testbed


def rotation_matrix(attitude_rad: FloatArray) -> FloatArray:
    """Body-to-world rotation for roll, pitch, yaw (ZYX); shape (..., 3) -> (..., 3, 3)."""
    att = np.asarray(attitude_rad, dtype=float)
    cr, sr = np.cos(att[..., 0]), np.sin(att[..., 0])
    cp, sp = np.cos(att[..., 1]), np.sin(att[..., 1])
    cy, sy = np.cos(att[..., 2]), np.sin(att[..., 2])
    rows = [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def receiver_up_axis(attitude_rad: FloatArray | None, shape: tuple[int, ...] = ()) -> FloatArray:
    """R·e_z: the drone's body +z in the world, (..., 3); b = −n for a photodiode facing down.

    For a level drone this is +z.  ``None`` means level, broadcast to ``shape``.
    """
    if attitude_rad is None:
        return np.broadcast_to(np.array([0.0, 0.0, 1.0]), (*shape, 3))
    att = np.asarray(attitude_rad, dtype=float)
    return np.stack(up_axis_components(att[..., 0], att[..., 1], att[..., 2]), axis=-1)


def up_axis_components(roll_rad: Any, pitch_rad: Any, yaw_rad: Any) -> tuple[Any, Any, Any]:
    """b = −n's world components from roll, pitch, yaw (arrays or, compiled, floats): the third
    column of :func:`rotation_matrix`, without building the rest of it."""
    cr, sr = np.cos(roll_rad), np.sin(roll_rad)
    cp, sp = np.cos(pitch_rad), np.sin(pitch_rad)
    cy, sy = np.cos(yaw_rad), np.sin(yaw_rad)
    return cy * sp * cr + sy * sr, sy * sp * cr - cy * sr, cp * cr


def geometry(
    testbed: Testbed,
    position_m: FloatArray,
    attitude_rad: FloatArray | None = None,
    *,
    up_axis: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Per-LED geometry: v = p − p_led (..., L, 3), d (..., L), cos ψ (..., L), cos θ (..., L).

    ``up_axis`` is :func:`receiver_up_axis` of the attitude when the caller has it already.
    """
    p = np.asarray(position_m, dtype=float)
    v = p[..., None, :] - testbed.led_positions_m
    d = np.linalg.norm(v, axis=-1)
    b = receiver_up_axis(attitude_rad, p.shape[:-1]) if up_axis is None else up_axis
    if testbed.photodiode.facing == "up":
        b = -b
    with np.errstate(invalid="ignore", divide="ignore"):  # at an LED (d = 0): NaN, not visible
        cos_psi = np.einsum("...lk,lk->...l", v, testbed.led_normals) / d
        cos_theta = np.einsum("...lk,...k->...l", v, b) / d
    return v, d, cos_psi, cos_theta


def visible(cos_psi: Any, cos_theta: Any, fov_cos: Any) -> Any:
    """Eq. 1's cut: in front of the LED and inside the photodiode's field of view (arrays or, in
    the compiled kernels, floats): the one place it is written."""
    return (cos_psi > 0) & (cos_theta >= fov_cos) & (cos_theta > 0)


def _visible(testbed: Testbed, cos_psi: FloatArray, cos_theta: FloatArray) -> FloatArray:
    return visible(cos_psi, cos_theta, np.cos(testbed.photodiode.fov_half_angle_rad))


def lambertian_pattern(m: Any, cos_psi: Any) -> Any:
    """The Lambertian radiation pattern of an LED of order m, |cos ψ|^m (arrays or, compiled,
    floats): the one place it is written; :func:`led_pattern` with no shoulder.  PSO's kernel
    raises the same |cos ψ| to the same m with its own vectorised power
    (:mod:`~firefly_vlp.localize.compiled.vector_pow`), not libm's."""
    return abs(cos_psi) ** m


def pattern_shoulder(a: Any, cos_psi: Any) -> Any:
    """Eq. 1's shoulder on the Lambertian pattern, exp(a·(1 − |cos ψ|)²) (arrays or, compiled,
    floats): the one place it is written.  1 on the LED's axis, and exactly 1 everywhere for
    a = 0 (the plain Lambertian)."""
    u = 1.0 - abs(cos_psi)
    return np.exp(a * (u * u))


def led_pattern(m: Any, a: Any, cos_psi: Any) -> Any:
    """Eq. 1's radiation pattern of an LED of order m and shoulder a, f(ψ) = |cos ψ|^m ·
    exp(a·(1 − |cos ψ|)²) (:func:`lambertian_pattern` times :func:`pattern_shoulder`; arrays
    or floats; for a = 0 the Lambertian's own bits)."""
    return lambertian_pattern(m, cos_psi) * pattern_shoulder(a, cos_psi)


def local_order(m: Any, a: Any, cos_psi: Any) -> Any:
    """The pattern's local order μ = cos ψ · d log f / d cos ψ = m − 2a·|cos ψ|·(1 − |cos ψ|)
    (:func:`led_pattern`; arrays or floats): what eq. 2 and eq. 3's refinement take in place of
    m (exactly m for a = 0).  μ ≥ 0 (a pattern that never rises off the axis) where a ≤ 2m
    (``Led.pattern_shape``'s bound)."""
    c = abs(cos_psi)
    return m - 2.0 * a * (c * (1.0 - c))


def lambertian_w(k_w: Any, pattern: Any, cos_theta: Any, d_m: Any) -> Any:
    """Eq. 1 from the LED's pattern |cos ψ|^m (:func:`lambertian_pattern`) and the rest of the
    geometry, before the visibility cut: the one place it is written.

    Plain arithmetic, so that it runs on numpy arrays (:func:`received_power`) and, compiled, on
    floats inside the localizers' compiled kernels (:mod:`~firefly_vlp.localize.compiled`).
    """
    return k_w * pattern * cos_theta / d_m**2


def total_power_w(direct_w: Any, diffuse_w: Any) -> Any:
    """Eq. 1b: a reading's power from its line-of-sight part and the LED's diffuse term (arrays
    or, compiled, floats): the one place it is written."""
    return direct_w + diffuse_w


def direct_power_w(power_w: Any, diffuse_w: Any) -> Any:
    """Eq. 1b inverted: the line-of-sight part of a power (arrays or, compiled, floats)."""
    return power_w - diffuse_w


def line_of_sight_power(testbed: Testbed, power_w: FloatArray) -> FloatArray:
    """The line-of-sight part of readings (..., L) of ``testbed``'s LEDs (eq. 1b inverted): what
    eq. 3 and eq. 4 invert; not positive where the diffuse term explains all of a reading."""
    return direct_power_w(np.asarray(power_w, dtype=float), testbed.diffuse_powers_w)


def lambertian_gradient(pr_w: Any, m: Any, a: Any, va_m: Any, b: Any, vb_m: Any, v_m: Any, d2_m2: Any) -> Any:
    """Eq. 2: ∇_p Pr (one component, or arrays of them) from Pr, the pattern's local order ``m``
    (μ, :func:`local_order`: the Lambertian's m where the LED has no shoulder), the LED axis a,
    the receiver's reversed normal b, v = p − p_led, v·a, v·b and d²: the one place it is written
    (as eq. 1)."""
    return pr_w * (m * a / va_m + b / vb_m - (m + 3) * v_m / d2_m2)


def _lambertian(testbed: Testbed, d: FloatArray, cos_psi: FloatArray, cos_theta: FloatArray) -> FloatArray:
    """Eq. 1 for a testbed's LEDs, (..., L)."""
    return _lambertian_of(
        testbed.power_constants_w, testbed.lambertian_orders, testbed.pattern_shapes, d, cos_psi, cos_theta
    )


def _pattern_of(m: FloatArray, a: FloatArray, cos_psi: FloatArray) -> FloatArray:
    """Eq. 1's pattern for LEDs of orders ``m`` and shoulders ``a`` (L,), (..., L): the
    Lambertian alone (its own bits, no exp) where no LED has a shoulder."""
    return led_pattern(m, a, cos_psi) if np.any(a) else lambertian_pattern(m, cos_psi)


def _lambertian_of(
    k_w: FloatArray, m: FloatArray, a: FloatArray, d: FloatArray, cos_psi: FloatArray, cos_theta: FloatArray
) -> FloatArray:
    """Eq. 1 for LEDs of scales ``k_w``, orders ``m`` and shoulders ``a`` (L,), (..., L)."""
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        return lambertian_w(k_w, _pattern_of(m, a, cos_psi), cos_theta, d)


def received_power(
    testbed: Testbed, position_m: FloatArray, attitude_rad: FloatArray | None = None
) -> FloatArray:
    """Received power per LED (W), eq. 1 and 1b: position (..., 3), attitude (..., 3) -> (..., L).

    ``attitude_rad=None`` means a level receiver (the parallel assumption).
    """
    _, d, cos_psi, cos_theta = geometry(testbed, position_m, attitude_rad)
    return power_from_geometry(testbed, d, cos_psi, cos_theta)


def power_from_geometry(
    testbed: Testbed, d: FloatArray, cos_psi: FloatArray, cos_theta: FloatArray, leds: slice = slice(None)
) -> FloatArray:
    """Eq. 1 with its cut, and eq. 1b, from :func:`geometry`'s d, cos ψ, cos θ (..., L) for the
    LEDs ``leds`` of ``testbed`` (the geometry's columns for them)."""
    return leds_power_from_geometry(
        testbed.photodiode,
        testbed.power_constants_w[leds],
        testbed.lambertian_orders[leds],
        testbed.diffuse_powers_w[leds],
        d,
        cos_psi,
        cos_theta,
        testbed.pattern_shapes[leds],
    )


def leds_power_from_geometry(
    photodiode: Photodiode,
    k_w: FloatArray,
    m: FloatArray,
    diffuse_w: FloatArray,
    d: FloatArray,
    cos_psi: FloatArray,
    cos_theta: FloatArray,
    shape: FloatArray | None = None,
) -> FloatArray:
    """:func:`power_from_geometry` for LEDs given by their scales K
    (:func:`~firefly_vlp.optics.power_constant_w`), orders, diffuse terms and pattern shoulders
    (L,; ``None``: none) instead of a testbed's: for a caller that varies only an LED's gain,
    order, diffuse term and shoulder at fixed poses (the calibration's fit), with the geometry
    computed once and no testbed made (and checked) for every trial value."""
    seen = visible(cos_psi, cos_theta, np.cos(photodiode.fov_half_angle_rad))
    a = np.zeros_like(m) if shape is None else shape
    direct = np.where(seen, _lambertian_of(k_w, m, a, d, cos_psi, cos_theta), 0.0)
    return total_power_w(direct, diffuse_w)


def received_power_gradient(
    testbed: Testbed,
    position_m: FloatArray,
    attitude_rad: FloatArray | None = None,
    *,
    up_axis: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray]:
    """Received power (..., L), eq. 1 and 1b, and its gradient with respect to position
    (..., L, 3), eq. 2 (the diffuse term does not move with the drone).

    ``up_axis`` is :func:`receiver_up_axis` of the attitude when the caller has it already
    (an iterative solver at fixed attitudes computes it once).
    """
    p = np.asarray(position_m, dtype=float)
    up = receiver_up_axis(attitude_rad, p.shape[:-1]) if up_axis is None else up_axis
    v, d, cos_psi, cos_theta = geometry(testbed, p, attitude_rad, up_axis=up)
    visible = _visible(testbed, cos_psi, cos_theta)
    a = testbed.led_normals
    b = (-up if testbed.photodiode.facing == "up" else up)[..., None, :]  # −n, as in geometry
    pr = _lambertian(testbed, d, cos_psi, cos_theta)
    with np.errstate(invalid="ignore", divide="ignore"):
        m = local_order(testbed.lambertian_orders, testbed.pattern_shapes, cos_psi)  # (..., L)
        va = (cos_psi * d)[..., None]
        vb = (cos_theta * d)[..., None]
        grad = lambertian_gradient(pr[..., None], m[..., None], a, va, b, vb, v, d[..., None] ** 2)
    pr = total_power_w(np.where(visible, pr, 0.0), testbed.diffuse_powers_w)
    grad = np.where(visible[..., None], grad, 0.0)
    return pr, grad


def parallel_distance(testbed: Testbed, power_w: FloatArray, height_m: FloatArray) -> FloatArray:
    """Eq. 3: LED distance (m) from received power (..., L) at receiver height above the LEDs.

    ``height_m`` is the receiver's z in the testbed frame (..., ) and is taken relative to each
    LED's own z.  A power whose line-of-sight part (:func:`line_of_sight_power`) is negative
    gives NaN (zero: an infinite distance).
    """
    h = np.asarray(height_m, dtype=float)[..., None] - testbed.led_positions_m[:, 2]
    m, a = testbed.lambertian_orders, testbed.pattern_shapes
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        direct = line_of_sight_power(testbed, power_w)
        ratio = parallel_distance_power(testbed.power_constants_w, m, h, direct)
        d = distance_from_power(np.where(ratio > 0, ratio, np.nan), m)
        if np.any(a):
            d = np.where(a != 0, shouldered_distance(d, m, a, h), d)
        return d


def parallel_distance_power(k_w: Any, m: Any, h_m: Any, p_w: Any) -> Any:
    """Eq. 3's d^(m+3) = K·|h|^(m+1)/Pr (arrays or, compiled, floats): the one place it is written.

    Non-positive results have no distance (:func:`parallel_distance` makes them NaN).
    """
    return k_w * abs(h_m) ** (m + 1) / p_w


def distance_from_power(d_power: Any, m: Any) -> Any:
    """Eq. 3's d from its d^(m+3) (:func:`parallel_distance_power`)."""
    return d_power ** (1.0 / (m + 3))


#: Newton steps of :func:`shouldered_distance` (from the Lambertian's distance, each squares
#: the error: the distance is exact to the bit after four at the real flights' shoulders).
SHOULDER_STEPS = 6


def shouldered_distance(lambertian_d_m: Any, m: Any, a: Any, h_m: Any) -> Any:
    """Eq. 3 for an LED with a shoulder a (:func:`led_pattern`): the distance d that solves
    (m+3)·log(d/d₀) = a·(1 − |h|/d)², d₀ the Lambertian's eq. 3 distance of the same power
    (:func:`distance_from_power`), by :data:`SHOULDER_STEPS` Newton steps in log d from d₀ (the
    slope is −(μ+3), μ the :func:`local_order` at cos ψ = |h|/d: never flat while a ≤ 2m).
    Arrays or, compiled, floats; NaN in, NaN out."""
    log_d0 = np.log(lambertian_d_m)
    log_d = log_d0
    for _ in range(SHOULDER_STEPS):
        c = abs(h_m) / np.exp(log_d)
        u = 1.0 - c
        log_d = log_d + ((m + 3) * (log_d0 - log_d) + a * (u * u)) / (local_order(m, a, c) + 3)
    return np.exp(log_d)


def tilted_distance(
    testbed: Testbed, power_w: FloatArray, cos_psi: FloatArray, cos_theta: FloatArray
) -> FloatArray:
    """Eq. 4: LED distance (m) from received power with the angles known; all (..., L).  A power
    whose line-of-sight part (:func:`line_of_sight_power`) is negative gives NaN (zero: an
    infinite distance)."""
    m = testbed.lambertian_orders
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        ratio = (
            testbed.power_constants_w
            * _pattern_of(m, testbed.pattern_shapes, np.asarray(cos_psi, dtype=float))
            * np.asarray(cos_theta, dtype=float)
            / line_of_sight_power(testbed, power_w)
        )
        return np.sqrt(np.where(ratio > 0, ratio, np.nan))

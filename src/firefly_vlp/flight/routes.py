"""Named routes: the Firefly paper's loop and a campaign of eight test flights.

Both are :class:`~firefly_vlp.flight.trajectory.HermiteTrajectory` paths (C², eq. 1 there) that
start and end at rest on a take-off pad above the room centre, with a wait on the pad first:
the accelerometer's bias is learned there, and the motors spin up before lift-off.

The paper's route (:class:`PaperRoute`).  Lift off, climb to the cruise height z_c above the
centre c, hover, spiral out onto a loop of radius r, fly it once through N set-points Δ apart,
spiral back in, hover, descend, rest.  On the loop, with ω = 2π/(N·Δ) and φ = ω·(t − t_loop)::

    p = (c_x + r·cos φ, c_y + r·sin φ, z_c + s·sin 2φ)                          (eq. 1)

so the height swings between z_c − s and z_c + s twice per turn (1.05 to 1.55 m by default, as
the real logs show: highest near φ = 45° and 225°).  Set-point k is eq. 1 at φ = 2πk/N.  The
spirals join the hover and the loop without a jump in acceleration: over a transfer of T seconds,
with u the elapsed fraction and S the smoothstep (eq. 2 of ``trajectory.py``), the radius is
ρ = r·S(u) and the angular rate φ' = ω·S(u) (out; mirrored in)::

    p = (c_x + ρ·cos φ, c_y + ρ·sin φ, z_c + s·(ρ/r)·sin 2φ)                     (eq. 2)

Velocity and acceleration follow in polar form: v = ρ'·e_r + ρφ'·e_φ and
a = (ρ'' − ρφ'²)·e_r + (2ρ'φ' + ρφ'')·e_φ (eq. 3).  Loop and spirals are sampled into knots with
their exact states; between knots eq. 1 of ``trajectory.py`` departs from them by less than 1 µm.

The campaign (:func:`campaign_flights`).  Eight flights, deterministic from a seed, whose height
bands (0.6 m wide, from 0.3-0.9 m to 1.2-1.8 m) together cover 0.2-1.8 m with the pad.  Each visits
six to eight random way-points with curving (Catmull-Rom) or stopping knots and at least one
reversal of direction; the vertical velocity is zero at every knot, so no flight overshoots its
band.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from firefly_vlp.errors import InputError
from firefly_vlp.flight.trajectory import HermiteTrajectory, Kinematics, check_inside_room, smoothstep
from firefly_vlp.testbed import FloatArray, Testbed

#: Knot spacing used to sample the spirals (s): small enough that eq. 1 of trajectory.py matches
#: eq. 2 to well under a micrometre.
_SPIRAL_KNOT_S = 0.1


def _smooth_terms(u: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """S(u), S'(u), S''(u) and ∫₀ᵘ S for the quintic smoothstep (u in [0, 1])."""
    s = smoothstep(u)
    ds = 30 * u**2 * (1 - u) ** 2
    dds = 60 * u * (1 - u) * (1 - 2 * u)
    integral = 2.5 * u**4 - 3 * u**5 + u**6
    return s, ds, dds, integral


@dataclass(frozen=True, kw_only=True)
class PaperRoute:
    """The paper's route (module docstring); every time in s, every length in m, testbed frame.

    Defaults: pad 0.2 m, cruise 1.3 m above the room centre (1, 1), loop radius 0.5 m, height
    swing ±0.25 m, 36 set-points 0.2 s apart.  The 2.7 s on the pad match the real logs, whose
    motors start about 2.0 s after the log does and whose drone lifts off 0.6-1.2 s later.
    """

    centre_xy_m: tuple[float, float] = (1.0, 1.0)
    pad_height_m: float = 0.2
    cruise_height_m: float = 1.3
    loop_radius_m: float = 0.5
    height_swing_m: float = 0.25
    n_setpoints: int = 36
    setpoint_interval_s: float = 0.2
    pad_wait_s: float = 2.7
    climb_s: float = 3.0
    hover_s: float = 1.0
    transfer_s: float = 3.0
    landed_s: float = 1.0
    _path: HermiteTrajectory = field(init=False, repr=False, compare=False, hash=False)

    def __post_init__(self) -> None:
        if self.pad_wait_s < 2.0:
            raise InputError(
                f"paper route pad_wait_s must be at least 2 s (the accelerometer bias is learned "
                f"on the pad), got {self.pad_wait_s}"
            )
        for name in ("climb_s", "hover_s", "transfer_s", "landed_s", "setpoint_interval_s", "loop_radius_m"):
            if not getattr(self, name) > 0:
                raise InputError(f"paper route {name} must be positive, got {getattr(self, name)}")
        if self.n_setpoints < 4:
            raise InputError(f"paper route n_setpoints must be at least 4, got {self.n_setpoints}")
        if not 0 <= self.height_swing_m < self.cruise_height_m - self.pad_height_m:
            raise InputError(
                f"paper route height_swing_m must be >= 0 and keep the loop above the pad, "
                f"got {self.height_swing_m}"
            )
        object.__setattr__(self, "_path", self._build())

    # -- timeline ---------------------------------------------------------------------------------
    @property
    def start_s(self) -> float:
        return 0.0

    @property
    def takeoff_s(self) -> float:
        """End of the wait on the pad: the climb starts."""
        return self.pad_wait_s

    @property
    def loop_start_s(self) -> float:
        """Time of set-point 0."""
        return self.pad_wait_s + self.climb_s + self.hover_s + self.transfer_s

    @property
    def loop_period_s(self) -> float:
        return self.n_setpoints * self.setpoint_interval_s

    @property
    def touchdown_s(self) -> float:
        """End of the descent: back on the pad."""
        return self.loop_start_s + self.loop_period_s + self.transfer_s + self.hover_s + self.climb_s

    @property
    def end_s(self) -> float:
        return self.touchdown_s + self.landed_s

    @property
    def omega_rad_s(self) -> float:
        return 2 * math.pi / self.loop_period_s

    # -- geometry ---------------------------------------------------------------------------------
    def setpoints(self) -> tuple[FloatArray, FloatArray]:
        """The loop's set-points: times (N,) and positions (N, 3), eq. 1 at φ = 2πk/N."""
        t = self.loop_start_s + self.setpoint_interval_s * np.arange(self.n_setpoints, dtype=np.float64)
        return t, self._loop(t)[0]

    def evaluate(self, t_s: ArrayLike) -> Kinematics:
        """Position, velocity, acceleration (n, 3) and yaw (n,) at ``t_s`` (n,)."""
        return self._path.evaluate(t_s)

    def _centre(self) -> FloatArray:
        return np.array([*self.centre_xy_m, self.cruise_height_m])

    def _loop(self, t: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Eq. 1 and its derivatives at times t (n,)."""
        r, s, w = self.loop_radius_m, self.height_swing_m, self.omega_rad_s
        phi = w * (t - self.loop_start_s)
        c, sn, c2, s2 = np.cos(phi), np.sin(phi), np.cos(2 * phi), np.sin(2 * phi)
        pos = self._centre() + np.stack([r * c, r * sn, s * s2], axis=-1)  # (eq. 1)
        vel = np.stack([-r * w * sn, r * w * c, 2 * s * w * c2], axis=-1)
        acc = np.stack([-r * w**2 * c, -r * w**2 * sn, -4 * s * w**2 * s2], axis=-1)
        return pos, vel, acc

    def _spiral(self, u: FloatArray, outward: bool) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Eq. 2-3 at elapsed fractions u (n,) of a transfer (out: hover → loop; in: loop → hover)."""
        r, s, w, big_t = self.loop_radius_m, self.height_swing_m, self.omega_rad_s, self.transfer_s
        if outward:
            q, dq, ddq, integral = _smooth_terms(u)
            dq, ddq = dq / big_t, ddq / big_t**2
            phi = -w * big_t * (0.5 - integral)  # reaches φ = 0 (set-point 0) at u = 1
        else:
            q, dq, ddq, integral = _smooth_terms(1 - u)
            dq, ddq = -dq / big_t, ddq / big_t**2
            phi = w * big_t * (0.5 - integral)  # starts at φ = 0 ≡ 2π (the loop's end) at u = 0
        rho, drho, ddrho = r * q, r * dq, r * ddq
        dphi, ddphi = w * q, w * dq
        er = np.stack([np.cos(phi), np.sin(phi), np.zeros_like(phi)], axis=-1)
        ephi = np.stack([-np.sin(phi), np.cos(phi), np.zeros_like(phi)], axis=-1)
        s2, c2 = np.sin(2 * phi), np.cos(2 * phi)
        z = s * q * s2  # (eq. 2)
        dz = s * (dq * s2 + 2 * q * dphi * c2)
        ddz = s * (ddq * s2 + 4 * dq * dphi * c2 + 2 * q * ddphi * c2 - 4 * q * dphi**2 * s2)
        up = np.array([0.0, 0.0, 1.0])
        pos = self._centre() + rho[:, None] * er + z[:, None] * up
        vel = drho[:, None] * er + (rho * dphi)[:, None] * ephi + dz[:, None] * up  # (eq. 3)
        acc = (
            (ddrho - rho * dphi**2)[:, None] * er
            + (2 * drho * dphi + rho * ddphi)[:, None] * ephi
            + ddz[:, None] * up
        )
        return pos, vel, acc

    def _build(self) -> HermiteTrajectory:
        pad = np.array([*self.centre_xy_m, self.pad_height_m])
        top = self._centre()
        t_top = self.pad_wait_s + self.climb_s
        t_out = t_top + self.hover_s
        t_loop_end = self.loop_start_s + self.loop_period_s
        t_back = t_loop_end + self.transfer_s
        n_spiral = max(round(self.transfer_s / _SPIRAL_KNOT_S), 2)
        u = np.linspace(0.0, 1.0, n_spiral + 1)
        out_p, out_v, out_a = self._spiral(u, outward=True)
        in_p, in_v, in_a = self._spiral(u, outward=False)
        loop_t = self.loop_start_s + self.setpoint_interval_s * np.arange(
            self.n_setpoints + 1, dtype=np.float64
        )
        loop_p, loop_v, loop_a = self._loop(loop_t)
        rest = np.zeros((1, 3))
        # Knots, in time order; the spirals' end knots coincide with the hover and the loop's ends.
        pieces = [
            (np.array([0.0, self.pad_wait_s]), np.stack([pad, pad]), np.zeros((2, 3)), np.zeros((2, 3))),
            (np.array([t_top]), top[None], rest, rest),
            (t_out + self.transfer_s * u[:-1], out_p[:-1], out_v[:-1], out_a[:-1]),
            (loop_t[:-1], loop_p[:-1], loop_v[:-1], loop_a[:-1]),
            (t_loop_end + self.transfer_s * u, in_p, in_v, in_a),
            (np.array([t_back + self.hover_s]), top[None], rest, rest),
            (
                np.array([self.touchdown_s, self.end_s]),
                np.stack([pad, pad]),
                np.zeros((2, 3)),
                np.zeros((2, 3)),
            ),
        ]
        return HermiteTrajectory(
            t_s=np.concatenate([p[0] for p in pieces]),
            position_m=np.concatenate([p[1] for p in pieces]),
            velocity_mps=np.concatenate([p[2] for p in pieces]),
            acceleration_mps2=np.concatenate([p[3] for p in pieces]),
        )


def campaign_flights(
    seed: int = 0,
    *,
    n_flights: int = 8,
    centre_xy_m: tuple[float, float] = (1.0, 1.0),
    pad_height_m: float = 0.2,
    pad_wait_s: float = 2.7,
    testbed: Testbed | None = None,
) -> tuple[HermiteTrajectory, ...]:
    """Eight (``n_flights``) test flights over ``testbed``'s room (default the paper's), from ``seed``.

    See the module docstring.  Every flight starts at rest on the pad at ``centre_xy_m``, waits
    ``pad_wait_s`` and is checked to stay at least 0.1 m inside the room.
    """
    if n_flights < 1:
        raise InputError(f"campaign n_flights must be at least 1, got {n_flights}")
    if pad_wait_s < 2.0:
        raise InputError(f"campaign pad_wait_s must be at least 2 s, got {pad_wait_s}")
    room = testbed or Testbed.paper()
    rng = np.random.default_rng(seed)
    lows = 0.3 + 0.3 * (np.arange(n_flights) % 4)  # bands 0.3-0.9, 0.6-1.2, 0.9-1.5, 1.2-1.8 m
    order = rng.permutation(n_flights)
    flights = []
    for k in range(n_flights):
        band = (float(lows[order[k]]), float(lows[order[k]]) + 0.6)
        flights.append(_campaign_flight(rng, band, np.array(centre_xy_m), pad_height_m, pad_wait_s, room))
    return tuple(flights)


def _campaign_flight(
    rng: np.random.Generator,
    band_m: tuple[float, float],
    centre_xy: FloatArray,
    pad_height_m: float,
    pad_wait_s: float,
    testbed: Testbed,
) -> HermiteTrajectory:
    lo, hi = band_m
    room_xy = np.asarray(testbed.room_m[:2], dtype=float)
    for _ in range(100):
        n_way = int(rng.integers(6, 9))
        xy = rng.uniform(0.25 * room_xy, 0.75 * room_xy, size=(n_way, 2))
        z = rng.uniform(lo, hi, size=n_way)
        extremes = rng.choice(n_way, size=2, replace=False)
        z[extremes] = (lo, hi)
        # One reversal: stop at way-point j, then head back most of the way toward j − 1.
        j = int(rng.integers(1, n_way - 1))
        xy[j + 1] = xy[j] - rng.uniform(0.5, 0.9) * (xy[j] - xy[j - 1])
        way = np.column_stack([xy, z])
        pad = np.array([*centre_xy, pad_height_m])
        above_start = np.array([*centre_xy, way[0, 2]])
        above_end = np.array([*centre_xy, way[-1, 2]])
        points = np.vstack([above_start, way, above_end])
        # Segment durations from distance at a random speed, never shorter than 2 s.
        dist = np.linalg.norm(np.diff(points, axis=0), axis=1)
        seg = np.maximum(2.0, dist / rng.uniform(0.2, 0.4, size=len(dist)))
        t_points = (
            pad_wait_s + (1.5 + 1.5 * (way[0, 2] - pad_height_m)) + np.concatenate([[0], np.cumsum(seg)])
        )
        vel = np.zeros_like(points)
        chord = (points[2:] - points[:-2]) / (t_points[2:] - t_points[:-2])[:, None]
        vel[1:-1] = chord * rng.uniform(0.6, 1.0, size=(len(chord), 1))
        stops = rng.random(len(points)) < 0.3
        stops[j + 1] = True  # the reversal's turning point (points are way-points shifted by one)
        vel[stops] = 0.0
        vel[:, 2] = 0.0  # z monotone on every piece: the band is never overshot
        vel[[0, -1]] = 0.0
        t_hover_end = t_points[-1] + 0.5
        t_down = t_hover_end + 1.5 + 1.5 * (way[-1, 2] - pad_height_m)
        t = np.concatenate([[0.0, pad_wait_s], t_points, [t_hover_end, t_down, t_down + 1.0]])
        pos = np.vstack([pad, pad, points, above_end, pad, pad])
        v = np.vstack([np.zeros((2, 3)), vel, np.zeros((3, 3))])
        flight = HermiteTrajectory(
            t_s=t, position_m=pos, velocity_mps=v, acceleration_mps2=np.zeros_like(pos)
        )
        try:
            check_inside_room(flight, testbed, margin_m=0.1, step_s=0.01)
        except InputError:
            continue
        return flight
    raise InputError(f"campaign: no flight inside the room of testbed {testbed.name!r} after 100 draws")

"""Flight simulation: trajectories, quadrotor attitude, sensor noise, streams, file readers."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from firefly_vlp.channel import received_power, rotation_matrix
from firefly_vlp.errors import InputError
from firefly_vlp.flight import (
    CRAZYFLIE_COLUMNS,
    GRAVITY_MPS2,
    Accelerometer,
    AttitudeSensor,
    Barometer,
    CrazyflieTrajectory,
    GroundContact,
    HermiteTrajectory,
    PaperRoute,
    Quadrotor,
    SensorSuite,
    StreamClock,
    Trajectory,
    WaypointTrajectory,
    attitude_for_acceleration,
    campaign_flights,
    check_inside_room,
    fly,
    gauss_markov,
    ground_contact,
    measure_acceleration,
    measure_attitude,
    measure_barometer,
    random_walk,
    read_crazyflie_csv,
    read_waypoints,
    sample_times,
    simulate_sensors,
)
from firefly_vlp.flight.trajectory import quintic_hermite_coefficients
from firefly_vlp.log import FlightLog, Stream
from firefly_vlp.testbed import Testbed

G = np.array([0.0, 0.0, GRAVITY_MPS2])

# -- shared trajectories --------------------------------------------------------------------------

WAYPOINTS = np.array(
    [
        [0.0, 1.0, 1.0, 0.2],
        [2.5, 1.0, 1.0, 0.2],  # a rest on the pad: the same position twice
        [5.0, 1.0, 1.0, 1.2],
        [7.0, 1.5, 1.2, 1.4],
        [9.0, 1.2, 1.6, 1.0],
        [11.0, 0.6, 1.2, 1.1],
        [13.0, 1.0, 1.0, 1.2],
        [14.0, 1.0, 1.0, 1.2],  # a hover
        [17.0, 1.0, 1.0, 0.2],
    ]
)


def _crazyflie_rows() -> np.ndarray:
    """Three continuous pieces (quintic Hermite, padded to degree 7) with a yaw ramp: (3, 33)."""
    t = np.array([0.0, 1.5, 2.7, 4.0])
    p = np.array([[0.0, 0.0, 0.0], [0.3, 0.2, 0.1], [0.1, 0.5, 0.2], [0.0, 0.0, 0.0]])
    v = np.array([[0.0, 0.0, 0.0], [0.1, 0.3, 0.0], [-0.3, 0.0, 0.05], [0.0, 0.0, 0.0]])
    a = np.array([[0.0, 0.0, 0.0], [-0.2, 0.1, 0.0], [0.0, -0.3, 0.0], [0.0, 0.0, 0.0]])
    coef = quintic_hermite_coefficients(t, p, v, a)  # (3, 6, 3) ascending in local time
    rows = np.zeros((3, 33))
    rows[:, 0] = np.diff(t)
    for axis in range(3):
        rows[:, 1 + 8 * axis : 1 + 8 * axis + 6] = coef[:, :, axis]
    rows[:, 25] = 0.2 * t[:-1]  # yaw = 0.2 rad/s · t, continuous across pieces
    rows[:, 26] = 0.2
    return rows


def _write_crazyflie(path: Path, rows: np.ndarray, header: str | None = ",".join(CRAZYFLIE_COLUMNS)) -> Path:
    lines = [] if header is None else [header]
    lines += [",".join(repr(float(v)) for v in row) for row in rows]
    path.write_text("\n".join(lines) + "\n")
    return path


def _crazyflie(tmp_path: Path) -> CrazyflieTrajectory:
    return read_crazyflie_csv(
        _write_crazyflie(tmp_path / "cf.csv", _crazyflie_rows()), origin_m=(1.0, 1.0, 1.0)
    )


def _trajectories(tmp_path: Path) -> dict[str, Trajectory]:
    return {
        "paper": PaperRoute(),
        "campaign": campaign_flights(3)[5],
        "waypoints": WaypointTrajectory(t_s=WAYPOINTS[:, 0], position_m=WAYPOINTS[:, 1:]),
        "crazyflie": _crazyflie(tmp_path),
    }


def _tilt_deg(attitude: np.ndarray) -> np.ndarray:
    return np.degrees(np.arccos(np.cos(attitude[:, 0]) * np.cos(attitude[:, 1])))


# -- trajectories ---------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["paper", "campaign", "waypoints", "crazyflie"])
def test_velocity_and_acceleration_are_the_derivatives_of_position(tmp_path: Path, name: str) -> None:
    traj = _trajectories(tmp_path)[name]
    t = np.linspace(traj.start_s + 0.01, traj.end_s - 0.01, 997)
    h = 1e-4
    k, plus, minus = traj.evaluate(t), traj.evaluate(t + h), traj.evaluate(t - h)
    np.testing.assert_allclose((plus.position_m - minus.position_m) / (2 * h), k.velocity_mps, atol=1e-6)
    np.testing.assert_allclose(
        (plus.velocity_mps - minus.velocity_mps) / (2 * h), k.acceleration_mps2, atol=1e-5
    )
    # Second differences of position too (looser: a jump in jerk at a knot costs O(h)).
    h2 = 1e-3
    p2, m2 = traj.evaluate(t + h2).position_m, traj.evaluate(t - h2).position_m
    np.testing.assert_allclose((p2 - 2 * k.position_m + m2) / h2**2, k.acceleration_mps2, atol=1e-3)


@pytest.mark.parametrize("name", ["paper", "campaign", "waypoints", "crazyflie"])
def test_trajectories_are_smooth_with_no_jump_in_acceleration(tmp_path: Path, name: str) -> None:
    traj = _trajectories(tmp_path)[name]
    t = np.arange(traj.start_s - 0.5, traj.end_s + 0.5, 1e-3)
    k = traj.evaluate(t)
    # A jump in acceleration would show as an unbounded jerk between 1 ms samples.
    assert np.abs(np.diff(k.acceleration_mps2, axis=0)).max() / 1e-3 < 20.0
    assert np.abs(np.diff(k.velocity_mps, axis=0)).max() / 1e-3 < 3.0
    # Outside its span the drone rests at the end points.
    before, after = traj.evaluate([traj.start_s - 1.0]), traj.evaluate([traj.end_s + 1.0])
    np.testing.assert_array_equal(before.position_m, traj.evaluate([traj.start_s]).position_m)
    np.testing.assert_array_equal(after.position_m, traj.evaluate([traj.end_s]).position_m)
    for rest in (before, after):
        assert not rest.velocity_mps.any() and not rest.acceleration_mps2.any()


def test_hermite_path_meets_its_knot_states_from_both_sides() -> None:
    rng = np.random.default_rng(5)
    t = np.cumsum(rng.uniform(0.3, 1.5, size=7))
    p, v, a = (rng.normal(size=(7, 3)) for _ in range(3))
    path = HermiteTrajectory(t_s=t, position_m=p, velocity_mps=v, acceleration_mps2=a)
    k = path.evaluate(t)
    np.testing.assert_allclose(k.position_m, p, atol=1e-12)
    np.testing.assert_allclose(k.velocity_mps, v, atol=1e-11)
    np.testing.assert_allclose(k.acceleration_mps2, a, atol=1e-10)
    # The piece before each knot ends in the same state (evaluate(t_k) takes the piece after it).
    left = path.evaluate(t[1:] - 1e-12)
    np.testing.assert_allclose(left.position_m, p[1:], atol=1e-9)
    np.testing.assert_allclose(left.velocity_mps, v[1:], atol=1e-8)
    np.testing.assert_allclose(left.acceleration_mps2, a[1:], atol=1e-7)


def test_paper_route_meets_its_set_points_and_flies_from_pad_to_pad() -> None:
    route = PaperRoute()
    t_set, p_set = route.setpoints()
    assert len(t_set) == 36
    np.testing.assert_allclose(np.diff(t_set), 0.2, atol=1e-12)
    np.testing.assert_allclose(route.evaluate(t_set).position_m, p_set, atol=1e-12)
    radius = np.linalg.norm(p_set[:, :2] - [1.0, 1.0], axis=1)
    np.testing.assert_allclose(radius, 0.5, atol=1e-12)
    angle_deg = np.degrees(np.arctan2(p_set[:, 1] - 1, p_set[:, 0] - 1)) % 360
    np.testing.assert_allclose(angle_deg, np.arange(0, 360, 10), atol=1e-9)
    assert np.all((p_set[:, 2] >= 1.05) & (p_set[:, 2] <= 1.55))
    # Between the set-points the flown loop keeps the radius and spans exactly 1.05-1.55 m.
    t_loop = np.linspace(route.loop_start_s, route.loop_start_s + route.loop_period_s, 3601)
    loop = route.evaluate(t_loop).position_m
    np.testing.assert_allclose(np.linalg.norm(loop[:, :2] - [1.0, 1.0], axis=1), 0.5, atol=1e-6)
    assert loop[:, 2].min() == pytest.approx(1.05, abs=1e-6)
    assert loop[:, 2].max() == pytest.approx(1.55, abs=1e-6)
    # Pad, wait (>= 2 s), climb to 1.3 m above the centre, ..., back down onto the pad.
    pad = np.array([1.0, 1.0, 0.2])
    t_wait = np.linspace(0.0, route.takeoff_s, 50)
    np.testing.assert_array_equal(route.evaluate(t_wait).position_m, np.tile(pad, (50, 1)))
    assert route.takeoff_s >= 2.0
    np.testing.assert_allclose(
        route.evaluate([route.takeoff_s + route.climb_s]).position_m[0], [1.0, 1.0, 1.3]
    )
    end = route.evaluate([route.touchdown_s, route.end_s])
    np.testing.assert_allclose(end.position_m, [pad, pad], atol=1e-12)
    assert not end.velocity_mps.any()
    t = np.arange(0.0, route.end_s, 0.01)
    assert route.evaluate(t).position_m[:, 2].min() >= 0.2 - 1e-12
    check_inside_room(route, Testbed.paper(), margin_m=0.2)


def test_paper_route_flies_the_analytic_loop_between_its_set_points() -> None:
    route = PaperRoute()
    t = np.linspace(route.loop_start_s, route.loop_start_s + route.loop_period_s, 1001)
    omega = 2 * np.pi / 7.2
    phi = omega * (t - route.loop_start_s)
    want_p = np.column_stack([1 + 0.5 * np.cos(phi), 1 + 0.5 * np.sin(phi), 1.3 + 0.25 * np.sin(2 * phi)])
    want_a = np.column_stack(
        [-0.5 * omega**2 * np.cos(phi), -0.5 * omega**2 * np.sin(phi), -(omega**2) * np.sin(2 * phi)]
    )
    k = route.evaluate(t)
    np.testing.assert_allclose(k.position_m, want_p, atol=1e-7)
    np.testing.assert_allclose(k.acceleration_mps2, want_a, atol=1e-4)


def test_paper_route_rejects_a_short_wait_on_the_pad() -> None:
    with pytest.raises(InputError, match="pad_wait_s must be at least 2 s"):
        PaperRoute(pad_wait_s=1.5)
    with pytest.raises(InputError, match="transfer_s must be positive"):
        PaperRoute(transfer_s=0.0)


def test_campaign_is_eight_flights_covering_0p2_to_1p8_m_with_curves_and_reversals() -> None:
    flights = campaign_flights(11)
    assert len(flights) == 8
    heights = []
    for flight in flights:
        t = np.arange(flight.start_s, flight.end_s, 0.01)
        k = flight.evaluate(t)
        heights.append(k.position_m[:, 2])
        assert np.all(k.position_m[t <= 2.0] == k.position_m[0])  # waits >= 2 s on the pad
        np.testing.assert_allclose(k.position_m[0], [1.0, 1.0, 0.2])
        np.testing.assert_allclose(k.position_m[-1], [1.0, 1.0, 0.2])
        check_inside_room(flight, Testbed.paper(), margin_m=0.1)
        vxy = k.velocity_mps[:, :2]
        moving = np.linalg.norm(vxy, axis=1) > 0.05
        heading = np.unwrap(np.arctan2(vxy[moving, 1], vxy[moving, 0]))
        # Curves: the heading turns; reversals: two moving headings at least 150° apart.
        assert np.ptp(heading) > math.radians(90)
        unit = vxy[moving] / np.linalg.norm(vxy[moving], axis=1, keepdims=True)
        assert (unit @ unit.T).min() < math.cos(math.radians(150))
    z = np.concatenate(heights)
    assert z.min() == pytest.approx(0.2) and z.max() == pytest.approx(1.8)
    covered = np.histogram(z, bins=np.arange(0.2, 1.81, 0.1))[0]
    assert np.all(covered > 0)


def test_campaign_is_deterministic_from_its_seed() -> None:
    a, b, c = campaign_flights(4), campaign_flights(4), campaign_flights(5)
    for fa, fb in zip(a, b, strict=True):
        assert fa.t_s.tobytes() == fb.t_s.tobytes() and fa.position_m.tobytes() == fb.position_m.tobytes()
    assert any(
        fa.position_m.shape != fc.position_m.shape or np.any(fa.position_m != fc.position_m)
        for fa, fc in zip(a, c, strict=True)
    )


def test_waypoint_spline_passes_its_points_from_rest_to_rest_and_holds_rests() -> None:
    traj = WaypointTrajectory(t_s=WAYPOINTS[:, 0], position_m=WAYPOINTS[:, 1:])
    k = traj.evaluate(WAYPOINTS[:, 0])
    np.testing.assert_allclose(k.position_m, WAYPOINTS[:, 1:], atol=1e-12)
    for i in (0, -1):  # clamped: zero velocity (and acceleration) at the ends
        np.testing.assert_allclose(k.velocity_mps[i], 0.0, atol=1e-12)
        np.testing.assert_allclose(k.acceleration_mps2[i], 0.0, atol=1e-12)
    for t0, t1 in ((0.0, 2.5), (13.0, 14.0)):  # rests stay exactly put
        rest = traj.evaluate(np.linspace(t0, t1, 40))
        assert np.all(rest.position_m == rest.position_m[0]) and not rest.velocity_mps.any()
    moving = traj.evaluate(np.linspace(2.5, 13.0, 2000)).position_m
    assert moving[:, 2].min() >= 0.2 - 1e-12  # no wandering below the pad
    assert ground_contact(traj).liftoff_s == pytest.approx(2.5, abs=0.02)


def test_reading_a_waypoint_file(tmp_path: Path) -> None:
    text = "# a take-off and a hop\nt_s,x_m,y_m,z_m\n0,1,1,0.2\n\n3, 1, 1, 1.0\n6,1.2,1,1.0\n"
    (tmp_path / "w.csv").write_text(text)
    traj = read_waypoints(tmp_path / "w.csv")
    np.testing.assert_array_equal(traj.t_s, [0.0, 3.0, 6.0])
    np.testing.assert_allclose(traj.evaluate([3.0]).position_m, [[1.0, 1.0, 1.0]])


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("", "no way-points"),
        ("t,x,y,z\n0,1,1,1\n1,1,1,1\n", "line 1: expected the header t_s,x_m,y_m,z_m"),
        ("t_s,x_m,y_m,z_m\n0,1,1\n", "line 2: expected 4 fields"),
        ("t_s,x_m,y_m,z_m\n0,1,1,1\n1,1,one,1\n", "line 3: y_m is not a number: 'one'"),
        ("t_s,x_m,y_m,z_m\n0,1,1,1\n1,1,nan,1\n", "line 3: y_m is not finite"),
        ("t_s,x_m,y_m,z_m\n0,1,1,1\n", "needs at least two way-points"),
        ("t_s,x_m,y_m,z_m\n0,1,1,1\n2,1,1,1.2\n2,1,1,1.3\n", "line 4: t_s must increase strictly"),
    ],
)
def test_a_malformed_waypoint_file_raises_one_clear_line(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(InputError, match=message) as info:
        read_waypoints(path)
    assert str(path) in str(info.value) and "\n" not in str(info.value)


def test_a_missing_waypoint_file_raises_input_error(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="cannot read way-points"):
        read_waypoints(tmp_path / "absent.csv")


@pytest.mark.parametrize(
    "header",
    [
        ",".join(CRAZYFLIE_COLUMNS),
        "# " + ",".join(CRAZYFLIE_COLUMNS).lower(),
        None,
        ",".join(CRAZYFLIE_COLUMNS) + ",",
    ],
)
def test_crazyflie_csv_evaluates_its_polynomials(tmp_path: Path, header: str | None) -> None:
    rows = _crazyflie_rows()
    traj = read_crazyflie_csv(
        _write_crazyflie(tmp_path / "cf.csv", rows, header), origin_m=(1.0, 1.0, 1.0), start_s=2.0
    )
    assert traj.start_s == 2.0 and traj.end_s == pytest.approx(6.0)
    breaks = 2.0 + np.concatenate([[0.0], np.cumsum(rows[:, 0])])
    t = np.linspace(2.0, 6.0, 401)
    k = traj.evaluate(t)
    piece = np.clip(np.searchsorted(breaks, t, side="right") - 1, 0, 2)
    s = t - breaks[piece]
    for axis in range(4):  # an independent oracle: numpy's own polynomial evaluation per piece
        coef = rows[piece, 1 + 8 * axis : 9 + 8 * axis]
        want = np.array([np.polynomial.polynomial.polyval(si, c) for si, c in zip(s, coef, strict=True)])
        got = k.yaw_rad if axis == 3 else k.position_m[:, axis] - 1.0
        np.testing.assert_allclose(got, want, atol=1e-12)


def test_crazyflie_csv_with_a_trailing_comma_on_every_row(tmp_path: Path) -> None:
    path = tmp_path / "cf.csv"
    rows = _crazyflie_rows()
    path.write_text(
        ",".join(CRAZYFLIE_COLUMNS) + ",\n" + "".join(",".join(map(repr, r.tolist())) + ",\n" for r in rows)
    )
    assert read_crazyflie_csv(path).end_s == pytest.approx(4.0)


def _bad_rows(change: Callable[[np.ndarray], None]) -> np.ndarray:
    rows = _crazyflie_rows()
    change(rows)
    return rows


@pytest.mark.parametrize(
    ("contents", "message"),
    [
        ("Duration,x^0,x^1\n", "line 1: expected the Crazyflie header"),
        ("Duration," + ",".join(CRAZYFLIE_COLUMNS[1:]) + "\n", "no trajectory pieces"),
        (_bad_rows(lambda r: r.__setitem__((1, 0), 0.0)), "line 3: Duration must be positive"),
        (
            _bad_rows(lambda r: r.__setitem__((1, 9), 0.5)),
            r"piece 2 does not continue piece 1: y position jumps by 0\.3",
        ),
        (_bad_rows(lambda r: r.__setitem__((2, 2), 1.0)), "piece 3 does not continue piece 2: x velocity"),
        (_bad_rows(lambda r: r.__setitem__((0, 5), np.inf)), "line 2: x\\^4 is not finite"),
    ],
)
def test_a_malformed_crazyflie_csv_raises_one_clear_line(
    tmp_path: Path, contents: str | np.ndarray, message: str
) -> None:
    path = tmp_path / "bad.csv"
    if isinstance(contents, str):
        path.write_text(contents)
    else:
        _write_crazyflie(path, contents)
    with pytest.raises(InputError, match=message) as info:
        read_crazyflie_csv(path)
    assert str(path) in str(info.value) and "\n" not in str(info.value)


def test_crazyflie_rows_with_wrong_field_count_or_text_raise(tmp_path: Path) -> None:
    path = tmp_path / "bad.csv"
    row = ",".join(["1.0"] * 32)
    path.write_text(",".join(CRAZYFLIE_COLUMNS) + "\n" + row + "\n")
    with pytest.raises(InputError, match="line 2: expected 33 fields"):
        read_crazyflie_csv(path)
    path.write_text(",".join(CRAZYFLIE_COLUMNS) + "\n1.0,abc" + ",0" * 31 + "\n")
    with pytest.raises(InputError, match="line 2: x\\^0 is not a number: 'abc'"):
        read_crazyflie_csv(path)


def test_a_trajectory_leaving_the_room_raises_naming_time_and_coordinate() -> None:
    up = WaypointTrajectory(t_s=[0.0, 2.0, 4.0], position_m=[[1, 1, 0.2], [1, 1, 2.2], [1, 1, 0.2]])
    with pytest.raises(
        InputError, match=r"at t_s 1\.\d+: z_m 2\.0\d+ is above the room's upper limit 2\.000 m"
    ):
        check_inside_room(up, Testbed.paper())
    side = WaypointTrajectory(t_s=[0.0, 3.0], position_m=[[0.5, 1, 1], [-0.2, 1, 1]])
    with pytest.raises(InputError, match=r"t_s 1\.\d+: x_m -0\.\d+ is below the room's lower limit 0\.000 m"):
        check_inside_room(side, Testbed.paper())
    with pytest.raises(InputError, match="y_m"):
        check_inside_room(
            WaypointTrajectory(t_s=[0, 1], position_m=[[1, 0.05, 1], [1, 0.05, 1.2]]),
            Testbed.paper(),
            margin_m=0.1,
        )


def test_bad_trajectory_arrays_raise_input_error() -> None:
    with pytest.raises(InputError, match="must increase strictly: row 3"):
        WaypointTrajectory(t_s=[0, 1, 1], position_m=np.zeros((3, 3)))
    with pytest.raises(InputError, match=r"shape \(3, 3\)"):
        WaypointTrajectory(t_s=[0, 1, 2], position_m=np.zeros((3, 2)))
    with pytest.raises(InputError, match="non-finite"):
        HermiteTrajectory(
            t_s=[0, 1],
            position_m=[[0, 0, np.nan], [0, 0, 0]],
            velocity_mps=np.zeros((2, 3)),
            acceleration_mps2=np.zeros((2, 3)),
        )


# -- quadrotor ------------------------------------------------------------------------------------


@pytest.mark.parametrize("a_mps2", [0.3, 1.0, 5.0, 15.0])
@pytest.mark.parametrize("direction_deg", [0.0, 90.0, 217.0])
@pytest.mark.parametrize("yaw_deg", [0.0, 35.0, -120.0])
def test_tilt_for_a_level_acceleration_is_atan_a_over_g(
    a_mps2: float, direction_deg: float, yaw_deg: float
) -> None:
    d = math.radians(direction_deg)
    acc = np.array([[a_mps2 * math.cos(d), a_mps2 * math.sin(d), 0.0]])
    att = attitude_for_acceleration(acc, math.radians(yaw_deg))
    assert _tilt_deg(att)[0] == pytest.approx(math.degrees(math.atan(a_mps2 / GRAVITY_MPS2)), abs=1e-10)
    assert att[0, 2] == pytest.approx(math.radians(yaw_deg))


def test_level_acceleration_along_x_pitches_and_along_y_rolls() -> None:
    att = attitude_for_acceleration([[2.0, 0.0, 0.0], [0.0, 2.0, 0.0]])
    tilt = math.atan(2.0 / GRAVITY_MPS2)
    np.testing.assert_allclose(att, [[0.0, tilt, 0.0], [-tilt, 0.0, 0.0]], atol=1e-15)


def test_thrust_axis_is_parallel_to_a_plus_g_checked_with_scipy_rotation() -> None:
    rng = np.random.default_rng(7)
    acc = rng.normal(0.0, 3.0, size=(500, 3))
    yaw = rng.uniform(-math.pi, math.pi, size=500)
    att = attitude_for_acceleration(acc, yaw)
    want = (acc + G) / np.linalg.norm(acc + G, axis=1, keepdims=True)
    np.testing.assert_allclose(rotation_matrix(att)[..., :, 2], want, atol=1e-12)
    # Independently: scipy's intrinsic Z-Y-X rotation (yaw, pitch, roll), body to world.
    scipy_r = Rotation.from_euler("ZYX", att[:, ::-1])
    np.testing.assert_allclose(scipy_r.as_matrix()[:, :, 2], want, atol=1e-12)
    np.testing.assert_allclose(scipy_r.apply([0.0, 0.0, 1.0]), want, atol=1e-12)
    heading = scipy_r.apply([1.0, 0.0, 0.0])  # the body x axis points along the yaw
    np.testing.assert_allclose(np.arctan2(heading[:, 1], heading[:, 0]), yaw, atol=1e-12)


def test_ideal_quadrotor_follows_the_trajectory_attitude_exactly() -> None:
    route = PaperRoute()
    motion = fly(route, Quadrotor.ideal(), np.random.default_rng(0))
    t = np.linspace(0.0, route.end_s, 2001)
    k = route.evaluate(t)
    position, attitude = motion.pose(t)
    np.testing.assert_array_equal(position, k.position_m)
    np.testing.assert_allclose(attitude, attitude_for_acceleration(k.acceleration_mps2), atol=1e-15)
    axis = rotation_matrix(attitude)[..., :, 2]
    f = k.acceleration_mps2 + G
    np.testing.assert_allclose(np.cross(axis, f), 0.0, atol=1e-12)


def test_paper_route_tilts_by_several_degrees_as_the_real_flights() -> None:
    route = PaperRoute()
    t = np.arange(0.0, route.end_s, 0.05)
    nominal = _tilt_deg(attitude_for_acceleration(route.evaluate(t).acceleration_mps2)).max()
    assert 2.0 < nominal < 6.0
    maxima = []
    for seed in range(6):
        motion = fly(route, Quadrotor(), np.random.default_rng(seed))
        maxima.append(_tilt_deg(motion.attitude_rad(t)).max())
    assert 4.0 < np.median(maxima) < 8.0 and max(maxima) < 10.0


def test_disturbances_have_their_parameters_and_only_act_in_the_air() -> None:
    quad = Quadrotor(gust_std_mps2=0.2, gust_components=12, oscillation_amplitude_rad=math.radians(0.5))
    motion = fly(PaperRoute(), quad, np.random.default_rng(3))
    t = np.arange(0.0, 4000.0, 0.05)
    gust = motion.disturbances.gust_mps2(t)
    np.testing.assert_allclose(gust[:, :2].std(axis=0), 0.2, rtol=0.05)
    assert not gust[:, 2].any()
    wobble = motion.disturbances.oscillation_rad(np.arange(0.0, 1.0, 1e-4))
    assert np.abs(wobble[:, :2]).max() == pytest.approx(math.radians(0.5), rel=1e-3)
    # On the pad before lift-off the drone sits level; in the air it is disturbed.
    t_pad = np.linspace(0.0, motion.ground.liftoff_s, 200)
    np.testing.assert_array_equal(motion.attitude_rad(t_pad), 0.0)
    t_air = np.linspace(10.0, 14.0, 200)
    assert not np.allclose(
        motion.attitude_rad(t_air),
        fly(PaperRoute(), Quadrotor.ideal(), np.random.default_rng(3)).attitude_rad(t_air),
    )


def test_ground_contact_and_motor_level_follow_the_route() -> None:
    route = PaperRoute()
    motion = fly(route, Quadrotor.ideal(), np.random.default_rng(0))
    assert motion.ground.liftoff_s == pytest.approx(route.takeoff_s, abs=0.02)
    assert motion.ground.touchdown_s == pytest.approx(route.touchdown_s, abs=0.02)
    assert motion.ground.pad_height_m == pytest.approx(0.2)
    quiet = np.linspace(0.0, motion.ground.liftoff_s - motion.quadrotor.spin_up_lead_s, 100)
    assert not motion.motor_level(quiet).any()
    hover = np.linspace(route.takeoff_s + route.climb_s, route.takeoff_s + route.climb_s + route.hover_s, 50)
    np.testing.assert_allclose(motion.motor_level(hover), 1.0, atol=1e-9)
    assert not motion.motor_level([route.end_s]).any()
    airborne = fly(route, Quadrotor.ideal(), np.random.default_rng(0), ground=GroundContact.airborne())
    np.testing.assert_allclose(airborne.motor_level([0.0]), 1.0)
    assert np.all(np.isinf(airborne.height_above_pad_m([0.0, 5.0])))


# -- sensors --------------------------------------------------------------------------------------


def test_noiseless_sensors_reproduce_the_truth_exactly() -> None:
    route = PaperRoute()
    sim = simulate_sensors(route, Quadrotor(), SensorSuite.noiseless(), rng=np.random.default_rng(2))
    motion = sim.motion
    np.testing.assert_array_equal(
        sim.acceleration.values, motion.kinematics(sim.acceleration.t_s).acceleration_mps2
    )
    position, attitude = sim.pose(sim.attitude.t_s)
    np.testing.assert_array_equal(sim.attitude.values, attitude)
    np.testing.assert_array_equal(sim.truth.values, position)
    np.testing.assert_array_equal(sim.truth.t_s, sim.attitude.t_s)
    np.testing.assert_array_equal(
        sim.barometer.values[:, 0], motion.kinematics(sim.barometer.t_s).position_m[:, 2]
    )
    np.testing.assert_array_equal(sim.truth.values, route.evaluate(sim.truth.t_s).position_m)


def test_streams_are_stamped_on_the_ms_clock_at_the_real_rates() -> None:
    sim = simulate_sensors(PaperRoute(), Quadrotor(), SensorSuite(), rng=np.random.default_rng(2))
    for stream, period in (
        (sim.acceleration, 0.02),
        (sim.attitude, 0.05),
        (sim.barometer, 0.05),
        (sim.truth, 0.05),
    ):
        np.testing.assert_array_equal(np.rint(stream.t_s * 1000) / 1000, stream.t_s)  # integer ms / 1000
        np.testing.assert_allclose(np.diff(stream.t_s), period, atol=1e-12)
        assert stream.t_s[0] >= 0.0 and stream.t_s[-1] <= PaperRoute().end_s


def test_clock_jitter_and_drops_match_their_parameters_and_keep_time_increasing() -> None:
    rng = np.random.default_rng(4)
    clock = StreamClock(rate_hz=50.0, jitter_std_s=0.002)
    t = sample_times(clock, 0.0, 2000.0, rng)
    residual = t - np.rint(t / 0.02) * 0.02
    assert residual.std() == pytest.approx(np.sqrt(0.002**2 + 1e-6 / 12), rel=0.03)  # jitter + ms rounding
    dropped = sample_times(StreamClock(rate_hz=20.0, drop_probability=0.1), 0.0, 2000.0, rng)
    assert len(dropped) / 40001 == pytest.approx(0.9, abs=0.01)
    wild = sample_times(StreamClock(rate_hz=1000.0, jitter_std_s=0.01), 0.0, 5.0, rng)
    assert np.all(np.diff(wild) > 0) and wild.min() >= 0.0 and wild.max() <= 5.0


def test_accelerometer_noise_matches_its_parameters() -> None:
    n, rate = 200_000, 50.0
    truth = np.zeros((n, 3))
    white = Accelerometer(
        noise_density_mps2_per_rthz=2e-3, vibration_std_mps2=(0.0, 0.0, 0.0), bias_std_mps2=0.0
    )
    out = measure_acceleration(white, truth, np.zeros(n), rate, np.random.default_rng(0))
    np.testing.assert_allclose(out.std(axis=0), 2e-3 * math.sqrt(rate), rtol=0.01)
    vib = replace(white, vibration_std_mps2=(0.1, 0.1, 0.3))
    out = measure_acceleration(vib, truth, np.full(n, 0.5), rate, np.random.default_rng(0))
    np.testing.assert_allclose(
        out.std(axis=0), np.hypot(2e-3 * math.sqrt(rate), [0.05, 0.05, 0.15]), rtol=0.01
    )
    assert measure_acceleration(vib, truth[:10], np.zeros(10), rate, np.random.default_rng(0)).std() < 0.05
    biased = Accelerometer(
        noise_density_mps2_per_rthz=0.0,
        vibration_std_mps2=(0.0, 0.0, 0.0),
        bias_mps2=(0.1, -0.2, 0.3),
        bias_std_mps2=0.05,
    )
    rng = np.random.default_rng(1)
    draws = np.array([measure_acceleration(biased, truth[:20], np.ones(20), rate, rng) for _ in range(3000)])
    assert np.all(draws == draws[:, :1])  # the bias is constant within a flight
    np.testing.assert_allclose(draws[:, 0].mean(axis=0), [0.1, -0.2, 0.3], atol=0.005)
    np.testing.assert_allclose(draws[:, 0].std(axis=0), 0.05, rtol=0.05)


def test_attitude_noise_matches_its_parameters() -> None:
    sensor = AttitudeSensor(noise_std_rad=0.001, yaw_noise_std_rad=0.004, offset_std_rad=0.0)
    out = measure_attitude(sensor, np.zeros((100_000, 3)), np.random.default_rng(0))
    np.testing.assert_allclose(out.std(axis=0), [0.001, 0.001, 0.004], rtol=0.01)
    offset = AttitudeSensor(noise_std_rad=0.0, yaw_noise_std_rad=0.0, offset_std_rad=0.01)
    rng = np.random.default_rng(1)
    draws = np.array([measure_attitude(offset, np.zeros((5, 3)), rng)[0] for _ in range(3000)])
    np.testing.assert_allclose(draws[:, :2].std(axis=0), 0.01, rtol=0.05)
    assert not draws[:, 2].any()


def _baro(**changes: float) -> Barometer:
    off = Barometer(
        noise_std_m=0.0, wander_std_m=0.0, drift_m_per_rts=0.0, propwash_dip_m=0.0, altitude_offset_m=0.0
    )
    return replace(off, **changes)


def test_barometer_white_noise_and_wander_match_their_parameters() -> None:
    t = np.arange(0.0, 5000.0, 0.05)
    zeros = np.zeros(len(t))
    white = measure_barometer(_baro(noise_std_m=0.07), t, zeros, zeros, zeros, np.random.default_rng(0))
    assert white.std() == pytest.approx(0.07, rel=0.01)
    x = gauss_markov(t, 0.08, 1.5, np.random.default_rng(1))
    assert x.std() == pytest.approx(0.08, rel=0.05)
    lag1 = np.corrcoef(x[:-1], x[1:])[0, 1]
    assert lag1 == pytest.approx(math.exp(-0.05 / 1.5), abs=0.005)


def test_barometer_drift_is_a_random_walk_whose_variance_grows_linearly() -> None:
    t = np.arange(0.0, 20.0 + 1e-9, 0.05)
    rng = np.random.default_rng(2)
    walks = np.array([random_walk(t, 0.03, rng) for _ in range(4000)])
    assert not walks[:, 0].any()
    for t_check in (2.0, 5.0, 10.0, 20.0):
        i = round(t_check / 0.05)
        assert walks[:, i].var() == pytest.approx(0.03**2 * t_check, rel=0.08)
    # The same through the barometer kernel, with uneven (jittered) stamps.
    t_jit = sample_times(StreamClock(rate_hz=20.0, jitter_std_s=0.005), 0.0, 10.0, np.random.default_rng(3))
    zeros = np.zeros(len(t_jit))
    rng = np.random.default_rng(4)
    ends = np.array(
        [
            measure_barometer(_baro(drift_m_per_rts=0.03), t_jit, zeros, zeros, zeros, rng)[-1]
            for _ in range(4000)
        ]
    )
    assert ends.var() == pytest.approx(0.03**2 * (t_jit[-1] - t_jit[0]), rel=0.08)


def test_barometer_propwash_dips_with_thrust_near_the_pad_only() -> None:
    baro = _baro(propwash_dip_m=2.0, propwash_height_m=0.01)
    t = np.arange(5) * 0.05
    height = np.array([0.0, 0.0, 0.01, 0.05, 1.0])
    motors = np.array([0.0, 1.0, 1.0, 1.0, 1.0])
    out = measure_barometer(baro, t, np.full(5, 0.2) + height, motors, height, np.random.default_rng(0))
    np.testing.assert_allclose(
        out - 0.2 - height, [0.0, -2.0, -2.0 / math.e, -2.0 * math.exp(-5.0), 0.0], atol=1e-12
    )
    sim = simulate_sensors(PaperRoute(), Quadrotor(), SensorSuite(), rng=np.random.default_rng(8))
    b, tb = sim.barometer.values[:, 0], sim.barometer.t_s
    quiet = b[tb < 1.5].mean()
    spin_up = (tb > 2.2) & (tb < 2.9)
    assert quiet - b[spin_up].min() > 1.2  # the take-off dip of the real logs


def test_barometer_steps_jump_the_zero_and_stay_and_draw_nothing() -> None:
    """Each step adds its size from its time on (a sample at the step's time included); the
    noise draws are those of the barometer without steps."""
    t = np.arange(0.0, 3.0, 0.5)
    zeros = np.zeros(len(t))
    baro = _baro(noise_std_m=0.05, steps=((1.0, 0.6), (2.0, -1.0)))
    out = measure_barometer(baro, t, zeros, zeros, zeros, np.random.default_rng(5))
    plain = measure_barometer(replace(baro, steps=()), t, zeros, zeros, zeros, np.random.default_rng(5))
    np.testing.assert_allclose(out - plain, [0.0, 0.0, 0.6, 0.6, -0.4, -0.4], atol=1e-12)
    with pytest.raises(InputError, match="steps"):
        Barometer(steps=((1.0, math.nan),))


def test_switching_one_source_off_leaves_the_others_draws_unchanged() -> None:
    base = SensorSuite()
    quieter = replace(base, barometer=replace(base.barometer, drift_m_per_rts=0.0, propwash_dip_m=0.0))
    a = simulate_sensors(PaperRoute(), Quadrotor(), base, rng=np.random.default_rng(9))
    b = simulate_sensors(PaperRoute(), Quadrotor(), quieter, rng=np.random.default_rng(9))
    assert a.acceleration.values.tobytes() == b.acceleration.values.tobytes()
    assert a.attitude.values.tobytes() == b.attitude.values.tobytes()
    assert a.barometer.values.tobytes() != b.barometer.values.tobytes()
    t = np.linspace(0, 20, 11)
    gusty = fly(PaperRoute(), Quadrotor(oscillation_amplitude_rad=0.0), np.random.default_rng(1))
    both = fly(PaperRoute(), Quadrotor(), np.random.default_rng(1))
    np.testing.assert_array_equal(gusty.disturbances.gust_mps2(t), both.disturbances.gust_mps2(t))


def _all_bytes(seed: int) -> bytes:
    sim = simulate_sensors(
        PaperRoute(), Quadrotor(), SensorSuite.firefly_logs(), rng=np.random.default_rng(seed)
    )
    parts = [s.t_s.tobytes() + s.values.tobytes() for s in sim.streams.values()]
    position, attitude = sim.pose(np.arange(0.0, 3.0, 1e-3))
    return b"".join([*parts, position.tobytes(), attitude.tobytes()])


def test_same_seed_gives_identical_bytes_and_different_seeds_differ() -> None:
    assert _all_bytes(21) == _all_bytes(21)
    assert _all_bytes(21) != _all_bytes(22)


@pytest.mark.parametrize("suite", [SensorSuite(), SensorSuite.firefly_logs(), SensorSuite.noiseless()])
def test_streams_make_a_valid_flight_log_with_power_from_the_true_pose(suite: SensorSuite) -> None:
    testbed = Testbed.paper()
    sim = simulate_sensors(PaperRoute(), Quadrotor(), suite, rng=np.random.default_rng(6))
    t_power = np.arange(0.013, PaperRoute().end_s, 0.1)
    power = received_power(testbed, *sim.pose(t_power))
    log = FlightLog(
        name="sim", testbed=testbed, power=Stream(t_power, power), takeoff_height_m=0.2, **sim.streams
    )
    for stream in log.streams.values():
        assert np.all(np.diff(stream.t_s) > 0)
    assert len(log.acceleration) > 2 * len(log.barometer)


def test_duration_beyond_the_trajectory_rests_on_the_pad_and_bad_durations_raise() -> None:
    route = PaperRoute()
    sim = simulate_sensors(
        route, Quadrotor(), SensorSuite.noiseless(), rng=np.random.default_rng(0), duration_s=30.0
    )
    assert sim.truth.t_s[-1] > route.end_s + 4.0
    assert np.all(sim.truth.values[sim.truth.t_s > route.end_s] == [1.0, 1.0, 0.2])
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(InputError, match="duration_s must be positive"):
            simulate_sensors(route, Quadrotor(), SensorSuite(), rng=np.random.default_rng(0), duration_s=bad)
    with pytest.raises(InputError, match="at least two samples"):
        simulate_sensors(route, Quadrotor(), SensorSuite(), rng=np.random.default_rng(0), duration_s=0.03)


@pytest.mark.parametrize(
    ("build", "message"),
    [
        (lambda: Barometer(noise_std_m=-0.1), "barometer noise_std_m must be finite and >= 0"),
        (lambda: Accelerometer(vibration_std_mps2=(0.1, -0.1, 0.1)), "vibration_std_mps2"),
        (lambda: StreamClock(rate_hz=2000.0), "rate_hz must be in"),
        (lambda: StreamClock(rate_hz=20.0, drop_probability=1.0), "drop_probability"),
        (lambda: Quadrotor(gust_band_hz=(1.0, 0.5)), "gust_band_hz"),
        (lambda: GroundContact(liftoff_s=5.0, touchdown_s=1.0, pad_height_m=0.2), "before liftoff_s"),
    ],
)
def test_bad_parameters_raise_input_error(build: Callable[[], object], message: str) -> None:
    with pytest.raises(InputError, match=message):
        build()


def test_the_user_guide_quick_start_runs() -> None:
    import firefly_vlp.flight as flight

    doc = flight.__doc__ or ""
    block = doc.split("Quick start::\n", 1)[1].split("\n\n", 2)
    code = "\n".join(line[4:] for line in (block[0] + "\n\n" + block[1]).splitlines())
    namespace: dict[str, object] = {}
    exec(compile(code, "flight quick start", "exec"), namespace)
    position_m = namespace["position_m"]
    assert isinstance(position_m, np.ndarray) and position_m.shape == (24900, 3)

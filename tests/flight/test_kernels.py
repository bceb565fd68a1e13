"""The flight's compiled kernels give the bits of the numpy and scipy arithmetic they replaced."""

from __future__ import annotations

import numpy as np

from firefly_vlp.flight import Quadrotor, attitude_for_thrust, draw_disturbances
from firefly_vlp.flight.trajectory import evaluate_held, piecewise_polynomial


def test_the_trajectory_polynomials_are_scipys_to_the_bit_and_held_outside() -> None:
    rng = np.random.default_rng(0)
    breaks = np.cumsum(rng.uniform(0.2, 3.0, 9))
    pp = piecewise_polynomial(breaks, rng.normal(size=(8, 6, 4)))  # quintic pieces, x y z yaw
    # Inside, on every break, at both ends and outside the span.
    t = np.concatenate([rng.uniform(breaks[0], breaks[-1], 500), breaks, [breaks[0] - 1, breaks[-1] + 2]])
    value, rate, curvature, shape = evaluate_held(pp, t)
    clipped = np.clip(t, breaks[0], breaks[-1])
    inside = ((t >= breaks[0]) & (t <= breaks[-1]))[:, None]
    assert shape == t.shape
    assert value.tobytes() == pp(clipped).tobytes()
    assert rate.tobytes() == np.where(inside, pp(clipped, 1), 0.0).tobytes()
    assert curvature.tobytes() == np.where(inside, pp(clipped, 2), 0.0).tobytes()
    assert np.all(rate[-2:] == 0) and np.all(curvature[-2:] == 0)
    # Another order: a cubic's pieces.
    cubic = piecewise_polynomial(breaks, rng.normal(size=(8, 4, 3)))
    assert evaluate_held(cubic, t)[1].tobytes() == np.where(inside, cubic(clipped, 1), 0.0).tobytes()


def test_gusts_oscillation_and_attitude_are_the_numpy_formulas_to_the_bit() -> None:
    d = draw_disturbances(Quadrotor(), np.random.default_rng(3))
    t = np.sort(np.random.default_rng(4).uniform(0.0, 3600.0, 2000))
    arg = 2 * np.pi * d.gust_frequency_hz * t[:, None, None] + d.gust_phase_rad
    gust = d.gust_amplitude_mps2 * np.sin(arg).sum(axis=1)  # eq. 3 as numpy summed it
    assert d.gust_mps2(t).tobytes() == np.column_stack([gust, np.zeros(len(t))]).tobytes()
    arg = 2 * np.pi * d.oscillation_frequency_hz * t[:, None] + d.oscillation_phase_rad
    wobble = d.oscillation_amplitude_rad * np.sin(arg)
    assert d.oscillation_rad(t).tobytes() == np.column_stack([wobble, np.zeros(len(t))]).tobytes()
    f = np.random.default_rng(5).normal([0.0, 0.0, 9.8], 2.0, size=(2000, 3))
    psi = np.random.default_rng(6).uniform(-np.pi, np.pi, 2000)
    c, s = np.cos(psi), np.sin(psi)
    fx, fy = c * f[:, 0] + s * f[:, 1], -s * f[:, 0] + c * f[:, 1]
    expected = np.stack([np.arctan2(-fy, np.hypot(fx, f[:, 2])), np.arctan2(fx, f[:, 2]), psi], axis=-1)
    assert attitude_for_thrust(f, psi).tobytes() == expected.tobytes()
    assert attitude_for_thrust(f[0], psi[0]).shape == (3,)


def test_a_pose_at_the_receivers_windows_steps_its_sines_and_stays_the_direct_one() -> None:
    """At the ADC's windows the disturbances' sines are carried along each window by angle
    addition: within rounding of the direct pose, the same for any split into whole windows, and
    direct (to the bit) wherever the times are not on the windows' grid."""
    from firefly_vlp.flight import PaperRoute, fly
    from firefly_vlp.receiver.adc import SamplingSchedule, sample_times_s

    motion = fly(PaperRoute(), Quadrotor(), np.random.default_rng(2))
    sampling = SamplingSchedule.firmware()
    windows = (sampling.samples_per_window, sampling.sample_rate_hz)
    t = sample_times_s(sampling, 20.0)
    position, direct = motion.pose(t)
    stepped_position, stepped = motion.pose(t, windows=windows)
    assert stepped_position.tobytes() == position.tobytes()
    assert np.abs(stepped - direct).max() < 1e-14 and not np.array_equal(stepped, direct)
    split = np.concatenate(
        [motion.pose(part, windows=windows)[1] for part in np.split(t, [64 * 7, 64 * 100])]
    )
    assert split.tobytes() == stepped.tobytes()
    # Off the grid (a shifted sample, a part-window, sensor stamps): the direct sines.
    t_off = t[: 64 * 3].copy()
    t_off[64 + 5] += 1e-7
    off = motion.pose(t_off, windows=windows)[1]
    assert off[64:128].tobytes() == motion.pose(t_off[64:128])[1].tobytes()
    assert off[:64].tobytes() == stepped[:64].tobytes()
    assert motion.pose(t[:100], windows=windows)[1][64:].tobytes() == direct[64:100].tobytes()


def test_the_smoothstep_and_the_fades_are_the_numpy_formula_to_the_bit() -> None:
    from firefly_vlp.flight.trajectory import smoothstep

    u = np.concatenate([np.random.default_rng(7).uniform(-0.5, 1.5, 3000), [-1e300, -0.0, 0.0, 1.0, 2.0]])
    x = np.clip(u, 0.0, 1.0)
    assert smoothstep(u).tobytes() == (x**3 * (10.0 - 15.0 * x + 6.0 * x**2)).tobytes()
    assert smoothstep(u.reshape(-1, 1)).shape == (u.size, 1)


def test_grid_times_are_numpys_linspace_to_the_bit_a_part_at_a_time() -> None:
    """The lift-off search and the room check take their time grid a chunk at a time: each part
    is that part of np.linspace's grid, to the bit (its lift-off time is one of them)."""
    from firefly_vlp.flight.trajectory import grid_times

    rng = np.random.default_rng(3)
    for start, end, n in [(0.0, 29.539, 29540), (-3.5, -3.5, 7), (1e-3, 3600.0, 12345), (2.0, 2.5, 2)]:
        whole = np.linspace(start, end, n)
        assert grid_times(start, end, n, 0, n).tobytes() == whole.tobytes()
        for lo in [0, n - 1, *rng.integers(0, n, 5)]:
            hi = int(rng.integers(lo, n + 1))
            assert grid_times(start, end, n, int(lo), hi).tobytes() == whole[lo:hi].tobytes()

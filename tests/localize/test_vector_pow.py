"""PSO's vectorised power (:mod:`firefly_vlp.localize.compiled.vector_pow`) against libm's, the
oracle: its stated error bound over the whole double range and at the swarm's own cos ψ, the
exact cases, the subnormals and the overflow, and the loop actually vectorised."""

from __future__ import annotations

import math

import numpy as np
import pytest

from firefly_vlp.localize.compiled.vector_pow import exp_clamped, log_positive, pow_rows


def _ulps(value: np.ndarray, exact: np.ndarray) -> np.ndarray:
    return np.abs(value - exact) / np.spacing(np.abs(exact))


def _pow(x: np.ndarray, y: float) -> np.ndarray:
    out = np.empty_like(x)
    pow_rows(np.ascontiguousarray(x), float(y), out)
    return out


@pytest.mark.parametrize("order", [1.0, 6.5, 14.0, 22.0])
def test_the_lambertian_pattern_at_the_swarms_angles_is_within_its_bound(order: float) -> None:
    cos = np.random.default_rng(0).uniform(np.cos(np.radians(80)), 1.0, 200_000)  # the FOV's cut
    exact = cos**order
    err = _ulps(_pow(cos, order), exact)
    bound = 2 * np.abs(order * np.log(cos)) + 2
    assert np.all(err <= bound)
    assert err.mean() < 0.25 * bound.mean()  # measured 3.3 ulp at m = 14 (bound 19.7 on average)
    assert np.mean(err == 0) > 0.1  # and often libm's own bits (measured 15-93 %)


def test_log_and_exp_are_within_one_ulp_across_the_doubles() -> None:
    rng = np.random.default_rng(1)
    x = np.exp(rng.uniform(-744.0, 709.0, 5000)) * rng.uniform(0.5, 2.0, 5000)
    x = x[np.isfinite(x) & (x > 0)]
    logs = np.array([log_positive(v) for v in x])
    assert np.all(_ulps(logs, np.log(x)) <= 1)
    t = rng.uniform(-708.0, 709.0, 5000)
    assert np.all(_ulps(np.array([exp_clamped(v) for v in t]), np.exp(t)) <= 1)
    # Subnormal results round once: within one of their (fixed) spacing.
    t = rng.uniform(-745.0, -708.5, 1000)
    assert np.all(np.abs(np.array([exp_clamped(v) for v in t]) - np.exp(t)) <= 5e-324)


def test_general_powers_are_within_the_bound_and_the_edges_are_libms() -> None:
    rng = np.random.default_rng(2)
    x, y = np.exp(rng.uniform(-30, 30, 20_000)), rng.uniform(-20, 20, 20_000)
    ours = np.array([_pow(np.array([a]), b)[0] for a, b in zip(x[:2000], y[:2000], strict=True)])
    exact = x[:2000] ** y[:2000]
    assert np.all(_ulps(ours, exact) <= 2 * np.abs(y[:2000] * np.log(x[:2000])) + 2)
    edges = np.array([5e-324, 1e-310, 2.2250738585072014e-308, 0.5, 1.0, 2.0, 1.7976931348623157e308])
    for value in edges:
        assert log_positive(value) == math.log(value)
    assert _pow(np.array([1.0]), 14.0)[0] == 1.0  # cos ψ = 1: exactly 1
    assert _pow(np.array([0.3]), 0.0)[0] == 1.0
    assert _pow(np.array([2.0]), 10.0)[0] == 1024.0
    assert _pow(np.array([1e-300]), 5.0)[0] == 0.0  # underflow
    assert _pow(np.array([1e300]), 5.0)[0] == math.inf  # overflow
    assert math.isnan(exp_clamped(math.nan))


def test_the_loop_is_vectorised() -> None:
    """The reason this exists: a loop of it runs two or four doubles at a time (SSE2's xmm or
    AVX2's ymm registers) and calls no libm function.  Compiled afresh with the kernels' own
    settings (a kernel loaded from numba's on-disk cache keeps no IR to read)."""
    import numba

    twin = numba.njit(nogil=True, error_model="numpy")(pow_rows.py_func)
    twin(np.ones(8), 2.0, np.empty(8))
    llvm = twin.inspect_llvm(twin.signatures[0])
    assert "<2 x double>" in llvm or "<4 x double>" in llvm
    assert "@pow" not in llvm and "llvm.pow" not in llvm and "@log" not in llvm

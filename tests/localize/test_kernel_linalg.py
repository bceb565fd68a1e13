"""The kernels' linear solve (compiled/linalg.solve): numpy's np.linalg.solve, with its errors."""

from __future__ import annotations

import numpy as np
import pytest

from firefly_vlp.localize.compiled.linalg import solve


def test_the_solve_is_numpys_on_innovation_covariances() -> None:
    rng = np.random.default_rng(3)
    for k in (1, 3, 6):
        h = rng.normal(size=(k, 9)) * 10.0 ** rng.uniform(-4, 4, size=(k, 1))
        c = rng.normal(size=(9, 9))
        cov = c @ c.T
        s = h @ cov @ h.T + np.diag(rng.uniform(1e-6, 1.0, k))
        b = h @ cov
        x = solve(s, b)
        assert x.shape == (k, 9) and x.flags.f_contiguous  # LAPACK's order, as numba's solve
        np.testing.assert_allclose(x, np.linalg.solve(s, b), rtol=1e-9, atol=0)
        np.testing.assert_allclose(s @ x, b, rtol=1e-9, atol=1e-9 * np.abs(b).max())


@pytest.mark.parametrize(
    ("a", "message"),
    [
        (np.array([[1.0, 2.0], [2.0, 4.0]]), "singular"),
        (np.array([[np.nan, 0.0], [0.0, 1.0]]), "infs or NaNs"),
        (np.array([[np.inf, 0.0], [0.0, 1.0]]), "infs or NaNs"),
    ],
)
def test_a_singular_or_non_finite_system_raises_numpys_error(a: np.ndarray, message: str) -> None:
    with pytest.raises(np.linalg.LinAlgError, match=message):
        solve(a, np.ones((2, 3)))

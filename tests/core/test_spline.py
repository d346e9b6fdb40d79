"""qcfmu.core.spline.not_a_knot (numpy only, inside the road FMU) is scipy's not-a-knot spline."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from qcfmu.core.spline import not_a_knot


@pytest.mark.parametrize("n", [2, 3, 4, 5, 7, 50, 2000])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_coefficients_equal_scipys_to_rounding(n, seed):
    rng = np.random.default_rng(seed)
    x = np.cumsum(rng.uniform(0.01, 1.0, n)) + rng.uniform(-100, 100)
    y = rng.normal(0.0, 0.05, n)
    ours = not_a_knot(x, y)
    theirs = CubicSpline(x, y, bc_type="not-a-knot").c
    assert ours.shape == theirs.shape == (4, n - 1)
    scale = np.max(np.abs(theirs), axis=1, keepdims=True) + 1e-300
    assert np.max(np.abs(ours - theirs) / scale) < 1e-12


def test_it_interpolates_with_continuous_slope_and_curvature():
    x = np.array([0.0, 0.3, 1.0, 1.1, 2.5, 3.0])
    y = np.array([0.0, 0.02, -0.01, 0.0, 0.03, 0.01])
    c = not_a_knot(x, y)
    h = np.diff(x)
    end = c[0] * h**3 + c[1] * h**2 + c[2] * h + c[3]  # each piece at its right end
    slope = 3 * c[0] * h**2 + 2 * c[1] * h + c[2]
    curve = 6 * c[0] * h + 2 * c[1]
    assert np.allclose(end, y[1:], atol=1e-15)
    assert np.allclose(slope[:-1], c[2, 1:], atol=1e-13)
    assert np.allclose(curve[:-1], 2 * c[1, 1:], atol=1e-12)
    # not a knot: the third derivative is continuous at x_1 and x_{n-2}
    assert c[0, 0] == pytest.approx(c[0, 1], rel=1e-12)
    assert c[0, -1] == pytest.approx(c[0, -2], rel=1e-12)

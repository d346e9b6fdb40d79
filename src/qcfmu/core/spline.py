"""The not-a-knot cubic spline through samples, with numpy only (bundled into the road FMUs).

Definition (scipy.interpolate.CubicSpline with ``bc_type="not-a-knot"``, which this
reproduces to rounding; tests/core/test_spline.py checks it): the piecewise cubic
through (x_i, y_i), i = 0 .. n-1, with continuous first and second derivatives at every
knot and a continuous third derivative at x_1 and x_{n-2} (the first and last interior
knots are "not knots": the first two and the last two pieces are one cubic each).
Two samples give the straight line, three the parabola through them.

On [x_i, x_{i+1}), with s = x - x_i::

    y(x) = c[0, i] s**3 + c[1, i] s**2 + c[2, i] s + c[3, i]

(scipy's ``CubicSpline.c`` layout).  The slopes k_i = y'(x_i) solve a tridiagonal
system (the not-a-knot rows included), by the Thomas algorithm.
"""

from __future__ import annotations

import numpy as np


def not_a_knot(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The (4, n-1) coefficients of the not-a-knot cubic spline through (x, y).

    ``x`` strictly increasing, n >= 2; the caller checks both.
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    n = x.size
    dx = np.diff(x)
    slope = np.diff(y) / dx
    if n == 2:
        k = np.array([slope[0], slope[0]])
    elif n == 3:
        # one parabola through the three points: its slopes at the knots
        a = (slope[1] - slope[0]) / (x[2] - x[0])  # y'' / 2
        k = np.array([slope[0] - a * dx[0], slope[0] + a * dx[0], slope[1] + a * dx[1]])
    else:
        k = _slopes(dx, slope)
    t = (k[:-1] + k[1:] - 2.0 * slope) / dx
    c = np.empty((4, n - 1))
    c[0] = t / dx
    c[1] = (slope - k[:-1]) / dx - t
    c[2] = k[:-1]
    c[3] = y[:-1]
    return c


def _slopes(dx: np.ndarray, slope: np.ndarray) -> np.ndarray:
    """The knot slopes of the not-a-knot spline (n >= 4): a tridiagonal solve."""
    n = dx.size + 1
    lower = np.zeros(n)  # lower[i]: coefficient of k[i-1] in row i
    diag = np.zeros(n)
    upper = np.zeros(n)  # upper[i]: coefficient of k[i+1] in row i
    rhs = np.zeros(n)
    # interior rows: dx[i] k[i-1] + 2 (dx[i-1] + dx[i]) k[i] + dx[i-1] k[i+1] = ...
    lower[1:-1] = dx[1:]
    diag[1:-1] = 2.0 * (dx[:-1] + dx[1:])
    upper[1:-1] = dx[:-1]
    rhs[1:-1] = 3.0 * (dx[1:] * slope[:-1] + dx[:-1] * slope[1:])
    # not-a-knot at x_1 and x_{n-2}
    d0 = dx[0] + dx[1]
    diag[0], upper[0] = dx[1], d0
    rhs[0] = ((dx[0] + 2.0 * d0) * dx[1] * slope[0] + dx[0] ** 2 * slope[1]) / d0
    d1 = dx[-1] + dx[-2]
    diag[-1], lower[-1] = dx[-2], d1
    rhs[-1] = (dx[-1] ** 2 * slope[-2] + (2.0 * d1 + dx[-1]) * dx[-2] * slope[-1]) / d1
    # Thomas algorithm (forward sweep, back substitution), plain floats: O(n)
    lo, di, up, r = lower.tolist(), diag.tolist(), upper.tolist(), rhs.tolist()
    for i in range(1, n):
        w = lo[i] / di[i - 1]
        di[i] -= w * up[i - 1]
        r[i] -= w * r[i - 1]
    k = [0.0] * n
    k[-1] = r[-1] / di[-1]
    for i in range(n - 2, -1, -1):
        k[i] = (r[i] - up[i] * k[i + 1]) / di[i]
    return np.array(k)

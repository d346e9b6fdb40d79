"""The road's slope and curvature estimated from its heights alone (when only z_y is connected).

The car FMU holds the road over a step as z + v tau + a tau^2 / 2 from the z_y, v_y,
a_y it was given at the step's start.  A host that connects only the height leaves
v_y = a_y = 0: the hold degrades to zero order and the car lags the road.  Then the car
estimates v and a from the heights it has seen:

- it keeps the last ``ORDER + 1`` (time, height) pairs of the communication points
  (the z_y in force at each doStep's start);
- v and a are the first and second derivatives, at the newest point, of the polynomial
  through them (Newton's divided differences, any step sizes): with four points the
  slope is right to O(h^3) and the curvature to O(h^2), so the held road is as good as
  the connected one to O(h^4) per step;
- with fewer points (at the start, after a restart) the order is lower: one point gives
  v = a = 0, two a straight line, three a parabola;
- it restarts from the newest point at a discontinuity it can see: a height that
  misses the full-order prediction (the hold's z + v h + a h^2 / 2 from the previous
  point) by more than ``JUMP_FACTOR`` times the size of the last third difference (plus
  a rounding floor) -- a step, or a kink such as the start or end of a bump -- and when
  time does not advance;
- over the step that starts at such a miss, with one point of the new piece only, the
  slope is the secant from the last point before the miss: heights sampled a step
  apart cannot tell a kink from a jump, and the secant is the least change of slope
  that explains the miss.  A kink at a communication point then costs no step held
  flat, one inside a step a better slope than none; a jump costs one step held on that
  secant.  From the second point of the new piece on, the old point is left out.

What no estimate from heights can avoid is the step over which a kink happens (the
previous piece is held through it), so the error grows with the slope's jump times the
step; docs/numerics.md gives the figures.

Units: t [s], z [m], v [m/s], a [m/s^2].  Standard library only (bundled into the FMU).
"""

from __future__ import annotations

ORDER = 3  #: degree of the polynomial through the last points
JUMP_FACTOR = 64.0  #: a miss larger than this many third differences is a discontinuity
_FLOOR = 1e-13  #: [m] relative rounding floor of that test (times 1 + |z|)


class RoadEstimate:
    """Backward-difference estimate of the road's slope and curvature from its heights."""

    def __init__(self) -> None:
        self.times: list[float] = []
        self.heights: list[float] = []
        self.restarts = 0

    def update(self, t: float, z: float) -> tuple[float, float]:
        """Add the height z [m] at time t [s]; return (v [m/s], a [m/s^2]) at t."""
        ts, zs = self.times, self.heights
        if ts and not t > ts[-1]:
            self._restart()
        elif len(ts) > ORDER and self._misses(t, z):
            t_before, z_before = ts[-1], zs[-1]
            self._restart()
            ts.append(float(t))
            zs.append(float(z))
            return (z - z_before) / (t - t_before), 0.0  # the secant (module docstring)
        ts.append(float(t))
        zs.append(float(z))
        if len(ts) > ORDER + 1:
            del ts[0], zs[0]
        return self._derivatives()

    def _restart(self) -> None:
        self.times.clear()
        self.heights.clear()
        self.restarts += 1

    def _misses(self, t: float, z: float) -> bool:
        v, a = self._derivatives()
        h = t - self.times[-1]
        predicted = self.heights[-1] + (v + 0.5 * a * h) * h
        e = self.times[-1] - self.times[-2]  # the size of a third difference: 6 e^3 z[...]
        third = abs(_divided(self.times, self.heights)[-1]) * (6.0 * e**3)
        return abs(z - predicted) > JUMP_FACTOR * third + _FLOOR * (1.0 + abs(z))

    def _derivatives(self) -> tuple[float, float]:
        ts, zs = self.times, self.heights
        n = len(ts)
        if n < 2:
            return 0.0, 0.0
        d = _divided(ts, zs)  # d[j]: the j-th divided difference ending at the newest point
        e1 = ts[-1] - ts[-2]
        v, a = d[1], 0.0
        if n >= 3:
            e2 = ts[-1] - ts[-3]
            v += d[2] * e1
            a = 2.0 * d[2]
            if n >= 4:
                v += d[3] * e1 * e2
                a += 2.0 * d[3] * (e1 + e2)
        return v, a

    # -- FMU state ----------------------------------------------------------------
    def state(self) -> dict:
        """JSON-able copy of everything that decides the next estimates."""
        return {"t": list(self.times), "z": list(self.heights), "restarts": self.restarts}

    def set_state(self, state: dict) -> None:
        ts, zs = [float(x) for x in state["t"]], [float(x) for x in state["z"]]
        if len(ts) != len(zs) or len(ts) > ORDER + 1:
            raise ValueError("road estimate state: times and heights do not match")
        self.times, self.heights, self.restarts = ts, zs, int(state["restarts"])


def _divided(ts: list[float], zs: list[float]) -> list[float]:
    """[z[t_n], z[t_n, t_n-1], z[t_n, t_n-1, t_n-2], ...]: divided differences from the newest."""
    n = len(ts)
    col = list(zs)
    out = [col[-1]]
    for j in range(1, n):
        col = [(col[i + 1] - col[i]) / (ts[i + j] - ts[i]) for i in range(len(col) - 1)]
        out.append(col[-1])
    return out

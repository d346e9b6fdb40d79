"""The unilateral tire: lift-off and touchdown located on the exact solution (used by the FMU).

With ``tire_contact = unilateral`` the tire pushes and never pulls.  Its force is

    F_t = K_t (delta_st + z_y - z_u)   while the gap g = delta_st + z_y - z_u >= 0,
    F_t = 0                            while g < 0 (the wheel is in the air),

with delta_st the static tire deflection.  In the air the wheel loses the tire
spring and, since the coordinates count from static equilibrium with gravity
dropped, the tire's static push K_t delta_st too: the wheel row of the
equations gains the constant -K_t delta_st / M_u (gravity's share).

A communication step of length h holds the road to second order (value,
slope, curvature at the step's start) and F_act constant, as
:mod:`qcfmu.core.car` does; each contact mode is then an autonomous linear
system of y = [x (8), z, v, a, F_act, 1] advanced exactly by its matrix
exponential.  The step is scanned in equal sub-intervals of at most
:data:`SCAN` seconds: a sign change of the gap, or an interior extremum of the
gap on the wrong side (found as a root of its rate), brackets an event, which
is then located by safeguarded Newton iteration on the exact solution to
:data:`XTOL` (the gap's rate is exact too); the mode switches there and the
step continues.  The touchdown velocity is the gap's rate v_y - v_u at the
touchdown (positive: the wheel lands).

The reference solver locates the same events independently (scipy, not this
module).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from .car import OUTPUT_NAMES, expm, system_matrices
from .parameters import static_tire_deflection

#: The car FMU's outputs: the car's, then the contact flag and the last touchdown velocity.
OUTPUTS = (*OUTPUT_NAMES, "contact", "touchdown_velocity")

#: Longest sub-interval [s] between two checks for lift-off or touchdown.
SCAN = 2.5e-4
#: Events are located to this accuracy [s].
XTOL = 1.0e-14
_N = 13  # x (8), z, v, a (road hold), F_act, 1


class UnilateralTire:
    """The car's contact mode and the exact, event-resolving step.

    ``contact`` is True while the tire touches the road; ``touchdown_velocity``
    holds the gap rate [m/s] at the last touchdown (0 before any); ``events``
    lists the (time from the step's start [s], 'lift-off' | 'touchdown', gap
    rate [m/s]) of the last step.
    """

    def __init__(self, params: Mapping[str, float]):
        p = params
        A, B = system_matrices(p)
        self.delta_static = delta = static_tire_deflection(p)
        Mc = np.zeros((_N, _N))
        Mc[:8, :8] = A
        Mc[:8, 8] = B[:, 0]
        Mc[:8, 11] = B[:, 1]
        Mc[8, 9] = Mc[9, 10] = 1.0
        Mf = Mc.copy()
        Mf[:8, 8] = 0.0  # the road no longer drives the wheel
        Mf[7, 3] += p["K_t"] / p["M_u"]  # no tire spring
        Mf[7, 12] = -p["K_t"] * delta / p["M_u"]  # no static tire push
        self.generator = {True: Mc, False: Mf}
        gap = np.zeros(_N)
        gap[3], gap[8], gap[12] = -1.0, 1.0, delta
        self.gap = gap
        self.gap_rate = {m: gap @ M for m, M in self.generator.items()}
        self.gap_accel = {m: self.gap_rate[m] @ M for m, M in self.generator.items()}
        self.K_t = p["K_t"]
        self._cache: dict[tuple[bool, int], np.ndarray] = {}
        self.reset()

    def reset(self) -> None:
        self.contact = True
        self.touchdown_velocity = 0.0
        self.events: list[tuple[float, str, float]] = []

    def _phi(self, mode: bool, d: float) -> np.ndarray:
        key = (mode, round(d * 1e12))
        P = self._cache.get(key)
        if P is None:
            if len(self._cache) > 64:
                self._cache.clear()
            P = self._cache[key] = expm(self.generator[mode] * d)
        return P

    def step(
        self, x: np.ndarray, h: float, z: float, v: float, a: float, F: float = 0.0
    ) -> np.ndarray:
        """The state after h [s] from x, lift-offs and touchdowns resolved inside."""
        y = np.concatenate([x, [z, v, a, F, 1.0]])
        n = max(1, math.ceil(h / SCAN - 1e-9))
        d = h / n
        self.events = []
        t, last_event = 0.0, -1.0
        for _ in range(n):
            left, exact = d, False
            while left > 0:
                mode = self.contact
                s, y_end = self._event_in(mode, y, left, exact)
                if s is None or (s == 0.0 and t == last_event):
                    y = y_end
                    t += left
                    break
                y = expm(self.generator[mode] * s) @ y if s > 0 else y
                t += s
                left -= s
                exact = True
                rate = float(self.gap_rate[mode] @ y)
                self.contact = not mode
                last_event = t
                if self.contact:
                    self.touchdown_velocity = rate
                self.events.append((t, "touchdown" if self.contact else "lift-off", rate))
        return y[:8].copy()

    def _event_in(self, mode: bool, y: np.ndarray, d: float, exact: bool):
        """(first s in [0, d] where the mode ends or None, the state after d in this mode)."""
        M = self.generator[mode]
        sign = 1.0 if mode else -1.0  # the mode holds while sign * gap >= 0
        y_end = (expm(M * d) if exact else self._phi(mode, d)) @ y
        gap, rate = self.gap, self.gap_rate[mode]
        hi = None
        if sign * float(gap @ y_end) < 0:
            hi = d
        elif sign * float(rate @ y) < 0 < sign * float(rate @ y_end):
            s_ext = _newton(M, y, rate, self.gap_accel[mode], d)
            if sign * float(gap @ (expm(M * s_ext) @ y)) < 0:
                hi = s_ext
        if hi is None:
            return None, y_end
        if sign * float(gap @ y) <= 0:  # already on the wrong side: switch at once
            return 0.0, y_end
        return _newton(M, y, gap, rate, hi), y_end


def _newton(M: np.ndarray, y: np.ndarray, f: np.ndarray, df: np.ndarray, hi: float) -> float:
    """Root in (0, hi) of f . exp(M s) y, bracketed (opposite signs at 0 and hi).

    Newton steps with the exact derivative df . exp(M s) y, replaced by
    bisection whenever a step would leave the bracket; stops when the step or
    the bracket is below XTOL.
    """
    lo, f_lo = 0.0, float(f @ y)
    s = hi
    for _ in range(100):
        ys = expm(M * s) @ y
        fs, dfs = float(f @ ys), float(df @ ys)
        if fs == 0.0:
            return s
        if (fs < 0) == (f_lo < 0):
            lo, f_lo = s, fs
        else:
            hi = s
        step = fs / dfs if dfs != 0.0 else math.inf
        nxt = s - step
        if not lo < nxt < hi:
            nxt = 0.5 * (lo + hi)
        if abs(nxt - s) <= XTOL or hi - lo <= XTOL:
            return nxt
        s = nxt
    return s


def outputs(tire: UnilateralTire, x: np.ndarray, z_y: float, F: float = 0.0) -> list[float]:
    """The car's OUTPUTS (car.OUTPUT_NAMES, then contact, touchdown_velocity) in the
    current contact mode, for state x, road height z_y [m] and actuator force F [N]."""
    y = np.concatenate([x, [z_y, 0.0, 0.0, F, 1.0]])
    M = tire.generator[tire.contact]
    acc = (M[4:8] @ y).tolist()
    gap = float(tire.gap @ y)
    force = tire.K_t * gap if tire.contact else 0.0
    return [
        *x.tolist(),
        *acc,
        z_y - float(x[3]),
        force,
        float(x[2] - x[3]),
        1.0 if tire.contact else 0.0,
        tire.touchdown_velocity,
    ]

"""Road profiles in the time domain, as the wheel meets them (SPEC section 2).

A road is a list of half-open pieces ``[start, end)`` in time.  On a piece the
road height is

    z_y(t) = sum_k c_k tau**k + sum_j A_j sin(w_j tau + phi_j),   tau = t - start

so displacement, velocity and acceleration are analytic.  At a breakpoint
(where z_y or one of its first two derivatives jumps) every function here gives
the right-hand limit: the value that holds over a co-simulation step starting
there.  A time within ``SNAP`` (1 ns) before a breakpoint counts as the
breakpoint, so masters that count time in integer nanoseconds or accumulate
floating-point steps land on the right side of it.

Signs: z_y is positive upward [m]; a bump raises the wheel, a pothole lowers it.
Profiles (h = height, L = length, v = speed, d = distance, t0 = d/v):

- ``bump``: z_y = h sin(pi v (t - t0) / L) on [t0, t0 + L/v), else 0.
- ``pothole``: the bump mirrored, z_y = -h sin(...).
- ``step``: z_y = h for t >= t0.
- ``trapezoid``: linear ramp up over ``ramp`` metres, flat top, linear ramp down.

This module serves the road FMU; the reference solver builds its own pieces
from the same :class:`RoadSpec` (it does not call this module's evaluators).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from .parameters import ParameterError, PROFILES, SETTLE_TIME, road_spec

#: Snap tolerance at breakpoints [s].
SNAP = 1.0e-9
#: ``next_break`` when no breakpoint is left [s].
NO_BREAK = 1.0e30


@dataclass(frozen=True)
class RoadSpec:
    """A road input: profile kind and how the wheel meets it.

    ``speed`` is in m/s (use :meth:`from_kmh` for km/h).  ``ramp`` (trapezoid
    only) defaults to ``length / 4``.
    """

    profile: str = "bump"
    height: float = road_spec("height").default
    length: float = road_spec("length").default
    speed: float = road_spec("speed").default
    distance: float = road_spec("distance").default
    ramp: float | None = None

    def __post_init__(self):
        if self.profile not in PROFILES:
            raise ParameterError(
                f"road profile {self.profile!r} is unknown; allowed: {', '.join(PROFILES)}")
        for name in ("height", "length", "speed", "distance"):
            object.__setattr__(self, name, road_spec(name).check(getattr(self, name)))
        ramp = self.length / 4.0 if self.ramp is None else road_spec("ramp").check(self.ramp)
        if self.profile == "trapezoid" and ramp > self.length / 2.0 * (1 + 1e-12):
            raise ParameterError(
                f"ramp = {ramp!r} m is outside its allowed range (0, length/2 = "
                f"{self.length / 2.0:g}] m for the trapezoid")
        object.__setattr__(self, "ramp", ramp)

    @classmethod
    def from_kmh(cls, speed_kmh: float, **kw) -> "RoadSpec":
        try:
            v = float(speed_kmh) / 3.6
        except (TypeError, ValueError):
            raise ParameterError(f"speed = {speed_kmh!r} km/h is not a number") from None
        if not math.isfinite(v) or v <= 0:
            raise ParameterError(
                f"speed = {speed_kmh!r} km/h is outside its allowed range (0, 360] km/h")
        return cls(speed=v, **kw)

    @property
    def speed_kmh(self) -> float:
        return self.speed * 3.6

    @property
    def t_enter(self) -> float:
        """Time the wheel meets the profile [s]: distance / speed."""
        return self.distance / self.speed

    @property
    def t_leave(self) -> float:
        """Time the wheel leaves the profile [s] (meets it, for the step)."""
        if self.profile == "step":
            return self.t_enter
        return self.t_enter + self.length / self.speed

    @property
    def default_stop_time(self) -> float:
        """SETTLE_TIME (3 s) after the wheel leaves the profile [s]."""
        return self.t_leave + SETTLE_TIME


@dataclass(frozen=True)
class Piece:
    """z_y = sum c_k tau^k + sum A sin(w tau + phi) on [start, end), tau = t - start."""

    start: float
    end: float
    poly: tuple[float, ...] = ()
    sines: tuple[tuple[float, float, float], ...] = field(default_factory=tuple)


def pieces(spec: RoadSpec) -> list[Piece]:
    """The road as consecutive half-open pieces covering [-inf, +inf)."""
    t0, v, h, L = spec.t_enter, spec.speed, spec.height, spec.length
    inf = math.inf
    if spec.profile == "step":
        return [Piece(-inf, t0, (0.0,)), Piece(t0, inf, (h,))]
    t1 = t0 + L / v
    if spec.profile in ("bump", "pothole"):
        amp = h if spec.profile == "bump" else -h
        return [Piece(-inf, t0, (0.0,)), Piece(t0, t1, (), ((amp, math.pi * v / L, 0.0),)),
                Piece(t1, inf, (0.0,))]
    # trapezoid
    tr = spec.ramp / v
    ta, tb = t0 + tr, t1 - tr
    out = [Piece(-inf, t0, (0.0,)), Piece(t0, ta, (0.0, h / tr))]
    if tb > ta + SNAP:
        out.append(Piece(ta, tb, (h,)))
    else:  # ramp = length/2: a triangle (no zero-length flat top from rounding)
        tb = ta
    out += [Piece(tb, t1, (h, -h / tr)), Piece(t1, inf, (0.0,))]
    return out


def breakpoints(spec: RoadSpec) -> np.ndarray:
    """Sorted times [s] where z_y, z_y' or z_y'' jumps."""
    return np.array([p.start for p in pieces(spec)[1:]])


class Road:
    """Fast evaluator of a RoadSpec (scalar for the FMU, vectorised for arrays)."""

    def __init__(self, spec: RoadSpec):
        self.spec = spec
        self.pieces = pieces(spec)
        self.starts = np.array([p.start for p in self.pieces])
        self.breaks = self.starts[1:].copy()
        self._breaks_list = [float(b) for b in self.breaks]
        self._starts_list = [float(s) for s in self.starts]

    def piece_index(self, t: float) -> int:
        """Index of the piece holding t (right-hand at breakpoints, SNAP-tolerant)."""
        return bisect.bisect_right(self._starts_list, t + SNAP) - 1

    def next_break(self, t: float) -> float:
        """The first breakpoint strictly after t (beyond SNAP), or NO_BREAK."""
        i = bisect.bisect_right(self._breaks_list, t + SNAP)
        return self._breaks_list[i] if i < len(self._breaks_list) else NO_BREAK

    def at(self, t: float) -> tuple[float, float, float]:
        """(z_y [m], z_y' [m/s], z_y'' [m/s2]) at scalar time t [s]."""
        p = self.pieces[self.piece_index(t)]
        tau = t - p.start if p.start > -math.inf else 0.0
        z = v = a = 0.0
        c = p.poly
        if c:
            z = c[0]
            if len(c) > 1:
                z += c[1] * tau
                v += c[1]
            if len(c) > 2:
                z += c[2] * tau * tau
                v += 2.0 * c[2] * tau
                a += 2.0 * c[2]
        for amp, w, phi in p.sines:
            arg = w * tau + phi
            s, co = math.sin(arg), math.cos(arg)
            z += amp * s
            v += amp * w * co
            a -= amp * w * w * s
        return z, v, a

    def evaluate(self, t: Sequence[float] | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Vectorised (z_y, z_y', z_y'') at the times t [s]."""
        t = np.asarray(t, dtype=float)
        idx = np.searchsorted(self.starts, t + SNAP, side="right") - 1
        z, v, a = np.zeros_like(t), np.zeros_like(t), np.zeros_like(t)
        for i, p in enumerate(self.pieces):
            m = idx == i
            if not m.any():
                continue
            tau = t[m] - p.start if p.start > -math.inf else np.zeros(m.sum())
            for k, ck in enumerate(p.poly):
                z[m] += ck * tau ** k
                if k >= 1:
                    v[m] += k * ck * tau ** (k - 1)
                if k >= 2:
                    a[m] += k * (k - 1) * ck * tau ** (k - 2)
            for amp, w, phi in p.sines:
                arg = w * tau + phi
                z[m] += amp * np.sin(arg)
                v[m] += amp * w * np.cos(arg)
                a[m] -= amp * w * w * np.sin(arg)
        return z, v, a

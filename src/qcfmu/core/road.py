"""Road profiles in the time domain, as the wheel meets them (docs/model.md, road inputs).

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
- ``iso8608``: an ISO 8608 random road of class ``roughness`` (A..H) over a
  section of ``length`` metres, ``height`` ignored.  With the cosine waves
  (n_i, A_i, phi_i) of :func:`qcfmu.core.iso8608.wave_table` (deterministic from
  roughness, seed, waves, n_min, n_max), x = v (t - t0) and
  S(x) = sum_i A_i cos(2 pi n_i x + phi_i):

      z_y = 0                   for t < t0           (flat before the section)
      z_y = S(x) - S(0)         on [t0, t0 + L/v)    (starts at zero: no jump)
      z_y = S(L) - S(0)         for t >= t0 + L/v    (flat at the final height)

  z_y is continuous; z_y' and z_y'' jump at both ends (breakpoints t0 and
  t0 + L/v), like a small change of grade.  On the section a piece holds the
  waves as sines, A_i sin(2 pi n_i v tau + phi_i + pi/2).
- ``sine``: an endless sinusoidal road of wavelength L and amplitude h from the
  profile's start, z_y = h sin(2 pi v (t - t0) / L) for t >= t0, else 0 (a
  sine dwell at the frequency v / L; the frequency response is measured with
  it).  Like the step, the wheel never leaves it: t_leave = t_enter.

- ``profile``: a measured profile, the samples (x_i, e_i) of a file (CSV
  ``distance,elevation`` or OpenCRG, :mod:`qcfmu.core.profile_file`), x_0 the first:
  z_y(t) = e(x) - e(x_0) at x = x_0 + v t - d, joined linearly between the samples
  (``interpolation`` linear: every sample a breakpoint) or by the not-a-knot cubic
  spline (cubic, :mod:`qcfmu.core.spline`: every sample a piece start too); the first
  height before the profile, the last after it.
- ``hump``: a round-top hump, the circular arc of chord ``length`` and rise ``height``,
  radius R = (L^2/4 + h^2) / (2 h): z_y = sqrt(R^2 - (x - L/2)^2) - (R - h) for x = v (t -
  t0) in [0, L), else 0.
- ``table`` and ``cushion``: flat-topped, linear ramps of ``ramp`` metres up and down
  (the trapezoid's shape), with the standard dimensions of
  :data:`~qcfmu.core.parameters.PROFILE_DIMENSIONS` unless given.

This module serves the road FMU; the reference solver builds its own pieces
from the same :class:`RoadSpec` (it does not call this module's evaluators).
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from . import iso8608, spline
from .parameters import (
    INTERPOLATIONS,
    ISO8608_PARAMETERS,
    PROFILE_DIMENSIONS,
    PROFILES,
    ROAD_PARAMETERS,
    SETTLE_TIME,
    ParameterError,
    check_speed_kmh,
    profile_code,
    road_spec,
)
from .profile_file import MeasuredProfile, read_profile

#: Snap tolerance at breakpoints [s].
SNAP = 1.0e-9
#: ``next_break`` when no breakpoint is left [s].
NO_BREAK = 1.0e30
#: Shortest time a profile (or a trapezoid's ramp or top) may take to cross [s].
MIN_DURATION = 1.0e-6
#: A piece with more sines than this is evaluated with numpy arrays.
_MANY = 8
#: Road.at on such a piece advances the sines by cached rotations for at most
#: this many calls, then evaluates them afresh (bounds the rounding drift).
_REANCHOR = 64


@dataclass(frozen=True)
class RoadSpec:
    """A road input: profile kind and how the wheel meets it.

    ``speed`` is in m/s (use :meth:`from_kmh` for km/h).  ``height`` and ``length``
    default to the road table's (0.1 m, 1 m), for the standard obstacles to their
    standard dimensions (PROFILE_DIMENSIONS).  ``ramp`` (trapezoid, table, cushion)
    defaults to ``length / 4``, for the table and the cushion to height / their
    standard gradient.  ``roughness`` (1..8 or 'A'..'H'), ``seed``, ``waves``,
    ``n_min``, ``n_max`` apply to ``iso8608`` only; ``profile_file`` (the path of a
    CSV or OpenCRG file) and ``interpolation`` (linear, cubic) to ``profile`` only,
    whose ``length`` is the samples' extent and ``profile_sha256`` the file's checksum.
    """

    profile: str = "bump"
    height: float = None  # type: ignore[assignment]  # resolved in __post_init__
    length: float = None  # type: ignore[assignment]
    speed: float = road_spec("speed").default
    distance: float = road_spec("distance").default
    ramp: float | None = None
    roughness: int = int(road_spec("roughness").default)
    seed: int = int(road_spec("seed").default)
    waves: int = int(road_spec("waves").default)
    n_min: float = road_spec("n_min").default
    n_max: float = road_spec("n_max").default
    profile_file: str = ""
    interpolation: str = INTERPOLATIONS[0]
    profile_sha256: str = field(default="", init=False)

    def __post_init__(self):
        if self.profile not in PROFILES:
            raise ParameterError(
                f"road profile {self.profile!r} is unknown; allowed: {', '.join(PROFILES)}"
            )
        dims = PROFILE_DIMENSIONS.get(self.profile, {})
        if self.height is None:
            object.__setattr__(self, "height", dims.get("height", road_spec("height").default))
        self._resolve_profile()
        for name in ("height", "length", "speed", "distance"):
            object.__setattr__(self, name, road_spec(name).check(getattr(self, name)))
        rough = self.roughness
        if isinstance(rough, str) and rough.strip().upper() in tuple(iso8608.CLASSES):
            rough = iso8608.class_code(rough)
        object.__setattr__(self, "roughness", road_spec("roughness").check(rough))
        for name in ("seed", "waves", "n_min", "n_max"):
            object.__setattr__(self, name, road_spec(name).check(getattr(self, name)))
        if not self.n_min < self.n_max:
            raise ParameterError(
                f"n_max = {self.n_max!r} cycles/m is outside its allowed range (n_min = "
                f"{self.n_min:g}, 100] cycles/m"
            )
        ramp = road_spec("ramp").check(self.ramp) if self.ramp is not None else None
        if self.profile in ("trapezoid", "table", "cushion") and ramp is not None:
            if ramp > self.length / 2.0 * (1 + 1e-12):
                raise ParameterError(
                    f"ramp = {ramp!r} m is outside its allowed range (0, length/2 = "
                    f"{self.length / 2.0:g}] m for the {self.profile}"
                )
        # (the default never rounds to 0: the FMU checks ramp > 0 for every profile)
        object.__setattr__(self, "ramp", max(self.length / 4.0, 5e-324) if ramp is None else ramp)
        if self.profile == "hump" and not self.height < self.length / 2.0:
            raise ParameterError(
                f"height = {self.height!r} m is outside its allowed range [0, length/2 = "
                f"{self.length / 2.0:g}) m for the hump (a circular arc of chord length: at "
                f"most a semicircle)"
            )
        self._check_durations()

    def _resolve_profile(self) -> None:
        """The profile's own defaults: the obstacles' dimensions, the measured file's samples."""
        dims = PROFILE_DIMENSIONS.get(self.profile, {})
        gradient = dims.get("gradient")
        if self.ramp is None and gradient is not None and self.height > 0:
            object.__setattr__(self, "ramp", self.height / gradient)
        if self.length is None and self.profile != "profile":  # the profile's: its samples'
            if "plateau" in dims and self.ramp is not None:
                length = dims["plateau"] + 2.0 * float(self.ramp)
            else:
                length = dims.get("length", road_spec("length").default)
            object.__setattr__(self, "length", length)
        interpolation = self.interpolation
        if isinstance(interpolation, int) and not isinstance(interpolation, bool):
            interpolation = road_spec("interpolation").choices[
                road_spec("interpolation").check(interpolation) - 1
            ]
        if interpolation not in INTERPOLATIONS:
            raise ParameterError(
                f"interpolation = {interpolation!r} is unknown; allowed: {', '.join(INTERPOLATIONS)}"
            )
        object.__setattr__(self, "interpolation", interpolation)
        if self.profile != "profile":
            if self.profile_file:
                raise ParameterError(
                    f"profile_file = {self.profile_file!r} applies to the measured profile "
                    f"(profile = 'profile') only, not to the {self.profile}"
                )
            return
        if not self.profile_file:
            raise ParameterError(
                "the measured profile (profile = 'profile') needs a profile file: a CSV "
                "distance,elevation or an OpenCRG .crg (profile_file, --profile FILE)"
            )
        samples = self.samples()
        object.__setattr__(self, "profile_file", samples.path)
        object.__setattr__(self, "profile_sha256", samples.sha256)
        extent = max(samples.extent, 5e-324)
        if self.length is not None and abs(self.length - extent) > 1e-12 * extent:
            raise ParameterError(
                f"length = {self.length!r} m does not apply to the measured profile: its "
                f"length is its samples' extent, {extent:g} m in {samples.path}"
            )
        if self.height != road_spec("height").default:
            raise ParameterError(
                f"height = {self.height!r} m does not apply to the measured profile: its "
                f"heights are the elevations in {samples.path}"
            )
        object.__setattr__(self, "length", extent)

    def samples(self) -> MeasuredProfile:
        """The measured profile's samples (read once per file; ProfileFileError if bad)."""
        return read_profile(self.profile_file)

    def _check_durations(self):
        """The profile and its ramps must last at least MIN_DURATION (breakpoints >> SNAP apart)."""
        v = self.speed
        spans = [] if self.profile == "step" else [("length", self.length)]
        if self.profile == "trapezoid":
            assert self.ramp is not None  # set by __post_init__
            spans.append(("ramp", self.ramp))
        if not math.isfinite(self.default_stop_time):
            raise ParameterError(
                f"speed = {v!r} m/s is too low for distance = {self.distance!r} m and length = "
                f"{self.length!r} m: the wheel would take {self.t_leave!r} s to pass the profile, "
                f"not a finite time"
            )
        if self.profile == "profile":
            x = self.samples().distance
            gaps = np.diff(x)
            i = int(np.argmin(gaps))
            spans = [(f"samples at {float(x[i])!r} and {float(x[i + 1])!r} m", float(gaps[i]))]
        for what, span in spans:
            if not span / v >= MIN_DURATION:
                raise ParameterError(
                    f"the wheel crosses the {self.profile}'s {what} ({span!r} m) in "
                    f"{span / v:.3g} s at speed = {v!r} m/s; it must take at least "
                    f"{MIN_DURATION:g} s (a longer profile or a lower speed)"
                )

    @classmethod
    def from_kmh(cls, speed_kmh: float, **kw) -> RoadSpec:
        return cls(speed=check_speed_kmh(speed_kmh) / 3.6, **kw)

    @property
    def speed_kmh(self) -> float:
        return self.speed * 3.6

    def wave_table(self) -> iso8608.WaveTable:
        """The ISO 8608 cosine waves of this spec (see qcfmu.core.iso8608)."""
        return iso8608.wave_table(self.roughness, self.seed, self.waves, self.n_min, self.n_max)

    def fmu_parameters(self) -> dict:
        """RoadProfile.fmu's parameters {name: value} for this spec (for any master)."""
        out: dict[str, int | float | str] = {"profile": profile_code(self.profile)}
        out.update({p.name: getattr(self, p.name) for p in (*ROAD_PARAMETERS, *ISO8608_PARAMETERS)})
        out["interpolation"] = INTERPOLATIONS.index(self.interpolation) + 1
        if self.profile == "profile":  # the String parameter: only a measured road sets it
            out["profile_file"] = self.profile_file
        return out

    @property
    def t_enter(self) -> float:
        """Time the wheel meets the profile [s]: distance / speed."""
        return self.distance / self.speed

    @property
    def t_leave(self) -> float:
        """Time the wheel leaves the profile [s] (meets it, for the step and the sine)."""
        if self.profile in ("step", "sine"):
            return self.t_enter
        return self.t_enter + self.length / self.speed

    @property
    def default_stop_time(self) -> float:
        """SETTLE_TIME (3 s) after the wheel leaves the profile [s]."""
        return self.t_leave + SETTLE_TIME


@dataclass(frozen=True)
class Piece:
    """z_y = sum c_k tau^k + sum A sin(w tau + phi) [+ arc] on [start, end), tau = t - start.

    ``poly`` has at most four coefficients (a cubic).  ``arc`` = (R, v, c) adds
    sqrt(R^2 - u^2) - R, u = v tau - c (the round-top hump).
    """

    start: float
    end: float
    poly: tuple[float, ...] = ()
    sines: tuple[tuple[float, float, float], ...] = field(default_factory=tuple)
    arc: tuple[float, float, float] | None = None


def pieces(spec: RoadSpec) -> list[Piece]:
    """The road as consecutive half-open pieces covering [-inf, +inf)."""
    t0, v, h, L = spec.t_enter, spec.speed, spec.height, spec.length
    inf = math.inf
    if spec.profile == "step":
        return [Piece(-inf, t0, (0.0,)), Piece(t0, inf, (h,))]
    if spec.profile == "sine":
        return [Piece(-inf, t0, (0.0,)), Piece(t0, inf, (), ((h, 2.0 * math.pi * v / L, 0.0),))]
    if spec.profile == "profile":
        return _measured_pieces(spec)
    t1 = t0 + L / v

    def between_flats(piece: Piece, after: float = 0.0) -> list[Piece]:  # z = 0, then after
        return [Piece(-inf, t0, (0.0,)), piece, Piece(t1, inf, (after,))]

    if spec.profile == "hump":
        if h == 0.0:
            return [Piece(-inf, inf, (0.0,))]
        radius = (L * L / 4.0 + h * h) / (2.0 * h)
        return between_flats(Piece(t0, t1, (h,), (), (radius, v, L / 2.0)))
    if spec.profile == "iso8608":
        tab = spec.wave_table()
        k = 2.0 * math.pi * tab.n  # wavenumbers [rad/m]
        s0 = float(np.sum(tab.amplitude * np.cos(tab.phase)))
        s_end = float(np.sum(tab.amplitude * np.cos(k * L + tab.phase)))
        sines = tuple(
            zip(tab.amplitude.tolist(), (k * v).tolist(), (tab.phase + 0.5 * math.pi).tolist())
        )
        return between_flats(Piece(t0, t1, (-s0,), sines), s_end - s0)
    if spec.profile in ("bump", "pothole"):
        amp = h if spec.profile == "bump" else -h
        return between_flats(Piece(t0, t1, (), ((amp, math.pi * v / L, 0.0),)))
    # trapezoid, table, cushion
    assert spec.ramp is not None  # set by RoadSpec.__post_init__
    tr = spec.ramp / v
    ta, tb = t0 + tr, t1 - tr
    out = [Piece(-inf, t0, (0.0,)), Piece(t0, ta, (0.0, h / tr))]
    if tb > ta + SNAP:
        out.append(Piece(ta, tb, (h,)))
    else:  # ramp = length/2: a triangle (no zero-length flat top from rounding)
        tb = ta
    out += [Piece(tb, t1, (h, -h / tr)), Piece(t1, inf, (0.0,))]
    return out


def _measured_pieces(spec: RoadSpec) -> list[Piece]:
    """The measured profile's pieces: one per sample interval, in tau = t - t_i.

    With s = x - x_i = v tau, a segment's e(x) - e(x_0) = sum_k a_k s^k becomes the
    polynomial sum_k a_k v^k tau^k (linear: a_1 the chord's slope; cubic: the spline's).
    """
    m = spec.samples()
    x, e = m.distance, m.elevation
    v, t0, inf = spec.speed, spec.t_enter, math.inf
    starts = (t0 + (x - x[0]) / v).tolist()
    e0 = float(e[0])
    if spec.interpolation == "cubic":
        c = spline.not_a_knot(x, e)
        coef = np.stack([c[3] - e0, c[2] * v, c[1] * v * v, c[0] * v**3], axis=1)
    else:
        coef = np.stack([e[:-1] - e0, np.diff(e) / np.diff(x) * v], axis=1)
    out = [Piece(-inf, starts[0], (0.0,))]
    out += [Piece(starts[i], starts[i + 1], tuple(row)) for i, row in enumerate(coef.tolist())]
    out.append(Piece(starts[-1], inf, (float(e[-1]) - e0,)))
    return out


def sampled(spec: RoadSpec, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """The road's section as a profile: distance x [m] from the profile's start every
    ``spacing`` m (and its end), and the height z_y there [m] (what ``qcfmu
    export-profile`` writes; read back with profile = 'profile').  ParameterError for a
    road without an end (step, sine) or a spacing outside (0, length]."""
    if spec.profile in ("step", "sine"):
        raise ParameterError(
            f"the {spec.profile} has no end: sample a road of finite length ("
            f"{', '.join(p for p in PROFILES if p not in ('step', 'sine'))})"
        )
    if not (math.isfinite(spacing) and 0 < spacing <= spec.length):
        raise ParameterError(
            f"spacing = {spacing!r} m is outside its allowed range (0, length = {spec.length:g}] m"
        )
    n = int(math.floor(spec.length / spacing + 1e-9))
    x = spacing * np.arange(n + 1)
    if spec.length - x[-1] > 1e-9 * spec.length:
        x = np.append(x, spec.length)
    return x, Road(spec).evaluate(spec.t_enter + x / spec.speed)[0]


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
        self._ends_list = [*self._breaks_list, math.inf]  # piece i is [starts[i], ends[i])
        self._next_breaks = [*self._breaks_list, NO_BREAK]  # next_break within piece i
        #: sample() of each piece that is a constant height (flat road), else None
        self._constants = [
            (float(p.poly[0]) if p.poly else 0.0, 0.0, 0.0, self._next_breaks[i])
            if len(p.poly) <= 1 and not p.sines and p.arc is None
            else None
            for i, p in enumerate(self.pieces)
        ]
        # Many sines (iso8608): numpy arrays (amp, w, phi, amp w, amp w^2, weights).
        self._arrays: list[tuple[np.ndarray, ...] | None] = [None] * len(self.pieces)
        for i, p in enumerate(self.pieces):
            if len(p.sines) > _MANY:
                amp, w, phi = (np.array(c, dtype=float) for c in zip(*p.sines))
                aw, aw2 = amp * w, amp * w * w
                # (z, v, a'') of the phasors e = exp(j(w tau + phi)) seen as floats [Re, Im, ...]:
                # sum amp Im(e), sum amp w Re(e), sum amp w^2 Im(e), in one product
                weights = np.zeros((3, 2 * amp.size))
                weights[0, 1::2], weights[1, 0::2], weights[2, 1::2] = amp, aw, aw2
                self._arrays[i] = (amp, w, phi, aw, aw2, weights)
        # (piece, tau, exp(j(w tau + phi)), calls since fresh)
        self._last: tuple[int, float, np.ndarray, int] | None = None
        self._rotations: dict[float, np.ndarray] = {}
        self._hint = 0  # the piece of the last lookup: a master steps forward

    def piece_index(self, t: float) -> int:
        """Index of the piece holding t (right-hand at breakpoints, SNAP-tolerant).

        The last piece found, or the one after it, is tried first (a master steps
        forward), so a measured profile of many samples costs no search per step.
        """
        starts, ends, i, ts = self._starts_list, self._ends_list, self._hint, t + SNAP
        if starts[i] <= ts < ends[i]:
            return i
        if i + 1 < len(starts) and starts[i + 1] <= ts < ends[i + 1]:
            self._hint = i + 1
            return i + 1
        self._hint = bisect.bisect_right(starts, ts) - 1
        return self._hint

    def next_break(self, t: float) -> float:
        """The first breakpoint strictly after t (beyond SNAP), or NO_BREAK."""
        return self._next_breaks[self.piece_index(t)]

    def at(self, t: float) -> tuple[float, float, float]:
        """(z_y [m], z_y' [m/s], z_y'' [m/s2]) at scalar time t [s]."""
        return self._at(self.piece_index(t), t)

    def sample(self, t: float) -> tuple[float, float, float, float]:
        """(z_y, z_y', z_y'') and next_break at scalar time t [s], from one piece look-up
        (the road FMU's outputs)."""
        i, ts = self._hint, t + SNAP
        if not self._starts_list[i] <= ts < self._ends_list[i]:
            i = self.piece_index(t)
        flat = self._constants[i]
        if flat is not None:
            return flat
        z, v, a = self._at(i, t)
        return z, v, a, self._next_breaks[i]

    def _at(self, i: int, t: float) -> tuple[float, float, float]:
        """:meth:`at` in piece i (the one holding t)."""
        p = self.pieces[i]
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
            if len(c) > 3:
                tau2 = tau * tau
                z += c[3] * tau2 * tau
                v += 3.0 * c[3] * tau2
                a += 6.0 * c[3] * tau
        if p.arc is not None:
            dz, dv, da = _arc(p.arc, tau)
            return z + dz, v + dv, a + da
        arrays = self._arrays[i]
        if arrays is not None:
            w, phi, weights = arrays[1], arrays[2], arrays[5]
            dz, dv, da = weights.dot(self._phasors(i, tau, w, phi).view(np.float64)).tolist()
            return z + dz, v + dv, a - da
        for amp_i, w_i, phi_i in p.sines:
            arg = w_i * tau + phi_i
            s, co = math.sin(arg), math.cos(arg)
            z += amp_i * s
            v += amp_i * w_i * co
            a -= amp_i * w_i * w_i * s
        return z, v, a

    def _phasors(self, i: int, tau: float, w: np.ndarray, phi: np.ndarray) -> np.ndarray:
        """exp(j (w tau + phi)) of piece i's sines.

        A master steps forward with a few distinct step sizes, so the phasors of
        the previous call are rotated by a cached exp(j w d) (d = the time since
        that call) -- a complex product instead of a sine and a cosine per wave.
        After _REANCHOR rotations, or for a new piece, a step back or an uncached
        d, they are evaluated afresh; the two agree to ~1e-14 relative.
        """
        last = self._last
        if last is not None and last[0] == i and last[3] < _REANCHOR:
            d = tau - last[1]
            if d == 0.0:
                return last[2]
            rot = self._rotations.get(d)
            if rot is None and 0.0 < d <= 1.0:
                if len(self._rotations) >= 64:
                    self._rotations.clear()
                arg = w * d
                rot = np.empty(w.size, dtype=complex)
                rot.real, rot.imag = np.cos(arg), np.sin(arg)
                self._rotations[d] = rot
            if rot is not None:
                e = last[2]
                np.multiply(e, rot, out=e)  # in place: the last phasors are not kept
                self._last = (i, tau, e, last[3] + 1)
                return e
        arg = w * tau + phi
        e = np.empty(w.size, dtype=complex)
        e.real, e.imag = np.cos(arg), np.sin(arg)
        self._last = (i, tau, e, 0)
        return e

    def evaluate(
        self, t: Sequence[float] | np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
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
                z[m] += ck * tau**k
                if k >= 1:
                    v[m] += k * ck * tau ** (k - 1)
                if k >= 2:
                    a[m] += k * (k - 1) * ck * tau ** (k - 2)
            arrays = self._arrays[i]
            if arrays is not None:
                amp, w, phi, aw, aw2, _ = arrays
                where = np.nonzero(m)[0]
                for j in range(0, where.size, 1024):  # bounded (1024 x waves) temporaries
                    sel = where[j : j + 1024]
                    arg = np.outer(tau[j : j + 1024], w) + phi
                    s = np.sin(arg)
                    z[sel] += s @ amp
                    v[sel] += np.cos(arg) @ aw
                    a[sel] -= s @ aw2
                continue
            for amp_i, w_i, phi_i in p.sines:
                arg = w_i * tau + phi_i
                z[m] += amp_i * np.sin(arg)
                v[m] += amp_i * w_i * np.cos(arg)
                a[m] -= amp_i * w_i * w_i * np.sin(arg)
            if p.arc is not None:
                dz, dv, da = _arc(p.arc, tau)
                z[m] += dz
                v[m] += dv
                a[m] += da
        return z, v, a


def _arc(arc: tuple[float, float, float], tau):
    """sqrt(R^2 - u^2) - R and its first two time derivatives, u = v tau - c (scalar or
    array), the first written without cancellation: -u^2 / (R + sqrt(R^2 - u^2))."""
    radius, speed, centre = arc
    u = speed * tau - centre
    r2 = radius * radius
    root = np.sqrt(r2 - u * u) if isinstance(u, np.ndarray) else math.sqrt(max(r2 - u * u, 0.0))
    return -u * u / (radius + root), -speed * u / root, -(speed * speed) * r2 / root**3

"""The exact reference with piecewise-linear links: an independent witness of the FMU's links.

docs/hardware.md states the links (the tire, the seat cushion, the suspension
damper and the stops).  Each is written here as a *law* of its *kinks*: the
affine functions of the state and the road at which its force law changes
(the tire: its compression d_t; the cushion: its compression d_c and its push
F_c; the bilinear damper: w, w - v_knee, w + v_knee; the stops: s +
stop_clearance_compression, s - stop_clearance_rebound).  While every kink
keeps its sign the car is linear: the law of each link is read from the signs
of its kinks and added to the chain's matrices (``M q'' + C q' + K q = f``,
assembled by :func:`qcfmu.reference.mechanical_matrices` without the links that
switch), the road's generator is appended as the open-loop reference does,
and the augmented system is advanced exactly by its matrix exponential
(scipy.linalg.expm).

Events: every kink is watched over intervals of at most :data:`EVENT_SCAN`
seconds; a sign change, or an interior extremum of the kink on the other side
(a root of its exact rate), brackets a crossing, located by Brent's method
(scipy.optimize.brentq) on the exact solution to :data:`EVENT_XTOL`.  At a
crossing that kink's sign flips and every link's law is read again; crossings
at one instant are taken one after the other.  A kink exactly at zero counts as
positive.  This module shares no code with the FMU's (qcfmu.core.links,
qcfmu.core.hardware): it imports only the parameter table and the road and
matrix builders it is given.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from qcfmu.core.parameters import BILINEAR, GRAVITY, ON, UNILATERAL

#: Longest interval [s] between two checks of the kinks.
EVENT_SCAN = 2.5e-4
#: Event times are located to this absolute accuracy [s].
EVENT_XTOL = 1.0e-14
_SNAP = 1.0e-9
_H, _B, _S, _U = range(4)  # head, lower body, sprung mass, wheel in q


@dataclass(frozen=True)
class Affine:
    """a . q + b . q' + c z_y + e: a function of the car's state and the road height."""

    a: tuple = (0.0, 0.0, 0.0, 0.0)
    b: tuple = (0.0, 0.0, 0.0, 0.0)
    c: float = 0.0
    e: float = 0.0


def _rel(i, j, k=1.0, cv=0.0, e=0.0) -> Affine:
    """k (q_i - q_j) + cv (q_i' - q_j') + e (j = None: the road's height instead of q_j)."""
    a, b = [0.0] * 4, [0.0] * 4
    a[i], b[i] = k, cv
    if j is not None:
        a[j], b[j] = -k, -cv
    return Affine(tuple(a), tuple(b), -k if j is None else 0.0, e)


def _scaled(f: Affine, k: float, e: float = 0.0) -> Affine:
    return Affine(tuple(k * x for x in f.a), tuple(k * x for x in f.b), k * f.c, k * f.e + e)


@dataclass(frozen=True)
class _Link:
    """A link's force +F on ``upper`` and -F on ``lower`` (None: the road) [N], in
    equilibrium coordinates: ``law(signs)`` is the force for the signs of ``kinks``."""

    name: str
    upper: int
    lower: int | None
    kinks: tuple[Affine, ...]
    law: Callable[[tuple[int, ...]], Affine]


def links(p: Mapping[str, float]) -> list[_Link]:
    """The switching links of p (docs/hardware.md), each as its kinks and law."""
    out = []
    if p["tire_contact"] == UNILATERAL:
        delta = (p["M_h"] + p["M_b"] + p["M_s"] + p["M_u"]) * GRAVITY / p["K_t"]
        compression = _rel(_U, None, -1.0, e=delta)  # delta + z_y - z_u
        pushing = _rel(_U, None, -p["K_t"])  # K_t (z_y - z_u)
        in_air = Affine(e=-p["K_t"] * delta)  # total force 0: less the static push
        out.append(
            _Link("tire", _U, None, (compression,), lambda s: pushing if s[0] > 0 else in_air)
        )
    if p["seat_contact"] == UNILATERAL:
        load = (p["M_h"] + p["M_b"]) * GRAVITY
        d_c = _rel(_S, _B, 1.0, e=load / p["K_c"])  # d_c0 + z_s - z_b
        cushion = _rel(_S, _B, p["K_c"], p["C_c"])  # K_c (z_s - z_b) + C_c (v_s - v_b)
        F_c = _scaled(cushion, 1.0, load)
        free = Affine(e=-load)

        def cushion_law(s):  # signs of d_c, F_c: it pushes while both are positive
            return cushion if s[0] > 0 and s[1] > 0 else free

        out.append(_Link("seat_cushion", _B, _S, (d_c, F_c), cushion_law))
    if p["damper"] == BILINEAR:
        vk = p["v_knee"]
        w = _rel(_S, _U, 0.0, 1.0)  # v_s - v_u
        c_r, c_c = p["C_s_rebound"], p["C_s_compression"]
        c_rh, c_ch = p["C_s_rebound_high"], p["C_s_compression_high"]

        def damper_law(s, vk=vk, w=w):
            above, pos, below = s  # signs of w - v_knee, w, w + v_knee
            if above > 0:
                F_d = _scaled(w, c_rh, (c_r - c_rh) * vk)
            elif pos > 0:
                F_d = _scaled(w, c_r)
            elif below > 0:
                F_d = _scaled(w, c_c)
            else:
                F_d = _scaled(w, c_ch, (c_ch - c_c) * vk)
            return _scaled(F_d, -1.0)  # on the sprung mass: it pulls the bodies together

        kinks = (_scaled(w, 1.0, -vk), w, _scaled(w, 1.0, vk))
        out.append(_Link("damper", _S, _U, kinks, damper_law))
    if p["bump_stops"] == ON:
        travel = _rel(_S, _U)
        cc, cr, k = p["stop_clearance_compression"], p["stop_clearance_rebound"], p["K_stop"]

        def stop_law(s, travel=travel):
            if s[0] <= 0:  # s + cc < 0: the compression stop pushes the bodies apart
                return _scaled(travel, -k, -k * cc)
            if s[1] > 0:  # s - cr > 0: the rebound stop pulls them together
                return _scaled(travel, -k, k * cr)
            return Affine()

        kinks = (_scaled(travel, 1.0, cc), _scaled(travel, 1.0, -cr))  # s + cc, s - cr
        out.append(_Link("bump_stops", _S, _U, kinks, stop_law))
    return out


#: Every link piecewise linear (docs/hardware.md), at the links' default parameters.
ALL_LINKS = {
    "tire_contact": "unilateral",
    "seat_contact": "unilateral",
    "damper": "bilinear",
    "bump_stops": "on",
}


def without_switching_links(p: Mapping[str, float]) -> dict:
    """p with the linear terms of the links that switch set to zero (they are added by law)."""
    q = dict(p)
    if p["tire_contact"] == UNILATERAL:
        q["K_t"] = 0.0
    if p["seat_contact"] == UNILATERAL:
        q["K_c"] = q["C_c"] = 0.0
    if p["damper"] == BILINEAR:
        q["C_s"] = 0.0
    return q


def propagator(M: np.ndarray, digits: int, most: int | None = None):
    """dt [s] -> expm(M dt), cached by dt rounded to 10^-digits s (at most ``most`` + 1
    matrices: the cache is emptied when it is fuller)."""
    cache: dict[int, np.ndarray] = {}

    def phi(dt: float) -> np.ndarray:
        key = round(dt * 10.0**digits)
        if key not in cache:
            if most is not None and len(cache) > most:
                cache.clear()
            cache[key] = expm(M * dt)
        return cache[key]

    return phi


class _System:
    """The car on one road piece for one set of kink signs: y = [x (8), w (road), 1]."""

    def __init__(self, base, the_links, signs, G, c):
        M_mass, C, K, f = (np.array(m, dtype=float) for m in base)
        m = G.shape[0]
        f0 = np.zeros(4)
        for link, s in zip(the_links, signs):
            F = link.law(s)
            for body, sign in ((link.upper, 1.0), (link.lower, -1.0)):
                if body is None:
                    continue
                K[body] -= sign * np.array(F.a)
                C[body] -= sign * np.array(F.b)
                f[body] += sign * F.c
                f0[body] += sign * F.e
        Minv = np.linalg.inv(M_mass)
        n = 8 + m + 1
        A = np.zeros((n, n))
        A[:4, 4:8] = np.eye(4)
        A[4:8, :4] = -Minv @ K
        A[4:8, 4:8] = -Minv @ C
        A[4:8, 8 : 8 + m] = np.outer(Minv @ f, c)
        A[4:8, -1] = Minv @ f0
        A[8 : 8 + m, 8 : 8 + m] = G
        self.A = A
        self.phi = propagator(A, 13, most=64)

    def exact(self, y, s: float) -> np.ndarray:
        return expm(self.A * s) @ y


def _sign(x: float) -> int:
    return 1 if x >= 0 else -1


class _Piece:
    """The car on one road piece [start, end) (z_y = c w, w' = G w): y = [x (8), w, 1].

    ``rows``: every kink as a row over y, ``owner``: its (link index, kink index);
    ``system(signs)``: the linear system of one set of kink signs (cached).
    """

    def __init__(self, base, the_links, G, c):
        self.base, self.links, self.G, self.c = base, the_links, G, c
        self.m = G.shape[0]
        rows, self.owner = [], []
        for li, link in enumerate(the_links):
            for ki, k in enumerate(link.kinks):
                rows.append(np.concatenate([k.a, k.b, k.c * c, [k.e]]))
                self.owner.append((li, ki))
        self.rows = np.array(rows).reshape(len(rows), 8 + self.m + 1)
        self._systems: dict[tuple, tuple] = {}

    def _kinks(self, signs) -> tuple:
        """(system, the kinks' rates as rows over y, their signs) of one set of kink signs."""
        key = tuple(signs)
        if key not in self._systems:
            sysm = _System(self.base, self.links, signs, self.G, self.c)
            sigma = np.array([signs[li][ki] for li, ki in self.owner], dtype=float)
            self._systems[key] = (sysm, self.rows @ sysm.A, sigma)
        return self._systems[key]

    def system(self, signs) -> _System:
        return self._kinks(signs)[0]

    def first_crossing(self, signs, y, y_end, d, flipped):
        """(s, kink row) of the first kink crossing in [0, d] from y, or None."""
        sysm, rate_rows, sigma = self._kinks(signs)
        rows = self.rows
        k0, k1 = sigma * (rows @ y), sigma * (rows @ y_end)
        r0, r1 = sigma * (rate_rows @ y), sigma * (rate_rows @ y_end)
        if not ((k1 < 0) | ((r0 < 0) & (r1 > 0))).any():
            return None  # no kink ends on its other side or turns towards it

        def root(row, hi):  # where row . y(s) crosses zero in [0, hi], on the exact solution
            from scipy.optimize import brentq  # heavy: scipy (~1 s to import)

            def f(s):
                return float(row @ sysm.exact(y, s))

            return brentq(f, 0.0, hi, xtol=EVENT_XTOL, rtol=8.9e-16, maxiter=500)

        best = None
        for j in range(len(self.owner)):
            if k0[j] <= 0 and j in flipped:
                continue  # just crossed: it sits on zero
            hi = None
            if k1[j] < 0:
                hi = d
            elif r0[j] < 0 < r1[j]:  # an interior extremum towards the other side
                s_ext = root(rate_rows[j], d)
                if sigma[j] * float(rows[j] @ sysm.exact(y, s_ext)) < 0:
                    hi = s_ext
            if hi is None:
                continue
            if k0[j] <= 0:
                return 0.0, j
            s = root(rows[j], hi)
            if best is None or s < best[0]:
                best = (s, j)
        return best


class _Run:
    """One run of the car with switching links: the kinks' signs, the events, the samples."""

    def __init__(self, p, mechanical_matrices, n_t):
        self.p = p
        self.links = links(p)
        self.base = mechanical_matrices(without_switching_links(p))
        self.signs: list[tuple[int, ...]] | None = None
        self.events: list = []
        self.landing = 0.0  # the tire's closing speed at its last touchdown [m/s]
        self.t = 0.0  # the time the run has reached [s]
        self.out = {"X": np.zeros((n_t, 8)), "acc": np.zeros((n_t, 4)), "road": np.zeros((n_t, 3))}
        for name in ("tire_force", "touchdown", "stop_force", "seat_force"):
            self.out[name] = np.zeros(n_t)
        self.out["contact"], self.out["seat_contact"] = np.ones(n_t), np.ones(n_t)

    def classify(self, piece: _Piece, y) -> None:
        """Every kink's sign at y (a kink at zero counts as positive)."""
        values = piece.rows @ y
        self.signs = [
            tuple(_sign(float(values[j])) for j, (li, _) in enumerate(piece.owner) if li == i)
            for i in range(len(self.links))
        ]

    def advance(self, piece: _Piece, y, span: float):
        """y after span [s] on the piece, every kink crossing resolved (scan of EVENT_SCAN)."""
        assert self.signs is not None
        signs = self.signs
        nsub = max(1, math.ceil(span / EVENT_SCAN - 1e-9))
        d = span / nsub
        t = self.t
        for _ in range(nsub):
            left, exact, flipped = d, False, set()
            while left > 0:
                sysm = piece.system(signs)
                y_end = sysm.exact(y, left) if exact else sysm.phi(left) @ y
                hit = piece.first_crossing(signs, y, y_end, left, flipped)
                if hit is None:
                    y, t = y_end, t + left
                    break
                s, j = hit
                if s > 0:
                    y, flipped = sysm.exact(y, s), set()
                t, left, exact = t + s, left - s, True
                li, ki = piece.owner[j]
                rate = float(piece.rows[j] @ (sysm.A @ y))
                flip = list(signs[li])
                flip[ki] = -flip[ki]
                signs[li] = tuple(flip)
                flipped.add(j)
                name = self.links[li].name
                if name == "tire" and flip[0] > 0:
                    self.landing = rate
                self.events.append((t, name, ki, flip[ki], rate))
        return y

    def sample(self, i: int, piece: _Piece, y) -> None:
        """The outputs at sample i from the augmented state y."""
        p, out, m, c = self.p, self.out, piece.m, piece.c
        w = y[8 : 8 + m]
        gc = piece.G.T @ c
        z = float(w @ c)
        x = y[:8]
        out["X"][i] = x
        out["road"][i] = [z, w @ gc, w @ (piece.G.T @ gc)]
        out["acc"][i] = (piece.system(self.signs).A @ y)[4:8]
        out["touchdown"][i] = self.landing
        forces = {link.name: _force(link, s, y, z) for link, s in zip(self.links, self.signs or [])}
        signs = {link.name: s for link, s in zip(self.links, self.signs or [])}
        delta = (p["M_h"] + p["M_b"] + p["M_s"] + p["M_u"]) * GRAVITY / p["K_t"]
        load = (p["M_h"] + p["M_b"]) * GRAVITY
        if "tire" in forces:
            out["tire_force"][i] = p["K_t"] * delta + forces["tire"]
            out["contact"][i] = 1.0 if signs["tire"][0] > 0 else 0.0
        else:
            out["tire_force"][i] = p["K_t"] * (delta + z - x[_U])
            out["contact"][i] = 1.0 if out["tire_force"][i] >= 0 else 0.0
        if "seat_cushion" in forces:
            out["seat_force"][i] = load + forces["seat_cushion"]
            out["seat_contact"][i] = 1.0 if min(signs["seat_cushion"]) > 0 else 0.0
        else:
            out["seat_force"][i] = (
                load + p["K_c"] * (x[_S] - x[_B]) + p["C_c"] * (x[4 + _S] - x[4 + _B])
            )
            out["seat_contact"][i] = 1.0 if out["seat_force"][i] >= 0 else 0.0
        if "bump_stops" in forces:
            out["stop_force"][i] = forces["bump_stops"]


def _force(link: _Link, signs, y, z_y: float) -> float:
    """The link's force [N] (equilibrium coordinates) at y for its kinks' signs."""
    F = link.law(signs)
    return float(np.dot(F.a, y[:4]) + np.dot(F.b, y[4:8]) + F.c * z_y + F.e)


def samples_by_piece(pieces, t: np.ndarray) -> list[np.ndarray]:
    """Per road piece (start, end, ...), the indices of the times t [s] (sorted) in it:
    a time within 1 ns before a piece's start is in that piece (right-hand limits)."""
    which = np.searchsorted([pc[0] for pc in pieces], t + _SNAP, side="right") - 1
    return [np.nonzero(which == k)[0] for k in range(len(pieces))]


def solve_links(pieces, t: np.ndarray, p: Mapping[str, float], mechanical_matrices) -> dict:
    """The exact response with the switching links of p at the sample times t (from rest).

    ``pieces``: the road as [(start, end, G, c, w0)] (z_y = c w, w' = G w), the first
    one from -inf (the flat road before the profile); for ``mechanical_matrices`` see
    qcfmu.reference.  Returns a dict of arrays: X (states), acc, road (z, z', z''),
    tire_force, contact, touchdown, seat_force, seat_contact, stop_force, and
    ``events``: (time [s], link, kink index, the kink's new sign, its rate [unit/s]).
    """
    run = _Run(p, mechanical_matrices, t.size)
    x, t_last = np.zeros(8), float(t[-1])
    for idx, (start, end, G, c, w0) in zip(samples_by_piece(pieces, t), pieces):
        piece = _Piece(run.base, run.links, G, c)
        y = np.concatenate([x, w0, [1.0]])
        if not math.isfinite(start):  # at rest on the flat road before the profile
            run.classify(piece, y)
            for i in idx:
                run.sample(i, piece, y)
            continue
        run.t = start
        stops = [(float(t[i]), i) for i in idx]
        if math.isfinite(end):
            stops.append((end, None))
        elif not stops or stops[-1][0] < t_last:
            stops.append((t_last, None))
        for t_stop, i in stops:
            if t_stop > run.t:
                y = run.advance(piece, y, t_stop - run.t)
                run.t = t_stop
            if i is not None:
                run.sample(i, piece, y)
        x = y[:8]
        if run.t >= t_last:
            break
    run.out["events"] = run.events
    return run.out

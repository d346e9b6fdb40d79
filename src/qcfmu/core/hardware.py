"""The car's four switchable links on the mechanism of :mod:`qcfmu.core.links` (used by the FMU).

Equilibrium coordinates, every coordinate positive up, g = GRAVITY; each force
below is the link's *total* force (static load included); the equations of
motion use it less its static value (gravity is dropped).  docs/hardware.md
states the same equations, the defaults and where they come from.

- ``tire`` on the wheel, from the road: compression d_t = d_t0 + z_y - z_u,
  d_t0 = (M_h+M_b+M_s+M_u) g / K_t; force K_t d_t.  Unilateral: 0 while
  d_t <= 0 (regimes ``contact``, ``flight``).
- ``seat_cushion`` on the lower body, from the sprung mass: compression
  d_c = d_c0 + z_s - z_b, d_c0 = (M_h+M_b) g / K_c; F_c = K_c d_c + C_c (v_s - v_b).
  Unilateral: max(0, F_c) while d_c > 0, 0 while d_c <= 0 (regimes ``pushing``,
  ``released`` (d_c > 0 but F_c <= 0), ``separated`` (d_c <= 0)).
- ``damper`` between sprung mass and wheel, extension speed w = v_s - v_u, its
  force F_d pulling the bodies together (on the sprung mass -F_d): linear C_s w;
  bilinear C_s_rebound w (0 <= w <= v_knee), C_s_compression w
  (-v_knee <= w <= 0), C_s_rebound v_knee + C_s_rebound_high (w - v_knee)
  (w >= v_knee), -C_s_compression v_knee + C_s_compression_high (w + v_knee)
  (w <= -v_knee): continuous at 0 and at the knees.
- ``bump_stops`` between sprung mass and wheel, travel s = z_s - z_u: on the
  sprung mass K_stop (-s - stop_clearance_compression) while s <
  -stop_clearance_compression (the compression stop pushes the bodies apart),
  -K_stop (s - stop_clearance_rebound) while s > stop_clearance_rebound (the
  rebound stop pulls them together), else 0.

The suspension spring K_s and the thorax-pelvis link stay linear
(:func:`qcfmu.core.car.link_forces`); Newton's law is :func:`qcfmu.core.car.newton`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from .car import OUTPUT_NAMES, link_forces, newton, signals
from .links import Guard, Link, LinkedCar, Regime
from .parameters import (
    BILINEAR,
    ON,
    UNILATERAL,
    static_seat_deflection,
    static_seat_load,
    static_tire_deflection,
)

#: The link outputs of the car FMU, after OUTPUT_NAMES, contact and touchdown_velocity.
LINK_OUTPUTS = ("seat_force", "seat_in_contact", "stop_force")
#: Every output of the car FMU, in order.
OUTPUTS = (*OUTPUT_NAMES, "contact", "touchdown_velocity", *LINK_OUTPUTS)
#: The links' order in a HardwareCar (regime codes are indices into each link's regimes).
TIRE, SEAT, DAMPER, STOPS = range(4)
#: Where the links' total forces and the tire's signals sit in OUTPUTS.
_FORCE_AT = {
    TIRE: OUTPUTS.index("tire_force"),
    SEAT: OUTPUTS.index("seat_force"),
    STOPS: OUTPUTS.index("stop_force"),
}
_TIRE_DEFLECTION, _TIRE_FORCE = OUTPUTS.index("tire_deflection"), OUTPUTS.index("tire_force")
_CONTACT = OUTPUTS.index("contact")


def tire(p: Mapping[str, float]) -> Link:
    """The tire: K_t d_t, and with tire_contact = unilateral 0 while d_t <= 0."""
    s = signals()
    static = p["K_t"] * static_tire_deflection(p)
    d_t = static_tire_deflection(p) * s["one"] + s["z_y"] - s["z_u"]  # compression [m]
    force = link_forces(p)["tire"]
    if p["tire_contact"] != UNILATERAL:
        return Link("tire", (Regime("contact", force),), static)
    return Link(
        "tire",
        (
            Regime("contact", force, (Guard(d_t, 1, "lift-off"),)),
            Regime("flight", -static * s["one"], (Guard(-d_t, 0, "touchdown"),)),
        ),
        static,
    )


def seat_cushion(p: Mapping[str, float]) -> Link:
    """The cushion: F_c, and with seat_contact = unilateral max(0, F_c) while d_c > 0."""
    s = signals()
    static = static_seat_load(p)
    force = link_forces(p)["seat_cushion"]
    if p["seat_contact"] != UNILATERAL:
        return Link("seat_cushion", (Regime("pushing", force),), static)
    d_c = static_seat_deflection(p) * s["one"] + s["z_s"] - s["z_b"]  # compression [m]
    F_c = static * s["one"] + force  # the cushion's push [N]
    free = -static * s["one"]
    return Link(
        "seat_cushion",
        (
            Regime(
                "pushing",
                force,
                (Guard(F_c, 1, "release"), Guard(d_c, 2, "separation")),
            ),
            Regime("released", free, (Guard(-F_c, 0, "touchdown"), Guard(d_c, 2, "separation"))),
            Regime("separated", free, (Guard(-d_c, 0, "touchdown"),)),
        ),
        static,
    )


def damper(p: Mapping[str, float]) -> Link:
    """The damper's force on the sprung mass, -F_d(w): linear or bilinear."""
    s = signals()
    w = s["v_s"] - s["v_u"]
    if p["damper"] != BILINEAR:
        return Link("damper", (Regime("linear", -p["C_s"] * w),))
    knee = p["v_knee"]
    c_r, c_c = p["C_s_rebound"], p["C_s_compression"]
    c_rh, c_ch = p["C_s_rebound_high"], p["C_s_compression_high"]
    one = s["one"]
    return Link(
        "damper",
        (
            Regime(
                "rebound",
                -c_r * w,
                (Guard(w, 1, "compression"), Guard(knee * one - w, 2, "rebound knee")),
            ),
            Regime(
                "compression",
                -c_c * w,
                (Guard(-w, 0, "rebound"), Guard(w + knee * one, 3, "compression knee")),
            ),
            Regime(
                "rebound high",
                -(c_r * knee * one + c_rh * (w - knee * one)),
                (Guard(w - knee * one, 0, "rebound knee"),),
            ),
            Regime(
                "compression high",
                -(-c_c * knee * one + c_ch * (w + knee * one)),
                (Guard(-knee * one - w, 1, "compression knee"),),
            ),
        ),
    )


def bump_stops(p: Mapping[str, float]) -> Link:
    """The stops' force on the sprung mass (positive up: the compression stop pushes)."""
    s = signals()
    zero = np.zeros_like(s["one"])
    if p["bump_stops"] != ON:
        return Link("bump_stops", (Regime("off", zero),))
    travel = s["z_s"] - s["z_u"]
    c_comp = p["stop_clearance_compression"] * s["one"]
    c_reb = p["stop_clearance_rebound"] * s["one"]
    k = p["K_stop"]
    return Link(
        "bump_stops",
        (
            Regime(
                "free",
                zero,
                (
                    Guard(travel + c_comp, 1, "compression stop"),
                    Guard(c_reb - travel, 2, "rebound stop"),
                ),
            ),
            Regime(
                "compression stop", k * (-travel - c_comp), (Guard(-travel - c_comp, 0, "free"),)
            ),
            Regime("rebound stop", -k * (travel - c_reb), (Guard(travel - c_reb, 0, "free"),)),
        ),
    )


class HardwareCar:
    """The car with its four links (:func:`tire`, :func:`seat_cushion`, :func:`damper`,
    :func:`bump_stops`) on one LinkedCar: the exact step and the outputs.

    ``regimes``: each link's regime code (None before the first step);
    ``touchdown_velocity`` [m/s]: the tire's gap rate v_y - v_u at its last
    touchdown (0 before any); ``events``: the last step's switches (see LinkedCar).
    """

    def __init__(self, params: Mapping[str, float]):
        p = self.params = dict(params)
        self._base = link_forces(p)
        self._spring = p["K_s"] * (signals()["z_u"] - signals()["z_s"])
        self.unilateral_tire = p["tire_contact"] == UNILATERAL
        self.unilateral_seat = p["seat_contact"] == UNILATERAL
        self.car = LinkedCar((tire(p), seat_cushion(p), damper(p), bump_stops(p)), self._newton)
        self.touchdown_velocity = 0.0
        self._buffer = self.step_vector(np.zeros(8), 0.0)
        #: OUTPUTS at the end of the last step (held road), or after shift()
        self.last: list[float] = []
        #: state, road height, Flow outputs and regimes of ``last``
        self._at: tuple = ([], 0.0, [], None)
        self._plans: dict[tuple[int, ...], tuple[list, list]] = {}

    def _newton(self, forces: Sequence[np.ndarray]) -> list[np.ndarray]:
        F = dict(self._base)
        F["tire"] = forces[TIRE]
        F["seat_cushion"] = forces[SEAT]
        F["suspension"] = self._spring + forces[DAMPER] + forces[STOPS]
        acc = newton(self.params, F)
        return [acc[n] for n in ("a_h", "a_b", "a_s", "a_u")]

    @property
    def regimes(self) -> tuple[int, ...] | None:
        return self.car.regimes

    @regimes.setter
    def regimes(self, value: Sequence[int] | None) -> None:
        if value is not None:
            value = tuple(int(r) for r in value)
            links = self.car.links
            if len(value) != len(links) or not all(
                0 <= r < len(link.regimes) for r, link in zip(value, links)
            ):
                raise ValueError(
                    f"link regimes {value!r} do not match this car's links "
                    f"({', '.join(f'{k.name}: {len(k.regimes)}' for k in links)})"
                )
        self.car.regimes = value

    @property
    def events(self) -> list[tuple[float, str, str, float]]:
        return self.car.events

    @staticmethod
    def step_vector(x, z: float, v: float = 0.0, a: float = 0.0, F: float = 0.0) -> np.ndarray:
        """y = [x, z, v, a, F, 1] (links.N_Y values), a new array."""
        return np.concatenate((x, (z, v, a, F, 1.0)))

    def _y(self, x, z: float, v: float, a: float, F: float) -> np.ndarray:
        """step_vector in a buffer of this car (valid until the next call)."""
        y = self._buffer
        y[:8] = x
        y[8:12] = z, v, a, F
        return y

    def step(
        self, x: np.ndarray, h: float, z: float, v: float, a: float, F: float = 0.0
    ) -> np.ndarray:
        """The state after h [s] from x, with the road held (z, v, a) and F_act = F.

        ``last`` then holds the OUTPUTS at the step's end, with the held road there.
        """
        car = self.car
        y = car.step(self._y(x, z, v, a, F), h)
        for _, link, event, rate in car.events:
            if link == "tire" and event == "touchdown":
                self.touchdown_velocity = -rate  # the guard is -d_t: d_t' = v_y - v_u
        x_end = y[:8].copy()
        self._at = (x_end.tolist(), float(y[8]), car.out, car.regimes)
        self.last = self._compose(*self._at)
        return x_end

    def shift(self, dz: float, dF: float) -> list[float] | None:
        """``last`` with the road height and F_act moved by dz [m] and dF [N] in the same
        regimes (the outputs are affine in them); None where a guard fails there or
        ``last`` is not of the current regimes."""
        x, z, out, regimes = self._at
        if regimes is None or regimes != self.car.regimes:
            return None
        moved, guards = self._plan(regimes)
        for j, a, b in guards:
            if out[j] + a * dz + b * dF < 0:
                return None
        out, last = list(out), self.last
        for j, a, b in guards:
            out[j] += a * dz + b * dF
        for j, at, a, b in moved:
            out[j] += a * dz + b * dF
            if at is not None:  # (the damper's force is no output)
                last[at] = out[j]
        z += dz
        last[_TIRE_DEFLECTION] = z - x[3]
        if not self.unilateral_tire:
            last[_CONTACT] = 1.0 if last[_TIRE_FORCE] >= 0 else 0.0
        self._at = (x, z, out, regimes)
        return last

    def _plan(self, regimes: tuple[int, ...]):
        """(outputs that depend on z_y or F_act: (Flow output, OUTPUTS index, d/dz_y,
        d/dF_act); guards that do: (Flow output, d/dz_y, d/dF_act)) of a combination."""
        plan = self._plans.get(regimes)
        if plan is None:
            fz, fF = self.car.flow(regimes).feedthrough
            n = 4 + len(self.car.links)
            at = {**{i: 8 + i for i in range(4)}, **{4 + k: i for k, i in _FORCE_AT.items()}}
            moved = [(j, at.get(j), fz[j], fF[j]) for j in range(n) if fz[j] or fF[j]]
            guards = [(j, fz[j], fF[j]) for j in range(n, len(fz)) if fz[j] or fF[j]]
            plan = self._plans[regimes] = (moved, guards)
        return plan

    def outputs(self, x: np.ndarray, z_y: float, F: float = 0.0) -> list[float]:
        """The car FMU's OUTPUTS for state x, road height z_y [m] and F_act [N]."""
        regimes, out = self.car.outputs(self._y(x, z_y, 0.0, 0.0, F))
        self._at = (x.tolist(), z_y, out, regimes)
        self.last = self._compose(*self._at)
        return self.last

    def _compose(self, x: list[float], z_y: float, out: list[float], regimes) -> list[float]:
        """OUTPUTS from the state, the road height and the Flow outputs (accelerations,
        the links' total forces) in the regimes."""
        tire_force, seat_force = out[4 + TIRE], out[4 + SEAT]
        contact = regimes[TIRE] == 0 if self.unilateral_tire else tire_force >= 0
        seated = regimes[SEAT] == 0 if self.unilateral_seat else seat_force >= 0
        return [
            *x,
            *out[:4],
            z_y - x[3],
            tire_force,
            x[2] - x[3],
            1.0 if contact else 0.0,
            self.touchdown_velocity,
            seat_force,
            1.0 if seated else 0.0,
            out[4 + STOPS],
        ]


class LinearLinks:
    """LINK_OUTPUTS of the paper's linear car, with what depends only on the parameters
    looked up once: the cushion's total force (M_h+M_b) g + K_c (z_s - z_b) + C_c (v_s - v_b)
    [N], 1 where it is >= 0, and no stop.  ``params``: the parameters it was made for."""

    def __init__(self, p: Mapping[str, float]):
        self.params = p
        #: (M_h + M_b) g [N], K_c [N/m], C_c [N.s/m]: the seat force's constants
        self.seat = (static_seat_load(p), p["K_c"], p["C_c"])

    def outputs(self, x: Sequence[float]) -> list[float]:
        """LINK_OUTPUTS at state x."""
        static, K_c, C_c = self.seat
        seat = static + K_c * (x[2] - x[1]) + C_c * (x[6] - x[5])
        return [seat, 1.0 if seat >= 0 else 0.0, 0.0]

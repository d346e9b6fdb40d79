"""The car: the 4-DOF quarter-car equations and their exact step (used by the FMU).

State ``x = [z_h, z_b, z_s, z_u, v_h, v_b, v_s, v_u]``: displacements [m] from
static equilibrium (positive up) and their velocities [m/s].  Inputs: road
height ``z_y`` [m] under the tire and actuator force ``F_act`` [N], which
pushes the sprung mass up (+F_act) and the wheel down (-F_act).

    x' = A x + B [z_y, F_act]

Integration over a communication step of length h (second-order hold):
the road is taken as ``z_y(t + tau) = z + v tau + a tau^2 / 2`` from the value,
slope and curvature given at the step's start, and F_act as constant.  The
hold's generator is appended to the state and the augmented 12x12 system is
integrated exactly with its matrix exponential, so the only error is the
hold's: zero for polynomial road pieces of degree <= 2 (step, trapezoid, flat
road), and for smooth road pieces a local error O(h^4) in the state, hence a
global error O(h^3) (see docs/numerics.md).  Discretisations are cached per
step size rounded to 1 ps, so a master whose step sizes jitter by a few
nanoseconds' rounding reuses them.

The matrix exponential is computed here with numpy only (scaling and squaring
of a Taylor series), so the FMU needs no scipy.  The reference solver
(reference.py) assembles its own matrices and uses scipy: it shares no code
with this module.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping
from typing import Any

import numpy as np

from .parameters import static_tire_deflection

STATE_NAMES = ("z_h", "z_b", "z_s", "z_u", "v_h", "v_b", "v_s", "v_u")
ACCEL_NAMES = ("a_h", "a_b", "a_s", "a_u")
#: The car's outputs, in FMU order (see :meth:`CarModel.outputs`).
OUTPUT_NAMES = (*STATE_NAMES, *ACCEL_NAMES, "tire_deflection", "tire_force", "suspension_travel")
N_STATE = 8
_N_AUG = 12  # state + [z, v, a] road hold + F_act
#: What every force and output is a linear function of: the state, the road height
#: under the tire, the actuator force and a constant.
SIGNALS = (*STATE_NAMES, "z_y", "F_act", "one")


def signals() -> dict[str, np.ndarray]:
    """Each signal as a linear form over SIGNALS (a unit row vector)."""
    eye = np.eye(len(SIGNALS))
    return {name: eye[i] for i, name in enumerate(SIGNALS)}


def link_forces(p: Mapping[str, float]) -> dict[str, np.ndarray]:
    """The force of each link [N] from static equilibrium, as a linear form over SIGNALS.

    Each is the force the link exerts on the body above it, positive up (the
    body below feels its opposite):

    - ``thorax_pelvis`` on the head:          K_p (z_b - z_h) + C_p (v_b - v_h)
    - ``seat_cushion`` on the lower body:     K_c (z_s - z_b) + C_c (v_s - v_b)
    - ``suspension`` on the sprung mass:      K_s (z_u - z_s) + C_s (v_u - v_s)
    - ``tire`` (a pure spring) on the wheel:  K_t (z_y - z_u)
    - ``actuator`` on the sprung mass:        F_act (and -F_act on the wheel)
    """
    s = signals()
    z_h, z_b, z_s, z_u = s["z_h"], s["z_b"], s["z_s"], s["z_u"]
    v_h, v_b, v_s, v_u = s["v_h"], s["v_b"], s["v_s"], s["v_u"]
    return {
        "thorax_pelvis": p["K_p"] * (z_b - z_h) + p["C_p"] * (v_b - v_h),
        "seat_cushion": p["K_c"] * (z_s - z_b) + p["C_c"] * (v_s - v_b),
        "suspension": p["K_s"] * (z_u - z_s) + p["C_s"] * (v_u - v_s),
        "tire": p["K_t"] * (s["z_y"] - z_u),
        "actuator": s["F_act"],
    }


def accelerations(p: Mapping[str, float]) -> dict[str, np.ndarray]:
    """Newton's law for each body [m/s2] with the paper's links, as linear forms over SIGNALS."""
    return newton(p, link_forces(p))


def newton(p: Mapping[str, float], F: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Newton's law for each body [m/s2] with the link forces F (as link_forces names them):

    M_h a_h = F_thorax_pelvis
    M_b a_b = F_seat_cushion - F_thorax_pelvis
    M_s a_s = F_suspension - F_seat_cushion + F_act
    M_u a_u = F_tire - F_suspension - F_act
    """
    return {
        "a_h": F["thorax_pelvis"] / p["M_h"],
        "a_b": (F["seat_cushion"] - F["thorax_pelvis"]) / p["M_b"],
        "a_s": (F["suspension"] - F["seat_cushion"] + F["actuator"]) / p["M_s"],
        "a_u": (F["tire"] - F["suspension"] - F["actuator"]) / p["M_u"],
    }


def output_equations(p: Mapping[str, float]) -> dict[str, np.ndarray]:
    """Every output of OUTPUT_NAMES as a linear form over SIGNALS.

    The states themselves; the accelerations; ``tire_deflection`` = z_y - z_u
    (positive = compressed beyond static); ``tire_force`` = K_t (delta_st + z_y
    - z_u), the road's push on the wheel with the static load included
    (negative = the wheel has left the road); ``suspension_travel`` = z_s - z_u
    (positive = extended).
    """
    s = signals()
    delta_st = static_tire_deflection(p)
    out = {name: s[name] for name in STATE_NAMES}
    out.update(accelerations(p))
    out["tire_deflection"] = s["z_y"] - s["z_u"]
    out["tire_force"] = p["K_t"] * delta_st * s["one"] + link_forces(p)["tire"]
    out["suspension_travel"] = s["z_s"] - s["z_u"]
    return out


def state_norm(x) -> float:
    """|x|: the Euclidean norm of the 8 states [m and m/s mixed] (inf or NaN if one is)."""
    return math.hypot(*x[:8])


def _matrix(forms: Mapping[str, np.ndarray], names: tuple[str, ...]) -> np.ndarray:
    return np.array([forms[n] for n in names])


def system_matrices(p: Mapping[str, float]) -> tuple[np.ndarray, np.ndarray]:
    """A (8x8) and B (8x2, columns z_y and F_act) of x' = A x + B u."""
    rows = _matrix(
        {**{f"z_{b}": signals()[f"v_{b}"] for b in "hbsu"}, **accelerations(p)},
        ("z_h", "z_b", "z_s", "z_u", *ACCEL_NAMES),
    )
    return rows[:, :N_STATE].copy(), rows[:, N_STATE : N_STATE + 2].copy()


def expm(M: np.ndarray) -> np.ndarray:
    """Matrix exponential by scaling and squaring of a 20-term Taylor series."""
    norm = float(np.abs(M).sum(axis=0).max())
    s = max(0, int(math.ceil(math.log2(norm / 0.25)))) if norm > 0.25 else 0
    X = M / (2.0**s)
    n = M.shape[0]
    E = np.eye(n)
    term = np.eye(n)
    for k in range(1, 21):
        term = term @ X / k
        E = E + term
    for _ in range(s):
        E = E @ E
    return E


#: Inputs or transition entries beyond this are treated as absurd.
HUGE = 1.0e50
#: Allowed equilibrium error of a step's transition matrix [m per m] (see CarModel.integrable).
MAX_RESIDUAL = 1.0e-6
#: The largest float: a state norm at most this is finite.
_FINITE = sys.float_info.max
#: An equilibrium of the car: the road held at z_y = 1 m with every body displaced by 1 m.
_REST_SHIFT = np.array([1.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0])


class CarModel:
    """The car's state and its exact second-order-hold step.

    ``step(h, z, v, a, F)`` advances the state by h [s] with the road hold
    (z [m], v [m/s], a [m/s2]) and actuator force F [N] given at the step's
    start.  Parameters are a full mapping of the 11 car parameters
    (see parameters.car_parameters).

    Public attributes: ``x`` (the state), ``params``, ``A`` and ``B``,
    ``generator`` (the 12x12 generator of the state with the road hold and
    F_act appended), ``delta_static`` [m], ``feedthrough_z`` and
    ``feedthrough_F`` (d outputs / d z_y and d F_act), ``last_h`` (the step
    size of the last transition computed: a step of that size needs no new
    matrix exponential).
    """

    def __init__(self, params: Mapping[str, float]):
        # [x; z; v; a; F; 1]: the state, the step's inputs and the constant the fused map
        # reads; the memoryviews (format "d") write and read single entries and lists at a
        # fraction of numpy's cost per call
        self._y13 = np.zeros(13)
        self._y13[12] = 1.0
        self._y_view: Any = self._y13.data
        self._r = np.zeros(N_STATE + len(OUTPUT_NAMES))  # the fused map's product
        self._r_view: Any = self._r.data
        self.set_parameters(params)

    @property
    def x(self) -> np.ndarray:
        """The state [m, m/s] (a copy: the car moves on without it)."""
        return self._y13[:8].copy()

    @x.setter
    def x(self, value) -> None:
        self._y13[:8] = value

    def set_parameters(self, params: Mapping[str, float]) -> None:
        self.params = dict(params)
        self.A, self.B = system_matrices(self.params)
        self.delta_static = static_tire_deflection(self.params)
        M = np.zeros((_N_AUG, _N_AUG))
        M[:8, :8] = self.A
        M[:8, 8] = self.B[:, 0]  # z_y drives the tire spring
        M[:8, 11] = self.B[:, 1]  # F_act
        M[8, 9] = 1.0  # z' = v
        M[9, 10] = 1.0  # v' = a
        self.generator = M
        self._cache: dict[int, np.ndarray] = {}
        self._integrable: set[int] = set()
        self.last_h: float | None = None
        self._last_key: int | None = None
        self._last_T = np.zeros((N_STATE, _N_AUG))
        self._y = np.zeros(_N_AUG)
        # Outputs as one linear map of [x, z_y, F_act, 1] (the SIGNALS).
        C = _matrix(output_equations(self.params), OUTPUT_NAMES)
        self._C = C
        self._w = np.zeros(len(SIGNALS))
        self._w[-1] = 1.0
        self._fused: dict[int, np.ndarray] = {}
        #: step size -> fused map, while prepared (see :meth:`fast_map`)
        self.fast_maps: dict[float, np.ndarray] = {}
        #: d(outputs)/d(z_y) and d(outputs)/d(F_act): the direct feedthrough columns.
        self.feedthrough_z: list[float] = C[:, SIGNALS.index("z_y")].tolist()
        self.feedthrough_F: list[float] = C[:, SIGNALS.index("F_act")].tolist()

    def try_parameters(self, params: Mapping[str, float]) -> bool:
        """Use these (in-range) parameters if the equations of motion stay finite.

        In range is not enough: 1e9 N/m over 1e-305 kg is not a finite number.
        Returns False, and keeps the previous parameters, when they overflow.
        """
        previous = self.params
        with np.errstate(over="ignore", invalid="ignore"):
            self.set_parameters(params)
        if math.isfinite(float(abs(self.generator).max())) and math.isfinite(self.delta_static):
            return True
        self.set_parameters(previous)
        return False

    def reset(self) -> None:
        self.x = 0.0

    def transition(self, h: float) -> np.ndarray:
        """The 8x12 map [x; z; v; a; F] -> x(t + h), cached per h rounded to 1 ps."""
        if h == self.last_h:
            return self._last_T
        key = self.cache_key(h)
        T = self._cache.get(key)
        if T is None:
            if len(self._cache) > 256:
                self._cache.clear()
            T = expm(self.generator * h)[:8, :].copy()
            self._cache[key] = T
        if key != self._last_key:
            self.fast_maps.clear()
        self.last_h, self._last_key, self._last_T = h, key, T
        return T

    @staticmethod
    def cache_key(h: float) -> int:
        """The transition cache's key of a step size: h rounded to 1 ps."""
        return round(h * 1e12)

    def prepared(self, h: float) -> bool:
        """Is the transition of step size h (to 1 ps) the last one computed?"""
        return h == self.last_h or self.cache_key(h) == self._last_key

    def integrable(self, h: float) -> tuple[bool, float, float]:
        """Is the step's transition matrix usable?  (ok, residual, peak).

        A road held at z_y = 1 is an equilibrium with every body displaced by
        1 m: the exact transition maps it onto itself, so ``residual`` (the
        largest error of that map [m per m]) is ~1e-15 for a good matrix.
        Scaling and squaring loses that (and everything else) when the system
        is far too stiff for h (tiny masses).  ``peak``: the largest entry.
        ok: residual <= MAX_RESIDUAL and peak < HUGE; a passed step size is
        remembered until the parameters change.  Call under
        ``np.errstate(all="ignore")`` for absurd parameters.
        """
        key = self.cache_key(h)
        if key in self._integrable:
            return True, 0.0, 0.0
        try:
            T = self.transition(h)
            peak = float(abs(T).max())
            residual = float(abs(T[:, :4].sum(axis=1) + T[:, 8] - _REST_SHIFT).max())
        except (ArithmeticError, ValueError):
            return False, math.inf, math.inf
        ok = peak < HUGE and residual <= MAX_RESIDUAL
        if ok:
            if len(self._integrable) > 256:
                self._integrable.clear()
            self._integrable.add(key)
        return ok, residual, peak

    def step(self, h: float, z: float, v: float, a: float, F: float = 0.0) -> np.ndarray:
        """Advance the state by h [s]; returns the new state (a new array)."""
        T = self.transition(h)
        y = self._y
        y[:8] = self._y13[:8]
        y[8] = z
        y[9] = v
        y[10] = a
        y[11] = F
        x = T @ y
        self.x = x
        return x

    def fused(self, h: float) -> np.ndarray:
        """The 23x13 map [x; z; v; a; F; 1] -> [x(t+h); outputs at t+h with the held road].

        The outputs use the road extrapolated by the hold, z + v h + a h^2/2, and F.
        """
        key = self.cache_key(h)
        S = self._fused.get(key)
        if S is None:
            if len(self._fused) > 256:
                self._fused.clear()
            T13 = np.zeros((8, 13))
            T13[:, :12] = self.transition(h)
            hz = np.zeros(13)
            hz[8], hz[9], hz[10] = 1.0, h, 0.5 * h * h
            eF, e1 = np.zeros(13), np.zeros(13)
            eF[11], e1[12] = 1.0, 1.0
            C = self._C
            held = (
                C[:, :8] @ T13
                + np.outer(C[:, 8], hz)
                + np.outer(C[:, 9], eF)
                + np.outer(C[:, 10], e1)
            )
            S = self._fused[key] = np.vstack([T13, held])
        return S

    def fast_map(self, h: float) -> np.ndarray | None:
        """:meth:`fused` of step size h if h is :meth:`prepared`, else None.

        Remembered per step size as given (a master's step sizes jitter by a few
        rounding errors around a few values), so a step of a size seen since the last
        transition was computed costs one dictionary look-up.
        """
        S = self.fast_maps.get(h)
        if S is None and self.prepared(h):
            if len(self.fast_maps) > 64:
                self.fast_maps.clear()
            S = self.fused(h)
            if self.prepared(h):  # fused() may have computed (and made last) another key
                self.fast_maps[h] = S
        return S

    def advance(self, h: float, z: float, v: float, a: float, F: float = 0.0) -> list[float] | None:
        """step() and outputs() in one product: [x(t+h) (8), OUTPUT_NAMES (15)], committed
        (``self.x``); None if x(t+h) is not finite (not committed).

        The outputs assume the held road z + v h + a h^2/2 at t+h.
        """
        return self.advance_by(self.fused(h), z, v, a, F)

    def advance_by(
        self, S: np.ndarray, z: float, v: float, a: float, F: float, limit: float = _FINITE
    ) -> list[float] | None:
        """:meth:`advance` with the step's fused map S (:meth:`fused` or :meth:`fast_map`),
        committed if :func:`state_norm` of x(t+h) is at most ``limit``; otherwise None and
        the state stays x(t) (:attr:`proposed` holds the x(t+h) refused)."""
        y = self._y_view
        y[8] = z
        y[9] = v
        y[10] = a
        y[11] = F
        S.dot(self._y13, self._r)  # the same BLAS product as S @ y, into the buffer
        r = self._r_view.tolist()
        # state_norm(r), its arguments spelled out (a third cheaper than a slice and *)
        if math.hypot(r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7]) <= limit:
            y[:8] = self._r_view[:8]
            return r
        return None

    @property
    def proposed(self) -> np.ndarray:
        """The x(t+h) of the last :meth:`advance_by` (the one refused, if it was)."""
        return self._r[:8].copy()

    def outputs(self, z_y: float, F: float = 0.0) -> list[float]:
        """All OUTPUT_NAMES for the current state, road height z_y [m] and F_act [N]."""
        w = self._w
        w[:8] = self._y13[:8]
        w[8] = z_y
        w[9] = F
        return (self._C @ w).tolist()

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
from typing import Mapping

import numpy as np

from .parameters import static_tire_deflection

STATE_NAMES = ("z_h", "z_b", "z_s", "z_u", "v_h", "v_b", "v_s", "v_u")
ACCEL_NAMES = ("a_h", "a_b", "a_s", "a_u")
#: The car's outputs, in FMU order (see :meth:`CarModel.outputs`).
OUTPUT_NAMES = (*STATE_NAMES, *ACCEL_NAMES, "tire_deflection", "tire_force", "suspension_travel")
N_STATE = 8
_N_AUG = 12  # state + [z, v, a] road hold + F_act


def system_matrices(p: Mapping[str, float]) -> tuple[np.ndarray, np.ndarray]:
    """A (8x8) and B (8x2, columns z_y and F_act) of x' = A x + B u."""
    Mh, Mb, Ms, Mu = p["M_h"], p["M_b"], p["M_s"], p["M_u"]
    Kp, Cp, Kc, Cc = p["K_p"], p["C_p"], p["K_c"], p["C_c"]
    Ks, Cs, Kt = p["K_s"], p["C_s"], p["K_t"]
    A = np.zeros((8, 8))
    B = np.zeros((8, 2))
    A[0:4, 4:8] = np.eye(4)
    # head: Mh zh'' = -Cp (vh - vb) - Kp (zh - zb)
    A[4, [0, 1, 4, 5]] = [-Kp / Mh, Kp / Mh, -Cp / Mh, Cp / Mh]
    # lower body + seat
    A[5, [0, 1, 2, 4, 5, 6]] = [Kp / Mb, -(Kp + Kc) / Mb, Kc / Mb,
                                Cp / Mb, -(Cp + Cc) / Mb, Cc / Mb]
    # sprung mass (+F_act)
    A[6, [1, 2, 3, 5, 6, 7]] = [Kc / Ms, -(Kc + Ks) / Ms, Ks / Ms,
                                Cc / Ms, -(Cc + Cs) / Ms, Cs / Ms]
    B[6, 1] = 1.0 / Ms
    # wheel (-F_act), tire spring to the road
    A[7, [2, 3, 6, 7]] = [Ks / Mu, -(Ks + Kt) / Mu, Cs / Mu, -Cs / Mu]
    B[7, 0] = Kt / Mu
    B[7, 1] = -1.0 / Mu
    return A, B


def expm(M: np.ndarray) -> np.ndarray:
    """Matrix exponential by scaling and squaring of a 20-term Taylor series."""
    norm = float(np.abs(M).sum(axis=0).max())
    s = max(0, int(math.ceil(math.log2(norm / 0.25)))) if norm > 0.25 else 0
    X = M / (2.0 ** s)
    n = M.shape[0]
    E = np.eye(n)
    term = np.eye(n)
    for k in range(1, 21):
        term = term @ X / k
        E = E + term
    for _ in range(s):
        E = E @ E
    return E


class CarModel:
    """The car's state and its exact second-order-hold step.

    ``step(h, z, v, a, F)`` advances the state by h [s] with the road hold
    (z [m], v [m/s], a [m/s2]) and actuator force F [N] given at the step's
    start.  Parameters are a full mapping of the 11 car parameters
    (see parameters.car_parameters).
    """

    def __init__(self, params: Mapping[str, float]):
        self.x = np.zeros(N_STATE)
        self.set_parameters(params)

    def set_parameters(self, params: Mapping[str, float]) -> None:
        self.params = dict(params)
        self.A, self.B = system_matrices(self.params)
        self.delta_static = static_tire_deflection(self.params)
        M = np.zeros((_N_AUG, _N_AUG))
        M[:8, :8] = self.A
        M[:8, 8] = self.B[:, 0]   # z_y drives the tire spring
        M[:8, 11] = self.B[:, 1]  # F_act
        M[8, 9] = 1.0             # z' = v
        M[9, 10] = 1.0            # v' = a
        self._M = M
        self._cache: dict[int, np.ndarray] = {}
        self._last_h = None
        self._last_key = None
        self._last_T = None
        self._y = np.zeros(_N_AUG)
        # Outputs as one linear map of [x, z_y, F_act, 1]:
        # x (8), accelerations (4), tire deflection, tire force, suspension travel.
        C = np.zeros((len(OUTPUT_NAMES), 11))
        C[:8, :8] = np.eye(8)
        C[8:12, :8] = self.A[4:]
        C[8:12, 8:10] = self.B[4:]
        C[12, 8], C[12, 3] = 1.0, -1.0
        Kt = self.params["K_t"]
        C[13, 8], C[13, 3], C[13, 10] = Kt, -Kt, Kt * self.delta_static
        C[14, 2], C[14, 3] = 1.0, -1.0
        self._C = C
        self._w = np.zeros(11)
        self._w[10] = 1.0
        self._y13 = np.zeros(13)
        self._y13[12] = 1.0
        self._fused: dict[int, np.ndarray] = {}
        #: d(outputs)/d(z_y) and d(outputs)/d(F_act): the direct feedthrough columns.
        self.feedthrough_z = C[:, 8].tolist()
        self.feedthrough_F = C[:, 9].tolist()

    def reset(self) -> None:
        self.x = np.zeros(N_STATE)

    def transition(self, h: float) -> np.ndarray:
        """The 8x12 map [x; z; v; a; F] -> x(t + h), cached per h rounded to 1 ps."""
        if h == self._last_h:
            return self._last_T
        key = self.cache_key(h)
        T = self._cache.get(key)
        if T is None:
            if len(self._cache) > 256:
                self._cache.clear()
            T = expm(self._M * h)[:8, :].copy()
            self._cache[key] = T
        self._last_h, self._last_key, self._last_T = h, key, T
        return T

    @staticmethod
    def cache_key(h: float) -> int:
        """The transition cache's key of a step size: h rounded to 1 ps."""
        return round(h * 1e12)

    def step(self, h: float, z: float, v: float, a: float, F: float = 0.0) -> np.ndarray:
        """Advance the state by h [s]; returns the new state (a new array)."""
        T = self.transition(h)
        y = self._y
        y[:8] = self.x
        y[8] = z
        y[9] = v
        y[10] = a
        y[11] = F
        self.x = T @ y
        return self.x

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
            O = C[:, :8] @ T13 + np.outer(C[:, 8], hz) + np.outer(C[:, 9], eF) + np.outer(C[:, 10], e1)
            S = self._fused[key] = np.vstack([T13, O])
        return S

    def advance(self, h: float, z: float, v: float, a: float, F: float = 0.0) -> list[float]:
        """step() and outputs() in one product: returns [x(t+h) (8), OUTPUT_NAMES (15)].

        The outputs assume the held road z + v h + a h^2/2 at t+h; the new state
        is committed (``self.x``); the previous state array is left untouched.
        """
        S = self.fused(h)
        y = self._y13
        y[:8] = self.x
        y[8] = z
        y[9] = v
        y[10] = a
        y[11] = F
        r = S @ y
        self.x = r[:8]
        return r.tolist()

    def outputs(self, z_y: float, F: float = 0.0) -> list[float]:
        """All OUTPUT_NAMES for the current state, road height z_y [m] and F_act [N]."""
        w = self._w
        w[:8] = self.x
        w[8] = z_y
        w[9] = F
        return (self._C @ w).tolist()

"""The suspension control laws (used by SuspensionController.fmu).

The controller reads what the car measures: its tire deflection ``d_t = z_y -
z_u`` [m] and its state (displacements z_* [m] from static equilibrium,
velocities v_* [m/s], positive up), in INPUT_NAMES order.  It returns the
actuator force ``F_act`` [N] between sprung and unsprung mass: +F_act pushes
the sprung mass up, -F_act the wheel down (the car's F_act input).  With the
relative velocity ``v_r = v_s - v_u`` (suspension extending when > 0):

- ``passive``: F = 0.
- ``skyhook-active``: F = -c_sky v_s (a damper to an inertial "sky").
- ``groundhook-active``: F = +c_gnd v_u (a damper between wheel and ground).
- ``hybrid-active``: F = alpha (-c_sky v_s) + (1 - alpha) (c_gnd v_u).
- ``skyhook-semi`` (two-state): a controlled damper, F = -c v_r with
  c = c_max when v_s v_r > 0, else c = c_min.
- ``skyhook-semi-continuous``: F = -c v_r with c = c_sky v_s / v_r clipped to
  [c_min, c_max] (c = c_min where v_s v_r <= 0).
- ``lqr-active``: F = -sum(g_x x) over LQR_STATES: the four deflections (thorax-pelvis
  d_p, seat cushion d_c, suspension d_s, tire d_t) and the four velocities, each
  through a washout (high-pass) filter s / (s + w), w = 2 pi f_washout: ``v - q``
  with q' = w (v - q).  The gains g solve the LQR of :func:`lqr_weights` (or are
  given).

Then ``|F| <= F_max`` (saturation).  The semi-active force is a damper's:
F v_r <= 0 always (dissipative), within [c_min, c_max] |v_r| before the
saturation.  Outputs: ``F_act`` [N], ``damper_c`` [N.s/m] (the controlled
damping of the semi-active laws, 0 for the others) and ``power`` [W] =
F_act v_r (the power the actuator puts into the suspension; <= 0 for the
semi-active laws: power dissipated).

The controller's own state is the washout's ``q`` [m/s] (four values, zero at
rest), advanced by :meth:`Controller.advance` over a communication step with
the velocities held (zero-order hold): q <- a q + (1 - a) v, a = exp(-w h),
exact for that hold.

numpy only (the FMU bundles this module); the CARE of the LQR is solved from
the Hamiltonian's stable invariant subspace, then refined by Newton
(Kleinman) iterations.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from .car import STATE_NAMES, system_matrices
from .parameters import (
    LAWS,
    LQR_STATES,
    OCCUPANT_POINTS,
    ParameterError,
    car_parameters,
    controller_parameters,
    law_name,
)

#: The controller's inputs: the car's tire deflection, then the car's state in its order.
INPUT_NAMES = ("tire_deflection", *STATE_NAMES)
#: The controller's outputs, in FMU order.
OUTPUT_NAMES = ("F_act", "damper_c", "power")
#: Number of washout states (one per velocity fed back).
N_WASHOUT = 4

_DT, _ZH, _ZB, _ZS, _ZU, _VH, _VB, _VS, _VU = range(len(INPUT_NAMES))
_AT_REST = (0.0,) * N_WASHOUT
assert LQR_STATES[:4] == ("d_p", "d_c", "d_s", "d_t")
assert LQR_STATES[4:] == STATE_NAMES[4:]
#: Deflections from the car's displacements relative to the road: d = T (z - z_y),
#: rows d_p = z_h - z_b, d_c = z_b - z_s, d_s = z_s - z_u, d_t = z_y - z_u.
_T = np.array(
    [[1.0, -1.0, 0.0, 0.0], [0.0, 1.0, -1.0, 0.0], [0.0, 0.0, 1.0, -1.0], [0.0, 0.0, 0.0, -1.0]]
)


def lqr_plant(car: Mapping[str, float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A, b, e) of the LQR's design model  x' = A x + b F_act + e v_y.

    x = LQR_STATES: the deflections d and the absolute velocities v; the road
    enters only through its velocity v_y (d_t' = v_y - v_u).  The forces
    depend on differences of displacements only, so z - z_y = T^-1 d carries the
    car's equations over unchanged.
    """
    A_car, B_car = system_matrices(car)
    A = np.zeros((8, 8))
    A[:4, 4:] = _T
    A[4:, :4] = A_car[4:, :4] @ np.linalg.inv(_T)
    A[4:, 4:] = A_car[4:, 4:]
    b = np.concatenate([np.zeros(4), B_car[4:, 1]])
    e = np.zeros(8)
    e[LQR_STATES.index("d_t")] = 1.0
    return A, b, e


def lqr_weights(car: Mapping[str, float], params: Mapping[str, object] | None = None):
    """(A, b, Q, R, N) of the cost  w_body a_s^2 + w_occupant a_occ^2 + w_road d_t^2 +
    w_travel d_s^2 + F^2  on the design model of :func:`lqr_plant`.

    ``params``: controller parameters (the weights and ``occupant``; defaults for the
    rest).  a_occ is a_h (occupant head) or a_b (seat).  The accelerations depend on F
    (a_s directly, a_occ not), hence the cross term N: cost = x'Qx + 2 x'N F + R F^2.
    """
    p = controller_parameters(params)
    A, b, _ = lqr_plant(car)
    head = OCCUPANT_POINTS[int(p["occupant"]) - 1] == "head"
    a_occ = LQR_STATES.index("v_h" if head else "v_b")
    a_s = LQR_STATES.index("v_s")
    tire, travel = (np.eye(8)[LQR_STATES.index(d)] for d in ("d_t", "d_s"))  # d_t, d_s
    Cz = np.array([A[a_s], A[a_occ], tire, travel])
    D = np.array([b[a_s], b[a_occ], 0.0, 0.0])
    W = np.diag([p["w_body"], p["w_occupant"], p["w_road"], p["w_travel"]])
    Q = Cz.T @ W @ Cz
    N = Cz.T @ W @ D
    R = 1.0 + float(D @ W @ D)
    return A, b, Q, R, N


def _lyapunov(Acl: np.ndarray, Qcl: np.ndarray) -> np.ndarray:
    """P with Acl' P + P Acl + Qcl = 0 (Kronecker form; n = 8)."""
    n = Acl.shape[0]
    eye = np.eye(n)
    L = np.kron(eye, Acl.T) + np.kron(Acl.T, eye)
    P = np.linalg.solve(L, -Qcl.reshape(-1, order="F")).reshape((n, n), order="F")
    return 0.5 * (P + P.T)


_WEIGHTS = "w_body, w_occupant, w_road, w_travel"


def care_gain(A: np.ndarray, b: np.ndarray, Q: np.ndarray, R: float, N: np.ndarray) -> np.ndarray:
    """Gain g of the optimal F = -g x for cost x'Qx + 2x'NF + RF^2 (single input).

    Stable invariant subspace of the Hamiltonian, then Kleinman iterations to
    round-off.  ParameterError if no stabilising solution exists (weights
    that leave an undamped mode unobserved).
    """
    n = A.shape[0]
    Ar = A - np.outer(b, N) / R
    Qr = Q - np.outer(N, N) / R
    H = np.block([[Ar, -np.outer(b, b) / R], [-Qr, -Ar.T]])
    lam, V = np.linalg.eig(H)
    scale = max(1.0, float(np.abs(lam).max()))
    stable = lam.real < -1e-9 * scale
    if int(stable.sum()) != n:
        raise ParameterError(
            f"lqr-active: the weights {_WEIGHTS} leave a mode of the car undamped and "
            f"unobserved (the Hamiltonian has eigenvalues on the imaginary axis), so the "
            f"Riccati equation has no solution; raise a weight (each allowed [0, 1e+20]) "
            f"or the car's damping"
        )
    U = V[:, stable]
    try:
        P = np.real(U[n:] @ np.linalg.inv(U[:n]))
    except np.linalg.LinAlgError:
        raise ParameterError(
            f"lqr-active: the Riccati equation has no stabilising solution for the weights "
            f"{_WEIGHTS} (each allowed [0, 1e+20])"
        ) from None
    P = 0.5 * (P + P.T)
    g = (b @ P + N) / R
    for _ in range(3):  # Newton-Kleinman: each step solves a Lyapunov equation
        Acl = A - np.outer(b, g)
        if not np.all(np.linalg.eigvals(Acl).real < 0):
            break
        Qcl = Q - np.outer(N, g) - np.outer(g, N) + R * np.outer(g, g)
        P = _lyapunov(Acl, Qcl)
        g = (b @ P + N) / R
    if not np.all(np.isfinite(g)) or not np.all(np.linalg.eigvals(A - np.outer(b, g)).real < 0):
        raise ParameterError(
            f"lqr-active: the computed gains do not stabilise the car; "
            f"check the weights {_WEIGHTS} (each allowed [0, 1e+20])"
        )
    return g


def lqr_gain(car: Mapping[str, float], params: Mapping[str, object] | None = None) -> np.ndarray:
    """The 8 LQR gains g over LQR_STATES (F_act = -g x) [N/m, N.s/m] of the weights in
    ``params`` (controller parameters; see :func:`lqr_weights`)."""
    return care_gain(*lqr_weights(car, params))


def washout_loop(
    car: Mapping[str, float], gain: Sequence[float] | np.ndarray, f_washout: float
) -> np.ndarray:
    """The continuous-time closed loop of lqr-active with its washout, road at rest:
    the 12x12 matrix of [car state (STATE_NAMES), q]' (F = -g_d d - g_v (v - q))."""
    A_car, B_car = system_matrices(car)
    b = B_car[:, 1]
    g = np.asarray(gain, dtype=float)
    w = 2.0 * math.pi * f_washout
    k = np.concatenate([g[:4] @ _T, g[4:]])  # F = -k x + g_v q (z_y = 0)
    M = np.zeros((12, 12))
    M[:8, :8] = A_car - np.outer(b, k)
    M[:8, 8:] = np.outer(b, g[4:])
    M[8:, 4:8] = w * np.eye(4)
    M[8:, 8:] = -w * np.eye(4)
    return M


class Controller:
    """One control law with its parameters; :meth:`outputs` maps the inputs to the outputs.

    ``params``: controller parameters (see parameters.CONTROLLER_PARAMETERS;
    checked here); ``car``: the car parameters, the design model of
    lqr-active (defaults when None).  ``gain``: lqr-active's gains over
    LQR_STATES (zeros for the other laws).  The washout state ``q`` is the
    caller's (a list of N_WASHOUT floats, zero at rest): :meth:`outputs` reads
    it, :meth:`advance` updates it.
    """

    #: Length of the washout state q.
    n_washout = N_WASHOUT

    def __init__(
        self, params: Mapping[str, object] | None = None, car: Mapping[str, float] | None = None
    ):
        p = controller_parameters(params)
        self.params = p
        self.law = law_name(int(p["law"]))
        self.c_sky, self.c_gnd, self.alpha = p["c_sky"], p["c_gnd"], p["alpha"]
        self.c_min, self.c_max, self.F_max = p["c_min"], p["c_max"], p["F_max"]
        self.gain = np.zeros(8)
        #: Washout corner [rad/s] (0: none, or not lqr-active).
        self.washout = 0.0
        if self.law == "lqr-active":
            self.washout = 2.0 * math.pi * p["f_washout"]
            if int(p["lqr_gains"]) == 1:
                self.gain = np.array([p[f"g_{s}"] for s in LQR_STATES])
            else:
                design = car_parameters(car)
                self.gain = lqr_gain(design, p)
                if p["f_washout"] > 0:
                    self._check_washout(design, p["f_washout"])
        self._gain = self.gain.tolist()
        self._hold: tuple[float, float] = (math.nan, 1.0)  # (h, exp(-w h)) of the last step
        self._compute = getattr(self, "_" + self.law.replace("-", "_"))

    def _check_washout(self, car: Mapping[str, float], f_washout: float) -> None:
        worst = float(np.linalg.eigvals(washout_loop(car, self.gain, f_washout)).real.max())
        if not worst < 0:
            raise ParameterError(
                f"lqr-active: with the washout at f_washout = {f_washout!r} Hz the closed loop "
                f"is unstable (eigenvalue real part {worst:.3g} 1/s); lower f_washout "
                f"(allowed [0, 5] Hz)"
            )

    def outputs(
        self, u: Sequence[float], q: Sequence[float] | None = None
    ) -> tuple[float, float, float]:
        """(F_act [N], damper_c [N.s/m], power [W]) for the inputs u (INPUT_NAMES order)
        and the washout state q (zeros when None)."""
        v_r = u[_VS] - u[_VU]
        F, c = self._compute(u, v_r, _AT_REST if q is None else q)
        F_max = self.F_max
        if F > F_max:
            F = F_max
        elif F < -F_max:
            F = -F_max
        return F, c, F * v_r

    def advance(self, u: Sequence[float], q: list[float], h: float) -> None:
        """Advance the washout state q in place over a step of h [s] with u held."""
        w = self.washout
        if w == 0.0:
            return
        if h != self._hold[0]:
            self._hold = (h, math.exp(-w * h))
        a = self._hold[1]
        for i in range(N_WASHOUT):
            q[i] = a * q[i] + (1.0 - a) * u[_VH + i]

    # -- the laws: (force before saturation, damper_c) --------------------------------
    def _passive(self, u, v_r, q):
        return 0.0, 0.0

    def _skyhook_active(self, u, v_r, q):
        return -self.c_sky * u[_VS], 0.0

    def _groundhook_active(self, u, v_r, q):
        return self.c_gnd * u[_VU], 0.0

    def _hybrid_active(self, u, v_r, q):
        a = self.alpha
        return a * (-self.c_sky * u[_VS]) + (1.0 - a) * (self.c_gnd * u[_VU]), 0.0

    def _skyhook_semi(self, u, v_r, q):
        c = self.c_max if u[_VS] * v_r > 0.0 else self.c_min
        return -c * v_r, c

    def _skyhook_semi_continuous(self, u, v_r, q):
        v_s = u[_VS]
        if v_s * v_r > 0.0:
            c = self.c_sky * v_s / v_r
            c = self.c_min if c < self.c_min else (self.c_max if c > self.c_max else c)
        else:
            c = self.c_min
        return -c * v_r, c

    def _lqr_active(self, u, v_r, q):
        g = self._gain
        return -(
            g[0] * (u[_ZH] - u[_ZB])  # d_p
            + g[1] * (u[_ZB] - u[_ZS])  # d_c
            + g[2] * (u[_ZS] - u[_ZU])  # d_s
            + g[3] * u[_DT]  # d_t
            + g[4] * (u[_VH] - q[0])
            + g[5] * (u[_VB] - q[1])
            + g[6] * (u[_VS] - q[2])
            + g[7] * (u[_VU] - q[3])
        ), 0.0


assert all(hasattr(Controller, "_" + law.replace("-", "_")) for law in LAWS)

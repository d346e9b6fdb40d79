"""The suspension control laws (used by SuspensionController.fmu).

The controller reads the car's state (displacements z_* [m] from static
equilibrium, velocities v_* [m/s], positive up) and returns the actuator
force ``F_act`` [N] between sprung and unsprung mass: +F_act pushes the
sprung mass up, -F_act the wheel down (the car's F_act input).  With the
relative velocity ``v_r = v_s - v_u`` (suspension extending when > 0):

- ``passive``: F = 0.
- ``skyhook-active``: F = -c_sky v_s (a damper to an inertial "sky").
- ``groundhook-active``: F = +c_gnd v_u (a damper between wheel and ground).
- ``hybrid-active``: F = alpha (-c_sky v_s) + (1 - alpha) (c_gnd v_u).
- ``skyhook-semi`` (two-state): a controlled damper, F = -c v_r with
  c = c_max when v_s v_r > 0, else c = c_min.
- ``skyhook-semi-continuous``: F = -c v_r with c = c_sky v_s / v_r clipped to
  [c_min, c_max] (c = c_min where v_s v_r <= 0).
- ``lqr-active``: F = -g . x, full-state feedback; g from the weights on
  comfort, road holding and travel (:func:`lqr_gain`), or given.

Then ``|F| <= F_max`` (saturation).  The semi-active force is a damper's:
F v_r <= 0 always (dissipative), within [c_min, c_max] |v_r| before the
saturation.  Outputs: ``F_act`` [N], ``damper_c`` [N.s/m] (the controlled
damping of the semi-active laws, 0 for the others) and ``power`` [W] =
F_act v_r (the power the actuator puts into the suspension; <= 0 for the
semi-active laws: power dissipated).

numpy only (the FMU bundles this module); the CARE of the LQR is solved from
the Hamiltonian's stable invariant subspace, then refined by Newton
(Kleinman) iterations.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from .car import STATE_NAMES, system_matrices
from .parameters import (
    LAWS,
    LQR_GAIN_STATES,
    ParameterError,
    car_parameters,
    controller_parameters,
    law_name,
)

#: The controller's inputs: the car's state, in the car's order.
INPUT_NAMES = STATE_NAMES
#: The controller's outputs, in FMU order.
OUTPUT_NAMES = ("F_act", "damper_c", "power")
assert LQR_GAIN_STATES == STATE_NAMES

_ZS, _ZU, _VS, _VU = (STATE_NAMES.index(n) for n in ("z_s", "z_u", "v_s", "v_u"))


def lqr_weights(car: Mapping[str, float], w_comfort: float, w_road: float, w_travel: float):
    """(A, b, Q, R, N) of the cost  w_comfort a_s^2 + w_road (z_u - z_y)^2 +
    w_travel (z_s - z_u)^2 + F^2  on the car's x' = A x + b F (road z_y = 0).

    a_s depends on F, hence the cross term N: cost = x'Qx + 2 x'N F + R F^2.
    """
    A, B = system_matrices(car)
    b = B[:, 1]
    rows, ds, ws = [], [], []
    a_s = A[_VS].copy()
    rows.append(a_s)
    ds.append(b[_VS])
    ws.append(w_comfort)
    tire = np.zeros(8)
    tire[_ZU] = 1.0
    rows.append(tire)
    ds.append(0.0)
    ws.append(w_road)
    travel = np.zeros(8)
    travel[_ZS], travel[_ZU] = 1.0, -1.0
    rows.append(travel)
    ds.append(0.0)
    ws.append(w_travel)
    Cz, D, W = np.array(rows), np.array(ds), np.diag(ws)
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
            "lqr-active: the weights w_comfort, w_road, w_travel leave a mode of the car "
            "undamped and unobserved (the Hamiltonian has eigenvalues on the imaginary axis); "
            "raise a weight or the car's C_s")
    U = V[:, stable]
    try:
        P = np.real(U[n:] @ np.linalg.inv(U[:n]))
    except np.linalg.LinAlgError:
        raise ParameterError("lqr-active: the Riccati equation has no stabilising solution "
                             "for these weights") from None
    P = 0.5 * (P + P.T)
    g = (b @ P + N) / R
    for _ in range(3):   # Newton-Kleinman: each step solves a Lyapunov equation
        Acl = A - np.outer(b, g)
        if not np.all(np.linalg.eigvals(Acl).real < 0):
            break
        Qcl = Q - np.outer(N, g) - np.outer(g, N) + R * np.outer(g, g)
        P = _lyapunov(Acl, Qcl)
        g = (b @ P + N) / R
    if not np.all(np.isfinite(g)) or not np.all(np.linalg.eigvals(A - np.outer(b, g)).real < 0):
        raise ParameterError("lqr-active: the computed gains do not stabilise the car; "
                             "check the weights w_comfort, w_road, w_travel")
    return g


def lqr_gain(car: Mapping[str, float], w_comfort: float, w_road: float,
             w_travel: float) -> np.ndarray:
    """The 8 LQR gains g (F_act = -g x, state order STATE_NAMES) [N/m, N.s/m]."""
    return care_gain(*lqr_weights(car, w_comfort, w_road, w_travel))


class Controller:
    """One control law with its parameters; :meth:`outputs` maps a state to the outputs.

    ``params``: controller parameters (see parameters.CONTROLLER_PARAMETERS;
    checked here); ``car``: the car parameters, the design model of
    lqr-active (defaults when None).
    """

    def __init__(self, params: Mapping[str, object] | None = None,
                 car: Mapping[str, float] | None = None):
        p = controller_parameters(params)
        self.params = p
        self.law = law_name(int(p["law"]))
        self.c_sky, self.c_gnd, self.alpha = p["c_sky"], p["c_gnd"], p["alpha"]
        self.c_min, self.c_max, self.F_max = p["c_min"], p["c_max"], p["F_max"]
        self.gain = np.zeros(8)
        if self.law == "lqr-active":
            if int(p["lqr_gains"]) == 1:
                self.gain = np.array([p[f"g_{s}"] for s in LQR_GAIN_STATES])
            else:
                self.gain = lqr_gain(car_parameters(car), p["w_comfort"], p["w_road"],
                                     p["w_travel"])
        self._gain = self.gain.tolist()
        self._compute = getattr(self, "_" + self.law.replace("-", "_"))

    def outputs(self, x: Sequence[float]) -> tuple[float, float, float]:
        """(F_act [N], damper_c [N.s/m], power [W]) for the state x (STATE_NAMES order)."""
        v_r = x[_VS] - x[_VU]
        F, c = self._compute(x, v_r)
        F_max = self.F_max
        if F > F_max:
            F = F_max
        elif F < -F_max:
            F = -F_max
        return F, c, F * v_r

    # -- the laws: (force before saturation, damper_c) --------------------------------
    def _passive(self, x, v_r):
        return 0.0, 0.0

    def _skyhook_active(self, x, v_r):
        return -self.c_sky * x[_VS], 0.0

    def _groundhook_active(self, x, v_r):
        return self.c_gnd * x[_VU], 0.0

    def _hybrid_active(self, x, v_r):
        a = self.alpha
        return a * (-self.c_sky * x[_VS]) + (1.0 - a) * (self.c_gnd * x[_VU]), 0.0

    def _skyhook_semi(self, x, v_r):
        c = self.c_max if x[_VS] * v_r > 0.0 else self.c_min
        return -c * v_r, c

    def _skyhook_semi_continuous(self, x, v_r):
        v_s = x[_VS]
        if v_s * v_r > 0.0:
            c = self.c_sky * v_s / v_r
            c = self.c_min if c < self.c_min else (self.c_max if c > self.c_max else c)
        else:
            c = self.c_min
        return -c * v_r, c

    def _lqr_active(self, x, v_r):
        g = self._gain
        return -(g[0] * x[0] + g[1] * x[1] + g[2] * x[2] + g[3] * x[3] + g[4] * x[4]
                 + g[5] * x[5] + g[6] * x[6] + g[7] * x[7]), 0.0


assert all(hasattr(Controller, "_" + law.replace("-", "_")) for law in LAWS)

"""The exact closed-loop reference: the car with a suspension controller in the loop.

Independent of the FMUs' code: the car's matrices come from
:mod:`qcfmu.reference` (its own table of links), the control laws are
written here again from the parameter table (as gain vectors for the linear
laws), and the LQR gains are scipy's CARE solution of this module's own cost
matrices.  It imports neither :mod:`qcfmu.core.car` nor
:mod:`qcfmu.core.controller`.

The plant is linear, ``x' = A x + b_z z_y + b_F F`` (x as in
:data:`qcfmu.results.COLUMNS`, +F on the sprung mass, -F on the wheel).  A
linear law is a :class:`Feedback`: F = -k x - k_z z_y - k_q q, where q are the
controller's washout states, q' = w (v - q) (lqr-active: it feeds back the
deflections, the tire's through z_y, and the washed-out velocities v - q; the
other linear laws have k_z = 0, k_q = 0).  So:

- :func:`continuous`: a linear law closes the loop as the linear system of
  [x, q] driven by z_y, solved exactly piece by piece (matrix exponential, the
  road's own generators), like the open-loop reference.
- :func:`sampled`: the sampled-data loop of a co-simulation -- the controller
  samples the state at each communication point ``s_j`` (the uniform grid and
  the road's breakpoints, where the master lands) and its force is held over
  ``[s_j, s_j+1)``.  Exact for *every* law (the switching and saturating ones
  too), since F is constant between samples: ``road_hold="exact"`` integrates
  the true road (superposition: the open-loop exact response plus the exact
  response to the held forces); ``road_hold="second-order"`` samples the road
  the way the car FMU does (value, slope and curvature at s_j held as a
  polynomial), which is the co-simulation's discretisation exactly.  The
  washout states advance from sample to sample with the velocities held, as the
  controller FMU advances them.
- :func:`switching`: the continuous-time loop of the semi-active and the saturating
  laws (not lqr-active), a piecewise-linear system; see the function.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import expm, solve_continuous_are

from qcfmu import reference
from qcfmu.core.parameters import (
    LAWS,
    LQR_STATES,
    OCCUPANT_POINTS,
    SEMI_ACTIVE_LAWS,
    car_parameters,
    controller_parameters,
    law_name,
    nonlinear_links,
)
from qcfmu.core.road import RoadSpec
from qcfmu.results import COLUMNS, Result

#: Laws for which the continuous closed loop is linear (without saturation).
LINEAR_LAWS = ("passive", "skyhook-active", "groundhook-active", "hybrid-active", "lqr-active")
_VS, _VU = 6, 7
_SNAP = 1.0e-9


def plant(p: Mapping[str, float]):
    """(A, b_z, b_F): the car's state space  x' = A x + b_z z_y + b_F F_act  with the
    actuator force F_act [N] (+F on the sprung mass, -F on the wheel)."""
    M = reference.mechanical_matrices(p)[0]
    A, b_z = reference.state_space(p)
    actuator = np.array([0.0, 0.0, 1.0, -1.0])
    return A, b_z, np.concatenate([np.zeros(4), np.linalg.inv(M) @ actuator])


#: lqr-active's deflections d = D z + e_y z_y (z = the four displacements), in the
#: order of parameters.LQR_STATES: thorax-pelvis z_h - z_b, seat cushion z_b - z_s,
#: suspension z_s - z_u, tire z_y - z_u.
_D = np.array([[1.0, -1.0, 0.0, 0.0], [0.0, 1.0, -1.0, 0.0], [0.0, 0.0, 1.0, -1.0]])
_D = np.vstack([_D, [0.0, 0.0, 0.0, -1.0]])
_E_Y = np.array([0.0, 0.0, 0.0, 1.0])


def lqr_plant(p: Mapping[str, float]):
    """(A, b, e): lqr-active's design model  s' = A s + b F + e v_y  on
    s = LQR_STATES (deflections d, absolute velocities v).

    Every link force depends on displacement differences only (K 1 = f), so
    K z - f z_y = K D^-1 d.
    """
    A_x, _, b = plant(p)
    M, _, K, _ = reference.mechanical_matrices(p)
    A = np.zeros((8, 8))
    A[:4, 4:] = _D
    A[4:, :4] = -np.linalg.inv(M) @ K @ np.linalg.inv(_D)
    A[4:, 4:] = A_x[4:, 4:]  # -M^-1 C
    return A, b, np.concatenate([_E_Y, np.zeros(4)])


def lqr_gain(p: Mapping[str, float], ctrl: Mapping[str, object] | None = None) -> np.ndarray:
    """g over LQR_STATES (F = -g s) minimising  w_body a_s^2 + w_occupant a_occ^2 +
    w_road d_t^2 + w_travel d_s^2 + F^2  (a_occ: a_h for occupant = head, a_b for seat;
    the weights from the controller parameters ``ctrl``), by scipy's CARE."""
    c = controller_parameters(ctrl)
    A, b, _ = lqr_plant(p)
    occ = {"head": 4, "seat": 5}[OCCUPANT_POINTS[int(c["occupant"]) - 1]]
    out = np.zeros((4, 8))
    d = np.zeros(4)
    out[0], d[0] = A[6], b[6]  # a_s = (A s)[v_s] + b[v_s] F
    out[1], d[1] = A[occ], b[occ]
    out[2, 3] = 1.0  # d_t
    out[3, 2] = 1.0  # d_s
    W = np.diag([c["w_body"], c["w_occupant"], c["w_road"], c["w_travel"]])
    Q = out.T @ W @ out
    N = out.T @ W @ d
    R = 1.0 + d @ W @ d
    P = solve_continuous_are(A, b[:, None], Q, np.array([[R]]), s=N[:, None])
    return (b @ P + N) / R


@dataclass(frozen=True)
class Feedback:
    """A linear law: F = -k x - k_z z_y - k_q q (before saturation), with the washout
    q' = w (v - q) [w in rad/s] on the velocities v = x[4:]."""

    k: np.ndarray
    k_z: float = 0.0
    k_q: np.ndarray = field(default_factory=lambda: np.zeros(4))
    w: float = 0.0

    def force(self, x: np.ndarray, z: float, q: np.ndarray) -> float:
        return -float(self.k @ x) - self.k_z * z - float(self.k_q @ q)


def linear_gain(law: str, ctrl: Mapping[str, float], p: Mapping[str, float]) -> Feedback:
    """The feedback of a linear law (before saturation)."""
    k = np.zeros(8)
    c_sky, c_gnd, alpha = ctrl["c_sky"], ctrl["c_gnd"], ctrl["alpha"]
    if law == "skyhook-active":
        k[_VS] = c_sky
    elif law == "groundhook-active":
        k[_VU] = -c_gnd
    elif law == "hybrid-active":
        k[_VS] = alpha * c_sky
        k[_VU] = -(1.0 - alpha) * c_gnd
    elif law == "lqr-active":
        given = int(ctrl["lqr_gains"]) == 1
        g = np.array([ctrl[f"g_{s}"] for s in LQR_STATES]) if given else lqr_gain(p, ctrl)
        g_d, g_v = g[:4], g[4:]
        # F = -g_d (D z + e_y z_y) - g_v (v - q)
        return Feedback(
            np.concatenate([g_d @ _D, g_v]),
            float(g_d @ _E_Y),
            -g_v,
            2 * math.pi * ctrl["f_washout"],
        )
    elif law != "passive":
        raise ValueError(f"law {law!r} is not linear; linear laws: {', '.join(LINEAR_LAWS)}")
    return Feedback(k)


def _loop_matrix(A, b_z, b_F, fb: Feedback):
    """(A_cl, b_cl): the closed loop [x, q]' = A_cl [x, q] + b_cl z_y of a linear law
    (x alone when there is no washout: q stays 0)."""
    if fb.w == 0:
        return A - np.outer(b_F, fb.k), b_z - b_F * fb.k_z
    M = np.zeros((12, 12))
    M[:8, :8] = A - np.outer(b_F, fb.k)
    M[:8, 8:] = -np.outer(b_F, fb.k_q)
    M[8:, 4:8] = fb.w * np.eye(4)
    M[8:, 8:] = -fb.w * np.eye(4)
    return M, np.concatenate([b_z - b_F * fb.k_z, np.zeros(4)])


def surfaces(
    law: str, ctrl: Mapping[str, float], k: np.ndarray, x: np.ndarray, sig=None
) -> list[float]:
    """The switching functions of a law at x: the law is linear where none changes sign.

    For the semi-active laws v_s and v_r = v_s - v_u; for skyhook-semi-continuous also c_sky v_s - c v_r
    (c = c_min, c_max); for every law F_lin -+ F_max (F_lin: the force before
    saturation, itself linear within a mode of the other functions; ``sig``:
    that mode's signs, default those at x).
    """
    v_s, v_r = x[_VS], x[_VS] - x[_VU]
    g = [v_s, v_r] if law in SEMI_ACTIVE_LAWS else []
    if law == "skyhook-semi-continuous":
        g += [ctrl["c_sky"] * v_s - ctrl["c_min"] * v_r, ctrl["c_sky"] * v_s - ctrl["c_max"] * v_r]
    F_lin = _mode_force(law, ctrl, k, x, np.sign(g) if sig is None else sig)[0]
    return g + [F_lin - ctrl["F_max"], F_lin + ctrl["F_max"]]


def _mode_force(law, ctrl, k, x, sig):
    """(F before saturation, damper_c) with the law's switching decided by the signs ``sig``
    of its switching functions (not by x): within a mode, F is linear in x."""
    v_r = x[_VS] - x[_VU]
    if law not in SEMI_ACTIVE_LAWS:
        return -float(k @ x), 0.0
    lo, hi = ctrl["c_min"], ctrl["c_max"]
    if sig[0] * sig[1] <= 0:  # v_s v_r <= 0: the damper cannot help
        return -lo * v_r, lo
    if law == "skyhook-semi":
        return -hi * v_r, hi
    if sig[3] * sig[1] > 0:  # c_sky v_s / v_r > c_max
        return -hi * v_r, hi
    if sig[2] * sig[1] < 0:  # c_sky v_s / v_r < c_min
        return -lo * v_r, lo
    return -ctrl["c_sky"] * x[_VS], (ctrl["c_sky"] * x[_VS] / v_r if v_r else lo)


def mode_force(law, ctrl, k, x, sig):
    """(F [N], damper_c [N.s/m]) in the mode given by all switching signs ``sig``."""
    F, c = _mode_force(law, ctrl, k, x, sig)
    if sig[-2] > 0:
        return ctrl["F_max"], c
    if sig[-1] < 0:
        return -ctrl["F_max"], c
    return F, c


def law_force(law: str, ctrl: Mapping[str, float], k: np.ndarray, x: np.ndarray):
    """(F [N], damper_c [N.s/m]) of any law at state x, saturated to F_max."""
    sig = np.sign(surfaces(law, ctrl, k, x))
    return mode_force(law, ctrl, k, x, sig)


def _check(spec, car, ctrl):
    if not isinstance(spec, RoadSpec):
        raise TypeError(f"spec must be a qcfmu.core.road.RoadSpec, not {type(spec).__name__}")
    p = car_parameters(car)
    if nonlinear_links(p):
        raise ValueError(
            f"the closed-loop reference models the paper's linear links; "
            f"{', '.join(nonlinear_links(p))} switch here (tire_contact, seat_contact, damper, "
            f"bump_stops at their defaults linear, linear, linear, off)"
        )
    c = controller_parameters(ctrl)
    return p, c, law_name(int(c["law"]))


def _result(source, spec, law, p, c, t, X, road, F, damper, **meta) -> Result:
    """A Result with reference.COLUMNS and F_act, damper_c, power from the states X, the
    road (z, z', z'') and the force and damping samples at times t."""
    b_F = plant(p)[2]
    res = reference.linear_result(spec, p, t, X, road, np.outer(F, b_F[4:]))
    F = np.asarray(F, float)
    power = F * (X[:, 6] - X[:, 7])  # F (v_s - v_u)
    res.signals.update(F_act=F, damper_c=np.asarray(damper, float), power=power)
    res.meta = {
        "source": f"closed-loop {source}",
        "law": law,
        "road": spec,
        "params": p,
        "controller": c,
        **meta,
    }
    return res


# -- continuous-time loop, linear laws ------------------------------------------------


def continuous(
    spec: RoadSpec,
    times: Sequence[float],
    car: Mapping[str, float] | None = None,
    ctrl: Mapping[str, object] | None = None,
) -> Result:
    """Exact continuous-time closed loop of a linear law at ``times`` [s] (from rest).

    ValueError for a semi-active law (see :func:`switching`) and when the
    force exceeds F_max (the loop would not be linear).
    """
    p, c, law = _check(spec, car, ctrl)
    if law not in LINEAR_LAWS:
        raise ValueError(
            f"continuous(): law {law!r} is not linear (use switching()); linear "
            f"laws: {', '.join(LINEAR_LAWS)}"
        )
    A, b_z, b_F = plant(p)
    fb = linear_gain(law, c, p)
    t = np.asarray(times, dtype=float)
    Y, road = reference.exact_response(*_loop_matrix(A, b_z, b_F, fb), spec, t)
    X = Y[:, :8]
    F = -(X @ fb.k) - fb.k_z * road[:, 0] - (Y[:, 8:] @ fb.k_q if fb.w else 0.0)
    peak = float(np.abs(F).max())
    if peak > c["F_max"]:
        raise ValueError(
            f"continuous(): the {law} force reaches {peak:.6g} N > F_max = "
            f"{c['F_max']:g} N: the loop saturates and is not linear (raise F_max)"
        )
    return _result("continuous", spec, law, p, c, t, X, road, F, np.zeros_like(F))


# -- sampled-data loop ------------------------------------------------------------------


def sample_times(spec: RoadSpec, stop: float, h: float, start: float = 0.0) -> np.ndarray:
    """The communication points of a master on the grid start + k h that also lands on
    every road breakpoint strictly inside a step (further than 1 ns from its ends)."""
    grid = reference.output_times(stop, h, start)
    n = grid.size - 1
    breaks = [pc[0] for pc in reference._road_generator(spec) if math.isfinite(pc[0])]
    extra = []
    for b in breaks:
        k = math.floor((b - start) / h)
        if 0 <= k < n and grid[k] + _SNAP < b < grid[k + 1] - _SNAP:
            extra.append(b)
    return np.unique(np.concatenate([grid, extra]))


def sampled(
    spec: RoadSpec,
    stop_time: float | None = None,
    comm_step: float = 1.0e-3,
    car: Mapping[str, float] | None = None,
    ctrl: Mapping[str, object] | None = None,
    road_hold: str = "second-order",
) -> Result:
    """The sampled-data closed loop, exact, on the grid k * comm_step (any law).

    The controller's force, computed from the state at each communication point,
    is held until the next one.  ``road_hold``: ``"exact"`` (the true road) or
    ``"second-order"`` (the road's value, slope and curvature at each
    communication point held as a polynomial, as the car FMU integrates it).
    """
    if road_hold not in ("exact", "second-order"):
        raise ValueError(f"road_hold = {road_hold!r}; allowed: 'exact', 'second-order'")
    p, c, law = _check(spec, car, ctrl)
    stop = spec.default_stop_time if stop_time is None else float(stop_time)
    h = float(comm_step)
    s = sample_times(spec, stop, h)
    A, b_z, b_F = plant(p)
    fb = linear_gain(law, c, p) if law in LINEAR_LAWS else None
    F_max = c["F_max"]
    open_loop = reference.solve(spec, s, p)  # exact open-loop states and road at samples
    z, v, a = open_loop["z_y"], open_loop["v_y"], open_loop["a_y"]
    x_open = np.column_stack([open_loop[n] for n in COLUMNS[:8]])  # z_h ... v_u
    # One augmented system [x, z, v, a, F]' for a held polynomial road and held F.
    Maug = np.zeros((12, 12))
    Maug[:8, :8], Maug[:8, 8], Maug[:8, 11] = A, b_z, b_F
    Maug[8, 9] = Maug[9, 10] = 1.0
    phi = reference.propagator(Maug, 13)
    X = np.zeros((s.size, 8))
    Fs, cs = np.zeros(s.size), np.zeros(s.size)
    x = np.zeros(8)  # closed-loop state (second-order) or the forced part (exact)
    q = np.zeros(4)  # the washout states (lqr-active)
    for j in range(s.size):
        xj = x if road_hold == "second-order" else x_open[j] + x
        X[j] = xj
        if fb is None:
            Fs[j], cs[j] = law_force(law, c, np.zeros(8), xj)
        else:
            Fs[j] = min(max(fb.force(xj, z[j], q), -F_max), F_max)
        if j + 1 < s.size:
            dt = s[j + 1] - s[j]
            Phi = phi(dt)[:8]
            if fb is not None and fb.w > 0:  # the washout over the step, velocities held
                hold = math.exp(-fb.w * dt)
                q = hold * q + (1.0 - hold) * xj[4:]
            if road_hold == "second-order":
                x = Phi @ np.concatenate([x, [z[j], v[j], a[j], Fs[j]]])
            else:
                x = Phi[:, :8] @ x + Phi[:, 11] * Fs[j]
    keep = np.isin(s, reference.output_times(stop, h))
    road = np.column_stack([z, v, a])[keep]
    source = f"sampled ({road_hold} road)"
    return _result(source, spec, law, p, c, s[keep], X[keep], road, Fs[keep], cs[keep], comm_step=h)


# -- continuous-time loop, switching laws -------------------------------------------------


def _mode_affine(law, ctrl, k, sig):
    """(kvec, f0): in the mode ``sig`` the saturated force is F = kvec . x + f0 exactly."""
    f0 = mode_force(law, ctrl, k, np.zeros(8), sig)[0]
    kvec = np.array([mode_force(law, ctrl, k, e, sig)[0] - f0 for e in np.eye(8)])
    return kvec, f0


def _start_mode(law, ctrl, k, x, A_of, sig_prev=None, flipped=()):
    """The mode the flow takes from x: the signs of the switching functions at x; those
    at zero (or just crossed: ``flipped``) take the side the new mode's flow goes to."""
    g = np.array(surfaces(law, ctrl, k, x))
    sig = np.sign(g) if sig_prev is None else sig_prev.copy()
    for i in flipped:
        sig[i] = -sig_prev[i]
    sig[sig == 0] = 1.0
    for _ in range(3):
        kvec, f0 = _mode_affine(law, ctrl, k, sig)
        dx = A_of(kvec, f0, x)
        dg = np.array(surfaces(law, ctrl, k, x + 1e-6 * dx, sig)) - np.array(
            surfaces(law, ctrl, k, x, sig)
        )
        changed = False
        for i in sorted(set(flipped) | set(np.nonzero(g == 0)[0].tolist())):
            if dg[i] != 0 and np.sign(dg[i]) != sig[i]:
                sig[i] = np.sign(dg[i])
                changed = True
        if not changed:
            return sig
    return sig


def switching(
    spec: RoadSpec,
    times: Sequence[float],
    car: Mapping[str, float] | None = None,
    ctrl: Mapping[str, object] | None = None,
    method: str = "exact",
) -> Result:
    """Continuous-time closed loop of any law but lqr-active (semi-active, saturated), from rest.

    The force is piecewise linear: within a *mode* (the signs of the law's
    :func:`surfaces`) it is F = kvec . x + f0, and the loop is linear.

    - ``method="exact"`` (event-exact): on each road piece (polynomial or sine,
      appended to the state as its generator) the mode's loop is advanced by
      its matrix exponential; the switching functions are scanned on the exact
      solution every 0.1 ms and each sign change is located by Brent's method
      on the exact solution (to 1e-15 s); the mode flips there.
    - ``method="dop853"``: scipy's DOP853 (rtol 1e-12, atol 1e-14) with the mode
      frozen, stopped by terminal events at each zero of a switching function.

    The two agree to 3e-13 m on a saturating skyhook (tests); ``dop853`` refuses the
    semi-active laws (minutes of tiny steps), whose event-exact solutions the tests
    cross-check against the sampled-data loop as the step goes to 0.  The two-state
    skyhook's sliding mode on v_s = 0 (both neighbouring modes pushing into it) is
    followed with its Filippov equivalent force (see :class:`_Mode`); any other
    sliding mode is refused with ValueError.  The ISO 8608 road (a cosine sum) is
    supported by ``dop853`` only.
    """
    if method not in ("exact", "dop853"):
        raise ValueError(f"method = {method!r}; allowed: 'exact', 'dop853'")
    p, c, law = _check(spec, car, ctrl)
    if method == "dop853" and law in SEMI_ACTIVE_LAWS:
        raise ValueError(
            f"switching(method='dop853') does not take {law}: with its many "
            f"switchings (and the two-state law's sliding mode) the integrator "
            f"takes minutes; use method='exact'"
        )
    if law == "lqr-active":
        raise ValueError(
            "switching() does not take lqr-active (its washout states and its road term); "
            "use continuous() (unsaturated) or sampled()"
        )
    A, b_z, b_F = plant(p)
    k = linear_gain(law, c, p).k if law in LINEAR_LAWS else np.zeros(8)
    t = np.asarray(times, dtype=float)
    if t.ndim != 1 or t.size == 0 or np.any(np.diff(t) < 0) or not np.all(np.isfinite(t)):
        raise ValueError("times must be a non-empty, finite, ascending 1-D sequence")
    pieces = reference._road_generator(spec)
    if method == "exact" and any(pc[2] is None for pc in pieces):
        raise ValueError(
            "switching(method='exact') does not take the iso8608 road; use method='dop853'"
        )
    X = np.zeros((t.size, 8))
    Z, F, cc = np.zeros((3, t.size))  # z_y, F_act, damper_c

    def out(j, xj, zj, force):
        X[j], Z[j] = xj, zj
        F[j], cc[j] = force

    n_events = 0
    x = np.zeros(8)
    mode = None
    t_first = float(t[0])
    for start, end, G, cvec, w0 in pieces:
        lo, hi = max(start, t_first), min(end, float(t[-1]))
        if end <= t_first:
            continue
        if lo > float(t[-1]):
            break
        if G is None:

            def road_fn(tt, cv=cvec, s0=start):
                return cv.offset + float(np.sum(cv.amp * np.cos(cv.omega * (tt - s0) + cv.phase)))

            G_, c_, w_ = np.zeros((0, 0)), np.zeros(0), np.zeros(0)
        else:
            tau0 = lo - start if math.isfinite(start) else 0.0
            G_, c_ = (np.zeros((1, 1)), np.array([1.0])) if not math.isfinite(start) else (G, cvec)
            w_ = np.array([float(cvec @ w0)]) if not math.isfinite(start) else expm(G * tau0) @ w0
            road_fn = None

        def A_of(kvec, f0, xx, tt=lo, w=w_, road_fn=road_fn, c_=c_):
            zy = road_fn(tt) if road_fn is not None else float(c_ @ w)
            return (A + np.outer(b_F, kvec)) @ xx + b_z * zy + b_F * f0

        if mode is None:
            mode = _Mode(law, c, k, A, b_F, _start_mode(law, c, k, x, A_of))
        sel = np.nonzero((t >= lo - 1e-15) & ((t < hi) | (hi == float(t[-1]))))[0]
        if method == "exact":
            x, mode, ne = _piece_exact(A, b_z, b_F, G_, c_, w_, x, mode, lo, hi, t[sel], out, sel)
        else:
            x, mode, ne = _piece_dop853(
                A, b_z, b_F, G_, c_, w_, road_fn, x, mode, lo, hi, t[sel], out, sel
            )
        n_events += ne
    road = np.column_stack([Z, np.full(t.size, np.nan), np.full(t.size, np.nan)])
    return _result(f"switching ({method})", spec, law, p, c, t, X, road, F, cc, events=n_events)


def _aug(A, b_z, b_F, G, cvec, kvec, f0):
    """Matrix of y = [x, w, 1]' in a mode: x' = (A + b_F kvec) x + b_z c.w + b_F f0, w' = G w."""
    m = G.shape[0]
    M = np.zeros((9 + m, 9 + m))
    M[:8, :8] = A + np.outer(b_F, kvec)
    M[:8, 8 : 8 + m] = np.outer(b_z, cvec)
    M[:8, 8 + m] = b_F * f0
    M[8 : 8 + m, 8 : 8 + m] = G
    return M


_SCAN = 1.0e-4  # [s] scan interval of the event-exact solver


class _Mode:
    """A mode of the switching loop: the force F = kvec . x + f0 and the event functions
    ``g(x)`` whose sign change ends it (``signs``: their signs within the mode).

    A regular mode is given by the signs ``sig`` of the law's switching functions.  A
    *sliding* mode (Filippov) holds the two-state skyhook on v_s = 0 when the flows of both
    neighbouring modes push into that surface: the damper then gives the equivalent force
    F_eq = -M_s (A x)[v_s] (v_s' = 0), which lies between the two modes' forces; the mode
    ends when F_eq reaches either of them, and the flow leaves on that side.
    """

    def __init__(self, law, c, k, A, b_F, sig, slide=None):
        self.law, self.c, self.k, self.sig, self.slide = law, c, k, sig, slide
        self._A, self._b_F = A, b_F
        if slide is None:
            self.kvec, self.f0 = _mode_affine(law, c, k, sig)
            self.signs = sig
        else:
            self.kvec, self.f0 = -A[_VS] / b_F[_VS], 0.0
            self.signs = slide

    def g(self, x):
        if self.slide is None:
            return np.array(surfaces(self.law, self.c, self.k, x, self.sig))
        F = float(self.kvec @ x)
        return np.array([F - mode_force(self.law, self.c, self.k, x, s)[0] for s in self.sides()])

    def _new(self, sig, slide=None):
        return _Mode(self.law, self.c, self.k, self._A, self._b_F, sig, slide)

    def sides(self):
        plus, minus = self.sig.copy(), self.sig.copy()
        plus[0], minus[0] = 1.0, -1.0
        return plus, minus

    def force(self, x):
        """(F [N], damper_c [N.s/m]) in this mode at x."""
        if self.slide is None:
            return mode_force(self.law, self.c, self.k, x, self.sig)
        F = float(self.kvec @ x)
        v_r = x[_VS] - x[_VU]
        return F, (-F / v_r if v_r else self.c["c_min"])

    def next(self, i, x, flow, t):
        """The mode after event i at x (``flow(kvec, f0, x)``: x' in a mode)."""
        if self.slide is not None:
            plus, minus = self.sides()
            return self._new(plus if i == 0 else minus)
        new = _start_mode(self.law, self.c, self.k, x, flow, self.sig, (i,))
        if not np.array_equal(new, self.sig):
            return self._new(new)
        if self.law == "skyhook-semi" and i == 0:
            m = self._new(self.sig, slide=np.array([1.0, 1.0]))
            g = m.g(x)
            if g[0] * g[1] < 0:
                m.signs = np.sign(g)
                return m
        raise ValueError(
            f"switching(): a sliding mode of {self.law} at t = {t:.9g} s "
            f"(switching function {i}) that this solver does not handle"
        )


def _flow(A, b_z, b_F, G, cvec, y):
    """``flow(kvec, f0, x)``: x' in a mode, the road generator's state that of y."""
    return lambda kv, f, x: (_aug(A, b_z, b_F, G, cvec, kv, f) @ np.concatenate([x, y[8:]]))[:8]


def _piece_exact(A, b_z, b_F, G, cvec, w, x, mode, lo, hi, t_out, out, sel):
    """Event-exact integration over one road piece [lo, hi]; fills ``out`` at t_out."""
    from scipy.optimize import brentq  # heavy: scipy

    m = G.shape[0]
    y = np.concatenate([x, w, [1.0]])
    t_now = lo
    n_events = 0
    n_scan = max(1, int(math.ceil((hi - lo) / _SCAN)))
    scan = np.unique(
        np.concatenate([lo + (hi - lo) * np.arange(1, n_scan + 1) / n_scan, t_out[t_out > lo]])
    )
    done = np.zeros(t_out.size, dtype=bool)

    def store(tt, yy, md):
        hit = (~done) & (np.abs(t_out - tt) <= 1e-13)
        for jj in np.nonzero(hit)[0]:
            out(sel[jj], yy[:8], float(cvec @ yy[8 : 8 + m]) if m else 0.0, md.force(yy[:8]))
        done[hit] = True

    store(t_now, y, mode)
    while True:
        M = _aug(A, b_z, b_F, G, cvec, mode.kvec, mode.f0)
        phi = reference.propagator(M, 14)

        t_a, y_a = t_now, y
        event = None
        for t_b in scan[scan > t_now + 1e-15]:
            dt = t_b - t_a
            y_b = phi(dt) @ y_a
            g_b = mode.g(y_b[:8])
            crossed = np.nonzero((np.sign(g_b) != mode.signs) & (g_b != 0))[0]
            if crossed.size:

                def crossing(i, ya=y_a, md=mode, M=M, dt=dt):  # when function i crosses zero
                    def f(s):
                        return md.g((expm(M * s) @ ya)[:8])[i]

                    fa = f(0.0)
                    if fa == 0.0 or np.sign(fa) != md.signs[i]:
                        return 0.0
                    return brentq(f, 0.0, dt, xtol=1e-15, rtol=1e-15)

                tau, i = min((crossing(i), i) for i in crossed)  # the first (ties: lowest i)
                event = (t_a + tau, i, expm(M * tau) @ y_a)
                break
            store(t_b, y_b, mode)
            t_a, y_a = t_b, y_b
        if event is None:
            return y_a[:8], mode, n_events
        t_now, i, y = event
        store(t_now, y, mode)
        mode = mode.next(i, y[:8], _flow(A, b_z, b_F, G, cvec, y), t_now)
        n_events += 1


def _piece_dop853(A, b_z, b_F, G, cvec, w, road_fn, x, mode, lo, hi, t_out, out, sel):
    """The same with scipy's DOP853 (``road_fn``: the iso8608 road, else None)."""
    from scipy.integrate import solve_ivp  # heavy: scipy

    m = G.shape[0]
    y = np.concatenate([x, w, [1.0]])
    t_now = lo
    n_events = 0
    while t_now < hi - 1e-15:
        M = _aug(A, b_z, b_F, G, cvec, mode.kvec, mode.f0)

        def fun(tt, yy, M=M):
            if road_fn is None:
                return M @ yy
            return M @ yy + np.concatenate([b_z * road_fn(tt), [0.0]])

        def event(i, md=mode):
            def g(tt, yy):
                return md.g(yy[:8])[i]

            g.terminal = True
            g.direction = -md.signs[i]
            return g

        # A switching function exactly 0 at the start (the car at rest) would stop the
        # integration at once, forever: leave it out for the first microsecond.
        watch = [i for i, g0 in enumerate(mode.g(y[:8])) if g0 != 0]
        t_to = hi if len(watch) == len(mode.signs) else min(hi, t_now + 1e-6)
        sol = solve_ivp(
            fun,
            (t_now, t_to),
            y,
            method="DOP853",
            rtol=1e-12,
            atol=1e-14,
            dense_output=True,
            events=[event(i) for i in watch],
        )
        t_end = float(sol.t[-1])
        mask = (t_out >= t_now) & (
            (t_out <= t_end) if sol.status == 1 or t_to < hi else (t_out <= hi)
        )
        for j, tj in zip(sel[mask].tolist(), t_out[mask].tolist()):
            yj = sol.sol(min(tj, t_end))
            zj = road_fn(tj) if road_fn is not None else (float(cvec @ yj[8 : 8 + m]) if m else 0.0)
            out(j, yj[:8], zj, mode.force(yj[:8]))
        y = sol.y[:, -1].copy()
        if sol.status == 1:
            i = watch[next(j for j in range(len(watch)) if sol.t_events[j].size)]
            mode = mode.next(i, y[:8], _flow(A, b_z, b_F, G, cvec, y), t_end)
            n_events += 1
        t_now = t_end
    return y[:8], mode, n_events


assert set(LINEAR_LAWS) | set(SEMI_ACTIVE_LAWS) == set(LAWS)

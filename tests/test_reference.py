"""The reference solver (qcfmu.reference) and the FMU's car model (qcfmu.core.car).

Everything is checked against the equations of docs/model.md of motion and
section 2's road formulas, written out again in this file:

    M_h z_h'' = - C_p (z_h' - z_b') - K_p (z_h - z_b)
    M_b z_b'' =   C_p (z_h' - z_b') + K_p (z_h - z_b) - C_c (z_b' - z_s') - K_c (z_b - z_s)
    M_s z_s'' =   C_c (z_b' - z_s') + K_c (z_b - z_s) - C_s (z_s' - z_u') - K_s (z_s - z_u) + F
    M_u z_u'' =   C_s (z_s' - z_u') + K_s (z_s - z_u) - K_t (z_u - z_y) - F
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg

from qcfmu import reference
from qcfmu.core import car as qmodel
from qcfmu.core.parameters import car_parameters
from qcfmu.core.road import SNAP, Road, RoadSpec

KMH = 1 / 3.6
G = 9.80665
DEFAULTS = dict(
    M_h=20.0,
    M_b=45.0,
    M_s=240.0,
    M_u=36.0,
    K_p=45005.3,
    C_p=1360.0,
    K_c=20000.0,
    C_c=1649.03,
    K_s=20000.0,
    C_s=1649.03,
    K_t=160000.0,
)
SOFT = dict(DEFAULTS, K_s=15000.0, C_s=800.0)
DISP = ("z_h", "z_b", "z_s", "z_u")
VEL = ("v_h", "v_b", "v_s", "v_u")
ACC = ("a_h", "a_b", "a_s", "a_u")


# --------------------------------------------------------------------------- docs/model.md, written out


def spec_accelerations(p, z, v, z_y, F=0.0):
    """docs/model.md's equations of motion: (a_h, a_b, a_s, a_u); works on arrays."""
    zh, zb, zs, zu = z
    vh, vb, vs, vu = v
    f_p = p["C_p"] * (vh - vb) + p["K_p"] * (zh - zb)  # thorax-pelvis, on the head: -f_p
    f_c = p["C_c"] * (vb - vs) + p["K_c"] * (zb - zs)  # seat cushion
    f_s = p["C_s"] * (vs - vu) + p["K_s"] * (zs - zu)  # suspension
    f_t = p["K_t"] * (zu - z_y)  # tire spring
    return (
        (-f_p) / p["M_h"],
        (f_p - f_c) / p["M_b"],
        (f_c - f_s + F) / p["M_s"],
        (f_s - f_t - F) / p["M_u"],
    )


def spec_pieces(profile, h, L, v, d, ramp=None):
    """docs/model.md, road inputs road as [(start, end, z_y(t))], each formula valid on its
    whole piece (so an integrator may evaluate it right up to the piece's end)."""
    t0 = d / v
    inf = math.inf
    zero = lambda t: 0.0 * t  # noqa: E731
    if profile == "step":
        return [(-inf, t0, zero), (t0, inf, lambda t: h + 0.0 * t)]
    t1 = t0 + L / v
    if profile in ("bump", "pothole"):
        s = 1.0 if profile == "bump" else -1.0
        return [
            (-inf, t0, zero),
            (t0, t1, lambda t: s * h * np.sin(math.pi * v * (t - t0) / L)),
            (t1, inf, zero),
        ]
    ramp = L / 4 if ramp is None else ramp
    ta, tb = t0 + ramp / v, t0 + (L - ramp) / v
    rate = h * v / ramp
    return [
        (-inf, t0, zero),
        (t0, ta, lambda t: rate * (t - t0)),
        (ta, tb, lambda t: h + 0.0 * t),
        (tb, t1, lambda t: h - rate * (t - tb)),
        (t1, inf, zero),
    ]


def spec_road_value(pieces_, t):
    """z_y at times t with half-open pieces [start, end)."""
    t = np.asarray(t, dtype=float)
    out = np.zeros_like(t)
    for start, end, f in pieces_:
        m = (t >= start) & (t < end)
        out[m] = f(t[m])
    return out


def dop853(spec: RoadSpec, times, p, rtol=1e-12, atol=1e-14):
    """Integrate the model's ODE (docs/model.md) with scipy DOP853, restarting at every breakpoint."""
    pcs = spec_pieces(spec.profile, spec.height, spec.length, spec.speed, spec.distance, spec.ramp)
    times = np.asarray(times, dtype=float)
    out = np.zeros((times.size, 8))
    y = np.zeros(8)
    for start, end, zy in pcs:
        if not math.isfinite(start):  # at rest on the flat road before the profile
            continue
        stop = min(end, times[-1])
        if stop <= start:
            break

        def rhs(t, x, zy=zy):
            a = spec_accelerations(p, x[:4], x[4:], zy(t))
            return np.concatenate([x[4:], a])

        sel = (times >= start) & (times < end) if math.isfinite(end) else (times >= start)
        t_eval = times[sel]
        t_eval = np.unique(np.concatenate([t_eval, [stop]]))
        sol = scipy.integrate.solve_ivp(
            rhs, (start, stop), y, method="DOP853", t_eval=t_eval, rtol=rtol, atol=atol
        )
        assert sol.success, sol.message
        keep = np.isin(sol.t, times[sel])
        out[np.searchsorted(times, sol.t[keep])] = sol.y[:, keep].T
        y = sol.y[:, -1]
        if stop >= times[-1]:
            break
    return out


def energy(p, r):
    """Kinetic + spring potential (all four springs, tire included) [J]."""
    kin = 0.5 * (
        p["M_h"] * r["v_h"] ** 2
        + p["M_b"] * r["v_b"] ** 2
        + p["M_s"] * r["v_s"] ** 2
        + p["M_u"] * r["v_u"] ** 2
    )
    pot = 0.5 * (
        p["K_p"] * (r["z_h"] - r["z_b"]) ** 2
        + p["K_c"] * (r["z_b"] - r["z_s"]) ** 2
        + p["K_s"] * (r["z_s"] - r["z_u"]) ** 2
        + p["K_t"] * (r["z_u"] - r["z_y"]) ** 2
    )
    return kin + pot


def grid(stop, step=1e-3):
    n = int(round(stop / step))
    return step * np.arange(n + 1)


PROFILES = ("bump", "pothole", "trapezoid", "step")


# --------------------------------------------------------------------------- linearity


@pytest.mark.parametrize("profile", PROFILES)
def test_zero_input_gives_exactly_zero(profile):
    spec = RoadSpec(profile, height=0.0, length=1.0, speed=10 * KMH, distance=1.0)
    r = reference.solve(spec, grid(spec.default_stop_time, 2e-3))
    for name in DISP + VEL + ACC + ("z_y", "v_y", "a_y", "tire_deflection", "suspension_travel"):
        assert np.all(r[name] == 0.0), name
    static = sum(DEFAULTS[m] for m in ("M_h", "M_b", "M_s", "M_u")) * G
    np.testing.assert_allclose(r["tire_force"], static, rtol=1e-14)


@pytest.mark.parametrize("profile", PROFILES)
@pytest.mark.parametrize("params", [DEFAULTS, SOFT], ids=["default", "soft"])
def test_response_is_linear_in_height(profile, params):
    kw = dict(length=2.0, speed=25 * KMH, distance=0.5)
    big = RoadSpec(profile, height=0.1, **kw)
    small = RoadSpec(profile, height=0.05, **kw)
    t = grid(big.default_stop_time, 2e-3)
    rb, rs = reference.solve(big, t, params), reference.solve(small, t, params)
    for name in DISP + VEL + ACC + ("z_y", "v_y", "tire_deflection", "suspension_travel"):
        scale = np.max(np.abs(rb[name]))
        if profile == "step" and name == "v_y":
            assert scale == 0.0 and np.all(rs[name] == 0.0)
            continue
        assert scale > 0, name
        err = np.max(np.abs(rb[name] - 2.0 * rs[name]))
        assert err <= 1e-12 * scale, (name, err / scale)


# --------------------------------------------------------------------------- energy


@pytest.mark.parametrize("profile", ("bump", "pothole", "trapezoid"))
@pytest.mark.parametrize("params", [DEFAULTS, SOFT], ids=["default", "soft"])
@pytest.mark.parametrize("kmh", [10, 40])
def test_energy_never_increases_after_profile(profile, params, kmh):
    spec = RoadSpec(profile, height=0.1, length=1.0, speed=kmh * KMH, distance=1.0)
    t = spec.t_leave + grid(3.0, 1e-3)
    r = reference.solve(spec, t, params)
    assert np.max(np.abs(r["z_y"])) <= 1e-14  # flat road again (to rounding)
    E = energy(params, r)
    assert E[0] > 0
    dE = np.diff(E)
    assert np.all(dE <= 1e-12 * E[:-1]), np.max(dE / E[:-1])
    # and the dampers really dissipate: most of it is gone after 3 s
    assert E[-1] < 0.01 * E[0]


def test_energy_balance_matches_damper_dissipation():
    """After the profile, dE/dt = -(C_p dv_hb^2 + C_c dv_bs^2 + C_s dv_su^2)."""
    p = DEFAULTS
    spec = RoadSpec("bump", height=0.1, length=1.0, speed=20 * KMH, distance=1.0)
    t = spec.t_leave + grid(1.0, 1e-4)
    r = reference.solve(spec, t, p)
    E = energy(p, r)
    P = (
        p["C_p"] * (r["v_h"] - r["v_b"]) ** 2
        + p["C_c"] * (r["v_b"] - r["v_s"]) ** 2
        + p["C_s"] * (r["v_s"] - r["v_u"]) ** 2
    )
    # trapezoidal integral of the dissipated power equals the energy lost
    lost = E[0] - E
    diss = np.concatenate([[0.0], np.cumsum(0.5 * (P[1:] + P[:-1]) * np.diff(t))])
    np.testing.assert_allclose(lost, diss, rtol=0, atol=1e-5 * E[0])


# --------------------------------------------------------------------------- step: settling


@pytest.mark.parametrize(
    "params",
    [DEFAULTS, SOFT, dict(DEFAULTS, K_s=2500.0, C_s=500.0)],
    ids=["default", "soft", "very-soft"],
)
def test_step_settles_at_step_height(params):
    h = 0.1
    spec = RoadSpec("step", height=h, speed=10 * KMH, distance=1.0)
    t = grid(30.0, 1e-2)
    r = reference.solve(spec, t, params)
    for name in DISP:
        assert abs(r[name][-1] - h) <= 1e-6, (name, r[name][-1])
        assert np.max(np.abs(r[name])) > 0.5 * h  # it did move
    for name in VEL + ACC:
        assert abs(r[name][-1]) <= 1e-6, name
    static = sum(params[m] for m in ("M_h", "M_b", "M_s", "M_u")) * G
    assert r["tire_force"][-1] == pytest.approx(static, rel=1e-6)
    # before the step nothing moves
    before = t < spec.t_enter - SNAP
    assert np.all(r["z_h"][before] == 0.0)


# --------------------------------------------------------------------------- vs DOP853


@pytest.mark.parametrize("profile", PROFILES)
@pytest.mark.parametrize("kmh", [10, 40])
@pytest.mark.parametrize("params", [DEFAULTS, SOFT], ids=["default", "soft"])
def test_reference_agrees_with_dop853(profile, kmh, params):
    spec = RoadSpec(profile, height=0.1, length=1.0, speed=kmh * KMH, distance=1.0)
    stop = spec.t_leave + 1.5
    t = grid(stop, 2e-3)
    r = reference.solve(spec, t, params)
    y = dop853(spec, t, params)
    for i, name in enumerate(DISP):
        err = np.max(np.abs(r[name] - y[:, i]))
        assert err <= 1e-9, (name, err)
    for i, name in enumerate(VEL):
        err = np.max(np.abs(r[name] - y[:, 4 + i]))
        assert err <= 1e-7, (name, err)
    assert np.max(np.abs(r["z_u"])) > 1e-3  # a non-trivial response


def test_reference_agrees_with_dop853_paper_highway_bump():
    spec = RoadSpec("bump", height=0.1, length=3.7, speed=25 * KMH, distance=2.0)
    t = grid(spec.t_leave + 1.0, 2e-3)
    r = reference.solve(spec, t, DEFAULTS)
    y = dop853(spec, t, DEFAULTS)
    for i, name in enumerate(DISP):
        assert np.max(np.abs(r[name] - y[:, i])) <= 1e-9, name


def test_reference_road_columns_follow_spec():
    for profile in PROFILES:
        spec = RoadSpec(profile, height=0.1, length=2.0, speed=30 * KMH, distance=1.0)
        t = grid(spec.default_stop_time, 1e-3)
        r = reference.solve(spec, t)
        pcs = spec_pieces(profile, 0.1, 2.0, 30 * KMH, 1.0)
        # away from breakpoints (SNAP) the sampled road is that of docs/model.md
        breaks = np.array([pc[0] for pc in pcs[1:]])
        far = np.min(np.abs(t[:, None] - breaks[None, :]), axis=1) > 1e-6
        np.testing.assert_allclose(r["z_y"][far], spec_road_value(pcs, t[far]), rtol=0, atol=1e-13)


def test_reference_at_unsorted_or_empty_times_raises():
    spec = RoadSpec()
    with pytest.raises(ValueError):
        reference.solve(spec, [0.2, 0.1])
    with pytest.raises(ValueError):
        reference.solve(spec, [])
    with pytest.raises(ValueError):
        reference.solve(spec, [0.0, math.nan])


def test_reference_sample_grid_independence():
    """Sampling coarsely or densely gives the same values at shared times."""
    spec = RoadSpec("bump", height=0.1, length=1.0, speed=40 * KMH, distance=1.0)
    fine = grid(spec.default_stop_time, 1e-4)
    coarse = fine[::37]
    rf, rc = reference.solve(spec, fine), reference.solve(spec, coarse)
    for name in DISP:
        np.testing.assert_allclose(rc[name], rf[name][::37], rtol=0, atol=1e-13)


# --------------------------------------------------------------------------- outputs


@pytest.mark.parametrize("profile", PROFILES)
@pytest.mark.parametrize("params", [DEFAULTS, SOFT], ids=["default", "soft"])
def test_accelerations_satisfy_equations_of_motion(profile, params):
    spec = RoadSpec(profile, height=0.1, length=1.0, speed=40 * KMH, distance=1.0)
    r = reference.solve(spec, grid(spec.default_stop_time, 1e-3), params)
    want = spec_accelerations(params, [r[n] for n in DISP], [r[n] for n in VEL], r["z_y"])
    for name, w in zip(ACC, want):
        scale = max(np.max(np.abs(w)), 1e-300)
        np.testing.assert_allclose(r[name], w, rtol=0, atol=1e-11 * scale, err_msg=name)


def test_accelerations_are_derivatives_of_velocities():
    spec = RoadSpec("bump", height=0.1, length=2.0, speed=20 * KMH, distance=1.0)
    e = 1e-6
    t = np.linspace(0.0, spec.default_stop_time, 301)
    t = t[np.min(np.abs(t[:, None] - Road(spec).breaks[None, :]), axis=1) > 1e-4]
    r, rp, rm = (reference.solve(spec, tt) for tt in (t, t + e, t - e))
    for v, a in zip(VEL, ACC):
        np.testing.assert_allclose(
            (rp[v] - rm[v]) / (2 * e), r[a], rtol=0, atol=1e-5 * np.max(np.abs(r[a]))
        )
    for z, v in zip(DISP, VEL):
        np.testing.assert_allclose(
            (rp[z] - rm[z]) / (2 * e), r[v], rtol=0, atol=1e-6 * np.max(np.abs(r[v]))
        )


@pytest.mark.parametrize("params", [DEFAULTS, SOFT], ids=["default", "soft"])
def test_tire_force_and_derived_columns(params):
    spec = RoadSpec("bump", height=0.1, length=1.0, speed=40 * KMH, distance=1.0)
    r = reference.solve(spec, grid(spec.default_stop_time, 1e-3), params)
    delta = sum(params[m] for m in ("M_h", "M_b", "M_s", "M_u")) * G / params["K_t"]
    if params is DEFAULTS:
        assert delta == pytest.approx(0.0209, abs=5e-5)
    np.testing.assert_allclose(
        r["tire_force"], params["K_t"] * (delta + r["z_y"] - r["z_u"]), rtol=1e-13, atol=1e-9
    )
    np.testing.assert_array_equal(r["tire_deflection"], r["z_y"] - r["z_u"])
    np.testing.assert_array_equal(r["suspension_travel"], r["z_s"] - r["z_u"])
    # the 1 m bump at 40 km/h throws the wheel off the road (linear model: F_t < 0)
    assert r["tire_force"].min() < 0


def spec_state_matrix(p):
    """x' = A x for x = [z, z'] on a flat road, column by column from the equations of docs/model.md."""
    A = np.zeros((8, 8))
    for j in range(8):
        x = np.zeros(8)
        x[j] = 1.0
        A[:4, j] = x[4:]
        A[4:, j] = spec_accelerations(p, x[:4], x[4:], 0.0)
    return A


def check_modes(p, ms):
    """modes() = one entry per complex pair (imag > 0) and one per real eigenvalue
    of the model's state matrix, sorted by |lambda|, all positively damped."""
    lam = np.linalg.eigvals(spec_state_matrix(p))
    assert np.all(lam.real < 0)  # every mode decays
    pairs = lam[lam.imag > 1e-9]
    real = lam[np.abs(lam.imag) <= 1e-9]
    assert 2 * pairs.size + real.size == 8
    want_f = np.sort(np.abs(np.concatenate([pairs, real])) / (2 * math.pi))
    got_f = np.array([m[0] for m in ms])
    assert len(ms) == pairs.size + real.size
    np.testing.assert_allclose(got_f, want_f, rtol=1e-10)
    assert np.all(np.diff(got_f) >= 0)  # sorted by frequency
    for f, zeta, ev in ms:
        assert ev.real < 0 and zeta > 0  # positive damping
        assert f == pytest.approx(abs(ev) / (2 * math.pi), rel=1e-12)
        if ev.imag > 1e-9:
            assert 0 < zeta < 1
            assert zeta == pytest.approx(-ev.real / abs(ev), rel=1e-12)
        else:
            assert zeta == 1.0
    return [m for m in ms if m[2].imag > 1e-9]


def test_modes_default_parameters():
    """With the paper's defaults the seat/lower-body mode is overdamped: three
    oscillatory modes (body bounce ~1.2 Hz, ~3.4 Hz, wheel hop ~11 Hz) and two
    real eigenvalues; all decay.  (Independent eigen-analysis of the model's
    equations; see test_modes_lightly_damped for four oscillatory modes.)"""
    p = DEFAULTS
    osc = check_modes(p, reference.modes())
    assert len(osc) == 3
    # wheel hop is the highest mode, near sqrt((K_s + K_t) / M_u) / 2 pi ~ 11 Hz
    hop = math.sqrt((p["K_s"] + p["K_t"]) / p["M_u"]) / (2 * math.pi)
    assert osc[-1][0] == pytest.approx(hop, rel=0.2)
    # body bounce: the whole sprung weight on K_s in series with K_t, ~1-1.5 Hz
    k_ser = p["K_s"] * p["K_t"] / (p["K_s"] + p["K_t"])
    bounce = math.sqrt(k_ser / (p["M_h"] + p["M_b"] + p["M_s"])) / (2 * math.pi)
    assert osc[0][0] == pytest.approx(bounce, rel=0.2)


def test_modes_lightly_damped_has_four_oscillatory_modes():
    p = dict(DEFAULTS, C_p=100.0, C_c=100.0, C_s=100.0)
    osc = check_modes(p, reference.modes(p))
    assert len(osc) == 4


def test_modes_soft_parameters():
    check_modes(SOFT, reference.modes(SOFT))


def test_body_frequency_is_the_two_mass_car_s_when_the_occupant_is_rigid():
    """Occupant springs 1e9 N/m: the body is M_h + M_b + M_s on K_s over the wheel M_u on
    K_t, whose undamped frequencies are the roots of M1 M2 w^4 - (M1 (K_s + K_t) + M2 K_s)
    w^2 + K_s K_t = 0; the body mode is the lower one.  Damping does not move it."""
    p = dict(DEFAULTS, K_p=1e9, K_c=1e9)
    m1, m2 = p["M_h"] + p["M_b"] + p["M_s"], p["M_u"]
    b = m1 * (p["K_s"] + p["K_t"]) + m2 * p["K_s"]
    w2 = (b - math.sqrt(b * b - 4 * m1 * m2 * p["K_s"] * p["K_t"])) / (2 * m1 * m2)
    assert reference.body_frequency(p) == pytest.approx(math.sqrt(w2) / (2 * math.pi), rel=1e-6)
    assert reference.body_frequency(dict(p, C_s=1e5)) == reference.body_frequency(p)
    # the paper's car: the body mode of the undamped car, below the damped |eigenvalue|
    assert reference.body_mode().energy[reference.SPRUNG] > 0.5
    assert 1.15 < reference.body_frequency() < 1.2 < reference.mode_table()[0].f_n
    assert reference.body_frequency({"K_s": 2500.0}) == pytest.approx(0.4508, abs=1e-4)
    assert reference.body_frequency({"K_s": 0.0}) == 0.0  # no spring holds the body


def test_static_deflection():
    assert reference.static_deflection({"K_s": 2500.0}) == (20 + 45 + 240) * 9.80665 / 2500
    assert reference.static_deflection() == pytest.approx(0.1496, abs=1e-4)
    assert reference.static_deflection({"K_s": 0.0}) == math.inf


def test_modes_follow_parameter_overrides():
    soft = reference.modes({"K_s": 2500.0})
    stiff = reference.modes()
    assert min(m[0] for m in soft) < min(m[0] for m in stiff)


# --------------------------------------------------------------------------- CarModel (FMU stepping)


def cosimulate(spec: RoadSpec, step: float, stop: float, params=None):
    """Step CarModel like a master does: (z, v, a) of the road at each step start,
    sub-stepping to land exactly on road breakpoints.  Returns states on the grid."""
    road = Road(spec)
    car = qmodel.CarModel(car_parameters(params))
    n = int(round(stop / step))
    out = np.zeros((n + 1, 8))
    t = 0.0
    for k in range(1, n + 1):
        t_next = k * step
        while t < t_next - SNAP:
            b = road.next_break(t)
            t_end = b if b < t_next - SNAP else t_next
            z, v, a = road.at(t)
            car.step(t_end - t, z, v, a)
            t = t_end
        t = t_next
        out[k] = car.x
    return out


def test_cosimulate_lands_on_breakpoints():
    spec = RoadSpec("trapezoid", height=0.1, length=1.0, speed=7.0, distance=0.3)
    road = Road(spec)
    visited = []
    t, step = 0.0, 1e-3
    for k in range(1, 400):
        while t < k * step - SNAP:
            b = road.next_break(t)
            t = b if b < k * step - SNAP else k * step
            visited.append(t)
        t = k * step
    for b in road.breaks:
        assert min(abs(np.array(visited) - b)) <= SNAP


PAPER_BUMPS = [(L, kmh) for L in (3.7, 2.0, 1.0) for kmh in (10, 40)]


@pytest.mark.parametrize("L, kmh", PAPER_BUMPS)
def test_car_model_matches_reference_on_paper_bumps(L, kmh):
    spec = RoadSpec("bump", height=0.1, length=L, speed=kmh * KMH, distance=1.0)
    stop = spec.default_stop_time
    x = cosimulate(spec, 1e-3, stop)
    r = reference.solve(spec, grid(stop, 1e-3))
    for i, name in enumerate(DISP):
        err = np.max(np.abs(x[:, i] - r[name]))
        assert err <= 1e-6, (name, err)
    assert np.max(np.abs(r["z_h"])) > 1e-2


@pytest.mark.parametrize(
    "profile, kw",
    [
        ("step", dict(speed=10 * KMH, distance=1.0)),
        ("step", dict(speed=40 * KMH, distance=0.7)),
        ("trapezoid", dict(length=1.0, speed=10 * KMH, distance=1.0)),
        ("trapezoid", dict(length=3.7, speed=40 * KMH, distance=1.3, ramp=0.4)),
        ("trapezoid", dict(length=1.0, speed=23 * KMH, distance=0.5, ramp=0.5)),
    ],
)
def test_car_model_exact_for_polynomial_roads(profile, kw):
    spec = RoadSpec(profile, height=0.1, **kw)
    stop = spec.t_leave + 2.0
    x = cosimulate(spec, 1e-3, stop)
    r = reference.solve(spec, grid(stop, 1e-3))
    for i, name in enumerate(DISP + VEL):
        err = np.max(np.abs(x[:, i] - r[name]))
        assert err <= 1e-11 * (1 if i < 4 else 10), (name, err)


@pytest.mark.parametrize("L, kmh", [(1.0, 40), (2.0, 25)])
def test_car_model_convergence_order(L, kmh):
    spec = RoadSpec("bump", height=0.1, length=L, speed=kmh * KMH, distance=1.0)
    stop = spec.t_leave + 1.0
    t = grid(stop, 1e-3)
    r = reference.solve(spec, t)
    x1 = cosimulate(spec, 1e-3, stop)
    x2 = cosimulate(spec, 5e-4, stop)[::2]
    for i, name in enumerate(DISP):
        e1 = np.max(np.abs(x1[:, i] - r[name]))
        e2 = np.max(np.abs(x2[:, i] - r[name]))
        assert e2 < e1
        order = math.log2(e1 / e2)
        assert order >= 2.5, (name, e1, e2, order)


def test_car_model_closed_interval_road_value_would_fail():
    """docs/model.md, road inputs: feeding the closed-interval slope at the bump's end (and
    not landing on breakpoints) costs far more than the error budget; the
    right-hand, breakpoint-aware stepping is what meets it."""
    spec = RoadSpec("bump", height=0.1, length=1.0, speed=10 * KMH, distance=1.0)
    stop = spec.default_stop_time
    r = reference.solve(spec, grid(stop, 1e-3))
    road, car = Road(spec), qmodel.CarModel(car_parameters())
    t0, t1 = spec.t_enter, spec.t_leave
    w = math.pi * spec.speed / spec.length
    xs = [car.x.copy()]
    for k in range(1, int(round(stop / 1e-3)) + 1):
        t = (k - 1) * 1e-3
        if t0 - SNAP <= t <= t1 + SNAP:  # closed interval [t0, t1]
            tau = t - t0
            z, v, a = (
                0.1 * math.sin(w * tau),
                0.1 * w * math.cos(w * tau),
                -0.1 * w * w * math.sin(w * tau),
            )
        else:
            z, v, a = road.at(t)
        car.step(1e-3, z, v, a)
        xs.append(car.x.copy())
    err = np.max(np.abs(np.array(xs)[:, 3] - r["z_u"]))
    assert err > 1e-5


def test_car_model_accelerations_and_tire_force():
    """The FMU's outputs (CarModel.outputs) against the equations of docs/model.md."""
    p = car_parameters(SOFT)
    car = qmodel.CarModel(p)
    rng = np.random.default_rng(3)
    car.x = rng.normal(scale=0.01, size=8)
    z_y, F = 0.03, 120.0
    out = dict(zip(qmodel.OUTPUT_NAMES, car.outputs(z_y, F)))
    want = spec_accelerations(p, car.x[:4], car.x[4:], z_y, F)
    np.testing.assert_allclose(
        [out[n] for n in ("a_h", "a_b", "a_s", "a_u")], want, rtol=1e-13, atol=1e-12
    )
    delta = sum(p[m] for m in ("M_h", "M_b", "M_s", "M_u")) * G / p["K_t"]
    assert out["tire_force"] == pytest.approx(p["K_t"] * (delta + z_y - car.x[3]), rel=1e-14)
    assert out["tire_deflection"] == pytest.approx(z_y - car.x[3], rel=1e-14)
    assert out["suspension_travel"] == pytest.approx(car.x[2] - car.x[3], rel=1e-14)
    np.testing.assert_array_equal([out[n] for n in qmodel.STATE_NAMES], car.x)


def test_a_step_is_committed_only_if_the_new_state_is_within_the_limit():
    """CarModel.advance_by: [x(t+h), OUTPUT_NAMES at t+h with the held road] in one product,
    the state committed if its norm is at most the limit, else kept (and the refused state
    readable); a non-finite result is refused whatever the limit."""
    car = qmodel.CarModel(car_parameters())
    h = 1e-3
    S = car.fused(h)
    r = car.advance_by(S, 0.01, 0.2, -3.0, 50.0, 1e6)
    assert r is not None and len(r) == 8 + len(qmodel.OUTPUT_NAMES)
    np.testing.assert_array_equal(car.x, r[:8])
    held = 0.01 + (0.2 + 0.5 * -3.0 * h) * h
    np.testing.assert_allclose(r[8:], car.outputs(held, 50.0), rtol=1e-12, atol=1e-9)
    before = car.x
    assert car.advance_by(S, 1e300, 0.0, 0.0, 0.0, 1e6) is None
    np.testing.assert_array_equal(car.x, before)
    assert qmodel.state_norm(car.proposed) > 1e6
    assert car.advance_by(S, 2e4, 0.0, 0.0, 0.0, 1e6) is not None  # |x| ~ 1e4 m: bounded
    assert car.advance_by(S, math.nan, 0.0, 0.0, 0.0) is None  # default: any finite state
    assert math.isnan(qmodel.state_norm(car.proposed))
    assert car.advance_by(S, 0.0, math.inf, 0.0, 0.0) is None


def test_car_model_actuator_force_static_deflection():
    """A constant actuator force F pushes sprung and unsprung masses apart by F/K_s
    (the tire sees no net load change), the sign convention of docs/model.md (+F on M_s)."""
    p = car_parameters()
    car = qmodel.CarModel(p)
    F = 500.0
    for _ in range(300):
        car.step(0.1, 0.0, 0.0, 0.0, F)
    z_s, z_u = car.x[2], car.x[3]
    assert z_s - z_u == pytest.approx(F / p["K_s"], rel=1e-9)
    assert z_u == pytest.approx(0.0, abs=1e-12)
    assert car.x[0] == pytest.approx(z_s, rel=1e-9) and car.x[1] == pytest.approx(z_s, rel=1e-9)


def test_transition_cache_tolerates_jitter():
    car = qmodel.CarModel(car_parameters())
    h = 1e-3
    T1 = car.transition(h)
    assert car.transition(h * (1 + 1e-15)) is T1
    assert car.transition(h * (1 - 1e-15)) is T1
    assert car.transition(0.7e-3 + 0.3e-3) is T1  # float-sum jitter
    assert car.transition(2e-3) is not T1
    # and it is the right matrix
    M = np.zeros((12, 12))
    M[:8, :8], B = qmodel.system_matrices(car.params)
    M[:8, 8], M[:8, 11], M[8, 9], M[9, 10] = B[:, 0], B[:, 1], 1.0, 1.0
    np.testing.assert_allclose(T1, scipy.linalg.expm(M * h)[:8], rtol=0, atol=1e-13)


def test_system_matrices_are_spec_equations():
    p = car_parameters(SOFT)
    A, B = qmodel.system_matrices(p)
    rng = np.random.default_rng(7)
    for _ in range(5):
        x = rng.normal(size=8)
        z_y, F = rng.normal(size=2)
        xd = A @ x + B @ np.array([z_y, F])
        np.testing.assert_allclose(xd[:4], x[4:], rtol=1e-15)
        np.testing.assert_allclose(
            xd[4:], spec_accelerations(p, x[:4], x[4:], z_y, F), rtol=1e-12, atol=1e-10
        )


@pytest.mark.parametrize("norm", [1e-3, 1e-2, 0.1, 0.25, 0.3, 1.0, 3.0, 10.0, 30.0, 50.0])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_expm_matches_scipy(norm, seed):
    rng = np.random.default_rng(seed)
    n = 12 if seed != 2 else 8
    M = rng.normal(size=(n, n))
    M *= norm / np.abs(M).sum(axis=0).max()  # 1-norm = norm
    E = qmodel.expm(M)
    want = scipy.linalg.expm(M)
    rel = np.linalg.norm(E - want, 1) / np.linalg.norm(want, 1)
    assert rel <= 1e-13, rel


@pytest.mark.parametrize("h", [1e-4, 1e-3, 5e-3, 2e-2])
def test_expm_on_the_car_system(h):
    car = qmodel.CarModel(car_parameters())
    M = car.generator * h
    rel = np.linalg.norm(qmodel.expm(M) - scipy.linalg.expm(M), 1) / np.linalg.norm(
        scipy.linalg.expm(M), 1
    )
    assert rel <= 1e-13, rel


def test_expm_zero_and_diagonal():
    assert np.array_equal(qmodel.expm(np.zeros((3, 3))), np.eye(3))
    d = np.array([-40.0, 0.5, 3.0])
    np.testing.assert_allclose(qmodel.expm(np.diag(d)), np.diag(np.exp(d)), rtol=1e-13)


# --------------------------------------------------------------------------- mode table


def test_mode_table_has_one_mode_per_degree_of_freedom():
    """Default car: 4 modes; the overdamped pair is one mode with two real poles."""
    table = reference.mode_table()
    assert len(table) == 4
    kinds = [m.kind for m in table]
    assert kinds.count("oscillatory") == 3 and kinds.count("overdamped") == 1
    over = table[kinds.index("overdamped")]
    assert len(over.poles) == 2 and all(p < 0 for p in over.poles)
    # the second-order factor (s - p1)(s - p2) has these f_n and zeta
    p1, p2 = over.poles
    assert over.f_n == pytest.approx(math.sqrt(p1 * p2) / (2 * math.pi), rel=1e-12)
    assert over.zeta > 1
    bodies = [reference.BODY_NAMES[m.body] for m in table]
    assert bodies == ["sprung mass", "lower body and seat", "lower body and seat", "wheel"]
    for m in table:
        assert max(abs(x) for x in m.shape) == pytest.approx(1.0)
        assert sum(m.energy) == pytest.approx(1.0)
    assert [m.f_n for m in table] == sorted(m.f_n for m in table)


def test_a_free_body_is_one_mode_and_warned_about():
    p = {"K_s": 0.0, "C_s": 0.0}
    table = reference.mode_table(p)
    assert len(table) == 4 and table[0].kind == "free" and table[0].f_n == 0.0
    assert [round(x, 6) for x in table[0].shape] == [1.0, 1.0, 1.0, 0.0]
    warning = reference.free_body_warning(p)
    assert "free body" in warning and "K_s = 0" in warning and "sprung mass" in warning
    assert reference.free_body_warning() is None
    assert "free body" in reference.modes_markdown(p)

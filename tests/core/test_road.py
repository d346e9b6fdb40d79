"""Road inputs (qcfmu.core.road) against docs/model.md, road inputs, written out independently here.

Every expectation is computed from the formulas of docs/model.md in this file:

    bump:      z = h sin(pi v (t - t0) / L)   on [t0, t0 + L/v), else 0
    pothole:   the bump mirrored (z = -h sin(...))
    step:      z = h for t >= t0
    trapezoid: linear ramp up over `ramp` metres, flat top, linear ramp down

with t0 = d / v, half-open pieces (right-hand limits at breakpoints), and the
1 ns SNAP: a time less than 1 ns before a breakpoint counts as the breakpoint.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from qcfmu.core.parameters import ParameterError
from qcfmu.core.road import NO_BREAK, SNAP, Road, RoadSpec, breakpoints

KMH = 1 / 3.6


# --------------------------------------------------------------------------- road of docs/model.md


def spec_breaks(profile, h, L, v, d, ramp=None):
    """Breakpoints of docs/model.md: where z, z' or z'' jumps."""
    t0 = d / v
    if profile == "step":
        return [t0]
    if profile in ("bump", "pothole"):
        return [t0, t0 + L / v]
    ramp = L / 4 if ramp is None else ramp
    corners = [t0, t0 + ramp / v, t0 + (L - ramp) / v, t0 + L / v]
    if math.isclose(corners[1], corners[2], rel_tol=0, abs_tol=1e-12):  # triangle
        del corners[2]
    return corners


def spec_road(profile, h, L, v, d, t, ramp=None):
    """(z, z', z'') of docs/model.md, road inputs at scalar t, half-open pieces [start, end)."""
    t0 = d / v
    if profile == "step":
        return (h, 0.0, 0.0) if t >= t0 else (0.0, 0.0, 0.0)
    t1 = t0 + L / v
    if not (t0 <= t < t1):
        return 0.0, 0.0, 0.0
    if profile in ("bump", "pothole"):
        sign = 1.0 if profile == "bump" else -1.0
        w = math.pi * v / L
        arg = w * (t - t0)
        return (
            sign * h * math.sin(arg),
            sign * h * w * math.cos(arg),
            -sign * h * w * w * math.sin(arg),
        )
    ramp = L / 4 if ramp is None else ramp
    rate = h * v / ramp  # |z'| on a ramp [m/s]
    t_top, t_down = t0 + ramp / v, t0 + (L - ramp) / v
    if t < t_top:  # ramp up: z = h (distance travelled) / ramp
        return rate * (t - t0), rate, 0.0
    if t < t_down:
        return h, 0.0, 0.0
    return h - rate * (t - t_down), -rate, 0.0


# A few roads: the paper's bumps and the extra profiles, slow and fast, with
# the wheel starting at, or some way before, the profile.
CASES = [
    ("bump", 0.1, 3.7, 10 * KMH, 1.0),
    ("bump", 0.1, 1.0, 40 * KMH, 2.5),
    ("bump", 0.05, 2.0, 25 * KMH, 0.0),
    ("pothole", 0.1, 1.0, 10 * KMH, 1.0),
    ("pothole", 0.08, 2.0, 30 * KMH, 0.3),
    ("step", 0.1, 1.0, 10 * KMH, 1.0),
    ("step", 0.02, 1.0, 40 * KMH, 0.0),
    ("trapezoid", 0.1, 1.0, 10 * KMH, 1.0),
    ("trapezoid", 0.1, 3.7, 40 * KMH, 2.0),
]
CASE_IDS = [f"{c[0]}-h{c[1]}-L{c[2]}-v{c[3] * 3.6:.0f}-d{c[4]}" for c in CASES]


def make(case, ramp=None):
    profile, h, L, v, d = case
    return Road(RoadSpec(profile=profile, height=h, length=L, speed=v, distance=d, ramp=ramp))


def scales(case, ramp=None):
    """Typical magnitudes of (z, z', z'') for tolerances."""
    profile, h, L, v, d = case
    ramp = L / 4 if ramp is None else ramp
    if profile in ("bump", "pothole"):
        w = math.pi * v / L
        return h, h * w, h * w * w
    if profile == "trapezoid":
        return h, h * v / ramp, 1.0
    return h, 1.0, 1.0


def sample_times(case, ramp=None, n=997, seed=0):
    """Random times over the whole road, the breakpoints themselves, and points
    1 us either side (outside SNAP), but never within SNAP before a breakpoint."""
    profile, h, L, v, d = case
    br = spec_breaks(profile, h, L, v, d, ramp)
    lo, hi = -0.5, br[-1] + 1.0
    rng = np.random.default_rng(seed)
    t = list(rng.uniform(lo, hi, n))
    for b in br:
        t += [b, b - 1e-6, b + 1e-6, b + 1e-10, b - 3 * SNAP]
    t = np.array(sorted(t))
    near_before = np.array([any(0 < b - ti <= SNAP * 1.01 for b in br) for ti in t])
    return t[~near_before]


# --------------------------------------------------------------------------- values


@pytest.mark.parametrize("case", CASES, ids=CASE_IDS)
def test_at_matches_spec_formulas(case):
    road = make(case)
    sz, sv, sa = scales(case)
    for t in sample_times(case):
        want = spec_road(*case, t)
        got = road.at(float(t))
        assert got[0] == pytest.approx(want[0], abs=1e-13 * sz), (t, got, want)
        assert got[1] == pytest.approx(want[1], abs=1e-12 * sv), (t, got, want)
        assert got[2] == pytest.approx(want[2], abs=1e-11 * sa), (t, got, want)


@pytest.mark.parametrize("case", CASES, ids=CASE_IDS)
def test_evaluate_matches_spec_and_scalar(case):
    road = make(case)
    t = sample_times(case, seed=1)
    z, v, a = road.evaluate(t)
    assert z.shape == v.shape == a.shape == t.shape
    want = np.array([spec_road(*case, ti) for ti in t])
    sz, sv, sa = scales(case)
    np.testing.assert_allclose(z, want[:, 0], rtol=0, atol=1e-13 * sz)
    np.testing.assert_allclose(v, want[:, 1], rtol=0, atol=1e-12 * sv)
    np.testing.assert_allclose(a, want[:, 2], rtol=0, atol=1e-11 * sa)
    # vectorised and scalar evaluators agree (to rounding), including at and
    # just before breakpoints where SNAP applies
    t_all = np.concatenate([t, np.array(spec_breaks(*case)) - 0.5 * SNAP])
    zv, vv, av = road.evaluate(t_all)
    scalar = np.array([road.at(float(ti)) for ti in t_all])
    np.testing.assert_allclose(zv, scalar[:, 0], rtol=0, atol=1e-14 * sz)
    np.testing.assert_allclose(vv, scalar[:, 1], rtol=0, atol=1e-13 * sv)
    np.testing.assert_allclose(av, scalar[:, 2], rtol=0, atol=1e-12 * sa)


def test_evaluate_accepts_lists_and_scalars_arrays():
    road = Road(RoadSpec("bump", height=0.1, length=1.0, speed=1.0, distance=0.0))
    z, v, a = road.evaluate([0.25, 0.5])
    assert z == pytest.approx([0.1 * math.sin(math.pi / 4), 0.1])
    z0, v0, a0 = road.evaluate(np.array(0.5))
    assert float(z0) == pytest.approx(0.1)
    assert float(a0) == pytest.approx(-0.1 * math.pi**2)


@pytest.mark.parametrize("case", CASES, ids=CASE_IDS)
def test_derivatives_are_consistent_inside_pieces(case):
    """Inside each piece z' is the derivative of z and z'' of z' (central differences)."""
    road = make(case)
    br = spec_breaks(*case)
    edges = [br[0] - 0.3] + br + [br[-1] + 0.3]
    sz, sv, sa = scales(case)
    for lo, hi in zip(edges[:-1], edges[1:]):
        e = 1e-6
        for t in np.linspace(lo + 10 * e, hi - 10 * e, 23):
            z_p, v_p, _ = road.at(t + e)
            z_m, v_m, _ = road.at(t - e)
            _, v, a = road.at(t)
            assert (z_p - z_m) / (2 * e) == pytest.approx(v, abs=1e-6 * sv + 1e-9)
            assert (v_p - v_m) / (2 * e) == pytest.approx(a, abs=1e-5 * sa + 1e-9)


# --------------------------------------------------------------------------- breakpoints


@pytest.mark.parametrize("case", CASES, ids=CASE_IDS)
def test_breakpoints_exact(case):
    profile, h, L, v, d = case
    road = make(case)
    t0 = d / v
    want = {
        "bump": [t0, t0 + L / v],
        "pothole": [t0, t0 + L / v],
        "step": [t0],
        "trapezoid": [t0, t0 + (L / 4) / v, t0 + (L - L / 4) / v, t0 + L / v],
    }[profile]
    for got in (road.breaks, breakpoints(road.spec)):
        assert len(got) == len(want)
        # exact up to floating-point rounding of the sums (far below SNAP)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-14 * max(1.0, want[-1]))
        assert np.all(np.diff(got) > 0)
    assert road.spec.t_enter == pytest.approx(t0, rel=1e-15)
    assert road.spec.t_leave == pytest.approx(want[-1], rel=1e-15)
    assert road.spec.default_stop_time == pytest.approx(want[-1] + 3.0, rel=1e-15)


def test_bump_breakpoints_exactly_equal_spec_expressions():
    spec = RoadSpec("bump", height=0.1, length=3.7, speed=10 * KMH, distance=1.0)
    t0 = 1.0 / (10 * KMH)
    assert list(Road(spec).breaks) == [t0, t0 + 3.7 / (10 * KMH)]


def test_step_breakpoint_exact():
    spec = RoadSpec("step", height=0.1, speed=10 * KMH, distance=1.0)
    assert list(Road(spec).breaks) == [1.0 / (10 * KMH)]


def test_trapezoid_custom_ramp_and_triangle():
    v, L, r = 5.0, 2.0, 0.3
    road = Road(RoadSpec("trapezoid", height=0.1, length=L, speed=v, distance=1.0, ramp=r))
    np.testing.assert_allclose(
        road.breaks, [0.2, 0.2 + r / v, 0.2 + (L - r) / v, 0.2 + L / v], rtol=0, atol=1e-15
    )
    # ramp = L/2: a triangle, three corners, peak h at the middle, z continuous there
    tri = Road(RoadSpec("trapezoid", height=0.1, length=L, speed=v, distance=1.0, ramp=L / 2))
    mid = 0.2 + (L / 2) / v
    assert len(tri.breaks) == 3
    assert tri.breaks[1] == pytest.approx(mid, abs=1e-15)
    assert tri.at(mid)[0] == pytest.approx(0.1, abs=1e-15)
    assert tri.at(mid)[1] == pytest.approx(-0.1 * v / (L / 2))
    assert tri.at(mid - 1e-7)[1] == pytest.approx(0.1 * v / (L / 2))
    assert tri.at(mid - 1e-7)[0] == pytest.approx(0.1, abs=1e-7)


# --------------------------------------------------------------------------- right-hand limits


@pytest.mark.parametrize("h, L, v", [(0.1, 1.0, 10 * KMH), (0.1, 3.7, 40 * KMH), (0.05, 2.0, 3.0)])
def test_bump_right_hand_limits(h, L, v):
    d = 1.0
    t0, t1 = d / v, d / v + L / v
    road = Road(RoadSpec("bump", height=h, length=L, speed=v, distance=d))
    # start: the sine has just begun
    z, zd, zdd = road.at(t0)
    assert z == 0.0 and zdd == 0.0
    assert zd == pytest.approx(math.pi * v * h / L, rel=1e-15)
    # end: the road is already flat (not -pi v h / L, the closed-interval value)
    assert road.at(t1) == (0.0, 0.0, 0.0)
    # before the start: flat
    assert road.at(t0 - 1e-6) == (0.0, 0.0, 0.0)
    # vectorised evaluator gives the same right-hand limits
    z, zd, zdd = road.evaluate([t0, t1])
    assert zd[0] == pytest.approx(math.pi * v * h / L, rel=1e-15)
    assert zd[1] == 0.0 and z[1] == 0.0 and zdd[1] == 0.0
    # the left-hand limit at the end is the mirrored slope (z' jumps by pi v h / L)
    assert road.at(t1 - 1e-7)[1] == pytest.approx(-math.pi * v * h / L, rel=1e-9)


def test_pothole_right_hand_limits():
    h, L, v, d = 0.1, 1.0, 10 * KMH, 1.0
    t0 = d / v
    road = Road(RoadSpec("pothole", height=h, length=L, speed=v, distance=d))
    assert road.at(t0)[1] == pytest.approx(-math.pi * v * h / L, rel=1e-15)
    assert road.at(t0 + L / v) == (0.0, 0.0, 0.0)
    # half way: the bottom of the pothole, curvature +h w^2
    tm = t0 + L / (2 * v)
    z, zd, zdd = road.at(tm)
    assert z == pytest.approx(-h, rel=1e-15)
    assert zd == pytest.approx(0.0, abs=1e-15)
    assert zdd == pytest.approx(h * (math.pi * v / L) ** 2, rel=1e-14)


def test_step_right_hand_limit():
    h, v, d = 0.1, 10 * KMH, 1.0
    t0 = d / v
    road = Road(RoadSpec("step", height=h, speed=v, distance=d))
    assert road.at(t0) == (h, 0.0, 0.0)
    assert road.at(t0 - 1e-6) == (0.0, 0.0, 0.0)
    assert road.at(t0 + 100.0) == (h, 0.0, 0.0)
    z, _, _ = road.evaluate([t0 - 1e-6, t0, t0 + 1.0])
    assert list(z) == [0.0, h, h]


def test_trapezoid_right_hand_limits_at_corners():
    h, L, v, d = 0.1, 1.0, 10 * KMH, 1.0
    road = Road(RoadSpec("trapezoid", height=h, length=L, speed=v, distance=d))
    rate = h * v / (L / 4)
    c0, c1, c2, c3 = road.breaks
    want = [(0.0, rate), (h, 0.0), (h, -rate), (0.0, 0.0)]
    for c, (z, zd) in zip((c0, c1, c2, c3), want):
        got = road.at(c)
        assert got[0] == pytest.approx(z, abs=1e-15)
        assert got[1] == pytest.approx(zd, rel=1e-14, abs=1e-15)
        assert got[2] == 0.0


# --------------------------------------------------------------------------- continuity


@pytest.mark.parametrize(
    "case",
    [c for c in CASES if c[0] != "step"],
    ids=[i for c, i in zip(CASES, CASE_IDS) if c[0] != "step"],
)
def test_z_continuous_at_breakpoints(case):
    """Bump/pothole ends and trapezoid corners: z has no jump (|dz| <= max|z'| eps)."""
    road = make(case)
    _, sv, _ = scales(case)
    for b in road.breaks:
        for eps in (1e-6, 1e-8):
            left, right = road.at(b - eps)[0], road.at(b)[0]
            assert abs(left - right) <= 1.01 * sv * eps + 1e-15, (b, eps, left, right)
            assert abs(road.at(b + eps)[0] - right) <= 1.01 * sv * eps + 1e-15


def test_step_z_jumps_by_h():
    road = Road(RoadSpec("step", height=0.07, speed=3.0, distance=0.6))
    b = road.breaks[0]
    assert road.at(b)[0] - road.at(b - 1e-8)[0] == pytest.approx(0.07, rel=1e-15)


@pytest.mark.parametrize("case", CASES, ids=CASE_IDS)
def test_z_prime_continuous_between_breakpoints(case):
    """z' is continuous except at breakpoints: on a fine grid away from them its
    increments are bounded by max|z''| dt."""
    road = make(case)
    br = road.breaks
    _, sv, sa = scales(case)
    dt = 1e-4
    t = np.arange(br[0] - 0.2, br[-1] + 0.2, dt)
    # drop grid intervals that contain a breakpoint
    keep = np.ones(t.size - 1, dtype=bool)
    for b in br:
        keep &= ~((t[:-1] <= b + SNAP) & (t[1:] >= b - SNAP))
    _, v, _ = road.evaluate(t)
    jumps = np.abs(np.diff(v))[keep]
    assert jumps.max() <= 1.01 * sa * dt + 1e-12


@pytest.mark.parametrize(
    "case",
    [c for c in CASES if c[0] != "step"],
    ids=[i for c, i in zip(CASES, CASE_IDS) if c[0] != "step"],
)
def test_z_prime_jumps_are_the_spec_ones(case):
    """At each breakpoint z' jumps by exactly the amount of docs/model.md (so the right-hand
    value matters): +-pi v h / L at bump ends, +-h v / ramp at trapezoid corners."""
    profile, h, L, v, d = case
    road = make(case)
    eps = 1e-9 * 3  # outside SNAP, small enough for the slope to be unchanged
    jumps = [road.at(b)[1] - road.at(b - eps)[1] for b in road.breaks]
    if profile in ("bump", "pothole"):
        s = 1.0 if profile == "bump" else -1.0
        j = math.pi * v * h / L
        want = [s * j, s * j]  # 0 -> +j at the start, -j -> 0 at the end
    else:
        r = h * v / (L / 4)
        want = [r, -r, -r, r]
    np.testing.assert_allclose(jumps, want, rtol=1e-6)


# --------------------------------------------------------------------------- next_break / SNAP


def test_next_break_semantics_bump():
    h, L, v, d = 0.1, 1.0, 10 * KMH, 1.0
    t0, t1 = d / v, d / v + L / v
    road = Road(RoadSpec("bump", height=h, length=L, speed=v, distance=d))
    assert NO_BREAK == 1e30
    assert SNAP == 1e-9
    assert road.next_break(-5.0) == t0
    assert road.next_break(0.0) == t0
    assert road.next_break(t0 - 1e-6) == t0
    assert road.next_break(t0 - 2 * SNAP) == t0
    # strictly after t: at the breakpoint itself, the next one
    assert road.next_break(t0) == t1
    # within SNAP before the breakpoint counts as the breakpoint
    assert road.next_break(t0 - 1e-10) == t1
    assert road.next_break(t0 - 0.5 * SNAP) == t1
    assert road.next_break(0.5 * (t0 + t1)) == t1
    assert road.next_break(t1 - 1e-10) == NO_BREAK
    assert road.next_break(t1) == NO_BREAK
    assert road.next_break(t1 + 100.0) == NO_BREAK


@pytest.mark.parametrize("case", CASES, ids=CASE_IDS)
def test_sample_is_at_and_next_break_bit_for_bit(case):
    """The road FMU's outputs from one piece look-up: the same numbers as at + next_break,
    walking forward (the look-up's hint) and back."""
    times = sample_times(case, n=200)
    for order in (times, times[::-1]):
        road, alone = make(case), make(case)
        for t in map(float, order):
            assert road.sample(t) == (*alone.at(t), alone.next_break(t)), t


def test_next_break_step_and_trapezoid():
    step = Road(RoadSpec("step", height=0.1, speed=2.0, distance=1.0))
    assert step.next_break(0.0) == 0.5
    assert step.next_break(0.5 - 1e-10) == NO_BREAK
    assert step.next_break(0.5) == NO_BREAK
    trap = Road(RoadSpec("trapezoid", height=0.1, length=1.0, speed=2.0, distance=1.0))
    c = list(trap.breaks)
    seen, t = [], 0.0
    while (b := trap.next_break(t)) != NO_BREAK:
        seen.append(b)
        t = b
    assert seen == c
    # walking from just before each corner (within SNAP) skips that corner
    assert [trap.next_break(x - 1e-10) for x in c] == c[1:] + [NO_BREAK]


@pytest.mark.parametrize("case", CASES, ids=CASE_IDS)
def test_snap_time_just_before_breakpoint_is_the_breakpoint(case):
    road = make(case)
    sz, sv, sa = scales(case)
    for b in road.breaks:
        at_b = road.at(b)
        for before in (1e-10, 0.5e-9, 0.99e-9):
            # the right-hand piece, extrapolated back by < 1 ns
            got = road.at(b - before)
            assert got[0] == pytest.approx(at_b[0], abs=1.01 * sv * before + 1e-15), (b, before)
            assert got[1] == pytest.approx(at_b[1], abs=1.01 * sa * before + 1e-15), (b, before)
            assert got[2] == pytest.approx(at_b[2], abs=1e-6 * sa), (b, before)
        z, v, a = road.evaluate(np.array([b - 1e-10, b]))
        assert v[0] == pytest.approx(v[1], abs=1.01 * sa * 1e-10 + 1e-15)
        assert z[0] == pytest.approx(z[1], abs=1.01 * sv * 1e-10 + 1e-15)
        # beyond SNAP the left piece holds again: the spec formula's left value
        left = spec_road(*case, b - 2e-9)
        assert road.at(b - 2e-9) == pytest.approx(left, rel=1e-6, abs=1e-12)


def test_snap_with_accumulated_float_steps():
    """A master adding 1 ms steps lands a hair before t0 = 0.36 s: it must get
    the right-hand value there, not the flat road."""
    v = 10 * KMH
    road = Road(RoadSpec("bump", height=0.1, length=1.0, speed=v, distance=1.0))
    t0 = 1.0 / v
    t = 0.0
    while t < t0 - 5e-4:
        t += 1e-3
    assert abs(t - t0) < 1e-9
    assert road.at(t)[1] == pytest.approx(math.pi * v * 0.1 / 1.0, rel=1e-6)
    assert road.next_break(t) == pytest.approx(t0 + 1.0 / v)


# --------------------------------------------------------------------------- RoadSpec


def test_roadspec_defaults():
    s = RoadSpec()
    assert (s.profile, s.height, s.length) == ("bump", 0.1, 1.0)
    assert s.speed == pytest.approx(10 / 3.6)
    assert s.ramp == pytest.approx(0.25)  # L/4
    assert RoadSpec("trapezoid", length=2.0).ramp == pytest.approx(0.5)
    assert RoadSpec.from_kmh(40, profile="step").speed == pytest.approx(40 / 3.6)
    assert RoadSpec.from_kmh(36).speed_kmh == pytest.approx(36.0)


@pytest.mark.parametrize(
    "kw, words",
    [
        (dict(profile="bumpy"), ["bumpy", "bump", "step", "pothole", "trapezoid"]),
        (dict(profile="BUMP"), ["BUMP"]),
        (dict(height=-0.1), ["height", "-0.1", "range"]),
        (dict(height=math.nan), ["height", "nan"]),
        (dict(speed=0.0), ["speed", "0", "range"]),
        (dict(speed=-3.0), ["speed", "-3", "range"]),
        (dict(speed=math.inf), ["speed", "inf"]),
        (dict(length=0.0), ["length", "range"]),
        (dict(distance=-1.0), ["distance", "-1", "range"]),
        (dict(profile="trapezoid", length=1.0, ramp=0.6), ["ramp", "0.6", "length/2", "0.5"]),
        (dict(profile="trapezoid", length=1.0, ramp=0.0), ["ramp", "range"]),
        (dict(profile="trapezoid", length=1.0, ramp=-0.1), ["ramp"]),
        (dict(height="tall"), ["height", "tall", "not a number"]),
    ],
)
def test_roadspec_validation(kw, words):
    with pytest.raises(ParameterError) as info:
        RoadSpec(**kw)
    msg = str(info.value)
    for w in words:
        assert w in msg, (w, msg)


def test_roadspec_boundaries_accepted():
    assert RoadSpec(height=0.0).height == 0.0  # flat road is allowed
    assert RoadSpec(distance=0.0).t_enter == 0.0
    assert RoadSpec("trapezoid", length=1.0, ramp=0.5).ramp == 0.5  # triangle
    # the ramp limit applies to the trapezoid only
    assert RoadSpec("bump", length=1.0, ramp=0.9).ramp == 0.9


@pytest.mark.parametrize("kmh", [0, -10, math.nan, "fast"])
def test_from_kmh_rejects(kmh):
    with pytest.raises(ParameterError, match="speed"):
        RoadSpec.from_kmh(kmh)

"""The measured profile and the standard obstacles in the road FMU's code (qcfmu.core.road).

z_y(t) = e(x) - e(x_0) at x = x_0 + v t - d; v_y and a_y exact for the interpolation;
every sample a breakpoint; the hump a circular arc; the table and the cushion ramps.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from qcfmu.core.parameters import PROFILE_DIMENSIONS, ParameterError
from qcfmu.core.road import NO_BREAK, Road, RoadSpec, breakpoints


@pytest.fixture(scope="module")
def samples(measured_csv):
    data = np.loadtxt(measured_csv, delimiter=",", skiprows=1)
    return data[:, 0], data[:, 1]


def spec(csv, interpolation="linear", kmh=36.0, distance=1.0):
    return RoadSpec.from_kmh(
        kmh,
        profile="profile",
        profile_file=str(csv),
        interpolation=interpolation,
        distance=distance,
    )


def test_linear_profile_is_the_samples_joined_by_chords(measured_csv, samples):
    x, e = samples
    s = spec(measured_csv)
    t = np.linspace(-0.5, s.t_leave + 1.0, 20001)
    z, v, a = Road(s).evaluate(t)
    position = x[0] + s.speed * t - s.distance
    assert np.max(np.abs(z - (np.interp(position, x, e) - e[0]))) < 1e-15
    assert np.all(z[position < x[0]] == 0.0)  # the first height before the profile
    assert np.all(z[position > x[-1]] == e[-1] - e[0])  # the last after it
    seg = np.clip(np.searchsorted(x, position, side="right") - 1, 0, x.size - 2)
    inside = (position > x[0]) & (position < x[-1])
    chord = np.diff(e) / np.diff(x) * s.speed
    assert np.max(np.abs(v[inside] - chord[seg[inside]])) < 1e-12  # exact slope
    assert np.all(a == 0.0)


def test_every_sample_of_the_linear_profile_is_a_breakpoint(measured_csv, samples):
    x, _ = samples
    s = spec(measured_csv)
    times = s.t_enter + (x - x[0]) / s.speed
    assert np.allclose(breakpoints(s), times, rtol=0, atol=1e-15)
    road = Road(s)
    t, landed = 0.0, []
    while True:  # a master that steps from breakpoint to breakpoint lands on each sample
        t = road.next_break(t)
        if t == NO_BREAK:
            break
        landed.append(t)
    assert np.array_equal(landed, times)


def test_cubic_profile_is_scipys_not_a_knot_spline_with_exact_derivatives(measured_csv, samples):
    x, e = samples
    s = spec(measured_csv, "cubic", kmh=50.0)
    spline = CubicSpline(x, e, bc_type="not-a-knot")
    t = np.linspace(s.t_enter, s.t_leave, 30001)[1:-1]
    position = x[0] + s.speed * (t - s.t_enter)
    z, v, a = Road(s).evaluate(t)
    assert np.max(np.abs(z - (spline(position) - e[0]))) < 1e-13
    assert np.max(np.abs(v - s.speed * spline(position, 1))) < 1e-10
    assert np.max(np.abs(a - s.speed**2 * spline(position, 2))) < 1e-7 * np.max(np.abs(a))


def test_scalar_lookups_from_any_direction_agree_with_the_vectorised_ones(measured_csv):
    s = spec(measured_csv, "cubic")
    road = Road(s)
    t = np.random.default_rng(3).uniform(-1.0, s.t_leave + 1.0, 3000)
    t = np.concatenate([np.sort(t), t])  # forward (the hint), then at random
    z, v, a = road.evaluate(t)
    scalar = np.array([road.at(float(x)) for x in t])
    assert np.allclose(scalar, np.column_stack([z, v, a]), rtol=1e-12, atol=1e-15)
    assert [road.piece_index(float(x)) for x in t] == (
        np.searchsorted(road.starts, t + 1e-9, side="right") - 1
    ).tolist()


def test_a_height_or_length_for_the_measured_profile_is_refused_not_ignored(measured_csv, samples):
    x, _ = samples
    s = spec(measured_csv)
    assert s.length == pytest.approx(x[-1] - x[0], rel=1e-15)
    assert replace(s, speed=3.0).length == s.length  # its own length is no conflict
    with pytest.raises(ParameterError, match=r"length = 3.0 m does not apply to the measured"):
        replace(s, length=3.0)
    with pytest.raises(ParameterError, match=rf"height = 0.2 m does not apply .* {measured_csv}"):
        replace(s, height=0.2)


def test_the_fmu_parameters_carry_the_file_and_the_interpolation(measured_csv):
    p = spec(measured_csv, "cubic").fmu_parameters()
    assert p["profile"] == 7 and p["interpolation"] == 2
    assert p["profile_file"] == str(measured_csv)
    assert "profile_file" not in RoadSpec().fmu_parameters()  # only a measured road sets it


# -- the standard obstacles -----------------------------------------------------------


def test_the_obstacles_take_their_standard_dimensions():
    hump = RoadSpec(profile="hump")
    assert (hump.height, hump.length) == (0.075, 3.7)
    table = RoadSpec(profile="table")
    assert table.height == 0.075 and table.ramp == pytest.approx(0.975)  # gradient 1:13
    assert table.length == pytest.approx(7.0 + 2 * 0.975)  # a 7 m plateau
    cushion = RoadSpec(profile="cushion")
    assert (cushion.height, cushion.length) == (0.075, 3.0)
    assert cushion.ramp == pytest.approx(0.6)  # gradient 1:8
    assert PROFILE_DIMENSIONS["hump"]["length"] == 3.7
    # given dimensions win; the table's ramp follows its height at the standard gradient
    assert RoadSpec(profile="table", height=0.1).ramp == pytest.approx(1.3)
    assert RoadSpec(profile="hump", height=0.1).length == 3.7
    assert RoadSpec(profile="bump").height == 0.1 and RoadSpec().length == 1.0


@pytest.mark.parametrize("height", [0.075, 0.1])
def test_the_hump_is_a_circular_arc_with_exact_derivatives(height):
    s = RoadSpec.from_kmh(25.0, profile="hump", height=height)
    L, h, v = s.length, s.height, s.speed
    R = (L * L / 4 + h * h) / (2 * h)
    t = np.linspace(s.t_enter, s.t_leave, 4001)[1:-1]
    u = v * (t - s.t_enter) - L / 2
    z, zv, za = Road(s).evaluate(t)
    assert np.max(np.abs(z - (np.sqrt(R * R - u * u) - (R - h)))) < 1e-14  # R eps = 4e-15
    assert np.max(np.abs(zv - (-v * u / np.sqrt(R * R - u * u)))) < 1e-14
    assert np.max(np.abs(za - (-v * v * R * R / (R * R - u * u) ** 1.5))) < 1e-13
    assert np.max(z) == pytest.approx(h, abs=1e-12)
    assert np.allclose(breakpoints(s), [s.t_enter, s.t_leave], rtol=0, atol=1e-15)
    assert Road(s).at(s.t_enter - 1e-3) == (0.0, 0.0, 0.0)


def test_a_hump_of_height_half_its_length_is_refused():
    with pytest.raises(ParameterError, match="at most a semicircle"):
        RoadSpec(profile="hump", height=0.5, length=1.0)


@pytest.mark.parametrize("profile", ["table", "cushion"])
def test_table_and_cushion_ramp_up_hold_and_ramp_down(profile):
    s = RoadSpec.from_kmh(20.0, profile=profile)
    road = Road(s)
    v, h, ramp = s.speed, s.height, s.ramp
    up = s.t_enter + 0.5 * ramp / v
    assert road.at(up) == pytest.approx((h / 2, h * v / ramp, 0.0), rel=1e-12)
    top = s.t_enter + 0.5 * s.length / v
    assert road.at(top) == (h, 0.0, 0.0)
    expected = [s.t_enter, s.t_enter + ramp / v, s.t_leave - ramp / v, s.t_leave]
    assert np.allclose(breakpoints(s), expected, rtol=1e-14)
    assert math.isclose(road.at(s.t_leave)[0], 0.0, abs_tol=1e-15)

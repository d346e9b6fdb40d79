"""Parameters (qcfmu.core.parameters): defaults from docs/model.md, validation, name hints.

Expected numbers are the literal values of the paper's table (docs/model.md), not the code's output.
"""

from __future__ import annotations

import math
import re

import pytest

from qcfmu.core import parameters as P
from qcfmu.core.parameters import ParameterError

#: docs/model.md, the table and "the model's defaults" paragraph, copied literally.
PAPER_DEFAULTS = {
    "M_h": 20.0,
    "M_b": 45.0,
    "M_s": 240.0,
    "M_u": 36.0,
    "K_p": 45005.3,
    "C_p": 1360.0,
    "K_c": 20000.0,
    "C_c": 1649.03,
    "K_s": 20000.0,
    "C_s": 1649.03,
    "K_t": 160000.0,
}
PAPER_G = 9.80665


# --------------------------------------------------------------------------- defaults


#: The options at the paper's links (docs/hardware.md): every default is the paper's model.
PAPER_OPTIONS = {"tire_contact": 1, "seat_contact": 1, "damper": 1, "bump_stops": 0}


def test_defaults_match_spec_table():
    links = {p.name: p.default for p in P.LINK_PARAMETERS}
    assert P.car_parameters() == {**PAPER_DEFAULTS, **PAPER_OPTIONS, **links}
    assert P.nonlinear_links(P.car_parameters()) == ()
    assert set(P.CAR_PARAMETER_NAMES) == set(PAPER_DEFAULTS)
    assert len(P.CAR_PARAMETERS) == 11
    for spec in P.CAR_PARAMETERS:
        assert spec.default == PAPER_DEFAULTS[spec.name], spec.name


def test_tire_contact_choice():
    spec = P.car_spec("tire_contact")
    assert spec.check("linear") == P.LINEAR == 1 and spec.check("unilateral") == P.UNILATERAL == 2
    assert spec.check(2) == 2 and spec.check("2") == 2
    assert P.parse_assignment("tire_contact=unilateral") == ("tire_contact", 2)
    for bad in ("sticky", 0, 3, 1.5, True):
        with pytest.raises(ParameterError, match="tire_contact"):
            spec.check(bad)
    assert "1=linear | 2=unilateral" in spec.range_text()


@pytest.mark.parametrize(
    "name, choices",
    [
        ("seat_contact", "1=linear | 2=unilateral"),
        ("damper", "1=linear | 2=bilinear"),
        ("bump_stops", "0=off | 1=on"),
    ],
)
def test_link_options_are_choices(name, choices):
    spec = P.car_spec(name)
    assert spec.range_text() == choices
    for code, choice in (c.split("=") for c in choices.split(" | ")):
        assert spec.check(choice) == int(code) == spec.check(code)
        assert P.parse_assignment(f"{name}={choice}") == (name, int(code))
    for bad in ("sticky", -1, 3, 1.5, True):
        with pytest.raises(ParameterError, match=rf"{name} = .*allowed range {re.escape(choices)}"):
            spec.check(bad)


def test_nonlinear_links_names_the_options_that_switch():
    p = P.car_parameters(seat_contact="unilateral", bump_stops="on")
    assert P.nonlinear_links(p) == ("seat_cushion", "bump_stops")
    every = dict(tire_contact=2, seat_contact=2, damper=2, bump_stops=1)
    assert P.nonlinear_links(P.car_parameters(every)) == P.LINK_NAMES
    assert P.nonlinear_links({}) == ()  # missing options: the paper's links


@pytest.mark.parametrize(
    "name, value, allowed",
    [
        ("v_knee", 0.0, "(0, 100] m/s"),
        ("v_knee", -0.1, "(0, 100] m/s"),
        ("stop_clearance_compression", -0.01, "[0, 1] m"),
        ("stop_clearance_rebound", -1e-9, "[0, 1] m"),
        ("K_stop", -1.0, "[0, 1e+09] N/m"),
        ("C_s_rebound", -5.0, "[0, 1e+07] N.s/m"),
        ("C_s_compression_high", float("nan"), "[0, 1e+07] N.s/m"),
    ],
)
def test_bad_link_parameters_are_refused_with_their_range(name, value, allowed):
    with pytest.raises(ParameterError, match=rf"{name} = .* allowed range {re.escape(allowed)}"):
        P.car_parameters({name: value})


def test_unilateral_cushion_needs_a_cushion_spring():
    assert P.car_parameters(K_c=0.0)["K_c"] == 0.0  # the linear cushion may vanish
    with pytest.raises(ParameterError, match=r"K_c = 0.0 N/m .*seat_contact = unilateral"):
        P.car_parameters(K_c=0.0, seat_contact="unilateral")
    assert P.static_seat_deflection(P.car_parameters()) == pytest.approx(
        (20.0 + 45.0) * PAPER_G / 20000.0, rel=1e-15
    )


def test_link_rates_count_in_the_overflow_check_only_when_on():
    tiny = {"M_u": 1e-300, "K_s": 0.0, "C_s": 0.0, "K_t": 1e-6, "K_stop": 1e9}
    assert P.car_parameters(tiny)["M_u"] == 1e-300  # stops off: K_stop is not used
    with pytest.raises(ParameterError, match="K_stop"):
        P.car_parameters(tiny, bump_stops="on")


@pytest.mark.parametrize(
    "name, unit",
    [
        ("M_h", "kg"),
        ("M_b", "kg"),
        ("M_s", "kg"),
        ("M_u", "kg"),
        ("K_p", "N/m"),
        ("K_c", "N/m"),
        ("K_s", "N/m"),
        ("K_t", "N/m"),
        ("C_p", "N.s/m"),
        ("C_c", "N.s/m"),
        ("C_s", "N.s/m"),
    ],
)
def test_units(name, unit):
    assert P.car_spec(name).unit == unit


def test_defaults_are_accepted_by_their_own_ranges():
    for spec in P.CAR_PARAMETERS:
        assert spec.check(spec.default) == spec.default


def test_static_tire_deflection():
    # docs/model.md: delta_st = (M_h + M_b + M_s + M_u) g / K_t ~ 0.0209 m
    expected = (20.0 + 45.0 + 240.0 + 36.0) * PAPER_G / 160000.0
    assert P.GRAVITY == PAPER_G
    assert P.static_tire_deflection(PAPER_DEFAULTS) == pytest.approx(expected, rel=1e-15)
    assert P.static_tire_deflection(PAPER_DEFAULTS) == pytest.approx(0.0209, abs=5e-5)
    stiff = dict(PAPER_DEFAULTS, K_t=320000.0)
    assert P.static_tire_deflection(stiff) == pytest.approx(expected / 2, rel=1e-15)


def test_default_road_is_the_city_bump_at_10_kmh():
    # docs/studies.md: the city bump (L = 1 m, h = 0.1 m) at v = 10 km/h is the default.
    assert P.road_spec("height").default == 0.1
    assert P.road_spec("length").default == 1.0
    assert P.road_spec("speed").default == pytest.approx(10.0 / 3.6, rel=1e-15)
    assert P.road_spec("ramp").default == pytest.approx(
        1.0 / 4.0
    )  # L/4 (docs/model.md, road inputs)


# --------------------------------------------------------------------------- overrides


def test_overrides_mapping_and_keywords():
    p = P.car_parameters({"K_s": 15000, "C_s": "800"}, M_s=250)
    assert p["K_s"] == 15000.0 and isinstance(p["K_s"], float)
    assert p["C_s"] == 800.0
    assert p["M_s"] == 250.0
    # keywords win over the mapping; untouched parameters keep their defaults
    assert P.car_parameters({"K_s": 1.0}, K_s=2.0)["K_s"] == 2.0
    assert {
        k: v for k, v in p.items() if k in PAPER_DEFAULTS and k not in ("K_s", "C_s", "M_s")
    } == {k: v for k, v in PAPER_DEFAULTS.items() if k not in ("K_s", "C_s", "M_s")}


@pytest.mark.parametrize(
    "name, value",
    [
        ("K_s", 0.0),  # a link spring may vanish (no suspension spring)
        ("C_s", 0.0),  # an undamped suspension is physical
        ("C_p", 0.0),
        ("K_t", 1e-6),  # any positive tire stiffness
        ("M_u", 1e-3),  # any positive mass
    ],
)
def test_boundary_values_accepted(name, value):
    assert P.car_parameters({name: value})[name] == value


# --------------------------------------------------------------------------- bad values


def _value_texts(value):
    """Ways a message may legitimately print ``value``."""
    texts = {str(value), repr(value)}
    try:
        x = float(value)
    except (TypeError, ValueError):
        return texts
    texts |= {repr(x), str(x), f"{x:g}"}
    return texts


# (name, bad value, expected lower-bound text of the allowed range)
BAD_VALUES = [
    ("M_h", 0.0, "(0"),
    ("M_s", 0, "(0"),
    ("M_u", -36.0, "(0"),
    ("M_b", -1e-9, "(0"),
    ("K_s", -1.0, "[0"),
    ("K_p", -45005.3, "[0"),
    ("K_c", -0.5, "[0"),
    ("K_t", 0.0, "(0"),
    ("K_t", -160000.0, "(0"),
    ("C_s", -1.0, "[0"),
    ("C_s", math.nan, "[0"),
    ("K_s", math.inf, "[0"),
    ("M_s", -math.inf, "(0"),
    ("K_t", math.nan, "(0"),
    ("C_c", "abc", "[0"),
    ("K_s", "1.5e4x", "[0"),
    ("M_h", "", "(0"),
    ("K_p", None, "[0"),
]


@pytest.mark.parametrize("name, value, lower", BAD_VALUES)
def test_bad_value_raises_naming_parameter_value_and_range(name, value, lower):
    with pytest.raises(ParameterError) as info:
        P.car_parameters({name: value})
    msg = str(info.value)
    assert re.search(rf"\b{re.escape(name)}\b", msg), msg
    assert any(t in msg for t in _value_texts(value)), msg
    assert "range" in msg, msg
    assert lower in msg, msg
    assert P.car_spec(name).unit in msg, msg


def test_parameter_error_is_a_value_error():
    # callers that catch ValueError (argparse, fmpy wrappers) still see it
    assert issubclass(ParameterError, ValueError)


@pytest.mark.parametrize("name", ["M_h", "K_t", "C_s"])
def test_check_via_spec_equals_check_via_car_parameters(name):
    spec = P.car_spec(name)
    with pytest.raises(ParameterError):
        spec.check(-1.0)
    assert spec.check("12.5") == 12.5


# --------------------------------------------------------------------------- unknown names


@pytest.mark.parametrize(
    "typo, expected",
    [
        ("K_S", "K_s"),
        ("Ks", "K_s"),
        ("ks", "K_s"),
        ("k_s", "K_s"),
        ("KS", "K_s"),
        ("Cs", "C_s"),
        ("C_S", "C_s"),
        ("M_H", "M_h"),
        ("mh", "M_h"),
        ("Kt", "K_t"),
        ("K_T", "K_t"),
        ("kp", "K_p"),
    ],
)
def test_unknown_name_suggests_nearest(typo, expected):
    with pytest.raises(ParameterError) as info:
        P.car_parameters({typo: 1.0})
    msg = str(info.value)
    assert repr(typo) in msg or typo in msg, msg
    m = re.search(r"did you mean (\w+)", msg)
    assert m is not None, msg
    assert m.group(1) == expected, msg


def test_unknown_name_without_close_match_lists_valid_names():
    with pytest.raises(ParameterError) as info:
        P.car_parameters(speed=3.0)
    msg = str(info.value)
    assert "speed" in msg
    for name in PAPER_DEFAULTS:
        assert name in msg


def test_unknown_road_parameter():
    with pytest.raises(ParameterError, match="did you mean height"):
        P.road_spec("hieght")


# --------------------------------------------------------------------------- parse_assignment


@pytest.mark.parametrize(
    "text, expected",
    [
        ("K_s=15000", ("K_s", 15000.0)),
        (" C_s = 800.5 ", ("C_s", 800.5)),
        ("K_t=1.6e5", ("K_t", 160000.0)),
    ],
)
def test_parse_assignment(text, expected):
    name, value = P.parse_assignment(text)
    assert (name, value) == expected
    assert isinstance(value, float)


@pytest.mark.parametrize(
    "text, words",
    [
        ("K_s15000", ["K_s15000", "NAME=VALUE"]),
        ("K_s=abc", ["K_s", "abc"]),
        ("K_s=-5", ["K_s", "-5"]),
        ("K_t=0", ["K_t", "0"]),
        ("K_S=15000", ["K_S", "K_s"]),
    ],
)
def test_parse_assignment_errors(text, words):
    with pytest.raises(ParameterError) as info:
        P.parse_assignment(text)
    for w in words:
        assert w in str(info.value)


# --------------------------------------------------------------------------- profile codes


def test_profile_codes_roundtrip():
    for name in ("bump", "step", "pothole", "trapezoid", "iso8608", "sine"):
        assert P.profile_name(P.profile_code(name)) == name
    assert P.profile_code("bump") == 1
    assert P.profile_code("iso8608") == 5
    assert P.profile_code("sine") == 6


@pytest.mark.parametrize("code", [0, len(P.PROFILES) + 1, -1, True, 1.0, "1"])
def test_profile_name_rejects_bad_codes(code):
    with pytest.raises(ParameterError, match="profile"):
        P.profile_name(code)


def test_profile_code_rejects_unknown():
    with pytest.raises(ParameterError, match="bumpy"):
        P.profile_code("bumpy")

"""Property tests (hypothesis) of the co-simulation against the exact reference (docs/faults.md).

Tolerances, and why:

* Paper range (the paper's car, K_s 2500..20000 N/m, C_s 500..3000 N.s/m,
  bumps 1..3.7 m at 5..40 km/h, h <= 0.1 m): max |error| <= 1e-6 m on every
  displacement at the 1 ms step -- the project's validation tolerance.
* Wide physical range (masses 1 kg..10 t, springs 1e2..1e7 N/m, dampers 0 or
  1..1e5 N.s/m, bumps 5 cm..50 m at 0.1..100 m/s): the car is integrated
  exactly over each step; the only error is the second-order hold of the road,
  whose input error over a step is |z'''| h^3 / 6 = H (w h)^3 / 6 for a
  half-sine of height H and angular frequency w = pi v / L.  So the error is
  bounded *relative to H* by a multiple of (w h)^3: the property is
  max |error| <= H ((w h)^3 + 1e-7), i.e. 6x the per-step input error bound
  (observed: <= 0.1 H (w h)^3 over hundreds of random cases; the 1e-7 H is the
  rounding floor of up to 10^5 exact steps).  Polynomial roads (step,
  trapezoid) are held exactly: error <= 1e-7 H.  An absolute 1e-6 m would be
  wrong here both ways: too strict for a 1 m bump at 360 km/h (w h ~ 1), far
  too loose for a 0.1 mm bump.
* Anywhere in the allowed ranges (down to 1e-300 kg): the run either gives
  finite values, or stops with a clear error (ParameterError/ValueError
  before work, or FmuError with the FMU's message) -- never a crash, never a
  NaN in a result.
* Outside the ranges: always a ParameterError naming the parameter and the
  range, at the API and (as a logged error + fmi2Discard) at the FMU.

Bounded: max_examples 25..60 per property, no deadline (runs vary); the file
runs in well under a minute on an idle machine.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy.fmi2 import fmi2Integer, fmi2Real
from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st

from helpers import CAR_VR, DISCARD, OK, max_error, vrs
from helpers import reals as _reals
from qcfmu import reference
from qcfmu.core.parameters import CAR_PARAMETERS, ROAD_PARAMETERS, ParameterError, car_parameters
from qcfmu.core.road import RoadSpec
from qcfmu.cosim import master as cosim
from qcfmu.fmu.interface import QUARTER_CAR
from qcfmu.results import COLUMNS

# A numpy warning inside an FMU (it shares this interpreter) is a failure here: under this
# filter it would surface as an "internal error" fault instead of a clear message.
pytestmark = pytest.mark.filterwarnings("error::RuntimeWarning")

CHECKED = ("z_h", "z_b", "z_s", "z_u", "tire_deflection", "suspension_travel")
H = 1e-3
_BASE = settings(
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)


def examples(n: int) -> settings:
    return settings(_BASE, max_examples=n)


def assert_finite(res):
    for c in COLUMNS:
        assert np.isfinite(res[c]).all(), c


def log_uniform(lo, hi):
    return st.floats(math.log(lo), math.log(hi)).map(lambda x: min(max(math.exp(x), lo), hi))


# -- 1. the paper's range: the validation tolerance ------------------------------------------


@st.composite
def paper_cases(draw):
    profile = draw(st.sampled_from(["bump", "pothole", "step", "trapezoid"]))
    L = draw(st.floats(1.0, 3.7))
    road = RoadSpec.from_kmh(
        draw(st.floats(5.0, 40.0)),
        profile=profile,
        length=L,
        height=draw(st.floats(0.01, 0.1)),
        distance=draw(st.floats(0.0, 2.0)),
        ramp=draw(st.floats(0.1, 0.5)) * L if profile == "trapezoid" else None,
    )
    params = {
        "K_s": draw(st.sampled_from([2500.0, 10000.0, 20000.0]) | st.floats(2500, 20000)),
        "C_s": draw(st.floats(500.0, 3000.0)),
    }
    return road, params


@examples(30)
@given(paper_cases())
@pytest.mark.slow
def test_paper_range_agrees_with_the_reference_within_1e6_m(case):
    road, params = case
    sim = cosim.simulate(road, params, stop_time=road.t_leave + 1.0)
    assert_finite(sim)
    ref = reference.solve(road, sim.time, params)
    assert max_error(sim, ref, CHECKED) <= 1e-6


# -- 2. a wide physical range: a relative tolerance --------------------------------------------

damping = st.just(0.0) | log_uniform(1.0, 1e5)


@st.composite
def wide_cases(draw):
    params = {
        "M_h": draw(log_uniform(1, 1e3)),
        "M_b": draw(log_uniform(1, 1e3)),
        "M_s": draw(log_uniform(1, 1e4)),
        "M_u": draw(log_uniform(1, 1e3)),
        "K_p": draw(log_uniform(1e2, 1e7)),
        "K_c": draw(log_uniform(1e2, 1e7)),
        "K_s": draw(log_uniform(1e2, 1e7)),
        "K_t": draw(log_uniform(1e3, 1e7)),
        "C_p": draw(damping),
        "C_c": draw(damping),
        "C_s": draw(damping),
    }
    profile = draw(st.sampled_from(["bump", "pothole", "step", "trapezoid"]))
    L, v = draw(log_uniform(0.05, 50.0)), draw(log_uniform(0.1, 100.0))
    assume(L / v <= 3.0)  # bounded run time
    road = RoadSpec(
        profile=profile,
        height=draw(log_uniform(1e-4, 1.0)),
        length=L,
        speed=v,
        distance=draw(st.floats(0.0, 1.0)),
        ramp=draw(st.floats(0.05, 0.5)) * L if profile == "trapezoid" else None,
    )
    return road, params


@examples(25)
@given(wide_cases())
@pytest.mark.slow
def test_wide_range_agrees_within_a_relative_tolerance(case):
    road, params = case
    try:
        sim = cosim.simulate(road, params, stop_time=road.t_leave + 0.3)
    except cosim.FmuError as exc:  # a clear refusal is allowed, nothing else
        assert "too stiff" in str(exc), exc
        return
    assert_finite(sim)
    ref = reference.solve(road, sim.time, params)
    wh = math.pi * road.speed / road.length * H
    smooth = road.profile in ("bump", "pothole")
    tol = road.height * ((wh**3 if smooth else 0.0) + 1e-7)
    assert max_error(sim, ref, CHECKED) <= tol, (max_error(sim, ref, CHECKED), tol, wh)


# -- 3. anywhere in the allowed ranges: finite values or a clear error ----------------------


def in_range(spec):
    lo = spec.min if spec.min_inclusive else math.nextafter(spec.min, math.inf)
    edges = st.sampled_from([lo, spec.max, spec.default])
    if lo > 0:
        spread = log_uniform(lo, spec.max)
    else:
        spread = st.just(0.0) | log_uniform(1e-300, spec.max)
    return edges | spread | st.floats(lo, spec.max)


@st.composite
def any_allowed_case(draw):
    params = {p.name: draw(in_range(p)) for p in CAR_PARAMETERS}
    road_kw = {p.name: draw(in_range(p)) for p in ROAD_PARAMETERS if p.name != "ramp"}
    road_kw["profile"] = draw(st.sampled_from(["bump", "pothole", "step", "trapezoid"]))
    if road_kw["profile"] == "trapezoid":
        road_kw["ramp"] = draw(st.floats(0.0, 0.5, exclude_min=True)) * road_kw["length"]
    return params, road_kw


@examples(60)
@given(any_allowed_case())
@pytest.mark.slow
def test_anywhere_in_range_gives_finite_values_or_a_clear_error(case):
    params, road_kw = case
    try:
        road = RoadSpec(**road_kw)
    except ParameterError as exc:  # crossed in under 1 us, never, or ramp rounds to 0
        assert any(
            k in str(exc)
            for k in ("it must take at least", "too low", "is outside its allowed range")
        ), exc
        event("road refused")
        return
    # the car rests until the wheel meets the profile: start just before (bounded run time)
    start = road.t_enter - 0.05 if 0.05 < road.t_enter < 1e6 else 0.0
    try:
        params = car_parameters(params)
    except ParameterError as exc:  # in range one by one, but overflowing together
        assert "overflow" in str(exc), exc
        event("car refused")
        return
    try:
        sim = cosim.simulate(road, params, stop_time=start + 0.5, comm_step=H, start_time=start)
    except cosim.FmuError as exc:
        assert any(k in str(exc) for k in ("too stiff", "overflow", "diverged")), exc
        event("FMU refused")
        return
    event("ran")
    assert_finite(sim)


# -- 4. outside the ranges: always a clear error ------------------------------------------------


def out_of_range(spec):
    below = spec.min if not spec.min_inclusive else math.nextafter(spec.min, -math.inf)
    return (
        st.sampled_from([math.nan, math.inf, -math.inf, below, math.nextafter(spec.max, math.inf)])
        | st.floats(max_value=below, allow_nan=False, allow_infinity=False)
        | st.floats(
            min_value=math.nextafter(spec.max, math.inf), allow_nan=False, allow_infinity=False
        )
    )


@st.composite
def bad_parameter(draw):
    spec = draw(st.sampled_from(CAR_PARAMETERS))
    return spec, draw(out_of_range(spec))


@examples(40)
@given(bad_parameter())
def test_out_of_range_car_parameter_is_always_a_clear_error(bad):
    spec, value = bad
    with pytest.raises(ParameterError) as err:
        car_parameters({spec.name: value})
    assert (
        f"parameter {spec.name} = {value!r} is outside its allowed range "
        f"{spec.range_text()}" in str(err.value)
    )


@st.composite
def bad_road_parameter(draw):
    spec = draw(st.sampled_from([p for p in ROAD_PARAMETERS if p.name != "ramp"]))
    return spec, draw(out_of_range(spec))


@examples(30)
@given(bad_road_parameter())
def test_out_of_range_road_parameter_is_always_a_clear_error(bad):
    spec, value = bad
    with pytest.raises(ParameterError) as err:
        RoadSpec(**{spec.name: value})
    assert f"{spec.name} = {value!r} is outside its allowed range" in str(err.value)


# -- 5. the FMU, through fmpy: out-of-range values and random call sequences -------------------


@pytest.fixture(scope="module")
def car(raw_car):
    return raw_car


def _raw(fmu, fn, *args):
    """One raw FMI call; the log accumulates (checked over a whole call sequence)."""
    return fmu.call(fn, *args, keep_log=True)


def _vrs(refs):
    return vrs(refs)[0]


def _good_run(inst):
    """fmi2Reset, then initialise and step: the instance works."""
    inst.messages.clear()
    assert _raw(inst, "fmi2Reset") == OK
    assert _raw(inst, "fmi2SetupExperiment", 0, 0.0, 0.0, 0, 0.0) == OK
    assert _raw(inst, "fmi2EnterInitializationMode") == OK
    assert _raw(inst, "fmi2ExitInitializationMode") == OK
    assert _raw(inst, "fmi2SetReal", _vrs([CAR_VR["z_y"]]), 1, _reals([0.01])) == OK
    for k in range(5):
        assert _raw(inst, "fmi2DoStep", k * H, H, 1) == OK, inst.messages
    out = _reals([0.0])
    assert _raw(inst, "fmi2GetReal", _vrs([CAR_VR["z_u"]]), 1, out) == OK
    assert math.isfinite(out[0]) and out[0] != 0.0 and not inst.messages


@examples(30)
@given(bad_parameter())
def test_fmu_refuses_out_of_range_parameters_with_a_message(car, bad):
    spec, value = bad
    car.messages.clear()
    assert _raw(car, "fmi2Reset") == OK
    assert _raw(car, "fmi2SetReal", _vrs([CAR_VR[spec.name]]), 1, _reals([value])) == OK
    assert _raw(car, "fmi2SetupExperiment", 0, 0.0, 0.0, 0, 0.0) == OK
    assert _raw(car, "fmi2EnterInitializationMode") == OK
    assert _raw(car, "fmi2ExitInitializationMode") == OK
    assert _raw(car, "fmi2DoStep", 0.0, H, 1) == DISCARD
    log = " | ".join(car.messages)
    assert f"parameter {spec.name} = {value!r} is outside its allowed range" in log
    _good_run(car)


finite_or_not = st.floats() | st.sampled_from([0.0, 1e300, -1e300, 1e-300, 5e-324])
value_ref = st.integers(0, len(QUARTER_CAR) + 3) | st.just(2**32 - 1)
call = st.one_of(
    st.tuples(st.just("setReal"), st.lists(value_ref, min_size=1, max_size=4), finite_or_not),
    st.tuples(
        st.just("setInteger"),
        st.lists(value_ref, min_size=1, max_size=3),
        st.integers(-(2**31), 2**31 - 1),
    ),
    st.tuples(st.just("getReal"), st.lists(value_ref, min_size=0, max_size=5), st.none()),
    st.tuples(st.just("getInteger"), st.lists(value_ref, min_size=1, max_size=2), st.none()),
    st.tuples(st.just("doStep"), finite_or_not, finite_or_not),
    st.tuples(st.just("setup"), finite_or_not, st.none()),
    st.tuples(st.sampled_from(["enter", "exit", "terminate", "reset"]), st.none(), st.none()),
)


@examples(40)
@given(st.lists(call, min_size=1, max_size=25))
def test_random_call_sequences_never_kill_the_fmu(car, calls):
    """Any sequence of calls with any values: never fmi2Error/fmi2Fatal; fmi2Reset recovers."""
    assert _raw(car, "fmi2Reset") == OK
    for kind, a, b in calls:
        if kind == "setReal":
            st_ = _raw(car, "fmi2SetReal", _vrs(a), len(a), _reals([b] * len(a)))
        elif kind == "setInteger":
            st_ = _raw(
                car, "fmi2SetInteger", _vrs(a), len(a), (fmi2Integer * len(a))(*[b] * len(a))
            )
        elif kind == "getReal":
            st_ = _raw(car, "fmi2GetReal", _vrs(a), len(a), (fmi2Real * max(1, len(a)))())
        elif kind == "getInteger":
            st_ = _raw(car, "fmi2GetInteger", _vrs(a), len(a), (fmi2Integer * len(a))())
        elif kind == "doStep":
            st_ = _raw(car, "fmi2DoStep", a, b, 1)
        elif kind == "setup":
            st_ = _raw(car, "fmi2SetupExperiment", 0, 0.0, a, 0, 0.0)
        else:
            fn = {
                "enter": "fmi2EnterInitializationMode",
                "exit": "fmi2ExitInitializationMode",
                "terminate": "fmi2Terminate",
                "reset": "fmi2Reset",
            }[kind]
            st_ = _raw(car, fn)
        assert st_ in (OK, DISCARD), (kind, a, b, st_, car.messages[-3:])
    assert not any("Fatal" in m or "internal error" in m for m in car.messages), car.messages
    _good_run(car)

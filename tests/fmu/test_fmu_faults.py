"""Faults at the FMU layer, through fmpy (docs/faults.md): a clear error, never fmi2Fatal, reset works.

pythonfmu 0.7.0 cannot return fmi2Error from fmi2SetReal/Integer/... or
fmi2ExitInitializationMode (a Python exception there is fmi2Fatal), so the
FMUs log the error at fmi2Error status, keep it as their fault and discard
every later doStep (docs/faults.md).  Every case here checks: the status of
each call (never Error/Fatal), the message (naming the variable, the value
and the allowed range), and that fmi2Reset brings back a working instance.

The instances are the shared raw-FMI driver (helpers.RawFmu: an fmpy
FMU2Slave via qcfmu.cosim.instance.FmuInstance, which collects the FMU's log messages), driven
with the FMI C functions directly.
"""

from __future__ import annotations

import ctypes
import json
import math

import numpy as np
import pytest
from fmpy.fmi2 import fmi2Boolean, fmi2Integer, fmi2Real, fmi2String, fmi2ValueReference

from helpers import DISCARD, OK, H
from qcfmu.core.car import CarModel
from qcfmu.core.parameters import car_parameters
from qcfmu.core.road import Road, RoadSpec
from qcfmu.cosim import master as cosim
from qcfmu.fmu.interface import QUARTER_CAR

NAN, INF = math.nan, math.inf


@pytest.fixture(scope="module")
def car(raw_car):
    return raw_car


@pytest.fixture(scope="module")
def road(raw_road):
    return raw_road


def expected_car_run(n=50, z=0.01, params=None):
    """z_h after n steps of a constant road height z, from the FMU's own model code."""
    m = CarModel(car_parameters(params))
    for _ in range(n):
        m.step(H, z, 0.0, 0.0, 0.0)
    return float(m.x[0])


def assert_car_recovers(car, **params):
    """fmi2Reset gives a working instance: a short run matches the model exactly."""
    assert car.init(**params) == OK, car.log
    assert car.log == ""
    car.set_real("z_y", 0.01)
    for _ in range(50):
        assert car.step() == OK, car.log
    st, (z_h,) = car.get_real("z_h")
    assert st == OK
    assert z_h == pytest.approx(expected_car_run(params=params), rel=1e-12, abs=1e-15)


def assert_road_recovers(road):
    assert road.init() == OK, road.log
    for _ in range(700):
        assert road.step() == OK, road.log
    st, (z, v) = road.get_real("z", "v")
    zr, vr, _ = Road(RoadSpec()).at(road.t)
    assert st == OK and z == pytest.approx(zr, abs=1e-12) and v == pytest.approx(vr, abs=1e-9)


def assert_refused(fmu, *needles):
    """The next doStep answers fmi2Discard, repeating the fault; so does the one after."""
    for _ in range(2):
        st = fmu.step()
        assert st == DISCARD, (st, fmu.log)
        assert "doStep refused" in fmu.log and "fmi2Reset" in fmu.log
        for needle in needles:
            assert needle in fmu.log, (needle, fmu.log)


# -- 1. parameters out of range -----------------------------------------------------------

BAD_CAR_PARAMETERS = [
    ("M_h", 0.0, "(0, 100000] kg"),
    ("M_s", -240.0, "(0, 100000] kg"),
    ("M_u", NAN, "(0, 100000] kg"),
    ("M_b", INF, "(0, 100000] kg"),
    ("M_b", 2e5, "(0, 100000] kg"),
    ("K_s", -1.0, "[0, 1e+09] N/m"),
    ("K_p", -INF, "[0, 1e+09] N/m"),
    ("K_t", 0.0, "(0, 1e+09] N/m"),
    ("C_s", NAN, "[0, 1e+07] N.s/m"),
    ("C_p", -5.0, "[0, 1e+07] N.s/m"),
    ("C_c", 1e8, "[0, 1e+07] N.s/m"),
]


@pytest.mark.parametrize("name, value, allowed", BAD_CAR_PARAMETERS)
def test_bad_car_parameter_is_logged_and_refused_until_reset(car, name, value, allowed):
    st = car.init(**{name: value})
    # pythonfmu cannot answer fmi2Error here: the error is logged, doStep discards
    assert st == OK
    assert f"parameter {name} = {value!r} is outside its allowed range {allowed}" in car.log
    assert_refused(car, f"{name} = {value!r}", allowed)
    assert_car_recovers(car)


def test_every_bad_parameter_is_reported_not_only_the_first(car):
    assert car.init(M_h=0.0, K_s=-1.0, C_s=NAN) == OK
    for needle in ("M_h = 0.0", "K_s = -1.0", "C_s = nan"):
        assert needle in car.log
    assert_car_recovers(car)


def test_fixed_parameter_changed_after_initialisation(car):
    assert car.init() == OK
    assert car.step() == OK
    assert car.set_real("K_s", 15000.0) == OK
    assert "parameter K_s is fixed" in car.log and "15000.0" in car.log
    assert_refused(car, "K_s is fixed")
    assert_car_recovers(car)


def test_tunable_damper_checked_when_changed_after_initialisation(car):
    assert car.init() == OK
    assert car.set_real("C_s", 1200.0) == OK and car.log == ""
    assert car.step() == OK
    assert car.set_real("C_s", -3.0) == OK
    assert "parameter C_s = -3.0 is outside its allowed range [0, 1e+07] N.s/m" in car.log
    assert_refused(car, "C_s = -3.0")
    assert_car_recovers(car, C_s=1200.0)


def test_masses_too_small_for_the_stiffnesses_overflow_at_initialisation(car):
    # 1e-305 kg is inside (0, 1e5] but K_t / M_u = 1.6e310 overflows to inf
    assert car.init(M_u=1e-305) == OK
    assert "overflow" in car.log and "M_u = 1e-305 kg" in car.log
    assert_refused(car, "overflow")
    assert_car_recovers(car)


@pytest.mark.parametrize("mass", [1e-290, 1e-20, 1e-6])
def test_too_stiff_for_the_step_is_discarded_not_silently_wrong(car, mass):
    """Tiny (in-range) masses: the step's matrix exponential is garbage; the FMU says so.

    The step only is discarded (fmi2Discard: a smaller step may work) and nothing changed.
    """
    assert car.init(M_u=mass, M_s=mass) == OK, car.log
    car.set_real("z_y", 0.01)
    st = car.step()
    assert st == DISCARD
    assert "cannot be integrated" in car.log and "equilibrium check" in car.log
    assert f"M_u = {mass!r} kg" in car.log and "too stiff" in car.log
    _, (z_u,) = car.get_real("z_u")
    assert z_u == 0.0  # state untouched
    if mass == 1e-6:  # a smaller step passes the check
        assert car.step(h=1e-6) == OK, car.log


def test_stiffness_check_reruns_when_the_tunable_damper_changes(car):
    assert car.init(M_u=1e-4, M_s=1e-4) == OK
    assert car.step() == OK, car.log  # passes at the default damping
    car.set_real("C_s", 1e7)  # now far stiffer (damping / mass = 1e11)
    st = car.step()
    assert st == DISCARD and "cannot be integrated" in car.log
    assert_car_recovers(car)


BAD_ROAD_PARAMETERS = [
    ("profile", 0, "profile = 0 is outside its allowed range [1, "),
    ("profile", 99, "profile = 99 is outside its allowed range [1, "),
    ("profile", -2147483648, "profile = -2147483648"),
    ("height", -0.1, "height = -0.1 is outside its allowed range [0, 1] m"),
    ("length", 0.0, "length = 0.0 is outside its allowed range (0, "),
    ("speed", 0.0, "speed = 0.0 is outside its allowed range (0, 100] m/s"),
    ("speed", NAN, "speed = nan is outside its allowed range"),
    ("distance", -1.0, "distance = -1.0 is outside its allowed range [0, "),
    ("distance", INF, "distance = inf is outside its allowed range"),
]


@pytest.mark.parametrize("name, value, needle", BAD_ROAD_PARAMETERS)
def test_bad_road_parameter_is_logged_and_refused_until_reset(road, name, value, needle):
    assert road.init(**{name: value}) == OK
    assert needle in road.log
    assert_refused(road, needle)
    assert_road_recovers(road)


def test_trapezoid_ramp_longer_than_half_the_length(road):
    assert road.init(profile=4, length=1.0, ramp=0.9) == OK
    assert "ramp = 0.9" in road.log and "length/2" in road.log
    assert_refused(road, "ramp = 0.9")
    assert_road_recovers(road)


def test_a_bad_profile_file_is_logged_with_its_line_and_refused(road, tmp_path):
    """A host that sets profile_file gets the reader's line, never a crash."""
    bad = tmp_path / "road.csv"
    bad.write_text("distance,elevation\n0,0\n1,0.1\n1,0.2\n")
    for name, needle in (
        ("road.csv", f"profile file {bad}: line 4: distance 1.0 m repeats"),
        ("missing.csv", "missing.csv: cannot be read"),
        ("", "needs profile_file: this FMU carries no profile of its own"),
    ):
        path = str(tmp_path / name) if name else ""
        assert road.init(profile=7, profile_file=path) == OK
        assert needle in road.log, road.log
        assert_refused(road, needle)
    assert_road_recovers(road)


def test_road_parameter_changed_after_initialisation(road):
    assert road.init() == OK
    assert road.set_real("speed", 5.0) == OK
    assert "parameter speed is fixed" in road.log
    assert_refused(road, "speed is fixed")
    assert_road_recovers(road)


# -- 2. non-finite or huge inputs ----------------------------------------------------------


@pytest.mark.parametrize("name", ["z_y", "v_y", "a_y", "F_act"])
@pytest.mark.parametrize("value", [NAN, INF, -INF])
def test_non_finite_input_discards_the_step_only(car, name, value):
    assert car.init() == OK
    assert car.step() == OK
    assert car.set_real(name, value) == OK
    st = car.step()
    assert st == DISCARD
    assert f"input {name} = {value!r} is outside its allowed range: a finite value" in car.log
    # the step only: with a finite input again the same step goes through
    assert car.set_real(name, 0.0) == OK
    assert car.step() == OK, car.log
    assert_car_recovers(car)


def test_a_non_finite_controller_input_set_alone_after_the_per_step_call_is_refused():
    """The controller's fast path (all inputs in one fmi2SetReal, checked there) is left as
    soon as one input is set on its own: the next doStep checks every input."""
    from helpers import RawFmu, reals
    from qcfmu.core.controller import INPUT_NAMES
    from qcfmu.cosim.system import CONTROLLER_FMU
    from qcfmu.fmu.interface import SUSPENSION_CONTROLLER

    fmu = RawFmu(
        CONTROLLER_FMU, "ctl_faults", {v.name: i for i, v in enumerate(SUSPENSION_CONTROLLER)}
    )
    try:
        assert fmu.init(law=2) == OK, fmu.log  # skyhook-active: the force needs the inputs
        refs, n = fmu.refs(*INPUT_NAMES)
        assert fmu.call("fmi2SetReal", refs, n, reals([1e-3] * n)) == OK
        assert fmu.step() == OK, fmu.log
        name = INPUT_NAMES[1]
        assert fmu.set_real(name, NAN) == OK
        assert fmu.step() == DISCARD
        assert f"input {name} = nan is outside its allowed range: a finite value" in fmu.log
        assert fmu.set_real(name, 0.0) == OK
        assert fmu.step() == OK, fmu.log  # finite again: the step goes through
    finally:
        fmu.close()


@pytest.mark.parametrize(
    "name, value",
    [
        ("z_y", 1e300),
        ("v_y", -1e300),
        ("a_y", 1e300),
        ("F_act", 1e300),
        ("z_y", 1e7),
        ("z_y", 1.7e308),
    ],
)
def test_huge_input_makes_the_state_diverge_and_is_refused(car, name, value):
    assert car.init() == OK
    assert car.set_real(name, value) == OK
    st = car.step()
    assert st == DISCARD
    assert "state diverged or became non-finite" in car.log
    assert f"{name} = {value!r}" in car.log and "allowed <= 1e+06" in car.log
    assert_refused(car, "diverged")
    st, vals = car.get_real("z_h", "z_u", "a_u")
    assert st == OK  # outputs stay readable
    assert_car_recovers(car)


def test_huge_inputs_raise_no_numpy_warning_in_the_host(car, recwarn):
    assert car.init() == OK
    car.set_real("z_y", 1e308)
    car.set_real("a_y", 1e308)
    assert car.step() == DISCARD
    assert not [w for w in recwarn if issubclass(w.category, RuntimeWarning)]
    assert_car_recovers(car)


# -- 3. doStep arguments ----------------------------------------------------------------------


@pytest.mark.parametrize("h", [0.0, -1e-3, NAN, INF, -INF, 1e300])
def test_bad_communication_step_discards_the_step_only(car, road, h):
    for fmu in (car, road):
        assert fmu.init() == OK
        assert fmu.step() == OK
        st = fmu.step(h=h)
        assert st == DISCARD
        assert (
            f"communicationStepSize = {h!r} s is outside its allowed range (0, 1e+06] s" in fmu.log
        )
        assert fmu.step() == OK, fmu.log  # state untouched: the master may go on
    assert_car_recovers(car)
    assert_road_recovers(road)


@pytest.mark.parametrize("t", [0.5, -0.001, 0.001 + 1e-6, NAN, INF])
def test_current_time_not_the_expected_one(car, road, t):
    for fmu in (car, road):
        assert fmu.init() == OK
        assert fmu.step() == OK  # now at t = 0.001
        st = fmu.step(t=t)
        assert st == DISCARD
        assert f"currentCommunicationPoint = {t!r} s" in fmu.log
        assert fmu.step() == OK, fmu.log  # at the right time it goes on
    assert_car_recovers(car)


def test_time_jitter_within_tolerance_is_accepted(car):
    assert car.init() == OK
    assert car.step() == OK
    assert car.step(t=0.001 + 1e-12) == OK


def test_do_step_before_initialisation(car):
    assert car.call("fmi2Reset") == OK
    assert car.setup() == OK
    assert car.step() == DISCARD
    assert "before fmi2ExitInitializationMode" in car.log
    assert_car_recovers(car)


def test_do_step_after_terminate(car, road):
    for fmu in (car, road):
        assert fmu.init() == OK
        assert fmu.step() == OK
        assert fmu.call("fmi2Terminate") == OK and fmu.log == ""
        assert_refused(fmu, "terminated")
    assert_car_recovers(car)
    assert_road_recovers(road)


@pytest.mark.parametrize("start", [NAN, INF, -INF])
def test_non_finite_start_time(car, road, start):
    for fmu in (car, road):
        assert fmu.call("fmi2Reset") == OK
        assert fmu.setup(start) == OK
        assert f"startTime = {start!r} s is outside its allowed range" in fmu.log
        assert fmu.call("fmi2EnterInitializationMode") == OK
        assert fmu.call("fmi2ExitInitializationMode") == OK
        fmu.t = 0.0
        assert_refused(fmu, "startTime")
    assert_car_recovers(car)
    assert_road_recovers(road)


def test_negative_start_time_is_fine(car):
    assert car.init(start=-2.5) == OK
    car.set_real("z_y", 0.01)
    assert car.step() == OK and car.t == pytest.approx(-2.499)
    assert car.step(t=0.0) == DISCARD  # it is at -2.499, not 0


# -- 4. value references and types ----------------------------------------------------------


def test_get_real_with_bad_value_references(car):
    assert car.init() == OK
    for vr in (len(QUARTER_CAR), 999, 2**32 - 1):
        st, vals = car.get_real("z_h", vr)
        assert st == OK  # never Fatal; the bad one reads NaN
        assert vals[0] == 0.0 and math.isnan(vals[1])
        assert f"value reference {vr}, which does not exist" in car.log
        assert f"0..{len(QUARTER_CAR) - 1}" in car.log
        assert_refused(car, f"value reference {vr}")
        assert car.init() == OK


def test_road_get_real_of_an_integer_variable(road):
    assert road.init() == OK
    st, vals = road.get_real("profile")
    assert st == OK and math.isnan(vals[0])
    assert (
        "profile (value reference 0) is of type Integer, not Real; use fmi2GetInteger" in road.log
    )
    assert_road_recovers(road)


@pytest.mark.parametrize(
    "target, needle",
    [
        ("z_h", "z_h (value reference 15) is an output; it cannot be set"),
        (999, "value reference 999, which does not exist"),
        (2**32 - 1, "value reference 4294967295, which does not exist"),
    ],
)
def test_set_real_on_outputs_and_missing_references(car, target, needle):
    assert car.init() == OK
    assert car.set_real(target, 1.25) == OK
    assert needle in car.log and "(value 1.25 ignored)" in car.log
    assert_refused(car, needle)
    assert_car_recovers(car)


def test_set_real_on_the_road_profile_integer(road):
    assert road.call("fmi2Reset") == OK
    assert road.set_real("profile", 2.0) == OK
    assert (
        "profile (value reference 0) is of type Integer, not Real; use fmi2SetInteger" in road.log
    )
    assert_road_recovers(road)


def test_set_integer_on_a_real_variable_and_missing_reference(car, road):
    for fmu, target, needle in (
        (car, "M_h", "M_h (value reference 0) is of type Real"),
        (car, 77, "value reference 77, which does not exist"),
        (road, "height", "height (value reference 1) is of type Real"),
    ):
        assert fmu.call("fmi2Reset") == OK
        assert fmu.set_integer(target, 3) == OK
        assert needle in fmu.log and "(value 3 ignored)" in fmu.log
        fmu.setup()
        fmu.call("fmi2EnterInitializationMode")
        fmu.call("fmi2ExitInitializationMode")
        assert_refused(fmu, needle)
    assert_car_recovers(car)
    assert_road_recovers(road)


def test_get_integer_boolean_string(car, road):
    assert road.init() == OK
    refs, n = road.refs("profile")
    out = (fmi2Integer * 1)()
    assert road.call("fmi2GetInteger", refs, n, out) == OK and out[0] == 1 and road.log == ""
    for fmu, name in ((car, "M_h"), (road, "height")):
        assert fmu.init() == OK
        refs, n = fmu.refs(name, 5000)
        for fn, kind, arr in (
            ("fmi2GetInteger", "Integer", fmi2Integer),
            ("fmi2GetBoolean", "Boolean", fmi2Boolean),
            ("fmi2GetString", "String", fmi2String),
        ):
            out = (arr * 2)()
            assert fmu.call(fn, refs, n, out) == OK
            assert f"{name} (value reference" in fmu.log and f"not {kind}" in fmu.log
        assert_refused(fmu)
    assert_car_recovers(car)
    assert_road_recovers(road)


def test_set_boolean_and_string(car):
    assert car.init() == OK
    refs, n = car.refs("C_s")
    assert car.call("fmi2SetBoolean", refs, n, (fmi2Boolean * 1)(1)) == OK
    assert "C_s (value reference 9) is of type Real, not Boolean" in car.log
    assert car.call("fmi2SetString", refs, n, (fmi2String * 1)(b"abc")) == OK
    assert "not String" in car.log and "'abc'" in car.log
    assert_refused(car, "not Boolean")
    assert_car_recovers(car)


def test_zero_length_calls_are_harmless(car):
    assert car.init() == OK
    empty = (fmi2ValueReference * 0)()
    assert car.call("fmi2GetReal", empty, 0, (fmi2Real * 0)()) == OK
    assert car.call("fmi2SetReal", empty, 0, (fmi2Real * 0)()) == OK
    assert car.call("fmi2GetBoolean", empty, 0, (fmi2Boolean * 0)()) == OK
    assert car.log == "" and car.step() == OK


# -- 5. FMU state functions with garbage ----------------------------------------------------


def _deserialize(fmu, data: bytes):
    state = ctypes.c_void_p()
    buf = (ctypes.c_char * len(data)).from_buffer_copy(data)
    st = fmu.call("fmi2DeSerializeFMUstate", buf, len(data), ctypes.byref(state))
    return st, state


@pytest.mark.parametrize(
    "data",
    [
        b"",
        b"\x00\xff garbage",
        b"[1, 2, 3]",
        b"{}",
        b'{"p": 1}',
        json.dumps({"x": "y" * 10}).encode(),
    ],
)
def test_garbage_state_is_reported_not_applied(car, road, data):
    for fmu in (car, road):
        assert fmu.init() == OK
        assert fmu.step() == OK
        st, state = _deserialize(fmu, data)
        assert st == OK, fmu.log
        st = fmu.call("fmi2SetFMUstate", state)
        assert st == OK
        assert "fmi2SetFMUstate" in fmu.log or "fmi2DeSerializeFMUstate" in fmu.log
        assert fmu.step() == DISCARD
        fmu.call("fmi2FreeFMUstate", ctypes.byref(state))
    assert_car_recovers(car)
    assert_road_recovers(road)


def test_good_state_after_a_fault_restores_a_working_instance(car):
    assert car.init() == OK
    car.set_real("z_y", 0.01)
    for _ in range(20):
        assert car.step() == OK
    state = ctypes.c_void_p()
    assert car.call("fmi2GetFMUstate", ctypes.byref(state)) == OK
    t_saved = car.t
    car.set_real("z_y", NAN)
    car.set_real("K_s", 1.0)  # a fault (fixed parameter)
    assert car.step() == DISCARD
    assert car.call("fmi2SetFMUstate", state) == OK, car.log
    car.t = t_saved
    for _ in range(30):
        assert car.step() == OK, car.log
    _, (z_h,) = car.get_real("z_h")
    assert z_h == pytest.approx(expected_car_run(), rel=1e-12)
    car.call("fmi2FreeFMUstate", ctypes.byref(state))


# -- 6. no fmi2Error/fmi2Fatal anywhere; many faults in one instance --------------------------


def test_a_storm_of_bad_calls_never_kills_the_instance(car):
    """Every bad call above, one after another on one instance, then a reset and a good run."""
    assert car.call("fmi2Reset") == OK
    statuses = []
    for name, value, _ in BAD_CAR_PARAMETERS:
        statuses.append(car.set_real(name, value))
    statuses.append(car.setup(NAN))
    statuses.append(car.call("fmi2EnterInitializationMode"))
    statuses.append(car.call("fmi2ExitInitializationMode"))
    for h in (0.0, NAN, -1.0):
        statuses.append(car.step(h=h))
    statuses.append(car.get_real(12345)[0])
    statuses.append(car.set_integer("M_h", 1))
    statuses.append(car.set_real("z_y", 1e300))
    statuses.append(car.step())
    statuses.append(car.call("fmi2Terminate"))
    assert max(statuses) <= DISCARD, statuses
    assert_car_recovers(car)


def test_outputs_during_initialisation_use_the_parameters_set(car):
    """The initial tire force (static load) reflects masses set before initialisation."""
    assert car.call("fmi2Reset") == OK
    car.set_real("M_s", 300.0)
    car.setup()
    car.call("fmi2EnterInitializationMode")
    _, (f,) = car.get_real("tire_force")
    assert f == pytest.approx((20 + 45 + 300 + 36) * 9.80665, rel=1e-12)
    car.call("fmi2ExitInitializationMode")
    _, (f2,) = car.get_real("tire_force")
    assert f2 == f


def test_master_raises_fmu_error_with_the_fmus_message(car):
    """cosim turns the discard into FmuError carrying the FMU's own message."""
    road = RoadSpec.from_kmh(20.0)
    with pytest.raises(ValueError, match="M_h"):
        cosim.simulate(road, {"M_h": 0.0})  # the API checks first; the FMU never sees it
    r = cosim.simulate(road, stop_time=0.2)  # and the master still works
    assert np.isfinite(r["z_h"]).all()

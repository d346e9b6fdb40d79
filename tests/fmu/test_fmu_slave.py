"""The slave base class (qcfmu.fmu.slave): the lifecycle state checked at every FMI call.

Through the built FMUs with the raw FMI C functions (the shared driver, helpers.RawFmu).
"""

from __future__ import annotations

import ctypes
import json

import pytest
from test_fmu_faults import assert_car_recovers, assert_refused

from helpers import DISCARD, OK
from qcfmu.fmu.slave import ALLOWED, State


@pytest.fixture(scope="module")
def car(raw_car):
    return raw_car


@pytest.fixture(scope="module")
def road(raw_road):
    return raw_road


def _state(fmu):
    """The instance's FMU state as the dict the slave stores."""
    state = ctypes.c_void_p()
    assert fmu.call("fmi2GetFMUstate", ctypes.byref(state)) == OK
    size = ctypes.c_size_t()
    assert fmu.call("fmi2SerializedFMUstateSize", state, ctypes.byref(size)) == OK
    buf = (ctypes.c_char * size.value)()
    assert fmu.call("fmi2SerializeFMUstate", state, buf, size) == OK
    fmu.call("fmi2FreeFMUstate", ctypes.byref(state))
    return json.loads(bytes(buf))


def test_every_call_has_a_state_mask():
    assert set(ALLOWED) >= {
        "fmi2SetupExperiment",
        "fmi2EnterInitializationMode",
        "fmi2ExitInitializationMode",
        "fmi2DoStep",
        "fmi2Terminate",
        "fmi2SetReal",
        "fmi2GetReal",
    }
    assert ALLOWED["fmi2DoStep"] == State.STEP_COMPLETE
    assert State.ERROR not in ALLOWED["fmi2SetReal"]
    assert all(s in ALLOWED["fmi2GetReal"] for s in State)


def test_the_state_follows_the_call_sequence(car, road):
    for fmu in (car, road):
        assert fmu.call("fmi2Reset") == OK
        assert _state(fmu)["state"] == "INSTANTIATED"
        assert fmu.setup() == OK
        assert fmu.call("fmi2EnterInitializationMode") == OK
        assert _state(fmu)["state"] == "INITIALIZATION_MODE"
        assert fmu.call("fmi2ExitInitializationMode") == OK and fmu.log == ""
        assert _state(fmu)["state"] == "STEP_COMPLETE"
        assert fmu.step() == OK
        assert fmu.call("fmi2Terminate") == OK and fmu.log == ""
        assert _state(fmu)["state"] == "TERMINATED"


@pytest.mark.parametrize(
    "call, args, state",
    [
        ("fmi2SetupExperiment", (0, 0.0, 0.0, 0, 0.0), "STEP_COMPLETE"),
        ("fmi2EnterInitializationMode", (), "STEP_COMPLETE"),
        ("fmi2ExitInitializationMode", (), "STEP_COMPLETE"),
    ],
)
def test_a_call_in_the_wrong_state_is_refused_and_the_instance_enters_error(
    car, road, call, args, state
):
    for fmu in (car, road):
        assert fmu.init() == OK
        assert fmu.step() == OK
        assert fmu.call(call, *args) == OK  # pythonfmu cannot answer fmi2Error here
        assert f"{call}: illegal call sequence: not allowed in state {state}" in fmu.log
        assert _state(fmu)["state"] == "ERROR"
        assert_refused(fmu, "illegal call sequence", call)
    assert_car_recovers(car)


def test_exit_initialisation_without_entering_it_is_refused(car):
    assert car.call("fmi2Reset") == OK
    assert car.setup() == OK
    assert car.call("fmi2ExitInitializationMode") == OK
    assert "not allowed in state INSTANTIATED (allowed in INITIALIZATION_MODE)" in car.log
    assert_refused(car, "fmi2ExitInitializationMode")
    assert_car_recovers(car)


def test_sets_after_terminate_are_refused(car):
    assert car.init() == OK
    assert car.step() == OK
    assert car.call("fmi2Terminate") == OK
    assert car.set_real("z_y", 0.01) == OK
    assert "fmi2SetReal refused: the instance is terminated" in car.log
    assert _state(car)["state"] == "ERROR"
    assert_car_recovers(car)


def test_in_error_sets_are_checked_but_not_applied(car):
    assert car.init() == OK
    assert car.set_real("K_s", 1.0) == OK  # a fault: K_s is fixed now
    assert car.set_real("z_y", 0.02) == OK
    assert "fmi2SetReal refused: z_y (value reference" in car.log and "0.02 ignored" in car.log
    _, (z_y,) = car.get_real("z_y")
    assert z_y == 0.0
    assert car.step() == DISCARD
    assert_car_recovers(car)


def test_a_terminated_state_restores_as_terminated(car):
    assert car.init() == OK
    assert car.step() == OK
    assert car.call("fmi2Terminate") == OK
    state = ctypes.c_void_p()
    assert car.call("fmi2GetFMUstate", ctypes.byref(state)) == OK
    assert car.call("fmi2Reset") == OK
    assert car.call("fmi2SetFMUstate", state) == OK and car.log == ""
    assert _state(car)["state"] == "TERMINATED"
    assert_refused(car, "terminated")
    car.call("fmi2FreeFMUstate", ctypes.byref(state))
    assert_car_recovers(car)


def test_a_repeated_get_of_consecutive_outputs_gives_the_values_of_now(car):
    """A get of the same consecutive value references as the last one is one slice of the
    value table: after a step it gives the new values, and other lists (reversed, shorter,
    repeated, with a gap, then the run again) give theirs, name by name."""
    names = ("z_h", "z_b", "z_s", "z_u", "v_h", "v_b", "v_s", "v_u")
    assert car.init() == OK and car.set_real("z_y", 0.01) == OK
    st, first = car.get_real(*names)
    assert st == OK and car.get_real(*names) == (OK, first)
    assert car.step() == OK
    st, now = car.get_real(*names)
    assert st == OK and now != first  # the wheel moved
    value = dict(zip(names, now))
    for order in (names[::-1], names[:3], ("z_u", "z_u"), ("z_h", "z_s"), names):
        assert car.get_real(*order) == (OK, [value[n] for n in order]), order
    assert car.step() == OK
    st, later = car.get_real(*names)
    assert st == OK and later != now
    assert [car.get_real(n)[1][0] for n in names] == later

"""FMU state, serialisation, fmi2Reset and independent instances, through fmpy's FMU2Slave.

Both FMUs declare canGetAndSetFMUstate and canSerializeFMUstate; their slaves
override _get_fmu_state / _set_fmu_state to carry the whole internal state
(parameters, inputs, the car's 8 states, the road hold used by the
feedthrough outputs, time, initialised flag, fault).  "Identical" below means
bitwise: np.array_equal on the doubles.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave

from qcfmu.core.parameters import CAR_PARAMETERS
from qcfmu.core.road import RoadSpec, breakpoints
from qcfmu.cosim.system import CAR_FMU, ROAD_FMU

H = 1e-3
CAR_OUT = (
    "z_h",
    "z_b",
    "z_s",
    "z_u",
    "v_h",
    "v_b",
    "v_s",
    "v_u",
    "a_h",
    "a_b",
    "a_s",
    "a_u",
    "tire_deflection",
    "tire_force",
    "suspension_travel",
)


class Fmu:
    """One FMU file extracted once; ``new()`` instantiates another FMU2Slave."""

    def __init__(self, path):
        self.md = read_model_description(str(path))
        self.dir = extract(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.start = {v.name: v.start for v in self.md.modelVariables}
        self.count = 0
        self.live = []

    def new(self):
        self.count += 1
        s = FMU2Slave(
            guid=self.md.guid,
            unzipDirectory=self.dir,
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName=f"{self.md.coSimulation.modelIdentifier}_{self.count}",
        )
        s.instantiate()
        self.live.append(s)
        return s


@pytest.fixture(scope="module")
def car():
    f = Fmu(CAR_FMU)
    yield f
    for s in f.live:
        s.fmi2FreeInstance(s.component)  # fmpy's freeInstance would also dlclose


@pytest.fixture(scope="module", params=["RoadProfile", "MyRoad"])
def road(request):
    """The shipped road FMU, and one of a measured profile (qcfmu road-fmu): its defaults
    drive the car over that profile."""
    f = Fmu(
        ROAD_FMU if request.param == "RoadProfile" else request.getfixturevalue("measured_road_fmu")
    )
    f.measured = None if request.param == "RoadProfile" else request.getfixturevalue("measured_csv")
    yield f
    for s in f.live:
        s.fmi2FreeInstance(s.component)


def initialise(s, values=None, vr=None):
    for name, value in (values or {}).items():
        (s.setInteger if isinstance(value, int) else s.setReal)([vr[name]], [value])
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()


class Pair:
    """A road instance driving a car instance with fmpy's high-level calls."""

    def __init__(self, car, road, c=None, r=None):
        self.car, self.road = car, road
        self.c = c or car.new()
        self.r = r or road.new()
        self.t = 0.0
        self.k = 0
        self.rv = [road.vr[n] for n in ("z", "v", "a")]
        self.cin = [car.vr[n] for n in ("z_y", "v_y", "a_y")]
        self.cout = [car.vr[n] for n in CAR_OUT]

    def feed(self):
        self.c.setReal(self.cin, self.r.getReal(self.rv))

    def run(self, n):
        """n steps of H; returns (n, 15) car outputs after each step (inputs fed first)."""
        rows = []
        for _ in range(n):
            self.feed()
            t = self.k * H
            self.c.doStep(t, H)  # fmpy raises on fmi2Discard or worse
            self.r.doStep(t, H)
            self.k += 1
            self.feed()
            rows.append(self.c.getReal(self.cout))
        return np.array(rows)

    def get_state(self):
        return self.c.getFMUstate(), self.r.getFMUstate(), self.k

    def set_state(self, state):
        sc, sr, k = state
        self.c.setFMUstate(sc)
        self.r.setFMUstate(sr)
        self.k = k


def fresh_pair(car, road, params=None):
    p = Pair(car, road)
    initialise(p.c, params, car.vr)
    initialise(p.r)
    return p


def test_save_continue_restore_continue_is_bitwise_identical(car, road):
    p = fresh_pair(car, road)
    p.run(355)  # just before the bump (t0 = 0.36 s)
    state = p.get_state()
    first = p.run(400)  # over the bump
    assert np.abs(first[:, 0]).max() > 1e-3  # something happened
    p.set_state(state)
    again = p.run(400)
    assert np.array_equal(first, again)
    # and a state taken later still restores after an earlier one was applied
    state2 = p.get_state()
    tail = p.run(50)
    p.set_state(state2)
    assert np.array_equal(tail, p.run(50))
    for s, st in ((p.c, state[0]), (p.r, state[1]), (p.c, state2[0]), (p.r, state2[1])):
        s.freeFMUstate(st)


def test_a_restored_car_recomputes_the_seat_force_its_step_gave_bit_for_bit(car, road):
    """The linear car's doStep writes the seat force with LinearLinks' formula spelled out;
    after fmi2SetFMUstate the outputs are recomputed through LinearLinks itself: the same bits
    (and the same states)."""
    p = fresh_pair(car, road)
    p.run(400)  # on the bump: the seat force moves
    names = ("seat_force", "seat_in_contact", "stop_force", "z_h", "z_b", "z_s", "v_h", "v_b")
    refs = [car.vr[n] for n in names]
    stepped = p.c.getReal(refs)
    state = p.c.getFMUstate()
    p.c.setFMUstate(state)
    p.c.freeFMUstate(state)
    assert p.c.getReal(refs) == stepped
    assert stepped[0] != 0.0 and stepped[2] == 0.0


def test_link_regimes_are_part_of_the_state(car, road):
    """With every link switching, a state taken while the wheel flies restores the regimes:
    the continuation over touchdown, seat release and re-contact is bitwise identical."""
    links = {"tire_contact": 2, "seat_contact": 2, "damper": 2, "bump_stops": 1}
    p = Pair(car, road)
    p.cout += [car.vr[n] for n in ("contact", "seat_force", "seat_in_contact", "stop_force")]
    initialise(p.c, links, car.vr)
    p.r.setInteger([road.vr["profile"]], [1])  # the bump (the measured road FMU's too)
    initialise(p.r, {"speed": 20.0 / 3.6, "distance": 0.0}, road.vr)
    p.run(160)  # t = 0.16 s: the wheel is in the air (lift-off 0.137 s, touchdown 0.180 s)
    sc, sr, k = p.get_state()
    blob = p.c.serializeFMUstate(sc)
    saved = json.loads(blob)
    assert saved["linked"] is True and saved["regimes"][0] == 1  # the tire's flight regime
    first = p.run(100)
    assert first[0, -4] == 0.0 and first[-1, -4] == 1.0  # in the air, then landed
    assert first[:, -2].min() == 0.0 and first[:, -3].min() == 0.0  # the seat lets go
    p.set_state((sc, sr, k))
    assert np.array_equal(p.run(100), first)
    q = Pair(car, road)  # a fresh instance from the serialised state
    q.cout = p.cout
    q.c.setFMUstate(q.c.deSerializeFMUstate(blob))
    q.r.setFMUstate(q.r.deSerializeFMUstate(p.r.serializeFMUstate(sr)))
    q.k = k
    assert np.array_equal(q.run(100), first)
    bad = dict(saved, regimes=[0, 7, 0, 0])  # not a regime of this car's cushion
    q.c.setFMUstate(q.c.deSerializeFMUstate(json.dumps(bad).encode()))
    with pytest.raises(FMICallException):
        q.c.doStep(q.k * H, H)
    p.c.freeFMUstate(sc)
    p.r.freeFMUstate(sr)


def test_serialized_state_continues_identically_in_a_fresh_instance(car, road):
    p = fresh_pair(car, road, {"K_s": 15000.0, "C_s": 1200.0})
    p.run(420)  # inside the bump: road hold and car state non-zero
    sc, sr, k = p.get_state()
    blob_c, blob_r = p.c.serializeFMUstate(sc), p.r.serializeFMUstate(sr)
    reference = p.run(300)

    q = Pair(car, road)  # never initialised: the state carries it all
    q.c.setFMUstate(q.c.deSerializeFMUstate(blob_c))
    q.r.setFMUstate(q.r.deSerializeFMUstate(blob_r))
    q.k = k
    assert q.c.getReal([car.vr["K_s"], car.vr["C_s"]]) == [15000.0, 1200.0]
    assert np.array_equal(q.run(300), reference)

    state = json.loads(blob_c)  # what pythonfmu stores: our dict, as JSON
    assert set(state) >= {"p", "u", "x", "time", "zy_eff", "F_eff", "initialized", "fault"}
    assert state["time"] == k * H and state["initialized"] is True and state["fault"] is None
    assert len(state["x"]) == 8


def test_state_round_trips_nan_none_and_a_fault(car):
    s = car.new()
    s.setReal([car.vr["M_h"]], [math.nan])  # accepted now, refused at initialisation
    blob = s.serializeFMUstate(s.getFMUstate())
    assert b"NaN" in blob and json.loads(blob)["fault"] is None
    t = car.new()
    t.setFMUstate(t.deSerializeFMUstate(blob))
    assert math.isnan(t.getReal([car.vr["M_h"]])[0])
    for inst in (s, t):  # both fail the same way at initialisation
        inst.setupExperiment(startTime=0.0)
        inst.enterInitializationMode()
        inst.exitInitializationMode()
    faulty = s.serializeFMUstate(s.getFMUstate())
    message = json.loads(faulty)["fault"]
    assert "M_h" in message and "nan" in message.lower()
    u = car.new()
    u.setFMUstate(u.deSerializeFMUstate(faulty))
    assert json.loads(u.serializeFMUstate(u.getFMUstate()))["fault"] == message
    with pytest.raises(FMICallException):
        u.doStep(0.0, H)  # the fault travels with the state: fmi2Discard


def test_reset_returns_to_the_initial_state_and_runs_again_identically(car, road):
    p = fresh_pair(car, road, {"K_s": 12000.0, "C_c": 900.0, "M_s": 250.0})
    p.run(500)
    p.c.reset()
    p.r.reset()
    names = [q.name for q in CAR_PARAMETERS]
    assert p.c.getReal([car.vr[n] for n in names]) == [q.default for q in CAR_PARAMETERS]
    assert p.c.getReal([car.vr[n] for n in ("z_y", "v_y", "a_y", "F_act")]) == [0.0] * 4
    assert p.c.getReal(p.cout[:12]) == [0.0] * 12  # state 0
    assert json.loads(p.c.serializeFMUstate(p.c.getFMUstate()))["time"] == 0.0
    with pytest.raises(FMICallException):
        p.c.doStep(0.5, H)  # not initialised again yet: refused
    initialise(p.c, {"K_s": 12000.0}, car.vr)
    initialise(p.r)
    p.k = 0
    again = p.run(500)
    solo = fresh_pair(car, road, {"K_s": 12000.0}).run(500)
    assert np.array_equal(again, solo)


def test_instances_with_different_parameters_stay_independent(car, road):
    params = [{"K_s": 20000.0}, {"K_s": 10000.0, "C_s": 800.0}, {"M_h": 25.0}]
    pairs = [fresh_pair(car, road, p) for p in params]
    runs = [[] for _ in pairs]
    for _ in range(6):  # interleaved, 100 steps at a time
        for i, p in enumerate(pairs):
            runs[i].append(p.run(100))
    runs = [np.vstack(r) for r in runs]
    for p, r in zip(params, runs):
        assert np.array_equal(r, fresh_pair(car, road, p).run(600))
    assert not np.array_equal(runs[0], runs[1]) and not np.array_equal(runs[0], runs[2])


def test_road_state_restores_time_and_parameters(road):
    r = road.new()
    r.setReal([road.vr["length"], road.vr["speed"]], [2.0, 5.0])
    initialise(r)
    vz = [road.vr[n] for n in ("z", "v", "a", "next_break")]
    for k in range(450):
        r.doStep(k * H, H)
    state = r.getFMUstate()
    later = []
    for k in range(450, 700):
        r.doStep(k * H, H)
        later.append(r.getReal(vz))
    r.setFMUstate(state)
    again = []
    for k in range(450, 700):
        r.doStep(k * H, H)
        again.append(r.getReal(vz))
    if road.measured is None:  # the bump of length 2 m at 5 m/s ends at 0.2 + 0.4 s
        expected = 0.2 + 0.4
    else:  # the measured profile's next sample
        spec = RoadSpec(profile="profile", profile_file=str(road.measured), speed=5.0)
        expected = float(breakpoints(spec)[np.searchsorted(breakpoints(spec), 0.45 + 1e-9)])
    assert later == again and later[0][3] == pytest.approx(expected)


def test_state_before_initialisation_with_a_bad_parameter_restores_as_it_was(car):
    """M_h = 0 is accepted before initialisation and refused at it: in a copy as in the original."""
    s = car.new()
    s.setReal([car.vr["M_h"], car.vr["K_s"]], [0.0, 18000.0])
    outs = [car.vr[n] for n in CAR_OUT]
    before = s.getReal(outs)
    blob = s.serializeFMUstate(s.getFMUstate())
    t = car.new()
    t.setFMUstate(t.deSerializeFMUstate(blob))
    assert t.getReal(outs) == before
    messages = []
    for inst in (s, t):
        inst.setupExperiment(startTime=0.0)
        inst.enterInitializationMode()
        inst.exitInitializationMode()
        messages.append(json.loads(inst.serializeFMUstate(inst.getFMUstate()))["fault"])
    assert messages[0] == messages[1] and "M_h" in messages[0]
    assert "internal error" not in messages[0]

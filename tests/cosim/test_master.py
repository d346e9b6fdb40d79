"""The fmpy master: the two FMUs against the exact reference, any system's order,
algebraic loops, progress and Ctrl-C."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from helpers import interruptible, max_error
from qcfmu import reference
from qcfmu.comfort import max_sample_interval
from qcfmu.core.parameters import car_parameters, controller_parameters
from qcfmu.core.road import RoadSpec
from qcfmu.cosim import master as cosim
from qcfmu.cosim import scratch
from qcfmu.cosim import system as S
from qcfmu.cosim.instance import FmuInstance
from qcfmu.results import COLUMNS

#: The displacements and the two relative ones the co-simulation is checked on [m].
CHECKED = ("z_h", "z_b", "z_s", "z_u", "tire_deflection", "suspension_travel")


def _max_err(sim, ref):
    return max_error(sim, ref, CHECKED)


@pytest.mark.parametrize(
    "road, params",
    [
        (RoadSpec.from_kmh(23.7, length=2.9, height=0.07, distance=0.61), {"K_s": 14000.0}),
        (RoadSpec.from_kmh(31.0, profile="pothole", length=0.8, distance=2.0), {"C_s": 900.0}),
        (
            RoadSpec.from_kmh(12.3, profile="trapezoid", length=1.6, ramp=0.5, distance=0.333),
            {"M_s": 300.0, "K_t": 180000.0},
        ),
        (RoadSpec.from_kmh(7.0, profile="step", height=0.05, distance=0.1), {"C_p": 1000.0}),
    ],
)
def test_cosim_agrees_with_reference(road, params):
    sim = cosim.simulate(road, params)
    ref = reference.solve(road, sim.time, params)
    assert _max_err(sim, ref) <= 1e-6
    assert (
        np.array_equal(sim["z_y"], ref["z_y"])
        or float(np.abs(sim["z_y"] - ref["z_y"]).max()) < 1e-12
    )
    # feedthrough outputs see the road at the same instant
    scale = float(np.abs(ref["a_u"]).max())
    assert float(np.abs(sim["a_u"] - ref["a_u"]).max()) <= 1e-3 * scale


def test_polynomial_roads_are_exact_even_off_grid():
    road = RoadSpec.from_kmh(27.7, profile="trapezoid", length=1.1, distance=0.777, ramp=0.3)
    sim = cosim.simulate(road, comm_step=2e-3)
    ref = reference.solve(road, sim.time)
    assert _max_err(sim, ref) < 1e-11


def test_landing_on_breakpoints_matters():
    """Without splitting steps at next_break, an off-grid step input costs far more than 1 µm."""
    road = RoadSpec.from_kmh(10.0, profile="step", distance=0.12345)
    sim = cosim.simulate(road)
    ref = reference.solve(road, sim.time)
    assert _max_err(sim, ref) < 1e-11
    # A naive master (no landing) would hold z_y = 0 over the step containing t0:
    # the car's wheel would then lag by up to one step; check that lag is large.
    shifted = reference.solve(
        RoadSpec.from_kmh(10.0, profile="step", distance=0.12345 + 0.0005), sim.time
    )
    assert _max_err(shifted, ref) > 1e-5


def test_error_shrinks_with_third_order():
    road = RoadSpec.from_kmh(40.0, length=1.0)
    errs = []
    for h in (2e-3, 1e-3):
        sim = cosim.simulate(road, comm_step=h)
        errs.append(_max_err(sim, reference.solve(road, sim.time)))
    assert np.log2(errs[0] / errs[1]) > 2.5


def test_a_2_ms_step_keeps_the_error_below_1e_7_m_up_to_15_kmh_per_metre_of_bump():
    """docs/numerics.md, choosing the communication step: the city bump (1 m at 10 km/h) and
    the fastest bump of that rule (v / L = 15 km/h per m) at 2 ms against the exact reference;
    the 1 m bump at 40 km/h (the studies' fastest) is not, which is why they keep 1 ms."""
    errs = {}
    for v in (10.0, 15.0, 40.0):
        road = RoadSpec.from_kmh(v, length=1.0)
        sim = cosim.simulate(road, comm_step=2e-3)
        errs[v] = _max_err(sim, reference.solve(road, sim.time))
    assert errs[10.0] < 5e-8 and errs[15.0] < 1e-7 < errs[40.0], errs
    assert 2e-3 <= max_sample_interval("Wk")  # the comfort weighting still has 500 Hz


def test_master_is_reused_and_reset_gives_identical_runs():
    m1 = cosim.master(S.QUARTER_CAR_ON_ROAD)
    assert cosim.master(S.QUARTER_CAR_ON_ROAD) is m1
    assert cosim.master(S.QUARTER_CAR_ON_ROAD, {"car": S.CAR_FMU}) is m1
    assert cosim.master(S.QUARTER_CAR_CONTROLLED) is not m1
    road = RoadSpec.from_kmh(20.0)
    a = cosim.simulate(road)
    cosim.simulate(RoadSpec.from_kmh(35.0, profile="step"), {"K_s": 5000.0})
    b = cosim.simulate(road)
    for name in ("z_h", "a_h", "tire_force"):
        assert np.array_equal(a[name], b[name])


def test_a_closed_master_leaves_the_cache_and_refuses_to_run(tmp_path):
    car = tmp_path / "car.fmu"  # another file: a master of its own
    car.write_bytes(S.CAR_FMU.read_bytes())
    m = cosim.master(S.QUARTER_CAR_ON_ROAD, {"car": car})
    m.close()
    with pytest.raises(RuntimeError, match="the master of QuarterCarOnRoad is closed"):
        m.run(0.1)
    again = cosim.master(S.QUARTER_CAR_ON_ROAD, {"car": car})
    assert again is not m and len(again.run(0.1).time) == 101
    again.close()


def test_output_every_and_stop_time():
    road = RoadSpec.from_kmh(10.0)
    full = cosim.simulate(road, stop_time=1.0)
    sparse = cosim.simulate(road, stop_time=1.0, output_every=10)
    assert len(full.time) == 1001 and len(sparse.time) == 101
    assert np.array_equal(sparse["z_h"], full["z_h"][::10])


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"comm_step": 0.0}, "communication step"),
        ({"comm_step": float("nan")}, "communication step"),
        ({"stop_time": -1.0}, "stop time"),
        ({"output_every": 0}, "output_every"),
    ],
)
def test_bad_run_arguments(kw, match):
    with pytest.raises(ValueError, match=match):
        cosim.simulate(RoadSpec(), **kw)


def test_missing_fmu_file_is_a_clear_error(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        cosim.Master(S.QUARTER_CAR_ON_ROAD, {"car": tmp_path / "nope.fmu"})
    with pytest.raises(KeyError, match="did you mean car"):
        cosim.simulate(RoadSpec(), fmus={"cars": S.CAR_FMU})


def test_fmu_errors_carry_the_fmus_message():
    s = cosim.Master(S.QUARTER_CAR_ON_ROAD)
    try:
        car = s.instances["car"]
        car.set_values({"M_h": -1.0})
        car.call("setupExperiment", None, 0.0)
        car.call("enterInitializationMode")
        car.call("exitInitializationMode")
        with pytest.raises(cosim.FmuError, match=r"M_h = -1\.0 is outside its allowed range"):
            st = car.do_step(car.c, 0.0, 1e-3, 1)
            car.fail("fmi2DoStep", st) if st != 0 else None
        # reset makes the instance usable again
        car.call("reset")
        with pytest.raises(KeyError, match="did you mean z_h"):
            car.refs(["Z_h"])
    finally:
        s.close()


def _init_car(s):
    car = s.instances["car"]
    car.call("setupExperiment", None, 0.0)
    car.call("enterInitializationMode")
    car.call("exitInitializationMode")
    return car


def test_tunable_C_s_takes_effect_between_steps():
    """C_s is tunable: a controller may change it mid-run; the FMU follows the model exactly."""
    from qcfmu.core.car import CarModel
    from qcfmu.core.parameters import car_parameters

    s = cosim.Master(S.QUARTER_CAR_ON_ROAD)
    try:
        car = _init_car(s)
        car.set_values({"z_y": 0.05})
        model = CarModel(car_parameters())
        t, h = 0.0, 1e-3
        for k in range(600):
            if k == 300:
                car.set_values({"C_s": 500.0})
                model.set_parameters(car_parameters({"C_s": 500.0}))
            assert car.do_step(car.c, t, h, 1) == 0
            model.step(h, 0.05, 0.0, 0.0)
            t += h
        got = car.slave.getReal([car.vr[n] for n in ("z_h", "z_s", "z_u")])
        assert np.allclose(got, model.x[[0, 2, 3]], rtol=0, atol=1e-15)
        # and it differs from a run that kept the default C_s
        ref = CarModel(car_parameters())
        for _ in range(600):
            ref.step(h, 0.05, 0.0, 0.0)
        assert abs(ref.x[0] - got[0]) > 1e-4
    finally:
        s.close()


def test_fixed_parameter_change_after_init_is_refused_with_a_message():
    s = cosim.Master(S.QUARTER_CAR_ON_ROAD)
    try:
        car = _init_car(s)
        car.set_values({"K_s": 1000.0})
        st = car.do_step(car.c, 0.0, 1e-3, 1)
        assert st == 2  # fmi2Discard
        assert any("K_s is fixed" in m for m in car.messages)
    finally:
        s.close()


# -- any system -----------------------------------------------------------------------

OFF_GRID = RoadSpec.from_kmh(33.3, profile="bump", height=0.1, length=1.37, distance=1.2345)


def test_the_two_fmu_system_is_one_description_run_by_the_general_master():
    parameters = {"car": car_parameters(), "road": OFF_GRID.fmu_parameters()}
    with cosim.Master(S.QUARTER_CAR_ON_ROAD) as m:
        record = {c: f"car.{S.CAR_OUTPUT_OF.get(c, c)}" for c in COLUMNS}
        r = m.run(OFF_GRID.default_stop_time, 1e-3, parameters=parameters, record=record)
    ref = cosim.simulate(OFF_GRID)  # breakpoints off the grid: landed on by both
    for c in COLUMNS:
        assert np.array_equal(r[c], ref[c]), c


def test_order_follows_the_declared_dependencies():
    c = controller_parameters({"law": "skyhook-active"})
    m = cosim.master(S.QUARTER_CAR_CONTROLLED)
    last = m.order[-1]
    assert last == S.Connection("controller", "F_act", "car", "F_act")
    r = m.run(0.5, 1e-3, parameters={"controller": c}, record=["controller.F_act"])
    assert np.max(np.abs(r["controller.F_act"])) > 0.0
    assert m.dependencies("controller")["F_act"] == list(S.CONTROLLER.inputs)


def test_an_algebraic_loop_is_refused_naming_its_variables():
    # A controller that reads the sprung mass acceleration: a_s depends on F_act directly.
    system = S.System(
        "Loop",
        S.QUARTER_CAR_CONTROLLED.components,
        (
            *S.QUARTER_CAR_ON_ROAD.connections,
            S.Connection("car", "a_s", "controller", "v_s"),
            S.Connection("controller", "F_act", "car", "F_act"),
        ),
    )
    before = set(scratch.root().iterdir())
    with pytest.raises(cosim.AlgebraicLoopError) as info:
        cosim.Master(system)
    assert set(scratch.root().iterdir()) == before  # its FMUs closed, never stepped
    text = str(info.value)
    for name in ("car.a_s", "controller.v_s", "controller.F_act", "car.F_act"):
        assert name in text
    assert text.startswith("algebraic loop: ")


def test_bad_connections_and_records_are_named():
    system = S.QUARTER_CAR_ON_ROAD
    with pytest.raises(ValueError, match="car.z_y is connected twice"):
        S.System(
            "Twice",
            system.components,
            (*system.connections, S.Connection("road", "z", "car", "z_y")),
        )
    m = cosim.master(system)
    with pytest.raises(KeyError, match="did you mean z_s"):
        m.run(0.1, 1e-3, record=["car.zs"])
    with pytest.raises(KeyError, match="no component 'cat'"):
        m.run(0.1, 1e-3, record=["cat.z_s"])
    with pytest.raises(KeyError, match="did you mean road"):
        m.run(0.1, 1e-3, parameters={"raod": {}})
    with pytest.raises(ValueError, match="car.z_y is not an unconnected input"):
        m.run(0.1, 1e-3, inputs={"car": {"z_y": 1.0}})


# -- progress and Ctrl-C -------------------------------------------------------------------


@pytest.mark.parametrize("controller", [None, {"law": "skyhook-active"}])
def test_progress_is_reported_up_to_the_total(controller):
    road = RoadSpec.from_kmh(36, profile="iso8608", length=30.0)
    calls = []
    cosim.simulate(road, controller=controller, progress=lambda *a: calls.append(a))
    n = round(road.default_stop_time / 1e-3)
    assert calls == [*((k, n) for k in range(1024, n, 1024)), (n, n)]


@pytest.mark.parametrize("controller", [None, {"law": "skyhook-semi"}])
def test_ctrl_c_is_raised_between_steps_and_the_master_goes_on(controller):
    """SIGINT during a run is noted and raised by the loop at its next check (every 1024
    steps), not inside an FMU: no FmuError, and the next run is the same as ever."""
    road = RoadSpec.from_kmh(36, profile="iso8608", length=30.0)
    calls = []

    def interrupt(done, total):
        calls.append(done)
        os.kill(os.getpid(), signal.SIGINT)

    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            cosim.simulate(road, controller=controller, progress=interrupt)
    finally:
        signal.signal(signal.SIGINT, old)
    assert calls == [1024]  # raised at the check of step 2048, before its progress call
    a = cosim.simulate(road, controller=controller, stop_time=1.0)
    b = cosim.simulate(road, controller=controller, stop_time=1.0)
    assert np.array_equal(a["z_h"], b["z_h"])


def test_ctrl_c_while_the_fmus_load_is_raised_once_they_are_loaded(monkeypatch):
    made = []

    def instance(path, name):  # the first FMU's instantiation "receives" Ctrl-C
        made.append(FmuInstance(path, name))
        if len(made) == 1:
            os.kill(os.getpid(), signal.SIGINT)
        return made[-1]

    monkeypatch.setattr(cosim, "FmuInstance", instance)
    before = set(scratch.root().iterdir())
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            cosim.Master(S.QUARTER_CAR_CONTROLLED)
    finally:
        signal.signal(signal.SIGINT, old)
    assert len(made) == 3  # every FMU loaded, then the interrupt; no FmuError
    assert set(scratch.root().iterdir()) == before  # and all of them closed


@pytest.mark.subprocess
@pytest.mark.parametrize("controller", [[], ["--controller", "skyhook-active"]])
def test_ctrl_c_during_simulate_exits_130_without_fmi2_fatal(controller, tmp_path):
    env = dict(os.environ, TMPDIR=str(tmp_path))
    road = ["--road", "iso8608", "--length", "5000", "--speed-kmh", "36"]
    proc = subprocess.Popen(
        [sys.executable, "-m", "qcfmu", "simulate", *controller, *road, "--out", "s.csv"],
        **interruptible(
            cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        ),
    )
    n_fmus = 3 if controller else 2
    try:
        deadline = time.time() + 120  # until every FMU is unpacked: the run is under way
        while time.time() < deadline and proc.poll() is None:
            if len(list(tmp_path.glob("qcfmu-*/fmu-*"))) == n_fmus:
                break
            time.sleep(0.05)
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.5)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert "interrupted" in err and "Fatal" not in err and "Traceback" not in err, err
    assert not (tmp_path / "s.csv").exists()

"""The fmpy master driving the two FMUs, against the exact reference."""

from __future__ import annotations

import numpy as np
import pytest

from helpers import max_error
from qcfmu import reference
from qcfmu.core.road import RoadSpec
from qcfmu.cosim import master as cosim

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


def test_session_is_reused_and_reset_gives_identical_runs():
    s1 = cosim.session()
    assert cosim.session() is s1
    road = RoadSpec.from_kmh(20.0)
    a = s1.run(road)
    s1.run(RoadSpec.from_kmh(35.0, profile="step"), {"K_s": 5000.0})
    b = s1.run(road)
    for name in ("z_h", "a_h", "tire_force"):
        assert np.array_equal(a[name], b[name])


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
        cosim.Session(tmp_path / "nope.fmu", cosim.ROAD_FMU)


def test_fmu_errors_carry_the_fmus_message():
    s = cosim.Session()
    try:
        car = s.car
        car.set_values({"M_h": -1.0})
        car.call("setupExperiment", None, 0.0)
        car.call("enterInitializationMode")
        car.call("exitInitializationMode")
        with pytest.raises(cosim.FmuError, match=r"M_h = -1\.0 is outside its allowed range"):
            st = car._doStep(car.c, 0.0, 1e-3, 1)
            car.fail("fmi2DoStep", st) if st != 0 else None
        # reset makes the instance usable again
        car.call("reset")
        with pytest.raises(KeyError, match="did you mean z_h"):
            car.refs(["Z_h"])
    finally:
        s.close()


def _init_car(s):
    car = s.car
    car.call("setupExperiment", None, 0.0)
    car.call("enterInitializationMode")
    car.call("exitInitializationMode")
    return car


def test_tunable_C_s_takes_effect_between_steps():
    """C_s is tunable: a controller may change it mid-run; the FMU follows the model exactly."""
    from qcfmu.core.car import CarModel
    from qcfmu.core.parameters import car_parameters

    s = cosim.Session()
    try:
        car = _init_car(s)
        car.set_values({"z_y": 0.05})
        model = CarModel(car_parameters())
        t, h = 0.0, 1e-3
        for k in range(600):
            if k == 300:
                car.set_values({"C_s": 500.0})
                model.set_parameters(car_parameters({"C_s": 500.0}))
            assert car._doStep(car.c, t, h, 1) == 0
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
    s = cosim.Session()
    try:
        car = _init_car(s)
        car.set_values({"K_s": 1000.0})
        st = car._doStep(car.c, 0.0, 1e-3, 1)
        assert st == 2  # fmi2Discard
        assert any("K_s is fixed" in m for m in car.messages)
    finally:
        s.close()

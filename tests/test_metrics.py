"""Ride metrics: definitions checked on signals with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from qcfmu import metrics, reference
from qcfmu.core.road import RoadSpec
from qcfmu.results import Result


def test_rms_of_a_sine_is_amplitude_over_root_two():
    t = np.linspace(0.0, 2.0, 20001)
    assert metrics.rms(t, 3.0 * np.sin(2 * np.pi * 5 * t)) == pytest.approx(
        3 / math.sqrt(2), rel=1e-6
    )


@pytest.mark.parametrize(
    "x, expected",
    [
        (lambda t: np.sin(2 * np.pi * 3 * t), 0.5),  # half the time below zero
        (lambda t: -np.ones_like(t), 1.0),
        (lambda t: np.ones_like(t), 0.0),
        (lambda t: t - 0.25, 0.25),  # crossing located between samples
    ],
)
def test_time_below_zero(x, expected):
    t = np.linspace(0.0, 1.0, 1001)
    assert metrics.time_below_zero(t, x(t)) == pytest.approx(expected, abs=1e-9)


def test_time_below_zero_interpolates_crossings():
    t = np.array([0.0, 1.0, 2.0])
    assert metrics.time_below_zero(t, np.array([1.0, -1.0, 1.0])) == pytest.approx(1.0)
    assert metrics.time_below_zero(t, np.array([3.0, -1.0, -1.0])) == pytest.approx(1.25)


def test_window_starts_when_the_wheel_meets_the_profile():
    road = RoadSpec.from_kmh(10.0, distance=2.0)  # t_enter = 0.72 s
    res = reference.solve(road, reference.output_times(road.default_stop_time, 1e-3))
    m = metrics.ride_metrics(res)
    assert m["window_start"] == pytest.approx(0.72, abs=1e-9)
    assert m["window_end"] == pytest.approx(road.default_stop_time, abs=1e-3)
    sel = res.time >= 0.72 - 1e-12
    assert m["max_abs_z_h"] == float(np.abs(res["z_h"][sel]).max())
    assert m["min_tire_force"] == float(res["tire_force"][sel].min())


def test_contact_loss_is_detected_on_a_harsh_step():
    road = RoadSpec.from_kmh(30.0, profile="pothole", height=0.1, length=0.5)
    res = reference.solve(road, reference.output_times(road.default_stop_time, 1e-3))
    m = metrics.ride_metrics(res)
    assert m["min_tire_force"] < 0 and m["contact_lost"] and m["contact_lost_s"] > 0
    gentle = RoadSpec.from_kmh(5.0, height=0.01, length=3.7)
    g = metrics.ride_metrics(
        reference.solve(gentle, reference.output_times(gentle.default_stop_time, 1e-3))
    )
    assert not g["contact_lost"] and g["contact_lost_s"] == 0.0 and g["min_tire_force"] > 0


def test_wheel_load_variation_is_the_dynamic_tire_force_over_the_static_load():
    """Linear tire: F_t / F_st - 1 = (z_y - z_u) / delta_st, so the RMS is the RMS tire
    deflection over delta_st; a wheel in the air (unilateral tire) has lost its whole load."""
    from qcfmu.core.parameters import car_parameters, static_tire_deflection

    road = RoadSpec.from_kmh(20.0)
    times = reference.output_times(road.default_stop_time, 1e-3)
    m = metrics.ride_metrics(reference.solve(road, times))
    delta = static_tire_deflection(car_parameters())
    assert m["rms_wheel_load_variation"] == pytest.approx(
        m["rms_tire_deflection"] / delta, rel=1e-9
    )
    pothole = RoadSpec.from_kmh(30.0, profile="pothole", height=0.1, length=0.5)
    res = reference.solve(
        pothole,
        reference.output_times(pothole.default_stop_time, 1e-3),
        {"tire_contact": "unilateral"},
    )
    u = metrics.ride_metrics(res)
    span = u["window_end"] - u["window_start"]
    assert u["contact_lost_s"] > 0.01
    assert u["rms_wheel_load_variation"] > math.sqrt(u["contact_lost_s"] / span)


def test_too_short_window_is_an_error():
    res = Result(np.array([0.0, 1.0]), {k: np.zeros(2) for k in ("a_h",)})
    with pytest.raises(ValueError, match="fewer than 2 samples"):
        metrics.window(res, 5.0, 6.0)


def test_an_old_metric_name_is_refused_with_the_new_one_suggested():
    from qcfmu.core.parameters import ParameterError

    with pytest.raises(ParameterError, match=r"unknown metric 'a_w_head'; did you mean 'aw_h'\?"):
        metrics.check_metric("a_w_head", metrics.METRICS)
    with pytest.raises(ParameterError, match="unknown metric 'nope'"):
        metrics.check_metric("nope", metrics.METRICS)
    assert metrics.check_metric("aw_h", metrics.METRICS) == "aw_h"
    assert set(metrics.RENAMED.values()) <= set(metrics.METRICS)
    assert not set(metrics.RENAMED) & set(metrics.METRICS)


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--objectives", "a_w_head"], "unknown objective 'a_w_head'; did you mean 'aw_h'?"),
        (["--objectives", "a_w_h,rms_td"], "unknown objective 'a_w_h'; did you mean 'aw_h'?"),
        (
            ["--constraint", "max_td<=0.1"],
            "unknown metric 'max_td'; did you mean 'max_abs_tire_deflection'?",
        ),
    ],
)
def test_the_optimiser_refuses_old_metric_names(argv, message, capsys):
    from qcfmu.cli.app import main

    assert main(["optimize", "--out", "unused", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err, err


def test_every_study_names_its_metrics_as_the_metrics_table_does():
    from qcfmu.studies import cases, control, optimize, roughness, seat

    tables = {
        "speed/damping": cases.columns(),
        "roughness": roughness.COLUMNS,
        "control": control.COLUMNS,
        "seat runs": seat.RUN_METRICS,
        "optimiser objectives": optimize.OBJECTIVES,
    }
    for study, columns in tables.items():
        assert not set(columns) & set(metrics.RENAMED), study
    for names in (roughness.METRICS, seat.RUN_METRICS, control.METRICS, optimize.CASE_METRICS):
        assert set(names) <= set(metrics.METRICS)


@pytest.mark.slow
def test_the_studies_the_control_study_and_the_optimiser_share_one_metrics_path():
    """The default car on the city bump at 10 km/h, as a row of the damping study, of the
    control study (passive) and as the optimiser's load case: the same figures, bit for bit."""
    from qcfmu.studies import cases, control
    from qcfmu.studies import optimize as opt

    # at the control study's and the optimiser's step (the damping study's own is 2 ms here)
    spec = cases.make_spec("damping", (1.0,), (10.0,), (20000.0,), (1649.03,), comm_step=1e-3)
    study = cases.evaluate_case(spec.cases()[0])
    passive = control.evaluate(control.ControlCase(1, 0, 1, 1649.03, 10.0, 2.0, 1e-3))
    tire = {"tire_contact": "linear"}  # the studies' tire (the optimiser's default is unilateral)
    setup = opt.Setup(opt.default_variables(), cases=[opt.bump_case(10.0)], params=tire)
    design = opt.DesignCase(setup, tuple(setup.params[n] for n in setup.names), 0, 0)
    per_case = opt.evaluate_design(design)["metrics"]["bump_10kmh"]
    for k in ("aw_h", "vdv_h", "rms_tire_deflection", "max_abs_tire_deflection", "contact_lost_s"):
        assert study[k] == passive[k] == per_case[k], k
    assert passive["max_abs_F_act"] == 0.0 and passive["dissipated_energy"] > 0


def test_a_w_is_the_trapezoidal_rms_of_the_weighted_acceleration():
    from qcfmu.comfort import weighted

    trapezoid = getattr(np, "trapezoid", None) or np.trapz  # numpy < 2 has only trapz
    road = RoadSpec.from_kmh(10.0)
    res = reference.solve(road, reference.output_times(road.default_stop_time, 1e-3))
    m = metrics.ride_metrics(res)
    w, t0, _ = metrics.window(res)
    aw = weighted(res.time, res["a_h"])[w]
    t = res.time[w]
    assert m["aw_h"] == pytest.approx(math.sqrt(trapezoid(aw * aw, t) / (t[-1] - t[0])))
    mean_of_squares = math.sqrt(np.mean(aw * aw))
    assert abs(m["aw_h"] / mean_of_squares - 1) < 1e-3  # the two differ by O(1/N) only
    assert m["vdv_h"] == pytest.approx(trapezoid(aw**4, t) ** 0.25)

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


def test_too_short_window_is_an_error():
    res = Result(np.array([0.0, 1.0]), {k: np.zeros(2) for k in ("a_h",)})
    with pytest.raises(ValueError, match="fewer than 2 samples"):
        metrics.window(res, 5.0, 6.0)

"""Frequency response: the exact curve, the sine road, and the FMUs' sine dwell."""

from __future__ import annotations

import math

import numpy as np
import pytest

from qcfmu import frequency, reference
from qcfmu.cli import app as cli
from qcfmu.comfort import analog_magnitude
from qcfmu.core.parameters import car_parameters
from qcfmu.core.road import Road, RoadSpec
from qcfmu.results import read_csv


def _direct(p, f):
    """(j w I - A)^-1 b by numpy: the displacement gains, independent of python-control."""
    A, b = reference.state_space(car_parameters(p))
    out = np.array([np.linalg.solve(2j * math.pi * fk * np.eye(8) - A, b) for fk in f])
    return out[:, :4]


@pytest.mark.parametrize("params", [None, {"K_s": 2500.0, "C_s": 800.0}])
def test_response_matches_direct_solve(params):
    f = frequency.frequencies(0.1, 80.0, 50)
    fr = frequency.response(params, f)
    X = _direct(params, f)
    for i, s in enumerate(("z_h", "z_b", "z_s", "z_u")):
        np.testing.assert_allclose(fr.G[s], X[:, i], rtol=1e-10, atol=0)
    # the head acceleration is -w^2 times the head displacement
    np.testing.assert_allclose(fr.G["a_h"], -((2 * math.pi * f) ** 2) * X[:, 0], rtol=1e-9)
    # far below the modes every body follows the road
    slow = frequency.response(params, [1e-3])
    for s in ("z_h", "z_b", "z_s", "z_u"):
        assert abs(slow.gain(s)[0] - 1.0) < 1e-4 and abs(slow.phase(s)[0]) < 0.01
    np.testing.assert_allclose(fr.weighted_head(), analog_magnitude("Wk", f) * fr.gain("a_h"))


def test_phase_is_unwrapped_and_lags():
    fr = frequency.response()
    for s in ("z_h", "z_b", "z_s", "z_u"):
        ph = fr.phase(s)
        assert np.all(np.abs(np.diff(ph)) < 30.0)  # no 360-degree jumps
    # the head lags the road by more than 360 degrees at 80 Hz (four bodies, one zero each)
    assert fr.phase("z_h")[-1] < -360.0


def test_frequencies_validation():
    assert frequency.frequencies().size == frequency.N_FREQUENCIES
    f = frequency.frequencies(0.1, 80.0, 5)
    assert f[0] == pytest.approx(0.1) and f[-1] == pytest.approx(80.0)
    for bad in ((0.0, 80.0, 5), (1.0, 0.5, 5), (0.1, math.inf, 5), (0.1, 80.0, 1)):
        with pytest.raises(ValueError):
            frequency.frequencies(*bad)
    with pytest.raises(ValueError, match="ascending"):
        frequency.check_frequencies([2.0, 1.0])
    with pytest.raises(ValueError, match="allowed range"):
        frequency.check_frequencies([1.0, -2.0])


def test_sine_road_profile():
    spec = RoadSpec(profile="sine", height=0.02, length=4.0, speed=8.0, distance=2.0)
    assert spec.t_enter == spec.t_leave == 0.25
    road = Road(spec)
    t = np.array([0.0, 0.2, 0.25, 0.3, 1.7, 9.9])
    z, v, a = road.evaluate(t)
    w = 2 * math.pi * 8.0 / 4.0
    tau = np.clip(t - 0.25, 0.0, None)
    on = t >= 0.25
    np.testing.assert_allclose(z, np.where(on, 0.02 * np.sin(w * tau), 0.0), atol=1e-15)
    np.testing.assert_allclose(v, np.where(on, 0.02 * w * np.cos(w * tau), 0.0), atol=1e-14)
    np.testing.assert_allclose(a, np.where(on, -0.02 * w * w * np.sin(w * tau), 0.0), atol=1e-13)
    assert road.next_break(0.0) == 0.25 and road.next_break(0.25) > 1e29


def test_reference_sine_dwell_matches_exact_curve():
    f, amp = 2.5, 0.01
    spec = RoadSpec(profile="sine", height=amp, length=1.0, speed=f, distance=0.0)
    res = reference.solve(spec, reference.output_times(10.0, 1e-3))
    fr = frequency.response(None, [f])
    for s in frequency.SIGNALS:
        G = frequency.sine_dwell_response(res.time, res[s], f, amp, 0.0, periods=5)
        assert abs(G - fr.G[s][0]) <= 1e-7 * abs(fr.G[s][0]), s


#: Sine-dwell frequencies [Hz]: below, at and between the modes, up to 30 Hz.
DWELL = (0.5, 1.2, 2.0, 3.4, 6.0, 10.9, 20.0, 30.0)
#: The slowest mode decays as exp(-2.11 t): after 9 s the start-up transient is < 1e-8.
SETTLE = 9.0


@pytest.mark.slow
def test_fmu_sine_dwell_matches_exact_curve():
    """Co-simulation of the two FMUs on a sine road: steady-state gain and phase of
    every body within 1e-4 relative of the exact transfer function, at 8 frequencies.

    The communication step is 0.5 ms: the second-order road hold's steady-state
    error is (2 pi f h)^3 / 24 relative, 3.5e-5 at 30 Hz.
    """
    from qcfmu.cosim import master

    amp, h = 0.01, 5e-4
    fr = frequency.response(None, DWELL)
    worst = 0.0
    for i, f in enumerate(DWELL):
        periods = max(3, math.ceil(2 * f))
        spec = RoadSpec(profile="sine", height=amp, length=1.0, speed=f, distance=0.0)
        res = master.simulate(spec, None, SETTLE + periods / f, h)
        for s in frequency.SIGNALS:
            G = frequency.sine_dwell_response(res.time, res[s], f, amp, 0.0, periods=periods)
            exact = fr.G[s][i]
            rel = abs(G - exact) / abs(exact)
            assert rel <= 1e-4, (f, s, rel)
            assert abs(abs(G) / abs(exact) - 1.0) <= 1e-4
            assert abs(math.remainder(np.angle(G) - np.angle(exact), 2 * math.pi)) <= 1e-4
            worst = max(worst, rel)
    # the error is the hold's, (w h)^3 / 24, not noise
    predicted = (2 * math.pi * DWELL[-1] * h) ** 3 / 24
    assert 0.7 * predicted < worst < 1.3 * predicted


def test_cli_frf(tmp_path, capsys):
    out = tmp_path / "frf"
    assert (
        cli.main(["frf", "--out", str(out), "--frequencies", "0.5:40:30", "--param", "K_s=10000"])
        == 0
    )
    table = read_csv(out / "frf.csv")
    cols = ["frequency"] + [f"{s}_{k}" for s in frequency.SIGNALS for k in ("gain", "phase")]
    assert list(table) == cols and table["frequency"].size == 30
    fr = frequency.response({"K_s": 10000.0}, table["frequency"])
    np.testing.assert_allclose(table["z_s_gain"], fr.gain("z_s"), rtol=1e-15)
    assert (out / "frf.png").stat().st_size > 10_000
    assert "natural frequencies" in capsys.readouterr().out
    assert cli.main(["frf", "--out", str(out), "--frequencies", "1,3,2"]) == 2
    assert "--frequencies" in capsys.readouterr().err
    assert cli.main(["frf", "--out", str(out), "--param", "K_s=-1"]) == 2


def test_about_rest_keeps_the_paper_car_and_names_what_it_ignores():
    paper = car_parameters()
    assert frequency.about_rest() == (paper, None)
    options = {"damper": "bilinear", "bump_stops": "on", "C_s_rebound": 3000.0}
    p, note = frequency.about_rest(options)
    assert p["C_s"] == (3000.0 + p["C_s_compression"]) / 2  # the describing function
    assert "about rest" in note and "bilinear damper" in note and "bump stops" in note
    assert "tire" not in note and "cushion" not in note
    _, note = frequency.about_rest({"tire_contact": "unilateral", "seat_contact": "unilateral"})
    assert "unilateral tire" in note and "seat cushion" in note and "damper" not in note


@pytest.mark.parametrize("command", ["frf", "modes"])
def test_frf_and_modes_say_they_linearise_about_rest(command, tmp_path, capsys):
    extra = ["--out", str(tmp_path / "frf"), "--frequencies", "0.5:40:30"]
    extra = extra if command == "frf" else []
    assert cli.main([command, *extra]) == 0
    assert "note" not in capsys.readouterr().err  # the paper's car is linear
    links = ["--param", "damper=bilinear", "--param", "seat_contact=unilateral"]
    assert cli.main([command, *extra, *links, "--param", "C_s_compression=1100"]) == 0
    out, err = capsys.readouterr()
    assert err.startswith(f"qcfmu {command}: note: linearises the car about rest")
    assert "bilinear damper" in err and "1750 N.s/m" in err and "seat cushion" in err
    if command == "frf":  # the damper's describing function reached the response
        table = read_csv(tmp_path / "frf" / "frf.csv")
        fr = frequency.response({"C_s": 1750.0}, table["frequency"])
        np.testing.assert_allclose(table["z_s_gain"], fr.gain("z_s"), rtol=1e-15)

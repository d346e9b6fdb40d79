"""Faults at the FMU layer, through libcosim (libcosimpy), each case in its own process.

libcosim aborts the process on some errors (an fmi2Error/fmi2Fatal during
initialisation, for one), so every case runs in tests/cosim/libcosim_child.py, in a
subprocess.  Each test asserts: the child exits normally (libcosim did not
abort, nothing crashed), the simulation reports failure, the FMU's own
message (variable, value, allowed range) reaches libcosim's log, and a fresh
valid execution then runs in the same process.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("libcosimpy")

CHILD = Path(__file__).with_name("libcosim_child.py")
NAN, INF = "NaN", "Infinity"  # json spellings (json.dumps of float('nan'))
EXPECTED_AFTER_Z_H = -0.008876132178397828  # z_h at 2 s, default bump (= the fmpy master)


def run_child(case: dict) -> tuple[dict, str]:
    p = subprocess.run(
        [sys.executable, str(CHILD), json.dumps(case)], capture_output=True, text=True, timeout=300
    )
    log = p.stdout + p.stderr
    assert p.returncode == 0, f"child died ({p.returncode}): {log[-3000:]}"
    assert "Traceback" not in log, log[-3000:]
    line = next(ln for ln in p.stdout.splitlines() if ln.startswith("RESULT "))
    return json.loads(line[len("RESULT ") :]), log


def check_failed_and_recovered(result, log, needles, who="car"):
    assert result["ok"] is False and result["state"] == "ERROR", result
    assert f"{who}: Step not complete" in result["last_error"]
    for needle in needles:
        assert needle in log, (needle, log[-3000:])
    assert result["after_ok"] is True
    assert result["after_outputs"][0] == pytest.approx(EXPECTED_AFTER_Z_H, abs=1e-12)


@pytest.mark.parametrize(
    "car, needles",
    [
        ({"M_h": 0.0}, ["parameter M_h = 0.0 is outside its allowed range (0, 100000] kg"]),
        ({"M_s": -240.0}, ["parameter M_s = -240.0 is outside its allowed range"]),
        ({"K_s": -1.0}, ["parameter K_s = -1.0 is outside its allowed range [0, 1e+09] N/m"]),
        ({"M_u": NAN}, ["parameter M_u = nan is outside its allowed range"]),
        ({"K_t": INF}, ["parameter K_t = inf is outside its allowed range (0, 1e+09] N/m"]),
        ({"C_s": -1e-3, "M_b": 0.0}, ["C_s = -0.001", "M_b = 0.0"]),
        ({"M_u": 1e-305}, ["overflow", "M_u = 1e-305 kg"]),
    ],
)
@pytest.mark.slow
def test_bad_car_parameters(car, needles):
    result, log = run_child({"car": car})
    check_failed_and_recovered(result, log, ["doStep refused", *needles])


@pytest.mark.parametrize(
    "car, needles",
    [
        ({"z_y": NAN}, ["input z_y = nan is outside its allowed range: a finite value"]),
        ({"F_act": INF}, ["input F_act = inf is outside its allowed range"]),
        ({"v_y": "-Infinity"}, ["input v_y = -inf"]),
        ({"z_y": 1e300}, ["state diverged or became non-finite", "z_y = 1e+300"]),
        ({"a_y": 1e300}, ["state diverged", "a_y = 1e+300"]),
        ({"M_u": 1e-20, "M_s": 1e-20}, ["cannot be integrated", "too stiff"]),
    ],
)
@pytest.mark.slow
def test_bad_car_inputs_and_divergence(car, needles):
    result, log = run_child({"car": car})
    check_failed_and_recovered(result, log, needles)


def test_nan_input_in_the_middle_of_a_run():
    result, log = run_child({"car": {}, "road": {}, "override": {"z_y": float("nan")}})
    check_failed_and_recovered(result, log, ["input z_y = nan", "step from t = 0.05 s"])
    assert result["time"] == pytest.approx(0.05)  # it stopped where the input went bad


@pytest.mark.parametrize(
    "road, needles",
    [
        ({"speed": 0.0}, ["speed = 0.0 is outside its allowed range (0, 100] m/s"]),
        ({"profile": 11}, ["profile = 11 is outside its allowed range [1, "]),
        ({"profile": 0}, ["profile = 0 is outside"]),
        ({"height": -1.0}, ["height = -1.0 is outside its allowed range [0, 1] m"]),
        ({"length": NAN}, ["length = nan is outside"]),
        ({"profile": 4, "length": 1.0, "ramp": 0.8}, ["ramp = 0.8"]),
    ],
)
@pytest.mark.slow
def test_bad_road_parameters_with_both_fmus(road, needles):
    result, log = run_child({"car": {}, "road": road})
    check_failed_and_recovered(result, log, ["doStep refused", *needles], who="road")


@pytest.mark.parametrize("step_ns", [0, -1_000_000])
def test_non_positive_step_is_refused_by_libcosim(step_ns):
    result, _ = run_child({"step_ns": step_ns})
    assert result["created"] is False
    assert "baseStepSize.count() > 0" in result["last_error"]


@pytest.mark.slow
def test_valid_coupled_run_agrees_with_the_fmpy_master():
    result, log = run_child({"car": {}, "road": {}, "until_s": 2.0})
    assert result["ok"] is True and result["state"] == "STOPPED", log[-2000:]
    assert result["outputs"]["z_h"] == pytest.approx(EXPECTED_AFTER_Z_H, abs=1e-12)
    assert "[error]" not in log and result["last_error"] == ""

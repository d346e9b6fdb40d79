"""The qcfmu command line: CSV layout, help text, errors."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from qcfmu.cli import app as cli
from qcfmu import reference
from qcfmu.core.parameters import CAR_PARAMETERS
from qcfmu.results import COLUMNS, read_csv
from qcfmu.core.road import RoadSpec


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "qcfmu", *args], capture_output=True,
                          text=True, timeout=300)


def test_reference_csv_layout_and_values(tmp_path):
    out = tmp_path / "ref.csv"
    assert cli.main(["reference", "--road", "pothole", "--speed-kmh", "17", "--length", "1.3",
                     "--param", "K_s=15000", "--param", "C_s=1200", "--out", str(out)]) == 0
    header = out.read_text().splitlines()[0].split(",")
    assert header == ["time", *COLUMNS]
    data = read_csv(out)
    road = RoadSpec.from_kmh(17, profile="pothole", length=1.3)
    assert data["time"][-1] == pytest.approx(road.default_stop_time, abs=1e-3)
    exact = reference.solve(road, data["time"], {"K_s": 15000.0, "C_s": 1200.0})
    for c in COLUMNS:
        assert np.array_equal(data[c], exact[c]), c     # CSV round-trips doubles exactly


def test_simulate_csv_matches_reference(tmp_path):
    out = tmp_path / "sim.csv"
    assert cli.main(["simulate", "--road", "trapezoid", "--speed-kmh", "21", "--length", "2.2",
                     "--ramp", "0.4", "--distance", "0.9", "--stop-time", "2.5",
                     "--step", "0.002", "--out", str(out)]) == 0
    data = read_csv(out)
    road = RoadSpec.from_kmh(21, profile="trapezoid", length=2.2, ramp=0.4, distance=0.9)
    assert np.allclose(np.diff(data["time"]), 0.002)
    exact = reference.solve(road, data["time"])
    for c in ("z_h", "z_b", "z_s", "z_u", "tire_deflection"):
        assert np.abs(data[c] - exact[c]).max() < 1e-6


def test_help_lists_every_parameter_with_unit_and_default():
    r = run_cli("reference", "--help")
    assert r.returncode == 0
    for p in CAR_PARAMETERS:
        line = next(ln for ln in r.stdout.splitlines() if ln.strip().startswith(p.name + " "))
        assert f"{p.default:g}" in line and p.unit in line


@pytest.mark.parametrize("args, needle", [
    (["reference", "--param", "M_s=-5"], "M_s"),
    (["reference", "--param", "M_h=0"], "M_h"),
    (["reference", "--param", "K_s=-1"], "K_s"),
    (["reference", "--param", "C_s=nan"], "C_s"),
    (["reference", "--param", "Ks=100"], "did you mean K_s"),
    (["reference", "--param", "K_s"], "NAME=VALUE"),
    (["reference", "--speed-kmh", "0"], "speed"),
    (["reference", "--road", "trapezoid", "--ramp", "0.9"], "ramp"),
    (["reference", "--step", "0"], "step"),
    (["reference", "--out", "/nonexistent-dir/x.csv"], "does not exist"),
    (["simulate", "--comm-step", "0.001", "--step", "0.0015"], "whole multiple"),
])
@pytest.mark.slow
def test_bad_input_exits_2_with_one_clear_line(args, needle):
    r = run_cli(*args)
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr
    assert needle in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1

"""``qcfmu road-fmu PROFILE --out MyRoad.fmu``: a road FMU that carries a measured profile.

Checked here: it gives bit-identical results to ``--road profile`` with the shipped
RoadProfile.fmu, also from its own resource once the source file is gone (self-contained);
the same file gives the same bytes; RoadProfile.fmu's interface; the model description
names the source file and its checksum; bad input is refused in one line.  fmpy validate,
the FMU-state round trip and the C importer run on it through the tests of the shipped
FMUs (tests/fmu/test_fmu_build.py, test_fmu_state.py, tests/test_c_importer.py).
"""

from __future__ import annotations

import hashlib
import json
import shutil
import subprocess
import sys
import zipfile

import numpy as np
import pytest
from fmpy import read_model_description

from helpers import assert_cli_error
from qcfmu.core.road import RoadSpec
from qcfmu.cosim.master import master, simulate
from qcfmu.cosim.system import CAR_OUTPUT_OF, QUARTER_CAR_ON_ROAD, ROAD_FMU
from qcfmu.fmu.build import build_road_fmu
from qcfmu.fmu.interface import MEASURED_META, ROAD_PROFILE
from qcfmu.results import COLUMNS


def measured(csv, interpolation="linear", kmh=36.0):
    return RoadSpec.from_kmh(
        kmh, profile="profile", profile_file=str(csv), interpolation=interpolation
    )


def run_on_its_own_profile(fmu, road):
    """The car over ``fmu`` with every road parameter of ``road`` but profile_file: the
    FMU's own profile (what any FMI host that sets nothing gets)."""
    road_values = {k: v for k, v in road.fmu_parameters().items() if k != "profile_file"}
    from qcfmu.core.parameters import car_parameters

    return master(QUARTER_CAR_ON_ROAD, {"road": fmu}).run(
        road.default_stop_time,
        1e-3,
        parameters={"car": car_parameters(), "road": road_values},
        inputs={"car": {"F_act": 0.0}},
        record={c: f"car.{CAR_OUTPUT_OF.get(c, c)}" for c in COLUMNS},
    )


@pytest.mark.parametrize("interpolation", ["linear", "cubic"])
def test_the_road_fmu_gives_bit_identical_results_to_road_profile(
    measured_csv, tmp_path, interpolation
):
    fmu = build_road_fmu(measured_csv, tmp_path / "MyRoad.fmu", interpolation)
    road = measured(measured_csv, interpolation)
    shipped = simulate(road)  # RoadProfile.fmu reading the CSV
    given = simulate(road, fmus={"road": fmu})  # MyRoad.fmu, told the same file
    moved = tmp_path / "elsewhere.csv"
    shutil.move(measured_csv, moved)  # its own copy from here on
    try:
        own = run_on_its_own_profile(fmu, road)
    finally:
        shutil.move(moved, measured_csv)
    for res in (given, own):
        assert np.array_equal(res.time, shipped.time)
        for name in COLUMNS:
            assert np.array_equal(res[name], shipped[name]), name
    assert np.max(np.abs(shipped["z_y"])) > 1e-3


def test_rebuilt_from_the_same_file_it_has_the_same_bytes(measured_csv, tmp_path):
    a = build_road_fmu(measured_csv, tmp_path / "MyRoad.fmu").read_bytes()
    (tmp_path / "b").mkdir()
    copy = tmp_path / "b" / measured_csv.name
    shutil.copy(measured_csv, copy)  # another folder, the same file
    b = build_road_fmu(copy, tmp_path / "b" / "MyRoad.fmu").read_bytes()
    assert a == b
    assert build_road_fmu(measured_csv, tmp_path / "MyRoad.fmu", "cubic").read_bytes() != a


def test_it_has_road_profiles_interface_and_names_its_source(measured_road_fmu, measured_csv):
    md = read_model_description(str(measured_road_fmu))
    assert md.coSimulation.modelIdentifier == "MyRoad"
    shipped = read_model_description(str(ROAD_FMU))
    ours = [(v.name, v.valueReference, v.type, v.causality) for v in md.modelVariables]
    assert ours == [(v.name, v.valueReference, v.type, v.causality) for v in shipped.modelVariables]
    assert [v.name for v in md.modelVariables] == [v.name for v in ROAD_PROFILE]
    sha = hashlib.sha256(measured_csv.read_bytes()).hexdigest()
    assert f"{measured_csv.name} (sha256 {sha})" in md.description
    start = {v.name: v.start for v in md.modelVariables}
    assert (start["profile"], start["interpolation"], start["profile_file"]) == ("7", "1", "")
    with zipfile.ZipFile(measured_road_fmu) as zf:
        assert zf.read("resources/profile.csv") == measured_csv.read_bytes()
        meta = json.loads(zf.read(f"resources/{MEASURED_META}"))
    assert meta["sha256"] == sha and meta["source"] == measured_csv.name


def test_the_command_line_builds_it_and_refuses_bad_input(measured_csv, tmp_path):
    qcfmu = [sys.executable, "-m", "qcfmu"]
    out = tmp_path / "CityRoad.fmu"
    done = subprocess.run(
        [*qcfmu, "road-fmu", str(measured_csv), "--out", str(out), "--interpolation", "cubic"],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stderr
    assert out.is_file() and "built" in done.stdout
    md = read_model_description(str(out))
    assert {v.name: v.start for v in md.modelVariables}["interpolation"] == "2"
    bad = tmp_path / "bad.csv"
    bad.write_text("distance,elevation\n0,0\n2,1\n1,0\n")
    for args, needle in (
        ([str(bad), "--out", str(tmp_path / "X.fmu")], f"profile file {bad}: line 4:"),
        ([str(measured_csv), "--out", str(tmp_path / "1x.fmu")], "a C identifier"),
        ([str(measured_csv), "--out", str(tmp_path / "RoadProfile.fmu")], "qcfmu's own FMUs"),
        ([str(measured_csv), "--out", str(tmp_path / "no" / "X.fmu")], "does not exist"),
    ):
        done = subprocess.run([*qcfmu, "road-fmu", *args], capture_output=True, text=True)
        assert done.returncode == 2
        assert_cli_error(done.stderr, needle, done.stdout)
    assert not (tmp_path / "X.fmu").exists()

"""The committed FMUs: standards-clean, complete, and built from the current source."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from qcfmu.core.parameters import CAR_PARAMETERS, ROAD_PARAMETERS
from qcfmu.cosim.ssp import build_all
from qcfmu.fmu import interface
from qcfmu.fmu.build import DEFAULT_DEST, FMUS, bundled_package

FMU_FILES = {name: DEFAULT_DEST / f"{name}.fmu" for name in FMUS}
#: The shipped FMUs and a road FMU of a measured profile (qcfmu road-fmu: MyRoad.fmu).
CHECKED = (*sorted(FMUS), "MyRoad")


def fmu_file(name, request):
    """The shipped FMU ``name``, or the measured road FMU of conftest.py."""
    return FMU_FILES.get(name) or request.getfixturevalue("measured_road_fmu")


def fmu_info(path):
    """The interface an FMU file was built from (the measured one's from its resources)."""
    identifier = read_model_description(str(path)).coSimulation.modelIdentifier
    if identifier in FMUS:
        return FMUS[identifier][0]
    with zipfile.ZipFile(path) as zf:
        return interface.measured_road_info(
            json.loads(zf.read(f"resources/{interface.MEASURED_META}"))
        )


@pytest.fixture(scope="module")
def rebuilt(tmp_path_factory) -> dict[str, Path]:
    dest = tmp_path_factory.mktemp("fmus")
    return {p.stem: p for p in build_all(dest)}


@pytest.mark.parametrize("name", CHECKED)
def test_fmpy_validate_reports_no_problem(name, request):
    assert validate_fmu(str(fmu_file(name, request))) == []


@pytest.mark.parametrize("name", sorted(FMUS))
def test_committed_fmu_is_not_stale(name, rebuilt):
    """Rebuilding from the current source gives the committed bytes (run build_fmu.py if not)."""
    committed = FMU_FILES[name].read_bytes()
    fresh = rebuilt[name].read_bytes()
    if committed != fresh:
        with zipfile.ZipFile(FMU_FILES[name]) as a, zipfile.ZipFile(rebuilt[name]) as b:
            differ = sorted(
                n
                for n in set(a.namelist()) | set(b.namelist())
                if n not in a.namelist() or n not in b.namelist() or a.read(n) != b.read(n)
            )
        pytest.fail(f"fmus/{name}.fmu is stale (differs in {differ}); run python build_fmu.py")


def test_build_is_reproducible(tmp_path, rebuilt):
    again = {p.stem: p for p in build_all(tmp_path)}
    for name in FMUS:
        assert again[name].read_bytes() == rebuilt[name].read_bytes()


@pytest.mark.parametrize("name", CHECKED)
def test_model_description_is_complete(name, request):
    path = fmu_file(name, request)
    info = fmu_info(path)
    md = read_model_description(str(path))
    assert md.guid.startswith("{") and md.coSimulation.modelIdentifier == name
    assert md.defaultExperiment is not None and float(md.defaultExperiment.stepSize) == 1e-3
    assert float(md.defaultExperiment.stopTime) > 3.0
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    units = {u.name for u in md.unitDefinitions}
    by_name = {v.name: v for v in md.modelVariables}
    assert [v.name for v in md.modelVariables] == [v.name for v in info.variables]
    for i, var in enumerate(info.variables):
        mv = by_name[var.name]
        assert mv.valueReference == i
        assert mv.description
        if mv.type == "Real":
            assert mv.unit and mv.unit in units, var.name
    outputs = [v for v in md.modelVariables if v.causality == "output"]
    assert [u.variable.name for u in md.outputs] == [v.name for v in outputs]
    calculated = {v.name for v in outputs if v.initial == "calculated"}
    assert {u.variable.name for u in md.initialUnknowns} == calculated


def test_defaults_flow_from_the_parameter_table():
    md = read_model_description(str(FMU_FILES["QuarterCar"]))
    by_name = {v.name: v for v in md.modelVariables}
    for p in CAR_PARAMETERS:
        v = by_name[p.name]
        assert float(v.start) == p.default and v.unit == p.unit
        assert v.causality == "parameter"
        assert v.variability == ("tunable" if p.name == "C_s" else "fixed")
    md = read_model_description(str(FMU_FILES["RoadProfile"]))
    by_name = {v.name: v for v in md.modelVariables}
    for p in ROAD_PARAMETERS:
        assert float(by_name[p.name].start) == p.default and by_name[p.name].unit == p.unit
    assert by_name["speed"].displayUnit == "km/h"


def test_feedthrough_dependencies_are_declared():
    md = read_model_description(str(FMU_FILES["QuarterCar"]))
    deps = {u.variable.name: sorted(d.name for d in u.dependencies) for u in md.outputs}
    assert deps["a_u"] == ["F_act", "z_y"]
    assert deps["tire_force"] == ["z_y"]
    assert deps["z_h"] == [] and deps["a_h"] == []


def test_fmu_bundles_its_own_code_and_requirements():
    package = bundled_package(FMU_FILES["QuarterCar"])
    with zipfile.ZipFile(FMU_FILES["QuarterCar"]) as zf:
        names = set(zf.namelist())
        assert f"resources/{package}/core/car.py" in names
        assert "resources/requirements.txt" in names
        assert "documentation/index.html" in names
        assert "binaries/linux64/QuarterCar.so" in names
        assert all(zi.date_time == (1980, 1, 1, 0, 0, 0) for zi in zf.infolist())
        root = ET.fromstring(zf.read("modelDescription.xml"))
    assert root.get("generationDateAndTime") == "2026-01-01T00:00:00Z"
    assert interface.value_reference(interface.QUARTER_CAR, "z_y") == len(CAR_PARAMETERS)

"""The SSP 1.0 archive of the coupled system: content, schema, staleness, and two engines.

Measured on fmus/QuarterCarOnBump.ssp (the paper's default case, 1 ms step),
max |error| of the displacements z_h..z_u against the exact reference:

- libcosim (CosimExecution.from_ssp_file, fixed-step Jacobi, breakpoints on
  the grid): 3.4e-9 m -- the same as the fmpy master (the car's second-order
  hold); its feedthrough tire_deflection is a left-hand value, 1.1e-8 m off.
- fmpy simulate_ssp, rows as fmpy stamps them: 1.1e-3 m -- each row carries
  the values at the end of its step but the time of its start (one step early).
- fmpy simulate_ssp, rows moved to the time their values belong to: 3.4e-9 m,
  equal to libcosim's to 1e-11 (same Jacobi algorithm; fmpy starts the
  connectors at 0, which the road outputs at t = 0 anyway).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
import zipfile

import numpy as np
import pytest

from helpers import DISPLACEMENTS, max_error
from qcfmu import reference
from qcfmu.cli import app as cli
from qcfmu.core.parameters import car_parameters
from qcfmu.core.road import RoadSpec
from qcfmu.cosim import ssp
from qcfmu.cosim import system as S
from qcfmu.cosim.system import CAR_FMU, ROAD_FMU
from qcfmu.fmu.build import DEFAULT_DEST
from qcfmu.results import Result

COMMITTED = DEFAULT_DEST / ssp.DEFAULT_SSP_NAME


def ref_error(res, signals=DISPLACEMENTS):
    """Largest gap of ``signals`` to the exact reference of the default case [m]."""
    return max_error(res, reference.solve(RoadSpec(), res.time), signals)


def test_committed_ssp_is_not_stale(tmp_path):
    """Rebuilt from the committed FMUs, the archive has the committed bytes."""
    fresh = ssp.export_ssp(tmp_path / ssp.DEFAULT_SSP_NAME, car_fmu=CAR_FMU, road_fmu=ROAD_FMU)
    if fresh.read_bytes() != COMMITTED.read_bytes():
        with zipfile.ZipFile(COMMITTED) as a, zipfile.ZipFile(fresh) as b:
            differ = sorted(
                n
                for n in set(a.namelist()) | set(b.namelist())
                if n not in a.namelist() or n not in b.namelist() or a.read(n) != b.read(n)
            )
        pytest.fail(
            f"fmus/{ssp.DEFAULT_SSP_NAME} is stale (differs in {differ}); run python build_fmu.py"
        )


def test_archive_is_reproducible_sorted_and_timestamp_free(tmp_path):
    a = ssp.export_ssp(tmp_path / "a.ssp")
    b = ssp.export_ssp(tmp_path / "b.ssp")
    assert a.read_bytes() == b.read_bytes()
    with zipfile.ZipFile(a) as zf:
        infos = zf.infolist()
    names = [i.filename for i in infos]
    assert (
        names
        == sorted(names)
        == sorted([ssp.SSD_NAME, ssp.CAR_SOURCE, ssp.ROAD_SOURCE, ssp.CAR_SSV, ssp.ROAD_SSV])
    )
    assert {i.date_time for i in infos} == {(1980, 1, 1, 0, 0, 0)}


def test_committed_ssp_validates_against_the_ssp_1_0_schemas():
    assert ssp.validate_ssp(COMMITTED) == []
    assert (ssp.schema_dir() / "SystemStructureDescription.xsd").is_file()


def test_schema_validation_catches_a_broken_archive(tmp_path):
    bad = tmp_path / "bad.ssp"
    with zipfile.ZipFile(COMMITTED) as src, zipfile.ZipFile(bad, "w") as dst:
        for name in src.namelist():
            data = src.read(name)
            if name == ssp.SSD_NAME:
                data = data.replace(b'version="1.0"', b'version="one"', 1)
                data = data.replace(b'kind="output"', b'kind="sideways"', 1)
            if name == ssp.CAR_SOURCE:
                continue  # a referenced file missing
            dst.writestr(name, data)
    problems = ssp.validate_ssp(bad)
    text = "\n".join(problems)
    assert "version" in text and "sideways" in text and ssp.CAR_SOURCE in text


def _copy(src, dst, drop=(), change=None):
    """A copy of archive ``src`` without the entries ``drop``, with ``change(name, data)``."""
    with zipfile.ZipFile(src) as a, zipfile.ZipFile(dst, "w") as b:
        for name in a.namelist():
            if name not in drop:
                data = a.read(name)
                b.writestr(name, change(name, data) if change else data)
    return dst


def test_the_reader_names_what_is_wrong(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.ssp' does not exist"):
        ssp.read_ssp(tmp_path / "nope.ssp")
    (tmp_path / "text.ssp").write_text("no zip")
    with pytest.raises(ValueError, match="is not a zip archive"):
        ssp.read_ssp(tmp_path / "text.ssp")
    no_ssd = _copy(COMMITTED, tmp_path / "a.ssp", drop=(ssp.SSD_NAME,))
    with pytest.raises(ValueError, match="no SystemStructure.ssd in the archive"):
        ssp.read_ssp(no_ssd)
    no_car = _copy(COMMITTED, tmp_path / "b.ssp", drop=(ssp.CAR_SOURCE,))
    with pytest.raises(ValueError, match=f"component 'car': {ssp.CAR_SOURCE} is not in the"):
        ssp.read_ssp(no_car)
    assert ssp.read_ssp(no_car, complete=False).missing == (f"component 'car': {ssp.CAR_SOURCE}",)
    broken = _copy(
        COMMITTED, tmp_path / "c.ssp", change=lambda n, d: d[:-20] if n == ssp.CAR_SSV else d
    )
    with pytest.raises(ValueError, match=f"{ssp.CAR_SSV} is not well-formed XML"):
        ssp.read_ssp(broken)
    no_step = _copy(
        COMMITTED,
        tmp_path / "d.ssp",
        change=lambda n, d: d.replace(b"baseStepSize", b"step") if n == ssp.SSD_NAME else d,
    )
    with pytest.raises(ValueError, match="needs a DefaultExperiment with a stopTime"):
        ssp.read_ssp(no_step)


def test_the_reader_gives_the_system_its_bindings_and_experiment():
    archive = ssp.read_ssp(COMMITTED)
    assert archive.system.name == "QuarterCarOnBump"
    assert [(c.name, c.fmu) for c in archive.system.components] == [
        ("road", ssp.ROAD_SOURCE),
        ("car", ssp.CAR_SOURCE),
    ]
    assert archive.system.connections == S.QUARTER_CAR_ON_ROAD.connections
    assert archive.parameters == {"road": RoadSpec().fmu_parameters(), "car": car_parameters()}
    assert (archive.start_time, archive.stop_time, archive.step) == (
        0.0,
        RoadSpec().default_stop_time,
        1e-3,
    )


def test_archive_holds_the_coupled_system_of_the_paper_default_case():
    with zipfile.ZipFile(COMMITTED) as zf:
        root = ET.fromstring(zf.read(ssp.SSD_NAME))
        assert zf.read(ssp.CAR_SOURCE) == CAR_FMU.read_bytes()
        assert zf.read(ssp.ROAD_SOURCE) == ROAD_FMU.read_bytes()
        ssv = {n: ET.fromstring(zf.read(n)) for n in (ssp.CAR_SSV, ssp.ROAD_SSV)}
    ns = ssp.NS
    assert root.get("version") == "1.0" and root.get("name") == "QuarterCarOnBump"
    comps = {c.get("name"): c for c in root.iter(f"{{{ns['ssd']}}}Component")}
    assert {n: c.get("source") for n, c in comps.items()} == {
        "road": ssp.ROAD_SOURCE,
        "car": ssp.CAR_SOURCE,
    }
    conns = [
        (c.get("startElement"), c.get("startConnector"), c.get("endElement"), c.get("endConnector"))
        for c in root.iter(f"{{{ns['ssd']}}}Connection")
    ]
    assert conns == [
        ("road", "z", "car", "z_y"),
        ("road", "v", "car", "v_y"),
        ("road", "a", "car", "a_y"),
    ]
    archive = ssp.read_ssp(COMMITTED)
    assert (archive.start_time, archive.step) == (0.0, 1e-3)
    assert archive.stop_time == RoadSpec().default_stop_time

    def values(tree):
        out = {}
        for p in tree.iter(f"{{{ns['ssv']}}}Parameter"):
            (typed,) = list(p)
            kind = typed.tag.split("}")[1]
            out[p.get("name")] = (int if kind == "Integer" else float)(typed.get("value"))
        return out

    assert values(ssv[ssp.CAR_SSV]) == car_parameters()
    assert values(ssv[ssp.ROAD_SSV]) == RoadSpec().fmu_parameters()


@pytest.fixture(scope="module")
def fmpy_rows():
    return ssp.simulate_fmpy(COMMITTED)


@pytest.mark.slow
def test_runs_in_libcosim_with_the_fixed_step_master_error(fmpy_rows):
    lc = ssp.simulate_libcosim(COMMITTED)
    n = int(round(RoadSpec().default_stop_time / 1e-3))
    assert len(lc.time) == n + 1 and lc.meta["comm_step"] == 1e-3  # the annotation's step
    assert ref_error(lc) < 5e-9  # measured 3.4e-9 m
    assert 5e-9 < ref_error(lc, ("tire_deflection",)) < 1.2e-8  # left-hand feedthrough
    # fmpy's rows, moved to the time their values belong to, are libcosim's rows 1..n
    m = min(n, len(fmpy_rows.time))
    for s in (*DISPLACEMENTS, "tire_deflection", "a_u", "z_y"):
        assert np.max(np.abs(fmpy_rows[s][:m] - lc[s][1 : m + 1])) < 1e-11, s


def test_runs_in_fmpy_simulate_ssp_and_its_time_stamps_are_one_step_early(fmpy_rows):
    res = fmpy_rows
    n = int(round(RoadSpec().default_stop_time / 1e-3))
    assert len(res.time) in (n, n + 1) and res.time[0] == 0.0  # no row for the initial state
    as_stamped = ref_error(res)
    moved = ref_error(Result(time=res.time + 1e-3, signals=res.signals))
    assert 5e-4 < as_stamped < 5e-3  # measured 1.1e-3 m
    assert moved < 5e-9  # measured 3.4e-9 m


def test_cli_export_ssp(tmp_path, capsys):
    out = tmp_path / "fast.ssp"
    assert cli.main(["export-ssp", str(out), "--speed-kmh", "20", "--param", "K_s=15000"]) == 0
    assert "validated" in capsys.readouterr().out
    assert ssp.validate_ssp(out) == []
    with zipfile.ZipFile(out) as zf:
        assert b'name="speed"' in zf.read(ssp.ROAD_SSV)
        assert b'value="15000"' in zf.read(ssp.CAR_SSV)
    assert cli.main(["export-ssp", str(tmp_path / "x.zip")]) == 2
    assert "must end in .ssp" in capsys.readouterr().err
    assert cli.main(["export-ssp", str(tmp_path / "y.ssp"), "--comm-step", "1e-10"]) == 2
    assert "nanoseconds" in capsys.readouterr().err


@pytest.mark.parametrize("step", [1e-3, 5e-4])
def test_every_system_carries_openmodelicas_fixed_step_annotation(tmp_path, step):
    """OMSimulator's command line takes the system's type from its own annotation only:
    the system's last child holds oms:FixedStepMaster with the experiment's step."""
    from qcfmu.cosim.system import data_file

    made = ssp.export_ssp(tmp_path / "case.ssp", RoadSpec(), step=step)
    for path in (made, data_file("QuarterCarOnBump.ssp"), data_file("QuarterCarSkyhook.ssp")):
        root = ET.fromstring(zipfile.ZipFile(path).read("SystemStructure.ssd"))
        annotations = list(root.find("ssd:System", ssp.NS))[-1]
        assert annotations.tag == f"{{{ssp.NS['ssd']}}}Annotations", path
        (oms,) = [a for a in annotations if a.get("type") == "org.openmodelica"]
        master = oms.find("oms:Annotations/oms:SimulationInformation/oms:FixedStepMaster", ssp.NS)
        assert master.get("description") == "oms-ma" and master.get("relativeTolerance") == "1e-4"
        assert float(master.get("stepSize")) == ssp.read_ssp(path).step
        assert ssp.validate_ssp(path) == []
    assert ssp.read_ssp(made).step == step

"""Both FMUs in FMI tools nobody here wrote, each run in a child process, against the reference.

- Ecos (``ecospy``): its command-line host ``ecos simulate`` on an SSP (no LD_PRELOAD, no
  PYTHONPATH: the FMUs' loader finds Python), and its Python API.  ecospy installs its
  binaries without the run bit: the test runs a copy with the bit set.  Ecos needs
  Debian's ``libtbb12`` (``.ci/run`` installs it).
- FMU Manipulation Toolbox: ``fmutool -check`` on each FMU, and an ``fmucontainer`` of
  both, simulated by fmpy.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import stat
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

from qcfmu import reference
from qcfmu.core.road import RoadSpec
from qcfmu.cosim import ssp
from qcfmu.cosim.system import CAR_FMU, ROAD_FMU

H = 1e-3
#: A case other than the FMUs' defaults, its breakpoints (0.18 s, 0.36 s) on the 1 ms grid.
CASE_ROAD = RoadSpec(height=0.05, speed=20 / 3.6)
CASE_PARAMS = {"C_s": 3000.0}


def host_environment() -> dict:
    """A plain user's environment: no PYTHON* variables, no LD_PRELOAD; this test's Python
    (which has numpy) first on PATH."""
    env = {
        k: v
        for k, v in os.environ.items()
        if not k.startswith(("PYTHON", "QCFMU_")) and k != "LD_PRELOAD"
    }
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")
    return env


def run(args, cwd=None, timeout=300):
    """Run a host in a child process; its temporary files (Ecos extracts every SSP and FMU
    into a folder it never removes) go to a folder removed afterwards."""
    with tempfile.TemporaryDirectory(prefix="qcfmu_host_tmp_") as tmp:
        env = {**host_environment(), "TMPDIR": tmp, "TMP": tmp, "TEMP": tmp}
        return subprocess.run(
            [str(a) for a in args],
            cwd=cwd,
            env=env,
            text=True,
            capture_output=True,
            timeout=timeout,
        )


# -- Ecos ---------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def ecos(tmp_path_factory) -> Path:
    """A runnable copy of ecospy's command-line host (the installed one lacks the run bit)."""
    import ecospy

    src = Path(ecospy.__file__).parent / "binaries"
    dest = tmp_path_factory.mktemp("ecos")
    for name in ("ecos", "proxyfmu", "libecosc.so"):
        shutil.copy(src / name, dest / name)
        (dest / name).chmod(stat.S_IRWXU | stat.S_IRGRP | stat.S_IXGRP)
    ldd = subprocess.run(["ldd", str(dest / "ecos")], capture_output=True, text=True).stdout
    if "not found" in ldd:
        pytest.fail(
            "Ecos cannot start: "
            + "; ".join(line.strip() for line in ldd.splitlines() if "not found" in line)
            + " (on Debian: apt-get install libtbb12; .ci/run does)"
        )
    return dest / "ecos"


@pytest.fixture(scope="module")
def case_ssp(tmp_path_factory) -> Path:
    return ssp.export_ssp(
        tmp_path_factory.mktemp("ssp") / "case.ssp",
        road=CASE_ROAD,
        params=CASE_PARAMS,
        stop_time=1.0,
    )


def read_ecos_csv(path: Path) -> dict[str, np.ndarray]:
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    names = [c.strip() for c in rows[0]]
    out = {}
    for i, n in enumerate(names):  # numbers; the road's String parameter profile_file is text
        cells = [r[i] for r in rows[1:]]
        try:
            out[n.split("[")[0]] = np.array([float(c) for c in cells])
        except ValueError:
            continue
    return out


def ecos_simulate(ecos, ssp_path, cwd, *options):
    shutil.copy(ssp_path, cwd / "case.ssp")
    return run(
        [ecos, "simulate", "--path", "case.ssp", "--stepSize", H, "--stopTime", 1, *options],
        cwd=cwd,
    )


@pytest.mark.subprocess
def test_ecos_command_line_runs_the_ssp_case(ecos, case_ssp, tmp_path):
    proc = ecos_simulate(ecos, case_ssp, tmp_path, "--parameterSet", ssp.PARAMETER_SET)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    out = read_ecos_csv(tmp_path / "case.csv")
    t = out["time"]
    assert len(t) == 1000 and t[-1] == pytest.approx(0.999)  # Ecos logs before each step
    assert np.all(out["car::C_s"] == 3000.0) and np.all(out["road::height"] == 0.05)
    ref = reference.solve(CASE_ROAD, t, CASE_PARAMS)
    # Ecos writes 6 decimals: 5e-7 m of rounding; the run itself is ~1e-9 m off
    assert np.max(np.abs(out["car::z_h"] - ref["z_h"])) < 1.5e-6
    assert np.max(np.abs(out["car::z_h"])) > 1e-2


@pytest.mark.subprocess
def test_ecos_without_a_parameter_set_runs_the_fmu_defaults(ecos, case_ssp, tmp_path):
    """Why the SSP names both parameter sets alike: Ecos applies none unless told."""
    proc = ecos_simulate(ecos, case_ssp, tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    out = read_ecos_csv(tmp_path / "case.csv")
    assert np.all(out["car::C_s"] == 1649.03) and np.all(out["road::height"] == 0.1)


@pytest.mark.slow
@pytest.mark.subprocess
def test_ecos_command_line_exits_cleanly_twenty_times(ecos, tmp_path):
    shutil.copy(Path(CAR_FMU).parent / ssp.DEFAULT_SSP_NAME, tmp_path / "case.ssp")
    for _ in range(20):
        proc = run(
            [
                ecos,
                "simulate",
                "--path",
                "case.ssp",
                "--stepSize",
                H,
                "--stopTime",
                0.05,
                "--noCsv",
            ],
            cwd=tmp_path,
        )
        assert proc.returncode == 0, proc.stdout + proc.stderr
        assert "corrupted" not in proc.stderr and "Segmentation" not in proc.stderr


ECOS_API = """
import json, sys, time
from ecospy import EcosSimulation, EcosSimulationStructure
car, road, steps, h = sys.argv[1], sys.argv[2], int(sys.argv[3]), float(sys.argv[4])
start = time.perf_counter()
with EcosSimulationStructure() as ss:
    ss.add_model("road", road)
    ss.add_model("car", car)
    for a, b in (("z", "z_y"), ("v", "v_y"), ("a", "a_y")):
        ss.make_real_connection("road::" + a, "car::" + b)
    with EcosSimulation(structure=ss, step_size=h) as sim:
        sim.init()
        rows = [[sim.get_time(), sim.get_real("car::z_h")]]
        for _ in range(steps):
            sim.step()
            rows.append([sim.get_time(), sim.get_real("car::z_h")])
        sim.terminate()
print(json.dumps({"rows": rows, "wall": time.perf_counter() - start}))
"""


@pytest.mark.subprocess
def test_ecos_python_api_matches_the_reference(tmp_path):
    proc = run([sys.executable, "-c", ECOS_API, CAR_FMU, ROAD_FMU, 1000, H], cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    rows = np.array(json.loads(proc.stdout.splitlines()[-1])["rows"])
    ref = reference.solve(RoadSpec(), rows[:, 0])
    assert np.max(np.abs(rows[:, 1] - ref["z_h"])) < 1e-7  # ~2.5e-9 here
    assert np.max(np.abs(rows[:, 1])) > 1e-2


# -- FMU Manipulation Toolbox ----------------------------------------------------------------------
@pytest.mark.subprocess
@pytest.mark.parametrize("fmu", [CAR_FMU, ROAD_FMU], ids=lambda p: Path(p).stem)
def test_fmutool_check_finds_no_problem(fmu):
    proc = run(["fmutool", "-input", fmu, "-check"])
    text = proc.stdout + proc.stderr
    assert proc.returncode == 0, text
    assert "This FMU seems to be compliant with FMI-2.0." in text
    assert "No semantic error against the FMI-2 standard." in text
    assert "ERROR" not in text


CONTAINER_CSV = """rule;from_fmu;from_port;to_fmu;to_port
FMU;RoadProfile.fmu;;;
FMU;QuarterCar.fmu;;;
LINK;RoadProfile.fmu;z;QuarterCar.fmu;z_y
LINK;RoadProfile.fmu;v;QuarterCar.fmu;v_y
LINK;RoadProfile.fmu;a;QuarterCar.fmu;a_y
OUTPUT;QuarterCar.fmu;z_h;;z_h
OUTPUT;QuarterCar.fmu;a_h;;a_h
OUTPUT;RoadProfile.fmu;z;;z_y
"""

FMPY_RUN = """
import json, sys, time
import fmpy
start = time.perf_counter()
r = fmpy.simulate_fmu(sys.argv[1], stop_time=1.0, output_interval=1e-3, output=["z_h", "z_y"])
print(json.dumps({"time": r["time"].tolist(), "z_h": r["z_h"].tolist(),
                  "wall": time.perf_counter() - start}))
"""


@pytest.mark.subprocess
def test_an_fmucontainer_of_both_fmus_runs_in_fmpy(tmp_path):
    for fmu in (CAR_FMU, ROAD_FMU):
        shutil.copy(fmu, tmp_path)
    (tmp_path / "QuarterCarOnBump.csv").write_text(CONTAINER_CSV)
    proc = run(
        [
            "fmucontainer",
            "-container",
            f"QuarterCarOnBump.csv:{H}",
            "-no-auto-output",
            "-no-auto-input",
        ],
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    container = tmp_path / "QuarterCarOnBump.fmu"
    assert container.is_file(), proc.stdout + proc.stderr
    proc = run([sys.executable, "-c", FMPY_RUN, container], cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.splitlines()[-1])
    t, z_h = np.array(out["time"]), np.array(out["z_h"])
    assert len(t) == 1001
    ref = reference.solve(RoadSpec(), t)
    assert np.max(np.abs(z_h - ref["z_h"])) < 1e-7  # ~2.5e-9 here
    assert np.max(np.abs(z_h)) > 1e-2


SEQUENTIAL = """
from fmpy import simulate_fmu
road = simulate_fmu(r"{road}", stop_time=0.5, output_interval=1e-3)
car = simulate_fmu(r"{car}", stop_time=0.5, output_interval=1e-3)
print(len(road), len(car))
"""


@pytest.mark.subprocess
def test_fmpy_runs_one_fmu_after_the_other_in_one_process():
    """simulate_fmu deletes each FMU's folder afterwards; the modules the first FMU left in
    the shared interpreter are then stale, and the second FMU must not use them."""
    proc = run([sys.executable, "-c", SEQUENTIAL.format(road=ROAD_FMU, car=CAR_FMU)])
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["501", "501"]

"""A C program (tests/c/importer.c, built with gcc) imports both FMUs through dlopen.

It shows what a non-Python FMI host needs (docs/non-python-importers.md): the
pythonfmu binaries do not link libpython, so the host loads it with
RTLD_GLOBAL (QCFMU_LIBPYTHON here); PYTHONHOME and PYTHONPATH let the embedded
interpreter find its standard library and numpy.  The run is checked against
the exact reference, and the process must exit cleanly: pythonfmu 0.7.0 frees
its interpreter state twice at exit unless the host calls each library's
finalizePythonInterpreter() first (qcfmu.fmu.teardown explains).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import numpy as np
import pytest

from qcfmu import reference
from qcfmu.cosim.master import CAR_FMU, ROAD_FMU
from qcfmu.core.road import RoadSpec

SOURCE = Path(__file__).resolve().parent / "c" / "importer.c"
STEPS, H = 800, 1e-3
COLUMNS = ("time", "z_h", "z_b", "z_s", "z_u", "a_h", "tire_deflection", "z_y")


def libpython() -> str:
    libdir = sysconfig.get_config_var("LIBDIR") or ""
    for name in (sysconfig.get_config_var("INSTSONAME"), sysconfig.get_config_var("LDLIBRARY")):
        if name and (Path(libdir) / name).is_file():
            return str(Path(libdir) / name)
    pytest.fail(f"this Python has no shared libpython in {libdir!r} (built without "
                f"--enable-shared): a C host cannot run pythonfmu FMUs with it")


def host_environment() -> dict:
    """PYTHONHOME: the interpreter's prefix; PYTHONPATH: where numpy (the FMUs' need) lives."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON")}
    env["QCFMU_LIBPYTHON"] = libpython()
    env["PYTHONHOME"] = sys.base_prefix
    env["PYTHONPATH"] = str(Path(np.__file__).resolve().parents[1])
    return env


@pytest.fixture(scope="module")
def host(tmp_path_factory):
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.fail("gcc not found: the C importer test needs a C compiler")
    tmp = tmp_path_factory.mktemp("c_importer")
    exe = tmp / "importer"
    subprocess.run([gcc, "-std=c99", "-O1", "-Wall", "-Wextra", "-Werror", "-o", str(exe),
                    str(SOURCE), "-ldl"], check=True, capture_output=True, text=True)
    dirs = []
    for fmu in (CAR_FMU, ROAD_FMU):
        d = tmp / fmu.stem
        with zipfile.ZipFile(fmu) as zf:
            zf.extractall(d)
        dirs.append(str(d))
    return exe, dirs


def run(host, *options, steps=STEPS, env=None):
    exe, (car, road) = host
    return subprocess.run([str(exe), car, road, str(steps), repr(H), *options], text=True,
                          capture_output=True, env=env or host_environment(), timeout=120)


def test_both_fmus_run_in_a_c_host_and_match_the_reference(host):
    proc = run(host, "--finalize")
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.rstrip().endswith("importer: done")
    data = np.loadtxt(proc.stdout.splitlines(), ndmin=2)
    assert data.shape == (STEPS + 1, len(COLUMNS))
    out = dict(zip(COLUMNS, data.T))
    assert np.allclose(out["time"], H * np.arange(STEPS + 1), rtol=0, atol=1e-15)
    ref = reference.solve(RoadSpec(), out["time"], {"C_s": 1500.0})   # the C_s the host sets
    for s in ("z_h", "z_b", "z_s", "z_u", "tire_deflection"):
        assert np.max(np.abs(out[s] - ref[s])) < 1e-6, s       # the bound; ~3e-9 here
    assert np.max(np.abs(out["z_y"] - ref["z_y"])) < 1e-12
    assert np.max(np.abs(out["a_h"] - ref["a_h"])) < 1e-4
    assert np.max(np.abs(out["z_h"])) > 1e-3                   # the bump was driven over
    # C_s really reached the car: the default damping gives a different head motion
    default = reference.solve(RoadSpec(), out["time"])
    assert np.max(np.abs(out["z_h"] - default["z_h"])) > 1e-4


@pytest.mark.parametrize("options", [("--finalize",), ("--finalize", "--free", "road-first"),
                                     ("--finalize", "--dlclose")])
@pytest.mark.slow
def test_the_host_exits_cleanly(host, options):
    for _ in range(3):
        proc = run(host, *options, steps=20)
        assert proc.returncode == 0, proc.stderr
        assert "corrupted" not in proc.stderr and "free()" not in proc.stderr
        assert proc.stderr.rstrip().endswith("importer: done")


def test_dlclose_cannot_unload_the_library_that_others_bound_to(host):
    """Both binaries define the same STB_GNU_UNIQUE symbols: the first one loaded stays."""
    proc = run(host, "--dlclose", "--finalize", steps=5)
    assert proc.returncode == 0, proc.stderr
    assert "after dlclose: road unloaded, car still loaded" in proc.stderr


def test_without_libpython_the_fmu_does_not_load(host):
    proc = run(host, "--no-libpython", steps=5)
    assert proc.returncode == 2
    assert "undefined symbol" in proc.stderr and "Py" in proc.stderr


def test_a_python_host_releases_the_pythonfmu_states_at_exit(tmp_path):
    code = ("import qcfmu.cosim.master as c, qcfmu.fmu.teardown as x\n"
            "from qcfmu.core.road import RoadSpec\n"
            "c.simulate(RoadSpec(), stop_time=0.01)\n"
            "libs = x.pythonfmu_libraries()\n"
            "assert sorted(p.rsplit('/', 1)[1] for p in libs) == "
            "['QuarterCar.so', 'RoadProfile.so'], libs\n"
            "print('ok')\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0 and proc.stdout.strip() == "ok", proc.stderr

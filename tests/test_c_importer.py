"""A C program (tests/c/importer.c, built with gcc) imports both FMUs through dlopen.

It is the plainest FMI host there is: it preloads nothing, sets no PYTHONPATH and calls
nothing of qcfmu's, at any time.  The FMU binary (qcfmu's native loader,
src/qcfmu/fmu/loader/loader.c) finds a Python with numpy itself -- here the one this
test runs in, first as ``python3`` on PATH, then through ``QCFMU_PYTHON``.  Checked:
the results against the exact reference, a clean exit whether or not the instances are
freed (and under valgrind, also in a Python host), ten load-free-unload-load cycles in one
process, the car and the road instantiated from two threads at once, the host's signal
handlers and stdin left alone, a probe that hangs killed, and that a missing Python, numpy
or resource makes fmi2Instantiate fail with a message, not a crash.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from helpers import interruptible
from qcfmu import reference
from qcfmu.core.road import RoadSpec
from qcfmu.cosim.system import CAR_FMU, ROAD_FMU
from qcfmu.fmu.build import bundled_package

SOURCE = Path(__file__).resolve().parent / "c" / "importer.c"
SUPPRESSIONS = SOURCE.with_name("valgrind.supp")
STEPS, H = 800, 1e-3
COLUMNS = ("time", "z_h", "z_b", "z_s", "z_u", "a_h", "tire_deflection", "z_y")


def host_environment(**extra: str) -> dict:
    """The environment of a plain C host: no PYTHON* variables, no LD_PRELOAD; this
    test's Python (which has numpy) is the first ``python3`` on PATH."""
    env = {
        k: v
        for k, v in os.environ.items()
        if not k.startswith(("PYTHON", "QCFMU_")) and k != "LD_PRELOAD"
    }
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")
    env.update(extra)
    return env


@pytest.fixture(scope="module")
def host(tmp_path_factory):
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.fail("gcc not found: the C importer test needs a C compiler")
    tmp = tmp_path_factory.mktemp("c_importer")
    exe = tmp / "importer"
    subprocess.run(
        [
            gcc,
            "-std=c99",
            "-O1",
            "-Wall",
            "-Wextra",
            "-Werror",
            "-o",
            str(exe),
            str(SOURCE),
            "-ldl",
            "-lpthread",
        ],
        check=True,
        capture_output=True,
        text=True,
    )
    dirs = []
    for fmu in (CAR_FMU, ROAD_FMU):
        d = tmp / fmu.stem
        with zipfile.ZipFile(fmu) as zf:
            zf.extractall(d)
        dirs.append(d)
    return exe, dirs


def run(
    host, *options, steps=STEPS, env=None, car=None, road=None, wrapper=(), timeout=180, stdin=""
):
    exe, (car_dir, road_dir) = host
    return subprocess.run(
        [
            *wrapper,
            str(exe),
            str(car or car_dir),
            str(road or road_dir),
            str(steps),
            repr(H),
            *options,
        ],
        text=True,
        capture_output=True,
        **interruptible(env=env or host_environment(), timeout=timeout, input=stdin),
    )


def rows(proc, steps=STEPS) -> dict[str, np.ndarray]:
    data = np.loadtxt(proc.stdout.splitlines(), ndmin=2)
    assert data.shape == (steps + 1, len(COLUMNS))
    return dict(zip(COLUMNS, data.T))


def assert_clean(proc):
    assert proc.returncode == 0, proc.stderr
    assert "corrupted" not in proc.stderr and "free()" not in proc.stderr
    assert proc.stderr.rstrip().endswith("importer: done"), proc.stderr
    assert "importer: SIGINT action default" in proc.stderr  # Python's handlers not installed


@pytest.fixture(scope="module")
def measured_road_dir(measured_road_fmu, tmp_path_factory):
    """The road FMU of a measured profile (qcfmu road-fmu), extracted."""
    d = tmp_path_factory.mktemp("c_importer_measured") / measured_road_fmu.stem
    with zipfile.ZipFile(measured_road_fmu) as zf:
        zf.extractall(d)
    return d


@pytest.mark.subprocess
@pytest.mark.parametrize(
    "how, road",
    [
        ("python3 on PATH", "RoadProfile"),
        ("QCFMU_PYTHON", "RoadProfile"),
        ("python3 on PATH", "MyRoad"),
    ],
)
def test_both_fmus_run_in_a_c_host_and_match_the_reference(host, how, road, request):
    """Also the road FMU of a measured profile, left at its own default profile: the host
    sets only the speed and steps on a fixed 1 ms grid, so the samples' slope jumps fall
    inside steps, where the car holds the road's slope of the step's start: 2.5e-6 m
    (a_h 4e-4 m/s2) there, hence 1e-5 (1e-3) (a master that lands on the breakpoints, as qcfmu's does, is exact:
    tests/test_reference_roads.py)."""
    env = (
        host_environment()
        if how == "python3 on PATH"
        else host_environment(QCFMU_PYTHON=sys.executable, PATH="/usr/bin:/bin")
    )
    tol = 1e-6 if road == "RoadProfile" else 1e-5
    if road == "RoadProfile":
        proc, spec = run(host, env=env), RoadSpec()
    else:
        proc = run(
            host, "--profile", "0", env=env, road=request.getfixturevalue("measured_road_dir")
        )
        csv = str(request.getfixturevalue("measured_csv"))
        spec = RoadSpec(profile="profile", profile_file=csv, speed=10.0 / 3.6)
    assert_clean(proc)
    out = rows(proc)
    assert np.allclose(out["time"], H * np.arange(STEPS + 1), rtol=0, atol=1e-15)
    ref = reference.solve(spec, out["time"], {"C_s": 1500.0})  # the C_s the host sets
    for s in ("z_h", "z_b", "z_s", "z_u", "tire_deflection"):
        assert np.max(np.abs(out[s] - ref[s])) < tol, s  # ~3e-9 on the bump
    assert np.max(np.abs(out["z_y"] - ref["z_y"])) < 1e-12
    assert np.max(np.abs(out["a_h"] - ref["a_h"])) < 100 * tol  # [m/s2]
    assert np.max(np.abs(out["z_h"])) > 1e-3  # the bump was driven over
    # C_s really reached the car: the default damping gives a different head motion
    default = reference.solve(spec, out["time"])
    assert np.max(np.abs(out["z_h"] - default["z_h"])) > 1e-4


@pytest.mark.slow
@pytest.mark.subprocess
def test_twenty_runs_each_exit_cleanly(host):
    """Instances freed car first, road first, never freed, libraries dlclosed: 20 runs."""
    variants = [(), ("--free", "road-first"), ("--no-free",), ("--dlclose",)]
    for i in range(20):
        proc = run(host, *variants[i % len(variants)], steps=50)
        assert_clean(proc)


@pytest.mark.subprocess
def test_ten_load_free_unload_load_cycles_in_one_process(host):
    steps = 100
    proc = run(host, "--cycles", "10", steps=steps)
    assert_clean(proc)
    data = np.loadtxt(proc.stdout.splitlines(), ndmin=2)
    assert data.shape == (10 * (steps + 1), len(COLUMNS))
    blocks = data.reshape(10, steps + 1, len(COLUMNS))
    for block in blocks[1:]:
        assert np.array_equal(block, blocks[0])
    assert proc.stderr.count("importer: cycle") == 10
    single = rows(run(host, steps=steps), steps)
    assert np.array_equal(blocks[0][:, 1], single["z_h"])


@pytest.mark.subprocess
def test_the_fmu_libraries_stay_loaded_after_dlclose(host):
    """The loader is linked -z nodelete: a later dlopen finds the running interpreter."""
    proc = run(host, "--dlclose", steps=5)
    assert_clean(proc)
    assert "after dlclose: road still loaded, car still loaded" in proc.stderr


def assert_refused(proc, *needles):
    assert proc.returncode == 1, (proc.returncode, proc.stderr)  # not a signal
    assert "fmi2Instantiate of car failed" in proc.stderr
    assert "qcfmu FMU cannot be instantiated" in proc.stderr
    for needle in needles:
        assert needle in proc.stderr, proc.stderr


@pytest.mark.subprocess
def test_no_python_found_gives_null_and_a_message(host):
    proc = run(host, steps=5, env=host_environment(QCFMU_PYTHON="/nonexistent/python3"))
    assert_refused(proc, "/nonexistent/python3: cannot run it", "set QCFMU_PYTHON")


@pytest.mark.subprocess
def test_a_python_without_numpy_gives_null_and_a_message(host, tmp_path):
    venv = tmp_path / "bare"
    base = getattr(sys, "_base_executable", sys.executable)
    subprocess.run(
        [base, "-m", "venv", "--without-pip", str(venv)], check=True, capture_output=True
    )
    proc = run(host, steps=5, env=host_environment(QCFMU_PYTHON=str(venv / "bin" / "python")))
    assert_refused(proc, "has no numpy: ModuleNotFoundError", "install numpy>=1.24")


@pytest.mark.subprocess
def test_a_broken_resource_gives_null_and_a_message(host, tmp_path):
    _, (car, _) = host
    broken = tmp_path / "car"
    shutil.copytree(car, broken)
    package = bundled_package(CAR_FMU)
    (broken / "resources" / package / "core" / "car.py").write_text("def broken(:\n")
    proc = run(host, steps=5, car=broken)
    assert_refused(proc, "cannot be imported: SyntaxError")
    (broken / "resources" / "slavemodule.txt").unlink()
    proc = run(host, steps=5, car=broken)
    assert_refused(proc, "has no slavemodule.txt")


@pytest.mark.slow
@pytest.mark.subprocess
@pytest.mark.parametrize("options", [(), ("--no-free",)])
def test_valgrind_finds_no_invalid_access(host, options):
    valgrind = shutil.which("valgrind")
    if valgrind is None:
        pytest.fail("valgrind not found: install it (.ci/run does: apt-get install valgrind)")
    proc = run(
        host,
        *options,
        steps=20,
        timeout=900,
        wrapper=(valgrind, "--error-exitcode=99", f"--suppressions={SUPPRESSIONS}"),
    )
    assert proc.returncode == 0, proc.stderr
    assert "importer: done" in proc.stderr
    assert "Invalid read" not in proc.stderr and "Invalid write" not in proc.stderr
    assert "ERROR SUMMARY: 0 errors" in proc.stderr


PYTHON_HOST = """
import os, shutil, sys, tempfile, zipfile
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave
for fmu in sys.argv[2:]:
    d = tempfile.mkdtemp()
    zipfile.ZipFile(fmu).extractall(d)
    md = read_model_description(d)
    identifier = md.coSimulation.modelIdentifier
    if sys.argv[1] == "without the loader":  # pythonfmu's own library as the FMU's binary
        lib = os.path.join(d, "binaries", "linux64")
        shutil.copy(os.path.join(lib, "libpythonfmu-export.so"), os.path.join(lib, identifier + ".so"))
    s = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=identifier, instanceName="x")
    s.instantiate()
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    s.doStep(0.0, 1e-3)
    s.terminate()
print("host done")
"""


@pytest.mark.slow
@pytest.mark.subprocess
def test_a_python_host_exits_with_no_invalid_access(tmp_path):
    """The loader's exit handler releases pythonfmu's state in a Python host too (there is no
    host-side exit code): valgrind sees no invalid access at exit.  Without the loader (the
    control) it sees pythonfmu's use-after-free in finalizePythonInterpreter."""
    valgrind = shutil.which("valgrind")
    if valgrind is None:
        pytest.fail("valgrind not found: install it (.ci/run does: apt-get install valgrind)")
    script = tmp_path / "host.py"
    script.write_text(PYTHON_HOST)
    stderr = {}
    for how in ("with the loader", "without the loader"):
        proc = subprocess.run(
            [valgrind, f"--suppressions={SUPPRESSIONS}", sys.executable, str(script), how]
            + [str(CAR_FMU), str(ROAD_FMU)],
            capture_output=True,
            text=True,
            timeout=900,
            env={**os.environ, "PYTHONMALLOC": "malloc"},
        )
        assert proc.returncode == 0 and proc.stdout.strip() == "host done", proc.stderr
        stderr[how] = proc.stderr
    assert "Invalid read" not in stderr["with the loader"], stderr["with the loader"]
    assert "Invalid write" not in stderr["with the loader"]
    assert "Invalid read" in stderr["without the loader"]
    assert "finalizePythonInterpreter" in stderr["without the loader"]


@pytest.mark.slow
@pytest.mark.subprocess
def test_the_car_and_the_road_instantiated_from_two_threads_at_once(host):
    """Two different FMUs (two copies of the loader) instantiated by two threads released by
    a barrier: one interpreter is started, under the loader's process-wide lock; 20 fresh
    processes, each as a sequential instantiation gives."""
    sequential = run(host, steps=50)
    assert_clean(sequential)
    for _ in range(20):
        proc = run(host, "--parallel", steps=50)
        assert_clean(proc)
        assert proc.stdout == sequential.stdout


@pytest.mark.subprocess
def test_the_loaders_lock_is_one_per_process(host):
    """qcfmu_loader_lock_1 is a GNU unique symbol: one definition whatever FMU file."""
    _, (car, road) = host
    for d in (car, road):
        (binary,) = (d / "binaries" / "linux64").glob("[A-Z]*.so")
        table = subprocess.run(
            ["objdump", "-T", str(binary)], capture_output=True, text=True, check=True
        ).stdout
        (line,) = [ln for ln in table.splitlines() if ln.endswith(" qcfmu_loader_lock_1")]
        assert line.split()[1] == "u", line  # STB_GNU_UNIQUE


def fake_python(tmp_path, body: str) -> str:
    script = tmp_path / "python3"
    script.write_text("#!/bin/sh\n" + body)
    script.chmod(0o755)
    return str(script)


@pytest.mark.subprocess
def test_the_probe_reads_nothing_of_the_hosts_stdin(host, tmp_path):
    python = fake_python(
        tmp_path, 'if read line; then echo "read: $line"; else echo "stdin at its end"; fi\n'
    )
    proc = run(host, steps=5, env=host_environment(QCFMU_PYTHON=python), stdin="host input\n")
    assert_refused(proc, f"{python}: it does not run as Python 3 (stdin at its end)")
    assert "read: host input" not in proc.stderr


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except FileNotFoundError:
        return False
    return state != "Z"


@pytest.mark.subprocess
def test_a_probe_that_does_not_answer_is_killed_after_the_timeout(host, tmp_path):
    pids = tmp_path / "pids"
    python = fake_python(tmp_path, f"sleep 600 &\necho $$ $! > {pids}\nwait\n")
    env = host_environment(QCFMU_PYTHON=python, QCFMU_PYTHON_TIMEOUT="1")
    proc = run(host, steps=5, env=env, timeout=120)
    assert_refused(proc, f"{python}: no answer within 1 s (QCFMU_PYTHON_TIMEOUT), so it was killed")
    # its group too: SIGKILL cannot be caught, but on a loaded machine an orphan takes a
    # moment to be scheduled and die
    group = [int(pid) for pid in pids.read_text().split()]
    deadline = time.monotonic() + 10.0
    while any(_alive(pid) for pid in group) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not any(_alive(pid) for pid in group), group


@pytest.mark.subprocess
def test_the_interpreter_is_started_as_the_chosen_python(host, tmp_path):
    """A Python that prints as it starts (here a sitecustomize) is still understood, and the
    interpreter the loader starts is that Python, a virtual environment seen as one."""
    (tmp_path / "sitecustomize.py").write_text(
        'import sys\nprint("started:", sys.prefix, sys.executable, file=sys.stderr)\n'
    )
    env = host_environment(
        QCFMU_PYTHON=sys.executable, PYTHONPATH=str(tmp_path), PATH="/usr/bin:/bin"
    )
    proc = run(host, steps=5, env=env)
    assert_clean(proc)
    assert f"started: {sys.prefix} {sys.executable}" in proc.stderr


@pytest.mark.subprocess
def test_a_bad_probe_timeout_is_named(host):
    env = host_environment(QCFMU_PYTHON=sys.executable, QCFMU_PYTHON_TIMEOUT="soon")
    proc = run(host, steps=5, env=env)
    assert_refused(proc, "QCFMU_PYTHON_TIMEOUT=soon is not a number of seconds in (0, 3600]")


@pytest.mark.subprocess
def test_the_python_recorded_at_build_time_is_used(host, tmp_path, monkeypatch):
    from qcfmu.fmu.build import build_fmus

    monkeypatch.setenv("QCFMU_RECORD_PYTHON", sys.executable)
    car_fmu = next(p for p in build_fmus(tmp_path / "fmus") if p.stem == "QuarterCar")
    car = tmp_path / "car"
    with zipfile.ZipFile(car_fmu) as zf:
        zf.extractall(car)
    assert (car / "resources" / "qcfmu_python.txt").read_text().strip() == str(
        Path(sys.executable).absolute()
    )
    env = host_environment(PATH="/nonexistent")  # no python3 on PATH at all
    assert_clean(run(host, steps=5, car=car, env=env))

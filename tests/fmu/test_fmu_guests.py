"""The FMUs are good guests of a Python host: their own code, and the host's imports untouched.

Each FMU bundles its code under a package of its own (qcfmu.fmu.build.package_name: the model
identifier and a digest of the bundled files), so FMUs -- and two builds of one FMU -- never
share a module; pythonfmu's files are inside that package, so the host's ``import pythonfmu``
stays its own; and the resources folder pythonfmu puts on ``sys.path`` is taken off again
(qcfmu.fmu.slave.leave_sys_path).  The hosts run in child processes (tests/fmu/guest_host.py),
each a clean interpreter.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from helpers import OK
from qcfmu.core.parameters import CAR_PARAMETERS
from qcfmu.fmu import build
from qcfmu.fmu.interface import QUARTER_CAR
from qcfmu.fmu.slave import leave_sys_path

HOST = Path(__file__).with_name("guest_host.py")
FMUS = {name: build.DEFAULT_DEST / f"{name}.fmu" for name in build.FMUS}
C_S = next(p.default for p in CAR_PARAMETERS if p.name == "C_s")
MARKED_C_S = 1234.5


def extract(fmu: Path, folder: Path) -> Path:
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(folder)
    return folder.resolve()


def host(mode: str, *dirs: Path) -> dict:
    proc = subprocess.run(
        [sys.executable, str(HOST), mode, *map(str, dirs)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.splitlines()[-1])


@pytest.fixture(scope="module")
def marked_car(tmp_path_factory) -> Path:
    """QuarterCar.fmu built from a copy of the source whose C_s default is MARKED_C_S."""
    tmp = tmp_path_factory.mktemp("marked")
    src = tmp / "qcfmu"
    shutil.copytree(build.PACKAGE_DIR, src, ignore=shutil.ignore_patterns("__pycache__", "fmus"))
    parameters = src / "core" / "parameters.py"
    text, n = re.subn(
        rf'("C_s", ){re.escape(repr(C_S))},', rf"\g<1>{MARKED_C_S!r},", parameters.read_text()
    )
    assert n == 1, "the C_s default is not where the marker expects it"
    parameters.write_text(text)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(build, "PACKAGE_DIR", src)
        mp.setattr(build, "FMU_SRC_DIR", src / "fmu")
        return build.build_one("QuarterCar", tmp / "out")


def test_every_fmu_bundles_its_code_under_a_package_of_its_own():
    packages = {name: build.bundled_package(path) for name, path in FMUS.items()}
    assert len(set(packages.values())) == len(packages)
    for name, package in packages.items():
        assert re.fullmatch(rf"qcfmu_{name.lower()}_[0-9a-f]{{8}}", package), package
        with zipfile.ZipFile(FMUS[name]) as zf:
            names = zf.namelist()
            entry = zf.read(f"resources/{package}_entry.py").decode()
        tops = {n.split("/")[1] for n in names if n.startswith("resources/")}
        assert tops == {
            package,
            f"{package}_entry.py",
            "slavemodule.txt",
            "requirements.txt",
        }, tops
        assert f"resources/{package}/pythonfmu/fmi2slave.py" in names  # pythonfmu: inside
        assert build.PLACEHOLDER not in entry


def test_a_source_change_gives_a_new_package_name(marked_car):
    assert build.bundled_package(marked_car) != build.bundled_package(FMUS["QuarterCar"])
    assert build.bundled_package(marked_car).startswith("qcfmu_quartercar_")


@pytest.mark.subprocess
def test_two_builds_of_the_car_run_their_own_code_side_by_side(marked_car, tmp_path):
    committed = extract(FMUS["QuarterCar"], tmp_path / "committed")
    marked = extract(marked_car, tmp_path / "marked")
    report = host("later", committed, marked)
    c_s = [v.name for v in QUARTER_CAR if v.kind == "Real"].index("C_s")
    assert report["values"]["committed"][c_s] == C_S
    assert report["values"]["marked"][c_s] == MARKED_C_S  # its own core/parameters.py
    for folder, fmu in ((committed, FMUS["QuarterCar"]), (marked, marked_car)):
        package = build.bundled_package(fmu)
        mine = report["modules"][str(folder)]
        assert f"{package}.core.car" in mine and f"{package}.core.parameters" in mine
        assert {m.split(".")[0] for m in mine} == {package, f"{package}_entry"}


@pytest.mark.subprocess
def test_the_road_runs_its_own_core_road(tmp_path):
    dirs = {name: extract(path, tmp_path / name) for name, path in FMUS.items()}
    report = host("later", *dirs.values())
    for name, folder in dirs.items():
        package = build.bundled_package(FMUS[name])
        mine = report["modules"][str(folder)]
        assert {m.split(".")[0] for m in mine} == {package, f"{package}_entry"}, name
        assert f"{package}.core.road" in mine, name  # each imported the road module itself
    road = build.bundled_package(FMUS["RoadProfile"])
    assert f"{road}.qcfmu_roadprofile" in report["modules"][str(dirs["RoadProfile"])]


@pytest.mark.subprocess
@pytest.mark.parametrize("mode", ["imported", "later"])
def test_a_python_host_keeps_its_imports_and_its_sys_path(tmp_path, mode):
    """Before, during (instantiated, stepped, reset) and after (freed): the host's sys.path,
    and its own pythonfmu and numpy, whether it imported them before the FMUs or not."""
    dirs = [extract(path, tmp_path / name) for name, path in FMUS.items()]
    report = host(mode, *dirs)
    before = report["paths"].pop("before")
    assert len(report["paths"]) == 4 * len(dirs)
    for stage, path in report["paths"].items():
        assert path == before, stage
    site = Path(sys.executable).parent.parent  # the environment the host runs in
    for module in ("pythonfmu", "numpy"):
        origin = Path(report[module])
        assert not any(origin.is_relative_to(d) for d in dirs), (module, origin)
        assert origin.is_relative_to(site.resolve()) or "site-packages" in origin.parts, origin
    assert report["same_pythonfmu"]
    for d in dirs:
        assert not any(
            m == "pythonfmu" or m.startswith("pythonfmu.") for m in report["modules"][str(d)]
        )


def test_a_process_that_runs_an_fmu_builds_the_same_fmu_again(raw_car, tmp_path):
    """The build imports the staged code under the FMU's package name, which the running
    FMU has too: it puts the running modules aside and back, and builds the same bytes."""
    assert raw_car.call("fmi2Reset") == OK
    package = build.bundled_package(FMUS["QuarterCar"])
    running = {n: m for n, m in sys.modules.items() if n.split(".")[0] == package}
    assert f"{package}.core.car" in running
    assert build.build_one("QuarterCar", tmp_path).read_bytes() == FMUS["QuarterCar"].read_bytes()
    assert all(sys.modules[n] is m for n, m in running.items())
    assert raw_car.call("fmi2Reset") == OK


def test_leave_sys_path_takes_off_only_the_folder_of_its_entry(tmp_path):
    folders = []
    for name, entry in (("a", "x_entry"), ("b", "y_entry"), ("c", "y_entry")):
        folder = tmp_path / name
        folder.mkdir()
        (folder / "slavemodule.txt").write_text(entry)
        folders.append(str(folder))
    path = ["/nonexistent", folders[0], str(tmp_path), folders[1], folders[2]]
    assert leave_sys_path("y_entry", path)
    assert path == ["/nonexistent", folders[0], str(tmp_path), folders[2]]  # the first only
    assert not leave_sys_path("z_entry", path)
    assert path == ["/nonexistent", folders[0], str(tmp_path), folders[2]]


def test_leave_sys_path_takes_off_its_folder_when_another_thread_inserts_one_meanwhile(
    tmp_path, monkeypatch
):
    """Reading slavemodule.txt lets another thread run: here another FMU's instantiation puts
    its folder first while the car's entry reads its own; the car's folder goes, the other
    FMU's stays (an index found before the read would take off the other one)."""
    import builtins

    from qcfmu.fmu import slave

    car, road = tmp_path / "car", tmp_path / "road"
    for folder, entry in ((car, "car_entry"), (road, "road_entry")):
        folder.mkdir()
        (folder / "slavemodule.txt").write_text(entry)
    path = [str(car), "/nonexistent"]

    def read_while_road_is_inserted(name, *args, **kw):
        if name == str(car / "slavemodule.txt") and str(road) not in path:
            path.insert(0, str(road))  # the other thread's pythonfmu, during this read
        return builtins.open(name, *args, **kw)

    monkeypatch.setattr(slave, "open", read_while_road_is_inserted, raising=False)
    assert leave_sys_path("car_entry", path)
    assert path == [str(road), "/nonexistent"]

"""The installable package: the wheel carries the FMUs, and an installed qcfmu runs anywhere.

Builds the wheel of this checkout (pip, with its build isolation), installs it without
dependencies into a target folder (the dependencies are this interpreter's), and runs the
installed qcfmu from another folder: ``simulate`` finds its FMUs as package data, ``--version``
reads the distribution's version, and ``build`` refuses to write into the installed package.
"""

from __future__ import annotations

import csv
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

import qcfmu
from qcfmu.cosim import system

ROOT = Path(__file__).resolve().parents[1]


def _run(args, cwd, env, check=True):
    r = subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True, timeout=600)
    if check:
        assert r.returncode == 0, (args, r.stdout[-2000:], r.stderr[-3000:])
    return r


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(the wheel, a target folder holding the installed package, an environment using it)."""
    base = tmp_path_factory.mktemp("packaging")
    env = {**os.environ, "PIP_DISABLE_PIP_VERSION_CHECK": "1"}
    _run([sys.executable, "-m", "pip", "wheel", str(ROOT), "--no-deps", "-q", "-w",
          str(base / "wheel")], base, env)
    (wheel,) = (base / "wheel").glob("qcfmu-*.whl")
    target = base / "site"
    _run([sys.executable, "-m", "pip", "install", "--no-deps", "--no-index", "-q", "--target",
          str(target), str(wheel)], base, env)
    env["PYTHONPATH"] = str(target)
    return wheel, target, env


@pytest.mark.slow
@pytest.mark.subprocess
def test_the_wheel_holds_the_fmus_and_the_ssp(installed):
    wheel, _, _ = installed
    with zipfile.ZipFile(wheel) as zf:
        names = set(zf.namelist())
        for name in (system.CAR.fmu, system.ROAD.fmu, "QuarterCarOnBump.ssp"):
            assert f"qcfmu/fmus/{name}" in names
            assert zf.read(f"qcfmu/fmus/{name}") == (ROOT / "fmus" / name).read_bytes()
        assert "qcfmu/fmu/loader/loader.c" in names
        entry_points = next(n for n in names if n.endswith(".dist-info/entry_points.txt"))
        assert "qcfmu = qcfmu.cli.app:main" in zf.read(entry_points).decode()


@pytest.mark.slow
@pytest.mark.subprocess
def test_installed_qcfmu_simulates_from_another_folder(installed, tmp_path):
    _, target, env = installed
    where = _run([sys.executable, "-c", "from qcfmu.cosim import system; print(system.CAR_FMU)"],
                 tmp_path, env).stdout.strip()
    assert Path(where) == target / "qcfmu" / "fmus" / system.CAR.fmu    # not the checkout's
    _run([sys.executable, "-m", "qcfmu", "simulate", "--out", "s.csv"], tmp_path, env)
    with open(tmp_path / "s.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) > 1000 and max(abs(float(r["z_h"])) for r in rows) > 1e-3


@pytest.mark.slow
@pytest.mark.subprocess
def test_installed_version_is_the_distributions(installed, tmp_path):
    _, _, env = installed
    out = _run([sys.executable, "-m", "qcfmu", "--version"], tmp_path, env).stdout
    assert out.strip() == f"qcfmu {qcfmu.__version__}"
    pyproject = (ROOT / "pyproject.toml").read_text()
    assert f'\nversion = "{qcfmu.__version__}"\n' in pyproject


@pytest.mark.slow
@pytest.mark.subprocess
def test_installed_build_needs_a_destination(installed, tmp_path):
    _, target, env = installed
    r = _run([sys.executable, "-m", "qcfmu", "build"], tmp_path, env, check=False)
    assert r.returncode == 2
    assert "qcfmu build: error:" in r.stderr and "--dest DIR" in r.stderr
    assert "not from a source checkout" in r.stderr
    assert sorted(p.name for p in (target / "qcfmu" / "fmus").iterdir()) == [
        "QuarterCar.fmu", "QuarterCarOnBump.ssp", "RoadProfile.fmu"]


def test_version_is_the_metadatas(capsys):
    from importlib.metadata import version

    from qcfmu.cli.app import main

    assert qcfmu.__version__ == version("qcfmu")
    with pytest.raises(SystemExit) as exit_:
        main(["--version"])
    assert exit_.value.code == 0 and capsys.readouterr().out == f"qcfmu {qcfmu.__version__}\n"


def test_build_without_destination_outside_a_checkout_is_refused(monkeypatch):
    from qcfmu.cosim import artefacts
    from qcfmu.fmu import build

    assert build.DEFAULT_DEST == ROOT / "fmus"             # this is a checkout
    monkeypatch.setattr(build, "DEFAULT_DEST", None)       # as when installed
    with pytest.raises(ValueError, match=r"not from a source checkout.*--dest DIR"):
        artefacts.build_all()

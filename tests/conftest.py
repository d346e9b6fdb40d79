"""Fixtures shared by the test modules, and the test run's own temporary folder."""

from __future__ import annotations

import os
import shutil
import tempfile

import pytest

_SANDBOX: str | None = None


def pytest_configure(config):
    """Give the run (and every child process it starts) a temporary folder of its own.

    Some tests leave files there by design or because a third-party host does (a SIGKILLed
    study cannot clean up; Ecos never removes what it extracts); the folder is removed at the
    end, so the README's test command leaves nothing in the temporary folder.  What qcfmu
    itself must clean up is tested in tests/cosim/test_scratch.py.
    """
    global _SANDBOX
    if _SANDBOX is None and not hasattr(config, "workerinput"):
        _SANDBOX = tempfile.mkdtemp(prefix="qcfmu-tests-")
        os.environ["TMPDIR"] = _SANDBOX
        tempfile.tempdir = None  # gettempdir() reads TMPDIR again


def pytest_unconfigure(config):
    """Remove the run's temporary folder.  multiprocessing removes its own folder in there
    (``pymp-*``) at exit, so the last of the folder goes after it."""
    global _SANDBOX
    if _SANDBOX is None:
        return
    import multiprocessing
    import multiprocessing.util

    own = multiprocessing.current_process()._config.get("tempdir")
    for entry in os.scandir(_SANDBOX):
        if entry.path != own:
            shutil.rmtree(entry.path, ignore_errors=True) if entry.is_dir(
                follow_symlinks=False
            ) else os.unlink(entry.path)
    if own and os.path.dirname(own) == _SANDBOX:
        multiprocessing.util.Finalize(
            None, shutil.rmtree, args=(_SANDBOX,), kwargs={"ignore_errors": True}, exitpriority=-101
        )
    else:
        shutil.rmtree(_SANDBOX, ignore_errors=True)
    _SANDBOX = None


@pytest.fixture
def count_cases(monkeypatch):
    """``count_cases()`` starts counting the cases ``studies.evaluate_case`` computes.

    It returns the list the keys of the computed cases are appended to.
    """
    from qcfmu.studies import cases as studies

    def start():
        calls = []
        real = studies.evaluate_case

        def counted(case):
            calls.append(case.key)
            return real(case)

        monkeypatch.setattr(studies, "evaluate_case", counted)
        return calls

    return start


@pytest.fixture(scope="module")
def raw_car(request):
    """QuarterCar.fmu driven through the raw FMI 2 functions (helpers.RawFmu), one per module."""
    from helpers import CAR_VR, RawFmu
    from qcfmu.cosim.system import CAR_FMU

    fmu = RawFmu(CAR_FMU, f"car_{request.module.__name__.rsplit('.', 1)[-1]}", CAR_VR)
    yield fmu
    fmu.close()


@pytest.fixture(scope="module")
def raw_road(request):
    """RoadProfile.fmu driven through the raw FMI 2 functions (helpers.RawFmu), one per module."""
    from helpers import ROAD_VR, RawFmu
    from qcfmu.cosim.system import ROAD_FMU

    fmu = RawFmu(ROAD_FMU, f"road_{request.module.__name__.rsplit('.', 1)[-1]}", ROAD_VR)
    yield fmu
    fmu.close()


@pytest.fixture(scope="session")
def measured_csv(tmp_path_factory):
    """A seeded measured profile CSV (helpers.write_measured_profile), one per run."""
    from helpers import write_measured_profile

    path = tmp_path_factory.mktemp("measured") / "measured.csv"
    write_measured_profile(path)
    return path


@pytest.fixture(scope="session")
def measured_road_fmu(measured_csv, tmp_path_factory):
    """MyRoad.fmu: the road FMU ``qcfmu road-fmu`` makes of ``measured_csv``, one per run."""
    from qcfmu.fmu.build import build_road_fmu

    return build_road_fmu(measured_csv, tmp_path_factory.mktemp("road_fmu") / "MyRoad.fmu")

"""Fixtures shared by the test modules."""

from __future__ import annotations

import pytest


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
    from qcfmu.cosim.master import CAR_FMU

    fmu = RawFmu(CAR_FMU, f"car_{request.module.__name__.rsplit('.', 1)[-1]}", CAR_VR)
    yield fmu
    fmu.close()


@pytest.fixture(scope="module")
def raw_road(request):
    """RoadProfile.fmu driven through the raw FMI 2 functions (helpers.RawFmu), one per module."""
    from helpers import ROAD_VR, RawFmu
    from qcfmu.cosim.master import ROAD_FMU

    fmu = RawFmu(ROAD_FMU, f"road_{request.module.__name__.rsplit('.', 1)[-1]}", ROAD_VR)
    yield fmu
    fmu.close()

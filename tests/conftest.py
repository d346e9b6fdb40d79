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

"""``qcfmu validate``'s hardware cases: every piecewise-linear link switching, the
co-simulation against the exact reference with the links (docs/hardware.md)."""

from __future__ import annotations

import pytest

from qcfmu import reference, validate
from qcfmu.core.parameters import car_parameters, nonlinear_links


@pytest.mark.parametrize("quick", [True, False])
def test_the_case_list_has_every_link_switching(quick):
    cases = validate.default_cases(quick)
    hardware = validate.hardware_cases(quick)
    assert hardware and all(c in cases for c in hardware)
    paper = car_parameters()
    on = [set(nonlinear_links(car_parameters(c.params))) for c in hardware]
    assert not nonlinear_links(paper)
    assert any(len(links) == 4 for links in on), on  # all four links in one case


def test_hardware_case_matches_the_reference_to_1e_6_m_at_1_ms():
    (case,) = validate.hardware_cases(quick=True)
    report = validate.run_validation(cases=[case], progress=False)
    (r,) = report.results
    assert report.passed and r.passed, r.failures
    assert report.comm_step == 1e-3
    assert validate._max_displacement_error(r) <= 1e-6
    assert max(r.max_error[s] for s in validate.DISPLACEMENTS) <= 1e-6
    assert set(r.switches) == {"tire", "seat_cushion", "damper", "bump_stops"}
    assert "switches: " in report.text() and report.to_dict()["cases"][0]["switches"]
    assert " events  yes" in report.text()  # no order study across the switches


def test_a_reference_without_the_links_fails_the_hardware_case(monkeypatch):
    solve = reference.solve

    def linear(road, times, params=None, progress=None):
        paper = car_parameters()
        p = {**car_parameters(params), **{k: paper[k] for k in validate.ALL_LINKS}}
        return solve(road, times, p, progress)

    monkeypatch.setattr(reference, "solve", linear)
    (case,) = validate.hardware_cases(quick=True)
    r, _, _ = validate.validate_case(case)
    assert not r.passed
    assert any("max |error| of z_" in f for f in r.failures)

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


def test_a_case_that_cannot_run_fails_in_the_report_and_the_others_go_on(monkeypatch):
    """Each case is a task (validate.CaseTask): an error or a dead worker is that case's
    failure in the report, the other cases are validated as usual."""
    from qcfmu.core.road import RoadSpec

    good = validate.Case("bump L=1 m 10 km/h", RoadSpec.from_kmh(10.0))
    bad = validate.Case("bump L=2 m 10 km/h", RoadSpec.from_kmh(10.0, length=2.0))
    run = validate.validate_case

    def broken(case, *a, **kw):
        if case is bad:
            raise RuntimeError("the FMU said no")
        return run(case, *a, **kw)

    monkeypatch.setattr(validate, "validate_case", broken)
    with validate.Validation(cases=[good, bad, good], cases_closed=False) as v:
        tasks = v.tasks()
        outcomes = [t.evaluate() for t in tasks[:2]] + [tasks[2].lost("the worker died")]
        report = v.gather(outcomes)
    assert [r.passed for r in report.results] == [True, False, False]
    assert report.results[1].failures == ["RuntimeError: the FMU said no"]
    assert report.results[2].failures == ["the worker died"]
    text = report.text()
    assert "FAIL: RuntimeError: the FMU said no" in text and text.endswith("FAILED")
    assert not report.passed and len(report.to_dict()["cases"]) == 3
    with pytest.raises(RuntimeError, match="said no"):  # run() itself raises (qcfmu validate)
        tasks[1].run()


def test_the_coarse_step_rule_is_validated_on_its_fastest_bump():
    """The validation's cases include the fastest bump the studies run at 2 ms (v / L = 15 km/h
    per m), and a 2 ms error above 1e-7 m on such a case fails it."""
    from qcfmu.core.parameters import COARSE_STEP, study_step

    cases = validate.default_cases()
    coarse = [c for c in cases if validate.coarse_step_applies(c)]
    rates = [c.road.speed_kmh / c.road.length for c in coarse]
    assert max(rates) == pytest.approx(15.0)
    assert study_step("bump", 15.0, 1.0, {}) == COARSE_STEP
    assert study_step("bump", 15.1, 1.0, {}) == study_step("iso8608", 10.0, 1.0, {}) == 1e-3
    assert study_step("bump", 10.0, 1.0, car_parameters({"damper": "bilinear"})) == 1e-3
    slow_links = validate.Case("links 10 km/h", validate._bump(10.0), validate.ALL_LINKS)
    assert not validate.coarse_step_applies(slow_links)  # the options as the user writes them
    linear, linked = (
        validate.CaseTask(c, 1e-3, (), "fmpy", ()).cost
        for c in (validate.Case("linear", validate._bump(10.0), smooth=False), slow_links)
    )
    assert linked == pytest.approx(linear * validate.SWITCHING_COST)
    fastest = coarse[rates.index(max(rates))]
    r, _, _ = validate.validate_case(fastest)
    assert r.passed and r.orders[COARSE_STEP] <= validate.TOL_COARSE
    lowered = pytest.MonkeyPatch()
    lowered.setattr(validate, "TOL_COARSE", r.orders[COARSE_STEP] / 2)
    try:
        r2, _, _ = validate.validate_case(fastest)
    finally:
        lowered.undo()
    assert not r2.passed and "the studies' 2 ms step" in r2.failures[0]


def test_the_order_study_reads_a_coarser_grid_s_reference_off_a_finer_solved_one(monkeypatch):
    """Solved on the comm step's grid and the finest; 2 ms and 4 ms read off the 1 ms grid,
    0.75 ms (no subset of a solved grid) solved on its own: the same values as solving."""
    import numpy as np

    from qcfmu.core.road import RoadSpec
    from qcfmu.results import Result

    case = validate.Case("bump", RoadSpec.from_kmh(20.0, length=1.0))
    sims = {
        h: Result(np.arange(round(1.2 / h) + 1) * h, {}) for h in (4e-3, 2e-3, 1e-3, 7.5e-4, 5e-4)
    }
    solved = []
    solve = reference.solve
    monkeypatch.setattr(
        reference, "solve", lambda road, t, p: solved.append(t.size) or solve(road, t, p)
    )
    refs = validate._references(case, sims, 1e-3)
    assert sorted(solved) == sorted(sims[h].time.size for h in (1e-3, 7.5e-4, 5e-4))
    for h, sim in sims.items():
        direct = solve(case.road, sim.time, case.params)
        assert refs[h].time.size == sim.time.size
        assert np.max(np.abs(refs[h].time - sim.time)) <= 1e-12
        for k in validate.DISPLACEMENTS:
            assert np.max(np.abs(refs[h][k] - direct[k])) <= 1e-14, (h, k)

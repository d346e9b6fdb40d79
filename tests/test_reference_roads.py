"""The two FMUs against the exact reference on the measured profile and the obstacles.

The reference builds its own road pieces (ramps, scipy's CubicSpline, the hump's arc as
polynomials equal to it to rounding) and integrates them exactly; the FMUs step at 1 ms,
landing on every breakpoint.  On piecewise-linear roads the car's second-order hold is
exact; on the cubic spline and the arc its error grows as h^3 times the road's jerk.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from helpers import max_error
from qcfmu import reference
from qcfmu.core.road import RoadSpec
from qcfmu.cosim.master import simulate

ROADS_MD = Path(__file__).resolve().parents[1] / "docs" / "roads.md"
SIGNALS = ("z_h", "z_b", "z_s", "z_u", "z_y", "tire_deflection")


def measured(csv, interpolation, kmh=36.0):
    return RoadSpec.from_kmh(
        kmh, profile="profile", profile_file=str(csv), interpolation=interpolation
    )


@pytest.mark.parametrize("interpolation, tol", [("linear", 1e-12), ("cubic", 1e-6)])
def test_a_measured_profile_through_the_two_fmus_matches_the_reference(
    measured_csv, interpolation, tol
):
    road = measured(measured_csv, interpolation)
    res = simulate(road)  # 1 ms
    ref = reference.solve(road, res.time)
    assert max_error(res, ref, SIGNALS) < tol  # linear ~3e-14 m, cubic ~3e-7 m
    assert max_error(res, ref, ("v_y",)) < 1e-9
    assert np.max(np.abs(res["z_s"])) > 1e-3  # the car felt the road


def test_the_cubic_profiles_error_falls_as_the_cube_of_the_step(measured_csv):
    road = measured(measured_csv, "cubic", kmh=60.0)
    errors = []
    for h in (1e-3, 5e-4):
        res = simulate(road, comm_step=h)
        errors.append(max_error(res, reference.solve(road, res.time), SIGNALS))
    assert errors[1] < errors[0] / 6  # third order: 1/8 (measured 2e-6 -> 1.2e-7)


@pytest.mark.parametrize(
    "road",
    [
        RoadSpec.from_kmh(20.0, profile="hump"),
        RoadSpec.from_kmh(30.0, profile="hump", height=0.1),
        RoadSpec.from_kmh(30.0, profile="table"),
        RoadSpec.from_kmh(25.0, profile="cushion"),
    ],
    ids=lambda r: f"{r.profile}-{r.height:g}m-{r.speed_kmh:g}kmh",
)
def test_the_obstacles_through_the_two_fmus_match_the_reference(road):
    res = simulate(road)
    ref = reference.solve(road, res.time)
    assert max_error(res, ref, SIGNALS) < 1e-9  # hump ~5e-11 m, table/cushion ~1e-13 m
    assert np.max(np.abs(ref["z_y"])) == pytest.approx(road.height, abs=1e-9)


def test_the_references_road_is_its_own_yet_the_same(measured_csv):
    """The reference's pieces (scipy's spline) give the road FMU's z_y, v_y, a_y."""
    from qcfmu.core.road import Road

    road = measured(measured_csv, "cubic")
    t = np.linspace(0.0, road.default_stop_time, 7001)
    ref = reference.solve(road, t)
    z, v, a = Road(road).evaluate(t)
    assert np.max(np.abs(ref["z_y"] - z)) < 1e-13
    assert np.max(np.abs(ref["v_y"] - v)) < 1e-10
    assert np.max(np.abs(ref["a_y"] - a)) < 1e-6 * np.max(np.abs(a))


def test_the_reference_takes_only_the_road_spec_and_the_samples_from_the_road_code():
    """From qcfmu.core it imports the RoadSpec (the input) and nothing that evaluates a road:
    not core.road's pieces or Road, not core.spline (the FMU's spline)."""
    import ast
    from pathlib import Path

    tree = ast.parse(Path(reference.__file__).read_text())
    imported = {
        (n.module, a.name)
        for n in ast.walk(tree)
        if isinstance(n, ast.ImportFrom) and (n.module or "").startswith("qcfmu.core")
        for a in n.names
    }
    assert {name for module, name in imported if module == "qcfmu.core.road"} == {"RoadSpec"}
    assert not any("spline" in module or "spline" in name for module, name in imported)


def test_validate_has_the_measured_profile_the_hump_and_the_table(tmp_path):
    from qcfmu import validate

    cases = validate.profile_cases(tmp_path)
    first = (tmp_path / "validation_profile.csv").read_bytes()
    assert validate.profile_cases(tmp_path) and (
        (tmp_path / "validation_profile.csv").read_bytes() == first  # the same file every time
    )
    assert [c.road.interpolation for c in cases] == ["linear", "cubic"]
    report = validate.run_validation(cases=cases, quick=True, progress=False, cases_closed=False)
    assert report.passed, report.text()
    # docs/roads.md quotes these errors at 1 ms
    quoted = re.search(r"linear profile ([\d.e-]+) m, cubic ([\d.e-]+) m", ROADS_MD.read_text())
    for res, said in zip(report.results, map(float, quoted.groups())):
        err = max(res.max_error[s] for s in validate.DISPLACEMENTS)
        assert err < said * 3, (res.case.name, err, said)
    assert err > said / 2  # the last, cubic: the hold's h^3 term (the linear one is rounding)
    names = [c.name for c in validate.default_cases()]
    assert any(n.startswith("round-top hump") for n in names)
    assert any(n.startswith("speed table") for n in names)


def test_the_studies_and_the_optimisers_load_case_take_the_same_profile(measured_csv):
    """One road path: a study case's road and the optimiser's load case are the RoadSpec
    the road options give, and their runs are the co-simulation of ``simulate``."""
    import argparse

    from qcfmu.cli import optimize as optimize_cli
    from qcfmu.cli import study as study_cli
    from qcfmu.studies import cases as studies

    road = measured(measured_csv, "cubic", kmh=30.0)
    spec = studies.make_spec(
        "speed",
        (1.0,),
        (30.0,),
        road_options={
            "profile": "profile",
            "profile_file": str(measured_csv),
            "interpolation": "cubic",
        },
    )
    (case,) = spec.cases()
    assert case.road() == road
    two = studies.make_spec("speed", (1.0, 2.0), (30.0,), road_options=dict(spec.road_options))
    assert [c.length for c in two.cases()] == [road.length]  # one length: the samples'
    assert spec.settings()["road_options"]["profile_sha256"] == road.profile_sha256
    row = studies.evaluate_case(case)
    res = simulate(road)
    from qcfmu import metrics

    assert row["max_abs_z_h"] == metrics.ride_metrics(res)["max_abs_z_h"]
    # the command lines' road options build the same RoadSpec
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers(dest="command")
    study_cli.register(sub)
    optimize_cli.register(sub)
    profile = ["--road", "profile", "--profile", str(measured_csv), "--interpolation", "cubic"]
    args = parser.parse_args(["study", "speed", *profile, "--speeds", "30", "--lengths", "1"])
    (from_cli,) = study_cli.specs_from_args(args, ("speed",))
    assert from_cli.cases()[0].road() == road
    args = parser.parse_args(["optimize", *profile, "--speed-kmh", "30"])
    assert optimize_cli._road_case(args).road == road

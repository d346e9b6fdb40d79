"""Plausibility warnings: a car no one builds (a unit slip, mostly) warns once on stderr
with its values and a hint at units; the results are those of the car as given."""

from __future__ import annotations

from pathlib import Path

import pytest

from qcfmu import reference
from qcfmu.cli import app as cli
from qcfmu.cli.app import build_parser
from qcfmu.cli.options import warn_if_implausible
from qcfmu.core.road import RoadSpec
from qcfmu.results import read_csv


def _warnings(err: str) -> list[str]:
    return [line for line in err.splitlines() if ": warning: implausible car" in line]


def test_the_check_and_its_limits():
    assert reference.BODY_FREQUENCY_RANGE == (0.5, 3.0)
    assert reference.MAX_STATIC_DEFLECTION == 0.5
    assert reference.implausibility() is None  # the paper's car: 1.19 Hz, 0.15 m
    why = reference.implausibility({"K_s": 20.0})
    f, d = reference.body_frequency({"K_s": 20.0}), reference.static_deflection({"K_s": 20.0})
    assert f < 0.5 and d > 0.5
    assert why == (
        f"a body mode of {f:.3g} Hz (a car's: 0.5-3 Hz) and a static suspension deflection "
        f"of {d:.4g} m (a car's: at most 0.5 m)"
    )
    stiff = reference.implausibility({"K_s": 5e5})  # body mode above 3 Hz
    assert stiff.startswith("a body mode of 3.9") and "deflection" not in stiff
    sag = reference.implausibility({"K_s": 6000.0, "K_t": 1e6})  # 0.50 m, 0.69 Hz: fine
    assert sag is None
    text = reference.plausibility_warning([{"K_s": 20.0}, {}, {"K_s": 20.0}])
    assert text.count("K_s = 20 N/m gives") == 1  # each car once
    assert "K_s is in N/m" in text and "20 kN/m is K_s = 20000" in text
    assert reference.plausibility_warning([{}, {"K_s": 15000.0}]) is None


@pytest.mark.parametrize(
    "argv",
    [
        ["reference", "--param", "K_s=20"],
        ["simulate", "--param", "K_s=20"],
        ["study", "speed", "--param", "K_s=20"],
        ["study", "damping", "--stiffnesses", "2.5"],
        ["study", "roughness", "--param", "K_s=20"],
        ["study", "control", "--param", "K_s=20"],
        ["seat", "--param", "K_s=20"],
        ["paper", "--param", "K_s=20"],
        ["paper", "--stiffnesses", "2.5,20000"],
        ["optimize", "--param", "K_s=20"],
        ["modes", "--param", "K_s=20"],
        ["frf", "--param", "K_s=20"],
    ],
)
def test_every_command_catches_the_unit_slip(argv, capsys):
    args = build_parser().parse_args(argv)
    text = warn_if_implausible(args, "x")
    k = "2.5" if "2.5" in " ".join(argv) else "20"
    assert text and f"K_s = {k} N/m gives a body mode of" in text
    assert f"{k} kN/m is K_s = {float(k) * 1000:g}" in text
    assert _warnings(capsys.readouterr().err) == [f"qcfmu x: warning: {text}"]


@pytest.mark.parametrize(
    "argv",
    [
        ["reference"],
        ["simulate"],
        ["study", "speed"],
        ["study", "damping"],  # the paper's springs: the report's springs section says what
        ["study", "roughness"],
        ["study", "control"],
        ["paper"],
        ["optimize"],
        ["modes"],
        ["seat"],
        ["study", "damping", "--stiffnesses", "2500,20000", "--param", "M_s=250"],
    ],
)
def test_no_warning_for_the_defaults(argv, capsys):
    assert warn_if_implausible(build_parser().parse_args(argv), "x") is None
    assert capsys.readouterr().err == ""


def test_a_run_warns_once_and_its_results_are_unchanged(tmp_path, capsys, monkeypatch):
    argv = ["reference", "--param", "K_s=20", "--speed-kmh", "20", "--stop-time", "2"]
    assert cli.main([*argv, "--out", str(tmp_path / "a.csv")]) == 0
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and len(_warnings(err)) == 1
    assert err.startswith("qcfmu reference: warning: implausible car: K_s = 20 N/m gives")
    monkeypatch.setattr(reference, "plausibility_warning", lambda cars: None)
    assert cli.main([*argv, "--out", str(tmp_path / "b.csv")]) == 0
    assert capsys.readouterr().err == ""
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()
    a = read_csv(tmp_path / "a.csv")  # the soft car's run, as given: no K_s changed
    road = RoadSpec.from_kmh(20.0)
    ref = reference.solve(road, a["time"], {"K_s": 20.0})
    assert abs(a["z_s"] - ref["z_s"]).max() < 1e-12


def test_simulate_warns_once(tmp_path, capsys):
    out = tmp_path / "s.csv"
    assert cli.main(["simulate", "--param", "K_s=20", "--stop-time", "0.2", "--out", str(out)]) == 0
    assert len(_warnings(capsys.readouterr().err)) == 1


def test_the_damping_study_warns_and_its_finding_8_says_why(tmp_path, capsys):
    argv = ["study", "damping", "--stiffnesses", "2.5,20000", "--dampings", "1000,1500,2000"]
    argv += ["--other-lengths", "none", "--workers", "1", "--no-progress", "--out", str(tmp_path)]
    assert cli.main(argv) == 0
    out, err = capsys.readouterr()
    warned = _warnings(err)
    assert len(warned) == 1 and "K_s = 2.5 N/m gives a body mode of 0.0144 Hz" in warned[0]
    eight = next(line for line in out.splitlines() if line.startswith("finding 8 "))
    assert "NOT DECIDED" in eight
    assert "K_s = 2.5 N/m is the grid's nearest to the paper's 2500 N/m" in out


def test_the_faults_page_shows_the_warning_as_it_is():
    page = (Path(__file__).resolve().parents[2] / "docs" / "faults.md").read_text()
    text = reference.plausibility_warning({"K_s": 20.0})
    assert f"qcfmu reference: warning: {text}" in page

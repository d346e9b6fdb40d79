"""``qcfmu study roughness`` (qcfmu.studies.roughness) on a small grid."""

from __future__ import annotations


import numpy as np
import pytest

from qcfmu.cli import study as study_cli
from qcfmu.cli.app import build_parser
from qcfmu.studies import roughness
from qcfmu.core.parameters import ParameterError
from qcfmu.results import read_csv


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("roughness") / "out"
    return out, roughness.run_roughness_study(out, speeds_kmh=(30.0, 80.0), classes="BD",
                                              seeds=(0, 5), duration=3.0, warmup=1.0,
                                              progress=False)


@pytest.mark.slow
def test_files_and_rows(study):
    out, res = study
    for key in ("csv", "summary_csv", "figure", "markdown_file"):
        assert (out / res[key].split("/")[-1]).is_file(), key
    rows = read_csv(res["csv"])
    assert len(rows["seed"]) == 2 * 2 * 2 == res["runs"]
    assert set(rows["roughness"]) == {2.0, 4.0}
    for k in roughness.METRICS:
        assert np.all(np.isfinite(rows[k])) and np.all(rows[k] >= 0), k
    summ = read_csv(res["summary_csv"])
    assert len(summ["speed_kmh"]) == 4
    assert np.all(summ["a_w_head_min"] <= summ["a_w_head_mean"])
    assert np.all(summ["a_w_head_mean"] <= summ["a_w_head_max"])
    assert "### Ride comfort and road holding on ISO 8608 random roads" in res["markdown"]
    assert res["weighting"].startswith("Wk")


def test_physics_of_the_results(study):
    _, res = study
    rows = read_csv(res["csv"])
    # linear model, same phases for a seed at every class: D = 4 x B exactly
    for v in (30.0, 80.0):
        for s in (0.0, 5.0):
            b = (rows["roughness"] == 2) & (rows["speed_kmh"] == v) & (rows["seed"] == s)
            d = (rows["roughness"] == 4) & (rows["speed_kmh"] == v) & (rows["seed"] == s)
            for k in ("a_w_head", "rms_a_head", "rms_tire_deflection", "rms_road"):
                assert rows[k][d][0] == pytest.approx(4 * rows[k][b][0], rel=1e-6), k
    # faster is rougher in time: more weighted head acceleration and tire deflection
    for c in (2.0, 4.0):
        slow = (rows["roughness"] == c) & (rows["speed_kmh"] == 30)
        fast = (rows["roughness"] == c) & (rows["speed_kmh"] == 80)
        assert rows["a_w_head"][fast].mean() > rows["a_w_head"][slow].mean()
        assert rows["rms_tire_deflection"][fast].mean() > rows["rms_tire_deflection"][slow].mean()


def test_bad_grid_raises(tmp_path):
    for kw in ({"classes": "AZ"}, {"speeds_kmh": (0.0,)}, {"seeds": (-1,)},
               {"warmup": 5.0, "duration": 3.0}):
        with pytest.raises(ParameterError):
            roughness.run_roughness_study(tmp_path / "x", progress=False, **kw)


def test_cli_registers_under_study():
    parser = build_parser()
    args = parser.parse_args(["study", "roughness", "--classes", "A-C", "--seeds", "0:2:1",
                              "--speeds", "20,40"])
    assert args.func is study_cli._cmd_roughness
    assert roughness._classes(args.classes) == ["A", "B", "C"]
    assert roughness._grid(args.seeds, "--seeds", int) == [0, 1, 2]
    assert roughness._grid("20:100:10", "--speeds") == [20.0 + 10 * i for i in range(9)]
    assert parser.parse_args(["study", "roughness"]).study == "roughness"

"""``qcfmu study roughness`` (qcfmu.studies.roughness) on a small grid."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from helpers import assert_cli_error
from qcfmu.cli import study as study_cli
from qcfmu.cli.app import build_parser
from qcfmu.comfort import ratio_rule
from qcfmu.core.parameters import ParameterError, road_spec
from qcfmu.results import read_csv
from qcfmu.studies import roughness
from qcfmu.studies.grid import parse_classes, parse_grid, seed_grid, speed_grid


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("roughness") / "out"
    return out, roughness.run_spec(
        roughness.make_spec(
            speeds_kmh=(30.0, 80.0), classes="BD", seeds=(0, 5), duration=3.0, warmup=1.0
        ),
        out,
        progress=False,
        workers=2,
    )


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
    assert np.all(summ["aw_h_min"] <= summ["aw_h_mean"])
    assert np.all(summ["aw_h_mean"] <= summ["aw_h_max"])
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
            for k in ("aw_h", "rms_a_h", "rms_tire_deflection", "rms_z_y"):
                assert rows[k][d][0] == pytest.approx(4 * rows[k][b][0], rel=1e-6), k
    # faster is rougher in time: more weighted head acceleration and tire deflection
    for c in (2.0, 4.0):
        slow = (rows["roughness"] == c) & (rows["speed_kmh"] == 30)
        fast = (rows["roughness"] == c) & (rows["speed_kmh"] == 80)
        assert rows["aw_h"][fast].mean() > rows["aw_h"][slow].mean()
        assert rows["rms_tire_deflection"][fast].mean() > rows["rms_tire_deflection"][slow].mean()


def test_bad_grid_raises(tmp_path):
    for kw in (
        {"classes": "AZ"},
        {"speeds_kmh": (0.0,)},
        {"seeds": (-1,)},
        {"warmup": 5.0, "duration": 3.0},
    ):
        with pytest.raises(ParameterError):
            roughness.run_spec(roughness.make_spec(**kw), tmp_path / "x", progress=False)


def test_cli_registers_under_study():
    parser = build_parser()
    args = parser.parse_args(
        ["study", "roughness", "--classes", "A-C", "--seeds", "0:2:1", "--speeds", "20,40"]
    )
    assert args.func is study_cli._cmd_roughness
    assert list(parse_classes(args.classes)) == ["A", "B", "C"]
    assert list(seed_grid(args.seeds)) == [0, 1, 2]
    assert list(speed_grid("20:100:10")) == [20.0 + 10 * i for i in range(9)]
    assert parser.parse_args(["study", "roughness"]).study == "roughness"


def test_rerun_resumes_from_the_row_store(study):
    out, res = study
    before = read_csv(res["csv"])
    again = roughness.run_spec(
        roughness.make_spec(
            speeds_kmh=(30.0, 80.0), classes="BD", seeds=(0, 5), duration=3.0, warmup=1.0
        ),
        out,
        progress=False,
        workers=1,
    )
    run = again["run"]
    assert (run.reused["roughness"], run.computed["roughness"]) == (8, 0)
    after = read_csv(again["csv"])
    assert all(np.array_equal(before[k], after[k]) for k in before)
    # other fixed settings: the store refuses to mix them with the stored rows
    with pytest.raises(ValueError, match="duration_s: file has 3.0, this run has 4.0"):
        roughness.run_spec(
            roughness.make_spec(
                speeds_kmh=(30.0,), classes="B", seeds=(0,), duration=4.0, warmup=1.0
            ),
            out,
            progress=False,
            workers=1,
        )


@pytest.mark.parametrize(
    "grid, message",
    [
        (
            "20:inf:10",
            "--speeds '20:inf:10': speed = inf km/h is outside its allowed range (0, 360] km/h",
        ),
        (
            "0:3e7:1",
            "--speeds '0:3e7:1': speed = 0.0 km/h is outside its allowed range (0, 360] km/h",
        ),
        ("1:3e2:0.01", "--speeds '1:3e2:0.01' gives 29901 values; at most 10000 are allowed"),
    ],
)
def test_bad_speed_grid_exits_2_with_the_same_message_in_every_study(
    grid, message, tmp_path, capsys
):
    from qcfmu.cli.app import main

    for study_name in ("speed", "roughness"):
        code = main(
            ["study", study_name, "--speeds", grid, "--out", str(tmp_path / "o"), "--no-progress"]
        )
        err = capsys.readouterr().err
        assert code == 2, err
        assert assert_cli_error(err, message) == f"qcfmu study {study_name}: error: {message}"
    assert not (tmp_path / "o").exists()


def test_grids_are_bounded():
    with pytest.raises(ParameterError, match="--seeds '0:3e7:1' gives 30000001 values"):
        seed_grid("0:3e7:1")
    with pytest.raises(ParameterError, match="is not a whole number"):
        seed_grid("0.5")
    with pytest.raises(ParameterError, match=r"--lengths 'inf': .* outside its allowed range"):
        parse_grid("inf", "--lengths", road_spec("length").check)
    with pytest.raises(ParameterError, match="START <= STOP and a finite STEP > 0"):
        speed_grid("10:20:inf")
    with pytest.raises(ParameterError, match="--classes 'AZ'"):
        parse_classes("AZ")


def test_roughness_files_write_integers_as_integers_the_class_as_its_letter_and_units(tmp_path):
    import json

    from qcfmu.studies import roughness

    res = roughness.run_spec(
        roughness.make_spec(speeds_kmh=(60.0,), classes="AB", seeds=(0,), duration=3.0, warmup=1.0),
        tmp_path / "r",
        workers=1,
        progress=False,
    )
    lines = Path(res["csv"]).read_text().splitlines()
    header = lines[0].split(",")
    first = dict(zip(header, lines[1].split(",")))
    assert first["roughness"] == "1" and first["seed"] == "0" and first["road_class"] == "A"
    summary = Path(res["summary_csv"]).read_text().splitlines()
    cells = dict(zip(summary[0].split(","), summary[1].split(",")))
    assert cells["roughness"] == "1" and cells["road_class"] == "A" and cells["n_seeds"] == "1"
    side = json.loads(Path(res["summary_csv"] + ".json").read_text())
    assert side["units"]["aw_h_mean"] == "m/s2" and side["units"]["speed_kmh"] == "km/h"
    settings = json.loads((Path(res["csv"]).with_name("roughness.settings.json")).read_text())
    assert settings["units"]["max_abs_tire_deflection"] == "m"
    assert settings["text_columns"] == ["road_class"]


def test_seat_surface_comfort_and_health_in_rows_and_report(study, tmp_path):
    """The seat's a_w, A(8) for the stated exposure (8 h: A(8) = a_w) and the daily VDV in
    every row, and the report's seat section: a_w / A(8) per class and speed, the Directive's
    values and the ratio rule's verdict."""
    _, res = study
    rows = read_csv(res["csv"])
    T = rows["window_end"] - rows["window_start"]
    assert np.allclose(rows["a8_b"], rows["aw_b"])  # 8 h a day, the default
    assert np.allclose(rows["vdv_daily_b"], rows["vdv_b"] * (8 * 3600 / T) ** 0.25)
    assert np.allclose(rows["mtvv_ratio_b"], rows["mtvv_b"] / rows["aw_b"])
    md = res["markdown"]
    assert "#### At the seat surface: ISO 2631-1 comfort and health" in md
    assert "for **8 h of such driving a day**" in md and "action value 0.5, limit value 1.15" in md
    summ = read_csv(res["summary_csv"])
    i = int(np.argmax(summ["aw_b_mean"]))
    assert f"{summ['aw_b_mean'][i]:.3g} / {summ['a8_b_mean'][i]:.3g}" in md
    over = sum(bool(ratio_rule(m, v)) for m, v in zip(rows["mtvv_ratio_b"], rows["vdv_ratio_b"]))
    said = "suffices on all 8 runs" if not over else f"underestimates on {over} of 8 runs"
    assert said in md
    # another exposure: A(8) = a_w sqrt(2 / 8) = a_w / 2, and the settings record it
    spec = roughness.make_spec(
        speeds_kmh=(30.0,), classes="B", seeds=(0,), duration=3.0, warmup=1.0, exposure_hours=2.0
    )
    two = roughness.run_spec(spec, tmp_path / "two", workers=1, progress=False)
    r = read_csv(two["csv"])
    assert r["a8_b"][0] == pytest.approx(r["aw_b"][0] / 2, rel=1e-12)
    assert "for **2 h of such driving a day**" in two["markdown"]
    assert spec.settings()["exposure_hours"] == 2.0
    with pytest.raises(ParameterError, match="daily exposure = 30"):
        roughness.make_spec(exposure_hours=30)

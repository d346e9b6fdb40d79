"""qcfmu study control: passive sweep against the control laws, resumable, decided by the data."""

import json
import re
from pathlib import Path

import pytest

from qcfmu.cli import app as cli
from qcfmu.core.parameters import ParameterError
from qcfmu.studies import control
from qcfmu.studies.store import read_rows


def test_grid_and_its_errors():
    grid = control.cases(
        roads=(1, 3),
        seeds=(0, 1),
        dampings=(1000.0, 3000.0),
        laws=("skyhook-active", "skyhook-semi"),
    )
    # bump: one seed; ISO road: two seeds; 2 passive + 2 laws each
    assert len(grid) == 4 + 2 * 4
    semi = [c for c in grid if c.law == 5]
    assert semi and all(c.C_s == 0.0 for c in semi)  # the controlled damper is the damper
    with pytest.raises(ParameterError, match="road 7"):
        control.cases(roads=(7,))
    with pytest.raises(ParameterError, match="warmup"):
        control.cases(duration=1.0, warmup=2.0)
    with pytest.raises(ParameterError, match="C_s"):
        control.cases(dampings=(-1.0,))


def test_run_is_resumable_and_the_finding_follows_the_rows(tmp_path):
    grid = control.cases(
        roads=(1,), dampings=(1000.0, 3000.0), laws=("skyhook-active", "groundhook-active")
    )
    res = control.run(tmp_path / "c", grid, workers=1, progress=False)
    assert res["computed"] == 4 and res["failed"] == 0
    rows = {int(r["law"]): r for r in res["rows"] if int(r["law"]) != 1}
    passive = [r for r in res["rows"] if int(r["law"]) == 1]
    for code, name in ((2, "skyhook-active"), (3, "groundhook-active")):
        r = rows[code]
        beats = all(
            r["aw_h"] < p["aw_h"] and r["rms_tire_deflection"] < p["rms_tire_deflection"]
            for p in passive
        )
        assert (f"**{name}** beats every passive damper" in res["finding"]) == beats
    assert rows[2]["max_abs_F_act"] > 0 and all(p["max_abs_F_act"] == 0 for p in passive)
    again = control.run(tmp_path / "c", grid, workers=1, progress=False)
    assert again["computed"] == 0 and again["reused"] == 4
    text = control.markdown(again, tmp_path / "c")
    assert "control_plane.png" in text and "| city bump 10 km/h | skyhook-active |" in text


DOCS = Path(__file__).resolve().parents[2] / "docs" / "control.md"


def _docs_block(name: str) -> str:
    m = re.search(rf"<!-- {name}:start -->\n(.*?)\n<!-- {name}:end -->", DOCS.read_text(), re.S)
    assert m, f"docs/control.md lacks the {name} block"
    return m.group(1)


def test_docs_quote_the_default_lqr_gains():
    assert _docs_block("lqr-gains") == control.lqr_gains_markdown()


def _cells(table: str) -> list[list[str]]:
    return [[c.strip() for c in line.strip("|").split("|")] for line in table.splitlines()[2:]]


@pytest.mark.slow
def test_the_default_lqr_beats_the_best_passive_damper_as_documented(tmp_path):
    """The control study's grid (passive sweep and lqr-active on its four roads): the LQR
    is more comfortable than the most comfortable passive damper on every road, with no
    more tire deflection or travel, within F_max; docs/control.md quotes the table."""
    res = control.run(
        tmp_path / "c", control.cases(laws=("lqr-active",)), workers=2, progress=False
    )
    assert res["failed"] == 0
    benefit = control.lqr_benefit(res["rows"])
    assert sorted(benefit) == [1, 2, 3, 4]
    for b in benefit.values():
        assert b["aw_gain"] >= 0.05 and b["td_ratio"] <= 1.0 and b["travel_ratio"] <= 1.0
        assert b["peak_F"] <= 5000.0
    quoted, fresh = (
        _cells(_docs_block("lqr-benefit")),
        _cells(control.lqr_benefit_markdown(res["rows"])),
    )
    assert [r[:2] for r in quoted] == [r[:2] for r in fresh]
    for q_row, f_row in zip(quoted, fresh):  # the same within the last digit shown
        for q, f in zip(q_row[2:], f_row[2:]):
            assert abs(float(q.rstrip("%")) - float(f.rstrip("%"))) <= 1, (q_row, f_row)


def test_study_control_takes_car_and_controller_parameters(tmp_path, capsys):
    out = tmp_path / "c"
    common = [
        "study",
        "control",
        "--roads",
        "1",
        "--dampings",
        "1000",
        "--workers",
        "1",
        "--no-progress",
        "--out",
        str(out),
    ]
    assert cli.main([*common, "--param", "C_s=900"]) == 2
    assert "--dampings" in capsys.readouterr().err
    assert cli.main([*common, "--param", "K_s=15000", "--param", "c_sky=3000"]) == 0
    settings = json.loads((out / "control.settings.json").read_text())
    assert settings["car"]["K_s"] == 15000.0 and settings["controller"] == {"c_sky": 3000.0}
    rows = {(r["law"], r["C_s"]): r for r in read_rows(out / "control.csv")[1]}
    passive = control.evaluate(control.cases(roads=(1,), dampings=(1000.0,), laws=())[0])
    assert rows[(1, 1000.0)]["aw_h"] != passive["aw_h"]  # the softer spring ran


def test_a_quick_grid_says_that_it_decided_the_finding(tmp_path):
    """The paper's quick control section must not read as the full study's verdict."""
    quick = control.grid_note(control.paper_grid("quick"))
    assert quick.startswith("**A quick grid decided this**")
    for part in ("1 seed(s) instead of 3", "5 s of random road instead of 10 s", "5 passive"):
        assert part in quick
    assert control.grid_note(control.paper_grid("full")) == ""
    assert control.grid_note(control.cases()) == ""
    grid = control.cases(roads=(1,), dampings=(1000.0, 3000.0), laws=("skyhook-active",))
    res = control.run(tmp_path / "c", grid, workers=1, progress=False)
    assert res["grid_note"] == control.grid_note(grid) and "2 passive dampings" in res["grid_note"]
    assert "seed" not in res["grid_note"]  # the bumps have no seeds
    assert res["grid_note"] in control.markdown(res, tmp_path / "c")

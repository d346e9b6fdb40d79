"""``qcfmu study hardware``: the speed study with the real damper and stops, on the one runner.

Also where the occupant leaves the seat: the speed study's rows, figures and report say
so on the 1 m bump at 20 km/h (the linear cushion pulls there).
"""

from __future__ import annotations

import json

import matplotlib.pyplot as plt
import pytest

from helpers import assert_cli_error
from qcfmu.cli import app as cli
from qcfmu.core.parameters import BILINEAR, ON, ParameterError
from qcfmu.metrics import LINK_METRICS
from qcfmu.studies import cases, figures, hardware
from qcfmu.studies.store import read_rows

GRID = ["--speeds", "20,40", "--lengths", "1", "--no-progress"]


@pytest.fixture(scope="module")
def hardware_run(tmp_path_factory):
    """The hardware study on the 1 m bump at 20 and 40 km/h, with two workers."""
    out = tmp_path_factory.mktemp("hardware")
    code = cli.main(["study", "hardware", *GRID, "--workers", "2", "--out", str(out)])
    return out, code


def _rows(path):
    columns, rows, _ = read_rows(path)
    return columns, {(r["length"], r["speed_kmh"]): r for r in rows}


@pytest.mark.slow
def test_hardware_study_runs_both_cars_and_reports_the_findings_side_by_side(hardware_run, capsys):
    out, code = hardware_run
    assert code == 0
    columns, base = _rows(out / "speed.csv")
    _, hw = _rows(out / "hardware" / "speed.csv")
    assert set(base) == set(hw) == {(1.0, 20.0), (1.0, 40.0)}
    for m in LINK_METRICS:
        assert m in columns and f"ref_{m}" in columns
    settings = json.loads((out / "hardware" / "speed.settings.json").read_text())
    p = settings["car_parameters"]
    assert p["damper"] == BILINEAR and p["bump_stops"] == ON
    paper = json.loads((out / "speed.settings.json").read_text())["car_parameters"]
    assert paper["damper"] != BILINEAR and paper["bump_stops"] != ON
    for key in base:  # the real stops take the bump; the paper's car has none
        assert hw[key]["stop_contact_s"] > 0 and hw[key]["max_stop_force"] > 0
        assert base[key]["stop_contact_s"] == 0 and base[key]["max_stop_force"] == 0
        assert hw[key]["max_rel_gap"] < 1e-4  # the co-simulation against reference_links
    text = (out / "hardware.md").read_text()
    assert "| # | finding | data | the paper's linear car | bilinear damper, bump stops |" in text
    for n in (1, 2, 3):
        assert f"| {n} | " in text and f"Finding {n} (" in text
    assert "Suspension on a bump or rebound stop in 2 of 2 cases." in text
    assert "| max_stop_force | " in text and "![fig06](hardware/fig06.png)" in text
    for name in ("fig06.png", "fig07.png", "fig08.png"):
        assert (out / name).is_file() and (out / "hardware" / name).is_file()


@pytest.mark.slow
def test_hardware_study_resumes(hardware_run, capsys):
    out, _ = hardware_run
    capsys.readouterr()
    assert cli.main(["study", "hardware", *GRID, "--workers", "1", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "speed: 2 rows" in printed and "(2 reused, 0 computed, 0 failed)" in printed
    assert "hardware/speed: 2 rows" in printed
    assert "finding 2 (fig07): the paper's linear car: " in printed


def test_hardware_study_refuses_what_it_sets(capsys, tmp_path):
    for option in ("damper=bilinear", "bump_stops=on"):
        code = cli.main(
            ["study", "hardware", *GRID, "--param", option, "--out", str(tmp_path / "x")]
        )
        assert code == 2
        assert_cli_error(capsys.readouterr().err, "the hardware study sets damper, bump_stops")
    assert not (tmp_path / "x").exists()  # refused before the folder is made
    with pytest.raises(ParameterError, match="reruns the speed study, not 'damping'"):
        hardware.hardware(cases.make_spec("damping", (1.0,), (10.0,), (2500.0,), (1000.0,)))


def test_hardware_spec_is_the_speed_study_with_the_links_parameters_given():
    spec = cases.make_spec("speed", (1.0,), (20.0,), params={"K_stop": 3e5})
    hw = hardware.hardware(spec)
    assert hw.folder == "hardware" and hw.name == "speed"
    assert hw.params["K_stop"] == 3e5 and hw.params["damper"] == BILINEAR
    (case,) = hw.cases()
    (base,) = spec.cases()
    assert case.cost == pytest.approx(base.cost * cases.SWITCHING_COST)


@pytest.mark.slow
def test_the_occupant_leaves_the_seat_on_the_city_bump_at_20_kmh(tmp_path, capsys):
    """The paper's car: the linear cushion pulls at 20 km/h on the 1 m bump (seat_force
    below 0), and the row, the figures and the report say so."""
    spec = cases.make_spec("speed", (1.0,), (10.0, 20.0))
    res = cases.run_study([spec], tmp_path, workers=1, progress=False)
    rows = {r["speed_kmh"]: r for r in res.summary.rows(spec)}
    assert rows[20.0]["min_seat_force"] < -100 and rows[20.0]["ref_min_seat_force"] < -100
    assert rows[20.0]["seat_contact_lost_s"] > 0.03
    assert rows[10.0]["min_seat_force"] > 0 and rows[10.0]["seat_contact_lost_s"] == 0
    fig = figures.draw_study_figure("speed", 6, list(rows.values()), params=spec.params)
    (marks,) = [ln for ln in fig.axes[0].get_lines() if ln.get_gid() == "contact-seat"]
    assert list(marks.get_xdata()) == [20.0]
    plt.close(fig)
    from qcfmu.studies.report import seat_section

    text = "\n".join(seat_section({"speed": list(rows.values())}, {"speed": spec.params}))
    assert "Occupant off the seat (the linear cushion pulls) in 1 of 2 cases." in text
    assert "- L = 1 m: at 20 km/h (1 of 2); least seat force -168 N at 20 km/h" in text

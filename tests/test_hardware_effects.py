"""docs/hardware.md stays true: its equations, parameter and effects tables are generated."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from qcfmu.core.equations import LINK_EQUATIONS
from qcfmu.core.parameters import CAR_OPTIONS, LINK_PARAMETERS, parameters_markdown

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "hardware.md"


def block(text: str, name: str) -> str:
    found = re.search(rf"<!-- {name}:start -->\n(.*?)<!-- {name}:end -->", text, re.S)
    assert found, f"the page lacks the {name} block"
    return found.group(1)


def test_link_equations_and_parameters_are_the_codes():
    text = PAGE.read_text()
    assert block(text, "link-equations") == f"```\n{LINK_EQUATIONS}\n```\n"
    table = parameters_markdown((*CAR_OPTIONS, *LINK_PARAMETERS))
    assert block(text, "link-parameters") == table + "\n"
    readme = (ROOT / "README.md").read_text()
    assert block(readme, "link-parameters") == table + "\n"


def test_the_car_fmus_page_shows_the_link_equations():
    import html
    import zipfile

    from qcfmu.fmu.build import DEFAULT_DEST

    with zipfile.ZipFile(DEFAULT_DEST / "QuarterCar.fmu") as zf:
        page = zf.read("documentation/index.html").decode()
    assert html.escape(LINK_EQUATIONS) in page


@pytest.mark.slow
def test_effects_table_is_generated():
    from qcfmu import hardware_effects

    rows = hardware_effects.effects()
    assert block(PAGE.read_text(), "hardware-effects") == hardware_effects.effects_markdown(rows)
    by = {(r["speed_kmh"], r["case"]): r for r in rows}
    for speed in hardware_effects.SPEEDS:
        paper = by[(speed, "the paper's linear car")]
        assert paper["stop_s"] == 0.0 and paper["tire_off_s"] > 0 and paper["seat_off_s"] > 0
        stops = by[(speed, "bump stops")]
        assert stops["stop_s"] > 0 and stops["max_compression"] > 0.07  # into the stop
        damper = by[(speed, "bilinear damper")]
        assert damper["max_compression"] > paper["max_compression"]
        assert damper["rms_a_h"] < paper["rms_a_h"]
        assert damper["aw_h"] < paper["aw_h"] < paper["rms_a_h"] < paper["peak_a_h"]
        assert stops["peak_a_h"] > paper["peak_a_h"]  # the stop gives harshness back


def test_readme_lists_the_csv_columns():
    from qcfmu.results import COLUMNS

    readme = (ROOT / "README.md").read_text()
    listed = re.search(r"the first column is `time`, then\n`([^`]*)`", readme)
    assert listed and tuple(listed.group(1).split()) == COLUMNS


def _out_of_contact(spec) -> dict:
    """{length: [cases, seat_force < 0, tire lifted off]} of a study's grid, exactly."""
    from qcfmu import metrics, reference

    counts: dict = {}
    for case in spec.cases():
        road = case.road()
        t = reference.output_times(road.default_stop_time, case.comm_step)
        m = metrics.ride_metrics(reference.solve(road, t, dict(case.params)), comfort=False)
        c = counts.setdefault(case.length, [0, 0, 0])
        c[0] += 1
        c[1] += m["seat_contact_lost_s"] > 0
        c[2] += m["contact_lost_s"] > 0
    return counts


@pytest.mark.slow
def test_the_seat_counts_of_the_page_are_the_default_grids():
    """The table "Where the paper's linear seat stops being valid": the speed and damping
    studies' default grids, the exact reference, the studies' metric window."""
    import numpy as np

    from qcfmu.studies import cases

    text = PAGE.read_text()
    speed = _out_of_contact(cases.make_spec("speed", (3.7, 2.0, 1.0), np.arange(5.0, 41.0)))
    for L, (n, seat, tire) in speed.items():
        assert re.search(rf"\| speed, L = {L:g} m[^|]*\| {n} \| {seat}\b[^|]*\| {tire} \|", text)
    total = [sum(c[i] for c in speed.values()) for i in range(3)]
    assert f"| speed, all | {total[0]} | {total[1]} | {total[2]} |" in text
    damping = cases.make_spec(
        "damping", (1.0,), (10.0,), (2500.0, 10000.0, 20000.0), np.arange(500.0, 3001.0, 50.0)
    )
    ((n, seat, tire),) = _out_of_contact(damping).values()
    assert re.search(rf"\| damping, L = 1 m[^|]*\| {n} \| {seat} \(least[^|]*\| {tire} \|", text)

"""README.md stays true: generated blocks match the code, parameter table matches defaults."""

from __future__ import annotations

import re
from pathlib import Path

from qcfmu import reference
from qcfmu.core.parameters import CAR_PARAMETERS

README = Path(__file__).resolve().parents[1] / "README.md"


def test_modes_table_matches_the_code():
    text = README.read_text()
    block = re.search(r"<!-- modes:start -->\n(.*?)\n<!-- modes:end -->", text, re.S)
    assert block, "README lacks the modes block"
    assert block.group(1).strip() == reference.modes_markdown().strip(), \
        "README modes table is out of date: regenerate it with `qcfmu modes`"


def test_parameter_table_matches_defaults():
    text = README.read_text()
    for p in CAR_PARAMETERS:
        assert re.search(rf"{p.name} = {p.default:g}\b", text), p.name


def test_one_equations_text_in_readme_docs_and_fmu_page():
    import html
    import zipfile

    from qcfmu.core.equations import EQUATIONS
    from qcfmu.fmu.build import DEFAULT_DEST

    assert EQUATIONS in README.read_text(), "README's equations differ from qcfmu.core.equations"
    model_page = README.parent / "docs" / "model.md"
    assert EQUATIONS in model_page.read_text(), "docs/model.md's equations differ"
    with zipfile.ZipFile(DEFAULT_DEST / "QuarterCar.fmu") as zf:
        page = zf.read("documentation/index.html").decode()
    assert html.escape(EQUATIONS) in page or EQUATIONS in page

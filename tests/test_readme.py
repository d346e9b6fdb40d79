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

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


def test_no_references_to_documents_a_user_does_not_have():
    """Code, tests and docs cite pages of docs/, never a project-internal spec or issue numbers."""
    pattern = re.compile(r"\bSPEC\b|SPEC\.md|\bSPEC section|\bissue \d|\bissue #\d|\(issue")
    root = README.parent
    hits = []
    for folder in ("src", "tests", "benchmarks", "docs"):
        for path in sorted((root / folder).rglob("*")):
            if path.suffix in (".py", ".md", ".c", ".toml") and path.is_file():
                for n, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
                    if pattern.search(line) and path.name != "test_readme.py":
                        hits.append(f"{path.relative_to(root)}:{n}: {line.strip()}")
    for path in (README, root / "CHANGELOG.md", root / "build_fmu.py"):
        for n, line in enumerate(path.read_text().splitlines(), 1):
            if pattern.search(line):
                hits.append(f"{path.name}:{n}: {line.strip()}")
    assert not hits, "\n".join(hits)

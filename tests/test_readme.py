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
    assert block.group(1).strip() == reference.modes_markdown().strip(), (
        "README modes table is out of date: regenerate it with `qcfmu modes`"
    )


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


def test_quoted_cosimulation_gaps_are_those_of_the_worst_case():
    """The README's gaps are the 1 m bump at 40 km/h's (the largest of the paper's grid)."""
    from qcfmu.studies import cases

    text = README.read_text()
    (case,) = cases.make_spec("speed", (1.0,), (40.0,)).cases()
    row = cases.evaluate_case(case)

    def gap(m):
        return abs(row[m] - row[f"ref_{m}"]) / abs(row[f"ref_{m}"])

    for m in ("rms_a_h", "max_abs_z_h"):
        quoted = float(re.search(rf"<!-- gap:{m} -->([0-9.e+-]+)<!-- /gap -->", text).group(1))
        assert quoted / 2 <= gap(m) <= quoted * 2, (m, quoted, gap(m))  # same size, not 1e-9
    for m in ("rms_tire_deflection", "max_abs_tire_deflection", "min_tire_force"):
        assert gap(m) <= 1e-4, (m, gap(m))  # "up to 1e-4"


def studies_targets() -> dict[str, float]:
    """benchmarks/studies.py's targets [s]: TARGET_ALL (`qcfmu paper` with every section) and
    TARGET_PAPER (its paper part)."""
    bench = (README.parent / "benchmarks" / "studies.py").read_text()
    return {
        n: float(re.search(rf"^{n} = ([0-9.]+)$", bench, re.M).group(1))
        for n in ("TARGET_ALL", "TARGET_PAPER")
    }


def test_quoted_paper_duration_is_the_benchmarks_target():
    text = " ".join(README.read_text().split())
    for name, target in studies_targets().items():
        assert f"target of at most {target:g} s" in text, name
    assert "about a minute" not in text


def test_quoted_paper_durations_are_the_last_measurement():
    """The README's durations of the main job are benchmarks/studies.py --record's figures."""
    import json

    text = " ".join(README.read_text().split())
    record = json.loads((README.parent / "benchmarks" / "measured" / "studies.json").read_text())
    for quoted in (
        f"`qcfmu paper` {record['paper_s']:g} s with every section ({record['paper_cpu_s']:g} s",
        f"{record['paper_part_s']:g} s on 2 workers ({record['paper_part_1_worker_s']:g} s on 1)",
        f"busy processes {record['free_cores_before']:g} cores",
        f"one core ran the benchmark's fixed loop in {record['core_loop_s']:g} s",
        f"fastest of `--repeat` (this one: {record['runs']})",
    ):
        assert quoted in text, quoted
    target = studies_targets()
    met = (
        record["paper_s"] <= target["TARGET_ALL"],
        record["paper_part_s"] <= target["TARGET_PAPER"],
    )
    verdict = {
        (True, True): "both were met in that run",
        (True, False): "the first was met in that run, the second was not",
        (False, True): "the second was met in that run, the first was not",
        (False, False): "neither was met in that run",
    }[met]
    assert f"met / not met verdict: {verdict}." in text, verdict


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


def test_layout_lists_every_module():
    """The README's Layout block names every module of the package, and no module that is gone."""
    text = README.read_text()
    block = re.search(r"## Layout\n\n```\n(.*?)\n```", text, re.S)
    assert block, "README lacks the Layout block"
    listed, stack = set(), []
    for line in block.group(1).splitlines():
        name = line.split()[0]
        depth = (len(line) - len(line.lstrip())) // 2
        stack[depth:] = [name]
        listed.add("".join(stack))
    src = README.parent / "src"
    present = {
        str(p.relative_to(src)).replace("qcfmu", "src/qcfmu/", 1).replace("//", "/")
        for p in (src / "qcfmu").rglob("*.py")
        if p.name not in ("__init__.py", "__main__.py") and "fmus" not in p.parts
    }
    assert present - listed == set(), f"modules missing from the README layout: {present - listed}"
    gone = {n for n in listed if n.endswith(".py") and n not in present and n.startswith("src/")}
    assert not gone, f"the README layout lists modules that do not exist: {gone}"

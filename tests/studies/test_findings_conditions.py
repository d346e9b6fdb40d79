"""Findings that say their conditions: finding 3 where the peak lies and how large it is,
finding 4 per spring, findings 4-8 per bump length of the damping study, the report's
verdict per length and the help's count of findings."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from qcfmu import reference
from qcfmu.cli.app import build_parser
from qcfmu.comfort import ratio_rule
from qcfmu.studies import cases as studies
from qcfmu.studies import findings, runner


def _speed_curves(peak_kmh, rise=0.4):
    """max |z_h| against 5..40 km/h per length: a bump of height ``rise`` (relative) on a
    floor, its top at ``peak_kmh[L]``; narrower bumps higher."""
    v = np.arange(5.0, 41.0)
    return {
        L: (v, (1 + rise * np.exp(-(((v - peak_kmh[L]) / 8) ** 2))) / L) for L in (3.7, 2.0, 1.0)
    }


def test_finding3_needs_the_peak_at_10_to_20_kmh():
    inside = _speed_curves({3.7: 19.0, 2.0: 15.0, 1.0: 11.0})
    f = findings.finding3(inside)
    assert f.shown, f.numbers
    assert "peak" in f.numbers[0] and "in 10-20" in f.numbers[0]
    outside = _speed_curves({3.7: 21.0, 2.0: 15.0, 1.0: 11.0})  # one peak at 21 km/h
    f = findings.finding3(outside)
    assert not f.shown and "outside 10-20" in f.numbers[0]
    assert f.note == "holds for L = 2 m, L = 1 m; not for L = 3.7 m"
    early = _speed_curves({3.7: 6.0, 2.0: 6.0, 1.0: 6.0})  # an interior peak at 6 km/h
    assert not findings.finding3(early).shown


def test_finding3_needs_a_peak_of_some_size():
    """The data's L = 1 m curve: an interior maximum 0.4 % above the lowest speed's value
    passes "any interior rise", not "a peak"."""
    v = np.arange(5.0, 41.0)
    tiny = {
        L: (v, (1 + 0.004 * np.exp(-(((v - 12) / 3) ** 2)) - 0.01 * (v > 20)) / L)
        for L in (2.0, 1.0)
    }
    f = findings.finding3(tiny)
    assert not f.shown and "0.4% above 5 km/h" in f.numbers[0]
    big = {
        L: (v, (1 + 0.2 * np.exp(-(((v - 12) / 3) ** 2)) - 0.1 * (v > 20)) / L) for L in (2.0, 1.0)
    }
    assert findings.finding3(big).shown
    assert findings.PEAK_SPEEDS == (10.0, 20.0) and findings.PEAK_RISE == 0.05


def _damping_curves(best_at):
    """RMS a_h against C_s per spring: a bathtub with its minimum at ``best_at[k]``."""
    c = np.arange(500.0, 3001.0, 50.0)
    return {k: (c, k / 1e4 * (1 + ((c - best_at[k]) / 1500) ** 2)) for k in best_at}


def test_finding4_is_decided_per_spring():
    every = _damping_curves({2500.0: 1500.0, 10000.0: 1450.0, 20000.0: 1600.0})
    assert findings.finding4(every).shown
    # the paper's data on the 1 m bump: 2500 and 10000 N/m are best at 500 and 800 N.s/m
    stiff_only = _damping_curves({2500.0: 500.0, 10000.0: 800.0, 20000.0: 1600.0})
    f = findings.finding4(stiff_only)
    assert not f.shown
    assert f.note == "holds for K_s = 20000 N/m; not for K_s = 2500 N/m, K_s = 10000 N/m"
    text = " ".join(f.numbers)
    assert "K_s=2500 N/m: min" in text and "at the lowest C_s tried" in text
    assert "K_s=10000 N/m: min" in text and "at C_s=800 N.s/m" in text


def _damping_rows(lengths):
    rows = []
    for L, best in lengths.items():
        for k in (2500.0, 10000.0, 20000.0):
            for c in np.arange(500.0, 3001.0, 250.0):
                bath = 1 + ((c - best) / 1500) ** 2
                rows.append(
                    {
                        "length": L,
                        "K_s": k,
                        "C_s": float(c),
                        "rms_a_h": k / 1e4 * bath,
                        "max_abs_z_h": k / 1e4 * (1 + 0.4 * np.exp(-(c - 500) / 300)),
                        "max_abs_tire_deflection": k / 1e4 * bath,
                        "rms_tire_deflection": k / 1e4 * bath,
                    }
                )
    return rows


def test_damping_findings_are_decided_per_bump_length():
    rows = _damping_rows({1.0: 1500.0, 2.0: 3000.0, 3.7: 2500.0})
    found = findings.evaluate(None, rows)
    assert [(f.number, f.condition) for f in found] == [
        (n, f"L = {L:g} m") for n in range(4, 9) for L in (3.7, 2.0, 1.0)
    ]
    four = {f.condition: f.shown for f in found if f.number == 4}
    assert four == {"L = 3.7 m": False, "L = 2 m": False, "L = 1 m": True}
    six = {f.condition: f.shown for f in found if f.number == 6}
    assert six == four  # the same bathtubs in road holding


def test_finding8_refuses_a_grid_without_the_papers_spring():
    rows = [r for r in _damping_rows({1.0: 1500.0}) if r["K_s"] == 2500.0]
    slip = [dict(r, K_s=2.5) for r in rows] + [
        r for r in _damping_rows({1.0: 1500.0}) if r["K_s"] == 20000.0
    ]
    f = findings.finding8(slip)
    assert not f.shown and not f.decided and f.verdict == "not decided"
    assert "K_s = 2.5 N/m is the grid's nearest to the paper's 2500 N/m" in " ".join(f.numbers)
    assert "K_s is in N/m: 2.5 kN/m would be K_s = 2500" in f.note
    assert findings.finding8(rows + slip[-len(rows) :]).decided


@pytest.fixture(scope="module")
def per_length(tmp_path_factory):
    """A speed study and a damping study on two bump lengths (the second coarser)."""
    out = tmp_path_factory.mktemp("lengths")
    specs = [
        studies.make_spec("speed", (2.0, 1.0), (8.0, 12.0, 16.0, 30.0)),
        studies.make_spec(
            "damping",
            (1.0, 2.0),
            (10.0,),
            (2500.0, 20000.0),
            (600.0, 1500.0, 2400.0),
            other_dampings=(1000.0, 1500.0, 2000.0),
        ),
    ]
    summary = runner.run(specs, out, workers=1, progress=False)
    return out, specs, summary


def test_the_damping_grid_is_coarser_on_the_other_lengths(per_length):
    _, specs, summary = per_length
    rows = summary.rows(specs[1])
    assert sorted({r["C_s"] for r in rows if r["length"] == 1.0}) == [600.0, 1500.0, 2400.0]
    assert sorted({r["C_s"] for r in rows if r["length"] == 2.0}) == [1000.0, 1500.0, 2000.0]
    assert len(rows) == 2 * 3 * 2


def test_report_shows_the_damping_verdicts_per_length(per_length, tmp_path):
    from qcfmu.studies.report import bump_report

    out, specs, summary = per_length
    text = bump_report(out, specs, summary)
    found = studies.BumpRun(specs, summary, out).findings()
    assert "| # | finding | figure | L = 2 m | L = 1 m |" in text
    for n in range(4, 9):
        by = {f.condition: f.verdict for f in found if f.number == n}
        row = next(line for line in text.splitlines() if line.startswith(f"| {n} | "))
        assert row.endswith(f"| **{by['L = 2 m']}** | **{by['L = 1 m']}** |"), row
        for c in by:
            assert f"### Finding {n} ({c}): {by[c]}" in text
    assert "of the damping study's, " in text and " on L = 2 m" in text and " on L = 1 m" in text
    assert "1000, 1500, 2000 N·s/m on L = 2 m (a coarser grid: the findings only)" in text
    assert "**damping study, L = 2 m**" in text and "**damping study, L = 1 m**" in text
    lines = studies.BumpRun(specs, summary, out).lines()
    assert any(line.startswith("finding 4 (fig09, L = 2 m): ") for line in lines)


def test_help_counts_the_findings_the_report_has(per_length):
    from qcfmu.studies.report import bump_report

    out, specs, summary = per_length
    parser = build_parser()
    paper = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction").choices[
        "paper"
    ]
    said = re.search(r"paper's (\w+) findings", " ".join(paper.format_help().split()))
    numbers = set(re.findall(r"^### Finding (\d+)", bump_report(out, specs, summary), re.M))
    assert said and int(said.group(1)) == len(numbers) == len(findings.FINDINGS) == 8


def test_the_seat_surface_figures_are_in_the_bump_rows_and_lead_where_the_rule_says(
    per_length,
):
    from qcfmu.studies.report import bump_report

    out, specs, summary = per_length
    rows = summary.rows(specs[0]) + summary.rows(specs[1])
    for r in rows:
        for k in studies.COMFORT_COLUMNS:
            assert k in r, k
        assert r["mtvv_ratio_b"] == pytest.approx(r["mtvv_b"] / r["aw_b"])
        T = r["window_end"] - r["window_start"]
        assert r["vdv_ratio_b"] == pytest.approx(r["vdv_b"] / (r["aw_b"] * T**0.25), rel=1e-3)
    text = bump_report(out, specs, summary)
    over = sum(bool(ratio_rule(r["mtvv_ratio_b"], r["vdv_ratio_b"])) for r in rows)
    assert over > 0  # ~3 s bump records: MTVV/a_w near 1.8
    assert "(VDV and MTVV first)" in text
    head = next(line for line in text.splitlines() if "| vdv_b [m/s^1.75] | mtvv_b" in line)
    assert head.startswith("| study | case | vdv_b")


# -------------------------------------------- the default grids, as README and docs quote them

ROOT = Path(__file__).resolve().parents[2]


def _reference_run(case):
    """The exact solution in place of the co-simulation (they agree to 1e-8: report.md's gap
    table), so the default grids run in this process in about a minute."""
    road = case.road()
    times = reference.output_times(road.default_stop_time, case.comm_step)
    return reference.solve(road, times, dict(case.params))


@pytest.fixture(scope="module")
def default_grids(tmp_path_factory):
    """The speed and damping studies of `qcfmu paper`'s defaults, on the studies' runner."""
    from qcfmu.cli.study import specs_from_args

    specs = specs_from_args(build_parser().parse_args(["paper"]), ("speed", "damping"))
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(studies, "simulate_case", _reference_run)
        summary = runner.run(specs, tmp_path_factory.mktemp("defaults"), workers=1, progress=False)
    assert summary.ok
    return {s.name: summary.rows(s) for s in specs}


def _quoted(rows) -> dict[str, str]:
    """Every figure README.md and docs/findings.md quote from the default grids, by its tag."""
    speed, damping = rows["speed"], rows["damping"]
    out = {}
    for L in (3.7, 2.0, 1.0):
        x, y = findings.curves_of(
            [r for r in speed if r["length"] == L], "length", "speed_kmh", "max_abs_z_h"
        )[L]
        out[f"f3_peak_L{L:g}"] = f"{x[np.argmax(y)]:g}"
        if L == 1.0:
            out["f3_rise_L1"] = f"{(y.max() / y[0] - 1) * 100:.1f}"
        on = [r for r in damping if r["length"] == L]
        for k in (2500.0, 10000.0, 20000.0):
            best = min((r for r in on if r["K_s"] == k), key=lambda r: r["rms_a_h"])
            out[f"f4_best_K{k:g}_L{L:g}"] = f"{best['C_s']:g}"
    city = [r for r in damping if r["length"] == 1.0]
    there = next(r for r in city if (r["K_s"], r["C_s"]) == findings.RECOMMENDED)
    out["f8_rms_L1"] = f"{there['rms_a_h']:.4g}"
    out["f8_td_L1"] = f"{there['max_abs_tire_deflection'] * 1e3:.3g}"
    out["f8_best_rms_L1"] = f"{min(r['rms_a_h'] for r in city):.4g}"
    out["f8_best_td_L1"] = f"{min(r['max_abs_tire_deflection'] for r in city) * 1e3:.4g}"
    ratios = [r["mtvv_ratio_b"] for r in speed + damping]
    out["mtvv_ratio_b_median"] = f"{np.median(ratios):.1f}"
    return out


@pytest.mark.slow
def test_readme_and_docs_quote_the_default_grids(default_grids):
    from qcfmu.studies.report import summary_line, verdict_tables

    found = findings.evaluate(default_grids["speed"], default_grids["damping"])
    want = _quoted(default_grids)
    for page in (ROOT / "README.md", ROOT / "docs" / "findings.md"):
        text = page.read_text()
        tags = re.findall(r"<!-- q:(\S+) -->([^<]*)<!-- /q -->", text)
        assert tags, page
        for key, value in tags:
            assert value == want[key], (page.name, key, value, want[key])
    readme = (ROOT / "README.md").read_text()
    summary = re.search(r"<!-- findings:summary -->(.*?)<!-- /findings:summary -->", readme).group(
        1
    )
    assert summary == summary_line(found)
    block = re.search(
        r"<!-- findings:start -->\n(.*?)<!-- findings:end -->",
        (ROOT / "docs" / "findings.md").read_text(),
        re.S,
    ).group(1)
    assert block.strip() == "\n".join(verdict_tables(found)).strip(), (
        "docs/findings.md's verdict tables are out of date; they are:\n"
        + "\n".join(verdict_tables(found))
    )


@pytest.mark.slow
def test_the_studies_coarse_step_keeps_every_verdict(default_grids, tmp_path_factory):
    """docs/numerics.md, "What 2 ms changes in a row": the default grids at the studies' own
    steps (``--comm-step auto``) against the same grids at 1 ms, the exact reference in
    place of the co-simulation (what differs is the sampling): the same verdicts, and the
    rows within the page's bounds."""
    from qcfmu.cli.study import specs_from_args
    from qcfmu.metrics import relative_gap
    from qcfmu.studies.store import row_key

    args = build_parser().parse_args(["paper", "--comm-step", "0.001"])
    specs = specs_from_args(args, ("speed", "damping"))
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(studies, "simulate_case", _reference_run)
        summary = runner.run(specs, tmp_path_factory.mktemp("fine"), workers=1, progress=False)
    fine = {s.name: summary.rows(s) for s in specs}
    auto = default_grids
    steps = [r["comm_step"] for rows in auto.values() for r in rows]
    assert (steps.count(2e-3), len(steps)) == (292, 327)  # the page's count
    assert all(r["comm_step"] == 1e-3 for rows in fine.values() for r in rows)

    def verdicts(rows):
        found = findings.evaluate(rows["speed"], rows["damping"])
        return [(f.number, f.condition, f.verdict) for f in found]

    assert verdicts(auto) == verdicts(fine)
    worst: dict[str, float] = {"max": 0.0, "rms": 0.0, "contact": 0.0}
    kinds = {
        "max": ("max_abs_z_h", "max_abs_tire_deflection", "max_abs_suspension_travel"),
        "rms": ("rms_a_h", "rms_a_b", "rms_tire_deflection", "aw_h", "aw_b"),
        "contact": ("contact_lost_s", "seat_contact_lost_s"),
    }
    for name in fine:
        by_key = {row_key(r): r for r in fine[name]}
        for r in auto[name]:
            f = by_key[row_key(r)]
            for kind, metrics_of_kind in kinds.items():
                for m in metrics_of_kind:
                    if f[m] > 0:
                        worst[kind] = max(worst[kind], relative_gap(r[m], f[m]))
    page = (ROOT / "docs" / "numerics.md").read_text()
    bounds = re.search(
        r"at most ([\d.]+) % in a largest displacement.*?([\d.]+) % in an RMS or a_w.*?"
        r"([\d.]+) % in a contact time",
        page,
        re.S,
    )
    assert bounds, "docs/numerics.md lacks the bounds of the 2 ms rows"
    quoted = [float(b) / 100 for b in bounds.groups()]
    assert worst["max"] <= quoted[0] and worst["rms"] <= quoted[1], (worst, quoted)
    assert worst["contact"] <= quoted[2], (worst, quoted)
    assert worst["max"] > quoted[0] / 2 and worst["rms"] > quoted[1] / 2, (worst, quoted)

"""The bump studies' part of ``report.md``: settings, window, validation, figures, findings.

Every number in the report comes from the run's own CSV rows and validation;
the findings are decided by :mod:`qcfmu.studies.findings` and the report states each
test with the numbers that decide it.  :mod:`qcfmu.studies.paper` puts these
sections, those of the other studies and :func:`files_section` together.
"""

from __future__ import annotations

import datetime as _dt
from pathlib import Path

from qcfmu.comfort import MTVV_RATIO_LIMIT, VDV_RATIO_LIMIT, ratio_rule
from qcfmu.core.parameters import CAR_PARAMETER_NAMES
from qcfmu.results import markdown_table, write_atomic
from qcfmu.studies.figures import FIGURES, max_rel_gap
from qcfmu.studies.findings import evaluate, spring_note
from qcfmu.studies.runner import file_digest
from qcfmu.studies.store import GAP_METRICS, relative

#: The gaps the report tabulates: those of a row's max_rel_gap and the least tire force's.
_GAP_METRICS = (*GAP_METRICS, "min_tire_force")


def _fmt_grid(values, unit: str) -> str:
    v = list(values)
    if len(v) > 4:
        steps = {round(b - a, 9) for a, b in zip(v, v[1:])}
        if len(steps) == 1:
            return f"{v[0]:g} to {v[-1]:g} {unit} every {steps.pop():g} ({len(v)} values)"
    return ", ".join(f"{x:g}" for x in v) + f" {unit}"


def _settings_section(specs, summary, command: str) -> list[str]:
    lines = [
        "## Settings",
        "",
        f"Command: `{command}`",
        "",
        f"Run: {summary.backend}, {summary.workers} worker(s); wall time "
        f"{summary.wall_s:.1f} s for the cases"
        + (" and the validation" if summary.validation is not None else "")
        + ".",
        "",
    ]
    table = []
    for s in specs:
        if s.name == "speed":
            grid = f"v: {_fmt_grid(s.speeds_kmh, 'km/h')}; L: {_fmt_grid(s.lengths, 'm')}"
            fixed = f"K_s = {s.stiffnesses[0]:g} N/m, C_s = {s.dampings[0]:g} N·s/m"
        else:
            grid = f"C_s: {_fmt_grid(s.dampings, 'N·s/m')} on L = {s.lengths[0]:g} m"
            if len(s.lengths) > 1:
                grid += (
                    f", {_fmt_grid(s.dampings_at(s.lengths[1]), 'N·s/m')} on L = "
                    + ", ".join(f"{L:g}" for L in s.lengths[1:])
                    + " m"
                    + (" (a coarser grid: the findings only)" if s.other_dampings else "")
                )
            grid += f"; K_s: {_fmt_grid(s.stiffnesses, 'N/m')}"
            fixed = f"v = {s.speeds_kmh[0]:g} km/h"
        n = f"{summary.reused[s.name]} / {summary.computed[s.name]} / {summary.failed[s.name]}"
        table.append([s.name, grid, fixed, n])
    lines += markdown_table(["study", "grid", "fixed", "cases (reused / computed / failed)"], table)
    s0 = specs[0]
    p = s0.params
    lines += [
        "",
        f"Road: half-sine bump, height h = {s0.height:g} m, the wheel starts "
        f"d = {s0.distance:g} m before it.  Communication and output step "
        f"{s0.step_words()}.",
        "",
        "Car parameters (other than the study variables): "
        + ", ".join(f"{k} = {p[k]:g}" for k in CAR_PARAMETER_NAMES if k not in ("K_s", "C_s"))
        + " (SI units).",
        "",
        f"FMUs: `{Path(s0.car_fmu).name}` (sha256 {file_digest(s0.car_fmu)}…), "
        f"`{Path(s0.road_fmu).name}` (sha256 {file_digest(s0.road_fmu)}…).",
        "",
    ]
    return lines


def _window_section(rows_by_study) -> list[str]:
    lines = [
        "## Metric averaging window (docs/metrics.md)",
        "",
        "Every RMS value (the time-integral RMS; max, min and contact time alike) is taken "
        "over the window from the "
        "moment the wheel meets the bump, t0 = d/v, to the end of the run, which is "
        "3 s after the wheel leaves the bump (t0 + L/v + 3 s).  The window therefore "
        "depends on the case; each CSV row records it (`window_start`, `window_end`, "
        "in s).  A longer window lowers the RMS of the same transient.",
        "",
    ]
    for name, rows in rows_by_study.items():
        if not rows:
            continue
        lo, hi = min(rows, key=_window_length), max(rows, key=_window_length)
        if (lo["window_start"], lo["window_end"]) == (hi["window_start"], hi["window_end"]):
            lines.append(
                f"- {name} study: the same window for every case, {_window(lo)} "
                f"({_window_length(lo):.3f} s)"
            )
            continue
        lines.append(
            f"- {name} study: window length {_window_length(lo):.3f} s to "
            f"{_window_length(hi):.3f} s (e.g. L = {lo['length']:g} m at {lo['speed_kmh']:g} "
            f"km/h: {_window(lo)}; L = {hi['length']:g} m at {hi['speed_kmh']:g} km/h: "
            f"{_window(hi)})"
        )
    return lines + [""]


def _window_length(row) -> float:
    return row["window_end"] - row["window_start"]


def _window(row) -> str:
    """'[1.000, 4.360] s': a row's metric window."""
    return f"[{row['window_start']:.3f}, {row['window_end']:.3f}] s"


def _validation_section(report, out_dir: Path) -> list[str]:
    if report is None:
        return ["## Validation", "", "Not run (`--validation none`).", ""]
    lines = [
        "## Validation",
        "",
        f"Co-simulation of the two FMUs against the exact reference on "
        f"{len(report.results)} cases: **{'PASSED' if report.passed else 'FAILED'}**.",
        "",
        "```",
        report.text(),
        "```",
        "",
    ]
    figures = [Path(f) for f in report.files if Path(f).suffix == ".png"]
    return lines + [f"![{p.stem}]({relative(p, out_dir)})" for p in figures] + [""]


def _gap_section(rows_by_study) -> list[str]:
    gaps = (
        [m, *(f"{max_rel_gap(r, m):.2e}" if r else "–" for r in rows_by_study.values())]
        for m in _GAP_METRICS
    )
    return [
        "## Co-simulation against the reference, case by case",
        "",
        "Each case is also solved exactly (`ref_*` columns).  Largest relative gap "
        "|co-sim − reference| / |reference| over the study:",
        "",
        *markdown_table(["metric", *rows_by_study], gaps),
        "",
    ]


def _figures_section(rows_by_study) -> list[str]:
    lines = [
        "## Figures",
        "",
        "Open markers: FMU co-simulation; line of the same colour: exact reference.",
        "",
    ]
    for study, figs in FIGURES.items():
        if not rows_by_study.get(study):
            continue
        for number, _, _, _, caption in figs:
            lines += [
                f"**Fig. {number}** {caption}",
                "",
                f"![fig{number:02d}](fig{number:02d}.png)",
                "",
            ]
    return lines


def verdict_tables(found) -> list[str]:
    """The verdicts as Markdown tables, each finding's notes below its table: the speed
    study's findings (one test over its bump lengths) and the damping study's, a column
    per bump length (the README and docs/findings.md hold those of the default grids)."""
    lines = []
    for title, group in (
        (
            "Speed study (one test over its bump lengths):",
            [f for f in found if not f.condition],
        ),
        (
            "Damping study, decided on each bump length (the paper does not say which bump "
            "it used; figs. 9-11 show the first length of its grid):",
            [f for f in found if f.condition],
        ),
    ):
        if not group:
            continue
        conditions = list(dict.fromkeys(f.condition or "verdict" for f in group))
        by = {(f.number, f.condition or "verdict"): f for f in group}
        table, notes = [], []
        for n in dict.fromkeys(f.number for f in group):
            first = next(f for f in group if f.number == n)
            cells = [f"**{by[(n, c)].verdict}**" if (n, c) in by else "–" for c in conditions]
            table.append([str(n), first.claim, first.figure, *cells])
            said: dict[str, list[str]] = {}  # one line per note, with the lengths it holds on
            for c in conditions:
                if (n, c) in by and by[(n, c)].note:
                    said.setdefault(by[(n, c)].note, []).append(c)
            for note, where in said.items():
                on = (
                    ""
                    if len(conditions) == 1
                    else " (every length)"
                    if len(where) == len(conditions)
                    else f" ({', '.join(where)})"
                )
                notes.append(f"- {n}{on}: {note}.")
        lines += [title, "", *markdown_table(["#", "finding", "figure", *conditions], table)]
        lines += ["", *notes, ""] if notes else [""]
    return lines


def _findings_section(found) -> list[str]:
    """The verdict tables (:func:`verdict_tables`) and each verdict's test and numbers."""
    lines = ["## The paper's findings (docs/findings.md), tested on this run's data", ""]
    lines += verdict_tables(found)
    for f in found:
        on = f" ({f.condition})" if f.condition else ""
        lines += (
            [
                f"### Finding {f.number}{on}: {f.verdict}",
                "",
                f"*Claim*: {f.claim}.",
                "",
                f"*Test* (`qcfmu.studies.findings.finding{f.number}`): {f.test}.",
                "",
                "*Numbers*:",
                "",
            ]
            + [f"- {n}" for n in f.numbers]
            + [""]
        )
    return lines


def summary_line(found) -> str:
    """'findings 1-3: 2 of 3 shown; findings 4-8 per bump length: L = 1 m 1 of 5, ...'."""
    speed = [f for f in found if not f.condition]
    parts = []
    if speed:
        parts.append(
            f"{sum(f.shown for f in speed)} of {len(speed)} of the speed study's findings shown"
        )
    conditions = list(dict.fromkeys(f.condition for f in found if f.condition))
    if conditions:
        parts.append(
            "of the damping study's, "
            + ", ".join(
                f"{sum(f.shown for f in found if f.condition == c)} of "
                f"{sum(1 for f in found if f.condition == c)} on {c}"
                for c in conditions
            )
        )
    return "; ".join(parts) if parts else "no findings decided"


def _liftoff_section(rows_by_study, unilateral_rows=None, params_by_study=None) -> list[str]:
    """Where the linear tire pulls (the wheel leaves the road), and the unilateral tire's effect.

    ``params_by_study``: {study: its car parameters} (the words of the tire's model)."""
    from qcfmu.studies.liftoff import contact_lines, model_change_lines  # heavy: matplotlib

    lines = [
        "## Where the wheel leaves the road",
        "",
        "The paper's tire is a linear spring: where its force K_t (δ_st + z_y − z_u) would "
        "be negative it pulls the wheel down, which no tire does.  Those cases are marked "
        "with red triangles below their points in the figures; their numbers are those of "
        "the linear model.",
        "",
    ]
    for study, rows in rows_by_study.items():
        for title, part in by_length(study, rows):
            params = (params_by_study or {}).get(study)
            lines += [f"**{title}**", ""] + contact_lines(study, part, "tire", params) + [""]
    for study, rows in (unilateral_rows or {}).items():
        if not (rows and rows_by_study.get(study)):
            continue
        uni = dict(by_length(study, rows))
        for title, part in by_length(study, rows_by_study[study]):
            if title not in uni:
                continue
            lines += [
                f"**{title} with the unilateral tire** (`tire_contact = "
                f"unilateral`: the tire pushes, never pulls; the wheel flies and lands).  "
                f"How much each figure changes (exact reference values; dashed curves "
                f"in the figures):",
                "",
            ]
            lines += model_change_lines(study, part, uni[title]) + [""]
    return lines


def seat_section(rows_by_study, params_by_study=None) -> list[str]:
    """Where the occupant leaves the seat: the linear cushion pulls (docs/hardware.md)."""
    from qcfmu.studies.liftoff import contact_lines  # heavy: matplotlib

    lines = [
        "## Where the occupant leaves the seat",
        "",
        "The paper's seat cushion is a linear spring and damper: where its force on the "
        "occupant, (M_h + M_b) g + K_c (z_s − z_b) + C_c (v_s − v_b) (`seat_force`), would "
        "be negative it pulls the occupant down onto the seat, which no cushion does, and "
        "the occupant's numbers (head and lower-body accelerations) are the linear "
        "model's.  Those cases are marked with purple triangles above their points in the "
        "figures (`seat_contact_lost_s` > 0: the time the cushion does not push; "
        "`min_seat_force`: its least push).  `--param seat_contact=unilateral` runs the "
        "cushion that lets go (docs/hardware.md).",
        "",
    ]
    for study, rows in rows_by_study.items():
        params = (params_by_study or {}).get(study)
        for title, part in by_length(study, rows):
            lines += [f"**{title}**", ""] + contact_lines(study, part, "seat", params) + [""]
    return lines


def by_length(study: str, rows) -> list[tuple[str, list]]:
    """[(title, rows)]: the speed study's rows as one part, the damping study's one part per
    bump length (its curves are per spring on one bump), longest first."""
    if not rows:
        return []
    if study != "damping":
        return [(f"{study} study", list(rows))]
    lengths = sorted({r["length"] for r in rows}, reverse=True)
    return [(f"damping study, L = {L:g} m", [r for r in rows if r["length"] == L]) for L in lengths]


def _springs_section(rows_by_study, params) -> list[str]:
    """What each spring stiffness of the damping study (car ``params``) means for a car."""

    rows = rows_by_study.get("damping")
    if not rows:
        return []
    return [
        "## What the damping study's springs mean for a car",
        "",
        spring_note(sorted({r["K_s"] for r in rows}), params) + ".",
        "",
    ]


def _comfort_section(rows_by_study) -> list[str]:
    """ISO 2631-1 at the seat surface and at the head; the ratio rule of its 6.3.3 decides
    which figures lead (VDV and MTVV where the basic method underestimates)."""
    rows_any = [r for rows in rows_by_study.values() for r in rows]
    if not rows_any or "aw_b" not in rows_any[0]:
        return []
    lines = [
        "## ISO 2631-1 ride comfort at the seat surface and at the head (Wk weighting)",
        "",
        "ISO 2631-1 evaluates comfort where the vibration enters the seated body, the seat "
        "surface: its motion is the lower body's acceleration a_b while the occupant sits "
        "(`aw_b`, `vdv_b`, `mtvv_b`); the paper's measure is the head's (`aw_h`, `vdv_h`). "
        "Each figure is over the case's window (`qcfmu.metrics.ride_metrics`).  These "
        "records are single bumps of a few seconds: the standard's ratio rule (section "
        f"6.3.3) says the basic method a_w underestimates when MTVV/a_w > {MTVV_RATIO_LIMIT:g} "
        f"or VDV/(a_w T^1/4) > {VDV_RATIO_LIMIT:g}, and VDV and MTVV are then the figures to "
        "judge by; the Annex C comfort reaction rests on a_w and underestimates with it.  No "
        "health figure is given for a bump: one bump is not a day's exposure (the random-road "
        "study, `qcfmu study roughness`, gives A(8) and the daily VDV).",
        "",
    ]
    for study, rows in rows_by_study.items():
        if not rows:
            continue
        over = [r for r in rows if ratio_rule(r["mtvv_ratio_b"], r["vdv_ratio_b"])]
        lo_m, hi_m = (f(r["mtvv_ratio_b"] for r in rows) for f in (min, max))
        lo_v, hi_v = (f(r["vdv_ratio_b"] for r in rows) for f in (min, max))
        lines.append(
            f"- {study} study, at the seat: the basic method underestimates in {len(over)} of "
            f"{len(rows)} cases (MTVV/a_w {lo_m:.3g} to {hi_m:.3g}, VDV/(a_w T^1/4) "
            f"{lo_v:.3g} to {hi_v:.3g})."
        )
    lines.append("")
    judged = {True: [], False: []}
    for study, rows in rows_by_study.items():
        x, at = _COMFORT_PICKS[study]
        for r in (r for r in rows if r[x] in at):
            judged[bool(ratio_rule(r["mtvv_ratio_b"], r["vdv_ratio_b"]))].append((study, r))
    vdv, mtvv = ("vdv_b [m/s^1.75]", "vdv_b", ".3f"), ("mtvv_b [m/s²]", "mtvv_b", ".3f")
    for over, title, lead in (
        (
            True,
            "Cases where the ratio rule at the seat calls for the additional methods (VDV "
            "and MTVV first):",
            [vdv, mtvv, ("aw_b [m/s²] (underestimates)", "aw_b", ".3f")],
        ),
        (
            False,
            "Cases where the basic method suffices at the seat (a_w first):",
            [("aw_b [m/s²]", "aw_b", ".3f"), ("comfort_b", "comfort_b", ""), vdv, mtvv],
        ),
    ):
        if judged[over]:
            lines += [title, ""] + _comfort_table(judged[over], lead) + [""]
    return lines + ["All rows are in the CSV files.", ""]


#: The columns every comfort table ends with: (header, row key, format).
_COMFORT_TAIL = (
    ("MTVV/a_w", "mtvv_ratio_b", ".2f"),
    ("VDV/(a_w T^1/4)", "vdv_ratio_b", ".2f"),
    ("aw_h [m/s²]", "aw_h", ".3f"),
    ("vdv_h", "vdv_h", ".3f"),
    ("comfort_h (from aw_h)", "comfort_h", ""),
)


def _comfort_table(pairs, lead) -> list[str]:
    """A table of (study, row) ``pairs``: study, case, the ``lead`` columns, then the rest."""
    cols = [*lead, *_COMFORT_TAIL]
    return markdown_table(
        ["study", "case", *(c[0] for c in cols)],
        (
            [study, _case(study, r), *(format(r[k], fmt) for _, k, fmt in cols)]
            for study, r in pairs
        ),
    )


#: The cases of the comfort tables: (axis, values) per study.
_COMFORT_PICKS = {
    "speed": ("speed_kmh", (10.0, 20.0, 30.0, 40.0)),
    "damping": ("C_s", (500.0, 1500.0, 3000.0)),
}


def _case(study: str, r) -> str:
    if study == "speed":
        return f"L = {r['length']:g} m, {r['speed_kmh']:g} km/h"
    return f"L = {r['length']:g} m, K_s = {r['K_s']:g}, C_s = {r['C_s']:g}"


def bump_report(out_dir, specs, summary, command: str = "qcfmu paper", unilateral_rows=None) -> str:
    """The bump studies' sections of ``report.md`` (from its title to the comfort table).

    ``unilateral_rows``: {study: rows} of the same studies with the unilateral tire.
    """
    out = Path(out_dir)
    rows_by_study = {s.name: summary.rows(s) for s in specs}
    params = {s.name: s.params for s in specs}
    found = evaluate(
        rows_by_study.get("speed"), rows_by_study.get("damping"), params.get("damping")
    )
    failures = [f for s in summary.stores.values() for f in s.failures]
    lines = [
        "# Ride comfort and road holding of the 4-DOF quarter car: the paper's studies "
        "through the FMUs",
        "",
        f"Generated {_dt.datetime.now().isoformat(timespec='seconds')} by qcfmu.  "
        "Mitra & Banerjee (iNaCoMM 2013), figs. 6–11, reproduced by co-simulating "
        "`QuarterCar.fmu` and `RoadProfile.fmu` (FMI 2.0 co-simulation, fmpy master) and "
        "checked case by case against the exact reference solution.",
        "",
    ]
    lines += [
        f"**Summary**: {summary_line(found)}; validation "
        + (
            "not run"
            if summary.validation is None
            else "passed"
            if summary.validation.passed
            else "FAILED"
        )
        + f"; {sum(summary.failed.values())} failed case(s).",
        "",
    ]
    lines += _settings_section(specs, summary, command)
    lines += _window_section(rows_by_study)
    lines += _validation_section(summary.validation, out)
    lines += _findings_section(found)
    lines += _liftoff_section(rows_by_study, unilateral_rows, params)
    lines += seat_section(rows_by_study, params)
    lines += _springs_section(rows_by_study, params.get("damping"))
    lines += _figures_section(rows_by_study)
    lines += _gap_section(rows_by_study)
    lines += _comfort_section(rows_by_study)
    if failures:
        lines += (
            ["## Failed cases", ""]
            + [f"- {f['study']} {f['case']}: {f['error']}" for f in failures]
            + [""]
        )
    return "\n".join(lines)


def files_section(stores, out_dir) -> str:
    """The last section of ``report.md``: every study's CSV (``stores``) and its settings."""
    out = Path(out_dir)
    lines = ["## Files", ""] + [
        f"- `{relative(s.path, out)}` ({len(s.rows)} rows), settings "
        f"in `{relative(s.settings_path, out)}`"
        for s in stores
    ]
    return "\n".join(lines)


def write_tire_models(out: Path, rows: dict, unilateral_rows: dict) -> Path:
    """OUT/tire_models.md: where the linear tire pulls and what the unilateral tire changes."""
    lines = ["# The two tire models: linear (the paper's) and unilateral (lift-off)", ""]
    lines += _liftoff_section(rows, unilateral_rows)
    lines += ["## The paper's findings with either tire", ""]
    lines += findings_side_by_side(rows, unilateral_rows, ("linear tire", "unilateral tire"))
    return write_atomic(Path(out) / "tire_models.md", "\n".join(lines) + "\n")


def findings_side_by_side(rows: dict, other_rows: dict, labels: tuple[str, str]) -> list[str]:
    """A Markdown table of the findings both {study: rows} decide, the verdict on each side
    by side (``labels``: the two columns' words)."""
    base = {(f.number, f.condition): f for f in evaluate(rows.get("speed"), rows.get("damping"))}
    other = evaluate(other_rows.get("speed"), other_rows.get("damping"))
    return markdown_table(
        ["#", "finding", "data", *labels],
        (
            [str(f.number), f.claim, f.condition or "speed study", base[key].verdict, f.verdict]
            for f in other
            if (key := (f.number, f.condition)) in base
        ),
    )

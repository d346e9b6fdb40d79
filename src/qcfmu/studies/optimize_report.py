"""Figures and ``report.md`` of ``qcfmu optimize`` (:mod:`qcfmu.studies.optimize`).

- ``pareto.png``: the objective planes (pairwise for three objectives): every
  evaluation faint (infeasible ones as crosses), the front bold, the default
  car, the paper's recommended K_s = 2500 N/m with C_s = 1500 N·s/m and the
  knee point marked and labelled;
- ``parallel.png``: the design variables along the front, each scaled to its
  bounds, one line per front design coloured by the first objective, the
  knee bold and the default car dashed;
- ``knee.png``: time histories of the knee design against the default car on
  the load cases, co-simulated through the FMUs;
- ``report.md``: settings, budget and timings, the knee design's body mode,
  static deflection, suspension travel and wheel-load variation, each
  constraint's worst value on the front, the front with each design's body
  natural frequency and static suspension deflection, where the two reference
  designs lie against the front, and the engine check.

Where a reference design lies: with the objectives scaled by the front's
span, ``eps`` is the smallest amount by which some front design beats it in
every objective (the additive epsilon indicator).  ``eps <= 0``: no front
design is better in every objective, it lies *on* the front; ``eps <= 0.1``:
*near* it (within 10 % of the front's span); otherwise *far* from it.
"""

from __future__ import annotations

import datetime as _dt
import math
import textwrap
from collections import Counter
from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from qcfmu.core.parameters import UNILATERAL, static_tire_deflection
from qcfmu.metrics import METRICS, static_wheel_load
from qcfmu.plots import save, style
from qcfmu.results import markdown_table, write_atomic
from qcfmu.studies.optimize import (
    DESIGN_FIGURES,
    ENGINE_TEXT,
    MATCH_TOL,
    PAPER_LABEL,
    UNITS,
    Constraint,
    OptimizationResult,
    Setup,
    Variable,
    default_constraints,
    default_variables,
    run_case,
)

#: Engineering-sense flags: the default constraints' bounds.
_SENSE = {c.name: c.bound for c in default_constraints()}
F_BODY_MIN = _SENSE["f_body"]  # Hz
STATIC_DEFLECTION_MAX = _SENSE["static_deflection"]  # m
NEAR = 0.1
#: How a unit of the metric table is written in a figure or the report.
_PRETTY_UNITS = {"m/s2": "m/s²", "m/s1.75": "m/s^1.75", "N.s/m": "N·s/m"}
_MARK = {
    "default car": dict(marker="s", color="k", ms=7),
    PAPER_LABEL: dict(marker="D", color="tab:orange", ms=7),
}


def unit_text(name: str) -> str:
    """The unit of a metric or design figure as the report writes it ('' if it has none)."""
    u = UNITS.get(name, "")
    return "" if u == "1" else _PRETTY_UNITS.get(u, u)


def axis_label(name: str) -> str:
    """An axis label in words: the metric table's meaning and the unit."""
    what = METRICS[name][1] if name in METRICS else DESIGN_FIGURES.get(name, name)
    u = unit_text(name)
    return textwrap.fill(f"{what} [{u}]" if u else f"{what} [-]", 44)


def _design_text(row: Mapping, variables: Sequence[Variable]) -> str:
    """``K_s = 26487 N/m, C_s = 4836.4 N·s/m``: a design's variables with their units."""
    units = {v.name: "" if v.unit == "1" else _PRETTY_UNITS.get(v.unit, v.unit) for v in variables}
    return ", ".join(f"{n} = {row[n]:.5g} {u}".rstrip() for n, u in units.items())


def where_is(ref: Mapping, front: Sequence[Mapping], objectives: Sequence[str]):
    """('on' | 'near' | 'far' | 'infeasible' | 'failed', eps) of a design against the front."""
    if not front:
        return "no front", math.nan
    if not all(math.isfinite(ref.get(o, math.nan)) for o in objectives):
        return "failed", math.nan
    F = np.array([[r[o] for o in objectives] for r in front])
    span = np.ptp(F, axis=0)
    span = np.where(span > 0, span, np.maximum(np.abs(F).max(axis=0), 1e-300))
    p = np.array([ref[o] for o in objectives])
    eps = float(np.min(np.max((p - F) / span, axis=1)))
    word = "on" if eps <= 0 else "near" if eps <= NEAR else "far"
    if ref.get("feasible") != 1:
        word = (
            "infeasible; in objectives "
            + {"on": "on the front", "near": "near the front", "far": "far from it"}[word]
        )
    return word, eps


# ---------------------------------------------------------------- figures


def pareto_figure(res: OptimizationResult, path: Path) -> Path:
    obj = list(res.setup.objectives)
    pairs = [(i, j) for i in range(len(obj)) for j in range(i + 1, len(obj))] or [(0, 0)]
    with style():
        n = len(pairs)
        fig, axes = plt.subplots(1, n, figsize=(4.6 * n, 4.2), squeeze=False)
        ok = [r for r in res.rows if all(math.isfinite(r[o]) for o in obj)]
        feas = [r for r in ok if r["feasible"] == 1]
        infeas = [r for r in ok if r["feasible"] != 1]
        layers = [
            (feas, "o", dict(color="0.55", ms=3, alpha=0.35, mew=0), f"evaluated ({len(ok)})")
        ]
        if infeas:
            kw = dict(color="tab:red", ms=3, alpha=0.3)
            layers.append((infeas, "x", kw, f"infeasible ({len(infeas)})"))
        if res.front:
            layers.append(
                (res.front, "o", dict(color="tab:blue", ms=5), f"Pareto front ({len(res.front)})")
            )
        for ax, (i, j) in zip(axes[0], pairs):

            def xy(rows, i=i, j=j):
                if i == j:
                    return [r["eval"] for r in rows], [r[obj[i]] for r in rows]
                return [r[obj[i]] for r in rows], [r[obj[j]] for r in rows]

            for rows, marker, kw, label in layers:
                ax.plot(*xy(rows), marker, **kw, label=label)
            for lab, r in res.references.items():
                if all(math.isfinite(r[o]) for o in obj):
                    x, y = xy([r])
                    ax.plot(x, y, ls="none", mfc="none", mew=1.6, label=lab, **_MARK[lab])
            if res.knee is not None:
                x, y = xy([res.knee])
                ax.plot(x, y, "*", color="tab:red", ms=14, mec="k", mew=0.6, label="knee point")
                ax.annotate(
                    "knee\n" + _design_text(res.knee, res.setup.variables[:2]),
                    (x[0], y[0]),
                    xytext=(12, 12),
                    textcoords="offset points",
                    fontsize=7,
                    arrowprops={"arrowstyle": "-", "lw": 0.6},
                    bbox={"boxstyle": "round", "fc": "white", "ec": "0.6", "alpha": 0.85},
                )
            ax.set_xlabel("evaluation" if i == j else axis_label(obj[i]))
            ax.set_ylabel(axis_label(obj[j]))
        axes[0][0].legend(fontsize=7, loc="best")
        agg = res.setup.aggregate
        fig.suptitle(
            f"NSGA-II, designs evaluated by the {ENGINE_TEXT[res.setup.engine]}: objectives "
            f"({agg} over {len(res.setup.cases)} load case(s)); all minimised",
            fontsize=10,
        )
        fig.tight_layout()
        return save(fig, path)


def parallel_figure(res: OptimizationResult, path: Path) -> Path:
    setup = res.setup
    names = setup.names
    lo, hi = setup.lower, setup.upper
    with style():
        fig, ax = plt.subplots(figsize=(max(5.0, 1.6 * len(names) + 2), 4.4))
        xs = np.arange(len(names))
        if res.front:
            o = setup.objectives[0]
            vals = np.array([r[o] for r in res.front])
            norm = plt.Normalize(
                vals.min(), vals.max() if vals.max() > vals.min() else vals.min() + 1
            )
            cmap = plt.get_cmap("viridis")
            for r, v in zip(res.front, vals):
                y = (np.array([r[n] for n in names]) - lo) / (hi - lo)
                ax.plot(xs, y, "-o", color=cmap(norm(v)), lw=0.9, ms=3, alpha=0.8)
            sm = plt.cm.ScalarMappable(norm=norm, cmap=cmap)
            fig.colorbar(sm, ax=ax, label=axis_label(o))
        if res.knee is not None:
            y = (np.array([res.knee[n] for n in names]) - lo) / (hi - lo)
            ax.plot(xs, y, "-*", color="tab:red", lw=2.4, ms=12, mec="k", label="knee point")
        d = res.references["default car"]  # always evaluated (run_on)
        y = (np.array([d[n] for n in names]) - lo) / (hi - lo)
        ax.plot(xs, y, "--s", color="k", lw=1.2, ms=5, mfc="none", label="default car")
        ax.set_xticks(
            xs,
            [f"{n}\n[{v.lo:g}, {v.hi:g}] {v.unit}" for n, v in zip(names, setup.variables)],
            fontsize=8,
        )
        ax.set_ylim(-0.05, 1.05)
        ax.set_ylabel("position in its bounds (0 = lower, 1 = upper)")
        ax.set_title(
            f"Design variables along the Pareto front ({len(res.front)} designs)", fontsize=10
        )
        ax.legend(fontsize=7, loc="best")
        return save(fig, path)


def knee_figure(res: OptimizationResult, path: Path, max_cases: int = 3) -> Path | None:
    """Knee design against the default car, co-simulated through the FMUs, per load case."""

    if res.knee is None:
        return None
    setup = res.setup
    cases = setup.cases[:max_cases]
    designs = {  # design, line style
        "knee point": ([res.knee[n] for n in setup.names], dict(color="tab:red", lw=1.3)),
        "default car": (setup.defaults(), dict(color="k", lw=1.0, ls="--")),
    }
    signals = (
        ("a_h", "head acceleration a_h [m/s²]", 1.0),
        ("suspension_travel", "suspension travel z_s − z_u [mm]", 1e3),
        ("tire_deflection", "tire deflection z_y − z_u [mm]", 1e3),
    )
    with style():
        fig, axes = plt.subplots(
            len(signals), len(cases), figsize=(4.8 * len(cases), 7.2), squeeze=False, sharex="col"
        )
        for j, case in enumerate(cases):
            for lab, (x, line) in designs.items():
                r = run_case(setup, case, x, "fmpy")
                for i, (sig, ylab, scale) in enumerate(signals):
                    axes[i][j].plot(r.time, r[sig] * scale, label=lab, **line)
                    axes[i][j].set_ylabel(ylab)
            delta = static_tire_deflection(setup.design(setup.defaults()))
            axes[2][j].axhline(
                -delta * 1e3,
                color="0.5",
                lw=0.8,
                ls=":",
                label=f"lift-off: −δ_st = {-delta * 1e3:.1f} mm",
            )
            if case.random:  # the warm-up the metrics leave out
                for ax in axes[:, j]:
                    ax.axvspan(0.0, case.window[0], color="0.9", zorder=0)
                axes[0][j].text(0.01, 0.02, "warm-up", transform=axes[0][j].transAxes, fontsize=7)
            axes[2][j].legend(fontsize=7, loc="lower right")
            axes[0][j].set_title(textwrap.fill(case.describe(), 60), fontsize=9)
            axes[-1][j].set_xlabel("time [s]")
        axes[0][0].legend(fontsize=7)
        fig.suptitle(
            "Knee point ("
            + _design_text(res.knee, setup.variables)
            + ") against the default car, through the FMUs",
            fontsize=9.5,
        )
        fig.tight_layout()
        return save(fig, path)


def write_figures(res: OptimizationResult) -> list[Path]:
    out = res.out
    files = [pareto_figure(res, out / "pareto.png"), parallel_figure(res, out / "parallel.png")]
    k = knee_figure(res, out / "knee.png")
    return files + ([k] if k else [])


# ---------------------------------------------------------------- report


def _num(v) -> str:
    return "–" if not (isinstance(v, (int, float)) and math.isfinite(v)) else f"{v:.4g}"


def sense_note(row: Mapping) -> str:
    """'' or why a design is unlike any car (soft body mode, long static deflection)."""
    notes = []
    if row["f_body"] < F_BODY_MIN:
        notes.append(f"body mode {row['f_body']:.2f} Hz")
    if row["static_deflection"] > STATIC_DEFLECTION_MAX:
        notes.append(f"static deflection {row['static_deflection']:.2f} m")
    return ", ".join(notes)


def worst_on_front(front: Sequence[Mapping], c: Constraint, cases: Sequence) -> float:
    """A constraint's worst value over the front designs (and every load case)."""
    vals = [v for r in front for v in c.values(r, cases)]
    return max(vals) if c.upper else min(vals)


#: The design figures' columns of the report's tables.
_FIGURE_HEADS = ("f_body [Hz]", "static defl. [m]")


def _figures(row: Mapping) -> tuple[str, str]:
    """A design's body mode and static deflection as the report's tables write them."""
    return f"{row['f_body']:.2f}", f"{row['static_deflection']:.3f}"


def _value(v: float, name: str) -> str:
    u = unit_text(name)
    return f"{_num(v)} {u}".rstrip()


def knee_lines(res: OptimizationResult) -> list[str]:
    """The knee design as an engineer reads it: body mode, static deflection, and per
    load case suspension travel, wheel-load variation, wheel off the road."""
    s, k = res.setup, res.knee
    knee_x = [k[n] for n in s.names]
    lines = [
        f"Knee design: **{_design_text(k, s.variables)}**; "
        + ", ".join(f"`{o}` = {_value(k[o], o)}" for o in s.objectives)
        + ".",
        "",
        f"- body mode (undamped car): {k['f_body']:.3f} Hz; static suspension deflection "
        f"{k['static_deflection'] * 1e3:.1f} mm",
    ]
    for c in s.cases:
        load = k[f"min_tire_force[{c.name}]"] / static_wheel_load(s.design(knee_x))
        lost = k[f"contact_lost_s[{c.name}]"]
        lines.append(
            f"- `{c.name}`: max suspension travel "
            f"{k[f'max_abs_suspension_travel[{c.name}]'] * 1e3:.1f} mm; wheel-load variation "
            f"(RMS dynamic tire force / static load) "
            f"{k[f'rms_wheel_load_variation[{c.name}]'] * 100:.1f} %, smallest wheel load "
            f"{load * 100:.0f} % of the static load"
            + (f", the wheel off the road for {lost * 1e3:.1f} ms" if lost > 0 else "")
        )
    return lines + [""]


def report_lines(res: OptimizationResult, heading: str = "#", max_rows: int = 25) -> list[str]:
    """The report's body (also the optimisation section of ``qcfmu paper``)."""
    s = res.setup
    h2 = heading + "#"
    obj = list(s.objectives)
    tire = "unilateral" if s.params["tire_contact"] == UNILATERAL else "linear (the paper's)"
    law = f"; controller {s.controller} (SuspensionController.fmu)" if s.controller else ""
    lines = [
        f"{heading} Multi-objective design of suspension and seat (NSGA-II)",
        "",
        "Design variables: " + "; ".join(v.text() for v in s.variables) + ".  "
        f"Objectives (minimised, {s.aggregate} over the load cases): "
        + ", ".join(f"`{o}` ({axis_label(o).replace(chr(10), ' ')})" for o in obj)
        + ".  Constraints (a metric's on every load case): "
        + (", ".join(f"`{c}`" for c in s.constraint_labels) or "none")
        + f".  Tire: {tire}{law}.",
        "",
        "Load cases:",
        "",
    ]
    lines += [f"- `{c.name}`: {c.describe()}" for c in s.cases]
    n_eval = len(res.rows)
    n_feas = sum(1 for r in res.rows if r["feasible"] == 1)
    lines += [
        "",
        f"Budget: population {s.pop_size}, {res.generations_done} generation(s), "
        f"seed {s.seed}: {n_eval} designs evaluated ({ENGINE_TEXT[res.setup.engine]}), {n_feas} "
        f"feasible; {res.computed_evaluations} evaluations computed in this run, "
        f"{res.reused_evaluations} reused (the reference designs below included)"
        + (
            f", {res.resumed_generations} generation(s) resumed from the checkpoint"
            if res.resumed_generations
            else ""
        )
        + f".  Wall time {res.wall_s:.1f} s ({res.backend}, {res.workers} worker(s)).",
        "",
    ]
    for c in s.cases:
        key = f"contact_lost_s[{c.name}]"
        lost = [r for r in res.rows if math.isfinite(r.get(key, math.nan)) and r[key] > 0]
        if lost:
            on_front = sum(1 for r in res.front if r[key] > 0)
            lines += [
                f"On `{c.name}` the wheel left the road in {len(lost)} of {n_eval} designs "
                f"({on_front} of them on the front).",
                "",
            ]
    if res.infeasible:
        worst = Counter(
            g for r in res.rows for g in s.constraint_labels if 0 < r.get(f"g:{g}", 0) < math.inf
        )
        lines += [
            f"**No design met the constraints** ({', '.join(s.constraint_labels)}): "
            f"none of the {n_eval} evaluated designs is feasible ("
            + ", ".join(f"`{g}` violated by {n}" for g, n in worst.items())
            + ").  There is no front; relax the constraints or widen the bounds.",
            "",
        ]
        return lines
    k = res.knee
    lines += [
        f"{h2} Knee point",
        "",
        f"The front has {len(res.front)} designs; the knee point is the one nearest the "
        "ideal point, objectives scaled to [0, 1] over the front.",
        "",
        *knee_lines(res),
    ]
    if s.constraints:
        lines += [
            "Each constraint's worst value on the front: "
            + "; ".join(
                f"`{c.label}`: {_value(worst_on_front(res.front, c, s.cases), c.name)}"
                for c in s.constraints
            )
            + ".",
            "",
        ]
    refs = []
    for lab, r in res.references.items():
        word, eps = where_is(r, res.front, obj)
        eps_t = f" (eps = {eps:.3f})" if math.isfinite(eps) else ""
        feasible = "yes" if r["feasible"] == 1 else "no"
        refs.append([lab, *(_num(r[o]) for o in obj), *_figures(r), feasible, f"{word}{eps_t}"])
    lines += [
        f"{h2} Reference designs against the front",
        "",
        *markdown_table(["design", *obj, *_FIGURE_HEADS, "feasible", "where"], refs),
        "",
        "*where* (against the front): eps is the smallest margin (in units of the front's span of "
        "each objective) by which some front design beats the design in every "
        f"objective; eps <= 0: on the front, <= {NEAR:g}: near, otherwise far.",
        "",
    ]
    paper = res.references.get(PAPER_LABEL)
    if paper is not None:
        note = sense_note(paper)
        if note:
            lines += [
                f"The paper's recommended K_s = 2500 N/m gives a {note}: no car has "
                "that (passenger cars have a body mode of about 1–1.5 Hz and some 0.1–0.25 m "
                "of static deflection), and the default constraints exclude it.",
                "",
            ]
    flagged = [r for r in res.front if sense_note(r)]
    lines += [
        f"{h2} The front",
        "",
        f"Engineering sense: {len(flagged)} of {len(res.front)} front designs have a body "
        f"mode below {F_BODY_MIN:g} Hz or a static suspension deflection above "
        f"{STATIC_DEFLECTION_MAX:g} m (column *note*).",
        "",
    ]
    shown = (
        res.front
        if len(res.front) <= max_rows
        else [res.front[int(i)] for i in np.linspace(0, len(res.front) - 1, max_rows)]
    )
    cells = (
        [*(f"{r[n]:.5g}" for n in s.names), *(_num(r[o]) for o in obj), *_figures(r)]
        + [sense_note(r) + (" (knee)" if r is k else "")]
        for r in shown
    )
    lines += markdown_table([*s.names, *obj, *_FIGURE_HEADS, "note"], cells)
    if len(shown) < len(res.front):
        lines.append(
            f"\n({len(shown)} of {len(res.front)} shown, spread along the first "
            f"objective; all in `pareto.csv`.)"
        )
    lines += ["", f"{h2} Check by the other engine", "", *check_lines(res), ""]
    return lines


def check_lines(res: OptimizationResult) -> list[str]:
    """What the other engine's re-evaluation of the front found."""
    gap, left = res.max_gap, res.unchecked
    n = len(res.check)
    text = f"Every front design was re-evaluated by the {res.check_engine_text()}"
    if len(left) == n:
        return [f"{text}; none could be checked: {left[0]}."]
    verdict = "match" if gap <= MATCH_TOL else "do NOT match"
    text += (
        f": the largest relative gap of the objectives over the {n - len(left)} designs it "
        f"could check is {gap:.2e}; the engines {verdict} to {MATCH_TOL:g}"
        + (
            ""
            if gap <= MATCH_TOL
            else " (the co-simulation's error at this communication step; a smaller "
            "`--comm-step` closes it, see docs/optimize.md)"
        )
        + "."
    )
    if left:
        text += f"  {len(left)} could not be checked: {left[0]}."
    return [text]


def write_report(res: OptimizationResult, command: str = "qcfmu optimize") -> Path:
    lines = report_lines(res)
    lines[1:1] = [
        "",
        f"Generated {_dt.datetime.now().isoformat(timespec='seconds')} by `{command}`.",
    ]
    figs = [
        ("pareto.png", "Objective planes"),
        ("parallel.png", "Design variables along the front"),
        ("knee.png", "Knee point against the default car (through the FMUs)"),
    ]
    lines += ["## Figures", ""] + [f"![{t}]({f})" for f, t in figs if (res.out / f).exists()]
    lines += [
        "",
        "## Files",
        "",
        "- `evaluations.csv`: every design with its objectives, "
        "constraints (`g:*`, met when <= 0) and per-case metrics",
        "- `pareto.csv`: the front, with the other engine's objectives and the gap",
        "- `checkpoint.pkl`: the algorithm after the last finished generation (the same "
        "command continues from it)",
        "",
    ]
    return write_atomic(res.out / "report.md", "\n".join(lines) + "\n")


#: The small budget of the optimisation section of ``qcfmu paper``.
PAPER_BUDGET = {"pop_size": 8, "generations": 2, "engine": "reference"}


def paper_setup(params: Mapping[str, float] | None = None, car_fmu=None, road_fmu=None) -> Setup:
    """The default problem with :data:`PAPER_BUDGET`: the exact reference evaluates the
    designs, the front is then re-evaluated through the FMUs."""
    names = {v.name for v in default_variables()}
    return Setup(
        default_variables(),
        params={k: v for k, v in (params or {}).items() if k not in names},
        car_fmu=car_fmu,
        road_fmu=road_fmu,
        **PAPER_BUDGET,
    )


def paper_section(res: OptimizationResult) -> str:
    """The optimisation's section of ``report.md`` (figures and its own report in its folder)."""
    pareto_figure(res, res.out / "pareto.png")  # the other figures: `qcfmu optimize`
    write_report(res, "qcfmu paper (optimisation section)")
    rel = res.out.name
    lines = report_lines(res, heading="##", max_rows=8)
    lines += [
        f"![Objective planes]({rel}/pareto.png)",
        "",
        f"A small budget (population {res.setup.pop_size}, {res.setup.generations} generations); "
        f"`qcfmu optimize` runs the full search (docs/optimize.md).  Files in `{rel}/`.",
        "",
    ]
    return "\n".join(lines)

"""Figures of the parameter studies: the paper's figs. 6-11 (PNG, matplotlib Agg).

Each figure draws one curve per bump length (figs. 6-8, against speed in
km/h) or per spring stiffness (figs. 9-11, against C_s in N.s/m): the FMU
co-simulation as open markers and the exact reference as a line of the same
colour, so where they agree the markers sit on the line.  Each curve has its own
marker and line width and its markers sit at its own points (:data:`CURVE_MARKERS`,
:data:`CURVE_WIDTHS`), so curves that lie on each other stay visible.  The largest
relative gap between the two over the plotted points is printed under the
figure, with the metric averaging window.  Displacements are drawn in mm.

Every case where a link was out of contact is marked beside its point, never
on it (:data:`qcfmu.plots.CONTACT_MARKS`): the wheel off the road (red, below:
the linear tire pulls, or the unilateral one flies), the occupant off the seat
(purple, above: the linear cushion pulls, or the unilateral one does not push)
and the suspension on a stop (brown), each decided by its contact time
(:data:`qcfmu.metrics.CONTACT_TIMES`) > 0.  Figs. 7 and 10 also draw the
largest tire *extension* z_u - z_y (dotted) against the lift-off threshold,
the static tire deflection (labelled beside the axes): the wheel leaves the
road where the extension crosses it (max |tire deflection| mixes compression,
which has no such threshold, with extension).  Figs. 9-11 state each spring's
body natural frequency and static suspension deflection in the legend.  With
``compare_rows`` (the same study with other links: the unilateral tire, or the
hardware study's paper car) its reference curves are drawn dashed.  The title
names the study's piecewise-linear links.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.lines import Line2D

from qcfmu.metrics import CONTACT_TIMES, relative_gap
from qcfmu.plots import CONTACT_MARKS, contact_words, links_words, mark_cases, save, style
from qcfmu.studies.findings import curves_of, spring_facts

#: The metric, y label, scale to display unit and what the caption calls it of each of the
#: three figures of a study (figs. 6-8 against speed, figs. 9-11 against C_s).
_PANELS = (
    ("rms_a_h", "RMS head acceleration [m/s²]", 1.0, "Ride comfort (RMS acceleration)"),
    (
        "max_abs_tire_deflection",
        "road holding: max |tire deflection $z_y - z_u$| [mm]",
        1e3,
        "Road holding",
    ),
    ("max_abs_z_h", "max |head displacement $z_h$| [mm]", 1e3, "Head displacement"),
)
#: (figure number, metric, y label, scale to display unit, caption) per study.
FIGURES = {
    study: tuple(
        (first + i, metric, label, scale, f"{what} vs. {against}")
        for i, (metric, label, scale, what) in enumerate(_PANELS)
    )
    for study, first, against in (
        ("speed", 6, "vehicle velocity for different bump widths"),
        ("damping", 9, "damping coefficient for different spring stiffnesses"),
    )
}
_AXES = {
    "speed": ("length", "speed_kmh", "vehicle speed v [km/h]", "L = {:g} m"),
    "damping": ("K_s", "C_s", "suspension damping $C_s$ [N·s/m]", "$K_s$ = {:g} N/m"),
}


def _curves(rows, group, x, y):
    """{curve: array of rows (x, co-simulation's y, reference's y)}, x ascending."""
    return {g: np.column_stack(a) for g, a in curves_of(rows, group, x, y, f"ref_{y}").items()}


def max_rel_gap(rows, metric: str) -> float:
    """max |co-sim - reference| / |reference| of ``metric`` over ``rows``."""
    gaps = [relative_gap(r[metric], r[f"ref_{metric}"]) for r in rows]
    return max(gaps) if gaps else float("nan")


#: Each curve's own marker and line width (the first widest), so curves that lie on each
#: other stay apart: the wider line shows round the narrower one, and on a dense grid (10
#: points per curve or more) the co-simulation's markers of curve j of n sit at the points
#: j, j + n, j + 2n, ... only.
CURVE_MARKERS = ("o", "s", "^", "D", "v", "P")
CURVE_WIDTHS = (2.4, 1.6, 1.0, 0.7, 0.5, 0.4)
#: The default words of the dashed comparison curves (the bump studies' unilateral rerun).
COMPARE_LABEL = "unilateral tire (the wheel flies and lands)"


def flagged(rows, kind: str) -> list:
    """The rows where link ``kind`` ('tire', 'seat', 'stops') was out of contact: its
    contact time (:data:`qcfmu.metrics.CONTACT_TIMES`) > 0 ([] if the rows lack it)."""
    column = CONTACT_TIMES[kind]
    return [r for r in rows if r.get(column, 0.0) > 0]


def draw_study_figure(
    study: str,
    number: int,
    rows,
    note: str = "",
    static_deflection: float | None = None,
    compare_rows=None,
    params=None,
    compare_label: str = COMPARE_LABEL,
):
    """Fig. ``number`` of ``study`` from its rows: the matplotlib figure (see
    :func:`study_figures`)."""
    _, metric, ylabel, scale, caption = {f[0]: f for f in FIGURES[study]}[number]
    group, xcol, xlabel, fmt = _AXES[study]
    curves = _curves(rows, group, xcol, metric)
    gap = max_rel_gap(rows, metric)
    fig, ax = plt.subplots(figsize=(6.8, 4.6))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    handles = []
    facts = spring_facts(curves, params) if study == "damping" else {}
    compare = _curves(compare_rows, group, xcol, metric) if compare_rows else {}
    extension = (
        _curves(rows, group, xcol, "max_tire_extension")
        if metric == "max_abs_tire_deflection" and rows and "max_tire_extension" in rows[0]
        else {}
    )
    others = (  # curves drawn in each curve's colour: (curves, style, width, alpha, legend)
        (compare, "--", 1.1, None, f"dashed: {compare_label}"),
        (extension, ":", 1.0, 0.8, "dotted: max tire extension $z_u - z_y$"),
    )
    n = len(curves)
    for j, (g, a) in enumerate(curves.items()):
        c, marker = colors[j % len(colors)], CURVE_MARKERS[j % len(CURVE_MARKERS)]
        lw = CURVE_WIDTHS[min(j, len(CURVE_WIDTHS) - 1)]
        every = max(1, len(a) // 40) * (n if len(a) >= 10 * n else 1)  # dense: staggered
        ax.plot(a[:, 0], a[:, 2] * scale, "-", color=c, lw=lw, gid=f"reference-{j}")
        ax.plot(
            a[j % every :: every, 0],
            a[j % every :: every, 1] * scale,
            ls="none",
            marker=marker,
            color=c,
            ms=4.5,
            mfc="none",
            mew=1.0,
            zorder=3,
            gid=f"cosim-{j}",
        )
        label = fmt.format(g)
        if g in facts:
            f_body, sag = facts[g]
            label += f" (body mode {f_body:.2f} Hz, static sag {sag * 1e3:.0f} mm)"
        handles.append(Line2D([], [], color=c, lw=lw, marker=marker, mfc="none", label=label))
        for other, ls, width, alpha, _ in others:
            if g in other:
                ax.plot(other[g][:, 0], other[g][:, 2] * scale, ls, color=c, lw=width, alpha=alpha)
    for other, ls, width, _, label in others:
        if other:
            handles.append(Line2D([], [], color="0.2", ls=ls, lw=width, label=label))
    for kind in CONTACT_MARKS:
        lost = flagged(rows, kind)
        if lost:
            words = f"{contact_words(kind, params)} ({len(lost)} cases)"
            handles.append(
                mark_cases(
                    ax, kind, [r[xcol] for r in lost], [r[metric] * scale for r in lost], words
                )
            )
    if static_deflection is not None and metric == "max_abs_tire_deflection":
        y = static_deflection * scale
        ax.axhline(y, color="0.45", ls=(0, (6, 3)), lw=0.8, gid="lift-off-threshold")
        ax.annotate(
            f"lift-off\nthreshold\n{y:.1f} mm",
            (1.01, y),
            xycoords=("axes fraction", "data"),
            va="center",
            fontsize=7,
            color="0.35",
            annotation_clip=False,
        )
    ax.legend(handles=handles, fontsize=7.5, loc="best")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    links = links_words(params)
    ax.set_title(
        f"Fig. {number} {caption}" + (f"\nwith the {links}" if links else ""), fontsize=9.5
    )
    sub = f"lines: exact reference; open markers: FMU co-simulation (max relative gap {gap:.1e})"
    ax.text(
        0.0,
        -0.16,
        sub + (f"; {note}" if note else ""),
        transform=ax.transAxes,
        fontsize=7,
        color="0.3",
        va="top",
        wrap=True,
    )
    return fig


def study_figures(study: str, rows, out_dir, **drawing) -> list[Path]:
    """All three figures of ``study`` ('speed': 6-8, 'damping': 9-11) from its rows into
    ``out_dir/figNN.png``; [] without rows.

    ``drawing``: the options of :func:`draw_study_figure` (``note``, ``static_deflection``,
    ``compare_rows``: rows of the same study with other links, drawn dashed and named
    ``compare_label``; ``params``: the study's car parameters, for the title's links, the
    words of the contact marks and the damping legend's spring facts).
    """
    files = []
    for number, *_ in FIGURES[study] if rows else ():  # no rows, no figures
        with style():
            fig = draw_study_figure(study, number, rows, **drawing)
            files.append(save(fig, Path(out_dir) / f"fig{number:02d}.png"))
    return files

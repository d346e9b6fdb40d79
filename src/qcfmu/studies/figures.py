"""Figures of the parameter studies: the paper's figs. 6-11 (PNG, matplotlib Agg).

Each figure draws one curve per bump length (figs. 6-8, against speed in
km/h) or per spring stiffness (figs. 9-11, against C_s in N.s/m): the FMU
co-simulation as open markers and the exact reference as a line of the same
colour, so where they agree the markers sit on the line.  The largest
relative gap between the two over the plotted points is printed under the
title, with the metric averaging window.  Displacements are drawn in mm.

Figs. 6-8 mark with a red cross every case where the (linear) tire pulls the
wheel down, i.e. where a real wheel would leave the road (``contact_lost``).
Figs. 7 and 10 also draw the largest tire *extension* z_u - z_y (dotted) against the
lift-off threshold, the static tire deflection: the wheel leaves the road where
the extension crosses it (max |tire deflection| mixes compression, which has no
such threshold, with extension).  Figs. 9-11 state each spring's body natural
frequency and static suspension deflection in the legend.  With
``compare_rows`` (the same study with the unilateral tire) its reference
curves are drawn dashed.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.lines import Line2D

from qcfmu.core.parameters import UNILATERAL
from qcfmu.plots import save, style
from qcfmu.studies.findings import spring_facts

#: (figure number, metric, y label, scale to display unit, caption) per study.
FIGURES = {
    "speed": (
        (
            6,
            "rms_a_h",
            "RMS head acceleration [m/s²]",
            1.0,
            "Ride comfort (RMS acceleration) vs. vehicle velocity for different bump widths",
        ),
        (
            7,
            "max_abs_tire_deflection",
            "road holding: max |tire deflection $z_y - z_u$| [mm]",
            1e3,
            "Road holding vs. vehicle velocity for different bump widths",
        ),
        (
            8,
            "max_abs_z_h",
            "max |head displacement $z_h$| [mm]",
            1e3,
            "Head displacement vs. vehicle velocity for different bump widths",
        ),
    ),
    "damping": (
        (
            9,
            "rms_a_h",
            "RMS head acceleration [m/s²]",
            1.0,
            "Ride comfort (RMS acceleration) vs. damping coefficient for different spring "
            "stiffnesses",
        ),
        (
            10,
            "max_abs_tire_deflection",
            "road holding: max |tire deflection $z_y - z_u$| [mm]",
            1e3,
            "Road holding vs. damping coefficient for different spring stiffnesses",
        ),
        (
            11,
            "max_abs_z_h",
            "max |head displacement $z_h$| [mm]",
            1e3,
            "Head displacement vs. damping coefficient for different spring stiffnesses",
        ),
    ),
}
_AXES = {
    "speed": ("length", "speed_kmh", "vehicle speed v [km/h]", "L = {:g} m"),
    "damping": ("K_s", "C_s", "suspension damping $C_s$ [N·s/m]", "$K_s$ = {:g} N/m"),
}


def _curves(rows, group, x, y):
    out: dict = {}
    for r in rows:
        out.setdefault(r[group], []).append((r[x], r[y], r[f"ref_{y}"]))
    return {g: np.array(sorted(v)) for g, v in out.items()}


def max_rel_gap(rows, metric: str) -> float:
    """max |co-sim - reference| / |reference| of ``metric`` over ``rows``."""
    gaps = [
        abs(r[metric] - r[f"ref_{metric}"]) / max(abs(r[f"ref_{metric}"]), 1e-300) for r in rows
    ]
    return max(gaps) if gaps else float("nan")


def study_figure(
    study: str,
    number: int,
    rows,
    out_dir,
    note: str = "",
    static_deflection: float | None = None,
    compare_rows=None,
    params=None,
) -> Path:
    """Draw fig. ``number`` of ``study`` from its rows into ``out_dir/figNN.png``.

    ``compare_rows``: rows of the same study with the unilateral tire (dashed);
    ``params``: the study's car parameters (the damping legend's spring facts).
    """
    spec = {f[0]: f for f in FIGURES[study]}[number]
    _, metric, ylabel, scale, caption = spec
    group, xcol, xlabel, fmt = _AXES[study]
    curves = _curves(rows, group, xcol, metric)
    gap = max_rel_gap(rows, metric)
    with style():
        fig, ax = plt.subplots(figsize=(6.8, 4.6))
        colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
        handles = []
        facts = {}
        if study == "damping":
            facts = spring_facts(curves, params)
        compare = _curves(compare_rows, group, xcol, metric) if compare_rows else {}
        extension = (
            _curves(rows, group, xcol, "max_tire_extension")
            if metric == "max_abs_tire_deflection" and rows and "max_tire_extension" in rows[0]
            else {}
        )
        for j, (g, a) in enumerate(curves.items()):
            c = colors[j % len(colors)]
            every = max(1, len(a) // 40)
            ax.plot(a[:, 0], a[:, 2] * scale, "-", color=c, lw=1.4)
            ax.plot(a[::every, 0], a[::every, 1] * scale, "o", color=c, ms=4.5, mfc="none", mew=1.0)
            label = fmt.format(g)
            if g in facts:
                f_body, sag = facts[g]
                label += f" (body mode {f_body:.2f} Hz, static sag {sag * 1e3:.0f} mm)"
            handles.append(Line2D([], [], color=c, lw=1.4, marker="o", mfc="none", label=label))
            if g in compare:
                b = compare[g]
                ax.plot(b[:, 0], b[:, 2] * scale, "--", color=c, lw=1.1)
            if g in extension:
                e = extension[g]
                ax.plot(e[:, 0], e[:, 2] * scale, ":", color=c, lw=1.1)
        if compare:
            handles.append(
                Line2D(
                    [],
                    [],
                    color="k",
                    ls="--",
                    lw=1.1,
                    label="unilateral tire (lift-off), exact reference",
                )
            )
        if extension:
            handles.append(
                Line2D(
                    [],
                    [],
                    color="k",
                    ls=":",
                    lw=1.1,
                    label="max tire extension $z_u - z_y$ (exact)",
                )
            )
        lost = [r for r in rows if r.get("contact_lost")]
        if lost:
            ax.plot(
                [r[xcol] for r in lost],
                [r[metric] * scale for r in lost],
                "x",
                color="r",
                ms=5,
                mew=1.2,
                zorder=5,
            )
            unilateral = (params or {}).get("tire_contact") == UNILATERAL
            what = (
                "the wheel is in the air (unilateral tire)"
                if unilateral
                else "linear tire pulls: the wheel leaves the road"
            )
            handles.append(
                Line2D(
                    [],
                    [],
                    color="r",
                    ls="none",
                    marker="x",
                    mew=1.2,
                    label=f"{what} ({len(lost)} cases)",
                )
            )
        if static_deflection is not None and metric == "max_abs_tire_deflection":
            ax.axhline(static_deflection * scale, color="0.4", ls="--", lw=0.9)
            handles.append(
                Line2D(
                    [],
                    [],
                    color="0.4",
                    ls="--",
                    lw=0.9,
                    label=f"lift-off threshold: extension = static tire "
                    f"deflection {static_deflection * 1e3:.1f} mm",
                )
            )
        handles += [
            Line2D([], [], color="k", lw=1.4, label="exact reference (line)"),
            Line2D(
                [],
                [],
                color="k",
                ls="none",
                marker="o",
                mfc="none",
                label="FMU co-simulation (markers)",
            ),
        ]
        ax.legend(handles=handles, fontsize=7.5, loc="best")
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.set_title(f"Fig. {number} {caption}", fontsize=9.5)
        sub = f"co-simulation vs reference: max relative gap {gap:.1e}"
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
        return save(fig, Path(out_dir) / f"fig{number:02d}.png")


def study_figures(
    study: str,
    rows,
    out_dir,
    note: str = "",
    static_deflection: float | None = None,
    compare_rows=None,
    params=None,
) -> list[Path]:
    """All three figures of ``study`` ('speed': 6-8, 'damping': 9-11); [] without rows."""
    if not rows:
        return []
    return [
        study_figure(study, f[0], rows, out_dir, note, static_deflection, compare_rows, params)
        for f in FIGURES[study]
    ]

"""Figures (matplotlib, Agg backend; PNG files) and the one plot style of qcfmu.

Every figure of the package (validation, study figures, ISO 8608 roughness)
is drawn inside :func:`style` and written by :func:`save`.  Every function
takes data already computed (results, reports) and a path, and returns the
path it wrote.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from qcfmu.core.parameters import (  # noqa: E402
    ON,
    UNILATERAL,
    car_parameters,
    nonlinear_links,
    unknown_name_message,
)

#: The rc settings of every qcfmu figure.
STYLE = {
    "figure.dpi": 110,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "font.size": 9,
    "axes.spines.top": False,
    "axes.spines.right": False,
}
#: The four bodies' displacements and their words in the figures.
DISPLACEMENTS = {
    "z_h": "head z_h",
    "z_b": "lower body z_b",
    "z_s": "sprung mass z_s",
    "z_u": "wheel z_u",
}


def style():
    """Context manager: draw in the qcfmu style (``with style(): fig, ax = plt.subplots()``)."""
    return plt.rc_context(STYLE)


def save(fig, path) -> Path:
    """Write ``fig`` to ``path`` (PNG, tight bounding box), close it, return the path."""
    path = Path(path)
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)
    return path


# ------------------------------------------------------- links out of contact

#: How every figure shows a link out of contact (:data:`qcfmu.metrics.CONTACT_TIMES`):
#: its colour (a run's spans, a study case's mark), the marker of a study case and how
#: far that mark sits from the case's point [points, + above]: beside the point, never
#: on it, so the co-simulation's marker stays visible.
CONTACT_MARKS = {
    "tire": ("tab:red", "v", -6.5),
    "seat": ("tab:purple", "^", 6.5),
    "stops": ("tab:brown", "s", -12.0),
}


def contact_words(kind: str, params: Mapping | None = None) -> str:
    """What link ``kind`` out of contact means for the car ``params`` (None: links unknown).

    'tire': the wheel off the road (the linear tire pulls, or the unilateral tire is in
    the air); 'seat': the occupant off the seat (the linear cushion pulls, or the
    unilateral cushion does not push); 'stops': the suspension on a stop.
    """
    if kind not in CONTACT_MARKS:
        raise ValueError(unknown_name_message("link", kind, CONTACT_MARKS))
    if kind == "stops":
        return "suspension on a bump or rebound stop"
    option = {"tire": "tire_contact", "seat": "seat_contact"}[kind]
    what = {"tire": "wheel off the road", "seat": "occupant off the seat"}[kind]
    if params is None or option not in params:
        return what
    unilateral = car_parameters(params)[option] == UNILATERAL
    how = {
        ("tire", False): "the linear tire pulls",
        ("tire", True): "in the air: unilateral tire",
        ("seat", False): "the linear cushion pulls",
        ("seat", True): "the unilateral cushion does not push",
    }[kind, unilateral]
    return f"{what} ({how})"


def links_words(params: Mapping | None) -> str:
    """The car's piecewise-linear links in words ('' for the paper's linear car)."""
    words = {
        "tire": "unilateral tire",
        "seat_cushion": "unilateral seat cushion",
        "damper": "bilinear damper",
        "bump_stops": "bump stops",
    }
    return ", ".join(words[k] for k in nonlinear_links(car_parameters(params)))


def mark_cases(ax, kind: str, x, y, label: str):
    """Mark the study cases at (``x``, ``y``) where link ``kind`` is out of contact, beside
    their points (:data:`CONTACT_MARKS`); returns the marks (a Line2D, ``gid``
    ``contact-<kind>``)."""
    from matplotlib.transforms import offset_copy  # heavy: matplotlib

    color, marker, dy = CONTACT_MARKS[kind]
    beside = offset_copy(ax.transData, fig=ax.figure, x=0.0, y=dy, units="points")
    (marks,) = ax.plot(
        x,
        y,
        ls="none",
        marker=marker,
        ms=3.8,
        mew=0,
        color=color,
        transform=beside,
        zorder=4,
        label=label,
        gid=f"contact-{kind}",
    )
    return marks


def out_of_contact(table: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Where each link of a run's columns is out of contact: {'tire', 'seat', 'stops'}:
    boolean arrays (``contact`` or ``seat_contact`` 0, ``stop_force`` not 0); a link
    whose column is missing is left out."""
    out = {}
    for kind, column in (("tire", "contact"), ("seat", "seat_contact")):
        if column in table:
            out[kind] = np.asarray(table[column]) == 0
    if "stop_force" in table:
        out["stops"] = np.asarray(table["stop_force"]) != 0
    return out


def shade_spans(ax, t, off, kind: str, label: str) -> None:
    """Shade the times ``t`` where ``off`` (link ``kind`` out of contact) over the panel."""
    ax.fill_between(
        t,
        0,
        1,
        where=off,
        color=CONTACT_MARKS[kind][0],
        alpha=0.15,
        lw=0,
        transform=ax.get_xaxis_transform(),
        label=label,
        gid=f"contact-{kind}",
    )


def validation_timeseries(sim, ref, title: str, path) -> Path:
    """Co-simulation (markers) over the reference (line), and their difference."""
    with style():
        fig, axes = plt.subplots(
            4, 1, figsize=(8, 9), sharex=True, gridspec_kw={"height_ratios": [2, 2, 2, 1.4]}
        )
        t = sim.time
        every = max(1, len(t) // 120)
        for ax, names, unit in (
            (axes[0], ("z_y", "z_u", "z_s", "z_h"), "m"),
            (axes[1], ("a_h", "a_s"), "m/s²"),
            (axes[2], ("tire_deflection", "suspension_travel"), "m"),
        ):
            for n in names:
                (line,) = ax.plot(ref.time, ref[n], lw=1.2, label=f"{n} reference")
                ax.plot(
                    t[::every],
                    sim[n][::every],
                    "o",
                    ms=2.5,
                    mfc="none",
                    color=line.get_color(),
                    label=f"{n} co-simulation",
                )
            ax.set_ylabel(unit)
            ax.legend(fontsize=7, ncol=2, loc="upper right")
        for n in ("z_h", "z_s", "z_u"):
            axes[3].semilogy(t, np.abs(sim[n] - ref[n]) + 1e-18, lw=0.8, label=f"|Δ{n}|")
        axes[3].axhline(1e-6, color="k", ls="--", lw=0.8, label="tolerance 1 µm")
        axes[3].set_ylabel("|error| m")
        axes[3].set_xlabel("time [s]")
        axes[3].legend(fontsize=7, ncol=4)
        axes[0].set_title(f"Co-simulation of the two FMUs against the exact reference\n{title}")
        return save(fig, path)


def convergence(report, path) -> Path:
    """Max displacement error against communication step (log-log), with slopes 2 and 3.

    The steps are labelled in plain numbers (ms); each case has its own marker
    and line style, so curves that lie on each other stay visible; the slope
    guides sit below the data; the legend is outside the axes.
    """
    from matplotlib.ticker import FixedLocator, NullLocator  # heavy: matplotlib

    markers = "osD^vP*Xh<>"
    with style():
        fig, ax = plt.subplots(figsize=(9.5, 4.8))
        hs_all, lows = [], []
        for j, r in enumerate(r for r in report.results if r.orders):
            hs = np.array(sorted(r.orders))
            es = np.array([r.orders[h] for h in hs])
            hs_all += list(hs)
            lows.append(es.min())
            ax.loglog(
                hs * 1e3,
                es,
                marker=markers[j % len(markers)],
                ms=5 + (j % 3),
                mfc="none" if j % 2 else None,
                lw=1,
                ls=("-", "--", "-.", ":")[j % 4],
                label=f"{r.case.name} (p = {r.observed_order:.2f})",
            )
        if hs_all:
            h = np.array(sorted(set(hs_all)))
            bottom = min(lows) / 4  # below every curve
            for p, ls in ((2, (0, (1, 1))), (3, (0, (6, 2)))):
                ax.loglog(
                    h * 1e3,
                    bottom * (h / h.min()) ** p / 2 ** (3 - p),
                    color="0.45",
                    ls=ls,
                    lw=1.2,
                    label=f"slope {p} (guide)",
                )
            ax.xaxis.set_major_locator(FixedLocator(h * 1e3))
            ax.xaxis.set_minor_locator(NullLocator())
            ax.set_xticklabels([f"{x:g}" for x in h * 1e3])
        ax.axhline(1e-6, color="r", lw=0.8, ls="-.", label="tolerance 1 µm")
        ax.set_xlabel("communication step [ms]")
        ax.set_ylabel("max |displacement error| [m]")
        ax.set_title("Convergence of the co-simulation (second-order hold)")
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
        return save(fig, path)


def frequency_response(fr, path) -> Path:
    """Gain (log-log) and phase of every body from the road, natural frequencies marked.

    ``fr`` is a :class:`qcfmu.frequency.FrequencyResponse`.  Top: the displacement
    transmissibilities z/z_y; middle: their phases; bottom: the head
    acceleration a_h/z_y, raw and ISO 2631-1 Wk-weighted.
    """
    f = fr.frequency
    with style():
        fig, axes = plt.subplots(
            3, 1, figsize=(8, 9.5), sharex=True, gridspec_kw={"height_ratios": [2.2, 1.5, 2]}
        )
        for s, label in DISPLACEMENTS.items():
            axes[0].loglog(f, fr.gain(s), lw=1.3, label=label)
            axes[1].semilogx(f, fr.phase(s), lw=1.1, label=label)
        axes[0].axhline(1.0, color="k", lw=0.6)
        axes[0].set_ylabel("transmissibility |z / z_y| [m/m]")
        axes[1].set_ylabel("phase [deg]")
        axes[2].loglog(f, fr.gain("a_h"), lw=1.3, label="head acceleration |a_h / z_y|")
        axes[2].loglog(
            f,
            fr.weighted_head(),
            lw=1.3,
            ls="--",
            label="Wk-weighted head acceleration |Wk| |a_h / z_y| (ISO 2631-1)",
        )
        axes[2].set_ylabel("[(m/s²) per m of road]")
        axes[2].set_xlabel("frequency [Hz]")
        for i, (fn, zeta) in enumerate(fr.natural_frequencies()):
            for k, ax in enumerate(axes):
                ax.axvline(
                    fn,
                    color="0.4",
                    lw=0.8,
                    ls=":",
                    label="natural frequencies" if (i == 0 and k != 1) else None,
                )
            axes[0].annotate(
                f"{fn:.2f} Hz\nζ = {zeta:.2f}",
                (fn, 1.0),
                xytext=(3, 6),
                textcoords="offset points",
                fontsize=7,
            )
        for ax, loc in zip(axes, ("lower left", "lower left", "lower center")):
            ax.legend(fontsize=7, loc=loc)
        axes[0].set_title("Frequency response of the quarter car from the road (exact state space)")
        return save(fig, path)


def run_overview(
    table, title: str, path, static_load: float | None = None, params: Mapping | None = None
) -> Path:
    """One run at a glance from its CSV columns (``table``: {column: array}, ``time`` first).

    Panels: road z_y; the four displacements; head acceleration a_h; tire force
    with the lift-off threshold (0 N) and the static load; the seat cushion's force
    on the occupant with its threshold (0 N); suspension travel with the stops'
    clearances when they are on.  Where a link is out of contact its panel is
    shaded (:func:`out_of_contact`, :data:`CONTACT_MARKS`).  Panels whose columns
    are missing are left out.  Displacements in mm.  ``params``: the run's car
    parameters (the words of each link's model; None: unknown).
    """
    t = table["time"]
    disp = [(c, n) for c, n in DISPLACEMENTS.items() if c in table]
    panels = [  # (name, columns with labels, unit, scale, the link it shows)
        ("road", [("z_y", "road z_y")], "mm", 1e3, None),
        ("displacements", disp, "mm", 1e3, None),
        ("head acceleration", [("a_h", "head a_h")], "m/s²", 1.0, None),
        ("tire force", [("tire_force", "tire force F_t")], "N", 1.0, "tire"),
        (
            "seat force",
            [("seat_force", "seat force F_seat (the cushion on the occupant)")],
            "N",
            1.0,
            "seat",
        ),
        ("suspension travel", [("suspension_travel", "z_s − z_u")], "mm", 1e3, "stops"),
    ]
    panels = [p for p in panels if p[1] and all(c in table for c, _ in p[1])]
    if not panels:
        raise ValueError(
            "the CSV has none of the columns z_y, z_h, z_b, z_s, z_u, a_h, "
            "tire_force, seat_force, suspension_travel"
        )
    off = out_of_contact(table)
    p = car_parameters(params) if params is not None else None
    with style():
        fig, axes = plt.subplots(
            len(panels), 1, figsize=(8, 1.9 * len(panels) + 0.8), sharex=True, squeeze=False
        )
        for ax, (name, cols, unit, scale, link) in zip(axes[:, 0], panels):
            for c, label in cols:
                ax.plot(t, table[c] * scale, lw=1.1, label=label)
            marks = []  # (y, colour, width, style, label) of the panel's reference lines
            if link in ("tire", "seat"):
                what = "lift-off" if link == "tire" else "separation"
                marks.append((0.0, CONTACT_MARKS[link][0], 0.9, "--", f"0 N: the {what} threshold"))
            if link == "tire" and static_load is not None:
                marks.append((static_load, "0.5", 0.8, ":", f"static load {static_load:.0f} N"))
            if link == "stops" and p is not None and p["bump_stops"] == ON:
                stop, compression = CONTACT_MARKS["stops"][0], p["stop_clearance_compression"]
                marks.append((-compression * scale, stop, 0.8, ":", "the stops' clearances"))
                marks.append((p["stop_clearance_rebound"] * scale, stop, 0.8, ":", None))
            for y, color, lw, ls, label in marks:
                ax.axhline(y, color=color, lw=lw, ls=ls, label=label)
            if link in off and off[link].any():
                shade_spans(ax, t, off[link], link, contact_words(link, params))
            ax.set_ylabel(f"{name} [{unit}]", fontsize=8)
            ax.legend(fontsize=7, loc="upper right")
        axes[-1, 0].set_xlabel("time [s]")
        axes[0, 0].set_title(title, fontsize=9.5)
        return save(fig, path)

"""Figures (matplotlib, Agg backend; PNG files) and the one plot style of qcfmu.

Every figure of the package (validation, study figures, ISO 8608 roughness)
is drawn inside :func:`style` and written by :func:`save`.  Every function
takes data already computed (results, reports) and a path, and returns the
path it wrote.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

#: The rc settings of every qcfmu figure.
STYLE = {
    "figure.dpi": 110,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "font.size": 9,
    "axes.spines.top": False,
    "axes.spines.right": False,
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
    names = {
        "z_h": "head z_h",
        "z_b": "lower body z_b",
        "z_s": "sprung mass z_s",
        "z_u": "wheel z_u",
    }
    with style():
        fig, axes = plt.subplots(
            3, 1, figsize=(8, 9.5), sharex=True, gridspec_kw={"height_ratios": [2.2, 1.5, 2]}
        )
        for s, label in names.items():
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
        axes[0].legend(fontsize=7, loc="lower left")
        axes[1].legend(fontsize=7, loc="lower left")
        axes[2].legend(fontsize=7, loc="lower center")
        axes[0].set_title("Frequency response of the quarter car from the road (exact state space)")
        return save(fig, path)


def run_overview(table, title: str, path, static_load: float | None = None) -> Path:
    """One run at a glance from its CSV columns (``table``: {column: array}, ``time`` first).

    Panels: road z_y; the four displacements; head acceleration a_h; tire force
    with the lift-off threshold (0 N) and the static load; suspension travel.
    Panels whose columns are missing are left out.  Displacements in mm.
    """
    t = table["time"]
    panels = []
    if "z_y" in table:
        panels.append(("road", [("z_y", "road z_y")], "mm", 1e3))
    disp = [
        (c, n)
        for c, n in (
            ("z_h", "head z_h"),
            ("z_b", "lower body z_b"),
            ("z_s", "sprung mass z_s"),
            ("z_u", "wheel z_u"),
        )
        if c in table
    ]
    if disp:
        panels.append(("displacements", disp, "mm", 1e3))
    if "a_h" in table:
        panels.append(("head acceleration", [("a_h", "head a_h")], "m/s²", 1.0))
    if "tire_force" in table:
        panels.append(("tire force", [("tire_force", "tire force F_t")], "N", 1.0))
    if "suspension_travel" in table:
        panels.append(("suspension travel", [("suspension_travel", "z_s − z_u")], "mm", 1e3))
    if not panels:
        raise ValueError(
            "the CSV has none of the columns z_y, z_h, z_b, z_s, z_u, a_h, "
            "tire_force, suspension_travel"
        )
    with style():
        fig, axes = plt.subplots(
            len(panels), 1, figsize=(8, 1.9 * len(panels) + 0.8), sharex=True, squeeze=False
        )
        for ax, (name, cols, unit, scale) in zip(axes[:, 0], panels):
            for c, label in cols:
                ax.plot(t, table[c] * scale, lw=1.1, label=label)
            if name == "tire force":
                F = table["tire_force"]
                ax.axhline(
                    0.0,
                    color="r",
                    lw=0.9,
                    ls="--",
                    label="lift-off threshold F_t = 0 (below: the linear tire pulls)",
                )
                if static_load is not None:
                    ax.axhline(
                        static_load,
                        color="0.5",
                        lw=0.8,
                        ls=":",
                        label=f"static load {static_load:.0f} N",
                    )
                off = (table["contact"] == 0) if "contact" in table else (F < 0)
                if off.any():
                    ax.fill_between(
                        t,
                        0,
                        1,
                        where=off,
                        color="r",
                        alpha=0.12,
                        lw=0,
                        transform=ax.get_xaxis_transform(),
                        label="wheel off the road",
                    )
            ax.set_ylabel(f"{name} [{unit}]", fontsize=8)
            ax.legend(fontsize=7, loc="upper right")
        axes[-1, 0].set_xlabel("time [s]")
        axes[0, 0].set_title(title, fontsize=9.5)
        return save(fig, path)

"""Passive against controlled suspensions: ``qcfmu study control``.

Roads (code: road): 1 = the paper's city bump (1 m long, 0.1 m high) at 10 km/h,
2 = the same bump at 40 km/h, 3 = ISO 8608 class C at 50 km/h, 4 = class C at
90 km/h (``duration`` seconds of road; several seeds).  On each road:

- the **passive trade-off curve**: the two FMUs with the car's damper C_s swept
  (``dampings``);
- each **control law** of SuspensionController.fmu at its default parameters
  (three FMUs, qcfmu.cosim.master): the active laws keep the default C_s, the
  semi-active laws replace it (C_s = 0, the controlled damper is the whole damper).

Metrics (:func:`qcfmu.metrics.ride_metrics`), over the window from the wheel
meeting the road piece (plus ``warmup`` on the random roads) to the end of the
run: ISO 2631-1 Wk-weighted RMS head acceleration ``aw_h`` [m/s2] and its VDV
``vdv_h`` [m/s^1.75]; RMS and max dynamic tire deflection
``rms_tire_deflection``, ``max_abs_tire_deflection`` [m]; max suspension travel
``max_abs_suspension_travel`` [m]; time with a negative tire force
``contact_lost_s`` [s]; peak actuator force ``max_abs_F_act`` [N]; mean
actuator power ``mean_power`` [W] (F_act (v_s - v_u)); and the energy the
damper dissipates ``dissipated_energy`` [J] (the passive C_s's, or the
controlled damper's: -integral of the power).

Rows are keyed by (road, seed, law, C_s) and run on the studies' runner
(:mod:`qcfmu.studies.runner`: in parallel, stored as they finish, reused on
a rerun).  Figures: the comfort / road-holding plane per road
(passive curve, each law a point) and time histories of the city bump at 10 km/h.
The finding (:func:`finding`) says which law beats every passive damper on both
axes, on which roads, and by how much -- decided by the rows.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from qcfmu import metrics
from qcfmu.core.controller import Controller
from qcfmu.core.parameters import (
    DEFAULT_STEP,
    LAWS,
    LQR_DEFLECTIONS,
    LQR_STATES,
    SEMI_ACTIVE_LAWS,
    ParameterError,
    car_parameters,
    controller_parameters,
    law_code,
)
from qcfmu.core.road import RoadSpec
from qcfmu.cosim.system import CONTROLLER_FMU
from qcfmu.results import markdown_table
from qcfmu.studies.roughness import DEFAULT_DURATION, DEFAULT_SEEDS, DEFAULT_WARMUP, random_road
from qcfmu.studies.runner import Engine, study_id
from qcfmu.studies.store import relative

ROADS = {
    1: "city bump 10 km/h",
    2: "city bump 40 km/h",
    3: "ISO 8608 C 50 km/h",
    4: "ISO 8608 C 90 km/h",
}
CONTROLLED = tuple(law for law in LAWS if law != "passive")
_BODIES = {"h": "head", "b": "lower body", "s": "sprung mass", "u": "wheel"}
DEFAULT_DAMPINGS = (250.0, 500.0, 750.0, 1000.0, 1250.0, 1649.03, 2000.0, 2500.0, 3000.0, 4000.0)
#: The quick grid of ``qcfmu paper --control quick`` (keyword arguments of :func:`cases`).
QUICK = {"seeds": (0,), "dampings": (500.0, 1000.0, 1649.03, 2500.0, 4000.0), "duration": 5.0}
KEY = ("road", "seed", "law", "C_s")
METRICS = (
    "aw_h",
    "vdv_h",
    "rms_tire_deflection",
    "max_abs_tire_deflection",
    "max_abs_suspension_travel",
    "contact_lost_s",
    "max_abs_F_act",
    "mean_power",
    "dissipated_energy",
)
COLUMNS = (*KEY, *METRICS)


@dataclass(frozen=True)
class ControlCase:
    """One run: road (1-4), seed, law (code, 1 = passive), C_s [N.s/m]; all a worker needs."""

    road: int
    seed: int
    law: int
    C_s: float
    duration: float  # s of random road
    warmup: float  # s
    comm_step: float  # s
    params: tuple = ()  # ((name, value), ...) fixed car parameters (all but C_s)
    controller: tuple = ()  # ((name, value), ...) controller parameters of every law

    study = "control"
    key_columns = KEY

    @property
    def key(self):
        return (self.road, self.seed, self.law, self.C_s)

    @property
    def cost(self) -> float:
        """Simulated time [s] / comm step, three FMUs costing half as much again as two."""
        stop = self.road_spec().default_stop_time if self.road in (1, 2) else self.duration
        return stop / self.comm_step * (1.0 if self.law == 1 else 1.5)

    def evaluate(self) -> dict:
        return evaluate(self)

    def road_spec(self):

        if self.road in (1, 2):
            return RoadSpec.from_kmh(
                10.0 if self.road == 1 else 40.0, profile="bump", height=0.1, length=1.0
            )
        return random_road(50.0 if self.road == 3 else 90.0, "C", self.seed, self.duration)

    def describe(self) -> str:
        return f"{ROADS[self.road]} seed {self.seed} {LAWS[self.law - 1]} C_s={self.C_s:g} N.s/m"


def simulate(case: ControlCase):
    """The run of one case: two FMUs for passive, three for a law."""
    from qcfmu.cosim import master as cosim  # heavy: fmpy

    spec = case.road_spec()
    stop = spec.default_stop_time if case.road in (1, 2) else spec.t_leave
    law = None if case.law == 1 else {**dict(case.controller), "law": case.law}
    car = {**dict(case.params), "C_s": case.C_s}
    return cosim.simulate(spec, car, stop, case.comm_step, controller=law), spec


def evaluate(case: ControlCase) -> dict:
    """The row of one case (see the module docstring)."""
    res, spec = simulate(case)
    m = metrics.ride_metrics(res, spec.t_enter + (case.warmup if case.road in (3, 4) else 0.0))
    return {**dict(zip(KEY, case.key)), **{k: m[k] for k in METRICS}}


@dataclass(frozen=True)
class ControlSpec:
    """The study's grid (its cases) and fixed settings; ``folder`` relative to the run's."""

    grid: tuple
    folder: str = ""
    name: str = "control"

    key_columns = KEY

    def columns(self) -> list[str]:
        return list(COLUMNS)

    def cases(self) -> list[ControlCase]:
        return list(self.grid)

    def settings(self) -> dict:
        first = self.grid[0]
        return {
            "duration_s": first.duration,
            "warmup_s": first.warmup,
            "comm_step_s": first.comm_step,
            "roads": ROADS,
            "laws": list(LAWS),
            "car": {k: v for k, v in car_parameters(dict(first.params)).items() if k != "C_s"},
            "controller": dict(first.controller),
            "units": {k: metrics.METRIC_UNITS.get(k, "1") for k in COLUMNS},
        }


def cases(
    roads: Sequence[int] = (1, 2, 3, 4),
    seeds: Sequence[int] = DEFAULT_SEEDS,
    dampings: Sequence[float] = DEFAULT_DAMPINGS,
    laws: Sequence[str] = CONTROLLED,
    duration: float = DEFAULT_DURATION,
    warmup: float = DEFAULT_WARMUP,
    comm_step: float = DEFAULT_STEP,
    params: Mapping[str, float] | None = None,
    controller: Mapping[str, float] | None = None,
) -> list[ControlCase]:
    """Every case of the grid (the bumps have one seed: they are not random).

    ``params``: car parameters fixed over the study (C_s is the grid's); ``controller``:
    controller parameters for every law (``c_sky``, ``F_max``, ...).
    """
    if "C_s" in (params or {}):
        raise ParameterError(
            "--param C_s: the control study sweeps C_s itself; give the passive dampings "
            "with --dampings (the semi-active laws replace the damper, the active ones keep "
            "the car's default C_s)"
        )
    car = tuple(sorted({k: v for k, v in car_parameters(params).items() if k != "C_s"}.items()))
    given = dict(controller or {})
    if "law" in given:
        raise ParameterError("--param law: the control study runs every law; leave it out")
    controller_parameters(given)  # each value checked against its range here
    ctl = tuple(sorted(given.items()))
    if not dampings:
        raise ParameterError("dampings: at least one passive C_s is needed (the trade-off curve)")
    bad = [r for r in roads if r not in ROADS]
    if bad:
        raise ParameterError(
            f"road {bad[0]!r} is unknown; allowed: "
            + ", ".join(f"{k} = {v}" for k, v in ROADS.items())
        )
    if not (math.isfinite(duration) and duration > 0 and 0 <= warmup < duration):
        raise ParameterError(
            f"duration = {duration!r} s and warmup = {warmup!r} s: need 0 <= warmup < duration"
        )
    cs = [car_parameters(C_s=c)["C_s"] for c in dampings]
    codes = [law_code(law) for law in laws]
    out = []
    default_cs = car_parameters()["C_s"]
    for road in roads:
        for seed in (0,) if road in (1, 2) else tuple(int(s) for s in seeds):
            fixed = (duration, warmup, comm_step, car, ctl)
            out += [ControlCase(road, seed, 1, c, *fixed) for c in cs]
            for code in codes:
                c = 0.0 if LAWS[code - 1] in SEMI_ACTIVE_LAWS else default_cs
                out.append(ControlCase(road, seed, code, c, *fixed))
    return out


def run(out_dir: str | Path, grid: Sequence[ControlCase], **engine) -> dict:
    """Compute the missing cases of ``grid`` into out_dir/control.csv; figures, finding
    (:func:`finish`).  ``engine``: the options of :class:`~qcfmu.studies.runner.Engine`."""
    spec = ControlSpec(tuple(grid))
    with Engine(out_dir, fmus={"controller": CONTROLLER_FMU}, desc="control", **engine) as e:
        return finish(spec, e.run([spec]), e.out)


def paper_grid(size: str, comm_step: float = DEFAULT_STEP) -> list[ControlCase]:
    """The grid of ``qcfmu paper --control quick|full`` (quick: one seed, 5 passive
    dampings, 5 s of random road; full: the study's defaults)."""
    kw = {} if size == "full" else QUICK
    return cases(comm_step=comm_step, **kw)


def grid_note(grid: Sequence[ControlCase]) -> str:
    """'' if ``grid`` holds the full study's seeds, passive dampings and random-road
    duration (the defaults of :func:`cases`); else a sentence saying that a smaller grid
    decided the finding, and how it is smaller."""
    rough = [c for c in grid if c.road not in (1, 2)]
    seeds = sorted({c.seed for c in rough})
    dampings = sorted({c.C_s for c in grid if c.law == 1})
    duration = min((c.duration for c in rough), default=DEFAULT_DURATION)
    smaller = []
    if rough and len(seeds) < len(DEFAULT_SEEDS):
        smaller.append(f"{len(seeds)} seed(s) instead of {len(DEFAULT_SEEDS)}")
    if rough and duration < DEFAULT_DURATION:
        smaller.append(f"{duration:g} s of random road instead of {DEFAULT_DURATION:g} s")
    if len(dampings) < len(DEFAULT_DAMPINGS):
        smaller.append(
            f"{len(dampings)} passive dampings instead of {len(DEFAULT_DAMPINGS)} (the best "
            f"passive damper of a coarser sweep is easier to beat)"
        )
    if not smaller:
        return ""
    return (
        f"**A quick grid decided this**: {', '.join(smaller)}.  The full study "
        f"(`qcfmu study control`, or `qcfmu paper --control full`) decides on more data and "
        f"may differ, above all where a law wins by a few per cent."
    )


def finish(spec: ControlSpec, summary, out: Path) -> dict:
    """Figures and finding of a finished run of ``spec`` (rows in ``out/<folder>``).

    Returns {"rows", "csv", "figures", "finding" (text), "grid_note" (:func:`grid_note`),
    "computed", "reused", "failed", "wall_s"}.
    """
    name = study_id(spec)
    rows = summary.rows(spec)
    folder = Path(out) / spec.folder
    history = folder / "control_time.png"  # depends on the settings only: drawn once
    if summary.computed[name] or not history.is_file():
        time_history_figure(history, spec.grid[0].comm_step)
    figures = [plane_figure(rows, folder / "control_plane.png"), history]
    return {
        "rows": rows,
        "csv": str(summary.stores[name].path),
        "figures": [str(f) for f in figures],
        "finding": finding(rows),
        "grid_note": grid_note(spec.grid),
        "computed": summary.computed[name],
        "reused": summary.reused[name],
        "failed": summary.failed[name],
        "wall_s": summary.wall_s,
    }


# -- analysis ---------------------------------------------------------------------------------


def summary(rows) -> dict:
    """{road: {"passive": [(C_s, means)], law name: means}}: means over the seeds."""
    out: dict = {}
    for road in sorted({int(r["road"]) for r in rows}):
        rr = [r for r in rows if int(r["road"]) == road]
        passive = [r for r in rr if int(r["law"]) == 1]
        dampings = sorted({r["C_s"] for r in passive})
        entry = {"passive": [(c, _means([r for r in passive if r["C_s"] == c])) for c in dampings]}
        for code in sorted({int(r["law"]) for r in rr if int(r["law"]) != 1}):
            entry[LAWS[code - 1]] = _means([r for r in rr if int(r["law"]) == code])
        out[road] = entry
    return out


def _means(rows) -> dict:
    """Each metric's mean over ``rows`` (the seeds of a case)."""
    return {k: float(np.mean([r[k] for r in rows])) for k in METRICS}


def _default_passive(entry) -> dict:
    """The means of the passive sweep's C_s nearest the car's default 1649.03 N.s/m."""
    return min(entry["passive"], key=lambda p: abs(p[0] - 1649.03))


def finding(rows) -> str:
    """Which law beats every passive damper on both axes (a_w at the head, RMS tire
    deflection), on which roads, and by how much -- from the rows."""
    s = summary(rows)
    lines = [
        "A law *beats every passive damper* on a road when its weighted head "
        "acceleration a_w and its RMS tire deflection are both below those of every C_s "
        "of the passive sweep (means over the seeds).",
        "",
    ]
    winners: dict[str, list] = {}
    for road, entry in s.items():
        passive = entry["passive"]
        best_aw = min(p[1]["aw_h"] for p in passive)
        best_td = min(p[1]["rms_tire_deflection"] for p in passive)
        for law, m in ((law, entry[law]) for law in CONTROLLED if law in entry):
            if m["aw_h"] < best_aw and m["rms_tire_deflection"] < best_td:
                winners.setdefault(law, []).append(
                    (road, 1 - m["aw_h"] / best_aw, 1 - m["rms_tire_deflection"] / best_td)
                )
    if not winners:
        lines.append(
            "- **No law** beats every passive damper on both axes on any road: each "
            "law trades comfort against road holding like the passive curve does, or "
            "lies on the passive curve's far side."
        )
    for law, wins in winners.items():
        where = "; ".join(
            f"{ROADS[r]} (a_w {g_aw:.0%} below the best passive, tire "
            f"deflection {g_td:.0%} below the best passive)"
            for r, g_aw, g_td in wins
        )
        lines.append(
            f"- **{law}** beats every passive damper on {len(wins)} of {len(s)} roads: {where}."
        )
    lines += [
        "",
        "Per road, each law against the passive default C_s = 1649.03 N.s/m "
        "(change of a_w / RMS tire deflection; negative = better):",
        "",
    ]
    changes = (
        [ROADS[road], *(_change(entry.get(law), _default_passive(entry)[1]) for law in CONTROLLED)]
        for road, entry in s.items()
    )
    return "\n".join(lines + markdown_table(["road", *CONTROLLED], changes))


def _change(m: dict | None, ref: dict) -> str:
    """'-12% / +3%': a law's a_w and RMS tire deflection against ``ref``'s ('' without it)."""
    if m is None:
        return ""
    return f"{m['aw_h'] / ref['aw_h'] - 1:+.0%} / {m['rms_tire_deflection'] / ref['rms_tire_deflection'] - 1:+.0%}"


def lqr_benefit(rows) -> dict:
    """lqr-active against the best passive damper on comfort, per road, from the rows.

    {road: {"C_s": the passive C_s with the least a_w at the head (means over the
    seeds), "aw_gain": 1 - a_w(LQR) / a_w(that damper) (> 0: more comfortable),
    "td_ratio", "travel_ratio": the LQR's RMS tire deflection and max suspension
    travel over that damper's (<= 1: no worse), "peak_F": the LQR's peak force [N]}}.
    """
    out = {}
    for road, entry in summary(rows).items():
        if "lqr-active" not in entry:
            continue
        c, best = min(entry["passive"], key=lambda p: p[1]["aw_h"])
        m = entry["lqr-active"]
        out[road] = {
            "C_s": c,
            "aw_gain": 1.0 - m["aw_h"] / best["aw_h"],
            "td_ratio": m["rms_tire_deflection"] / best["rms_tire_deflection"],
            "travel_ratio": m["max_abs_suspension_travel"] / best["max_abs_suspension_travel"],
            "peak_F": m["max_abs_F_act"],
        }
    return out


def lqr_benefit_markdown(rows) -> str:
    """The table of :func:`lqr_benefit` (docs/control.md quotes it)."""
    header = ["road", "best passive C_s [N·s/m]", "head a_w", "RMS tire deflection"]
    cells = (
        [ROADS[road], f"{b['C_s']:g}", f"{-b['aw_gain']:+.0%}", f"{b['td_ratio'] - 1:+.0%}"]
        + [f"{b['travel_ratio'] - 1:+.0%}", f"{b['peak_F']:.0f}"]
        for road, b in lqr_benefit(rows).items()
    )
    return "\n".join(markdown_table([*header, "max travel", "peak F_act [N]"], cells))


def lqr_gains_markdown() -> str:
    """The default lqr-active gains on the default car, a table (docs/control.md quotes it)."""
    gains = Controller({"law": "lqr-active"}, car_parameters()).gain
    meaning = {name: f"{what}: {formula}" for name, formula, what in LQR_DEFLECTIONS}
    meaning.update({f"v_{b}": f"{n} velocity, through the washout" for b, n in _BODIES.items()})
    units = {name: "N/m" if name.startswith("d") else "N·s/m" for name in LQR_STATES}
    cells = ([n, meaning[n], f"{g:.4g} {units[n]}"] for n, g in zip(LQR_STATES, gains))
    return "\n".join(markdown_table(["state", "what", "gain"], cells))


def plane_figure(rows, path: Path) -> Path:
    """The comfort / road-holding plane of each road: the passive curve, each law a point."""
    import matplotlib.pyplot as plt  # heavy: matplotlib

    from qcfmu.plots import save, style  # heavy: matplotlib

    s = summary(rows)
    n = len(s)
    with style():
        fig, axes = plt.subplots(
            1 if n <= 2 else 2, min(n, 2), figsize=(11, 4.2 if n <= 2 else 8), squeeze=False
        )
        markers = dict(zip(CONTROLLED, "o s ^ D v P".split()))
        for ax, (road, entry) in zip(axes.flat, s.items()):
            cs = [p[0] for p in entry["passive"]]
            x = [p[1]["aw_h"] for p in entry["passive"]]
            y = [p[1]["rms_tire_deflection"] * 1e3 for p in entry["passive"]]
            ax.plot(x, y, "-", color="0.4", lw=1.5, label="passive, C_s swept")
            ax.scatter(x, y, color="0.4", s=12, zorder=3)
            for c, xi, yi in zip(cs, x, y):
                ax.annotate(
                    f"{c:g}",
                    (xi, yi),
                    fontsize=6,
                    color="0.35",
                    xytext=(3, 3),
                    textcoords="offset points",
                )
            for law, m in ((law, entry[law]) for law in CONTROLLED if law in entry):
                ax.scatter(
                    m["aw_h"],
                    m["rms_tire_deflection"] * 1e3,
                    marker=markers[law],
                    s=45,
                    zorder=4,
                    label=law,
                )
            ax.set_title(ROADS[road], fontsize=10)
            ax.set_xlabel("head a_w, Wk-weighted RMS [m/s$^2$] (comfort: lower is better)")
            ax.set_ylabel("RMS tire deflection [mm] (road holding)")
        for ax in list(axes.flat)[n:]:
            ax.axis("off")
        handles, labels = axes.flat[0].get_legend_handles_labels()
        fig.legend(handles, labels, fontsize=8, loc="center right")
        fig.suptitle(
            "Comfort / road-holding plane: the passive trade-off curve (C_s in N.s/m) "
            "and each control law",
            fontsize=10,
        )
        fig.tight_layout(rect=(0.0, 0.0, 0.82, 0.97))
        return save(fig, path)


#: The laws of the time histories (besides the passive car).
_HISTORY_LAWS = ("skyhook-active", "skyhook-semi", "lqr-active")


def time_history_figure(path: Path, comm_step: float = DEFAULT_STEP) -> Path:
    """Head displacement, sprung-mass acceleration and F_act on the city bump at 10 km/h."""
    import matplotlib.pyplot as plt  # heavy: matplotlib

    from qcfmu.plots import save, style  # heavy: matplotlib

    with style():
        fig, axes = plt.subplots(3, 1, figsize=(9, 7.5), sharex=True)
        shown = cases(
            (1,), dampings=(car_parameters()["C_s"],), laws=_HISTORY_LAWS, comm_step=comm_step
        )
        for case in shown:  # passive at the default C_s, then each law
            res, _ = simulate(case)
            t = res.time
            axes[0].plot(t, res["z_h"] * 1e3, lw=1, label=LAWS[case.law - 1])
            axes[1].plot(t, res["a_s"], lw=1)
            axes[2].plot(t, res.signals.get("F_act", np.zeros_like(t)), lw=1)
        axes[0].set_ylabel("head z_h [mm]")
        axes[1].set_ylabel("sprung mass a_s [m/s$^2$]")
        axes[2].set_ylabel("F_act [N]")
        axes[2].set_xlabel("time [s]")
        axes[0].legend(fontsize=8)
        fig.suptitle(
            "City bump (1 m x 0.1 m) at 10 km/h: passive (C_s = 1649 N.s/m) against "
            "three laws (semi-active: C_s = 0)",
            fontsize=10,
        )
        fig.tight_layout()
        return save(fig, path)


#: The per-law table's columns after road and law: (header, metrics, scale, format); two
#: metrics share a cell as "a / b".
PER_LAW = (
    ("a_w [m/s2]", ("aw_h",), 1.0, ".3g"),
    ("VDV [m/s^1.75]", ("vdv_h",), 1.0, ".3g"),
    ("RMS / max tire defl. [mm]", ("rms_tire_deflection", "max_abs_tire_deflection"), 1e3, ".3g"),
    ("max travel [mm]", ("max_abs_suspension_travel",), 1e3, ".3g"),
    ("contact lost [s]", ("contact_lost_s",), 1.0, ".3g"),
    ("peak F [N]", ("max_abs_F_act",), 1.0, ".4g"),
    ("mean power [W]", ("mean_power",), 1.0, ".3g"),
    ("dissipated [J]", ("dissipated_energy",), 1.0, ".3g"),
)


def markdown(result: dict, out: Path) -> str:
    """The report section of a run."""
    figs = [relative(f, out) for f in result["figures"]]
    rows = result["rows"]
    s = summary(rows)
    lines = [
        "## Semi-active and active suspension against the passive one",
        "",
        "The paper's future scope, done the way system-level co-simulation does it: "
        "SuspensionController.fmu closes the loop through the car's F_act "
        "(docs/control.md). Passive: the C_s sweep; each law at its default parameters "
        "(semi-active laws with C_s = 0).",
        "",
        f"![comfort / road-holding plane]({figs[0]})",
        "",
        f"![time histories]({figs[1]})",
        "",
        "### Finding",
        "",
        *([result["grid_note"], ""] if result.get("grid_note") else []),
        result["finding"],
        "",
        "### Per law (means over the seeds)",
        "",
    ]
    cells = []
    for road, entry in s.items():
        ref = _default_passive(entry)
        items = [(f"passive C_s={ref[0]:g}", ref[1])] + [
            (law, entry[law]) for law in CONTROLLED if law in entry
        ]
        for name, m in items:
            numbers = (" / ".join(f"{m[k] * k_s:{f}}" for k in ks) for _, ks, k_s, f in PER_LAW)
            cells.append([ROADS[road], name, *numbers])
    lines += markdown_table(["road", "law", *(c[0] for c in PER_LAW)], cells)
    lines += [
        "",
        f"({len(rows)} rows in {Path(result['csv']).name}: {result['computed']} "
        f"computed, {result['reused']} reused, {result['failed']} failed, "
        f"{result['wall_s']:.0f} s.)",
    ]
    return "\n".join(lines)

"""Ride comfort and road holding on ISO 8608 random roads: ``qcfmu study roughness``.

For each road class (default A..E), speed (default 20..100 km/h every 10) and
seed (default 0, 1, 2) the two FMUs are co-simulated over a random road
section of ``duration`` seconds (default 10 s, i.e. length = speed x
duration; ISO 8608 band 0.011..2.83 cycles/m, 1000 waves, see
:mod:`qcfmu.core.iso8608`), and the run stops when the wheel leaves the
section.  Metrics are taken over the *stationary window* [t0 + warmup,
t0 + duration] (default warm-up 2 s: the car starts at rest, its slowest mode
decays with a 0.47 s time constant, so the start-up transient is down to
~1.5 % after 2 s).  The metrics are :func:`qcfmu.metrics.ride_metrics`'s over
that window (docs/metrics.md), every RMS the time-integral RMS:

- ``aw_h`` [m/s2]: RMS of the ISO 2631-1 Wk-weighted head acceleration
  (filtered from t = 0, where the car is at rest on a flat road, so the
  filter has no start-up transient of its own);
- ``rms_a_h`` [m/s2]: RMS of the unweighted head acceleration;
- ``rms_tire_deflection``, ``max_abs_tire_deflection`` [m]: dynamic tire
  deflection z_y - z_u (road holding; the wheel lifts off when it falls below
  minus the static deflection, 0.0209 m for the default car);
- ``contact_lost_s`` [s]: time with a negative (linear) tire force;
- ``rms_z_y`` [m]: RMS of the road height z_y under the tire;
- at the seat surface, where ISO 2631-1 evaluates comfort and health (the
  lower body's acceleration a_b is the seat pan's motion while the occupant
  sits): ``aw_b``, ``vdv_b``, ``mtvv_b``, the ratios of ISO 2631-1 6.3.3
  (``mtvv_ratio_b``, ``vdv_ratio_b``) and the daily exposure of the window
  repeated ``exposure_hours`` a day (default 8 h): ``a8_b``, ``vdv_daily_b``,
  which the report holds against Directive 2002/44/EC.

It is a study like ``speed`` and ``damping`` (:mod:`qcfmu.studies.cases`):
the cases run on the studies' runner (:mod:`qcfmu.studies.runner`), each row goes to ``roughness.csv`` as it finishes (the row
store of :mod:`qcfmu.studies.store`, keyed by class, speed and seed, with the
fixed settings fingerprinted in ``roughness.settings.json``), and a rerun
computes only the missing cases.  Mean, sample standard deviation, min and
max over the seeds of each (class, speed) of the current grid go to
``roughness_summary.csv``; the figure ``roughness.png`` shows the mean
against speed, one line per class, the band shaded from the smallest to the
largest seed's value; ``roughness.md`` is the report section.

The phases of the waves depend on the seed only, so a seed gives the same road
shape at every class, scaled by 2 per class; the model is linear, so every
metric above (not contact_lost_s) is exactly 2x the previous class's for the
same seed and speed.  That is a check of the co-simulation, not an extra
finding; the seeds give the realisation-to-realisation spread.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from qcfmu import metrics
from qcfmu.comfort import (
    A8_ACTION,
    A8_LIMIT,
    DEFAULT_EXPOSURE_HOURS,
    MTVV_RATIO_LIMIT,
    VDV_ACTION,
    VDV_LIMIT,
    VDV_RATIO_LIMIT,
    check_exposure_hours,
    check_sample_interval,
    comfort_bands,
    exposure_level,
    ratio_rule,
)
from qcfmu.core import iso8608
from qcfmu.core.parameters import (
    DEFAULT_STEP,
    ParameterError,
    car_parameters,
    check_comm_step,
    check_speed_kmh,
    road_spec,
    static_tire_deflection,
)
from qcfmu.core.road import RoadSpec
from qcfmu.cosim.system import CAR_FMU, ROAD_FMU
from qcfmu.results import markdown_table, write_atomic, write_sidecar
from qcfmu.studies.runner import Engine, RunSummary, file_digest, fmus_of, study_id
from qcfmu.studies.store import write_rows

NAME = "roughness"
DEFAULT_SPEEDS_KMH: tuple[float, ...] = tuple(float(v) for v in range(20, 101, 10))
DEFAULT_CLASSES = "ABCDE"
DEFAULT_SEEDS: tuple[int, ...] = (0, 1, 2)
DEFAULT_DURATION = 10.0  # s of road
DEFAULT_WARMUP = 2.0  # s excluded at the start of the section
#: The quick grid of ``qcfmu paper`` (classes A-E as the default).
QUICK = {"speeds_kmh": (30.0, 60.0, 90.0), "seeds": (0, 1)}

KEY = ("roughness", "speed_kmh", "seed")
METRICS = (
    "aw_h",
    "rms_a_h",
    "rms_tire_deflection",
    "max_abs_tire_deflection",
    "contact_lost_s",
    *metrics.LINK_METRICS,
    "rms_z_y",
    "aw_b",
    "vdv_b",
    "mtvv_b",
    "mtvv_ratio_b",
    "vdv_ratio_b",
    *metrics.HEALTH_METRICS,
)
UNITS = {k: metrics.METRIC_UNITS[k] for k in METRICS}
COLUMNS = (*KEY, "road_class", *METRICS, "window_start", "window_end")
#: The unit of each column of roughness.csv ("1": a plain number; "text": a word).
COLUMN_UNITS = {
    "roughness": "1 (ISO 8608 class code 1..8 = A..H)",
    "speed_kmh": "km/h",
    "seed": "1",
    "road_class": "text (ISO 8608 class A..H)",
    **UNITS,
    "window_start": "s",
    "window_end": "s",
}
WEIGHTING = "Wk (ISO 2631-1)"
#: Road options a case may set besides class, seed and length (RoadSpec fields).
ROAD_OPTIONS = ("waves", "n_min", "n_max", "distance")
#: The study's settings that roughness.json repeats.
_SETUP_SETTINGS = ("duration_s", "warmup_s", "comm_step_s", "waves", "n_min", "n_max")


def random_road(speed_kmh: float, roughness, seed: int, duration: float, **options) -> RoadSpec:
    """``duration`` [s] of an ISO 8608 road of class ``roughness`` (letter or code) at
    ``speed_kmh`` [km/h], ``seed``; ``options``: further RoadSpec fields."""
    length = speed_kmh / 3.6 * duration
    return RoadSpec.from_kmh(
        speed_kmh, profile="iso8608", roughness=roughness, seed=seed, length=length, **options
    )


@dataclass(frozen=True)
class RoughnessCase:
    """One run of study ``spec``: class ``roughness`` (1..8), ``speed_kmh`` [km/h], ``seed``."""

    spec: RoughnessSpec
    roughness: int
    speed_kmh: float
    seed: int

    key_columns = KEY

    @property
    def key(self) -> tuple:
        return (self.roughness, self.speed_kmh, self.seed)

    @property
    def study(self) -> str:
        return self.spec.name

    def road(self):
        options = dict(self.spec.road_options)
        return random_road(self.speed_kmh, self.roughness, self.seed, self.spec.duration, **options)

    @property
    def cost(self) -> float:
        """Simulated time [s] / comm step: proportional to the run time."""
        spec = self.spec
        return (
            dict(spec.road_options).get("distance", 1.0) / (self.speed_kmh / 3.6) + spec.duration
        ) / spec.comm_step

    def describe(self) -> str:
        return (
            f"class {iso8608.CLASSES[self.roughness - 1]}, v={self.speed_kmh:g} km/h, "
            f"seed {self.seed}"
        )

    def evaluate(self) -> dict:
        """Co-simulate the section and evaluate it: the row of ``roughness.csv``."""
        from qcfmu.cosim import master as cosim  # fmpy: heavy, needed in the workers only

        spec, road = self.spec, self.road()
        res = cosim.simulate(
            road,
            dict(spec.params),
            road.t_leave,
            spec.comm_step,
            fmus=fmus_of(spec),
        )
        row = {
            "roughness": self.roughness,
            "speed_kmh": self.speed_kmh,
            "seed": self.seed,
            "road_class": iso8608.class_letter(self.roughness),
        }
        m = metrics.ride_metrics(
            res, road.t_enter + spec.warmup, road.t_leave, exposure_hours=spec.exposure_hours
        )
        row.update({k: m[k] for k in (*spec.metrics, "window_start", "window_end")})
        return row


@dataclass(frozen=True)
class RoughnessSpec:
    """The grid (class codes x speeds [km/h] x seeds) and the fixed settings of the study,
    checked (ParameterError naming the range, before any work) and normalised: duplicates
    dropped, classes as codes 1..8, ``params`` all the car's parameters.

    ``folder``: where its files go, relative to the run's output folder.  ``metrics``,
    ``name``: another study of the same runs (SEAT: the seat's and the floor's a_w, into
    ``seat_runs.csv``).  ``exposure_hours``: the daily exposure of the health figures [h].
    """

    speeds_kmh: Sequence[float] = DEFAULT_SPEEDS_KMH
    classes: Sequence[str | int] | str = DEFAULT_CLASSES
    seeds: Sequence[int] = DEFAULT_SEEDS
    duration: float = DEFAULT_DURATION  # s of road
    warmup: float = DEFAULT_WARMUP  # s
    params: Mapping[str, float] | None = None
    comm_step: float = DEFAULT_STEP
    car_fmu: str | Path | None = None
    road_fmu: str | Path | None = None
    road_options: Mapping[str, object] | tuple | None = None  # further RoadSpec fields
    folder: str = ""
    metrics: Sequence[str] = METRICS
    name: str = NAME
    exposure_hours: float = DEFAULT_EXPOSURE_HOURS  # h a day, of the health figures

    key_columns = KEY

    def __post_init__(self):
        speeds = tuple(dict.fromkeys(check_speed_kmh(v) for v in self.speeds_kmh))
        try:
            codes = tuple(dict.fromkeys(iso8608.class_code(c) for c in self.classes))
        except ValueError as err:
            raise ParameterError(str(err)) from None
        seed_spec = road_spec("seed")
        seeds = tuple(dict.fromkeys(int(seed_spec.check(s)) for s in self.seeds))
        for what, values in (("speeds", speeds), ("classes", codes), ("seeds", seeds)):
            if not values:
                raise ParameterError(f"{what}: at least one value is needed")
        duration, warmup = float(self.duration), float(self.warmup)
        if not (math.isfinite(duration) and duration > 0):
            raise ParameterError(f"duration = {duration!r} s is outside its allowed range (0, inf)")
        if not (math.isfinite(warmup) and 0 <= warmup < duration):
            raise ParameterError(
                f"warmup = {warmup!r} s is outside its allowed range [0, duration = {duration:g})"
            )
        extra = dict(self.road_options or {})
        unknown = sorted(set(extra) - set(ROAD_OPTIONS))
        if unknown:
            raise ParameterError(
                f"road option(s) {', '.join(unknown)} unknown; allowed: {', '.join(ROAD_OPTIONS)}"
            )
        comm_step = check_comm_step(self.comm_step)
        check_sample_interval(comm_step)  # aw_h: the Wk-weighted head acceleration
        exposure_hours = check_exposure_hours(self.exposure_hours)
        checked = {
            "speeds_kmh": speeds,
            "classes": codes,
            "seeds": seeds,
            "duration": duration,
            "warmup": warmup,
            "params": car_parameters(self.params),
            "comm_step": comm_step,
            "car_fmu": str(self.car_fmu or CAR_FMU),
            "road_fmu": str(self.road_fmu or ROAD_FMU),
            "road_options": tuple(sorted(extra.items())),
            "metrics": tuple(self.metrics),
            "exposure_hours": exposure_hours,
        }
        for k, v in checked.items():
            object.__setattr__(self, k, v)
        for case in self.cases():
            case.road()  # a bad option or combination raises here, before any run

    def columns(self) -> list[str]:
        return [*KEY, "road_class", *self.metrics, "window_start", "window_end"]

    def cases(self) -> list[RoughnessCase]:
        return [
            RoughnessCase(self, c, v, s)
            for c in self.classes
            for v in self.speeds_kmh
            for s in self.seeds
        ]

    def settings(self) -> dict:
        """Everything fixed over the study: a stored row is reused only if these match."""
        tab = self.cases()[0].road().wave_table()
        return {
            "study": self.name,
            "profile": "iso8608",
            "duration_s": self.duration,
            "warmup_s": self.warmup,
            "comm_step_s": self.comm_step,
            "output_step_s": self.comm_step,
            "waves": tab.waves,
            "n_min": tab.n_min,
            "n_max": tab.n_max,
            "road_options": dict(self.road_options),
            "weighting": WEIGHTING,
            "exposure_hours": self.exposure_hours,
            "metric_window": "from t0 + warmup (t0 = distance/speed, the wheel meets the "
            "section) to t0 + duration (it leaves it); time-integral RMS",
            "car_parameters": dict(sorted(self.params.items())),
            "columns": self.columns(),
            "units": {c: COLUMN_UNITS.get(c) or metrics.METRIC_UNITS[c] for c in self.columns()},
            "text_columns": ["road_class"],
            "fmu_sha256": {"car": file_digest(self.car_fmu), "road": file_digest(self.road_fmu)},
        }


#: The checked spec of the study from its options (:class:`RoughnessSpec`).
make_spec = RoughnessSpec


def run_spec(spec: RoughnessSpec, out_dir: str | Path, **engine) -> dict:
    """Run (or resume) ``spec`` into ``out_dir`` (``engine``: the options of
    :class:`~qcfmu.studies.runner.Engine`); the dict of :func:`finish`."""
    with Engine(out_dir, fmus=fmus_of(spec), desc=NAME, **engine) as e:
        return finish(spec, e.run([spec]), e.out)


def finish(spec: RoughnessSpec, summary: RunSummary, out_dir: str | Path) -> dict:
    """Summary CSV, figure, markdown and setup JSON of a finished run of ``spec``.

    Uses the rows of the current grid (a stored row outside it stays in the
    CSV).  Returns {"csv", "summary_csv", "figure", "markdown_file": paths
    (str), "markdown": the section text, "runs", "weighting",
    "run": the RunSummary}.
    """
    name = study_id(spec)
    store = summary.stores[name]
    out = Path(out_dir) / spec.folder
    rows = summary.rows(spec)
    if not rows:
        raise RuntimeError(f"every case of the roughness study failed; see {store.failures_path}")
    codes = [c for c in spec.classes if any(r["roughness"] == c for r in rows)]
    summ = _summarise(rows, codes, spec.speeds_kmh)
    sum_path = _write_summary(out / "roughness_summary.csv", summ)
    fig_path = _figure(summ, codes, out / "roughness.png", WEIGHTING, len(spec.seeds), spec.params)
    fixed = spec.settings()
    setup = {
        "speeds_kmh": list(spec.speeds_kmh),
        "classes": [iso8608.CLASSES[c - 1] for c in spec.classes],
        "seeds": list(spec.seeds),
        **{k: fixed[k] for k in _SETUP_SETTINGS},
        "weighting": WEIGHTING,
        "exposure_hours": spec.exposure_hours,
        "runs": len(rows),
        "runtime_s": summary.wall_s,
        "reused": summary.reused[name],
        "computed": summary.computed[name],
        "failed": summary.failed[name],
    }
    text = _markdown(summ, codes, list(spec.speeds_kmh), setup, spec.params, rows)
    md_path = write_atomic(out / "roughness.md", text + "\n")
    write_atomic(out / "roughness.json", json.dumps(setup, indent=2) + "\n")
    return {
        "csv": str(store.path),
        "summary_csv": str(sum_path),
        "figure": str(fig_path),
        "markdown_file": str(md_path),
        "markdown": text,
        "runs": len(rows),
        "weighting": WEIGHTING,
        "run": summary,
    }


def paper_section(res: dict, out_dir: str | Path) -> str:
    """The study's section of ``report.md`` (``res``: :func:`finish`), figures relative to it."""
    fig = Path(res["figure"]).relative_to(out_dir)
    return (
        "## ISO 8608 random roads: the study the paper did not do\n\n"
        f"![ISO 8608 roughness study]({fig.as_posix()})\n\n"
        + res["markdown"].strip()
        + f"\n\n({res['runs']} co-simulations, run on the same pool as the bump studies; "
        f"files in `{fig.parent.as_posix()}/`.)\n"
    )


def _write_summary(path: Path, summ: dict) -> Path:
    """roughness_summary.csv (the studies' table writer): class code and seed count as
    integers, the class letter too; units in the .json beside it."""
    stats = [k for k in summ if k not in ("roughness", "speed_kmh", "n_seeds")]
    names = ["roughness", "road_class", "speed_kmh", "n_seeds", *stats]
    rows = [
        {
            **{k: float(summ[k][i]) for k in ("speed_kmh", *stats)},
            "roughness": int(summ["roughness"][i]),
            "road_class": iso8608.class_letter(int(summ["roughness"][i])),
            "n_seeds": int(summ["n_seeds"][i]),
        }
        for i in range(len(summ["speed_kmh"]))
    ]
    units = {**COLUMN_UNITS, "n_seeds": "1", **{n: UNITS[n.rsplit("_", 1)[0]] for n in stats}}
    write_rows(path, names, rows)
    write_sidecar(
        path,
        names,
        units,
        text_columns=["road_class"],
        rows="one per (class, speed): mean, sample std, min and max over the seeds",
    )
    return path


#: The statistics over the seeds of a summary cell (a cell whose every seed failed: NaN).
_STATS = {
    "mean": lambda x: float(x.mean()),
    "std": lambda x: float(x.std(ddof=1)) if x.size > 1 else 0.0,
    "min": lambda x: float(x.min()),
    "max": lambda x: float(x.max()),
}


def _summarise(rows, codes, speeds) -> dict:
    cells = [(c, v) for c in codes for v in speeds]
    seeds = [[r for r in rows if (r["roughness"], r["speed_kmh"]) == cell] for cell in cells]
    out = {"roughness": [c for c, _ in cells], "speed_kmh": [v for _, v in cells]}
    out["n_seeds"] = [len(sel) for sel in seeds]
    for k in METRICS:
        values = [np.array([r[k] for r in sel], dtype=float) for sel in seeds]
        for stat, f in _STATS.items():
            out[f"{k}_{stat}"] = [f(x) if x.size else math.nan for x in values]
    return {k: np.array(v, dtype=float) for k, v in out.items()}


def _figure(summary, codes, path: Path, weighting: str, n_seeds: int, params=None) -> Path:
    from qcfmu.plots import save, style  # heavy: matplotlib

    with style():
        return save(draw_figure(summary, codes, weighting, n_seeds, params), path)


def contact_cells(summary, codes) -> dict[str, list[tuple[int, float]]]:
    """{link: [(class code, speed), ...]}: the cells where the link ('tire', 'seat',
    'stops') was out of contact in at least one seed (its contact time's max > 0)."""
    out: dict[str, list[tuple[int, float]]] = {}
    for kind, column in metrics.CONTACT_TIMES.items():
        worst = summary[f"{column}_max"]  # every contact time is one of METRICS
        cells = [
            (int(c), float(v))
            for c, v, x in zip(summary["roughness"], summary["speed_kmh"], worst)
            if c in codes and x > 0
        ]
        if cells:
            out[kind] = cells
    return out


def draw_figure(summary, codes, weighting: str, n_seeds: int, params=None):
    """roughness.png's figure: the mean of each class against speed, the seeds' band, and
    a mark beside each point where a link was out of contact in a seed
    (:func:`contact_cells`; ``params``: the car's, for the marks' words)."""
    import matplotlib.pyplot as plt  # heavy: only when drawing
    from matplotlib.ticker import FuncFormatter

    from qcfmu.plots import contact_words, mark_cases  # heavy: matplotlib

    cells = contact_cells(summary, codes)
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
    panels = (
        ("aw_h", f"head acceleration, {weighting} RMS [m/s$^2$]", 1.0),
        ("rms_tire_deflection", "dynamic tire deflection, RMS [mm]", 1e3),
    )  # as the report
    for k, (ax, (key, label, scale)) in enumerate(zip(axes, panels)):
        for c in codes:
            m = summary["roughness"] == c
            v = summary["speed_kmh"][m]
            (line,) = ax.plot(
                v,
                summary[f"{key}_mean"][m] * scale,
                marker="o",
                ms=3,
                label=f"ISO 8608 class {iso8608.CLASSES[c - 1]}",
            )
            ax.fill_between(
                v,
                summary[f"{key}_min"][m] * scale,
                summary[f"{key}_max"][m] * scale,
                color=line.get_color(),
                alpha=0.25,
                lw=0,
            )
        ax.set_yscale("log")
        plain = FuncFormatter(lambda y, _: f"{y:g}")  # 0.2, 1, 4: not 4x10^0
        ax.yaxis.set_major_formatter(plain)
        ax.yaxis.set_minor_formatter(
            FuncFormatter(  # 2 and 5 of each decade
                lambda y, _: f"{y:g}" if f"{y:.0e}"[0] in "25" else ""
            )
        )
        ax.set_xlabel("speed [km/h]")
        ax.set_ylabel(label)
        ax.grid(True, which="both", alpha=0.3)
        for kind, where in cells.items():
            at = [_cell(summary, c, v) for c, v in where]
            words = f"{contact_words(kind, params)}, in a seed ({len(at)} points)"
            mark_cases(
                ax,
                kind,
                summary["speed_kmh"][at],
                summary[f"{key}_mean"][at] * scale,
                words if k == 0 else "_nolegend_",
            )
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(
        handles, labels, fontsize=8, loc="lower center", ncol=min(len(handles), 5), frameon=False
    )
    fig.suptitle(
        f"ISO 8608 random roads: mean of {n_seeds} seeds (shaded: min to max over the seeds)"
        if n_seeds > 1
        else "ISO 8608 random roads: one seed",
        fontsize=10,
    )
    rows = -(-len(handles) // 5)  # of the legend
    fig.tight_layout(rect=(0.0, 0.06 * rows + 0.02, 1.0, 1.0))
    return fig


def _markdown(summary, codes, speeds, setup, p, rows) -> str:
    letters = [iso8608.CLASSES[c - 1] for c in codes]
    delta = static_tire_deflection(p)
    lines = [
        "### Ride comfort and road holding on ISO 8608 random roads",
        "",
        f"{setup['runs']} co-simulations through the FMUs: classes {', '.join(letters)} x "
        f"{len(speeds)} speeds ({speeds[0]:g}..{speeds[-1]:g} km/h) x {len(setup['seeds'])} seeds "
        f"({', '.join(map(str, setup['seeds']))}); {setup['duration_s']:g} s of road "
        f"({setup['waves']} waves, {setup['n_min']:g}..{setup['n_max']:g} cycles/m), metrics over "
        f"the last {setup['duration_s'] - setup['warmup_s']:g} s (the first "
        f"{setup['warmup_s']:g} s are the start-up transient); head acceleration weighted "
        f"{setup['weighting']}; every RMS is the time-integral RMS over that window "
        f"(docs/metrics.md). Rows: {setup['computed']} computed in this run, "
        f"{setup['reused']} reused from an earlier one"
        + (f", {setup['failed']} failed" if setup["failed"] else "")
        + ".",
        "",
        "Mean over the seeds of the weighted head acceleration a_w [m/s2] (min..max):",
        "",
    ]
    aw = [summary[f"aw_h_{stat}"] for stat in ("mean", "min", "max")]
    cells = ([f"{v:g}", *(_spread(*aw, _cell(summary, c, v)) for c in codes)] for v in speeds)
    lines += [*markdown_table(["speed [km/h]", *(f"class {c}" for c in letters)], cells), ""]
    lo, hi = _cell(summary, codes[0], speeds[0]), _cell(summary, codes[-1], speeds[-1])
    for name, i in (("smoothest, slowest", lo), ("roughest, fastest", hi)):
        aw = summary["aw_h_mean"][i]
        band = f" (ISO 2631-1 Annex C: {' / '.join(comfort_bands(aw))})"
        lines.append(
            f"- {name} (class {iso8608.CLASSES[int(summary['roughness'][i]) - 1]}, "
            f"{summary['speed_kmh'][i]:g} km/h): a_w = {aw:.3g} m/s2{band}; RMS tire "
            f"deflection {summary['rms_tire_deflection_mean'][i] * 1e3:.3g} mm = "
            f"{summary['rms_tire_deflection_mean'][i] / delta:.2f} of the static "
            f"{delta * 1e3:.3g} mm, max |.| {summary['max_abs_tire_deflection_max'][i] * 1e3:.3g} mm."
        )
    lost: dict[str, list[str]] = {}
    for c, v in contact_cells(summary, codes).get("tire", []):  # off the road in a seed
        lost.setdefault(iso8608.CLASSES[c - 1], []).append(f"{v:g}")
    if lost:
        lines.append(
            "- the (linear) tire force went negative in at least one seed -- the wheel "
            "would lift off, so the linear model's figures are optimistic there -- for "
            + "; ".join(f"class {c} at {', '.join(v)} km/h" for c, v in lost.items())
            + "."
        )
    else:
        lines.append("- the wheel never lost contact (tire force > 0 throughout).")
    r = []
    for a, b in zip(codes, codes[1:]):  # per class step (classes need not be adjacent)
        ma = summary["roughness"] == a
        mb = summary["roughness"] == b
        for k in ("aw_h", "rms_tire_deflection"):
            r.append((summary[f"{k}_mean"][mb] / summary[f"{k}_mean"][ma]) ** (1.0 / (b - a)))
    if r:
        r = np.concatenate(r)
        lines.append(
            f"- one class rougher multiplies a_w and the tire deflection by "
            f"{r.min():.4f}..{r.max():.4f}: the same seed gives the same road shape, "
            f"scaled by 2 per class, and the model is linear; the spread between "
            f"seeds is the realisation's."
        )
    lines += ["", _seat_markdown(summary, codes, speeds, rows, setup["exposure_hours"]), ""]
    lines.append(
        "Files: roughness.csv (every run), roughness_summary.csv (mean, std, min, max), "
        "roughness.png."
    )
    return "\n".join(lines)


#: The seat table's marks of a mean A(8) within, above the action and above the limit value.
_MARKS = ("", " (> action)", " (> **limit**)")
#: Most runs the ratio rule's table lists.
_SHOWN = 10


def _spread(mean, lo, hi, i: int) -> str:
    """'0.123 (0.1..0.15)': the mean over the seeds of summary row ``i`` and its range."""
    return f"{mean[i]:.3g} ({lo[i]:.3g}..{hi[i]:.3g})"


def _cell(summary, code, speed) -> int:
    """The summary row of class ``code`` at ``speed``."""
    return int(np.nonzero((summary["roughness"] == code) & (summary["speed_kmh"] == speed))[0][0])


def _seat_markdown(summary, codes, speeds, rows, hours: float) -> str:
    """The seat surface: a_w and A(8) per class and speed, the Directive's verdicts, the
    ratio rule of ISO 2631-1 6.3.3 over the runs."""
    letters = [iso8608.CLASSES[c - 1] for c in codes]
    lines = [
        "#### At the seat surface: ISO 2631-1 comfort and health",
        "",
        "ISO 2631-1 evaluates comfort and health where the vibration enters the seated "
        "body, the seat surface; its motion is the lower body's acceleration a_b while "
        "the occupant sits (the head's a_w above is the paper's measure).  Mean over the "
        f"seeds of a_w at the seat and A(8) = a_w sqrt(T_exp / 8 h) for **{hours:g} h of "
        f"such driving a day** (`--exposure-hours`), both in m/s2; against Directive "
        f"2002/44/EC: action value {A8_ACTION:g}, limit value {A8_LIMIT:g} m/s2 (marked "
        f"where the mean is above either):",
        "",
    ]
    first: dict[tuple, dict[str, float]] = {}  # (figure, level) -> {class: lowest speed}
    table = []
    for v in speeds:
        cells = [f"{v:g}"]
        for c, letter in zip(codes, letters):
            i = _cell(summary, c, v)
            a8 = summary["a8_b_mean"][i]
            level = exposure_level(a8, A8_ACTION, A8_LIMIT)
            cells.append(f"{summary['aw_b_mean'][i]:.3g} / {a8:.3g}{_MARKS[level]}")
            vlevel = exposure_level(summary["vdv_daily_b_mean"][i], VDV_ACTION, VDV_LIMIT)
            for key, lv in (("A(8)", level), ("the daily VDV", vlevel)):
                for at_least in range(1, lv + 1):
                    first.setdefault((key, at_least), {}).setdefault(letter, v)
        table.append(cells)
    lines += [
        *markdown_table(["speed [km/h]", *(f"class {c} a_w / A(8)" for c in letters)], table),
        "",
    ]
    for what, action, limit, unit in (
        ("A(8)", A8_ACTION, A8_LIMIT, "m/s2"),
        ("the daily VDV", VDV_ACTION, VDV_LIMIT, "m/s^1.75"),
    ):
        parts = [
            f"above the {name} value {value:g} {unit} from "
            + ", ".join(f"{c} {v:g}" for c, v in sorted(first[(what, level)].items()))
            + " km/h"
            for level, name, value in ((1, "action", action), (2, "limit", limit))
            if (what, level) in first
        ]
        lines.append(
            f"- {hours:g} h a day: {what} is "
            + (
                "; ".join(parts)
                if parts
                else f"within the action value {action:g} {unit} everywhere"
            )
            + " (class and the lowest speed; means over the seeds)."
        )
    over = sorted(
        (r for r in rows if ratio_rule(r["mtvv_ratio_b"], r["vdv_ratio_b"])),
        key=lambda r: (
            -max(r["mtvv_ratio_b"] / MTVV_RATIO_LIMIT, r["vdv_ratio_b"] / VDV_RATIO_LIMIT)
        ),
    )
    worst_m = max(rows, key=lambda r: r["mtvv_ratio_b"])
    worst_v = max(rows, key=lambda r: r["vdv_ratio_b"])
    largest = (
        f"largest MTVV/a_w {worst_m['mtvv_ratio_b']:.3g} (limit {MTVV_RATIO_LIMIT:g}), largest "
        f"VDV/(a_w T^1/4) {worst_v['vdv_ratio_b']:.3g} (limit {VDV_RATIO_LIMIT:g})"
    )
    if not over:
        lines.append(
            f"- ISO 2631-1 6.3.3 ratio rule at the seat: the basic method (a_w) suffices "
            f"on all {len(rows)} runs ({largest}): these records are judged by a_w."
        )
        return "\n".join(lines)
    lines += [
        f"- ISO 2631-1 6.3.3 ratio rule at the seat: the basic method (a_w) underestimates "
        f"on {len(over)} of {len(rows)} runs ({largest}); those are judged by VDV and MTVV"
        + (
            f" (the {_SHOWN} furthest over the limits here; all in roughness.csv):"
            if len(over) > _SHOWN
            else ":"
        ),
        "",
    ]
    header = ["class", "speed [km/h]", "seed", "VDV [m/s^1.75]", "MTVV [m/s2]", "a_w [m/s2]"]
    cells = (
        [r["road_class"], f"{r['speed_kmh']:g}", str(r["seed"])]
        + [f"{r[k]:.3g}" for k in ("vdv_b", "mtvv_b", "aw_b", "mtvv_ratio_b", "vdv_ratio_b")]
        for r in over[:_SHOWN]
    )
    return "\n".join(lines + markdown_table([*header, "MTVV/a_w", "VDV/(a_w T^1/4)"], cells))

"""Ride comfort and road holding on ISO 8608 random roads: ``qcfmu study roughness``.

For each road class (default A..E), speed (default 20..100 km/h every 10) and
seed (default 0, 1, 2) the two FMUs are co-simulated (the process-wide
:func:`qcfmu.cosim.master.session`) over a random road section of ``duration`` seconds
(default 10 s, i.e. length = speed x duration; ISO 8608 band 0.011..2.83
cycles/m, 1000 waves, see :mod:`qcfmu.core.iso8608`), and the run stops when the
wheel leaves the section.  Metrics are taken over the *stationary window*
[t0 + warmup, t0 + duration] (default warm-up 2 s: the car starts at rest, its
slowest mode decays with a 0.47 s time constant, so the start-up transient is
down to ~1.5 % after 2 s):

- ``a_w_head`` [m/s2]: RMS of the ISO 2631-1 Wk-weighted head acceleration
  (:func:`qcfmu.comfort.weighted`, filtered from t = 0, where the car is at
  rest on a flat road, so the filter has no start-up transient of its own);
- ``rms_a_head`` [m/s2]: RMS of the unweighted head acceleration;
- ``rms_tire_deflection``, ``max_abs_tire_deflection`` [m]: dynamic tire
  deflection z_y - z_u (road holding; the wheel lifts off when it falls below
  minus the static deflection, 0.0209 m for the default car);
- ``contact_lost_s`` [s]: time with a negative (linear) tire force.

Mean, sample standard deviation, min and max over the seeds of each
(class, speed) go to ``roughness_summary.csv``; every run to ``roughness.csv``;
the figure ``roughness.png`` shows the mean against speed, one line per class,
the band shaded from the smallest to the largest seed's value.

The phases of the waves depend on the seed only, so a seed gives the same road
shape at every class, scaled by 2 per class; the model is linear, so every
metric above (not contact_lost_s) is exactly 2x the previous class's for the
same seed and speed.  That is a check of the co-simulation, not an extra
finding; the seeds give the realisation-to-realisation spread.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from qcfmu.comfort import check_sample_interval
from qcfmu.core.parameters import DEFAULT_STEP, ParameterError, car_parameters, static_tire_deflection

DEFAULT_SPEEDS_KMH: tuple[float, ...] = tuple(float(v) for v in range(20, 101, 10))
DEFAULT_CLASSES = "ABCDE"
DEFAULT_SEEDS: tuple[int, ...] = (0, 1, 2)
DEFAULT_DURATION = 10.0   # s of road
DEFAULT_WARMUP = 2.0      # s excluded at the start of the section

METRICS = ("a_w_head", "rms_a_head", "rms_tire_deflection", "max_abs_tire_deflection",
           "contact_lost_s", "rms_road")
UNITS = {"a_w_head": "m/s2", "rms_a_head": "m/s2", "rms_tire_deflection": "m",
         "max_abs_tire_deflection": "m", "contact_lost_s": "s", "rms_road": "m"}


def _weighting():
    """(function(time, accel) -> weighted accel, label); plain RMS if qcfmu.comfort is missing."""
    try:
        from qcfmu.comfort import weighted
    except ImportError:  # pragma: no cover - comfort.py is part of the package
        return (lambda t, a: np.asarray(a, dtype=float)), "unweighted (qcfmu.comfort missing)"
    return (lambda t, a: weighted(t, a, "Wk")), "Wk (ISO 2631-1)"


def case_metrics(result, t_from: float, t_to: float, weigh=None) -> dict:
    """The METRICS of one run over [t_from, t_to] [s]."""
    from qcfmu.metrics import time_below_zero

    weigh = weigh or _weighting()[0]
    t = result.time
    m = (t >= t_from - 1e-9) & (t <= t_to + 1e-9)
    if m.sum() < 2:
        raise ValueError(f"metric window [{t_from:g}, {t_to:g}] s holds fewer than 2 samples")
    aw = weigh(t, result["a_h"])[m]
    td = result["tire_deflection"][m]

    def rms(x):
        return float(np.sqrt(np.mean(np.square(x))))

    return {"a_w_head": rms(aw), "rms_a_head": rms(result["a_h"][m]),
            "rms_tire_deflection": rms(td), "max_abs_tire_deflection": float(np.max(np.abs(td))),
            "contact_lost_s": time_below_zero(t[m], result["tire_force"][m]),
            "rms_road": float(np.std(result["z_y"][m]))}


def _check_grid(speeds_kmh, classes, seeds, duration, warmup):
    from qcfmu.core import iso8608

    speeds = [float(v) for v in speeds_kmh]
    if not speeds or any(not (math.isfinite(v) and 0 < v <= 360) for v in speeds):
        raise ParameterError(f"speeds = {speeds_kmh!r} km/h: each must be in (0, 360] km/h")
    try:
        codes = [iso8608.class_code(c) for c in classes]
    except ValueError as err:
        raise ParameterError(str(err)) from None
    if not codes:
        raise ParameterError("classes: at least one ISO 8608 class (A..H) is needed")
    seeds = [int(s) for s in seeds]
    if not seeds or any(not 0 <= s <= 2 ** 31 - 1 for s in seeds):
        raise ParameterError(f"seeds = {seeds!r}: each must be in [0, 2147483647]")
    if not (math.isfinite(duration) and duration > 0):
        raise ParameterError(f"duration = {duration!r} s is outside its allowed range (0, inf)")
    if not (math.isfinite(warmup) and 0 <= warmup < duration):
        raise ParameterError(f"warmup = {warmup!r} s is outside its allowed range "
                             f"[0, duration = {duration:g})")
    return speeds, codes, seeds


def run_roughness_study(out_dir: str | Path, speeds_kmh: Sequence[float] = DEFAULT_SPEEDS_KMH,
                        classes: Sequence[str | int] = DEFAULT_CLASSES,
                        seeds: Sequence[int] = DEFAULT_SEEDS, duration: float = DEFAULT_DURATION,
                        warmup: float = DEFAULT_WARMUP, params: Mapping[str, float] | None = None,
                        comm_step: float = DEFAULT_STEP, progress: bool = True,
                        car_fmu: str | Path | None = None, road_fmu: str | Path | None = None,
                        road_options: Mapping[str, object] | None = None) -> dict:
    """Run the study; write roughness.csv, roughness_summary.csv, roughness.png, roughness.md.

    ``road_options``: further RoadSpec fields (e.g. ``waves``, ``n_max``, ``distance``).
    Returns {"csv", "summary_csv", "figure", "markdown_file": paths (str), "markdown":
    the summary text, "runtime_s", "runs", "weighting"}.
    """
    from qcfmu.cosim import master as cosim
    from qcfmu.core import iso8608
    from qcfmu.results import write_csv_atomic
    from qcfmu.core.road import RoadSpec

    speeds, codes, seeds = _check_grid(speeds_kmh, classes, seeds, float(duration), float(warmup))
    check_sample_interval(comm_step)       # a_w_head: the Wk-weighted head acceleration
    p = car_parameters(params)
    out = Path(out_dir)
    if not out.parent.is_dir():
        raise FileNotFoundError(f"output directory {str(out.parent)!r} does not exist")
    out.mkdir(exist_ok=True)
    fmu = {k: v for k, v in (("car_fmu", car_fmu), ("road_fmu", road_fmu)) if v is not None}
    sess = cosim.session(**fmu)
    weigh, weighting = _weighting()
    extra = dict(road_options or {})
    cases = [(c, v, s) for c in codes for v in speeds for s in seeds]
    # build every spec first: bad options fail before any run
    specs = {case: RoadSpec.from_kmh(case[1], profile="iso8608", roughness=case[0], seed=case[2],
                                     length=case[1] / 3.6 * duration, **extra) for case in cases}
    t_start = time.perf_counter()
    rows = []
    from qcfmu.results import progress_bar

    for case in progress_bar(desc="roughness", unit="run", enabled=progress, iterable=cases):
        spec = specs[case]
        res = sess.run(spec, p, stop_time=spec.t_leave, comm_step=comm_step)
        m = case_metrics(res, spec.t_enter + warmup, spec.t_leave, weigh)
        rows.append({"roughness": case[0], "speed_kmh": case[1], "seed": case[2], **m})
    runtime = time.perf_counter() - t_start

    table = {k: np.array([r[k] for r in rows], dtype=float) for k in rows[0]}
    csv_path = write_csv_atomic(out / "roughness.csv", table)
    summary = _summarise(rows, codes, speeds)
    sum_path = write_csv_atomic(out / "roughness_summary.csv", summary)
    fig_path = _figure(summary, codes, out / "roughness.png", weighting, len(seeds))
    tab0 = specs[cases[0]].wave_table()
    setup = {"speeds_kmh": speeds, "classes": [iso8608.CLASSES[c - 1] for c in codes],
             "seeds": seeds, "duration_s": duration, "warmup_s": warmup, "comm_step_s": comm_step,
             "waves": tab0.waves, "n_min": tab0.n_min, "n_max": tab0.n_max,
             "weighting": weighting, "runs": len(rows), "runtime_s": runtime}
    text = _markdown(summary, codes, speeds, setup, p)
    md_path = out / "roughness.md"
    md_path.write_text(text + "\n")
    (out / "roughness.json").write_text(json.dumps(setup, indent=2) + "\n")
    return {"csv": str(csv_path), "summary_csv": str(sum_path), "figure": str(fig_path),
            "markdown_file": str(md_path), "markdown": text, "runtime_s": runtime,
            "runs": len(rows), "weighting": weighting}


def _summarise(rows, codes, speeds) -> dict:
    out: dict[str, list] = {"roughness": [], "speed_kmh": [], "n_seeds": []}
    for k in METRICS:
        for stat in ("mean", "std", "min", "max"):
            out[f"{k}_{stat}"] = []
    for c in codes:
        for v in speeds:
            sel = [r for r in rows if r["roughness"] == c and r["speed_kmh"] == v]
            out["roughness"].append(c)
            out["speed_kmh"].append(v)
            out["n_seeds"].append(len(sel))
            for k in METRICS:
                x = np.array([r[k] for r in sel])
                out[f"{k}_mean"].append(float(x.mean()))
                out[f"{k}_std"].append(float(x.std(ddof=1)) if x.size > 1 else 0.0)
                out[f"{k}_min"].append(float(x.min()))
                out[f"{k}_max"].append(float(x.max()))
    return {k: np.array(v, dtype=float) for k, v in out.items()}


def _figure(summary, codes, path: Path, weighting: str, n_seeds: int) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from qcfmu.core import iso8608

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
    panels = (("a_w_head", f"head acceleration, {weighting} RMS [m/s$^2$]"),
              ("rms_tire_deflection", "dynamic tire deflection, RMS [m]"))
    for ax, (key, label) in zip(axes, panels):
        for c in codes:
            m = summary["roughness"] == c
            v = summary["speed_kmh"][m]
            line, = ax.plot(v, summary[f"{key}_mean"][m], marker="o", ms=3,
                            label=f"class {iso8608.CLASSES[c - 1]}")
            ax.fill_between(v, summary[f"{key}_min"][m], summary[f"{key}_max"][m],
                            color=line.get_color(), alpha=0.25, lw=0)
        ax.set_yscale("log")
        ax.set_xlabel("speed [km/h]")
        ax.set_ylabel(label)
        ax.grid(True, which="both", alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, title="ISO 8608", fontsize=8, loc="center right")
    fig.suptitle(f"ISO 8608 random roads: mean of {n_seeds} seeds (shaded: min to max over the "
                 f"seeds)", fontsize=10)
    fig.tight_layout(rect=(0.0, 0.0, 0.9, 1.0))
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def _markdown(summary, codes, speeds, setup, p) -> str:
    from qcfmu.core import iso8608

    try:
        from qcfmu.comfort import comfort_bands
    except ImportError:  # pragma: no cover
        comfort_bands = None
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
        f"{setup['weighting']}. Runtime {setup['runtime_s']:.0f} s.",
        "",
        "Mean over the seeds of the weighted head acceleration a_w [m/s2] (min..max):",
        "",
        "| speed [km/h] | " + " | ".join(f"class {c}" for c in letters) + " |",
        "|---|" + "---|" * len(letters),
    ]
    for v in speeds:
        cells = []
        for c in codes:
            i = np.nonzero((summary["roughness"] == c) & (summary["speed_kmh"] == v))[0][0]
            cells.append(f"{summary['a_w_head_mean'][i]:.3g} "
                         f"({summary['a_w_head_min'][i]:.3g}..{summary['a_w_head_max'][i]:.3g})")
        lines.append(f"| {v:g} | " + " | ".join(cells) + " |")
    lines.append("")
    hi = np.nonzero((summary["roughness"] == codes[-1]) & (summary["speed_kmh"] == speeds[-1]))[0][0]
    lo = np.nonzero((summary["roughness"] == codes[0]) & (summary["speed_kmh"] == speeds[0]))[0][0]
    for name, i in (("smoothest, slowest", lo), ("roughest, fastest", hi)):
        aw = summary["a_w_head_mean"][i]
        band = f" (ISO 2631-1 Annex C: {' / '.join(comfort_bands(aw))})" if comfort_bands else ""
        lines.append(f"- {name} (class {iso8608.CLASSES[int(summary['roughness'][i]) - 1]}, "
                     f"{summary['speed_kmh'][i]:g} km/h): a_w = {aw:.3g} m/s2{band}; RMS tire "
                     f"deflection {summary['rms_tire_deflection_mean'][i] * 1e3:.3g} mm = "
                     f"{summary['rms_tire_deflection_mean'][i] / delta:.2f} of the static "
                     f"{delta * 1e3:.3g} mm, max |.| {summary['max_abs_tire_deflection_max'][i] * 1e3:.3g} mm.")
    lost = {}
    for c, v, s in zip(summary["roughness"], summary["speed_kmh"], summary["contact_lost_s_max"]):
        if s > 0:
            lost.setdefault(iso8608.CLASSES[int(c) - 1], []).append(f"{v:g}")
    if lost:
        lines.append("- the (linear) tire force went negative in at least one seed -- the wheel "
                     "would lift off, so the linear model's figures are optimistic there -- for "
                     + "; ".join(f"class {c} at {', '.join(v)} km/h" for c, v in lost.items())
                     + ".")
    else:
        lines.append("- the wheel never lost contact (tire force > 0 throughout).")
    r = []
    for a, b in zip(codes, codes[1:]):      # per class step (classes need not be adjacent)
        ma = summary["roughness"] == a
        mb = summary["roughness"] == b
        for k in ("a_w_head", "rms_tire_deflection"):
            r.append((summary[f"{k}_mean"][mb] / summary[f"{k}_mean"][ma]) ** (1.0 / (b - a)))
    if r:
        r = np.concatenate(r)
        lines.append(f"- one class rougher multiplies a_w and the tire deflection by "
                     f"{r.min():.4f}..{r.max():.4f}: the same seed gives the same road shape, "
                     f"scaled by 2 per class, and the model is linear; the spread between "
                     f"seeds is the realisation's.")
    lines.append("")
    lines.append("Files: roughness.csv (every run), roughness_summary.csv (mean, std, min, max), "
                 "roughness.png.")
    return "\n".join(lines)


# --------------------------------------------------------------------- CLI

def _grid(text: str, option: str, cast=float) -> list:
    """'START:STOP:STEP' (inclusive), 'a,b,c' or one value."""
    try:
        if ":" in text:
            a, b, s = (float(x) for x in text.split(":"))
            if not s > 0 or b < a:
                raise ValueError
            n = int(math.floor((b - a) / s + 1e-9))
            return [cast(round(a + i * s, 12)) for i in range(n + 1)]
        return [cast(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise ParameterError(f"{option} {text!r} must be START:STOP:STEP (STEP > 0, STOP >= "
                             f"START), a,b,c or one value") from None


def _classes(text: str) -> list[str]:
    s = text.replace(",", "").replace(" ", "").upper()
    if "-" in s and len(s) == 3:          # A-E
        from qcfmu.core.iso8608 import CLASSES

        i, j = CLASSES.find(s[0]), CLASSES.find(s[2])
        if i < 0 or j < i:
            raise ParameterError(f"--classes {text!r}: use e.g. A-E or ABCDE or A,C,E")
        return list(CLASSES[i:j + 1])
    return list(s)

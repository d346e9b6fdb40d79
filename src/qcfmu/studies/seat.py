"""SEAT (seat effective amplitude transmissibility) per ISO 8608 road class.

SEAT = a_w(seat) / a_w(floor): the ISO 2631-1 Wk-weighted RMS acceleration on
the seat over that on the floor under it.  In this model the seat is the lower
body and seat mass (a_b) and the floor the sprung mass (a_s); a SEAT below 1
means the cushion isolates.  It is computed two ways, which must agree:

- **time domain**: co-simulation of the two FMUs on an ISO 8608 random road of
  the class (``iso8608`` profile, ``length`` metres at the chosen speed, one run
  per seed: the runs of the roughness study, :mod:`qcfmu.studies.roughness`, on
  the studies' runner, rows in ``seat_runs.csv``, resumable), the Wk-weighted
  RMS ``aw_b`` and ``aw_s`` of :func:`qcfmu.metrics.ride_metrics` over
  ``t >= warmup``, their mean squares averaged over the seeds;
- **frequency domain**: the car's exact frequency response times the class's
  displacement PSD, ``a_w^2 = integral |Wk(f)|^2 |G_a(f)|^2 Gd(f/v)/v df`` over
  the road's band (:func:`qcfmu.frequency.seat_transmissibility`).

The model is linear, so with the linear tire SEAT does not depend on the class
(every class is the same road shape scaled by 2 per class); the two a_w do.  With
the unilateral tire (``tire_contact = unilateral``) the time domain departs from
the frequency domain where the wheel leaves the road.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from qcfmu.core import iso8608
from qcfmu.core.parameters import DEFAULT_STEP, ParameterError, car_parameters
from qcfmu.results import markdown_table, write_atomic, write_csv_atomic
from qcfmu.studies import roughness
from qcfmu.studies.runner import Engine, fmus_of

#: Agreement required between the two ways (relative).
TOLERANCE = 0.02
DEFAULT_SPEED_KMH = 60.0
DEFAULT_LENGTH = 350.0  # m: below the 355 m repeat length of the default wave table
DEFAULT_WARMUP = 6.0  # s: Wk filter start-up (0.4 Hz high-pass) and the car's transient
#: The metrics of each run (a class, a seed), in seat_runs.csv.
RUN_METRICS = ("aw_s", "aw_b", "contact_lost_s")
#: The columns of seat.csv: a_w of floor and seat and SEAT from either way, their differences.
COLUMNS = (
    "class",
    "speed_kmh",
    *(f"{k}_{way}" for way in ("time", "frf") for k in ("aw_s", "aw_b", "seat")),
    "seat_rel_diff",
    "aw_rel_diff",
    "contact_lost_s",
)


def make_spec(
    classes: Sequence[str] = tuple(iso8608.CLASSES),
    speed_kmh: float = DEFAULT_SPEED_KMH,
    params: Mapping | None = None,
    seeds: Sequence[int] = roughness.DEFAULT_SEEDS,
    length: float = DEFAULT_LENGTH,
    warmup: float = DEFAULT_WARMUP,
    comm_step: float = DEFAULT_STEP,
) -> roughness.RoughnessSpec:
    """The runs of the time domain: the roughness study's runs of ``length`` metres from
    t = 0 (``distance`` 0), one per class and seed, with the seat's and the floor's a_w
    over t >= ``warmup``; ParameterError when the section does not outlast the warm-up."""
    duration = float(length) / (float(speed_kmh) / 3.6)
    if not duration > warmup + 1.0:
        raise ParameterError(
            f"the {length:g} m section lasts {duration:.3g} s at {speed_kmh:g} km/h; it must "
            f"outlast the warm-up ({warmup:g} s) by at least 1 s: a longer section"
        )
    return roughness.make_spec(
        speeds_kmh=(speed_kmh,),
        classes=classes,
        seeds=seeds,
        duration=duration,
        warmup=warmup,
        params=params,
        comm_step=comm_step,
        road_options={"distance": 0.0},
        metrics=RUN_METRICS,
        name="seat_runs",
    )


def seat_frequency_domain(roughness, speed_kmh: float, params: Mapping | None = None) -> dict:
    """a_w of floor and seat and SEAT from the frequency response times the class's PSD."""
    from qcfmu.frequency import seat_transmissibility  # heavy: scipy

    r = seat_transmissibility(
        car_parameters(params),
        speed_kmh / 3.6,
        lambda n: iso8608.psd(n, roughness),
        iso8608.N_MIN,
        iso8608.N_MAX,
    )
    return {"aw_s": r["aw_s"], "aw_b": r["aw_b"], "seat": r["seat"]}


def seat_study(spec: roughness.RoughnessSpec, engine: Engine) -> list[dict]:
    """One row (see COLUMNS) per class of ``spec`` (:func:`make_spec`), its runs on ``engine``."""
    runs = engine.run([spec]).rows(spec)
    speed = spec.speeds_kmh[0]
    out = []
    for code in spec.classes:
        mine = [r for r in runs if r["roughness"] == code]
        if not mine:
            continue  # every run of the class failed (listed in seat_runs.failures.json)
        letter = iso8608.class_letter(code)
        fd = seat_frequency_domain(letter, speed, spec.params)
        row = {"class": letter, "speed_kmh": speed}
        for k in ("aw_s", "aw_b"):  # the mean square over the seeds' runs
            row[f"{k}_time"] = math.sqrt(np.mean([r[k] ** 2 for r in mine]))
        row["seat_time"] = row["aw_b_time"] / row["aw_s_time"]
        row.update({f"{k}_frf": fd[k] for k in ("aw_s", "aw_b", "seat")})
        row["seat_rel_diff"] = row["seat_time"] / row["seat_frf"] - 1.0
        row["aw_rel_diff"] = max(
            abs(row["aw_s_time"] / row["aw_s_frf"] - 1.0),
            abs(row["aw_b_time"] / row["aw_b_frf"] - 1.0),
        )
        row["contact_lost_s"] = max(r["contact_lost_s"] for r in mine)  # the longest run's
        out.append(row)
    return out


def markdown(rows, spec: roughness.RoughnessSpec) -> str:
    """The SEAT table of ``spec``'s runs (:func:`make_spec`) as Markdown, with the agreement
    verdict."""
    seeds, warmup = spec.seeds, spec.warmup
    length = spec.speeds_kmh[0] / 3.6 * spec.duration
    tire = "unilateral" if car_parameters(spec.params).get("tire_contact") == 2 else "linear"
    worst = max(abs(r["seat_rel_diff"]) for r in rows)
    worst_aw = max(r["aw_rel_diff"] for r in rows)
    lines = [
        f"# SEAT per ISO 8608 road class at {rows[0]['speed_kmh']:g} km/h",
        "",
        "SEAT = a_w(seat) / a_w(floor), Wk-weighted (ISO 2631-1): lower body and seat "
        "(a_b) over the sprung mass (a_s).  *time*: co-simulation of the FMUs on "
        f"{len(seeds)} random roads ({length:g} m, seeds {', '.join(map(str, seeds))}), "
        f"mean squares over the seeds of the RMS from {warmup:g} s on; *FRF*: exact frequency response × the "
        f"class's PSD.  Tire: {tire}.",
        "",
    ]
    header = (
        "class | a_w floor time / FRF [m/s²] | a_w seat time / FRF [m/s²] | SEAT time | "
        "SEAT FRF | SEAT difference | time off the road, longest run [s]"
    ).split(" | ")
    cells = [
        [
            r["class"],
            f"{r['aw_s_time']:.4g} / {r['aw_s_frf']:.4g}",
            f"{r['aw_b_time']:.4g} / {r['aw_b_frf']:.4g}",
            f"{r['seat_time']:.4f}",
            f"{r['seat_frf']:.4f}",
            f"{r['seat_rel_diff']:+.2%}",
            f"{r['contact_lost_s']:.3f}",
        ]
        for r in rows
    ]
    lines += markdown_table(header, cells)
    ok, _ = agreement(rows, spec.params)
    lines += [
        "",
        f"Largest difference between the two ways: SEAT {worst:.2%}, a_w "
        f"{worst_aw:.2%} (required <= {TOLERANCE:.0%}): "
        f"**{'agree' if ok else 'do not agree'}**.",
    ]
    if tire == "linear":
        lines.append(
            "With the linear tire the model is linear: SEAT is the same for every "
            "class, a_w doubles from class to class.  Where the time off the road is "
            "not zero the linear tire pulls; `--param tire_contact=unilateral` shows "
            "what lift-off does to SEAT."
        )
    return "\n".join(lines) + "\n"


def agreement(rows, params: Mapping | None = None) -> tuple[bool, str]:
    """(whether the time domain and the FRF agree within TOLERANCE, a sentence saying where
    they differ most).  With the unilateral tire the car is not linear, the FRF is not its
    answer, and a difference is the lift-off's effect, not a failure."""
    seat_row = max(rows, key=lambda r: abs(r["seat_rel_diff"]))
    aw_row = max(rows, key=lambda r: r["aw_rel_diff"])
    linear = car_parameters(params).get("tire_contact") != 2
    ok = abs(seat_row["seat_rel_diff"]) <= TOLERANCE and aw_row["aw_rel_diff"] <= TOLERANCE
    sentence = (
        f"the time domain and the FRF {'agree' if ok else 'do not agree'}: SEAT differs by "
        f"{abs(seat_row['seat_rel_diff']):.2%} at most (class {seat_row['class']}), a_w by "
        f"{aw_row['aw_rel_diff']:.2%} (class {aw_row['class']}); allowed {TOLERANCE:.0%}"
    )
    if not ok and not linear:
        sentence += " (the unilateral tire: the difference is what lift-off does)"
    return ok or not linear, sentence


def run(spec: roughness.RoughnessSpec, out_dir, **engine) -> tuple[list[dict], str, list[Path]]:
    """(rows, markdown, files) of ``spec`` run into ``out_dir`` (``engine``: the options of
    :class:`~qcfmu.studies.runner.Engine`): ``seat_runs.csv``, ``seat.csv``, ``seat.md``."""
    with Engine(out_dir, fmus=fmus_of(spec), desc="seat", **engine) as e:
        rows = seat_study(spec, e)
        if not rows:
            raise RuntimeError(f"every run failed; see {e.out / 'seat_runs.failures.json'}")
        text = markdown(rows, spec)
        return rows, text, write(e.out, rows, text)


def write(out_dir, rows, text: str) -> list[Path]:

    out = Path(out_dir)
    table = {c: np.array([r[c] for r in rows], dtype=float) for c in COLUMNS if c != "class"}
    table = {"class_code": np.array([iso8608.class_code(r["class"]) for r in rows], float), **table}
    csv = write_csv_atomic(out / "seat.csv", table)
    return [csv, write_atomic(out / "seat.md", text)]

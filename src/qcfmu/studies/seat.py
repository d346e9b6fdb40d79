"""SEAT (seat effective amplitude transmissibility) per ISO 8608 road class.

SEAT = a_w(seat) / a_w(floor): the ISO 2631-1 Wk-weighted RMS acceleration on
the seat over that on the floor under it.  In this model the seat is the lower
body and seat mass (a_b) and the floor the sprung mass (a_s); a SEAT below 1
means the cushion isolates.  It is computed two ways, which must agree:

- **time domain**: co-simulation of the two FMUs on an ISO 8608 random road of
  the class (``iso8608`` profile, ``length`` metres at the chosen speed, one run
  per seed), a_b and a_s weighted by the digital Wk filter
  (:func:`qcfmu.comfort.weighted`), mean squares over ``t >= warmup`` averaged
  over the seeds;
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
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from qcfmu.comfort import weighted
from qcfmu.core import iso8608
from qcfmu.core.parameters import (
    DEFAULT_STEP,
    ParameterError,
    car_parameters,
    static_tire_deflection,
)
from qcfmu.core.road import RoadSpec
from qcfmu.metrics import time_below_zero
from qcfmu.results import write_atomic, write_csv_atomic

#: Agreement required between the two ways (relative).
TOLERANCE = 0.02
DEFAULT_SPEED_KMH = 60.0
DEFAULT_LENGTH = 350.0  # m: below the 355 m repeat length of the default wave table
DEFAULT_WARMUP = 6.0  # s: Wk filter start-up (0.4 Hz high-pass) and the car's transient
DEFAULT_SEEDS = (0, 1, 2)
COLUMNS = (
    "class",
    "speed_kmh",
    "a_w_floor_time",
    "a_w_seat_time",
    "seat_time",
    "a_w_floor_frf",
    "a_w_seat_frf",
    "seat_frf",
    "seat_rel_diff",
    "a_w_rel_diff",
    "contact_lost_s",
)


@dataclass
class SeatRow:
    roughness: str
    speed_kmh: float
    time: dict
    frf: dict
    contact_lost_s: float

    def as_dict(self) -> dict:
        d = {
            "class": self.roughness,
            "speed_kmh": self.speed_kmh,
            "a_w_floor_time": self.time["a_w_floor"],
            "a_w_seat_time": self.time["a_w_seat"],
            "seat_time": self.time["seat"],
            "a_w_floor_frf": self.frf["a_w_floor"],
            "a_w_seat_frf": self.frf["a_w_seat"],
            "seat_frf": self.frf["seat"],
        }
        d["seat_rel_diff"] = d["seat_time"] / d["seat_frf"] - 1.0
        d["a_w_rel_diff"] = max(
            abs(d["a_w_floor_time"] / d["a_w_floor_frf"] - 1.0),
            abs(d["a_w_seat_time"] / d["a_w_seat_frf"] - 1.0),
        )
        d["contact_lost_s"] = self.contact_lost_s
        return d


def seat_time_domain(
    roughness,
    speed_kmh: float,
    params: Mapping | None = None,
    seeds: Sequence[int] = DEFAULT_SEEDS,
    length: float = DEFAULT_LENGTH,
    warmup: float = DEFAULT_WARMUP,
    comm_step: float = DEFAULT_STEP,
    simulate=None,
) -> tuple[dict, float]:
    """(a_w of floor and seat and SEAT from co-simulations, longest time off the road [s])."""

    if simulate is None:
        from qcfmu.cosim.master import simulate  # heavy: fmpy
    ms = {"a_s": [], "a_b": []}
    lost = 0.0
    delta = static_tire_deflection(car_parameters(params))
    for seed in seeds:
        road = RoadSpec.from_kmh(
            speed_kmh,
            profile="iso8608",
            roughness=roughness,
            seed=seed,
            length=length,
            distance=0.0,
        )
        if not road.t_leave > warmup + 1.0:
            raise ParameterError(
                f"the {length:g} m section lasts {road.t_leave:.3g} s at "
                f"{speed_kmh:g} km/h; it must outlast the warm-up "
                f"({warmup:g} s) by at least 1 s: a longer section"
            )
        res = simulate(road, params, road.t_leave, comm_step)
        t = res.time
        m = t >= warmup
        for s in ms:
            ms[s].append(float(np.mean(weighted(t, res[s], "Wk")[m] ** 2)))
        gap = res["tire_deflection"] + delta  # < 0: the wheel is (or would be) off the road
        lost = max(lost, time_below_zero(t[m], gap[m]))
    floor, seat = math.sqrt(np.mean(ms["a_s"])), math.sqrt(np.mean(ms["a_b"]))
    return {"a_w_floor": floor, "a_w_seat": seat, "seat": seat / floor}, lost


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
    return {"a_w_floor": r["a_w_floor"], "a_w_seat": r["a_w_seat"], "seat": r["seat"]}


def seat_study(
    classes: Sequence[str] = tuple(iso8608.CLASSES),
    speed_kmh: float = DEFAULT_SPEED_KMH,
    params: Mapping | None = None,
    seeds: Sequence[int] = DEFAULT_SEEDS,
    length: float = DEFAULT_LENGTH,
    warmup: float = DEFAULT_WARMUP,
    comm_step: float = DEFAULT_STEP,
    progress=None,
) -> list[dict]:
    """One row (see COLUMNS) per class."""
    rows = []
    for c in classes:
        letter = iso8608.class_letter(c)
        td, lost = seat_time_domain(letter, speed_kmh, params, seeds, length, warmup, comm_step)
        fd = seat_frequency_domain(letter, speed_kmh, params)
        rows.append(SeatRow(letter, float(speed_kmh), td, fd, lost).as_dict())
        if progress is not None:
            progress(rows[-1])
    return rows


def markdown(
    rows,
    params: Mapping | None = None,
    seeds=DEFAULT_SEEDS,
    length: float = DEFAULT_LENGTH,
    warmup: float = DEFAULT_WARMUP,
) -> str:
    """The SEAT table as Markdown, with the agreement verdict."""
    p = car_parameters(params)
    tire = "unilateral" if p.get("tire_contact") == 2 else "linear"
    worst = max(abs(r["seat_rel_diff"]) for r in rows)
    worst_aw = max(r["a_w_rel_diff"] for r in rows)
    lines = [
        f"# SEAT per ISO 8608 road class at {rows[0]['speed_kmh']:g} km/h",
        "",
        "SEAT = a_w(seat) / a_w(floor), Wk-weighted (ISO 2631-1): lower body and seat "
        "(a_b) over the sprung mass (a_s).  *time*: co-simulation of the FMUs on "
        f"{len(seeds)} random roads ({length:g} m, seeds {', '.join(map(str, seeds))}), "
        f"mean squares from {warmup:g} s on; *FRF*: exact frequency response × the "
        f"class's PSD.  Tire: {tire}.",
        "",
        "| class | a_w floor time / FRF [m/s²] | a_w seat time / FRF [m/s²] | SEAT time | "
        "SEAT FRF | SEAT difference | time off the road, longest run [s] |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['class']} | {r['a_w_floor_time']:.4g} / {r['a_w_floor_frf']:.4g} | "
            f"{r['a_w_seat_time']:.4g} / {r['a_w_seat_frf']:.4g} | "
            f"{r['seat_time']:.4f} | {r['seat_frf']:.4f} | "
            f"{r['seat_rel_diff']:+.2%} | {r['contact_lost_s']:.3f} |"
        )
    ok = worst <= TOLERANCE and worst_aw <= TOLERANCE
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


def write(out_dir, rows, text: str) -> list[Path]:

    out = Path(out_dir)
    table = {c: np.array([r[c] for r in rows], dtype=float) for c in COLUMNS if c != "class"}
    table = {"class_code": np.array([iso8608.class_code(r["class"]) for r in rows], float), **table}
    csv = write_csv_atomic(out / "seat.csv", table)
    return [csv, write_atomic(out / "seat.md", text)]

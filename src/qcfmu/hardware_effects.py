"""What each piecewise-linear link changes on the paper's bump: the table of docs/hardware.md.

For the city bump (h = 0.1 m, L = 1 m) at each speed, the exact reference
(:func:`qcfmu.reference.solve`) is run with the paper's linear car, with each
link alone at its real-hardware option (docs/hardware.md) and with all four;
reported: the head's ISO 2631-1 Wk-weighted acceleration a_w (``aw_h``), its peak
acceleration max |a_h| over the window, its RMS acceleration, the largest
compression and extension of the suspension and three contact times, each a metric of
:func:`qcfmu.metrics.ride_metrics` (the one metric window; each the time a
margin of :func:`qcfmu.metrics.link_margins` is below zero, crossings
interpolated between the 1 ms samples): the wheel off the road
(``contact_lost_s``), the occupant off the seat (``seat_contact_lost_s``: the
linear cushion pulls, the unilateral one does not push) and the suspension on a
stop (``stop_contact_s``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from qcfmu import metrics, reference
from qcfmu.core.parameters import car_parameters
from qcfmu.core.road import RoadSpec
from qcfmu.reference_links import ALL_LINKS
from qcfmu.results import markdown_table

#: The cases of the table: (label, car options).
CASES: tuple[tuple[str, dict], ...] = (
    ("the paper's linear car", {}),
    ("unilateral tire", {"tire_contact": "unilateral"}),
    ("unilateral seat cushion", {"seat_contact": "unilateral"}),
    ("bilinear damper", {"damper": "bilinear"}),
    ("bump stops", {"bump_stops": "on"}),
    ("all four", ALL_LINKS),
)
#: The speeds of the table [km/h].
SPEEDS = (20.0, 40.0)


def effects(
    speeds: Sequence[float] = SPEEDS, length: float = 1.0, step: float = 1e-3
) -> list[dict]:
    """One row per speed and case: speed_kmh, case, aw_h, peak_a_h, rms_a_h [m/s2],
    max_compression and max_extension [m], tire_off_s, seat_off_s, stop_s [s]."""
    rows = []
    for speed in speeds:
        road = RoadSpec.from_kmh(speed, length=length)
        times = reference.output_times(road.default_stop_time, step)
        for label, options in CASES:
            res = reference.solve(road, times, car_parameters(options))
            m = metrics.ride_metrics(res)
            mask, _, _ = metrics.window(res)
            s = res["suspension_travel"][mask]
            rows.append(
                {
                    "speed_kmh": speed,
                    "case": label,
                    "aw_h": m["aw_h"],
                    "peak_a_h": float(np.abs(res["a_h"][mask]).max()),
                    "rms_a_h": m["rms_a_h"],
                    "max_compression": float(-s.min()),
                    "max_extension": float(s.max()),
                    "tire_off_s": m["contact_lost_s"],
                    "seat_off_s": m["seat_contact_lost_s"],
                    "stop_s": m["stop_contact_s"],
                }
            )
    return rows


def effects_markdown(rows: Sequence[Mapping] | None = None) -> str:
    """The table of docs/hardware.md (one block per speed; changes against the paper's car)."""
    rows = effects() if rows is None else rows
    out = []
    for speed in dict.fromkeys(r["speed_kmh"] for r in rows):
        block = [r for r in rows if r["speed_kmh"] == speed]
        base = block[0]
        out += [
            f"**{speed:g} km/h** (city bump, h = 0.1 m, L = 1 m)",
            "",
        ]
        cells = [
            [r["case"], _changed(r, base, "aw_h"), _changed(r, base, "peak_a_h", ".2f")]
            + [f"{r[k] * 1e3:.1f}" for k in _DURATIONS]
            for r in block
        ]
        out += [*markdown_table(EFFECT_COLUMNS, cells), ""]
    return "\n".join(out).rstrip() + "\n"


#: The columns of the effects table, and its durations in ms (the columns after the third).
EFFECT_COLUMNS = (
    "links | head a_w [m/s²] | peak head acceleration [m/s²] | max compression [mm] | max "
    "extension [mm] | wheel off the road [ms] | occupant off the seat [ms] | on a stop [ms]"
).split(" | ")
_DURATIONS = ("max_compression", "max_extension", "tire_off_s", "seat_off_s", "stop_s")


def _changed(row: Mapping, base: Mapping, key: str, fmt: str = ".3f") -> str:
    """``row[key]``, with its change against ``base`` in per cent unless it is the base."""
    text = format(row[key], fmt)
    return text if row is base else f"{text} ({(row[key] / base[key] - 1.0) * 100.0:+.1f} %)"

"""``qcfmu seat``: SEAT per ISO 8608 road class, from the time domain and from the FRF."""

from __future__ import annotations

import sys

from qcfmu.cli.options import (
    add_grid_option,
    add_out_option,
    add_param_option,
    add_road_options,
    add_running_options,
    add_seconds_option,
    params_from_args,
    running_from_args,
)
from qcfmu.core.parameters import check_speed_kmh
from qcfmu.studies import seat
from qcfmu.studies.grid import parse_classes, seed_grid


def register(subparsers):
    """Add the ``seat`` subcommand to an argparse ``subparsers`` object."""

    p = subparsers.add_parser(
        "seat",
        help="SEAT (seat effective amplitude transmissibility) per ISO 8608 road class, "
        "time domain against frequency response x road PSD",
        description="SEAT = Wk-weighted a_w of the seat (lower body, a_b) over that of the "
        "floor (sprung mass, a_s), for each ISO 8608 class at one speed: from "
        "co-simulations of the FMUs on random roads and from the exact frequency "
        "response times the class's PSD (they must agree within 2 %). Writes "
        "DIR/seat.csv and DIR/seat.md (with the unilateral tire the two need not agree).",
    )
    add_out_option(p, "results/seat")
    g = p.add_argument_group("roads")
    add_road_options(
        g,
        ("speed_kmh", "length"),
        {"speed_kmh": seat.DEFAULT_SPEED_KMH, "length": seat.DEFAULT_LENGTH},
    )
    add_grid_option(g, "--classes", "A-H", "ISO 8608 classes, e.g. A-H, ABC or A,C,E")
    add_grid_option(g, "--seeds", "0,1,2", "random-road seeds averaged in the time domain")
    warmup = f"start of the time-domain window [s] (default {seat.DEFAULT_WARMUP:g})"
    add_seconds_option(g, "--warmup", seat.DEFAULT_WARMUP, warmup)
    add_running_options(p)
    add_param_option(p)
    p.set_defaults(func=_cli_seat)


def _cli_seat(args) -> int:
    from qcfmu.frequency import about_rest  # heavy: scipy

    params = params_from_args(args)
    if note := about_rest(params)[1]:
        print(f"qcfmu seat: note: its FRF side {note}", file=sys.stderr)
    spec = seat.make_spec(
        parse_classes(args.classes),
        check_speed_kmh(args.speed_kmh),
        params,
        seed_grid(args.seeds),
        args.length,
        args.warmup,
    )
    rows, _, files = seat.run(spec, args.out, **running_from_args(args))
    for r in rows:
        print(
            f"class {r['class']}: SEAT {r['seat_time']:.4f} (time) / {r['seat_frf']:.4f} "
            f"(FRF), {r['seat_rel_diff']:+.2%}; a_w floor {r['aw_s_time']:.4g} / "
            f"{r['aw_s_frf']:.4g} m/s2"
        )
    print(*(f"wrote {f}" for f in files), sep="\n")
    ok, sentence = seat.agreement(rows, params)
    if ok:
        print(sentence)
        return 0
    print(f"qcfmu seat: {sentence}; see {files[-1]}", file=sys.stderr)
    return 1

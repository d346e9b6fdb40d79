"""``qcfmu comfort FILE.csv --signal NAME``: ISO 2631-1 figures of one acceleration column."""

from __future__ import annotations

import json
import math
import sys
import warnings

from qcfmu.cli.options import add_exposure_option, read_run
from qcfmu.comfort import (
    A8_ACTION,
    A8_LIMIT,
    MTVV_RATIO_LIMIT,
    VDV_ACTION,
    VDV_LIMIT,
    VDV_RATIO_LIMIT,
    WEIGHTINGS,
    CrestFactorWarning,
    check_exposure_hours,
    get_weighting,
)
from qcfmu.core.parameters import unknown_name_message
from qcfmu.metrics import COMFORT_METRICS, comfort_metrics
from qcfmu.results import UNITS


def register(subparsers):
    """Add the ``comfort`` subcommand to an argparse ``subparsers`` object."""
    p = subparsers.add_parser(
        "comfort",
        help="ISO 2631-1 ride comfort and health (a_w, VDV, MTVV, the ratio rule, A(8), "
        "daily VDV) of a CSV signal",
        description="Frequency-weight one acceleration column of a CSV file (with a 'time' "
        "column, uniformly sampled, fs >= 500 Hz) and print ISO 2631-1 comfort "
        "metrics: weighted RMS a_w, VDV, MTVV, crest factor, comfort reaction; the "
        f"ratio rule of ISO 2631-1 6.3.3 (MTVV/a_w > {MTVV_RATIO_LIMIT:g} or "
        f"VDV/(a_w T^1/4) > {VDV_RATIO_LIMIT:g}: the basic method a_w underestimates, "
        "and VDV and MTVV come first); and the health figures for a daily exposure "
        "(A(8) and the daily VDV of the record repeated for --exposure-hours a day) "
        "against Directive 2002/44/EC (action values "
        f"{A8_ACTION:g} m/s2 and {VDV_ACTION:g} m/s^1.75, limit values {A8_LIMIT:g} m/s2 "
        f"and {VDV_LIMIT:g} m/s^1.75).  The seat surface of a qcfmu run is the column a_b.",
    )
    p.add_argument("file", metavar="FILE.csv", help="CSV with a header row and a 'time' column [s]")
    p.add_argument(
        "--signal",
        required=True,
        help="acceleration column [m/s2] to evaluate, e.g. a_h (head) or a_b (seat)",
    )
    p.add_argument(
        "--weighting",
        default="Wk",
        help=f"frequency weighting: {', '.join(WEIGHTINGS)} (default Wk, vertical)",
    )
    add_exposure_option(p)
    p.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    p.set_defaults(func=_cli_comfort)


def _cli_comfort(args) -> int:
    table = read_run(args.file)
    if "time" not in table and {"speed_kmh", "length"} <= set(table):
        comfort = [c for c in table if c in COMFORT_METRICS or c.startswith("comfort_")]
        raise ValueError(
            f"{str(args.file)!r} is a study table (one row per case), not a time history: "
            f"qcfmu comfort needs a CSV with a 'time' column, as `qcfmu simulate` or "
            f"`qcfmu reference` write"
            + (f"; the table's own comfort columns are {', '.join(comfort)}" if comfort else "")
        )
    if "time" not in table:
        raise ValueError(
            f"CSV file {str(args.file)!r} has no 'time' column (columns: {', '.join(table)})"
        )
    if args.signal not in table or args.signal == "time":
        raise ValueError(
            unknown_name_message("signal", args.signal, [c for c in table if c != "time"])
            + f" in CSV file {str(args.file)!r}"
        )
    if table[args.signal].dtype.kind not in "fiu" or table["time"].dtype.kind not in "fiu":
        which = args.signal if table[args.signal].dtype.kind not in "fiu" else "time"
        raise ValueError(
            f"column {which} of CSV file {str(args.file)!r} holds text, not "
            f"numbers; a time history has numbers only"
        )
    unit = UNITS.get(args.signal)
    if unit is not None and unit != "m/s2":
        accels = [c for c in table if UNITS.get(c) == "m/s2"]
        raise ValueError(
            f"signal {args.signal} is in {unit}, not an acceleration [m/s2]; "
            f"choose one of: {', '.join(accels) or 'a_h, a_b, a_s, a_u'}"
        )
    w = get_weighting(args.weighting)
    hours = check_exposure_hours(args.exposure_hours)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CrestFactorWarning)  # reported below instead
        m = comfort_metrics(table["time"], table[args.signal], w, hours)
    if not m["a_w"] > 0:
        print(
            f"qcfmu comfort: warning: {args.signal} in {args.file} is zero throughout: "
            f"nothing to evaluate (did the run end before the wheel reached the road "
            f"profile?); the crest factor is undefined",
            file=sys.stderr,
        )
    if args.json:
        out = {"file": str(args.file), "signal": args.signal, **m}
        finite = {
            k: None if isinstance(v, float) and not math.isfinite(v) else v for k, v in out.items()
        }
        print(json.dumps(finite))
        return 0
    print(
        f"ride comfort of {args.signal} in {args.file} (ISO 2631-1, weighting {w.name}: "
        f"{w.description})"
    )
    print(f"  record        {m['duration']:.6g} s, {m['n_samples']} samples at {m['fs']:.6g} Hz")
    a_w = f"  a_w           {m['a_w']:.4g} m/s2   (weighted RMS)"
    additional = [
        f"  VDV           {m['vdv']:.4g} m/s^1.75",
        f"  MTVV          {m['mtvv']:.4g} m/s2   ({m['mtvv_window']:.6g} s running RMS, "
        f"window ending at {m['mtvv_time']:.6g} s)",
    ]
    if m["ratio_rule"]:  # ISO 2631-1 6.3.3: the additional methods lead
        print(*additional, a_w + " underestimates here", sep="\n")
    else:
        print(a_w, *additional, sep="\n")
    print(
        f"  ratios        MTVV/a_w {m['mtvv_ratio']:.3g}, VDV/(a_w T^1/4) {m['vdv_ratio']:.3g}"
        f"   (ISO 2631-1 6.3.3: above {MTVV_RATIO_LIMIT:g} or {VDV_RATIO_LIMIT:g} a_w "
        "underestimates)"
    )
    print(f"  method        {m['ratio_rule'] or 'the basic method (a_w) suffices'}")
    print(f"  crest factor  {m['crest_factor']:.3g}   (peak {m['peak']:.4g} m/s2)")
    print(f"  comfort       {' / '.join(m['comfort'])}   (ISO 2631-1 Annex C)")
    print(
        f"  health        {m['exposure_hours']:g} h a day: A(8) {m['a8']:.4g} m/s2, daily VDV "
        f"{m['vdv_daily']:.4g} m/s^1.75: {m['health']}"
    )
    for note in m["notes"]:
        print(f"  note: {note}")
    for warning in m["warnings"]:
        print(f"  warning: {warning}")
    return 0

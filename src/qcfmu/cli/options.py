"""Options shared by several subcommands: the road, the car parameters, the time."""

from __future__ import annotations

import argparse

from qcfmu.core.parameters import (CAR_PARAMETERS, DEFAULT_STEP, PROFILES, SETTLE_TIME,
                                   car_parameters, parse_assignment, road_spec)


class UsageError(ValueError):
    """Bad command-line usage (exit status 2)."""


def _road_help(name: str) -> str:
    p = road_spec(name)
    return f"{p.description} [{p.unit}] (default {p.default:g}; allowed {p.range_text()})"


def _road_class(text: str) -> int:
    """An ISO 8608 class given as A..H or 1..8 (argparse type: the error names both)."""
    from qcfmu.core import iso8608

    try:
        return iso8608.class_code(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_case_options(parser: argparse.ArgumentParser, with_step: bool = True) -> None:
    """The road/parameter/time options shared by reference, simulate and validate."""
    g = parser.add_argument_group("road")
    g.add_argument("--road", choices=PROFILES, default="bump", help="road profile (default bump)")
    g.add_argument("--height", type=float, default=road_spec("height").default, metavar="M",
                   help=_road_help("height"))
    g.add_argument("--length", type=float, default=road_spec("length").default, metavar="M",
                   help=_road_help("length"))
    sp = road_spec("speed")
    g.add_argument("--speed-kmh", type=float, default=sp.default * 3.6, metavar="KMH",
                   help=f"vehicle speed [km/h] (default {sp.default * 3.6:g}; allowed "
                        f"(0, {sp.max * 3.6:g}] km/h)")
    g.add_argument("--distance", type=float, default=road_spec("distance").default, metavar="M",
                   help=_road_help("distance"))
    g.add_argument("--ramp", type=float, default=None, metavar="M",
                   help="trapezoid ramp length on each side [m] (default length/4; allowed "
                        "(0, length/2])")
    iso = parser.add_argument_group("ISO 8608 random road (--road iso8608; see qcfmu.core.iso8608)")
    iso.add_argument("--roughness", default="C", metavar="CLASS", type=_road_class,
                     help="road class A..H (or 1..8): Gd(0.1 cycles/m) = 16e-6 * 4**(k-1) m^3, "
                          "k = 1..8 (default C)")
    for name, typ, meta in (("seed", int, "N"), ("waves", int, "N"), ("n_min", float, "1/M"),
                            ("n_max", float, "1/M")):
        spec = road_spec(name)
        iso.add_argument("--" + name.replace("_", "-"), type=typ, metavar=meta, default=spec.default,
                         help=f"{spec.description} (default {spec.default:g}; allowed "
                              f"{spec.range_text()})")
    c = parser.add_argument_group("car parameters")
    c.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="set a car parameter, e.g. --param K_s=15000 (repeatable; the "
                        "parameters, units and defaults are listed below)")
    parser.epilog = parameter_table()
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    t = parser.add_argument_group("time")
    t.add_argument("--stop-time", type=float, default=None, metavar="S",
                   help=f"end of the run [s] (default: {SETTLE_TIME:g} s after the wheel leaves "
                        f"the profile; for the step, {SETTLE_TIME:g} s after it meets it)")
    if with_step:
        t.add_argument("--step", type=float, default=DEFAULT_STEP, metavar="S",
                       help=f"output interval [s] (default {DEFAULT_STEP:g})")


def parameter_table() -> str:
    """The car parameters as a text table (for --help)."""
    rows = [f"  {p.name:<5} {p.default:>10g} {p.unit:<6} {p.range_text():<22} {p.description}"
            for p in CAR_PARAMETERS]
    head = f"  {'name':<5} {'default':>10} {'unit':<6} {'allowed':<22} meaning"
    return "car parameters (--param NAME=VALUE):\n" + "\n".join([head, *rows])


def case_from_args(args):
    """(RoadSpec, params dict) from parsed options; ParameterError on bad values."""
    from qcfmu.core.road import RoadSpec

    overrides = dict(parse_assignment(a) for a in args.param)
    params = car_parameters(overrides)
    iso = {k: getattr(args, k) for k in ("roughness", "seed", "waves", "n_min", "n_max")
           if hasattr(args, k)}
    road = RoadSpec.from_kmh(args.speed_kmh, profile=args.road, height=args.height,
                             length=args.length, distance=args.distance, ramp=args.ramp, **iso)
    return road, params

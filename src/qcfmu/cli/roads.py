"""``qcfmu road-fmu PROFILE --out MyRoad.fmu`` and ``qcfmu export-profile``: measured roads.

``road-fmu`` builds, through the one FMU builder (:func:`qcfmu.fmu.build.build_road_fmu`),
a road FMU that carries the measured profile file (CSV ``distance,elevation`` or
OpenCRG) as a resource: RoadProfile.fmu's interface, the profile by default, any FMI
host can drive the car over it.  ``export-profile`` writes any road of the road options
as a profile CSV (``distance,elevation``) sampled along the road, e.g. an ISO 8608 random
road to read back with ``--road profile --profile FILE`` (docs/roads.md).
"""

from __future__ import annotations

from qcfmu.cli.options import add_choice_option, add_out_option, add_road_options, road_from_args
from qcfmu.core.parameters import INTERPOLATIONS
from qcfmu.core.profile_file import csv_text
from qcfmu.core.road import sampled
from qcfmu.results import check_writable_file, write_atomic

#: Default spacing of an exported profile [m].
DEFAULT_SPACING = 0.05


def _cmd_road_fmu(args) -> int:
    from qcfmu.fmu.build import build_road_fmu  # heavy: pythonfmu (the builder)

    out = build_road_fmu(args.profile, args.out, args.interpolation)
    print(f"built {out} (the measured profile {args.profile}, {args.interpolation})")
    return 0


def _cmd_export_profile(args) -> int:
    road = road_from_args(args)
    out = check_writable_file(args.out, "--out")
    x, z = sampled(road, args.spacing)
    write_atomic(out, csv_text(x, z))
    print(f"wrote {out} ({x.size} samples, {road.profile} over {road.length:g} m)")
    return 0


def register(subparsers) -> None:
    """Add ``road-fmu`` and ``export-profile`` to the qcfmu command line."""
    p = subparsers.add_parser(
        "road-fmu",
        help="build a road FMU that carries a measured profile (CSV distance,elevation or OpenCRG)",
        description="Build a road FMU with the measured profile PROFILE as a resource: "
        "RoadProfile.fmu's interface, self-contained, reproducible bytes; its model "
        "description names the source file and its sha256 (docs/roads.md).",
    )
    p.add_argument(
        "profile", metavar="PROFILE", help="profile file: CSV distance,elevation or .crg"
    )
    p.add_argument(
        "--out",
        required=True,
        metavar="NAME.fmu",
        help="the FMU to write; NAME is its model identifier (letters, digits, _)",
    )
    add_choice_option(
        p,
        "--interpolation",
        INTERPOLATIONS,
        "how the FMU joins the samples by default: linear or cubic (scipy's not-a-knot "
        "cubic spline; default linear)",
    )
    p.set_defaults(func=_cmd_road_fmu)

    p = subparsers.add_parser(
        "export-profile",
        help="write a road of the road options as a profile CSV (distance,elevation)",
        description="Sample a road (--road ...) along its length as a profile CSV with the "
        "header distance,elevation [m], distance 0 at the profile's start; read it back with "
        "--road profile --profile FILE (docs/roads.md).",
    )
    add_road_options(p.add_argument_group("road"))
    p.add_argument(
        "--spacing",
        type=float,
        default=DEFAULT_SPACING,
        metavar="M",
        help=f"distance between samples [m] (default {DEFAULT_SPACING:g})",
    )
    add_out_option(p, "profile.csv", kind="file")
    p.set_defaults(func=_cmd_export_profile)

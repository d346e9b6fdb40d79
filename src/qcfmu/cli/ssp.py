"""``qcfmu export-ssp PATH.ssp``: the coupled system as an SSP 1.0 archive."""

from __future__ import annotations

import argparse
from pathlib import Path

from qcfmu.cli.options import (
    UsageError,
    add_case_options,
    add_controller_option,
    add_seconds_option,
    case_from_args,
    law_from_args,
    params_from_args,
)
from qcfmu.core.parameters import DEFAULT_STEP, SEMI_ACTIVE_LAWS
from qcfmu.cosim import ssp
from qcfmu.cosim.system import data_file


def _refuse_package_data(path: str, force: bool) -> None:
    """Refuse to overwrite qcfmu's shipped SSPs (``qcfmu build`` writes them) without --force."""
    target = Path(path).resolve()
    shipped = data_file("").resolve()
    if target.parent == shipped and target.exists() and not force:
        raise UsageError(
            f"{path} is qcfmu's shipped package data ({target}), which `qcfmu build` writes: "
            f"write the archive elsewhere (e.g. case.ssp), or give --force to overwrite it"
        )


def _cmd_export(args) -> int:
    _refuse_package_data(args.path, args.force)
    road, params = case_from_args(args)
    controller = law_from_args(args, params)  # before the archive is written
    if args.controller in SEMI_ACTIVE_LAWS and "C_s" not in params_from_args(args):
        params = {**params, "C_s": 0.0}  # the controlled damper is the whole damper
    out = ssp.export_ssp(
        args.path, road, params, args.stop_time, args.comm_step, controller=controller
    )
    if problems := ssp.validate_ssp(out):
        raise ValueError(
            f"{out} does not validate against the SSP 1.0 schema: " + "; ".join(problems[:5])
        )
    archive = ssp.read_ssp(out)
    print(
        f"wrote {out} (SSP 1.0, validated; system {archive.system.name}, "
        f"{archive.start_time:g} to {archive.stop_time:g} s, step {archive.step:g} s)"
    )
    return 0


def register(subparsers) -> None:
    """Add ``export-ssp PATH.ssp`` to the qcfmu command line."""
    p = subparsers.add_parser(
        "export-ssp",
        help="write the coupled system (both FMUs, connections, parameters) as an SSP 1.0 archive",
    )
    p.add_argument("path", metavar="PATH.ssp", help="output archive")
    p.add_argument(
        "--force",
        action="store_true",
        help="overwrite an archive of qcfmu's package data (fmus/QuarterCarOnBump.ssp, "
        "fmus/QuarterCarSkyhook.ssp: `qcfmu build` writes those)",
    )
    add_case_options(p, step=None)
    step = (
        f"communication step of the DefaultExperiment's osp:FixedStepAlgorithm [s] (default "
        f"{DEFAULT_STEP:g}; a whole number of nanoseconds)"
    )
    add_seconds_option(p, "--comm-step", DEFAULT_STEP, step)
    p.add_argument("--step", dest="comm_step", type=float, help=argparse.SUPPRESS)  # older name
    add_controller_option(
        p,
        "add SuspensionController.fmu with this law: the three-FMU system "
        "road -> car <-> controller (controller parameters via --param)",
    )
    p.set_defaults(func=_cmd_export)

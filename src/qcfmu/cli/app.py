"""The ``qcfmu`` command line.

Subcommands: ``reference`` (exact solution to CSV), ``simulate`` (co-simulation
of the two FMUs to CSV), ``validate`` (co-simulation against the reference),
``build`` (the FMUs), ``comfort`` (ISO 2631 figures of a CSV signal), and the
studies (``study``, ``paper``) when available.

Exit status: 0 success, 1 a run that failed (an FMU error, a validation
tolerance exceeded), 2 bad usage or bad input.  Errors are one line on stderr;
``--debug`` shows the traceback.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from qcfmu.cli import comfort as comfort_cli
from qcfmu.cli import frequency as frequency_cli
from qcfmu.cli import optimize as optimize_cli
from qcfmu.cli import plot as plot_cli
from qcfmu.cli import seat as seat_cli
from qcfmu.cli import ssp as ssp_cli
from qcfmu.cli import study as study_cli
from qcfmu.cli.options import UsageError, add_case_options, case_from_args, parameter_table
from qcfmu.core.parameters import DEFAULT_STEP, ParameterError, car_parameters, parse_assignment


def _check_out(path: str) -> Path:
    """--out FILE: its directory exists and is writable, and it is not a directory."""
    from qcfmu.results import check_writable_file

    try:
        return check_writable_file(path, "--out")
    except OSError as exc:
        raise UsageError(str(exc)) from None


def _cmd_reference(args) -> int:
    from qcfmu import reference

    road, params = case_from_args(args)
    out = _check_out(args.out)
    stop = road.default_stop_time if args.stop_time is None else args.stop_time
    res = reference.solve(road, reference.output_times(stop, args.step), params)
    res.to_csv(out)
    print(f"wrote {out} ({len(res.time)} rows, exact reference, {road.profile} "
          f"{road.speed_kmh:g} km/h)")
    return 0


def _cmd_simulate(args) -> int:
    from qcfmu.cosim import master as cosim

    road, params = case_from_args(args)
    out = _check_out(args.out)
    h = args.comm_step
    for opt, value, what in (("--comm-step", h, "communication step"),
                             ("--step", args.step, "output interval")):
        if not (math.isfinite(value) and value > 0):
            raise UsageError(f"{opt}: {what} = {value!r} s is outside its allowed range "
                             f"(0, inf) s")
    ratio = args.step / h
    every = int(round(ratio))
    if every < 1 or abs(ratio - every) > 1e-9 * max(1.0, ratio):
        raise UsageError(f"--step {args.step:g} must be a whole multiple of --comm-step {h:g}")
    engine = cosim
    if args.engine == "libcosim":
        from qcfmu.cosim import libcosim as engine
    res = engine.simulate(road, params, args.stop_time, h, output_every=every,
                          car_fmu=args.car_fmu, road_fmu=args.road_fmu)
    res.to_csv(out)
    print(f"wrote {out} ({len(res.time)} rows, co-simulation ({args.engine}), comm step "
          f"{h:g} s)")
    return 0


def _cmd_validate(args) -> int:
    from qcfmu import validate
    from qcfmu.results import check_writable_dir

    try:   # before the (long) validation, not after it
        check_writable_dir(args.out, "--out", create=True)
    except OSError as exc:
        raise UsageError(str(exc)) from None
    report = validate.run_validation(out_dir=Path(args.out), quick=args.quick,
                                     engine=args.engine, car_fmu=args.car_fmu,
                                     road_fmu=args.road_fmu)
    print(report.text())
    return 0 if report.passed else 1


def _cmd_modes(args) -> int:
    from qcfmu.reference import modes_markdown

    overrides = dict(parse_assignment(a) for a in args.param)
    print(modes_markdown(car_parameters(overrides)))
    return 0


def _cmd_build(args) -> int:
    from qcfmu.cosim.artefacts import build_all

    for path in build_all(args.dest):
        print(f"built {path}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    from qcfmu import __version__
    from qcfmu.cosim.system import CAR_FMU, ROAD_FMU

    parser = argparse.ArgumentParser(
        prog="qcfmu", description="4-DOF driver-seat quarter-car ride-comfort model: FMI 2.0 "
        "FMUs, fmpy co-simulation, exact reference and the paper's studies.")
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    parser.add_argument("--version", action="version", version=f"qcfmu {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    p = sub.add_parser("reference", help="exact solution of the model to CSV")
    add_case_options(p)
    p.add_argument("--out", default="reference.csv", metavar="FILE.csv", help="output CSV")
    p.set_defaults(func=_cmd_reference)

    def fmu_options(q):
        q.add_argument("--car-fmu", default=str(CAR_FMU), metavar="FMU", help="QuarterCar.fmu")
        q.add_argument("--road-fmu", default=str(ROAD_FMU), metavar="FMU", help="RoadProfile.fmu")
        q.add_argument("--engine", choices=("fmpy", "libcosim"), default="fmpy",
                       help="co-simulation master: fmpy (qcfmu.cosim.master, lands steps on the road's "
                            "breakpoints) or libcosim (OSP, fixed-step Jacobi; default fmpy)")

    p = sub.add_parser("simulate", help="co-simulate RoadProfile.fmu -> QuarterCar.fmu to CSV")
    add_case_options(p)
    p.add_argument("--comm-step", type=float, default=DEFAULT_STEP, metavar="S",
                   help=f"communication step [s] (default {DEFAULT_STEP:g})")
    p.add_argument("--out", default="simulate.csv", metavar="FILE.csv", help="output CSV")
    fmu_options(p)
    p.set_defaults(func=_cmd_simulate)

    p = sub.add_parser("validate", help="co-simulation against the exact reference; plots")
    p.add_argument("--out", default="results/validation", metavar="DIR",
                   help="folder for the report and plots (created)")
    p.add_argument("--quick", action="store_true", help="fewer cases and step sizes")
    fmu_options(p)
    p.set_defaults(func=_cmd_validate)

    p = sub.add_parser("modes", help="natural frequencies and damping ratios of the car",
                       epilog=parameter_table(), formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="set a car parameter (repeatable)")
    p.set_defaults(func=_cmd_modes)

    p = sub.add_parser("build", help="build fmus/QuarterCar.fmu and fmus/RoadProfile.fmu")
    p.add_argument("--dest", default=None, metavar="DIR",
                   help="output folder (default: fmus/ of the source checkout qcfmu runs from; "
                        "required when qcfmu is installed)")
    p.set_defaults(func=_cmd_build)

    comfort_cli.register(sub)
    frequency_cli.register(sub)
    seat_cli.register(sub)
    plot_cli.register(sub)
    study_cli.register(sub)
    ssp_cli.register(sub)
    optimize_cli.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("qcfmu: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # one clear line, no traceback unless --debug
        if args.debug:
            raise
        from qcfmu.cosim.master import FmuError

        status = 1 if isinstance(exc, FmuError) else 2
        if isinstance(exc, (ParameterError, UsageError, FileNotFoundError, KeyError,
                            ValueError, FmuError, PermissionError, IsADirectoryError,
                            NotADirectoryError)):
            msg = exc.args[0] if (isinstance(exc, KeyError) and exc.args) else str(exc)
        else:
            status = 1
            msg = f"{type(exc).__name__}: {exc}"
        msg = " ".join(str(msg).split())     # one line, whatever the FMU's messages hold
        print(f"qcfmu {args.command}: error: {msg}", file=sys.stderr)
        return status


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

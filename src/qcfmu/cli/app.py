"""The ``qcfmu`` command line.

Subcommands: ``reference`` (exact solution to CSV), ``simulate`` (co-simulation
of the two FMUs to CSV), ``validate`` (co-simulation against the reference),
``build`` (the FMUs), ``comfort`` (ISO 2631 figures of a CSV signal), and the
studies (``study``, ``paper``) when available.

Exit status: 0 success, 1 a run that failed (an FMU error, a validation
tolerance exceeded; each command's ``--help`` says what, :data:`EXIT_ONE`), 2 bad
usage or bad input, 130 interrupted.  Errors are one line on stderr; ``--debug``
shows the traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import difflib
import math
import re
import signal
import sys
import textwrap
import threading

from qcfmu import __version__
from qcfmu.cli import comfort, frequency, optimize, plot, roads, seat, ssp, study
from qcfmu.cli.options import (
    UsageError,
    add_case_options,
    add_choice_option,
    add_comm_step_option,
    add_controller_option,
    add_fmu_options,
    add_out_option,
    add_param_option,
    add_seconds_option,
    car_params_from_args,
    case_from_args,
    comm_step_from_args,
    law_from_args,
    params_from_args,
    warn_if_implausible,
)
from qcfmu.core.parameters import LAWS
from qcfmu.cosim import libcosim
from qcfmu.cosim.ssp import build_all
from qcfmu.cosim.system import QUARTER_CAR_CONTROLLED
from qcfmu.results import COLUMNS, check_writable_file, locked_folder, progress_bar


@contextlib.contextmanager
def _run_progress(desc: str, unit: str):
    """A ``progress(done, total)`` callback drawing a bar on a terminal (nothing otherwise)."""
    bar = progress_bar(desc=desc, unit=unit, unit_scale=True, mininterval=0.5)
    try:

        def progress(done, total):
            if bar.total != total:  # known once the run starts: draw the bar with it at once
                bar.total = total
                bar.refresh()
            bar.update(done - bar.n)

        yield progress
    finally:
        bar.close()


def _write_run(res, out, road, params, **more) -> None:
    """The run's CSV, with the settings in its .json sidecar: road, car parameters, steps."""
    res.to_csv(
        out,
        sidecar={
            "qcfmu": __version__,
            **more,
            "road": dataclasses.asdict(road),
            "speed_kmh": road.speed_kmh,
            "car_parameters": dict(params),
        },
    )


def _warn_if_before_profile(command: str, road, stop: float) -> None:
    """Warn (stderr) when the run ends at ``stop`` [s] before the wheel reaches the road
    profile (None: the default stop time, after it; a bad stop time is refused later)."""
    if stop is not None and math.isfinite(stop) and 0 < stop <= road.t_enter:
        print(
            f"qcfmu {command}: warning: the run ends at {stop:g} s, before the wheel reaches "
            f"the road profile at t = {road.t_enter:g} s (--distance {road.distance:g} m at "
            f"{road.speed_kmh:g} km/h): every output is zero; give a later --stop-time or "
            f"leave it out",
            file=sys.stderr,
        )


def _cmd_reference(args) -> int:
    from qcfmu import reference  # heavy: scipy

    road, params = case_from_args(args)
    out = check_writable_file(args.out, "--out")
    stop = road.default_stop_time if args.stop_time is None else args.stop_time
    with _run_progress("reference", "sample") as progress:
        res = reference.solve(
            road, reference.output_times(stop, args.step), params, progress=progress
        )
    source = "exact reference (qcfmu.reference)"
    _write_run(res, out, road, params, source=source, output_step_s=args.step)
    print(
        f"wrote {out} ({len(res.time)} rows, exact reference, {road.profile} "
        f"{road.speed_kmh:g} km/h)"
    )
    _warn_if_before_profile("reference", road, args.stop_time)
    return 0


def _cmd_simulate(args) -> int:
    from qcfmu.cosim import master as cosim  # heavy: fmpy

    road, params = case_from_args(args)
    out = check_writable_file(args.out, "--out")
    h = comm_step_from_args(args)
    step = h if args.step is None else args.step  # default: every communication step
    if not (math.isfinite(step) and step > 0):
        raise UsageError(
            f"--step: output interval = {step!r} s is outside its allowed range (0, inf) s"
        )
    ratio = step / h
    every = int(round(ratio))
    if every < 1 or abs(ratio - every) > 1e-9 * max(1.0, ratio):
        raise UsageError(
            f"--step: output interval = {step:g} s must be a whole multiple of "
            f"the communication step --comm-step {h:g} s"
        )
    if args.controller is not None and args.engine != "fmpy":
        raise UsageError(
            "--controller runs with --engine fmpy (libcosim: export the "
            "system with qcfmu export-ssp --controller and run it there)"
        )
    ctl = law_from_args(args, params)
    fmus, kw = {"car": args.car_fmu, "road": args.road_fmu}, {}
    if ctl is not None:  # the car's C_s is 0 for a semi-active law, if not set
        params, kw["controller"] = car_params_from_args(args), ctl
        fmus["controller"] = args.controller_fmu
    stack = contextlib.ExitStack()
    engine = libcosim if args.engine == "libcosim" else cosim
    if engine is cosim:  # libcosim runs inside one C call: no progress to show
        kw["progress"] = stack.enter_context(_run_progress("simulate", "step"))
    with stack:
        res = engine.simulate(road, params, args.stop_time, h, output_every=every, fmus=fmus, **kw)
    if ctl is not None:
        res.to_csv(out, columns=(*COLUMNS, *cosim.CONTROL_COLUMNS))
        how = f"road -> car <-> controller ({args.controller})"
    else:
        source = f"co-simulation ({args.engine})"
        _write_run(res, out, road, params, source=source, comm_step_s=h, output_step_s=step)
        how = f"({args.engine})"
    print(f"wrote {out} ({len(res.time)} rows, co-simulation {how}, comm step {h:g} s)")
    if ctl is None:
        _warn_if_before_profile("simulate", road, args.stop_time)
    return 0


def _cmd_run(args) -> int:
    from qcfmu.cosim import master  # heavy: fmpy

    out = check_writable_file(args.out, "--out")
    res = master.run_ssp(args.system, args.record or None, args.stop_time, args.comm_step)
    res.to_csv(out, columns=tuple(res.signals))
    print(
        f"wrote {out} ({len(res.time)} rows, {len(res.signals)} variables, system "
        f"{res.meta.get('system')})"
    )
    return 0


def _cmd_validate(args) -> int:
    from qcfmu import validate  # heavy: fmpy, scipy

    # The folder is checked and locked before the (long) validation, not after it.
    with locked_folder(args.out) as out:
        report = validate.run_validation(
            out_dir=out,
            quick=args.quick,
            engine=args.engine,
            car_fmu=args.car_fmu,
            road_fmu=args.road_fmu,
        )
    print(report.text())
    return 0 if report.passed else 1


def _cmd_modes(args) -> int:
    from qcfmu.frequency import about_rest  # heavy: scipy
    from qcfmu.reference import free_body_warning, modes_markdown  # heavy: scipy

    params, note = about_rest(params_from_args(args))
    if note:
        print(f"qcfmu modes: note: {note}", file=sys.stderr)
    print(modes_markdown(params))
    if warning := free_body_warning(params):
        print(f"qcfmu modes: warning: {warning}", file=sys.stderr)
    return 0


def _cmd_build(args) -> int:
    print(*(f"built {path}" for path in build_all(args.dest)), sep="\n")
    return 0


def _plain(text: str) -> str:
    """reST markup out of a help text: ``x`` and :func:`x` (or `~x`) become x."""
    text = re.sub(r":[a-z]+:`~?([^`]+)`", r"\1", text)
    return re.sub(r"``([^`]+)``", r"\1", text)


class Parser(argparse.ArgumentParser):
    """No option prefixes (``--speed`` is not ``--speed-kmh``); errors are one line.

    Subcommand parsers are of the same class (argparse makes them so), so an
    error names the (sub)command it belongs to and points to its ``--help``.
    """

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("allow_abbrev", False)
        for key in ("description", "epilog"):  # module docstrings: plain text in --help
            if kwargs.get(key):
                kwargs[key] = _plain(kwargs[key])
        super().__init__(*args, **kwargs)

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see `{self.prog} --help`)\n")


def _children(parser: argparse.ArgumentParser) -> dict:
    """{name: parser} of the subcommands of ``parser`` ({} for a command that runs)."""
    subs = (a.choices for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return next(subs, {})


def _subcommand_parser(parser: argparse.ArgumentParser, args) -> argparse.ArgumentParser:
    """The parser of the (nested) subcommand ``args`` selected: ``qcfmu study damping``."""
    for attr in ("command", "study"):
        name = getattr(args, attr, None)
        if name not in _children(parser):
            break
        parser = _children(parser)[name]
    return parser


def _unknown_options(parser: argparse.ArgumentParser, extra: list[str]) -> str:
    """'unrecognized arguments: ...' with the closest options of ``parser`` suggested."""
    known = [o for a in parser._actions for o in a.option_strings if o.startswith("--")]
    hints = []
    for word in extra:
        if word.startswith("--"):
            close = difflib.get_close_matches(word.split("=", 1)[0], known, n=2, cutoff=0.6)
            if close:
                hints.append(f"{word.split('=', 1)[0]}: did you mean {' or '.join(close)}?")
    return f"unrecognized arguments: {' '.join(extra)}" + (f"; {'; '.join(hints)}" if hints else "")


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog="qcfmu",
        description="4-DOF driver-seat quarter-car ride-comfort model: FMI 2.0 "
        "FMUs, fmpy co-simulation, exact reference and the paper's studies.",
    )
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    parser.add_argument("--version", action="version", version=f"qcfmu {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    p = sub.add_parser("reference", help="exact solution of the model to CSV")
    add_case_options(p)
    add_out_option(p, "reference.csv", kind="file")
    p.set_defaults(func=_cmd_reference)

    def fmu_options(q):
        add_fmu_options(q)
        add_choice_option(
            q,
            "--engine",
            ("fmpy", "libcosim"),
            "co-simulation master: fmpy (qcfmu.cosim.master, lands steps on the road's "
            "breakpoints) or libcosim (OSP, fixed-step Jacobi; default fmpy)",
        )

    p = sub.add_parser("simulate", help="co-simulate RoadProfile.fmu -> QuarterCar.fmu to CSV")
    add_case_options(
        p,
        "output interval [s], a whole multiple of --comm-step (default: the "
        "communication step, every step written)",
    )
    add_comm_step_option(p)
    add_out_option(p, "simulate.csv", kind="file")
    fmu_options(p)
    add_controller_option(
        p,
        f"close the loop with SuspensionController.fmu ({', '.join(LAWS)}); "
        f"its parameters go through --param too (c_sky, c_gnd, alpha, c_min, "
        f"c_max, F_max, w_body, w_occupant, w_road, w_travel, f_washout, ...); the CSV "
        f"gains F_act, "
        f"damper_c, power; semi-active laws set C_s = 0 unless --param C_s=...",
        fmu=True,
    )
    p.set_defaults(func=_cmd_simulate, step=None)

    p = sub.add_parser(
        "run", help="run an SSP system of FMUs (any number) with qcfmu's master to CSV"
    )
    p.add_argument(
        "system",
        metavar="SYSTEM.ssp",
        help="SSP 1.0 archive (FMUs inside; its "
        "DefaultExperiment with an osp:FixedStepAlgorithm gives the stop time and step)",
    )
    add_out_option(p, "run.csv", kind="file")
    p.add_argument(
        "--record",
        action="append",
        default=[],
        metavar="COMPONENT.VARIABLE",
        help="a variable to record (repeatable; default every output)",
    )
    add_seconds_option(
        p, "--stop-time", None, "end of the run [s] (default: the DefaultExperiment's)"
    )
    add_seconds_option(
        p, "--comm-step", None, "communication step [s] (default: the archive's baseStepSize)"
    )
    p.set_defaults(func=_cmd_run)

    p = sub.add_parser("validate", help="co-simulation against the exact reference; plots")
    add_out_option(p, "results/validation", what="folder for the report and plots (created)")
    p.add_argument("--quick", action="store_true", help="fewer cases and step sizes")
    fmu_options(p)
    p.set_defaults(func=_cmd_validate)

    p = sub.add_parser(
        "modes", help="natural frequencies, damping ratios and mode shapes of the car"
    )
    add_param_option(p)
    p.set_defaults(func=_cmd_modes)

    what = (
        "build the FMUs ("
        + ", ".join(c.fmu for c in QUARTER_CAR_CONTROLLED.components)
        + ") and the SSP files made from them into fmus/, reproducibly"
    )
    p = sub.add_parser("build", help=what, description=what[0].upper() + what[1:] + ".")
    p.add_argument(
        "--dest",
        metavar="DIR",
        help="output folder (default: fmus/ of the source checkout qcfmu runs from; "
        "required when qcfmu is installed)",
    )
    p.set_defaults(func=_cmd_build)

    for module in (comfort, frequency, seat, plot, study, ssp, optimize, roads):
        module.register(sub)  # the commands of their own modules, in --help's order
    for name, leaf in _leaf_parsers(parser):
        leaf.epilog = "\n\n".join(filter(None, (leaf.epilog, exit_status(name))))
    return parser


#: What exit status 1 means, per command (every command: 0 success, 2 bad input, 130
#: interrupted); the others: an FMU or the run failed, the reason on stderr.
EXIT_ONE = {
    "validate": "a tolerance was exceeded (the table says which) or an FMU failed",
    "seat": "the time domain and the FRF disagree beyond 2 % (said on stderr) or a run failed",
    "study": "a case failed (listed in <study>.failures.json, the first ones on stderr)",
    "paper": "a case failed (listed in <study>.failures.json) or the validation failed",
    "optimize": "no design met the constraints (the report says so) or a run failed",
}


def exit_status(command: str) -> str:
    """The exit statuses of ``command`` ("study speed" counts as "study"), for its --help."""
    one = EXIT_ONE.get(command.split()[0], "an FMU or the run failed (the reason on stderr)")
    return textwrap.fill(
        f"Exit status: 0 success; 1 {one}; 2 bad input or usage (one line naming it); "
        f"130 interrupted (Ctrl-C or SIGTERM; finished work is kept).",
        79,
    )


def _leaf_parsers(parser: argparse.ArgumentParser, prefix: str = ""):
    """(command words, parser) of every subcommand that runs something, nested ones too."""
    if not _children(parser):
        yield prefix.strip(), parser
    for name, child in _children(parser).items():
        yield from _leaf_parsers(child, f"{prefix} {name}")


def _terminated(signum, frame):
    """SIGTERM ends a run as Ctrl-C does: finished rows kept, temporary files removed."""
    raise KeyboardInterrupt


def _caused_by_interrupt(exc: BaseException) -> bool:
    """Whether Ctrl-C (or SIGTERM) raised ``exc`` indirectly: a compiled module that is
    being imported turns the KeyboardInterrupt into ``ImportError: initialization failed``."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    if extra:
        command = _subcommand_parser(parser, args)
        command.error(_unknown_options(command, extra))
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _terminated)
    where = " ".join(n for n in (args.command, getattr(args, "study", None)) if n)
    try:
        status = int(args.func(args) or 0)
        warn_if_implausible(args, where)  # once per run, with its results (as the others)
        return status
    except (KeyboardInterrupt, Exception) as exc:  # one clear line, no traceback unless --debug
        if _caused_by_interrupt(exc):  # Ctrl-C, or one an extension's import turned into an error
            print("qcfmu: interrupted", file=sys.stderr)
            return 130
        if args.debug:
            raise
        from qcfmu.cosim.master import FmuError  # heavy: fmpy

        expected = (ValueError, KeyError, FmuError, FileNotFoundError, PermissionError)
        if isinstance(exc, (*expected, IsADirectoryError, NotADirectoryError)):
            status = 1 if isinstance(exc, FmuError) else 2  # ParameterError is a ValueError
            msg = exc.args[0] if (isinstance(exc, KeyError) and exc.args) else str(exc)
        else:
            status, msg = 1, f"{type(exc).__name__}: {exc}"
        msg = " ".join(str(msg).split())  # one line, whatever the FMU's messages hold
        print(f"qcfmu {where}: error: {msg}", file=sys.stderr)
        return status


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

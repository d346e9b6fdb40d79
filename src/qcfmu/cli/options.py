"""Options shared by the subcommands, each defined once.

- the road options of every command that takes a road (:func:`add_road_options`,
  read by :func:`road_options_from_args` and :func:`road_from_args`): all of them
  in ``reference``, ``simulate``, ``export-ssp`` (with the car and time options:
  :func:`add_case_options`) and ``optimize`` (its one other load case), some in
  ``seat`` and the studies;
- ``--param NAME=VALUE`` (:func:`add_param_option`, read by :func:`params_from_args`);
- ``--comm-step`` (:func:`add_comm_step_option`, one limit and one message:
  :func:`comm_step_from_args`);
- ``--car-fmu`` / ``--road-fmu`` (:func:`add_fmu_options`);
- ``--out`` (:func:`add_out_option`);
- ``--workers``, ``--scheduler``, ``--restart``, ``--no-progress``,
  ``--start-method`` of the studies (:func:`add_running_options`);
- the grid options of the studies (:func:`add_grid_option`);
- ``--controller LAW`` with the controller's ``--param`` (:func:`add_controller_option`,
  :func:`law_from_args`);
- ``--exposure-hours`` of the health figures (:func:`add_exposure_option`);
- the cars a command's options give (:func:`cars_from_args`), and the one warning
  when one of them is no car anyone builds (:func:`warn_if_implausible`).
"""

from __future__ import annotations

import argparse
import shlex
import sys
import textwrap
from pathlib import Path

from qcfmu.comfort import DEFAULT_EXPOSURE_HOURS
from qcfmu.core import iso8608
from qcfmu.core.controller import Controller
from qcfmu.core.parameters import (
    AUTO_STEP,
    CAR_SPECS,
    CONTROLLER_PARAMETER_NAMES,
    DEFAULT_STEP,
    INTERPOLATIONS,
    LAWS,
    MAX_COMM_STEP,
    PROFILE_DIMENSIONS,
    PROFILES,
    SETTLE_TIME,
    ParameterError,
    car_parameters,
    car_spec,
    check_comm_step,
    parse_assignment,
    road_spec,
)
from qcfmu.core.road import RoadSpec
from qcfmu.cosim.system import CAR_FMU, CONTROLLER_FMU, ROAD_FMU, plain_names
from qcfmu.results import read_csv
from qcfmu.studies.findings import PAPER_STIFFNESSES
from qcfmu.studies.grid import parse_grid


class UsageError(ValueError):
    """Bad command-line usage (exit status 2)."""


def _road_class(text: str) -> int:
    """An ISO 8608 class given as A..H or 1..8 (argparse type: the error names both)."""
    try:
        return iso8608.class_code(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


#: The road options (RoadSpec fields, in --help order): (type, metavar).
ROAD_OPTIONS = {
    "road": (str, "PROFILE"),
    "height": (float, "M"),
    "length": (float, "M"),
    "speed_kmh": (float, "KMH"),
    "distance": (float, "M"),
    "ramp": (float, "M"),
    "roughness": (_road_class, "CLASS"),
    "seed": (int, "N"),
    "waves": (int, "N"),
    "n_min": (float, "1/M"),
    "n_max": (float, "1/M"),
    "profile_file": (str, "FILE"),
    "interpolation": (str, "METHOD"),
}
_ISO = ("roughness", "seed", "waves", "n_min", "n_max")
_MEASURED = ("profile_file", "interpolation")
#: Road options whose option name is not the field's: the measured profile's file.
_OPTION_NAMES = {"profile_file": "--profile"}


def _option(name: str, rename: dict | None) -> str:
    return (rename or {}).get(name, _OPTION_NAMES.get(name, "--" + name.replace("_", "-")))


def _dest(name: str, rename: dict | None) -> str:
    """The attribute of the parsed arguments that holds the road option ``name``."""
    return _option(name, rename)[2:].replace("-", "_")


def _road_default(name: str, profile_chosen: bool = True):
    """The option's default; with ``profile_chosen`` (the command has ``--road``) the
    height and length default to the profile's own (None: RoadSpec resolves them)."""
    if name == "road":
        return "bump"
    if name == "speed_kmh":
        return road_spec("speed").default * 3.6
    if name == "roughness":
        return 3
    if name in ("ramp", "profile_file"):
        return None  # length/4 or the obstacle's gradient; no file
    if name == "interpolation":
        return INTERPOLATIONS[0]
    if name in ("height", "length") and profile_chosen:
        return None
    return road_spec(name).default


#: The help of the road options told in words (not by the road table), " (default X)" added
#: where the option has a default.
_WORDS = {
    "road": "road profile",
    "ramp": "trapezoid, table or cushion ramp length on each side [m] (default length/4; the "
    "table and the cushion: height over their standard gradient, docs/roads.md; "
    "allowed (0, length/2])",
    "profile_file": "measured road profile for --road profile: a CSV with the header "
    "distance,elevation [m] or an OpenCRG .crg file (docs/roads.md)",
    "interpolation": "how --road profile joins its samples: linear or cubic (scipy's "
    "not-a-knot cubic spline)",
    "roughness": "ISO 8608 road class A..H (or 1..8): Gd(0.1 cycles/m) = 16e-6 * 4**(k-1) "
    "m^3, k = 1..8",
}


def _road_help(name: str, default) -> str:
    numeric = default is not None and not isinstance(default, str)
    shown = f"default {default:g}; " if numeric else ""
    if name in _WORDS:
        word = iso8608.class_letter(default) if name == "roughness" and default else default
        return _WORDS[name] + ("" if default is None else f" (default {word})")
    if name == "speed_kmh":
        return f"vehicle speed [km/h] ({shown}allowed (0, {road_spec('speed').max * 3.6:g}] km/h)"
    if name in ("height", "length") and default is None:
        dims = ", ".join(f"{n} {d[name]:g} m" for n, d in PROFILE_DIMENSIONS.items() if name in d)
        p = road_spec(name)
        return f"{p.description} [m] (default {p.default:g} m; {dims}; allowed {p.range_text()})"
    p = road_spec(name)
    unit = f" [{p.unit}]" if p.unit and name not in _ISO else ""
    return f"{p.description}{unit} ({shown}allowed {p.range_text()})"


def add_road_options(
    group, names=tuple(ROAD_OPTIONS), defaults: bool | dict = True, rename=None
) -> None:
    """The road options ``names`` in ``group`` (an argparse parser or group).

    ``defaults``: True, the road table's; False, none (an option not given is
    None); a dict, those values for the options it names, the table's for the
    others.  ``rename``: {name: option} for an option of another name (the
    optimiser's ``--road-seed``).  Read them with :func:`road_options_from_args`.
    """
    chosen = "road" in names
    for name in names:
        typ, meta = ROAD_OPTIONS[name]
        default = _road_default(name, chosen) if defaults else None
        if isinstance(defaults, dict):
            default = defaults.get(name, _road_default(name, chosen))
        choices = {"road": PROFILES, "interpolation": INTERPOLATIONS}.get(name)
        kw = {"choices": choices} if choices else {"type": typ, "metavar": meta}
        group.add_argument(
            _option(name, rename),
            dest=_dest(name, rename),
            default=default,
            help=_road_help(name, default),
            **kw,
        )


def road_options_from_args(args, names=tuple(ROAD_OPTIONS), rename=None) -> dict:
    """The road options ``names`` of parsed ``args`` that have a value, as RoadSpec fields."""
    values = {name: getattr(args, _dest(name, rename), None) for name in names}
    return {name: value for name, value in values.items() if value is not None}


def road_from_args(args, names=tuple(ROAD_OPTIONS), rename=None, **fixed) -> RoadSpec:
    """The RoadSpec of the road options ``names`` of ``args`` (and ``fixed`` fields);
    ParameterError on bad values.  Options not given take the road table's defaults."""
    kw = {**road_options_from_args(args, names, rename), **fixed}
    speed = kw.pop("speed_kmh", _road_default("speed_kmh"))
    profile = kw.pop("road", "bump")
    return RoadSpec.from_kmh(speed, profile=profile, **kw)


def add_case_options(
    parser: argparse.ArgumentParser,
    step: str | None = f"output interval [s] (default {DEFAULT_STEP:g})",
) -> None:
    """The road, car-parameter and time options of reference, simulate and export-ssp;
    ``step`` is the help of ``--step`` (None: no --step)."""
    groups = {
        "road": [n for n in ROAD_OPTIONS if n not in (*_ISO, *_MEASURED)],
        "ISO 8608 random road (--road iso8608; see qcfmu.core.iso8608)": _ISO,
        "measured road profile (--road profile; see docs/roads.md)": _MEASURED,
    }
    for title, names in groups.items():
        add_road_options(parser.add_argument_group(title), names)
    add_param_option(parser, parser.add_argument_group("car parameters"))
    t = parser.add_argument_group("time")
    stop = (
        f"end of the run [s] (default: {SETTLE_TIME:g} s after the wheel leaves the profile; "
        f"for the step, {SETTLE_TIME:g} s after it meets it)"
    )
    add_seconds_option(t, "--stop-time", None, stop)
    if step is not None:
        add_seconds_option(t, "--step", DEFAULT_STEP, step)


def add_seconds_option(group, option: str, default: float | None, help: str) -> None:
    """An option that takes a time [s] (a number, shown as S)."""
    group.add_argument(option, type=float, default=default, metavar="S", help=help)


def add_param_option(
    parser: argparse.ArgumentParser, group=None, what: str = "a car parameter"
) -> None:
    """``--param NAME=VALUE`` (repeatable) in ``group`` (or ``parser``); the table in the epilog.

    Read it with :func:`params_from_args`.
    """
    (group or parser).add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help=f"set {what}, e.g. --param K_s=15000 (repeatable; the parameters, units, "
        f"defaults and ranges are listed below)",
    )
    parser.epilog = parameter_table()
    if parser.description and "\n" not in parser.description:  # raw text from here on
        parser.description = textwrap.fill(parser.description, 79)
    parser.formatter_class = argparse.RawDescriptionHelpFormatter


def params_from_args(args) -> dict[str, float]:
    """The ``--param`` overrides as {name: value} (names and values not yet range-checked)."""
    return dict(parse_assignment(a) for a in args.param)


def add_comm_step_option(
    parser,
    what: str = "communication step",
    top: float = MAX_COMM_STEP,
    why: str = "",
    auto: str = "",
) -> None:
    """``--comm-step S``; read it with :func:`comm_step_from_args`.

    ``top``: the largest step the command accepts (the studies: what the comfort
    weighting can filter), ``why`` says why it is below MAX_COMM_STEP.  ``auto``: the
    words of the per-case rule ``--comm-step auto`` stands for, its default (the bump
    studies' :func:`~qcfmu.core.parameters.study_step`); empty: no auto.
    """
    default = AUTO_STEP if auto else f"{DEFAULT_STEP:g}"
    choice = f"; auto: {auto}" if auto else ""
    parser.add_argument(
        "--comm-step",
        default=default,
        metavar="S",
        help=f"{what} [s] (default {default}; allowed (0, {top:g}]"
        f"{'; ' + why if why else ''}{choice})",
    )


def comm_step_from_args(args, auto: bool = False) -> float | str:
    """``--comm-step`` checked against its one allowed range (AUTO_STEP as it is, with
    ``auto``; refused without)."""
    value = args.comm_step
    if value == AUTO_STEP:
        if auto:
            return AUTO_STEP
        raise ParameterError(
            "--comm-step auto: only the bump studies choose a step per case; give a "
            f"step in (0, {MAX_COMM_STEP:g}] s"
        )
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ParameterError(
            f"--comm-step: communication step = {value!r} s is not a number"
            f"{' or auto' if auto else ''}"
        ) from None
    try:
        return check_comm_step(value)
    except ParameterError as exc:
        raise ParameterError(f"--comm-step: {exc}") from None


def add_fmu_options(parser) -> None:
    """``--car-fmu`` and ``--road-fmu`` (default: the FMUs qcfmu builds)."""
    for role, what, path in (("car", "quarter-car", CAR_FMU), ("road", "road-profile", ROAD_FMU)):
        help = f"the {what} FMU (default {path})"
        parser.add_argument(f"--{role}-fmu", default=str(path), metavar="FMU", help=help)


def fmus_from_args(args) -> dict[str, str]:
    """``--car-fmu`` and ``--road-fmu`` as the keywords ``car_fmu=``, ``road_fmu=`` of the
    studies and the optimiser, each checked to exist."""
    fmus = {"car_fmu": args.car_fmu, "road_fmu": args.road_fmu}
    for key, path in fmus.items():
        if not Path(path).is_file():
            raise FileNotFoundError(
                f"--{key[:-4]}-fmu {path!r}: file does not exist (run `qcfmu build`)"
            )
    return fmus


def add_out_option(parser, default: str, kind: str = "dir", what: str | None = None) -> None:
    """``--out``: a folder (``kind="dir"``) or a CSV file (``kind="file"``)."""
    if what is None:
        what = "output folder, created if its parent exists" if kind == "dir" else "output CSV"
    parser.add_argument(
        "--out",
        default=default,
        metavar="DIR" if kind == "dir" else "FILE.csv",
        help=f"{what} (default {default})",
    )


def add_choice_option(group, option: str, choices: tuple[str, ...], help: str) -> None:
    """An option taking one of ``choices``, the first its default."""
    group.add_argument(option, choices=choices, default=choices[0], help=help)


def add_running_options(parser) -> None:
    """How the cases of a study run: workers, Dask, resume, progress, start method."""
    r = parser.add_argument_group("running")
    r.add_argument(
        "--workers",
        type=int,
        metavar="N",
        help="worker processes (default: all cores; 1 = in this process)",
    )
    r.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run the cases on the Dask scheduler at ADDRESS (host:port), or "
        "'local' to start a local Dask cluster of --workers processes",
    )
    r.add_argument(
        "--restart",
        action="store_true",
        help="discard the rows of an earlier run in --out instead of resuming",
    )
    r.add_argument("--no-progress", action="store_true", help="no progress bar")
    r.add_argument(
        "--start-method",
        choices=("forkserver", "spawn"),
        help="how worker processes start (default forkserver where available)",
    )


def running_from_args(args) -> dict:
    """The running options as keyword arguments of :class:`qcfmu.studies.runner.Engine`."""
    same = {k: getattr(args, k) for k in ("workers", "scheduler", "restart", "start_method")}
    return {**same, "progress": not args.no_progress}


def parameter_table() -> str:
    """The car parameters, options and link parameters as a text table (for --help)."""
    width = max(len(p.name) for p in CAR_SPECS)

    def default(p):
        return p.choices[int(p.default - p.min)] if p.choices else f"{p.default:g}"

    rows = [
        f"  {p.name:<{width}} {default(p):>10} {p.unit:<6} {p.range_text():<22} {p.description}"
        for p in CAR_SPECS
    ]
    head = f"  {'name':<{width}} {'default':>10} {'unit':<6} {'allowed':<22} meaning"
    return "car parameters (--param NAME=VALUE):\n" + "\n".join([head, *rows])


def controller_from_args(args) -> dict:
    """The controller's ``--param`` overrides (names of the controller's parameter table)."""
    return {n: v for n, v in params_from_args(args).items() if n in CONTROLLER_PARAMETER_NAMES}


def add_controller_option(parser, help: str, choices=LAWS, fmu: bool = False) -> None:
    """``--controller LAW``, one of ``choices`` (default every law of
    :data:`qcfmu.core.parameters.LAWS`), read by :func:`law_from_args`; with ``fmu``, also
    ``--controller-fmu`` (default the SuspensionController.fmu qcfmu builds)."""
    parser.add_argument("--controller", choices=choices, metavar="LAW", help=help)
    if fmu:
        parser.add_argument(
            "--controller-fmu",
            default=str(CONTROLLER_FMU),
            metavar="FMU",
            help="SuspensionController.fmu",
        )


def law_from_args(args, car: dict) -> dict | None:
    """The controller of ``--controller LAW`` with its ``--param`` overrides (None without it,
    UsageError if a controller parameter is given); LQR weights or a washout that fail with
    ``car`` (car parameters) are refused here, up front (ParameterError)."""
    ctl = controller_from_args(args)
    if args.controller is None:
        if ctl:
            raise UsageError(
                f"--param {next(iter(ctl))}: a controller parameter needs --controller LAW"
            )
        return None
    controller = {**ctl, "law": args.controller}
    Controller(controller, car)
    return controller


def read_run(path) -> dict:
    """A run's CSV as {column: array}, whatever command wrote it: ``qcfmu run``'s
    ``car.z_h`` columns under the names ``simulate`` and ``reference`` give them
    (:func:`qcfmu.cosim.system.plain_names`)."""
    table = read_csv(path)
    names = plain_names(table)
    if len(set(names.values())) < len(names):  # two columns would take one name
        return table
    return {names[c]: v for c, v in table.items()}


def car_params_from_args(args) -> dict:
    """The car's ``--param`` overrides (every name that is not the controller's)."""
    return {n: v for n, v in params_from_args(args).items() if n not in CONTROLLER_PARAMETER_NAMES}


def case_from_args(args):
    """(RoadSpec, params dict) from parsed options; ParameterError on bad values."""
    return road_from_args(args), car_parameters(car_params_from_args(args))


def add_grid_option(group, option: str, default: str, what: str, allowed: str = "") -> None:
    """A grid option: ``START:STOP:STEP`` (inclusive), ``a,b,c`` or one value (the
    studies' one grid parser, :mod:`qcfmu.studies.grid`, reads it); ``--classes`` takes
    ISO 8608 classes (``A-E``, ``ABC``, ``A,C,E``)."""
    group.add_argument(
        option,
        default=default,
        metavar="CLASSES" if option == "--classes" else "GRID",
        help=f"{what} (default {default}" + (f"; allowed {allowed})" if allowed else ")"),
    )


def add_record_options(group, duration: float, warmup: float) -> None:
    """``--duration`` and ``--warmup`` of a random-road record [s] (roughness, control)."""
    for option, default, what in (
        ("--duration", duration, "seconds of random road at each speed"),
        ("--warmup", warmup, "start-up transient left out of the metrics [s]"),
    ):
        add_seconds_option(group, option, default, f"{what} (default {default:g})")


def add_exposure_option(group) -> None:
    """``--exposure-hours H``: the daily exposure of the health figures (A(8), daily VDV);
    checked by :func:`qcfmu.comfort.check_exposure_hours` (its allowed range (0, 24] h)."""
    group.add_argument(
        "--exposure-hours",
        type=float,
        default=DEFAULT_EXPOSURE_HOURS,
        metavar="H",
        help="daily exposure of the health figures A(8) and daily VDV [h] (default "
        f"{DEFAULT_EXPOSURE_HOURS:g}, the Directive's reference day; allowed (0, 24])",
    )


def cars_from_args(args) -> list[dict]:
    """The car-parameter overrides of the cars a command runs: its ``--param`` car and,
    with a ``--stiffnesses`` grid, that car with each K_s of the grid the paper did not
    study (the paper's springs are described in the report's springs section).

    [] for a command without ``--param`` or when the options give only default cars;
    ParameterError or ValueError for options the command itself refuses.
    """
    if getattr(args, "param", None) is None:
        return []
    base = car_params_from_args(args)
    cars = [base] if base else []
    if getattr(args, "stiffnesses", None) is not None:
        grid = parse_grid(args.stiffnesses, "--stiffnesses", car_spec("K_s").check)
        cars += [{**base, "K_s": k} for k in grid if k not in PAPER_STIFFNESSES]
    return cars


def warn_if_implausible(args, command: str) -> str | None:
    """Print once on stderr, as ``qcfmu <command>: warning: ...``, the
    :func:`qcfmu.reference.plausibility_warning` of the cars of ``args``
    (:func:`cars_from_args`); return it (None: nothing to say).  Options the command
    refuses are left to the command to report."""
    try:
        cars = cars_from_args(args)
        if not cars:
            return None
        from qcfmu.reference import plausibility_warning  # heavy: scipy

        text = plausibility_warning(cars)
    except (ParameterError, ValueError):
        return None
    if text:
        print(f"qcfmu {command}: warning: {text}", file=sys.stderr)
    return text


def command_line(command: str) -> str:
    """The command line that ran ``qcfmu COMMAND`` as a user would type it again (``qcfmu
    COMMAND`` itself when called from Python), for a report to quote."""
    if sys.argv[1:2] != [command]:
        return f"qcfmu {command}"
    return "qcfmu " + " ".join(shlex.quote(a) for a in sys.argv[1:])

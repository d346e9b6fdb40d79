"""Command line of the studies: ``qcfmu study speed|damping|roughness|control|hardware`` and
``qcfmu paper``.

``study speed`` writes ``speed.csv`` and figs. 6-8, ``study damping`` writes
``damping.csv`` and figs. 9-11, ``study roughness`` writes ``roughness.csv``,
its summary, figure and markdown section into ``--out``; the bump studies
print the findings their data decide; ``study hardware`` reruns the speed study with a
bilinear damper and bump stops and writes ``hardware.md`` (:mod:`qcfmu.studies.hardware`).  ``paper`` runs the speed and damping
studies, the ISO 8608 roughness study (into ``roughness/``), the control
study and the validation on one pool of workers and writes ``report.md``
(:mod:`qcfmu.studies.paper`).  Every study is resumable: rows already in
``--out`` with the same settings are reused.  Grids are ``START:STOP:STEP``
(inclusive), ``a,b,c`` or one value; speeds in km/h, lengths and heights in m,
K_s in N/m, C_s in N.s/m.
"""

from __future__ import annotations

import argparse

from qcfmu.cli.options import (
    add_choice_option,
    add_comm_step_option,
    add_exposure_option,
    add_fmu_options,
    add_grid_option,
    add_out_option,
    add_param_option,
    add_record_options,
    add_road_options,
    add_running_options,
    car_params_from_args,
    comm_step_from_args,
    command_line,
    controller_from_args,
    fmus_from_args,
    params_from_args,
    road_options_from_args,
    running_from_args,
)
from qcfmu.comfort import check_exposure_hours, check_sample_interval, max_sample_interval
from qcfmu.core.parameters import AUTO_STEP, DEFAULT_STEP, car_spec, road_spec
from qcfmu.studies import cases as studies
from qcfmu.studies import control, findings, hardware, roughness
from qcfmu.studies.grid import parse_classes, parse_grid, seed_grid, speed_grid

SPEED_DEFAULTS = {"speeds": "5:40:1", "lengths": "3.7,2,1"}
DAMPING_DEFAULTS = {
    "dampings": "500:3000:50",
    "stiffnesses": "2500,10000,20000",
    "speed_kmh": 10.0,
    "length": 1.0,
    "other_lengths": "3.7,2",
    "other_dampings": studies.OTHER_DAMPINGS_GRID,
}
ROUGHNESS_DEFAULTS = {"speeds": "20:100:10", "classes": "A-E", "seeds": "0,1,2"}


#: The road options that put another road in place of the bump studies' bump.
_OTHER_ROAD = ("road", "profile_file", "interpolation", "ramp")


def _common(
    p: argparse.ArgumentParser,
    out_default: str,
    func,
    bump: bool = True,
    tire_models: bool = True,
    other_road: bool = True,
) -> None:
    """The options every study subcommand shares (and the bump's, with ``bump``; with
    ``tire_models`` too, the bump studies' rerun with the unilateral tire; with ``other_road``
    the road options that put another road in the bump's place), and ``func``, the function
    that runs the subcommand."""
    p.set_defaults(func=func)
    add_out_option(p, out_default)
    add_running_options(p)
    b = p.add_argument_group("bump and car" if bump else "car")
    if bump:
        add_road_options(b, ("height", "distance"))
        if other_road:
            add_road_options(b, _OTHER_ROAD, defaults=False)
    add_param_option(p, b, "a fixed car parameter")
    add_comm_step_option(
        b,
        "communication and output step",
        max_sample_interval(),
        "the comfort columns need >= 500 Hz",
        auto=studies.auto_step_words() + " (the roughness and control studies: 1 ms)"
        if bump
        else "",
    )
    if bump and tire_models:
        add_choice_option(
            b,
            "--tire-contact",
            ("linear", "unilateral"),
            "linear (the paper's tire, default) or unilateral: also rerun the "
            "study with the tire that never pulls (the wheel leaves the road) "
            "into OUT/unilateral, draw it dashed in the figures and write "
            "OUT/tire_models.md (how much each figure changes)",
        )
    add_fmu_options(b)


def _speed_grid(p):
    g = p.add_argument_group("speed study (figs. 6-8)")
    add_grid_option(g, "--speeds", SPEED_DEFAULTS["speeds"], "speeds [km/h]", "(0, 360]")
    add_grid_option(
        g, "--lengths", SPEED_DEFAULTS["lengths"], "bump lengths [m]", _range(road_spec, "length")
    )


def _range(spec, name: str) -> str:
    return spec(name).range_text()


def _damping_grid(p, prefix=""):
    g = p.add_argument_group("damping study (figs. 9-11)")
    d = DAMPING_DEFAULTS
    for name, what, spec in (
        ("dampings", "suspension damping C_s [N.s/m]", "C_s"),
        ("stiffnesses", "suspension stiffness K_s [N/m]", "K_s"),
    ):
        add_grid_option(g, f"--{name}", d[name], what, _range(car_spec, spec))
    for name, typ, meta, what in (
        ("speed_kmh", float, "KMH", "speed of the damping study [km/h] (default 10)"),
        (
            "length",
            float,
            "M",
            "bump length of the damping study's figures and full --dampings grid [m] "
            "(default 1, the city bump)",
        ),
        (
            "other_lengths",
            str,
            "GRID",
            "further bump lengths [m] the findings are decided on (the paper does not say "
            f"which bump its damping study used; default {d['other_lengths']}, the speed "
            "study's other bumps; none: only the one length)",
        ),
    ):
        option, dest = f"--{prefix}{name.replace('_', '-')}", f"damping_{name}"
        g.add_argument(option, dest=dest, type=typ, default=d[name], metavar=meta, help=what)
    add_grid_option(
        g,
        "--other-dampings",
        d["other_dampings"],
        "C_s grid [N.s/m] on the other lengths: coarser than --dampings, since they "
        "decide the findings only",
        _range(car_spec, "C_s"),
    )


def _roughness_grid(p):
    g = p.add_argument_group("ISO 8608 random roads")
    d = ROUGHNESS_DEFAULTS
    add_grid_option(g, "--speeds", d["speeds"], "speeds [km/h]", "(0, 360]")
    add_grid_option(g, "--classes", d["classes"], "ISO 8608 classes, e.g. A-E, ABC or A,C,E")
    add_grid_option(g, "--seeds", d["seeds"], "random-phase seeds", _range(road_spec, "seed"))
    add_record_options(g, roughness.DEFAULT_DURATION, roughness.DEFAULT_WARMUP)
    add_road_options(g, ("waves", "n_max"), defaults=False)
    add_exposure_option(g)


def register(subparsers) -> None:
    """Add ``study`` (with ``speed``, ``damping``, ``roughness``) and ``paper``."""
    fmt = argparse.RawDescriptionHelpFormatter
    study = subparsers.add_parser(
        "study",
        help="a parameter study through the FMUs (speed: "
        "figs. 6-8, damping: figs. 9-11, roughness: ISO 8608 roads)",
        description=__doc__,
        formatter_class=fmt,
    )
    kinds = study.add_subparsers(dest="study", metavar="STUDY", required=True)
    p = kinds.add_parser(
        "speed",
        help="figs. 6-8: speed x bump length",
        description="Ride comfort, road holding and head displacement against "
        "speed, one curve per bump length (paper figs. 6-8).",
    )
    _speed_grid(p)
    _common(p, "results/study", _cmd_study)
    p = kinds.add_parser(
        "damping",
        help="figs. 9-11: C_s x K_s",
        description="Ride comfort, road holding and head displacement against "
        "suspension damping, one curve per spring stiffness (figs. 9-11, on the --length "
        "bump), and the paper's findings 4-8 decided on each bump length (--length and "
        "--other-lengths).",
    )
    _damping_grid(p)
    _common(p, "results/study", _cmd_study)
    p = kinds.add_parser(
        "roughness",
        help="ISO 8608 random roads: comfort and road holding against speed, classes A-E",
        description=roughness.__doc__,
        formatter_class=fmt,
    )
    _roughness_grid(p)
    _common(p, "results/roughness", _cmd_roughness, bump=False)
    p = kinds.add_parser(
        "control",
        help="passive against active and semi-active suspension "
        "(SuspensionController.fmu) on bumps and ISO 8608 roads",
        description=control.__doc__,
        formatter_class=fmt,
    )
    add_out_option(p, "results/control")
    add_running_options(p)
    g = p.add_argument_group("grid")
    roads = ", ".join(f"{k} = {v}" for k, v in control.ROADS.items())
    add_grid_option(g, "--roads", "1,2,3,4", f"roads: {roads}")
    add_grid_option(g, "--seeds", "0,1,2", "random-road seeds (the bumps run once)")
    add_grid_option(
        g,
        "--dampings",
        ",".join(f"{c:g}" for c in control.DEFAULT_DAMPINGS),
        "passive C_s sweep [N.s/m], the trade-off curve",
    )
    add_record_options(g, control.DEFAULT_DURATION, control.DEFAULT_WARMUP)
    add_comm_step_option(
        g,
        "communication and output step",
        max_sample_interval(),
        "the comfort metrics need >= 500 Hz",
    )
    add_param_option(p, g, "a car parameter (not C_s: --dampings) or a controller parameter")
    p.set_defaults(func=_cmd_control)
    p = kinds.add_parser(
        "hardware",
        help="figs. 6-8 again with a bilinear damper and bump stops: how much each of the "
        "paper's findings changes",
        description="Rerun the paper's speed study (figs. 6-8) with the real suspension "
        "hardware of docs/hardware.md: a bilinear (asymmetric, digressive) damper and bump "
        "and rebound stops. Both runs, the car as given into OUT/ and the hardware into "
        "OUT/hardware/, go through the FMUs with every case checked against the exact "
        "reference, in parallel and resumable. OUT/hardware.md states how much each of the "
        "paper's findings changes (the verdicts on both cars side by side, with the numbers "
        "that decide them) and how much the headline metrics change; "
        "OUT/hardware/fig06-08.png draw the hardware with the car as given dashed. --param "
        "sets a fixed car parameter of both runs (the links' too, e.g. --param "
        "K_stop=300000); damper and bump_stops are the study's own. A hardware case costs "
        "about 15 times a case of the paper's car (its exact reference locates every "
        "switch of the links; docs/studies.md gives the time).",
    )
    _speed_grid(p)
    _common(p, "results/hardware", _cmd_study, tire_models=False)
    p = subparsers.add_parser(
        "paper",
        help="the studies, the validation and report.md",
        description="Reproduce the paper's figs. 6-11 through the FMUs, "
        "validate the co-simulation against the exact reference, test the "
        f"paper's {len(findings.FINDINGS)} findings on the data (those of the damping "
        "study on each of its bump lengths), run the ISO 8608 roughness "
        "study and write report.md.",
        formatter_class=fmt,
    )
    _speed_grid(p)
    _damping_grid(p, prefix="damping-")
    p.add_argument(
        "--hardware",
        action="store_true",
        help="also rerun the speed study with a bilinear damper and bump stops and add "
        "`qcfmu study hardware`'s section to the report (off by default: it adds as many "
        "cases as the speed study, each about 15 times as costly)",
    )
    add_choice_option(
        p,
        "--validation",
        ("full", "quick", "none"),
        "validation cases and step sizes (default full)",
    )
    add_choice_option(
        p,
        "--roughness",
        ("quick", "full", "none"),
        "ISO 8608 random-road study in the report (the study the paper did not "
        f"do): quick = classes {roughness.DEFAULT_CLASSES[0]}-{roughness.DEFAULT_CLASSES[-1]} "
        f"at {', '.join(f'{v:g}' for v in roughness.QUICK['speeds_kmh'])} km/h, seeds "
        f"{', '.join(str(x) for x in roughness.QUICK['seeds'])}; full = "
        "`qcfmu study roughness` defaults (default quick)",
    )
    add_exposure_option(p)
    add_choice_option(
        p,
        "--control",
        ("quick", "full", "none"),
        "passive against controlled suspensions (SuspensionController.fmu) in the "
        f"report: quick = {len(control.QUICK['seeds'])} seed(s), "
        f"{len(control.QUICK['dampings'])} passive dampings, {control.QUICK['duration']:g} s of "
        "random road, and the report says a quick grid decided it; full "
        "= `qcfmu study control` defaults (default quick)",
    )
    add_choice_option(
        p,
        "--optimize",
        ("quick", "none"),
        "a short multi-objective optimisation of suspension and seat in the "
        "report (quick: a small NSGA-II budget; `qcfmu optimize` for more)",
    )
    _common(p, "results/paper", _cmd_paper, other_road=False)  # the paper's studies: its bump


def specs_from_args(args, which) -> list:
    """The StudySpecs of parsed options (``which``: study names); ParameterError on bad input.

    With ``--tire-contact unilateral`` they are the linear tire's (over --param tire_contact):
    the study reruns them with the unilateral one.
    """
    params = params_from_args(args)
    if getattr(args, "tire_contact", None) == "unilateral":
        params["tire_contact"] = car_spec("tire_contact").check("linear")
    other = road_options_from_args(args, _OTHER_ROAD)
    if "road" in other:
        other["profile"] = other.pop("road")
    common = dict(
        height=args.height,
        distance=args.distance,
        road_options=other,
        **fmus_from_args(args),
        comm_step=comm_step_from_args(args, auto=True),
    )
    specs = []
    if "speed" in which:
        specs.append(
            studies.make_spec(
                "speed",
                parse_grid(args.lengths, "--lengths", road_spec("length").check),
                speed_grid(args.speeds),
                params=params,
                **common,
            )
        )
    if "damping" in which:
        dparams = (
            {k: v for k, v in params.items() if k not in ("K_s", "C_s")}
            if "speed" in which
            else params
        )
        length = road_spec("length").check(args.damping_length)
        specs.append(
            studies.make_spec(
                "damping",
                (length, *(L for L in _other_lengths(args) if L != length)),
                (args.damping_speed_kmh,),
                parse_grid(args.stiffnesses, "--stiffnesses", car_spec("K_s").check),
                parse_grid(args.dampings, "--dampings", car_spec("C_s").check),
                params=dparams,
                other_dampings=parse_grid(
                    args.other_dampings, "--other-dampings", car_spec("C_s").check
                ),
                **common,
            )
        )
    return specs


def _other_lengths(args) -> tuple:
    """The damping study's further bump lengths [m] ('none': none)."""
    text = args.damping_other_lengths
    if str(text).strip().lower() == "none":
        return ()
    option = "--damping-other-lengths" if args.command == "paper" else "--other-lengths"
    return parse_grid(text, option, road_spec("length").check)


def fixed_step(args) -> float:
    """``--comm-step`` of a study without a per-case rule (roughness, control): a step [s];
    ``auto`` (``qcfmu paper``'s default) is DEFAULT_STEP there."""
    h = comm_step_from_args(args, auto=True)
    return DEFAULT_STEP if h == AUTO_STEP else h


def roughness_spec_from_args(args, grid: str | None = None, folder: str = ""):
    """The RoughnessSpec of parsed options; ``grid`` (quick/full) for ``qcfmu paper``."""
    if grid is None:
        kw = dict(
            speeds_kmh=speed_grid(args.speeds),
            classes=parse_classes(args.classes),
            seeds=seed_grid(args.seeds),
        )
    else:
        kw = dict(roughness.QUICK) if grid == "quick" else {}
    # `qcfmu paper` has no --duration, --warmup, --waves, --n-max: the defaults.
    return roughness.make_spec(
        **fmus_from_args(args),
        duration=getattr(args, "duration", roughness.DEFAULT_DURATION),
        warmup=getattr(args, "warmup", roughness.DEFAULT_WARMUP),
        params=params_from_args(args),
        comm_step=fixed_step(args),
        road_options=road_options_from_args(args, ("waves", "n_max")),
        folder=folder,
        exposure_hours=check_exposure_hours(args.exposure_hours),
        **kw,
    )


def _timing(summary) -> str:
    return (
        f"{sum(summary.computed.values())} cases in {summary.wall_s:.1f} s "
        f"({summary.backend}, {summary.workers} worker(s))"
    )


def _cmd_study(args) -> int:
    """``study speed``, ``study damping`` and ``study hardware`` (the speed study's grid)."""
    if args.study == "hardware":
        (spec,) = specs_from_args(args, ("speed",))
        res = hardware.run_hardware(spec, args.out, **running_from_args(args))
    else:
        tire_models = args.tire_contact == "unilateral"
        specs = specs_from_args(args, (args.study,))
        res = studies.run_study(specs, args.out, tire_models, **running_from_args(args))
    print(*res.lines(), *(f"wrote {f}" for f in res.files), _timing(res.summary), sep="\n")
    return 0 if res.summary.ok else 1


def _cmd_roughness(args) -> int:
    spec = roughness_spec_from_args(args)
    res = roughness.run_spec(spec, args.out, **running_from_args(args))
    summary = res["run"]
    wrote = [f"wrote {res[k]}" for k in ("summary_csv", "figure", "markdown_file")]
    print(res["markdown"], summary.line(spec), *wrote, _timing(summary), sep="\n")
    return 0 if summary.ok else 1


def _cmd_control(args) -> int:
    h = comm_step_from_args(args)
    check_sample_interval(h)
    grid = control.cases(
        roads=[int(r) for r in parse_grid(args.roads, "--roads")],
        seeds=seed_grid(args.seeds),
        dampings=parse_grid(args.dampings, "--dampings", car_spec("C_s").check),
        duration=args.duration,
        warmup=args.warmup,
        comm_step=h,
        params=car_params_from_args(args),
        controller=controller_from_args(args),
    )
    res = control.run(args.out, grid, **running_from_args(args))
    note = [res["grid_note"]] if res["grid_note"] else []
    wrote = [f"wrote {f}" for f in (res["csv"], *res["figures"])]
    counts = f"{res['computed']} runs computed, {res['reused']} reused, {res['failed']} failed"
    print(*note, res["finding"], *wrote, f"{counts} in {res['wall_s']:.1f} s", sep="\n")
    return 0 if not res["failed"] else 1


def _cmd_paper(args) -> int:
    from qcfmu.studies.optimize_report import paper_setup  # heavy: matplotlib, pymoo
    from qcfmu.studies.paper import Paper, run_paper  # heavy: matplotlib

    paper = Paper(
        specs_from_args(args, ("speed", "damping")),
        None
        if args.roughness == "none"
        else roughness_spec_from_args(args, args.roughness, folder="roughness"),
        () if args.control == "none" else control.paper_grid(args.control, fixed_step(args)),
        None
        if args.optimize == "none"
        else paper_setup(params_from_args(args), **fmus_from_args(args)),
        None if args.validation == "none" else args.validation,
        args.tire_contact == "unilateral",
        command_line("paper"),
        args.hardware,
    )
    res = run_paper(paper, args.out, **running_from_args(args))
    print(*res.lines, sep="\n")
    return 0 if res.ok else 1

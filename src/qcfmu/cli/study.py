"""Command line of the studies: ``qcfmu study speed|damping|roughness`` and ``qcfmu paper``.

``study speed`` writes ``speed.csv`` and figs. 6-8, ``study damping`` writes
``damping.csv`` and figs. 9-11, ``study roughness`` writes ``roughness.csv``,
its summary, figure and markdown section into ``--out``; the bump studies
print the findings their data decide.  ``paper`` runs the speed and damping
studies, the ISO 8608 roughness study (into ``roughness/``) and the validation
on one pool of workers and writes ``report.md``.  Every study is resumable:
rows already in ``--out`` with the same settings are reused.  Grids are
``START:STOP:STEP`` (inclusive), ``a,b,c`` or one value; speeds in km/h,
lengths and heights in m, K_s in N/m, C_s in N.s/m.  Exit status 0 when
every case ran and the validation passed, 1 otherwise, 2 for bad input.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from qcfmu.cli.options import (
    add_comm_step_option,
    add_fmu_options,
    add_out_option,
    add_param_option,
    add_record_options,
    add_running_options,
    comm_step_from_args,
    params_from_args,
)
from qcfmu.comfort import check_sample_interval, max_sample_interval
from qcfmu.core.parameters import car_parameters, car_spec, road_spec, static_tire_deflection
from qcfmu.results import write_atomic
from qcfmu.studies import cases as studies
from qcfmu.studies import control, roughness
from qcfmu.studies.findings import evaluate
from qcfmu.studies.grid import parse_classes, parse_grid, seed_grid, speed_grid

SPEED_DEFAULTS = {"speeds": "5:40:1", "lengths": "3.7,2,1"}
DAMPING_DEFAULTS = {
    "dampings": "500:3000:50",
    "stiffnesses": "2500,10000,20000",
    "speed_kmh": 10.0,
    "length": 1.0,
}
ROUGHNESS_DEFAULTS = {"speeds": "20:100:10", "classes": "A-E", "seeds": "0,1,2"}


def _common(p: argparse.ArgumentParser, out_default: str, bump: bool = True) -> None:
    """The options every study subcommand shares (and the bump's, with ``bump``)."""
    add_out_option(p, out_default)
    add_running_options(p)
    b = p.add_argument_group("bump and car" if bump else "car")
    if bump:
        b.add_argument(
            "--height",
            type=float,
            default=road_spec("height").default,
            metavar="M",
            help=f"bump height [m] (default 0.1; allowed {road_spec('height').range_text()})",
        )
        b.add_argument(
            "--distance",
            type=float,
            default=road_spec("distance").default,
            metavar="M",
            help=f"distance of the wheel before the bump at t = 0 [m] "
            f"(default 1; allowed {road_spec('distance').range_text()})",
        )
    add_param_option(p, b, "a fixed car parameter")
    add_comm_step_option(
        b,
        "communication and output step",
        max_sample_interval(),
        "the comfort columns need >= 500 Hz",
    )
    if bump:
        b.add_argument(
            "--tire-contact",
            choices=("linear", "unilateral"),
            default="linear",
            help="linear (the paper's tire, default) or unilateral: also rerun the "
            "study with the tire that never pulls (the wheel leaves the road) "
            "into OUT/unilateral, draw it dashed in the figures and write "
            "OUT/tire_models.md (how much each figure changes)",
        )
    add_fmu_options(b)


def _speed_grid(p):
    g = p.add_argument_group("speed study (figs. 6-8)")
    g.add_argument(
        "--speeds",
        default=SPEED_DEFAULTS["speeds"],
        metavar="GRID",
        help="speeds [km/h] (default 5:40:1; allowed (0, 360])",
    )
    g.add_argument(
        "--lengths",
        default=SPEED_DEFAULTS["lengths"],
        metavar="GRID",
        help=f"bump lengths [m] (default 3.7,2,1; allowed {road_spec('length').range_text()})",
    )


def _damping_grid(p, prefix=""):
    g = p.add_argument_group("damping study (figs. 9-11)")
    g.add_argument(
        "--dampings",
        default=DAMPING_DEFAULTS["dampings"],
        metavar="GRID",
        help=f"suspension damping C_s [N.s/m] (default 500:3000:50; allowed "
        f"{car_spec('C_s').range_text()})",
    )
    g.add_argument(
        "--stiffnesses",
        default=DAMPING_DEFAULTS["stiffnesses"],
        metavar="GRID",
        help=f"suspension stiffness K_s [N/m] (default 2500,10000,20000; allowed "
        f"{car_spec('K_s').range_text()})",
    )
    g.add_argument(
        f"--{prefix}speed-kmh",
        dest="damping_speed_kmh",
        type=float,
        default=DAMPING_DEFAULTS["speed_kmh"],
        metavar="KMH",
        help="speed of the damping study [km/h] (default 10)",
    )
    g.add_argument(
        f"--{prefix}length",
        dest="damping_length",
        type=float,
        default=DAMPING_DEFAULTS["length"],
        metavar="M",
        help="bump length of the damping study [m] (default 1, the city bump)",
    )


def _roughness_grid(p, prefix=""):
    g = p.add_argument_group("ISO 8608 random roads")
    d = ROUGHNESS_DEFAULTS
    if not prefix:  # `qcfmu paper` has --roughness quick|full|none instead
        g.add_argument(
            "--speeds",
            default=d["speeds"],
            metavar="GRID",
            help=f"speeds [km/h] (default {d['speeds']}; allowed (0, 360])",
        )
        g.add_argument(
            "--classes",
            default=d["classes"],
            metavar="CLASSES",
            help=f"ISO 8608 classes, e.g. A-E, ABC or A,C,E (default {d['classes']})",
        )
        g.add_argument(
            "--seeds",
            default=d["seeds"],
            metavar="GRID",
            help=f"random-phase seeds (default {d['seeds']}; allowed "
            f"{road_spec('seed').range_text()})",
        )
    add_record_options(g, roughness.DEFAULT_DURATION, roughness.DEFAULT_WARMUP)
    for name, typ, meta in (("waves", int, "N"), ("n_max", float, "1/M")):
        spec = road_spec(name)
        g.add_argument(
            "--" + name.replace("_", "-"),
            type=typ,
            default=None,
            metavar=meta,
            help=f"{spec.description} (default {spec.default:g}; allowed {spec.range_text()})",
        )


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
    kinds = study.add_subparsers(dest="study", metavar="STUDY")
    kinds.required = True
    p = kinds.add_parser(
        "speed",
        help="figs. 6-8: speed x bump length",
        description="Ride comfort, road holding and head displacement against "
        "speed, one curve per bump length (paper figs. 6-8).",
    )
    _speed_grid(p)
    _common(p, "results/study")
    p.set_defaults(func=_cmd_study)
    p = kinds.add_parser(
        "damping",
        help="figs. 9-11: C_s x K_s",
        description="Ride comfort, road holding and head displacement against "
        "suspension damping, one curve per spring stiffness (figs. 9-11).",
    )
    _damping_grid(p)
    _common(p, "results/study")
    p.set_defaults(func=_cmd_study)
    p = kinds.add_parser(
        "roughness",
        help="ISO 8608 random roads: comfort and road holding against speed, classes A-E",
        description=roughness.__doc__,
        formatter_class=fmt,
    )
    _roughness_grid(p)
    _common(p, "results/roughness", bump=False)
    p.set_defaults(func=_cmd_roughness)
    register_control(kinds)
    p = subparsers.add_parser(
        "paper",
        help="the studies, the validation and report.md",
        description="Reproduce the paper's figs. 6-11 through the FMUs, "
        "validate the co-simulation against the exact reference, test the "
        "paper's five findings on the data, run the ISO 8608 roughness "
        "study and write report.md.",
        formatter_class=fmt,
    )
    _speed_grid(p)
    _damping_grid(p, prefix="damping-")
    p.add_argument(
        "--validation",
        choices=("full", "quick", "none"),
        default="full",
        help="validation cases and step sizes (default full)",
    )
    p.add_argument(
        "--roughness",
        choices=("quick", "full", "none"),
        default="quick",
        help="ISO 8608 random-road study in the report (the study the paper did not "
        "do): quick = classes A-E at 30, 60, 90 km/h, seeds 0 and 1; full = "
        "`qcfmu study roughness` defaults (default quick)",
    )
    p.add_argument(
        "--control",
        choices=("quick", "full", "none"),
        default="quick",
        help="passive against controlled suspensions (SuspensionController.fmu) in the "
        "report: quick = one seed, 5 passive dampings, 5 s of random road; full "
        "= `qcfmu study control` defaults (default quick)",
    )
    p.add_argument(
        "--optimize",
        choices=("quick", "none"),
        default="quick",
        help="a short multi-objective optimisation of suspension and seat in the "
        "report (quick: a small NSGA-II budget; `qcfmu optimize` for more)",
    )
    _common(p, "results/paper")
    p.set_defaults(func=_cmd_paper)


def _check_fmus(args) -> None:
    for name in ("car_fmu", "road_fmu"):
        if not Path(getattr(args, name)).is_file():
            raise FileNotFoundError(
                f"--{name.replace('_', '-')} {getattr(args, name)!r}: "
                f"file does not exist (run `qcfmu build`)"
            )


def specs_from_args(args, which, tire_contact: str | None = None) -> list:
    """The StudySpecs of parsed options (``which``: study names); ParameterError on bad input.

    ``tire_contact`` ('linear' | 'unilateral') overrides --param tire_contact.
    """
    params = params_from_args(args)
    if tire_contact is not None:
        params["tire_contact"] = car_spec("tire_contact").check(tire_contact)
    common = dict(
        height=args.height,
        distance=args.distance,
        comm_step=comm_step_from_args(args),
        car_fmu=args.car_fmu,
        road_fmu=args.road_fmu,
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
        specs.append(
            studies.make_spec(
                "damping",
                (args.damping_length,),
                (args.damping_speed_kmh,),
                parse_grid(args.stiffnesses, "--stiffnesses", car_spec("K_s").check),
                parse_grid(args.dampings, "--dampings", car_spec("C_s").check),
                params=dparams,
                **common,
            )
        )
    _check_fmus(args)
    return specs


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
    extra = {k: getattr(args, k) for k in ("waves", "n_max") if getattr(args, k, None) is not None}
    spec = roughness.make_spec(
        duration=getattr(args, "duration", roughness.DEFAULT_DURATION),
        warmup=getattr(args, "warmup", roughness.DEFAULT_WARMUP),
        params=params_from_args(args),
        comm_step=comm_step_from_args(args),
        car_fmu=args.car_fmu,
        road_fmu=args.road_fmu,
        road_options=extra,
        folder=folder,
        **kw,
    )
    _check_fmus(args)
    return spec


def _run(args, specs, validation, out=None):
    return studies.run(
        specs,
        out or args.out,
        workers=args.workers,
        scheduler=args.scheduler,
        restart=args.restart,
        progress=not args.no_progress,
        validation=validation,
        start_method=args.start_method,
    )


def _finish(specs, summary, out: Path, compare=None) -> list[Path]:
    """CSV and figures of each study; ``compare``: {study: unilateral rows} drawn dashed."""
    from qcfmu.studies.figures import study_figures  # heavy: matplotlib

    files = []
    for s in specs:
        store = summary.stores[s.name]
        rows = summary.rows(s.name)
        note = window_note(rows)
        files += [store.path] + study_figures(
            s.name,
            rows,
            out,
            note,
            static_tire_deflection(car_parameters(s.params)),
            (compare or {}).get(s.name),
            s.params,
        )
        _print_rows(s.name, summary)
    return files


def window_note(rows) -> str:
    """The metric windows of ``rows`` in words: one per case, so a span of starts and ends."""
    if not rows:
        return ""
    starts = [r["window_start"] for r in rows]
    ends = [r["window_end"] for r in rows]

    def span(xs):
        lo, hi = min(xs), max(xs)
        return f"{lo:.2f} s" if abs(hi - lo) < 5e-3 else f"{lo:.2f} to {hi:.2f} s"

    return (
        "each case's metrics are averaged over its own window, from the wheel meeting "
        f"the bump (t = {span(starts)} over these cases) to 3 s after it leaves it "
        f"(t = {span(ends)})"
    )


def _print_rows(name: str, summary) -> None:
    store = summary.stores[name]
    n = summary.reused[name], summary.computed[name], summary.failed[name]
    rows = summary.rows(name)
    other = len(store.rows) - len(rows)
    print(
        f"{name}: {len(rows)} rows in {store.path} ({n[0]} reused, {n[1]} computed, "
        f"{n[2]} failed"
        + (f"; {other} more row(s) of other grids kept in the file, not reported" if other else "")
        + ")"
    )
    if store.failures:
        print(f"  failed cases listed in {store.failures_path}")


def _print_findings(found) -> None:
    for f in found:
        print(f"finding {f.number} ({f.figure}): {f.verdict.upper()} - {f.claim}")
        for n in f.numbers:
            print(f"    {n}")


def _unilateral_rerun(args, which, out: Path):
    """The same studies with the unilateral tire into OUT/unilateral: (specs, summary, rows)."""
    uout = out / "unilateral"
    out.mkdir(exist_ok=True)
    print(f"rerunning with tire_contact = unilateral into {uout}")
    uspecs = specs_from_args(args, which, "unilateral")
    usummary = _run(args, uspecs, None, uout)
    _finish(uspecs, usummary, uout)
    return uspecs, usummary, {s.name: usummary.rows(s.name) for s in uspecs}


def write_tire_models(out: Path, rows: dict, unilateral_rows: dict) -> Path:
    """OUT/tire_models.md: where the linear tire pulls and what the unilateral tire changes."""
    from qcfmu.studies.report import _liftoff_section  # heavy: matplotlib

    lines = ["# The two tire models: linear (the paper's) and unilateral (lift-off)", ""]
    lines += _liftoff_section(rows, unilateral_rows)
    lin = {f.number: f for f in evaluate(rows.get("speed"), rows.get("damping"))}
    uni = evaluate(unilateral_rows.get("speed"), unilateral_rows.get("damping"))
    lines += [
        "## The paper's findings with either tire",
        "",
        "| # | finding | linear tire | unilateral tire |",
        "|---|---|---|---|",
    ]
    lines += [
        f"| {f.number} | {f.claim} | {lin[f.number].verdict} | {f.verdict} |"
        for f in uni
        if f.number in lin
    ]
    return write_atomic(out / "tire_models.md", "\n".join(lines) + "\n")


def _cmd_study(args) -> int:

    unilateral = args.tire_contact == "unilateral"
    specs = specs_from_args(args, (args.study,), "linear" if unilateral else None)
    summary = _run(args, specs, None)
    out = Path(args.out)
    urows, ok = None, True
    if unilateral:
        _, usummary, urows = _unilateral_rerun(args, (args.study,), out)
        ok = usummary.ok
    files = _finish(specs, summary, out, urows)
    rows = summary.rows(args.study)
    _print_findings(
        evaluate(rows, None) if args.study == "speed" else evaluate(None, rows, specs[0].params)
    )
    for f in files[1:]:
        print(f"wrote {f}")
    if unilateral:
        print(f"wrote {write_tire_models(out, {args.study: rows}, urows)}")
    print(
        f"{sum(summary.computed.values())} cases in {summary.wall_s:.1f} s "
        f"({summary.backend}, {summary.workers} worker(s))"
    )
    return 0 if summary.ok and ok else 1


def _cmd_roughness(args) -> int:
    spec = roughness_spec_from_args(args)
    summary = _run(args, [spec], None)
    res = roughness.finish(spec, summary, args.out)
    print(res["markdown"])
    _print_rows(spec.name, summary)
    for k in ("summary_csv", "figure", "markdown_file"):
        print(f"wrote {res[k]}")
    print(
        f"{summary.computed[spec.name]} cases in {summary.wall_s:.1f} s "
        f"({summary.backend}, {summary.workers} worker(s))"
    )
    return 0 if summary.ok else 1


def _roughness_into_report(res: dict, out: Path, report: Path) -> None:
    """Append the ISO 8608 study's section (``res``: :func:`roughness.finish`) to report.md."""
    fig = Path(res["figure"]).relative_to(out)
    text = report.read_text()
    text += (
        "\n## ISO 8608 random roads: the study the paper did not do\n\n"
        f"![ISO 8608 roughness study]({fig.as_posix()})\n\n"
        + res["markdown"].strip()
        + f"\n\n({res['runs']} co-simulations, run on the same pool as the bump studies; "
        f"files in `{fig.parent.as_posix()}/`.)\n"
    )
    write_atomic(report, text)


def _control_into_report(args, out: Path, report: Path) -> None:
    """Run the control study into out/control and append its section to report.md."""

    kw = (
        {}
        if args.control == "full"
        else {"seeds": (0,), "dampings": control.QUICK_DAMPINGS, "duration": 5.0}
    )
    grid = control.cases(comm_step=comm_step_from_args(args), **kw)
    res = control.run(
        out / "control",
        grid,
        workers=args.workers,
        restart=args.restart,
        progress=not args.no_progress,
    )
    report.write_text(report.read_text() + "\n" + control.markdown(res, out) + "\n")
    for f in res["figures"]:
        print(f"wrote {f}")


def register_control(kinds):
    """Add ``study control`` to the ``study`` subcommands ``kinds``."""

    p = kinds.add_parser(
        "control",
        help="passive against active and semi-active suspension "
        "(SuspensionController.fmu) on bumps and ISO 8608 roads",
        description=control.__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_out_option(p, "results/control")
    add_running_options(p)
    g = p.add_argument_group("grid")
    g.add_argument(
        "--roads",
        default="1,2,3,4",
        metavar="LIST",
        help="roads: "
        + ", ".join(f"{k} = {v}" for k, v in control.ROADS.items())
        + " (default 1,2,3,4)",
    )
    g.add_argument(
        "--seeds",
        default="0,1,2",
        metavar="GRID",
        help="random-road seeds (default 0,1,2; the bumps run once)",
    )
    g.add_argument(
        "--dampings",
        default=",".join(f"{c:g}" for c in control.DEFAULT_DAMPINGS),
        metavar="GRID",
        help="passive C_s sweep [N.s/m], the trade-off curve (START:STOP:STEP, a,b,c or one value)",
    )
    add_record_options(g, control.DEFAULT_DURATION, control.DEFAULT_WARMUP)
    add_comm_step_option(
        g,
        "communication and output step",
        max_sample_interval(),
        "the comfort metrics need >= 500 Hz",
    )
    p.set_defaults(func=_cmd_control)
    return p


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
    )
    res = control.run(
        args.out, grid, workers=args.workers, restart=args.restart, progress=not args.no_progress
    )
    print(res["finding"])
    print(f"wrote {res['csv']}")
    for f in res["figures"]:
        print(f"wrote {f}")
    print(
        f"{res['computed']} runs computed, {res['reused']} reused, {res['failed']} failed "
        f"in {res['wall_s']:.1f} s"
    )
    return 0 if not res["failed"] else 1


def _optimization_into_report(args, out: Path, report: Path) -> None:
    """Run the small optimisation into out/optimize and append its section to report.md."""
    from qcfmu.studies.optimize_report import paper_section  # heavy: matplotlib

    text, _ = paper_section(
        out / "optimize",
        params_from_args(args),
        workers=args.workers,
        progress=not args.no_progress,
        car_fmu=args.car_fmu,
        road_fmu=args.road_fmu,
    )
    write_atomic(report, report.read_text() + "\n" + text)
    print(f"wrote {out / 'optimize' / 'report.md'}")


def _cmd_paper(args) -> int:
    from qcfmu.studies.report import write_report  # heavy: matplotlib

    validation = None if args.validation == "none" else args.validation
    unilateral = args.tire_contact == "unilateral"
    specs = specs_from_args(args, ("speed", "damping"), "linear" if unilateral else None)
    rspec = (
        None
        if args.roughness == "none"
        else roughness_spec_from_args(args, args.roughness, folder="roughness")
    )
    summary = _run(args, specs + ([rspec] if rspec else []), validation)
    out = Path(args.out)
    urows, ok = None, True
    if unilateral:
        _, usummary, urows = _unilateral_rerun(args, ("speed", "damping"), out)
        ok = usummary.ok
    files = _finish(specs, summary, out, urows)
    command = (
        "qcfmu " + " ".join(shlex.quote(a) for a in sys.argv[1:])
        if sys.argv[1:2] == ["paper"]
        else "qcfmu paper"
    )
    report = write_report(out, specs, summary, command, urows)
    if rspec is not None:
        res = roughness.finish(rspec, summary, out)
        _print_rows(rspec.name, summary)
        _roughness_into_report(res, out, report)
        files.append(Path(res["figure"]))
    if getattr(args, "control", "none") != "none":
        _control_into_report(args, out, report)
    if getattr(args, "optimize", "none") != "none":
        _optimization_into_report(args, out, report)
    rows = {s.name: summary.rows(s.name) for s in specs}
    _print_findings(evaluate(rows.get("speed"), rows.get("damping"), specs[1].params))
    if summary.validation is not None:
        print(
            f"validation: {'PASSED' if summary.validation.passed else 'FAILED'} "
            f"({out / 'validation'})"
        )
    for f in files:
        if f.suffix == ".png":
            print(f"wrote {f}")
    print(f"wrote {report}")
    print(
        f"{sum(summary.computed.values())} cases + "
        f"{'validation' if validation else 'no validation'} in {summary.wall_s:.1f} s "
        f"({summary.backend}, {summary.workers} worker(s))"
    )
    return 0 if summary.ok and ok else 1

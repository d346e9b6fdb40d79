"""Command line of the studies: ``qcfmu study speed|damping`` and ``qcfmu paper``.

``study speed`` writes ``speed.csv`` and figs. 6-8, ``study damping`` writes
``damping.csv`` and figs. 9-11 into ``--out``; both print the findings their
data decide.  ``paper`` runs both and the validation and writes ``report.md``.
Grids are ``START:STOP:STEP`` (inclusive), ``a,b,c`` or one value; speeds in
km/h, lengths and heights in m, K_s in N/m, C_s in N.s/m.  Exit status 0 when
every case ran and the validation passed, 1 otherwise, 2 for bad input.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from qcfmu.core.parameters import DEFAULT_STEP, car_spec, parse_assignment, road_spec
from qcfmu.studies import roughness

SPEED_DEFAULTS = {"speeds": "5:40:1", "lengths": "3.7,2,1"}
DAMPING_DEFAULTS = {"dampings": "500:3000:50", "stiffnesses": "2500,10000,20000",
                    "speed_kmh": 10.0, "length": 1.0}


def _common(p: argparse.ArgumentParser, out_default: str) -> None:
    from qcfmu.cosim.system import CAR_FMU, ROAD_FMU

    p.add_argument("--out", default=out_default, metavar="DIR",
                   help=f"output folder, created if its parent exists (default {out_default})")
    r = p.add_argument_group("running")
    r.add_argument("--workers", type=int, default=None, metavar="N",
                   help="worker processes (default: all cores; 1 = in this process)")
    r.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run the cases on the Dask scheduler at ADDRESS (host:port), or "
                        "'local' to start a local Dask cluster of --workers processes")
    r.add_argument("--restart", action="store_true",
                   help="discard the rows of an earlier run in --out instead of resuming")
    r.add_argument("--no-progress", action="store_true", help="no progress bar")
    r.add_argument("--start-method", choices=("forkserver", "spawn"), default=None,
                   help="how worker processes start (default forkserver where available)")
    b = p.add_argument_group("bump and car")
    b.add_argument("--height", type=float, default=road_spec("height").default, metavar="M",
                   help=f"bump height [m] (default 0.1; allowed {road_spec('height').range_text()})")
    b.add_argument("--distance", type=float, default=road_spec("distance").default, metavar="M",
                   help=f"distance of the wheel before the bump at t = 0 [m] (default 1; "
                        f"allowed {road_spec('distance').range_text()})")
    b.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="set a fixed car parameter, e.g. --param M_s=250 (repeatable)")
    b.add_argument("--comm-step", type=float, default=DEFAULT_STEP, metavar="S",
                   help=f"communication and output step [s] (default {DEFAULT_STEP:g}; "
                        f"allowed (0, 0.1])")
    b.add_argument("--tire-contact", choices=("linear", "unilateral"), default="linear",
                   help="linear (the paper's tire, default) or unilateral: also rerun the "
                        "study with the tire that never pulls (the wheel leaves the road) into "
                        "OUT/unilateral, draw it dashed in the figures and write "
                        "OUT/tire_models.md (how much each figure changes)")
    b.add_argument("--car-fmu", default=str(CAR_FMU), metavar="FMU", help="QuarterCar.fmu")
    b.add_argument("--road-fmu", default=str(ROAD_FMU), metavar="FMU", help="RoadProfile.fmu")


def _speed_grid(p):
    g = p.add_argument_group("speed study (figs. 6-8)")
    g.add_argument("--speeds", default=SPEED_DEFAULTS["speeds"], metavar="GRID",
                   help="speeds [km/h] (default 5:40:1; allowed (0, 360])")
    g.add_argument("--lengths", default=SPEED_DEFAULTS["lengths"], metavar="GRID",
                   help=f"bump lengths [m] (default 3.7,2,1; allowed "
                        f"{road_spec('length').range_text()})")


def _damping_grid(p, prefix=""):
    g = p.add_argument_group("damping study (figs. 9-11)")
    g.add_argument("--dampings", default=DAMPING_DEFAULTS["dampings"], metavar="GRID",
                   help=f"suspension damping C_s [N.s/m] (default 500:3000:50; allowed "
                        f"{car_spec('C_s').range_text()})")
    g.add_argument("--stiffnesses", default=DAMPING_DEFAULTS["stiffnesses"], metavar="GRID",
                   help=f"suspension stiffness K_s [N/m] (default 2500,10000,20000; allowed "
                        f"{car_spec('K_s').range_text()})")
    g.add_argument(f"--{prefix}speed-kmh", dest="damping_speed_kmh", type=float,
                   default=DAMPING_DEFAULTS["speed_kmh"], metavar="KMH",
                   help="speed of the damping study [km/h] (default 10)")
    g.add_argument(f"--{prefix}length", dest="damping_length", type=float,
                   default=DAMPING_DEFAULTS["length"], metavar="M",
                   help="bump length of the damping study [m] (default 1, the city bump)")


def register(subparsers) -> None:
    """Add ``study`` (with ``speed``, ``damping``) and ``paper`` to ``subparsers``."""
    fmt = argparse.RawDescriptionHelpFormatter
    study = subparsers.add_parser("study", help="a parameter study of the paper through the "
                                  "FMUs (speed: figs. 6-8, damping: figs. 9-11)",
                                  description=__doc__, formatter_class=fmt)
    kinds = study.add_subparsers(dest="study", metavar="STUDY")
    kinds.required = True
    p = kinds.add_parser("speed", help="figs. 6-8: speed x bump length",
                         description="Ride comfort, road holding and head displacement against "
                         "speed, one curve per bump length (paper figs. 6-8).")
    _speed_grid(p)
    _common(p, "results/study")
    p.set_defaults(func=_cmd_study)
    p = kinds.add_parser("damping", help="figs. 9-11: C_s x K_s",
                         description="Ride comfort, road holding and head displacement against "
                         "suspension damping, one curve per spring stiffness (figs. 9-11).")
    _damping_grid(p)
    _common(p, "results/study")
    p.set_defaults(func=_cmd_study)
    register_roughness(kinds)
    p = subparsers.add_parser("paper", help="both studies, the validation and report.md",
                              description="Reproduce the paper's figs. 6-11 through the FMUs, "
                              "validate the co-simulation against the exact reference, test the "
                              "paper's five findings on the data and write report.md.",
                              formatter_class=fmt)
    _speed_grid(p)
    _damping_grid(p, prefix="damping-")
    p.add_argument("--validation", choices=("full", "quick", "none"), default="full",
                   help="validation cases and step sizes (default full)")
    p.add_argument("--roughness", choices=("quick", "full", "none"), default="quick",
                   help="ISO 8608 random-road study in the report (the study the paper did not "
                        "do): quick = classes A-E at 30, 60, 90 km/h, seeds 0 and 1; full = "
                        "`qcfmu study roughness` defaults (default quick)")
    _common(p, "results/paper")
    p.set_defaults(func=_cmd_paper)


def specs_from_args(args, which, tire_contact: str | None = None) -> list:
    """The StudySpecs of parsed options (``which``: study names); ParameterError on bad input.

    ``tire_contact`` ('linear' | 'unilateral') overrides --param tire_contact.
    """
    from qcfmu.studies.cases import check_speed_kmh, make_spec, parse_grid

    params = dict(parse_assignment(a) for a in args.param)
    if tire_contact is not None:
        params["tire_contact"] = car_spec("tire_contact").check(tire_contact)
    common = dict(height=args.height, distance=args.distance, comm_step=args.comm_step,
                  car_fmu=args.car_fmu, road_fmu=args.road_fmu)
    specs = []
    if "speed" in which:
        specs.append(make_spec(
            "speed", parse_grid(args.lengths, "--lengths", road_spec("length").check),
            parse_grid(args.speeds, "--speeds", check_speed_kmh), params=params, **common))
    if "damping" in which:
        dparams = {k: v for k, v in params.items() if k not in ("K_s", "C_s")} \
            if "speed" in which else params
        specs.append(make_spec(
            "damping", (args.damping_length,), (args.damping_speed_kmh,),
            parse_grid(args.stiffnesses, "--stiffnesses", car_spec("K_s").check),
            parse_grid(args.dampings, "--dampings", car_spec("C_s").check),
            params=dparams, **common))
    for name in ("car_fmu", "road_fmu"):
        if not Path(getattr(args, name)).is_file():
            raise FileNotFoundError(f"--{name.replace('_', '-')} {getattr(args, name)!r}: "
                                    f"file does not exist (run `qcfmu build`)")
    return specs


def _run(args, which, validation, tire_contact: str | None = None, out=None):
    from qcfmu.studies import cases as studies

    specs = specs_from_args(args, which, tire_contact)
    summary = studies.run(specs, out or args.out, workers=args.workers, scheduler=args.scheduler,
                          restart=args.restart, progress=not args.no_progress,
                          validation=validation, start_method=args.start_method)
    return specs, summary


def _finish(specs, summary, out: Path, compare=None) -> list[Path]:
    """CSV and figures of each study; ``compare``: {study: unilateral rows} drawn dashed."""
    from qcfmu.core.parameters import car_parameters, static_tire_deflection
    from qcfmu.studies.figures import study_figures

    files = []
    for s in specs:
        store = summary.stores[s.name]
        rows = store.sorted_rows()
        note = ("metrics averaged from the wheel meeting the bump to 3 s after it leaves it "
                f"(window {min(r['window_start'] for r in rows):.2f}–"
                f"{max(r['window_end'] for r in rows):.2f} s)") if rows else ""
        files += [store.path] + study_figures(
            s.name, rows, out, note, static_tire_deflection(car_parameters(s.params)),
            (compare or {}).get(s.name), s.params)
        n = summary.reused[s.name], summary.computed[s.name], summary.failed[s.name]
        print(f"{s.name}: {len(rows)} rows in {store.path} ({n[0]} reused, {n[1]} computed, "
              f"{n[2]} failed)")
        if store.failures:
            print(f"  failed cases listed in {store.failures_path}")
    return files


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
    uspecs, usummary = _run(args, which, None, "unilateral", uout)
    _finish(uspecs, usummary, uout)
    return uspecs, usummary, {s: usummary.stores[s].sorted_rows() for s in usummary.stores}


def write_tire_models(out: Path, rows: dict, unilateral_rows: dict) -> Path:
    """OUT/tire_models.md: where the linear tire pulls and what the unilateral tire changes."""
    from qcfmu.studies.findings import evaluate
    from qcfmu.studies.report import _liftoff_section

    lines = ["# The two tire models: linear (the paper's) and unilateral (lift-off)", ""]
    lines += _liftoff_section(rows, unilateral_rows)
    lin = {f.number: f for f in evaluate(rows.get("speed"), rows.get("damping"))}
    uni = evaluate(unilateral_rows.get("speed"), unilateral_rows.get("damping"))
    lines += ["## The paper's findings with either tire", "",
              "| # | finding | linear tire | unilateral tire |", "|---|---|---|---|"]
    lines += [f"| {f.number} | {f.claim} | {lin[f.number].verdict} | {f.verdict} |"
              for f in uni if f.number in lin]
    path = out / "tire_models.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def _cmd_study(args) -> int:
    from qcfmu.studies.findings import evaluate

    unilateral = args.tire_contact == "unilateral"
    specs, summary = _run(args, (args.study,), None, "linear" if unilateral else None)
    out = Path(args.out)
    urows, ok = None, True
    if unilateral:
        _, usummary, urows = _unilateral_rerun(args, (args.study,), out)
        ok = usummary.ok
    files = _finish(specs, summary, out, urows)
    rows = summary.stores[args.study].sorted_rows()
    _print_findings(evaluate(rows, None) if args.study == "speed" else
                    evaluate(None, rows, specs[0].params))
    for f in files[1:]:
        print(f"wrote {f}")
    if unilateral:
        print(f"wrote {write_tire_models(out, {args.study: rows}, urows)}")
    print(f"{sum(summary.computed.values())} cases in {summary.wall_s:.1f} s "
          f"({summary.backend}, {summary.workers} worker(s))")
    return 0 if summary.ok and ok else 1


def _roughness_into_report(args, out: Path, report: Path) -> None:
    """Run the ISO 8608 study into out/roughness and append it to report.md."""
    from qcfmu.studies.roughness import run_roughness_study

    kw = {} if args.roughness == "full" else {"speeds_kmh": (30.0, 60.0, 90.0), "seeds": (0, 1)}
    params = dict(parse_assignment(a) for a in args.param)
    res = run_roughness_study(out / "roughness", params=params, comm_step=args.comm_step,
                              car_fmu=args.car_fmu, road_fmu=args.road_fmu,
                              progress=not getattr(args, "no_progress", False), **kw)
    fig = Path(res["figure"]).relative_to(out)
    text = report.read_text()
    text += ("\n## ISO 8608 random roads: the study the paper did not do\n\n"
             f"![ISO 8608 roughness study]({fig.as_posix()})\n\n" + res["markdown"].strip()
             + f"\n\n({res['runs']} co-simulations in {res['runtime_s']:.1f} s; files in "
             "`roughness/`.)\n")
    report.write_text(text)
    print(f"wrote {res['figure']}")


def _cmd_paper(args) -> int:
    from qcfmu.studies.findings import evaluate
    from qcfmu.studies.report import write_report

    validation = None if args.validation == "none" else args.validation
    unilateral = args.tire_contact == "unilateral"
    specs, summary = _run(args, ("speed", "damping"), validation,
                          "linear" if unilateral else None)
    out = Path(args.out)
    urows, ok = None, True
    if unilateral:
        _, usummary, urows = _unilateral_rerun(args, ("speed", "damping"), out)
        ok = usummary.ok
    files = _finish(specs, summary, out, urows)
    command = "qcfmu " + " ".join(shlex.quote(a) for a in sys.argv[1:]) \
        if sys.argv[1:2] == ["paper"] else "qcfmu paper"
    report = write_report(out, specs, summary, command, urows)
    if args.roughness != "none":
        _roughness_into_report(args, out, report)
    rows = {s: summary.stores[s].sorted_rows() for s in summary.stores}
    _print_findings(evaluate(rows.get("speed"), rows.get("damping"), specs[1].params))
    if summary.validation is not None:
        print(f"validation: {'PASSED' if summary.validation.passed else 'FAILED'} "
              f"({out / 'validation'})")
    for f in files:
        if f.suffix == ".png":
            print(f"wrote {f}")
    print(f"wrote {report}")
    print(f"{sum(summary.computed.values())} cases + "
          f"{'validation' if validation else 'no validation'} in {summary.wall_s:.1f} s "
          f"({summary.backend}, {summary.workers} worker(s))")
    return 0 if summary.ok and ok else 1


def register_roughness(kinds):
    """Add ``study roughness`` to the ``study`` subcommands ``kinds``."""
    from qcfmu.cosim.system import CAR_FMU, ROAD_FMU

    p = kinds.add_parser("roughness", help="ISO 8608 random roads: comfort and road holding "
                         "against speed, classes A-E",
                         description=roughness.__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="results/roughness", metavar="DIR",
                   help="output folder, created if its parent exists (default results/roughness)")
    p.add_argument("--speeds", default="20:100:10", metavar="GRID",
                   help="speeds [km/h] (START:STOP:STEP, a,b,c or one value; default 20:100:10)")
    p.add_argument("--classes", default="A-E", metavar="CLASSES",
                   help="ISO 8608 classes, e.g. A-E, ABC or A,C,E (default A-E)")
    p.add_argument("--seeds", default="0,1,2", metavar="GRID",
                   help="random-phase seeds (default 0,1,2)")
    p.add_argument("--duration", type=float, default=roughness.DEFAULT_DURATION, metavar="S",
                   help=f"seconds of road at each speed (default {roughness.DEFAULT_DURATION:g})")
    p.add_argument("--warmup", type=float, default=roughness.DEFAULT_WARMUP, metavar="S",
                   help=f"start-up transient left out of the metrics [s] (default "
                        f"{roughness.DEFAULT_WARMUP:g})")
    p.add_argument("--waves", type=int, default=None, metavar="N",
                   help="cosine waves of the road (default 1000)")
    p.add_argument("--n-max", type=float, default=None, metavar="1/M",
                   help="highest spatial frequency [cycles/m] (default 2.83)")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="set a car parameter, e.g. --param C_s=1200 (repeatable)")
    p.add_argument("--comm-step", type=float, default=DEFAULT_STEP, metavar="S",
                   help=f"communication and output step [s] (default {DEFAULT_STEP:g})")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--car-fmu", default=str(CAR_FMU), metavar="FMU", help="QuarterCar.fmu")
    p.add_argument("--road-fmu", default=str(ROAD_FMU), metavar="FMU", help="RoadProfile.fmu")
    p.set_defaults(func=_cmd_roughness)
    return p


def _cmd_roughness(args) -> int:
    extra = {k: v for k, v in (("waves", args.waves), ("n_max", args.n_max)) if v is not None}
    res = roughness.run_roughness_study(
        args.out, speeds_kmh=roughness._grid(args.speeds, "--speeds"), classes=roughness._classes(args.classes),
        seeds=roughness._grid(args.seeds, "--seeds", int), duration=args.duration, warmup=args.warmup,
        params=dict(parse_assignment(a) for a in args.param), comm_step=args.comm_step,
        progress=not args.no_progress, car_fmu=args.car_fmu, road_fmu=args.road_fmu,
        road_options=extra)
    print(res["markdown"])
    for k in ("csv", "summary_csv", "figure", "markdown_file"):
        print(f"wrote {res[k]}")
    return 0

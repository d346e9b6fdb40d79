"""``qcfmu optimize``: a Pareto front of suspension, seat or controller settings through the FMUs.

NSGA-II (pymoo) over the design variables (default K_s, C_s, K_c, C_c; with
--controller LAW the law's gains), every design co-simulated with the unilateral
tire on the load cases (default: the city bump, 0.1 m x 1 m, at 10 km/h and 10 s
of an ISO 8608 class C road at 60 km/h, averaged), under the default constraints
(body mode f_body >= 1 Hz, static suspension deflection <= 0.25 m).  Writes
evaluations.csv, pareto.csv, pareto.png, parallel.png, knee.png and report.md
into --out; rerunning the same command continues an interrupted run.  See
docs/optimize.md.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from qcfmu.cli.options import (
    UsageError,
    add_choice_option,
    add_comm_step_option,
    add_controller_option,
    add_fmu_options,
    add_out_option,
    add_param_option,
    add_road_options,
    add_running_options,
    car_params_from_args,
    comm_step_from_args,
    command_line,
    controller_from_args,
    fmus_from_args,
    road_from_args,
    road_options_from_args,
    running_from_args,
)
from qcfmu.core.parameters import LAW_GAINS, LAWS
from qcfmu.studies import optimize as opt
from qcfmu.studies.optimize import LoadCase

#: --seed is the algorithm's: the road's seed is --road-seed.
_RENAME = {"seed": "--road-seed"}
#: The laws with gains to design.
_CONTROLLED = tuple(law for law in LAWS if LAW_GAINS[law])


def register(subparsers) -> None:
    """Add ``optimize`` to the subcommands."""
    bounds = "; ".join(v.text() for v in opt.default_variables())
    gains = "; ".join(
        f"{law}: " + ", ".join(v.text() for v in opt.default_variables(law)) for law in _CONTROLLED
    )
    constraints = ", ".join(
        f"{c.label} {opt.UNITS[c.name]} ({opt.DESIGN_FIGURES[c.name]})"
        for c in opt.default_constraints()
    )

    p = subparsers.add_parser(
        "optimize",
        help="Pareto front of suspension, seat or controller settings (NSGA-II) through the FMUs",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_out_option(p, "results/optimize")
    d = p.add_argument_group("design")
    d.add_argument(
        "--var",
        action="append",
        metavar="NAME=LO:HI",
        help="a design variable, any car or controller parameter, with its bounds in the "
        "units of the parameter table; NAME=LO:HI:log searches its logarithm (repeatable; "
        f"given, these are all the variables; default {bounds})",
    )
    add_param_option(p, d, "a fixed car or controller parameter")
    add_controller_option(
        d,
        "close the loop with SuspensionController.fmu and design the law's gains "
        f"(default variables then: {gains}); semi-active laws set C_s = 0 unless "
        "--param C_s=... or --var C_s=...",
        choices=_CONTROLLED,
        fmu=True,
    )
    d.add_argument(
        "--objectives",
        default=",".join(opt.DEFAULT_OBJECTIVES),
        metavar="LIST",
        help="objectives to minimise, comma-separated (default "
        f"{','.join(opt.DEFAULT_OBJECTIVES)}; allowed: {', '.join(opt.OBJECTIVES)})",
    )
    d.add_argument(
        "--constraint",
        action="append",
        default=[],
        metavar="NAME<=VALUE",
        help="a bound on a metric (on every load case) or on f_body [Hz] / "
        "static_deflection [m], NAME<=VALUE or NAME>=VALUE, e.g. "
        "max_abs_suspension_travel<=0.1, contact_lost_s<=0 (repeatable); one on a "
        "default's figure in the same direction replaces it, e.g. f_body>=0.8 "
        f"(defaults: {constraints})",
    )
    d.add_argument(
        "--drop-constraint",
        action="append",
        default=[],
        metavar="NAME",
        help="leave out the default constraint on NAME (f_body, static_deflection, or "
        "all; repeatable)",
    )
    for gone in ("--no-liftoff", "--allow-liftoff"):
        d.add_argument(
            gone, dest="liftoff_option", action="store_const", const=gone, help=argparse.SUPPRESS
        )
    c = p.add_argument_group(
        "load cases (default: city bump 0.1 m x 1 m at 10 km/h and 10 s of ISO 8608 class C "
        "at 60 km/h, seed 0; the unilateral tire unless --param tire_contact=linear)"
    )
    c.add_argument(
        "--cases",
        metavar="FILE.json",
        help="load cases from a JSON file (bumps, ISO 8608 roads with seeds; see docs/optimize.md)",
    )
    c.add_argument(
        "--aggregate",
        choices=opt.AGGREGATES,
        help="objective over the load cases: mean (default) or worst",
    )
    add_road_options(c, defaults=False, rename=_RENAME)
    g = p.add_argument_group("algorithm")
    for flag, default, what in (
        ("--pop", opt.DEFAULT_POP, f"population size (default {opt.DEFAULT_POP})"),
        (
            "--generations",
            opt.DEFAULT_GENERATIONS,
            f"generations (default {opt.DEFAULT_GENERATIONS}; a larger value continues a "
            "finished run)",
        ),
        ("--seed", 1, "random seed of the algorithm (default 1; same seed, same run)"),
    ):
        g.add_argument(flag, type=int, default=default, metavar="N", help=what)
    add_choice_option(
        g,
        "--engine",
        opt.ENGINES,
        "evaluate by co-simulating the FMUs (fmpy, default) or by the exact "
        "reference (the front is then re-evaluated through the FMUs)",
    )
    add_running_options(p)
    f = p.add_argument_group("FMUs")
    add_comm_step_option(f, "communication and output step")
    add_fmu_options(f)
    p.set_defaults(func=_cmd_optimize)


def _road_case(args):
    """The one load case of the road options, or None when none is given."""
    if not road_options_from_args(args, rename=_RENAME):
        return None
    road = road_from_args(args, rename=_RENAME)
    return LoadCase(f"{road.profile}_{road.speed_kmh:g}kmh", road)


def setup_from_args(args):
    """The checked :class:`~qcfmu.studies.optimize.Setup` of parsed options."""
    if args.liftoff_option:
        raise UsageError(f"{args.liftoff_option} is gone: {opt.LIFTOFF_GONE}")
    law = args.controller
    variables = (
        [opt.parse_variable(v) for v in args.var] if args.var else opt.default_variables(law)
    )
    one = _road_case(args)
    aggregate = args.aggregate
    if args.cases and one is not None:
        raise UsageError(
            "--cases and the road options (--road, --speed-kmh, ...) exclude each "
            "other: put every load case in the cases file"
        )
    if args.cases:
        cases, file_agg = opt.read_cases_file(args.cases)
        aggregate = aggregate or file_agg
    else:
        cases = [one] if one is not None else opt.default_cases()
    return opt.Setup(
        variables,
        **fmus_from_args(args),
        objectives=args.objectives,
        constraints=opt.constraints_with_defaults(args.constraint, args.drop_constraint),
        cases=cases,
        aggregate=aggregate or "mean",
        engine=args.engine,
        pop_size=args.pop,
        generations=args.generations,
        seed=args.seed,
        params=car_params_from_args(args),
        controller=law,
        controller_params=controller_from_args(args),
        comm_step=comm_step_from_args(args),
        controller_fmu=args.controller_fmu,
    )


def _cmd_optimize(args) -> int:
    from qcfmu.studies.optimize_report import write_figures, write_report  # heavy: matplotlib

    setup = setup_from_args(args)
    res = opt.optimize(setup, args.out, **running_from_args(args))
    files = [*res.files, *write_figures(res), write_report(res, command_line("optimize"))]
    n = len(res.rows)
    print(
        f"{n} designs + {len(res.references)} reference designs "
        f"({res.computed_evaluations} computed, {res.reused_evaluations} reused"
        + (f", {res.resumed_generations} generation(s) resumed" if res.resumed_generations else "")
        + f") in {res.wall_s:.1f} s ({res.backend}, {res.workers} worker(s))"
    )
    if res.infeasible:
        print(
            f"no design met the constraints ({', '.join(setup.constraint_labels)}); see "
            f"{Path(args.out) / 'report.md'}"
        )
    else:
        k = res.knee
        print(
            f"Pareto front: {len(res.front)} designs; knee point "
            + ", ".join(f"{n} = {k[n]:.5g}" for n in setup.names)
            + " ("
            + ", ".join(f"{o} = {k[o]:.4g}" for o in setup.objectives)
            + f"; body mode {k['f_body']:.3g} Hz, static deflection "
            f"{k['static_deflection']:.3g} m)"
        )
        left = res.unchecked
        print(
            f"front re-evaluated by the {res.check_engine_text()}: "
            f"{len(res.check) - len(left)} of {len(res.check)} designs, largest relative gap "
            f"{res.max_gap:.2e}" + (f"; not checked: {left[0]}" if left else "")
        )
    for f in files:
        print(f"wrote {f}")
    return 1 if res.infeasible else 0

"""Multi-objective design of the suspension and seat: NSGA-II through the FMUs.

A *design* sets some parameters (the design variables, each between two
bounds in the units of :mod:`qcfmu.core.parameters`; default ``K_s``, ``C_s``,
``K_c``, ``C_c`` with :data:`DEFAULT_BOUNDS`; with a control law, its gains,
:data:`qcfmu.core.parameters.LAW_GAINS`, with :data:`GAIN_BOUNDS`), the others
keep their values.  The car runs with the unilateral tire (``tire_contact =
unilateral``, unless ``--param tire_contact=linear``): the wheel may leave the
road, and when it does that is physics, not a failed design.

Each design is evaluated on the *load cases* (by default the paper's city
bump, height 0.1 m and length 1 m, at 10 km/h, and 10 s of an ISO 8608 class C
road at 60 km/h, seed 0): every case is a co-simulation of the FMUs
(``engine="fmpy"``: road and car, and the controller FMU with a control law;
1 ms communication step) or its exact reference solution
(``engine="reference"``, :func:`exact_case`), and its metrics are those of
the studies (:func:`qcfmu.metrics.ride_metrics`, every metric of
:data:`qcfmu.metrics.METRICS`), over the case's window: on a bump from the
wheel meeting it to the end of the run, 3 s after it leaves it; on a random
road from 2 s after the wheel meets the section (the start-up transient left
out, as the roughness study does) to the end of the section, where the run
stops.

*Objectives* (all minimised): any of :data:`OBJECTIVES`, default ``aw_h``
(ride comfort: the ISO 2631-1 Wk-weighted RMS head acceleration),
``rms_wheel_load_variation`` (road holding: the RMS dynamic tire force over
the static wheel load, which counts a wheel in the air as its whole load
lost) and ``max_abs_suspension_travel`` (working space), each aggregated over
the load cases by the stated rule: the ``mean`` (default) or the ``worst``
(largest) value.

*Constraints* (pymoo's ``g <= 0``; a metric's must hold on every load case):
``NAME<=VALUE`` or ``NAME>=VALUE`` on a metric or on the design's engineering
figures, ``f_body`` [Hz] (:func:`qcfmu.reference.body_frequency`: the undamped
car's body mode) and ``static_deflection`` [m]
(:func:`qcfmu.reference.static_deflection`).  By default
:data:`DEFAULT_CONSTRAINTS`: a body mode of at least 1 Hz and at most 0.25 m
of static suspension deflection, what a passenger car has
(:func:`constraints_with_defaults` changes or drops them).

The NSGA-II of ``pymoo`` runs ask-and-tell: each generation's designs are a
batch of cases on the studies' runner (:mod:`qcfmu.studies.runner`: one pool
of workers for every generation, in-process, process pool or Dask).  Every
evaluation is a row of the row store ``evaluations.csv`` (keyed by its source
and its variables), appended as it finishes, and the algorithm (with its
random generator) is checkpointed after each generation, so the same command
continues an interrupted run: finished generations come from the checkpoint,
finished evaluations of the interrupted one from the CSV; the result equals
an uninterrupted run's with the same ``seed``.  A variable declared ``log``
is searched as the logarithm of its value (the LQR weights span decades).
The front (``pareto.csv``) is the set of feasible, non-dominated designs among
all evaluations; the knee point is the front design nearest the ideal point
once each objective is scaled to [0, 1] over the front.  The front is
re-evaluated by the other engine (the reference for a co-simulated run, the
FMUs for a reference run) and the largest relative gap of its objectives is
reported.

The CLI is ``qcfmu optimize`` (:mod:`qcfmu.cli.optimize`); figures and
``report.md`` are written by :mod:`qcfmu.studies.optimize_report`.
"""

from __future__ import annotations

import dataclasses
import json
import math
import pickle
import sys
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from qcfmu import metrics
from qcfmu.comfort import check_sample_interval
from qcfmu.core import iso8608
from qcfmu.core.parameters import (
    ACTS_WITH,
    CONTROLLER_PARAMETER_NAMES,
    DEFAULT_STEP,
    LAW_GAINS,
    LAWS,
    LINEAR,
    SEMI_ACTIVE_LAWS,
    UNILATERAL,
    ParameterError,
    ParameterSpec,
    car_parameters,
    car_spec,
    check_comm_step,
    controller_parameters,
    controller_spec,
    law_code,
    unknown_name_message,
)
from qcfmu.core.road import RoadSpec
from qcfmu.cosim.system import CAR_FMU, CONTROLLER_FMU, ROAD_FMU
from qcfmu.metrics import METRIC_UNITS, METRICS, check_metric
from qcfmu.results import Result, write_atomic
from qcfmu.studies.executor import WorkerDied
from qcfmu.studies.roughness import DEFAULT_WARMUP, random_road
from qcfmu.studies.runner import Engine, file_digest, fmus_of
from qcfmu.studies.store import write_rows

#: Default design variables and their bounds (units of the parameter table).
DEFAULT_BOUNDS: dict[str, tuple[float, float]] = {
    "K_s": (10000.0, 60000.0),  # N/m: body mode 0.87-1.77 Hz, static deflection 0.30-0.05 m
    "C_s": (500.0, 6000.0),  # N.s/m: damping ratio ~0.1-1 of the body mode
    "K_c": (10000.0, 60000.0),  # N/m: seat cushion, the occupant sags 64-11 mm on it
    "C_c": (50.0, 3000.0),  # N.s/m: seat cushion; published seat optima lie near 50
}
#: Default bounds of each control law's gains (``--controller LAW``): (lo, hi, log).
GAIN_BOUNDS: dict[str, tuple[float, float, bool]] = {
    "c_sky": (0.0, 8000.0, False),  # N.s/m
    "c_gnd": (0.0, 6000.0, False),  # N.s/m
    "alpha": (0.0, 1.0, False),
    "c_min": (0.0, 1000.0, False),  # N.s/m: below every c_max of its bounds
    "c_max": (1000.0, 8000.0, False),  # N.s/m
    "w_body": (1.0e3, 1.0e7, True),  # kg2: the defaults / 100 to x 100
    "w_occupant": (1.2e5, 1.2e9, True),  # kg2
    "w_road": (1.0e9, 1.0e13, True),  # N2/m2
    "w_travel": (1.5e8, 1.5e12, True),  # N2/m2
}
DEFAULT_OBJECTIVES = ("aw_h", "rms_wheel_load_variation", "max_abs_suspension_travel")
#: A passenger car's body mode and static deflection (docs/optimize.md).
DEFAULT_CONSTRAINTS = ("f_body>=1", "static_deflection<=0.25")
#: Per-case figures: every metric of a run.
CASE_METRICS = tuple(METRICS)
UNITS = dict(METRIC_UNITS, f_body="Hz", static_deflection="m")
#: Figures of a design that need no simulation, with their meaning.
DESIGN_FIGURES = {
    "f_body": "body natural frequency of the undamped car",
    "static_deflection": "static suspension deflection",
}
#: Per-case metrics evaluations.csv keeps besides the objectives and the constrained ones.
KEPT_METRICS = (
    "aw_h",
    "rms_wheel_load_variation",
    "min_tire_force",
    "contact_lost_s",
    "max_abs_suspension_travel",
)
#: Metrics that can be minimised (a ``min_`` figure is a constraint: larger is better).
OBJECTIVES = tuple(m for m in CASE_METRICS if not m.startswith("min_"))
AGGREGATES = ("mean", "worst")
ENGINES = ("fmpy", "reference")
DEFAULT_POP = 24
DEFAULT_GENERATIONS = 12
#: The paper's recommended suspension (its conclusion: the softest spring with C_s = 1500).
PAPER_DESIGN = {"K_s": 2500.0, "C_s": 1500.0}
PAPER_LABEL = "paper: K_s = 2500 N/m, C_s = 1500 N·s/m"
#: Relative gap between the engines above which a front point is reported as not matching.
MATCH_TOL = 1e-6


# ------------------------------------------------------------------ inputs


def repeated(names: Iterable[str]) -> str | None:
    """The first (in sorted order) of ``names`` that stands more than once, None if none does."""
    names = list(names)
    return min((n for n in names if names.count(n) > 1), default=None)


def parameter_spec(name: str, option: str = "--var") -> ParameterSpec:
    """The spec of a car or controller parameter; ParameterError with a did-you-mean."""
    if name in CONTROLLER_PARAMETER_NAMES:
        return controller_spec(name)
    try:
        return car_spec(name)
    except ParameterError:
        names = (*car_parameters(), *CONTROLLER_PARAMETER_NAMES)
        raise ParameterError(
            f"{option}: " + unknown_name_message("car parameter", name, names)
        ) from None


@dataclass(frozen=True)
class Variable:
    """One design variable: a parameter between ``lo`` and ``hi`` (its units).

    ``log``: the GA searches log10 of the value (bounds > 0), for a parameter whose
    sensible values span decades.
    """

    name: str
    lo: float
    hi: float
    log: bool = False

    @property
    def unit(self) -> str:
        return parameter_spec(self.name).unit

    @property
    def of_controller(self) -> bool:
        return self.name in CONTROLLER_PARAMETER_NAMES

    @property
    def search_bounds(self) -> tuple[float, float]:
        """The bounds the GA searches (log10 of them for a ``log`` variable)."""
        return (math.log10(self.lo), math.log10(self.hi)) if self.log else (self.lo, self.hi)

    def value(self, searched: float) -> float:
        """The parameter value of a point the GA searched."""
        return float(10.0**searched) if self.log else float(searched)

    def text(self) -> str:
        """'K_s in [10000, 60000] N/m' (', log scale' for a log variable)."""
        unit = f" {self.unit}" if self.unit and self.unit != "1" else ""
        return f"{self.name} in [{self.lo:g}, {self.hi:g}]{unit}" + (
            ", log scale" if self.log else ""
        )


def parse_variable(text: str) -> Variable:
    """'NAME=LO:HI' or 'NAME=LO:HI:log' (e.g. 'K_s=10000:60000', 'w_road=1e9:1e13:log')
    as a checked Variable; ParameterError otherwise."""
    name, sep, rng = str(text).partition("=")
    name = name.strip()
    parts = rng.split(":")
    if not sep or len(parts) not in (2, 3) or (len(parts) == 3 and parts[2].strip() != "log"):
        raise ParameterError(
            f"--var {text!r} must have the form NAME=LO:HI or NAME=LO:HI:log, e.g. "
            f"K_s=10000:60000 or w_road=1e9:1e13:log"
        )
    spec = parameter_spec(name)
    if spec.integer:
        raise ParameterError(
            f"--var {name}: {name} is a choice ({spec.range_text()}), not a design variable; "
            f"set it with --param {name}=VALUE"
        )
    try:
        lo, hi = spec.check(parts[0].strip()), spec.check(parts[1].strip())
    except ParameterError as exc:
        raise ParameterError(f"--var {text!r}: {exc}") from None
    if not lo < hi:
        raise ParameterError(
            f"--var {text!r}: the bound range is empty; need LO < HI (allowed {spec.range_text()})"
        )
    log = len(parts) == 3
    if log and not lo > 0:
        raise ParameterError(f"--var {text!r}: a log-scale variable needs LO > 0")
    return Variable(name, lo, hi, log)


def default_variables(controller: str | None = None) -> list[Variable]:
    """:data:`DEFAULT_BOUNDS`, or with a control law its gains with :data:`GAIN_BOUNDS`."""
    if controller is None:
        return [Variable(k, lo, hi) for k, (lo, hi) in DEFAULT_BOUNDS.items()]
    return [Variable(g, *GAIN_BOUNDS[g]) for g in LAW_GAINS[controller]]


def parse_objectives(text: str | Sequence[str]) -> tuple[str, ...]:
    """'a,b,c' (or a sequence) of OBJECTIVES; at least one, no repeats."""
    names = [s.strip() for s in (text.split(",") if isinstance(text, str) else text) if s.strip()]
    if not names:
        raise ParameterError(
            "--objectives: give at least one objective, e.g. " + ",".join(DEFAULT_OBJECTIVES)
        )
    for n in names:
        if n not in OBJECTIVES:
            extra = " (it is a constraint: larger is better)" if n.startswith("min_") else ""
            try:
                check_metric(n, OBJECTIVES, "objective")
            except ParameterError as exc:
                raise ParameterError(f"--objectives: {exc}{extra}") from None
    if len(set(names)) != len(names):
        raise ParameterError(f"--objectives {','.join(names)}: an objective is repeated")
    return tuple(names)


@dataclass(frozen=True)
class Constraint:
    """``name <= bound`` (``upper``) or ``name >= bound``; holds on every load case."""

    name: str
    upper: bool
    bound: float

    @property
    def label(self) -> str:
        return f"{self.name}{'<=' if self.upper else '>='}{self.bound:g}"

    def values(self, row: Mapping, cases: Sequence[LoadCase]) -> list[float]:
        """Its figure in an evaluations.csv row: the design's, or the metric on each case."""
        if self.name in DESIGN_FIGURES:
            return [row[self.name]]
        return [row[f"{self.name}[{k.name}]"] for k in cases]

    def g(self, value: float) -> float:
        """pymoo's constraint value (<= 0 when met), scaled by |bound|."""
        scale = abs(self.bound) if self.bound != 0 else 1.0
        return (value - self.bound) / scale if self.upper else (self.bound - value) / scale


def parse_constraint(text: str) -> Constraint:
    """'NAME<=VALUE' or 'NAME>=VALUE' on CASE_METRICS or DESIGN_FIGURES."""
    s = str(text).replace(" ", "")
    for op in ("<=", ">="):
        if op in s:
            name, _, value = s.partition(op)
            break
    else:
        raise ParameterError(
            f"--constraint {text!r} must have the form NAME<=VALUE or "
            f"NAME>=VALUE, e.g. max_abs_suspension_travel<=0.1"
        )
    try:
        check_metric(name, (*CASE_METRICS, *DESIGN_FIGURES))
    except ParameterError as exc:
        raise ParameterError(f"--constraint: {exc}") from None
    try:
        bound = float(value)
    except ValueError:
        bound = math.nan
    if not math.isfinite(bound):
        raise ParameterError(f"--constraint {text!r}: {value!r} is not a finite number")
    return Constraint(name, op == "<=", bound)


def default_constraints() -> list[Constraint]:
    return [parse_constraint(c) for c in DEFAULT_CONSTRAINTS]


def constraints_with_defaults(
    given: Sequence[str | Constraint] = (), drop: Sequence[str] = ()
) -> list[Constraint]:
    """The default constraints and the ``given`` ones.

    A given constraint on a default's figure in the same direction replaces it
    (``f_body>=0.8``); ``drop`` names defaults' figures to leave out (``f_body``;
    ``all``: every default).
    """
    defaults = default_constraints()
    names = [c.name for c in defaults]
    for d in drop:
        if d != "all" and d not in names:
            raise ParameterError(
                f"--drop-constraint {d!r}: not a default constraint; allowed: "
                f"{', '.join(names)} or all"
            )
    mine = [c if isinstance(c, Constraint) else parse_constraint(c) for c in given]
    kept = [
        c
        for c in defaults
        if c.name not in drop
        and "all" not in drop
        and not any((m.name, m.upper) == (c.name, c.upper) for m in mine)
    ]
    out = kept + mine
    if twice := repeated(c.label for c in out):
        raise ParameterError(f"--constraint {twice} is given twice")
    return out


@dataclass(frozen=True)
class LoadCase:
    """A road the design is evaluated on.

    ``warmup`` [s]: on a random road (``iso8608``) the start of the section left
    out of the metrics (default 2 s, the start-up transient); a random road's run
    stops where the section ends.
    """

    name: str
    road: RoadSpec
    warmup: float | None = None

    def __post_init__(self):
        if not self.random:
            if self.warmup not in (None, 0.0):
                raise ParameterError(
                    f"load case {self.name}: warmup applies to the iso8608 road only"
                )
            object.__setattr__(self, "warmup", 0.0)
            return
        w = DEFAULT_WARMUP if self.warmup is None else self.warmup
        section = self.road.t_leave - self.road.t_enter
        if not (isinstance(w, (int, float)) and math.isfinite(w) and 0 <= w < section):
            raise ParameterError(
                f"load case {self.name}: warmup = {w!r} s is outside its allowed range "
                f"[0, {section:.4g}) s (the ISO 8608 section of length {self.road.length:g} m "
                f"lasts {section:.4g} s at {self.road.speed_kmh:g} km/h; a longer length "
                f"gives more)"
            )
        object.__setattr__(self, "warmup", float(w))

    @property
    def random(self) -> bool:
        return self.road.profile == "iso8608"

    @property
    def stop_time(self) -> float:
        """End of the run [s]: the section's end (random road) or 3 s after the profile."""
        return self.road.t_leave if self.random else self.road.default_stop_time

    @property
    def window(self) -> tuple[float | None, float | None]:
        """(t_from, t_to) of the metrics [s]; None: the studies' default end."""
        if self.random:
            return self.road.t_enter + self.warmup, self.road.t_leave
        return None, None

    def describe(self) -> str:
        r = self.road
        if self.random:
            cls = iso8608.CLASSES[r.roughness - 1]
            return (
                f"ISO 8608 class {cls} road, {r.length:g} m ({r.length / r.speed:.3g} s), "
                f"seed {r.seed}, {r.speed_kmh:g} km/h; metrics after a {self.warmup:g} s "
                f"warm-up"
            )
        return f"{r.profile}, height {r.height:g} m, length {r.length:g} m, {r.speed_kmh:g} km/h"


def bump_case(speed_kmh: float, height: float = 0.1, length: float = 1.0) -> LoadCase:
    road = RoadSpec.from_kmh(speed_kmh, profile="bump", height=height, length=length)
    return LoadCase(f"bump_{speed_kmh:g}kmh", road)


def random_case(
    speed_kmh: float = 60.0, roughness: str = "C", duration: float = 10.0, seed: int = 0
) -> LoadCase:
    """``duration`` [s] of an ISO 8608 road of class ``roughness`` at ``speed_kmh`` [km/h]
    (default: the default random-road case, class C at 60 km/h for 10 s, seed 0)."""
    road = random_road(speed_kmh, roughness, seed, duration)
    return LoadCase(f"iso8608_{roughness}_{speed_kmh:g}kmh", road)


def default_cases() -> list[LoadCase]:
    """The paper's city bump (0.1 m x 1 m) at 10 km/h and ISO 8608 class C at 60 km/h."""
    return [bump_case(10.0), random_case()]


#: The keys of a --cases file's case that are RoadSpec fields, and all its keys.
_ROAD_KEYS = (
    "height",
    "length",
    "distance",
    "ramp",
    "roughness",
    "waves",
    "n_min",
    "n_max",
    "profile_file",
    "interpolation",
)
_CASE_KEYS = ("name", "road", "speed_kmh", "seed", "seeds", "warmup", *_ROAD_KEYS)
#: What became of the no-liftoff constraint (said where one asks for it).
LIFTOFF_GONE = (
    "lift-off is physics now (the unilateral tire: a wheel in the air has lost its whole "
    "load, which the road-holding objective counts); to forbid it, "
    "--constraint contact_lost_s<=0"
)


def read_cases_file(path: str | Path) -> tuple[list[LoadCase], str | None]:
    """Load cases from a JSON file; returns (cases, aggregate rule or None).

    ``{"aggregate": "mean"|"worst", "cases": [{"road": "bump", "height": 0.1,
    "length": 1, "speed_kmh": 10}, {"road": "iso8608", "roughness": "C",
    "length": 200, "speed_kmh": 60, "seeds": [0, 1]}, ...]}``; per case
    also ``name``, ``distance``, ``ramp``, ``waves``, ``n_min``, ``n_max``,
    (random roads) ``warmup`` [s] and (``"road": "profile"``, docs/roads.md)
    ``profile_file`` (a path relative to the JSON file's folder, or absolute) and
    ``interpolation``.  ``seeds`` makes one case per seed.
    """

    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"--cases {str(p)!r}: file does not exist")
    try:
        data = json.loads(p.read_text())
    except json.JSONDecodeError as exc:
        raise ParameterError(f"--cases {str(p)!r}: not valid JSON ({exc})") from None
    if isinstance(data, list):
        data = {"cases": data}
    if not isinstance(data, dict) or not isinstance(data.get("cases"), list) or not data["cases"]:
        raise ParameterError(f'--cases {str(p)!r}: needs a non-empty list "cases"')
    agg = data.get("aggregate")
    if agg is not None and agg not in AGGREGATES:
        raise ParameterError(
            f"--cases {str(p)!r}: aggregate {agg!r} is not allowed: {' or '.join(AGGREGATES)}"
        )
    out: list[LoadCase] = []
    for i, c in enumerate(data["cases"], 1):
        where = f"--cases {p.name} case {i}"
        if not isinstance(c, dict):
            raise ParameterError(f"{where}: must be an object")
        if "liftoff" in c:
            raise ParameterError(f'{where}: the key "liftoff" is gone: {LIFTOFF_GONE}')
        bad = [k for k in c if k not in _CASE_KEYS]
        if bad:
            raise ParameterError(f"{where}: " + unknown_name_message("key", bad[0], _CASE_KEYS))
        if "speed_kmh" not in c:
            raise ParameterError(f"{where}: needs speed_kmh")
        kw = {k: c[k] for k in _ROAD_KEYS if k in c}
        if isinstance(kw.get("profile_file"), str):
            kw["profile_file"] = str(p.parent / kw["profile_file"])  # an absolute path stays
        seeds = c.get("seeds", [c.get("seed", 0)])
        for seed in seeds:
            try:
                road = RoadSpec.from_kmh(
                    c["speed_kmh"], profile=c.get("road", "bump"), seed=seed, **kw
                )
                name = c.get("name") or (f"{road.profile}_{road.speed_kmh:g}kmh")
                if len(seeds) > 1 or "seed" in c:
                    name += f"_seed{seed}"
                out.append(LoadCase(name, road, c.get("warmup")))
            except (ParameterError, TypeError) as exc:
                raise ParameterError(f"{where}: {exc}") from None
    if twice := repeated(c.name for c in out):
        raise ParameterError(
            f'--cases {p.name}: case name {twice!r} is used twice; give each case its own "name"'
        )
    return out, agg


# ------------------------------------------------------------ evaluation


@dataclass(frozen=True, eq=False)
class DesignCase:
    """One design evaluated on every load case: a case of the runner, its row in the store.

    ``x``: the variables' values (Setup.variables order).  ``source``: 'ga',
    'reference-design', or (a side task, not stored: ``study`` None) the other
    engine's check of a front design.
    """

    setup: Setup
    x: tuple  # design variable values, in Setup.variables order
    index: int  # its eval number
    generation: int
    source: str = "ga"
    engine: str = ""  # default: the setup's
    study: str | None = "evaluations"

    @property
    def key_columns(self) -> tuple:
        return ("source", *self.setup.names)

    @property
    def key(self) -> tuple:
        return (self.source, *self.x)

    @property
    def cost(self) -> float:
        return sum(c.stop_time for c in self.setup.cases) / self.setup.comm_step

    def describe(self) -> str:
        return ", ".join(f"{n}={v:g}" for n, v in zip(self.setup.names, self.x))

    def evaluate(self) -> dict:
        """The design's row (a failed design's too: NaN objectives, ``error`` says why)."""
        return self.setup.row(
            self.index, self.generation, self.source, self.x, evaluate_design(self)
        )


def run_case(setup: Setup, case: LoadCase, x, engine: str | None = None) -> Result:
    """The time histories of design ``x`` on one load case: the co-simulation of the
    FMUs (``engine="fmpy"``) or the exact reference (:func:`exact_case`), output every
    ``setup.output_every`` communication steps."""
    car, ctl = setup.design(x), setup.control(x)
    if (engine or setup.engine) == "reference":
        return exact_case(case, car, ctl, setup.comm_step, setup.output_every)
    from qcfmu.cosim import master as cosim  # heavy: fmpy

    return cosim.simulate(
        case.road,
        car,
        case.stop_time,
        setup.comm_step,
        controller=ctl,
        output_every=setup.output_every,
        fmus=setup.fmus,
    )


def exact_case(
    case: LoadCase,
    car: Mapping[str, float],
    ctl: Mapping[str, float] | None,
    comm_step: float,
    output_every: int = 1,
) -> Result:
    """The exact answer of a load case (on the grid of every ``output_every``-th step).

    The open loop: :func:`qcfmu.reference.solve`; with a controller, the sampled-data
    loop on the true road, :func:`qcfmu.closed_loop.sampled`.  While the wheel stays on
    the road the unilateral tire is the linear one, so the linear tire's exact answer
    is taken first; if its tire force falls below what the samples can vouch for
    (K_t max|a_y - a_u| h^2 / 8, the deepest dip between two samples h apart) the wheel
    leaves the road, which the reference follows only on an open-loop bump (or other
    deterministic profile): elsewhere (a random road, a controller) the case has no
    exact answer, a ValueError.
    """
    from qcfmu import closed_loop, reference  # heavy: scipy

    h = comm_step * output_every
    times = reference.output_times(case.stop_time, h)
    linear = dict(car, tire_contact=LINEAR)
    if ctl is None:
        res = reference.solve(case.road, times, linear)
    else:
        res = closed_loop.sampled(case.road, case.stop_time, comm_step, linear, ctl, "exact")
        if output_every > 1:
            res = Result(
                res.time[::output_every],
                {k: v[::output_every] for k, v in res.signals.items()},
                res.meta,
            )
    if car["tire_contact"] == UNILATERAL:
        dip = car["K_t"] * float(np.max(np.abs(res["a_y"] - res["a_u"]))) * h * h / 8
        low = int(np.argmin(res["tire_force"]))
        if res["tire_force"][low] < dip:
            if ctl is None and not case.random:
                return reference.solve(case.road, times, car)  # lift-off and touchdown
            raise ValueError(
                f"{case.name}: the wheel leaves the road near t = {res.time[low]:.4g} s and "
                f"the exact reference follows the unilateral tire off the road only on a "
                f"bump without a controller"
            )
    res.meta["params"] = dict(car)
    return res


def evaluate_design(case: DesignCase) -> dict:
    """{'ok': True, 'metrics': {load case: {metric: value}}} or {'ok': False, 'error': ...}."""
    s = case.setup
    try:
        per = {}
        for c in s.cases:
            res = run_case(s, c, case.x, case.engine or s.engine)
            m = metrics.ride_metrics(res, *c.window)
            per[c.name] = {k: float(m[k]) for k in CASE_METRICS}
        return {"ok": True, "metrics": per}
    except Exception as exc:  # an FmuError above all: as data (it does not pickle)
        return {"ok": False, "error": " ".join(f"{type(exc).__name__}: {exc}".split())}


# ----------------------------------------------------------------- setup


def _integer(option: str, value, lo: int, hi: int) -> None:
    """ParameterError unless ``value`` is an integer in [lo, hi]."""
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise ParameterError(
            f"{option} = {value!r} is outside its allowed range: an integer in [{lo}, {hi}]"
        )


#: Every law's gains (a law that does not read one refuses it as a variable).
_ALL_GAINS = {g for gains in LAW_GAINS.values() for g in gains}


@dataclass
class Setup:
    """A checked optimisation problem and its run settings.

    ``params``: fixed car parameters (default the car's, with the unilateral tire);
    ``controller``: a control law (LAWS) or None; ``controller_params``: its fixed
    parameters (the others at their defaults).
    """

    variables: list
    objectives: tuple = DEFAULT_OBJECTIVES
    constraints: list = field(default_factory=default_constraints)
    cases: list = field(default_factory=default_cases)
    aggregate: str = "mean"
    engine: str = "fmpy"
    pop_size: int = DEFAULT_POP
    generations: int = DEFAULT_GENERATIONS
    seed: int = 1
    params: dict = field(default_factory=dict)  # fixed car parameters (overrides)
    controller: str | None = None
    controller_params: dict = field(default_factory=dict)
    comm_step: float = DEFAULT_STEP
    car_fmu: str = ""
    road_fmu: str = ""
    controller_fmu: str = ""
    output_every: int = 1  # metrics on the grid of every n-th communication step

    def __post_init__(self):
        self.car_fmu = str(self.car_fmu or CAR_FMU)
        self.road_fmu = str(self.road_fmu or ROAD_FMU)
        self.controller_fmu = str(self.controller_fmu or CONTROLLER_FMU)
        if not self.variables:
            raise ParameterError("--var: give at least one design variable")
        names = self.names
        if twice := repeated(names):
            raise ParameterError(f"--var {twice} is given twice")
        self._check_controller(names)
        for n in names:
            if n in self.params or n in self.controller_params:
                raise ParameterError(
                    f"--param {n} is a design variable; drop one of --param {n} and --var {n}"
                )
        car = {"tire_contact": UNILATERAL, **self.params}
        if self.controller in SEMI_ACTIVE_LAWS and "C_s" not in names:
            car.setdefault("C_s", 0.0)  # the controlled damper is the whole damper
        self.params = car_parameters(car)
        self._check_acting()
        self.objectives = parse_objectives(self.objectives)
        if self.aggregate not in AGGREGATES:
            raise ParameterError(
                f"--aggregate {self.aggregate!r} is not allowed: {' or '.join(AGGREGATES)}"
            )
        if self.engine not in ENGINES:
            raise ParameterError(f"--engine {self.engine!r} is not allowed: {', '.join(ENGINES)}")
        _integer("--pop", self.pop_size, 4, 100000)
        _integer("--generations", self.generations, 1, 100000)
        _integer("--seed", self.seed, 0, 2**32 - 1)
        _integer("output_every", self.output_every, 1, 10**9)
        self.comm_step = check_comm_step(self.comm_step)
        check_sample_interval(self.comm_step)  # the ISO 2631-1 figures: >= 500 Hz
        if not self.cases:
            raise ParameterError("at least one load case is needed")
        for x in (self.lower, self.upper):  # both corners are computable designs
            self.design(x), self.control(x)

    def _check_acting(self) -> None:
        """ParameterError for a variable the car does not use with its options (a link's
        parameter with the link off, C_s with the bilinear damper)."""
        for v in self.variables:
            if v.name not in ACTS_WITH:
                continue
            option, value = ACTS_WITH[v.name]
            if self.params[option] != value:
                spec = car_spec(option)
                word, now = (spec.choices[int(c - spec.min)] for c in (value, self.params[option]))
                raise ParameterError(
                    f"--var {v.name}: the car uses {v.name} only with {option} = {word}, and "
                    f"{option} is {now}: give --param {option}={word} or other variables "
                    f"(--var NAME=LO:HI, e.g. the link's parameters: docs/hardware.md)"
                )

    def _check_controller(self, names: Sequence[str]) -> None:
        law = self.controller
        fixed = dict(self.controller_params)
        if law is None:
            given = [n for n in (*names, *fixed) if n in CONTROLLER_PARAMETER_NAMES]
            if given:
                raise ParameterError(
                    f"--var/--param {given[0]}: a controller parameter needs --controller LAW"
                )
            return
        if law not in LAWS:
            raise ParameterError(unknown_name_message("control law", str(law), LAWS))
        if not LAW_GAINS[law]:
            raise ParameterError(
                f"--controller {law}: the law has no gains to design; leave --controller out "
                f"for the passive car"
            )
        if "law" in fixed and law_code(str(fixed.pop("law"))) != law_code(law):
            raise ParameterError("--param law: the law is --controller's")
        for n in names:
            if n in _ALL_GAINS and n not in LAW_GAINS[law]:
                raise ParameterError(
                    f"--var {n}: {law} does not read {n} (its gains: {', '.join(LAW_GAINS[law])})"
                )
        controller_parameters({**fixed, "law": law})  # checked
        self.controller_params = fixed

    @property
    def names(self) -> list[str]:
        return [v.name for v in self.variables]

    @property
    def fmus(self) -> dict[str, str]:
        """The FMU files by component: car and road, and the controller with a law."""
        fmus = fmus_of(self)
        if self.controller:
            fmus["controller"] = self.controller_fmu
        return fmus

    @property
    def lower(self) -> np.ndarray:
        return np.array([v.lo for v in self.variables])

    @property
    def upper(self) -> np.ndarray:
        return np.array([v.hi for v in self.variables])

    @property
    def check_engine(self) -> str:
        """The engine that re-evaluates the front: the other one."""
        return "reference" if self.engine == "fmpy" else "fmpy"

    def values(self, searched) -> list[tuple]:
        """The designs (variable values) of the points the GA searched (rows of ``searched``)."""
        return [tuple(v.value(g) for v, g in zip(self.variables, row)) for row in searched]

    def default_of(self, name: str) -> float:
        """A variable's value in the default car (and gains)."""
        if name in CONTROLLER_PARAMETER_NAMES:
            return float(controller_parameters(self.controller_params)[name])
        return float(self.params[name])

    def defaults(self) -> list[float]:
        """The design of the default car (and default gains)."""
        return [self.default_of(n) for n in self.names]

    def design(self, x) -> dict:
        """Every car parameter of design ``x`` (checked)."""
        mine = {n: float(v) for n, v in zip(self.names, x) if n not in CONTROLLER_PARAMETER_NAMES}
        return car_parameters(dict(self.params, **mine))

    def control(self, x) -> dict | None:
        """The controller parameters of design ``x`` (checked), None without a controller."""
        if self.controller is None:
            return None
        mine = {n: float(v) for n, v in zip(self.names, x) if n in CONTROLLER_PARAMETER_NAMES}
        return controller_parameters({**self.controller_params, **mine, "law": self.controller})

    @property
    def constraint_labels(self) -> list[str]:
        return [c.label for c in self.constraints]

    def case_columns(self) -> list[str]:
        """The per-case metrics kept in evaluations.csv."""
        actuator = ("max_abs_F_act", "mean_power") if self.controller else ()
        constrained = (c.name for c in self.constraints if c.name in CASE_METRICS)
        keep = dict.fromkeys([*self.objectives, *KEPT_METRICS, *actuator, *constrained])
        return [f"{m}[{c.name}]" for c in self.cases for m in keep]

    def design_columns(self) -> list[str]:
        """A design's variables, objectives, figures and constraint values (``g:*``)."""
        g = [f"g:{c}" for c in self.constraint_labels]
        return [*self.names, *self.objectives, *DESIGN_FIGURES, *g]

    def columns(self) -> list[str]:
        head = ["eval", "generation", "source", *self.design_columns(), "feasible"]
        return head + self.case_columns() + ["error"]

    def settings(self) -> dict:
        """What a stored evaluation depends on: rows and checkpoints are reused only if equal."""
        digests = {k: file_digest(v) for k, v in self.fmus.items()} if self.engine == "fmpy" else {}
        return {
            "variables": [[v.name, v.lo, v.hi, v.log] for v in self.variables],
            "objectives": list(self.objectives),
            "aggregate": self.aggregate,
            "constraints": self.constraint_labels,
            "cases": [[c.name, c.describe(), repr(c.road), c.warmup] for c in self.cases],
            "engine": self.engine,
            "pop_size": self.pop_size,
            "seed": self.seed,
            "car_parameters": self.params,
            "controller": self.controller,
            "controller_parameters": self.controller_params,
            "comm_step_s": self.comm_step,
            "output_step_s": self.comm_step * self.output_every,
            "metric_window": "bump: from the wheel meeting the profile to the end of the run "
            "(3 s after it leaves it); random road: from the warm-up's end to the section's",
            "fmu_sha256": digests,
            "columns": self.columns(),
        }

    # -------------------------------------------------------- one design row

    def row(self, index: int, generation: int, source: str, x, result: dict) -> dict:
        """The evaluations.csv row of a finished design (objectives, constraints, per case)."""
        from qcfmu.reference import body_frequency, static_deflection  # heavy: scipy

        p = self.design(x)
        row = {
            "eval": index,
            "generation": generation,
            "source": source,
            **dict(zip(self.names, map(float, x))),
            "f_body": body_frequency(p),
            "static_deflection": static_deflection(p),
        }
        if not result.get("ok"):
            row.update({k: math.nan for k in self.columns() if k not in row})
            row.update(feasible=0, error=result.get("error", "failed"))
            return row
        per = result["metrics"]
        agg = np.mean if self.aggregate == "mean" else np.max
        for o in self.objectives:
            row[o] = float(agg([per[c.name][o] for c in self.cases]))
        for col in self.case_columns():
            m, _, rest = col.partition("[")
            row[col] = per[rest[:-1]][m]
        for c in self.constraints:
            row[f"g:{c.label}"] = float(max(map(c.g, c.values(row, self.cases))))
        row["feasible"] = int(all(row[f"g:{g}"] <= 0 for g in self.constraint_labels))
        row["error"] = ""
        return row


# ------------------------------------------------------------- the run

#: How the report names each engine.
ENGINE_TEXT = {"fmpy": "co-simulation of the two FMUs", "reference": "exact reference"}


@dataclass
class OptimizationResult:
    """What :func:`optimize` found: every row, the front, the knee and the references."""

    setup: Setup
    out: Path
    rows: list  # every GA evaluation (evaluations.csv order)
    front: list  # feasible non-dominated GA rows, sorted by the first objective
    knee: dict | None
    references: dict  # label -> row ('default car', 'paper ...')
    check: list  # per front row: the other engine's objectives and the gap
    generations_done: int
    resumed_generations: int
    reused_evaluations: int
    computed_evaluations: int
    wall_s: float
    backend: str
    workers: int
    files: list = field(default_factory=list)

    def check_engine_text(self) -> str:
        return ENGINE_TEXT[self.setup.check_engine]

    @property
    def max_gap(self) -> float:
        """The largest relative gap over the front designs the other engine could check."""
        gaps = [c["max_rel_gap"] for c in self.check if math.isfinite(c["max_rel_gap"])]
        return max(gaps) if gaps else math.nan

    @property
    def unchecked(self) -> list[str]:
        """Why the other engine could not check some front designs (one text per design)."""
        return [c["check_error"] for c in self.check if c["check_error"]]

    @property
    def infeasible(self) -> bool:
        return not self.front


def _make_algorithm(setup: Setup):
    from pymoo.algorithms.moo.nsga2 import NSGA2  # heavy: pymoo
    from pymoo.core.problem import Problem  # heavy: pymoo

    xl, xu = (np.array(b) for b in zip(*(v.search_bounds for v in setup.variables)))
    problem = Problem(
        n_var=len(setup.variables),
        n_obj=len(setup.objectives),
        n_ieq_constr=max(len(setup.constraint_labels), 0),
        xl=xl,
        xu=xu,
    )
    algo = NSGA2(pop_size=setup.pop_size, eliminate_duplicates=True)
    algo.setup(problem, termination=("n_gen", setup.generations), seed=setup.seed, verbose=False)
    return algo, problem


def _load_checkpoint(path: Path, setup: Setup):
    """(algorithm, generations done) from a checkpoint, with the run's termination."""
    from pymoo.termination import get_termination  # heavy: pymoo

    data = pickle.loads(path.read_bytes())
    algo = data["algorithm"]
    algo.termination = get_termination("n_gen", setup.generations)
    algo.termination.update(algo)
    return algo, int(data["generation"])


@dataclass(frozen=True)
class Evaluations:
    """The store of a run's evaluations (``evaluations.csv``) with a batch of designs."""

    setup: Setup
    batch: tuple = ()  # DesignCase, ...
    folder: str = ""
    name: str = "evaluations"

    @property
    def key_columns(self) -> tuple:
        return ("source", *self.setup.names)

    def columns(self) -> list[str]:
        return self.setup.columns()

    def settings(self) -> dict:
        return self.setup.settings()

    def cases(self) -> list:
        return list(self.batch)


def evaluate(engine: Engine, setup: Setup, X, generation: int, source: str, folder: str = ""):
    """The rows of designs ``X`` in order: stored ones reused, the others run on ``engine``.

    A design whose worker died gets a row with NaN objectives, not stored (a rerun
    evaluates it again).
    """
    store = engine.store(Evaluations(setup, folder=folder))
    n = len(store.rows)
    batch: list[DesignCase] = []
    for x in X:
        x = tuple(float(v) for v in x)
        new = (source, *x) not in store and all(c.x != x for c in batch)
        batch.append(DesignCase(setup, x, n if new else -1, generation, source))
        n += new
    engine.run([Evaluations(setup, tuple(batch), folder)])
    return [
        store.get(c.key) or setup.row(c.index, generation, source, c.x, {"error": "worker died"})
        for c in batch
    ]


def verification_setup(pop_size: int = 40, generations: int = 25) -> Setup:
    """The problem of the grid check (docs/optimize.md): K_s and C_s, the city bump at
    40 km/h with the paper's linear tire, no constraints, a 0.5 ms communication step and
    the metrics on the 1 ms grid."""
    return Setup(
        [Variable("K_s", 2500.0, 40000.0), Variable("C_s", 500.0, 4000.0)],
        constraints=[],
        cases=[bump_case(40.0)],
        params={"tire_contact": "linear"},
        pop_size=pop_size,
        generations=generations,
        comm_step=5e-4,
        output_every=2,
    )


def grid_rows(engine: Engine, setup: Setup, n: int, folder: str = "grid") -> list[dict]:
    """The ``n`` x ``n`` x ... grid of the variables' box evaluated by the exact reference
    (the GA's front is checked against the grid's, docs/optimize.md; a log variable's
    points are spaced evenly in its logarithm)."""
    ref = dataclasses.replace(
        setup,
        engine="reference",
        params={k: v for k, v in setup.params.items() if k not in setup.names},
    )
    axes = [np.linspace(*v.search_bounds, n) for v in setup.variables]
    X = np.array(np.meshgrid(*axes, indexing="ij")).reshape(len(axes), -1).T
    return evaluate(engine, ref, setup.values(X), 0, "grid", folder)


def optimize(setup: Setup, out_dir: str | Path, **engine) -> OptimizationResult:
    """Run (or continue) the NSGA-II into ``out_dir`` on an engine of its own (:func:`run_on`;
    ``engine``: the options of :class:`~qcfmu.studies.runner.Engine`)."""
    with Engine(out_dir, fmus=setup.fmus, desc="optimize", **engine) as engine:
        res = run_on(engine, setup)
    res.files.append(write_pareto(res))
    return res


def run_on(engine: Engine, setup: Setup, folder: str = "") -> OptimizationResult:
    """Run (or continue) the NSGA-II on ``engine`` into ``<folder>``; see the module doc."""
    from pymoo.core.evaluator import Evaluator  # heavy: pymoo
    from pymoo.problems.static import StaticProblem  # heavy: pymoo

    t0 = time.perf_counter()
    out = engine.out / folder
    store = engine.store(Evaluations(setup, folder=folder))
    checkpoint = out / "checkpoint.pkl"
    if engine.restart and checkpoint.exists() and not store.rows:
        checkpoint.unlink()
    resumed = 0
    if checkpoint.exists():
        if not store.rows:
            raise ValueError(
                f"{checkpoint} exists but {store.path.name} holds no evaluations, so it "
                f"cannot be checked; rerun with --restart or choose another --out"
            )
        algo, resumed = _load_checkpoint(checkpoint, setup)
        problem = algo.problem
    else:
        algo, problem = _make_algorithm(setup)
    before = len(store.rows)
    ref_x = {"default car": setup.defaults()}
    if set(PAPER_DESIGN) & set(setup.names):
        ref_x[PAPER_LABEL] = [PAPER_DESIGN.get(n, setup.default_of(n)) for n in setup.names]
    engine.expect(setup.pop_size * max(setup.generations - resumed, 0) + len(ref_x))
    generation = saved = resumed
    try:
        # The two reference designs first (generation 0): the default car and the paper's.
        ref_rows = evaluate(engine, setup, ref_x.values(), 0, "reference-design", folder)
        references = dict(zip(ref_x, ref_rows))
        while algo.has_next():
            generation += 1
            pop = algo.ask()
            rows = evaluate(engine, setup, setup.values(pop.get("X")), generation, "ga", folder)
            for r in rows:
                if r["error"]:
                    design = ", ".join(f"{n} = {r[n]:g}" for n in setup.names)
                    engine.bar.write(f"design failed: {design}: {r['error']}")
            F = np.array([[_penalised(r[o]) for o in setup.objectives] for r in rows])
            kw = {"F": F}
            if setup.constraint_labels:
                kw["G"] = np.array(
                    [[_penalised(r[f"g:{g}"]) for g in setup.constraint_labels] for r in rows]
                )
            Evaluator().eval(StaticProblem(problem, **kw), pop)
            algo.tell(infills=pop)
            # the algorithm (population, random generator), atomically
            write_atomic(checkpoint, pickle.dumps({"generation": generation, "algorithm": algo}))
            saved = generation
            engine.bar.set_postfix_str(f"generation {generation}/{setup.generations}")
        ga_rows = sorted(
            (r for r in store.rows.values() if r["source"] == "ga"), key=lambda r: r["eval"]
        )
        front = pareto_front(ga_rows, setup.objectives)
        knee = knee_point(front, setup.objectives)
        check = recheck_front(engine, setup, front)
    except KeyboardInterrupt:
        print(
            f"interrupted: the population of generation {saved} is kept in {checkpoint}",
            file=sys.stderr,
        )
        raise
    computed = len(store.rows) - before
    n_asked = setup.pop_size * (generation - resumed) + len(ref_x)
    return OptimizationResult(
        setup,
        out,
        ga_rows,
        front,
        knee,
        references,
        check,
        generation,
        resumed,
        max(n_asked - computed, 0),
        computed,
        time.perf_counter() - t0,
        engine.backend,
        engine.workers,
        [store.path],
    )


def _penalised(v: float) -> float:
    """A failed evaluation (NaN) is the worst possible value for the GA."""
    return 1e300 if not math.isfinite(v) else float(v)


# ----------------------------------------------------------- the front


def nondominated(F: np.ndarray) -> np.ndarray:
    """Indices of the non-dominated rows of F (minimisation; duplicates kept once)."""
    F = np.asarray(F, dtype=float)
    keep = []
    for i in range(len(F)):
        dominated = np.all(F <= F[i], axis=1) & np.any(F < F[i], axis=1)
        if not dominated.any() and not any(np.array_equal(F[i], F[j]) for j in keep):
            keep.append(i)
    return np.array(keep, dtype=int)


def pareto_front(rows: Sequence[Mapping], objectives: Sequence[str]) -> list[dict]:
    """Feasible, non-dominated rows, sorted by the first objective."""
    feas = [r for r in rows if r["feasible"] == 1 and all(math.isfinite(r[o]) for o in objectives)]
    F = np.array([[r[o] for o in objectives] for r in feas])
    front = [feas[i] for i in nondominated(F)]
    return sorted(front, key=lambda r: tuple(r[o] for o in objectives))


def knee_point(front: Sequence[Mapping], objectives: Sequence[str]) -> dict | None:
    """The front row nearest the ideal point, each objective scaled to [0, 1] over the front."""
    if not front:
        return None
    F = np.array([[r[o] for o in objectives] for r in front])
    lo, hi = F.min(axis=0), F.max(axis=0)
    span = np.where(hi > lo, hi - lo, 1.0)
    d = np.linalg.norm((F - lo) / span, axis=1)
    return front[int(np.argmin(d))]


def hypervolume(F: np.ndarray, ideal: np.ndarray, nadir: np.ndarray, margin: float = 0.1) -> float:
    """Hypervolume of F (minimisation) scaled by [ideal, nadir] to [0, 1], reference 1 + margin."""
    from pymoo.indicators.hv import HV  # heavy: pymoo

    F = np.asarray(F, dtype=float)
    span = np.where(nadir > ideal, nadir - ideal, 1.0)
    ind = HV(ref_point=np.full(F.shape[1], 1.0 + margin))
    return float(ind((F - ideal) / span))


def recheck_front(engine: Engine, setup: Setup, front: Sequence[Mapping]) -> list[dict]:
    """Each front design re-evaluated by the other engine: its objectives and the gap.

    The checks are side tasks on ``engine`` (not stored: they are redone on a rerun).
    """
    if not front:
        return []
    other = setup.check_engine
    tasks = [
        DesignCase(setup, tuple(r[n] for n in setup.names), i, 0, other, other, None)
        for i, r in enumerate(front)
    ]
    done = engine.run([], tasks).side
    out: list[dict] = []
    for task, r in zip(tasks, front):
        row = done[task]
        if isinstance(row, WorkerDied):
            row = setup.row(task.index, 0, other, task.x, {"error": row.message})
        gaps = [metrics.relative_gap(r[o], row[o]) for o in setup.objectives]
        out.append(
            {
                **{f"{other}:{o}": row[o] for o in setup.objectives},
                f"{other}:feasible": row["feasible"],
                "max_rel_gap": max(gaps) if not row["error"] else math.nan,
                "check_error": row["error"],
            }
        )
    return out


def write_pareto(res: OptimizationResult) -> Path:
    s, other = res.setup, res.setup.check_engine
    check = [*(f"{other}:{o}" for o in s.objectives), f"{other}:feasible"]
    cols = ["eval", "generation", "knee", *s.design_columns(), *check, "max_rel_gap", "check_error"]
    rows = [dict(r, **c, knee=int(r is res.knee)) for r, c in zip(res.front, res.check)]
    return write_rows(res.out / "pareto.csv", cols, rows)

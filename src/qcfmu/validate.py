"""Validation of the co-simulation against the exact reference (docs/numerics.md).

For each case the two FMUs are co-simulated (qcfmu.cosim.master) and the reference
(qcfmu.reference) is evaluated on the same grid.  Reported per signal: the
max and RMS error; per case: the relative error of the headline metrics (RMS
a_h, max |z_h|, max |tire deflection|); and, for the cases on smooth road
pieces, the observed order of convergence log2(e(2h) / e(h)) of the max
displacement error as the communication step h halves.

Tolerances (at the default 1 ms step): max |error| <= 1e-6 m on every
displacement signal; <= 1e-4 relative on the headline metrics; observed order
>= 2 (the second-order hold gives 3 on smooth pieces; polynomial pieces are
integrated exactly, so their error is rounding and no order is computed).

The hardware cases (:func:`hardware_cases`) switch every piecewise-linear link of
docs/hardware.md on the city bump; the reference then solves them with the links
(qcfmu.reference_links, through :func:`qcfmu.reference.solve`), the tolerances are
the same, the report counts each link's switches, and a unilateral tire or cushion
force below 0 fails the case.
"""

from __future__ import annotations

import json
import math
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from qcfmu import metrics, reference
from qcfmu.core.parameters import (
    COARSE_STEP,
    DEFAULT_STEP,
    INTERPOLATIONS,
    SWITCHING_COST,
    UNILATERAL,
    car_parameters,
    nonlinear_links,
    study_step,
)
from qcfmu.core.profile_file import csv_text
from qcfmu.core.road import RoadSpec, sampled
from qcfmu.cosim import master as cosim
from qcfmu.cosim import scratch
from qcfmu.reference_links import ALL_LINKS
from qcfmu.results import Result, check_writable_dir, progress_bar, write_atomic

DISPLACEMENTS = ("z_h", "z_b", "z_s", "z_u", "tire_deflection", "suspension_travel")
SIGNALS = (
    "z_h",
    "z_b",
    "z_s",
    "z_u",
    "v_h",
    "v_u",
    "a_h",
    "a_b",
    "a_s",
    "a_u",
    "tire_deflection",
    "tire_force",
    "suspension_travel",
    "seat_force",
    "stop_force",
)
HEADLINE = ("rms_a_h", "max_abs_z_h", "max_abs_tire_deflection")
TOL_DISPLACEMENT = 1e-6  # m
#: The studies' coarse step (core.parameters.study_step) on the cases it applies to [m].
TOL_COARSE = 1e-7
TOL_METRIC = 1e-4  # relative
MIN_ORDER = 2.0
ORDER_STEPS = (4e-3, 2e-3, 1e-3, 5e-4)


@dataclass(frozen=True)
class Case:
    name: str
    road: RoadSpec
    params: dict = field(default_factory=dict)
    smooth: bool = True  # has a sine piece: order of convergence is meaningful


#: Several switches in one 1 ms step: a knee at 1 mm/s (zero and knee crossings
#: microseconds apart) and stiff stops close to rest (many contacts).
CROWDED_LINKS = {
    **ALL_LINKS,
    "v_knee": 1e-3,
    "K_stop": 5e6,
    "stop_clearance_compression": 0.03,
    "stop_clearance_rebound": 0.03,
}


def hardware_cases(quick: bool = False) -> list[Case]:
    """The bilinear damper, the bump stops, the unilateral seat and the unilateral tire
    switching on the city bump (d = 0): the co-simulation against the exact reference with
    the links (qcfmu.reference_links). No order study: the events make it meaningless."""
    cases = [
        Case("hardware: bump L=1 m 20 km/h d=0, all four links", _bump(20.0), ALL_LINKS, False)
    ]
    if not quick:
        cases += [
            Case(
                "hardware: bump L=1 m 40 km/h d=0, all four links on", _bump(40.0), ALL_LINKS, False
            ),
            Case(
                "hardware: bump L=1 m 20 km/h d=0, crowded switches",
                _bump(20.0),
                CROWDED_LINKS,
                False,
            ),
        ]
    return cases


def _bump(kmh: float) -> RoadSpec:
    return RoadSpec.from_kmh(kmh, length=1.0, distance=0.0)


def default_cases(quick: bool = False) -> list[Case]:
    """Every paper bump at 10 and 40 km/h, lift-off with the unilateral tire, step, pothole,
    trapezoid, off-grid breakpoints, an ISO 8608 class C random road, the round-top hump,
    the speed table, and the :func:`hardware_cases` (every piecewise-linear link
    switching); the measured profile's cases need a file: :func:`profile_cases`."""
    cases = []
    for L in (3.7, 2.0, 1.0):
        for kmh in (10.0,) if quick else (10.0, 40.0):
            cases.append(Case(f"bump L={L:g} m {kmh:g} km/h", RoadSpec.from_kmh(kmh, length=L)))
    if quick:
        cases.append(Case("bump L=1 m 40 km/h", RoadSpec.from_kmh(40.0, length=1.0)))
    # The fastest bump the studies run at their coarse step (v / L = 15 km/h per m).
    cases.append(Case("bump L=1 m 15 km/h", RoadSpec.from_kmh(15.0, length=1.0)))
    # The wheel leaves the road: the unilateral tire's lift-off and touchdown.
    unilateral = {"tire_contact": "unilateral"}
    cases.append(
        Case(
            "bump L=1 m 40 km/h d=0, unilateral tire (lift-off)",
            RoadSpec.from_kmh(40.0, length=1.0, distance=0.0),
            unilateral,
        )
    )
    if not quick:
        cases.append(
            Case(
                "pothole L=1 m 40 km/h, unilateral tire (lift-off)",
                RoadSpec.from_kmh(40.0, profile="pothole"),
                unilateral,
            )
        )
        cases.append(
            Case(
                "bump L=2 m 35 km/h d=0.3 m, unilateral tire (lift-off)",
                RoadSpec.from_kmh(35.0, length=2.0, distance=0.3),
                unilateral,
            )
        )
    cases += [
        Case("step 10 km/h", RoadSpec.from_kmh(10.0, profile="step"), smooth=False),
        Case("pothole L=1 m 20 km/h", RoadSpec.from_kmh(20.0, profile="pothole")),
        Case(
            "trapezoid L=2 m 15 km/h",
            RoadSpec.from_kmh(15.0, profile="trapezoid", length=2.0),
            smooth=False,
        ),
        Case(
            "bump off-grid L=1.37 m 33.3 km/h d=1.2345 m",
            RoadSpec.from_kmh(33.3, length=1.37, distance=1.2345),
        ),
        Case(
            "trapezoid off-grid L=1.1 m 27.7 km/h d=0.777 m ramp 0.3 m",
            RoadSpec.from_kmh(27.7, profile="trapezoid", length=1.1, distance=0.777, ramp=0.3),
            smooth=False,
        ),
    ]
    cases.append(
        Case(
            "ISO 8608 class C 36 km/h, 50 m, seed 1",
            RoadSpec.from_kmh(
                36.0, profile="iso8608", roughness="C", seed=1, length=50.0, distance=1.0
            ),
        )
    )
    cases.append(
        Case("round-top hump 3.7 m x 75 mm 20 km/h", RoadSpec.from_kmh(20.0, profile="hump"))
    )
    if not quick:
        cases.append(
            Case(
                "speed table 75 mm, ramps 1:13, 7 m top, 30 km/h",
                RoadSpec.from_kmh(30.0, profile="table"),
                smooth=False,
            )
        )
        cases.append(
            Case(
                "bump K_s=2500 C_s=500 L=1 m 10 km/h",
                RoadSpec.from_kmh(10.0),
                {"K_s": 2500.0, "C_s": 500.0},
            )
        )
    return cases + hardware_cases(quick)


#: The measured-profile cases' road: an ISO 8608 class C road exported as samples every
#: 5 cm (qcfmu export-profile), read back as profile = 'profile'.
PROFILE_SOURCE = RoadSpec.from_kmh(36.0, profile="iso8608", roughness="C", seed=2, length=40.0)
PROFILE_SPACING = 0.05


def profile_cases(folder: str | Path) -> list[Case]:
    """The measured profile, linear and cubic, at 36 km/h: its CSV is written to ``folder``
    (``validation_profile.csv``, the same bytes every time)."""
    path = Path(folder) / "validation_profile.csv"
    write_atomic(path, csv_text(*sampled(PROFILE_SOURCE, PROFILE_SPACING)))
    return [
        Case(
            f"profile {interpolation} 36 km/h (ISO 8608 C, 40 m, 5 cm)",
            RoadSpec.from_kmh(
                36.0, profile="profile", profile_file=str(path), interpolation=interpolation
            ),
            smooth=interpolation == "cubic",
        )
        for interpolation in INTERPOLATIONS
    ]


@dataclass
class CaseResult:
    case: Case
    max_error: dict
    rms_error: dict
    metric_rel_error: dict
    orders: dict  # comm step -> max displacement error
    observed_order: float | None
    passed: bool
    failures: list
    switches: dict = field(default_factory=dict)  # link -> switches in the reference


#: Unilateral links and the force each must never take below 0 [N].
UNILATERAL_FORCES = (("tire_contact", "tire_force"), ("seat_contact", "seat_force"))


@dataclass(frozen=True)
class ClosedLoopCase:
    """A road -> car <-> controller case: a road, a law and its parameters."""

    name: str
    road: RoadSpec
    controller: dict
    params: dict = field(default_factory=dict)


def closed_loop_cases(quick: bool = False) -> list[ClosedLoopCase]:
    """Skyhook-active and LQR on the city bump (10 km/h: the LQR's force stays below
    F_max, so its continuous-time loop is linear); in full, also hybrid-active and the
    continuous semi-active skyhook (C_s = 0)."""
    cases = [
        ClosedLoopCase(
            "skyhook-active bump L=1 m 10 km/h", RoadSpec.from_kmh(10.0), {"law": "skyhook-active"}
        ),
        ClosedLoopCase(
            "lqr-active bump L=1 m 10 km/h", RoadSpec.from_kmh(10.0), {"law": "lqr-active"}
        ),
    ]
    if not quick:
        cases += [
            ClosedLoopCase(
                "hybrid-active bump L=2 m 10 km/h",
                RoadSpec.from_kmh(10.0, length=2.0),
                {"law": "hybrid-active"},
            ),
            ClosedLoopCase(
                "skyhook-semi-continuous bump L=1 m 10 km/h C_s=0",
                RoadSpec.from_kmh(10.0),
                {"law": "skyhook-semi-continuous"},
                {"C_s": 0.0},
            ),
        ]
    return cases


#: Closed loop: co-simulation vs the exact sampled-data loop [m], and the least observed
#: order against the continuous-time loop (the zero-order hold gives 1).
TOL_SAMPLED = 1e-9
MIN_ORDER_CLOSED = 0.9
CLOSED_STEPS = (1e-3, 5e-4, 2.5e-4)


@dataclass
class ClosedLoopResult:
    case: ClosedLoopCase
    sampled_error: float  # max displacement error vs the sampled-data loop [m]
    step_errors: dict  # comm step -> max displacement error vs the continuous loop
    observed_order: float
    reference: str  # which continuous-time reference
    passed: bool
    failures: list


def validate_closed_loop(case: ClosedLoopCase, steps=CLOSED_STEPS, **fmu) -> ClosedLoopResult:
    """The three-FMU co-simulation against the sampled-data loop (at the first step) and the
    continuous-time loop (at every step: observed order)."""
    from qcfmu import closed_loop  # heavy: scipy

    names = DISPLACEMENTS[:4]
    law = case.controller["law"]
    stop = case.road.default_stop_time
    errors, sampled_error, which = {}, math.nan, ""
    for i, h in enumerate(steps):
        sim = cosim.simulate(
            case.road, case.params, stop, h, controller=case.controller, fmus=_fmus(fmu)
        )
        if i == 0:
            sd = closed_loop.sampled(case.road, stop, h, sim.meta["params"], case.controller)
            sampled_error = max(float(np.max(np.abs(sim[n] - sd[n]))) for n in names)
            linear = law in closed_loop.LINEAR_LAWS
            solve = closed_loop.continuous if linear else closed_loop.switching
            which = "continuous (exact)" if linear else "switching (event-exact)"
            cont = solve(case.road, sim.time, sim.meta["params"], case.controller)
        every = int(round(steps[0] / h))
        errors[h] = max(float(np.max(np.abs(sim[n][::every] - cont[n]))) for n in names)
    orders = [math.log2(errors[a] / errors[b]) for a, b in zip(steps, steps[1:])]
    order = min(orders)
    failures = []
    if not sampled_error <= TOL_SAMPLED:
        failures.append(
            f"co-simulation vs sampled-data loop {sampled_error:.3g} m > {TOL_SAMPLED:g} m"
        )
    if not order >= MIN_ORDER_CLOSED:
        failures.append(f"observed order {order:.2f} < {MIN_ORDER_CLOSED:g}")
    return ClosedLoopResult(case, sampled_error, errors, order, which, not failures, failures)


def coarse_step_applies(case: Case) -> bool:
    """Do the studies run ``case`` at their coarse step (core.parameters.study_step)?"""
    road, params = case.road, car_parameters(case.params)  # the options' words as their codes
    return study_step(road.profile, road.speed_kmh, road.length, params) == COARSE_STEP


def _max_displacement_error(res) -> float:
    """The largest max |error| over the displacements of a case [m]."""
    return max(
        (v for k, v in res.max_error.items() if k in ("z_h", "z_b", "z_s", "z_u")), default=0.0
    )


@dataclass
class ValidationReport:
    results: list
    comm_step: float
    files: list = field(default_factory=list)
    engine: str = "fmpy"
    closed_loop: list = field(default_factory=list)

    @property
    def passed(self) -> bool:
        return all(r.passed for r in self.results) and all(r.passed for r in self.closed_loop)

    def text(self) -> str:
        lines = [
            f"Validation of the co-simulation against the exact reference "
            f"(engine {self.engine}, comm step {self.comm_step * 1e3:g} ms)",
            f"{'case':<58} {'max|dz| m':>10} {'max|da_h|':>10} {'rel RMS a_h':>11} "
            f"{'order':>6}  ok",
        ]
        for r in self.results:
            dz = max(r.max_error[s] for s in DISPLACEMENTS)
            order = f"{r.observed_order:.2f}" if r.observed_order is not None else "exact"
            if r.observed_order is None and r.switches:
                order = "events"  # no order study across the links' switches
            lines.append(
                f"{r.case.name:<58} {dz:10.2e} {r.max_error['a_h']:10.2e} "
                f"{r.metric_rel_error['rms_a_h']:11.2e} {order:>6}  "
                f"{'yes' if r.passed else 'NO'}"
            )
            if r.switches:
                lines.append(
                    "    switches: " + ", ".join(f"{k} {v}" for k, v in r.switches.items())
                )
            lines += [f"    FAIL: {f}" for f in r.failures]
        lines.append(
            f"tolerances: displacement {TOL_DISPLACEMENT:g} m, metrics "
            f"{TOL_METRIC:g} relative, order >= {MIN_ORDER:g} (exact: polynomial pieces; "
            f"events: the links switch, no order study)"
        )
        coarse = [
            r for r in self.results if coarse_step_applies(r.case) and COARSE_STEP in r.orders
        ]
        if coarse:
            worst = max(coarse, key=lambda r: r.orders[COARSE_STEP])
            lines.append(
                f"the studies' {COARSE_STEP * 1e3:g} ms step, on the {len(coarse)} cases it is "
                f"used for (docs/numerics.md): max |dz| {worst.orders[COARSE_STEP]:.2e} m "
                f"({worst.case.name}), tolerance {TOL_COARSE:g} m"
            )
        if self.engine == "libcosim":
            lines += ENGINE_NOTES["libcosim"]
        if self.closed_loop:
            lines.append(
                "Closed loop road -> car <-> controller (qcfmu.cosim.master) against "
                "the exact closed-loop references (qcfmu.closed_loop)"
            )
            steps = list(CLOSED_STEPS)
            lines.append(
                f"{'case':<58} {'vs sampled':>10} "
                + " ".join(f"{f'{h * 1e3:g} ms':>9}" for h in steps)
                + f" {'order':>6}  ok"
            )
            for r in self.closed_loop:
                lines.append(
                    f"{r.case.name:<58} {r.sampled_error:10.2e} "
                    + " ".join(f"{r.step_errors.get(h, math.nan):9.2e}" for h in steps)
                    + f" {r.observed_order:6.2f}  {'yes' if r.passed else 'NO'}"
                )
                lines += [f"    FAIL: {f}" for f in r.failures]
            lines.append(
                f"  vs sampled: max displacement error against the exact sampled-data "
                f"loop at {steps[0] * 1e3:g} ms (tolerance {TOL_SAMPLED:g} m); "
                f"per step: against the continuous-time loop; order: observed, "
                f">= {MIN_ORDER_CLOSED:g} (zero-order hold: 1)"
            )
        lines.append("PASSED" if self.passed else "FAILED")
        lines += [f"wrote {f}" for f in self.files]
        return "\n".join(lines)

    def to_dict(self) -> dict:
        return {
            "engine": self.engine,
            "comm_step": self.comm_step,
            "passed": self.passed,
            "notes": ENGINE_NOTES.get(self.engine, []),
            "cases": [
                {
                    "name": r.case.name,
                    "max_error": r.max_error,
                    "rms_error": r.rms_error,
                    "metric_rel_error": r.metric_rel_error,
                    "step_errors": {str(k): v for k, v in r.orders.items()},
                    "observed_order": r.observed_order,
                    "switches": r.switches,
                    "passed": r.passed,
                    "failures": r.failures,
                }
                for r in self.results
            ],
            "closed_loop": [
                {
                    "name": r.case.name,
                    "law": r.case.controller["law"],
                    "sampled_error": r.sampled_error,
                    "step_errors": {str(k): v for k, v in r.step_errors.items()},
                    "observed_order": r.observed_order,
                    "reference": r.reference,
                    "passed": r.passed,
                    "failures": r.failures,
                }
                for r in self.closed_loop
            ],
        }


def compare(sim, ref) -> tuple[dict, dict]:
    """Per-signal max and RMS absolute errors of sim against ref (same grid)."""
    mx, rm = {}, {}
    for s in SIGNALS:
        e = sim[s] - ref[s]
        mx[s] = float(np.max(np.abs(e)))
        rm[s] = float(np.sqrt(np.mean(e * e)))
    return mx, rm


ENGINES = ("fmpy", "libcosim")

#: What the report says about an engine whose algorithm differs from the fmpy master's.
ENGINE_NOTES = {
    "libcosim": [
        "note (libcosim): fixed-step Jacobi on an integer-nanosecond clock, with the FMUs' own",
        "  input semantics (inputs at the step's start, the car holds z_y, v_y, a_y to 2nd order).",
        "  1. It cannot shorten a step to land on the road's next_break: where a breakpoint is off",
        "     the step grid (the 'off-grid' cases, and 40 km/h cases in the order study, whose 4 ms",
        "     step misses t0 = 0.09 s) the car holds the old road piece past it -- state errors",
        "     up to 1e-5 m and order 0..1 instead of 3. On the grid the states agree",
        "     with the fmpy master to rounding.",
        "  2. Its observer reads the car's outputs right after the car's doStep, before the next",
        "     road inputs are set, so the feedthrough outputs (a_s, a_u, tire_deflection,",
        "     tire_force) are left-hand values of the car's hold: ~1e-8 m of tire_deflection on a",
        "     smooth piece, up to 1e-3 m past an off-grid bump end, the whole 0.1 m at the step.",
        "  FAILs above come from these two properties of the engine, not from the FMUs.",
    ]
}


def _fmus(fmu: dict) -> dict:
    """{component: FMU file} of the keyword arguments ``car_fmu=``, ``road_fmu=``, ..."""
    return {k.removesuffix("_fmu"): v for k, v in fmu.items() if v is not None}


def _simulate(engine: str):
    """The ``simulate`` function of a co-simulation engine."""
    if engine == "fmpy":
        return cosim.simulate
    if engine == "libcosim":
        from qcfmu.cosim import libcosim as libcosim_engine  # heavy: libcosimpy

        return libcosim_engine.simulate
    raise ValueError(f"engine {engine!r} is unknown; allowed: {', '.join(ENGINES)}")


def _references(case: Case, sims: dict, comm_step: float) -> dict:
    """{step: the exact response on the grid of sims[step]}, solved on the grids of
    comm_step and of the finest step; any other grid is read off at every m-th sample of
    the coarsest solved grid it is a subset of (the same times to 1e-12 s), or solved."""
    refs = {
        h: reference.solve(case.road, sims[h].time, case.params)
        for h in sorted({comm_step, min(sims)}, reverse=True)
    }
    for h, sim in sims.items():
        if h in refs:
            continue
        for g in sorted((g for g in refs if g < h), reverse=True):
            m, solved = round(h / g), refs[g]
            t = solved.time[::m]
            if t.size == sim.time.size and np.max(np.abs(t - sim.time)) <= 1e-12:
                refs[h] = Result(t, {k: v[::m] for k, v in solved.signals.items()}, solved.meta)
                break
        else:
            refs[h] = reference.solve(case.road, sim.time, case.params)
    return refs


def validate_case(
    case: Case,
    comm_step: float = DEFAULT_STEP,
    order_steps=ORDER_STEPS,
    engine: str = "fmpy",
    **fmu,
) -> tuple[CaseResult, object, object]:
    simulate = _simulate(engine)
    steps = [comm_step]
    if case.smooth and order_steps:
        steps += [h for h in order_steps if h != comm_step]
    sims = {h: simulate(case.road, case.params, comm_step=h, fmus=_fmus(fmu)) for h in steps}
    refs = _references(case, sims, comm_step)
    sim, ref = sims[comm_step], refs[comm_step]
    mx, rm = compare(sim, ref)
    ms, mr = metrics.ride_metrics(sim), metrics.ride_metrics(ref)
    rel = {k: metrics.relative_gap(ms[k], mr[k]) for k in HEADLINE}
    errs = {}
    order = None
    if case.smooth and order_steps:
        for h in order_steps:
            s, r = sims[h], refs[h]
            errs[h] = max(float(np.max(np.abs(s[k] - r[k]))) for k in DISPLACEMENTS)
        hs = sorted(errs, reverse=True)
        ratios = [
            math.log2(errs[a] / errs[b]) for a, b in zip(hs, hs[1:]) if errs[b] > 0 and errs[a] > 0
        ]
        order = min(ratios) if ratios else None
    failures = []
    for s in DISPLACEMENTS:
        if not mx[s] <= TOL_DISPLACEMENT:
            failures.append(f"max |error| of {s} = {mx[s]:.3e} m > {TOL_DISPLACEMENT:g} m")
    for k in HEADLINE:
        if not rel[k] <= TOL_METRIC:
            failures.append(f"relative error of {k} = {rel[k]:.3e} > {TOL_METRIC:g}")
    if order is not None and not order >= MIN_ORDER:
        failures.append(f"observed order {order:.2f} < {MIN_ORDER:g}")
    if coarse_step_applies(case) and not errs.get(COARSE_STEP, 0.0) <= TOL_COARSE:
        failures.append(
            f"max |error| at the studies' {COARSE_STEP * 1e3:g} ms step = "
            f"{errs[COARSE_STEP]:.3e} m > {TOL_COARSE:g} m"
        )
    p = sim.meta["params"]
    for option, force in UNILATERAL_FORCES:
        if p[option] == UNILATERAL and not sim[force].min() >= 0.0:
            failures.append(f"unilateral {force} = {sim[force].min():.3g} N < 0")
    switches: dict = {}
    for event in ref.meta.get("link_events", ()):
        switches[event[1]] = switches.get(event[1], 0) + 1
    result = CaseResult(case, mx, rm, rel, errs, order, not failures, failures, switches)
    return result, sim, ref


@dataclass(frozen=True)
class CaseTask:
    """One validation case as a task of its own (the side tasks of
    :mod:`qcfmu.studies.runner`, ``study = None``): :meth:`run` gives ``(result, sim,
    ref)`` (a closed-loop case's sim and ref are None); :meth:`evaluate` is :meth:`run`
    with an error returned as the case's failure (an FmuError does not pickle)."""

    case: Case | ClosedLoopCase
    comm_step: float
    order_steps: tuple
    engine: str
    fmus: tuple  # ((keyword, FMU file), ...): car_fmu=, road_fmu=, controller_fmu=
    study = None

    def describe(self) -> str:
        return "validation"

    @property
    def closed(self) -> bool:
        return isinstance(self.case, ClosedLoopCase)

    @property
    def cost(self) -> float:
        """Steps of its runs (three FMUs: 1.5 times dearer; :data:`SWITCHING_COST` times with
        switching links): the longest start first."""
        if self.closed:
            per_second = 1.5 * sum(1.0 / h for h in CLOSED_STEPS)
        else:
            order = self.order_steps if self.case.smooth else ()
            per_second = 1.0 / self.comm_step + sum(1.0 / h for h in order if h != self.comm_step)
        links = SWITCHING_COST if nonlinear_links(car_parameters(self.case.params)) else 1.0
        return self.case.road.default_stop_time * per_second * links

    def run(self) -> tuple:
        fmu = dict(self.fmus)
        if self.closed:
            return validate_closed_loop(self.case, **fmu), None, None
        return validate_case(self.case, self.comm_step, self.order_steps, self.engine, **fmu)

    def evaluate(self) -> tuple:
        try:
            return self.run()
        except Exception as exc:  # the case fails, the others go on
            return self.failed(f"{type(exc).__name__}: {exc}"), None, None

    def lost(self, message: str) -> tuple:
        """The case's result when its worker died."""
        return self.failed(message), None, None

    def failed(self, message: str):
        """The case's result when it could not run: failed, ``message`` its failure."""
        if self.closed:
            return ClosedLoopResult(self.case, math.nan, {}, math.nan, "", False, [message])
        nan = dict.fromkeys(SIGNALS, math.nan)
        rel = dict.fromkeys(HEADLINE, math.nan)
        return CaseResult(self.case, nan, dict(nan), rel, {}, None, False, [message])


def run_validation(
    out_dir: str | Path | None = None,
    quick: bool = False,
    comm_step: float = DEFAULT_STEP,
    cases=None,
    progress: bool = True,
    engine: str = "fmpy",
    cases_closed=None,
    **fmu,
) -> ValidationReport:
    """Validate every case; with ``out_dir``, write validation.json and the plots there.

    ``cases_closed``: the closed-loop cases (True: :func:`closed_loop_cases`; False: none;
    default: True unless ``cases`` is given; fmpy engine only).

    ``engine``: "fmpy" (the qcfmu.cosim.master master) or "libcosim" (qcfmu.cosim.libcosim).
    The cases run here in turn; :class:`Validation` runs them as tasks of a study run.
    """
    with Validation(out_dir, quick, comm_step, cases, engine, cases_closed, **fmu) as v:
        tasks = v.tasks()
        if progress:
            tasks = progress_bar(desc="validate", unit="case", iterable=tasks)
        return v.gather([t.run() for t in tasks])


class Validation:
    """A validation run: its cases as :class:`CaseTask` s (:meth:`tasks`) and the report of
    their results (:meth:`gather`, which writes validation.json and the plots into
    ``out_dir``); the arguments are :func:`run_validation`'s.  Use it as a context manager:
    without ``out_dir`` the measured profile's CSV goes to a scratch folder removed at the
    end."""

    def __init__(
        self,
        out_dir=None,
        quick=False,
        comm_step=DEFAULT_STEP,
        cases=None,
        engine="fmpy",
        cases_closed=None,
        **fmu,
    ):
        self.fmu = {k: v for k, v in fmu.items() if v is not None}
        if engine not in ENGINES:
            raise ValueError(f"engine {engine!r} is unknown; allowed: {', '.join(ENGINES)}")
        self.quick, self.comm_step, self.engine = quick, comm_step, engine
        self.out = None
        if out_dir is not None:
            self.out = check_writable_dir(out_dir, "output directory", create=True)
        self.scratch_dir = None
        self.cases = cases
        if cases_closed is None:  # the default run: with the closed-loop cases
            cases_closed = cases is None
        self.cases_closed = cases_closed

    def __enter__(self):
        if self.cases is None:
            if self.out is None:
                self.scratch_dir = Path(tempfile.mkdtemp(prefix="validate-", dir=scratch.root()))
            self.cases = default_cases(self.quick) + profile_cases(self.out or self.scratch_dir)
        return self

    def __exit__(self, *exc):
        if self.scratch_dir is not None:
            shutil.rmtree(self.scratch_dir, ignore_errors=True)

    def tasks(self) -> list[CaseTask]:
        """One task per case: the open cases, then the closed-loop ones (fmpy only)."""
        steps = ORDER_STEPS[1:] if self.quick else ORDER_STEPS
        fmus = tuple(sorted(self.fmu.items()))
        closed = []
        if self.engine == "fmpy" and self.cases_closed is not False:
            chosen = self.cases_closed
            closed = closed_loop_cases(self.quick) if chosen is True else list(chosen)
        return [
            CaseTask(c, self.comm_step, steps, self.engine, fmus) for c in [*self.cases, *closed]
        ]

    def gather(self, outcomes) -> ValidationReport:
        """The report of the tasks' ``(result, sim, ref)`` in :meth:`tasks`' order."""
        results = [r for r, _, _ in outcomes if isinstance(r, CaseResult)]
        closed = [r for r, _, _ in outcomes if isinstance(r, ClosedLoopResult)]
        report = ValidationReport(results, self.comm_step, engine=self.engine, closed_loop=closed)
        if self.out is not None:
            self._write(report, [o for o in outcomes if o[1] is not None])
        return report

    def _write(self, report, runs) -> None:
        from qcfmu import plots  # heavy: matplotlib

        out = self.out
        (out / "validation.json").write_text(json.dumps(report.to_dict(), indent=2))
        report.files.append(str(out / "validation.json"))
        if runs:
            worst = max(runs, key=lambda o: _max_displacement_error(o[0]))  # the first of equals
            title = (
                f"{worst[0].case.name} (the worst of {len(report.results)} cases: max "
                f"displacement error {_max_displacement_error(worst[0]):.2g} m)"
            )
            path = plots.validation_timeseries(
                worst[1], worst[2], title, out / "validation_timeseries.png"
            )
            report.files.append(str(path))
        report.files.append(str(plots.convergence(report, out / "validation_convergence.png")))

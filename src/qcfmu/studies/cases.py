"""The paper's parameter studies (figs. 6-11, docs/studies.md) through the FMUs.

A study is a grid of cases ``length [m] x speed [km/h] x K_s [N/m] x C_s
[N.s/m]`` on the half-sine bump (height h, distance d before it at t = 0):

- ``speed`` (figs. 6-8): speeds 5..40 km/h every 1 km/h, L in {3.7, 2, 1} m,
  K_s = 20000 N/m, C_s = 1649.03 N.s/m (the model defaults).
- ``damping`` (figs. 9-11): C_s 500..3000 N.s/m every 50, K_s in {2500,
  10000, 20000} N/m, 10 km/h on the city bump (L = 1 m, the figures'); the
  paper does not say which bump it used, so its findings are also decided on
  the other two lengths (3.7 and 2 m), on a coarser C_s grid (every 250 N.s/m:
  the extra lengths cost 66 cases, not 306).

Each case is co-simulated through the two FMUs (``qcfmu.cosim.master``) and
evaluated exactly by ``qcfmu.reference`` on the same grid; its communication and
output step is by default the one its accuracy allows
(:func:`qcfmu.core.parameters.study_step`: 2 ms for the linear car where the bump
changes slowly enough, v / L <= 15 km/h per m, else 1 ms; docs/numerics.md), recorded
in the row's ``comm_step``; the row holds the ride metrics of both (``ref_*``), see
:data:`qcfmu.metrics.METRIC_NAMES` and :func:`columns`, and the ISO 2631-1
figures of the head and of the seat surface (:data:`COMFORT_COLUMNS`).  The metrics are taken over the window from the wheel
meeting the bump (t0 = d/v) to the end of the run (3 s after it leaves the
bump); each row records it.

The cases run on :mod:`qcfmu.studies.runner` (in parallel, stored as they
finish, reused on a rerun).  :func:`run_study` runs a study (and, with the
unilateral tire, the same study again into ``unilateral/``) and draws its
figures; ``qcfmu paper`` is :mod:`qcfmu.studies.paper`.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from qcfmu import metrics
from qcfmu.comfort import check_sample_interval
from qcfmu.core.parameters import (
    AUTO_STEP,
    COARSE_STEP,
    COARSE_STEP_RATE,
    DEFAULT_STEP,
    SETTLE_TIME,
    SWITCHING_COST,
    UNILATERAL,
    ParameterError,
    car_parameters,
    car_spec,
    check_comm_step,
    check_speed_kmh,
    nonlinear_links,
    road_spec,
    static_tire_deflection,
    study_step,
)
from qcfmu.core.road import RoadSpec
from qcfmu.cosim.system import CAR_FMU, ROAD_FMU
from qcfmu.metrics import METRIC_NAMES, METRIC_UNITS
from qcfmu.studies.findings import evaluate
from qcfmu.studies.runner import Engine, RunSummary, file_digest, fmus_of
from qcfmu.studies.store import GAP_METRICS, KEY, STR_COLUMNS

STUDIES = ("speed", "damping")
#: The varied axes of each study (the others are fixed and part of its settings).
GRID_AXES = {"speed": ("length", "speed_kmh"), "damping": ("length", "K_s", "C_s")}
#: The ISO 2631-1 figures of a bump row: head and seat surface, with the ratios of its
#: section 6.3.3 (no health figures: one bump is not a day's exposure).
COMFORT_COLUMNS = (
    *(f"{k}_{body}" for body in "hb" for k in ("aw", "vdv", "mtvv", "mtvv_ratio", "vdv_ratio")),
    "comfort_h",
    "comfort_b",
)
#: The default C_s grid [N.s/m] of the damping study's other bump lengths (those after the
#: first), as the grid options write it.
OTHER_DAMPINGS_GRID = "500:3000:250"


def columns() -> list[str]:
    """CSV columns of a study row."""
    return [
        *KEY,
        *METRIC_NAMES,
        "contact_lost",
        "window_start",
        "window_end",
        "comm_step",
        *(f"ref_{m}" for m in METRIC_NAMES),
        "max_rel_gap",
        *COMFORT_COLUMNS,
    ]


def column_units(cols) -> dict[str, str]:
    """The unit of each study CSV column ("1": a number without unit; "text": words)."""

    known = {
        "length": "m",
        "speed_kmh": "km/h",
        "K_s": "N/m",
        "C_s": "N.s/m",
        "contact_lost": "1 (0 or 1: the wheel left the road)",
        "window_start": "s",
        "window_end": "s",
        "comm_step": "s",
        "max_rel_gap": "1",
        "comfort_h": "text",
        "comfort_b": "text",
        **METRIC_UNITS,
        **{f"ref_{k}": u for k, u in METRIC_UNITS.items()},
    }
    return {c: known.get(c, "") for c in cols}


def auto_step_words() -> str:
    """What ``comm_step = AUTO_STEP`` gives (:func:`~qcfmu.core.parameters.study_step`)."""
    return (
        f"{COARSE_STEP * 1e3:g} ms for the linear car on a bump or pothole with v / L <= "
        f"{COARSE_STEP_RATE:g} km/h per m, else {DEFAULT_STEP * 1e3:g} ms"
    )


@dataclass(frozen=True)
class StudyCase:
    """One case: the bump at one speed with one suspension; everything a worker needs."""

    study: str
    length: float  # m
    speed_kmh: float  # km/h
    K_s: float  # N/m
    C_s: float  # N.s/m
    height: float  # m
    distance: float  # m
    params: tuple  # ((name, value), ...) all 11 car parameters
    comm_step: float  # s
    car_fmu: str
    road_fmu: str
    #: ((name, value), ...) RoadSpec fields in place of the bump's: another profile (a
    #: measured one: profile, profile_file, interpolation; an obstacle), from the road options
    road_options: tuple = ()

    key_columns = KEY

    @property
    def key(self) -> tuple[float, float, float, float]:
        return (self.length, self.speed_kmh, self.K_s, self.C_s)

    def road(self):

        return RoadSpec.from_kmh(
            self.speed_kmh,
            **{
                "profile": "bump",
                "height": self.height,
                "length": self.length,
                "distance": self.distance,
                **dict(self.road_options),
            },
        )

    @property
    def cost(self) -> float:
        """Simulated time [s] / comm step, times :data:`SWITCHING_COST` with switching
        links: proportional to the run time."""
        v = self.speed_kmh / 3.6
        steps = ((self.distance + self.length) / v + SETTLE_TIME) / self.comm_step
        return steps * (SWITCHING_COST if nonlinear_links(dict(self.params)) else 1.0)

    def describe(self) -> str:
        return (
            f"L={self.length:g} m, v={self.speed_kmh:g} km/h, K_s={self.K_s:g} N/m, "
            f"C_s={self.C_s:g} N.s/m"
        )

    def evaluate(self) -> dict:
        return evaluate_case(self)


@dataclass(frozen=True)
class StudySpec:
    """A study's grid and fixed settings (lengths [m], speeds [km/h], K_s, C_s)."""

    name: str
    lengths: tuple
    speeds_kmh: tuple
    stiffnesses: tuple
    dampings: tuple
    height: float = 0.1
    distance: float = 1.0
    params: Mapping = field(default_factory=dict)  # fixed car parameters (all 11)
    comm_step: float | str = AUTO_STEP  # s, or AUTO_STEP: each case's study_step
    car_fmu: str = ""
    road_fmu: str = ""
    folder: str = ""  # where its files go, relative to the run's output folder
    road_options: tuple = ()  # ((name, value), ...) another road than the bump (StudyCase)
    #: The C_s grid of every length but the first (empty: the first's, ``dampings``).
    other_dampings: tuple = ()

    key_columns = KEY

    def columns(self) -> list[str]:
        return columns()

    def dampings_at(self, length: float) -> tuple:
        """The C_s grid on the bump of ``length``: ``dampings`` on the first length (the
        figures'), ``other_dampings`` (if any) on the others."""
        if length == self.lengths[0] or not self.other_dampings:
            return self.dampings
        return self.other_dampings

    @property
    def profile(self) -> str:
        return dict(self.road_options).get("profile", "bump")

    def step(self, speed_kmh: float, length: float, params: Mapping) -> float:
        """The communication step [s] of a case: ``comm_step``, or its study_step if auto."""
        if self.comm_step == AUTO_STEP:
            return study_step(self.profile, speed_kmh, length, params)
        return float(self.comm_step)

    def step_words(self) -> str:
        """The communication step in words: '1 ms', or the auto rule."""
        if self.comm_step != AUTO_STEP:
            return f"{float(self.comm_step) * 1e3:g} ms"
        return f"{auto_step_words()} (each row's comm_step; docs/numerics.md)"

    def cases(self) -> list[StudyCase]:
        out = []
        grid = [
            (L, v, k, c)
            for L in self.lengths
            for v, k, c in itertools.product(self.speeds_kmh, self.stiffnesses, self.dampings_at(L))
        ]
        for L, v, k, c in grid:
            p = dict(self.params, K_s=k, C_s=c)
            out.append(
                StudyCase(
                    self.name,
                    L,
                    v,
                    k,
                    c,
                    self.height,
                    self.distance,
                    tuple(sorted(p.items())),
                    self.step(v, L, p),
                    self.car_fmu,
                    self.road_fmu,
                    self.road_options,
                )
            )
        return out

    def _road_settings(self) -> dict:
        """The road options, and the measured profile's checksum (a changed file: new rows)."""
        out = dict(self.road_options)
        if out.get("profile_file"):
            out["profile_sha256"] = self.cases()[0].road().profile_sha256
        return out

    def settings(self) -> dict:
        """Everything fixed over the study: a stored row is reused only if these match."""
        axes = GRID_AXES[self.name]
        fixed = {
            "length": self.lengths,
            "speed_kmh": self.speeds_kmh,
            "K_s": self.stiffnesses,
            "C_s": self.dampings,
        }
        auto = self.comm_step == AUTO_STEP
        return {
            "study": self.name,
            "profile": self.profile,
            **({"road_options": self._road_settings()} if self.road_options else {}),
            "height_m": self.height,
            "distance_m": self.distance,
            "comm_step_s": self.step_words() if auto else self.comm_step,
            "output_step_s": "each row's comm_step" if auto else self.comm_step,
            "settle_time_s": SETTLE_TIME,
            "metric_window": "from t0 = distance/speed (wheel meets the bump) to the end of "
            "the run (3 s after it leaves the bump)",
            "fixed": {k: list(v) for k, v in fixed.items() if k not in axes},
            "car_parameters": {k: v for k, v in sorted(self.params.items()) if k not in axes},
            "columns": columns(),
            "units": column_units(columns()),
            "text_columns": [c for c in columns() if c in STR_COLUMNS],
            "fmu_sha256": {"car": file_digest(self.car_fmu), "road": file_digest(self.road_fmu)},
        }


def make_spec(
    name: str,
    lengths,
    speeds_kmh,
    stiffnesses=None,
    dampings=None,
    height: float = 0.1,
    distance: float = 1.0,
    params: Mapping | None = None,
    comm_step: float | str = AUTO_STEP,
    car_fmu=None,
    road_fmu=None,
    road_options: Mapping | None = None,
    other_dampings=(),
) -> StudySpec:
    """A checked StudySpec; for ``speed`` K_s/C_s default to ``params`` (the model defaults).

    ``road_options``: RoadSpec fields in place of the bump's (e.g. ``profile="profile",
    profile_file=...`` or ``profile="hump"``); checked on the first case.  A measured
    profile has one length, its samples' extent, in place of ``lengths``; the obstacles
    take ``lengths`` and ``height`` as the bump does.
    ``other_dampings``: the damping study's C_s grid on every length but the first (empty:
    the same grid on every length).  ``comm_step``: a step [s], or AUTO_STEP (each case's
    :func:`~qcfmu.core.parameters.study_step`).
    """

    if name not in STUDIES:
        raise ParameterError(f"study {name!r} is unknown; allowed: {', '.join(STUDIES)}")
    params = dict(params or {})
    for axis in ("K_s", "C_s"):
        if name == "damping" and axis in params:
            raise ParameterError(
                f"--param {axis} is a grid variable of the damping study; "
                f"set it with --{'stiffnesses' if axis == 'K_s' else 'dampings'}"
            )
    p = car_parameters(params)
    if stiffnesses is None:
        stiffnesses = (p["K_s"],)
    if dampings is None:
        dampings = (p["C_s"],)
    if comm_step != AUTO_STEP:
        comm_step = check_comm_step(comm_step)
    check_sample_interval(COARSE_STEP if comm_step == AUTO_STEP else comm_step)  # aw_h, vdv_h
    if dict(road_options or {}).get("profile") == "profile":  # one length: the samples'
        lengths = (RoadSpec(**{"height": height, **dict(road_options or {})}).length,)
    spec = StudySpec(
        name,
        tuple(road_spec("length").check(x) for x in lengths),
        tuple(check_speed_kmh(x) for x in speeds_kmh),
        tuple(car_spec("K_s").check(x) for x in stiffnesses),
        tuple(car_spec("C_s").check(x) for x in dampings),
        road_spec("height").check(height),
        road_spec("distance").check(distance),
        p,
        comm_step,
        str(car_fmu or CAR_FMU),
        str(road_fmu or ROAD_FMU),
        road_options=tuple(sorted((road_options or {}).items())),
        other_dampings=tuple(car_spec("C_s").check(x) for x in other_dampings),
    )
    for c in spec.cases()[:1]:
        c.road()  # a bad combination raises here, before any work
    return spec


# --------------------------------------------------------------- one case


def simulate_case(case: StudyCase):
    """The co-simulation of one case (a separate function so tests can replace it)."""
    from qcfmu.cosim import master as cosim  # heavy: fmpy

    return cosim.simulate(
        case.road(), dict(case.params), comm_step=case.comm_step, fmus=fmus_of(case)
    )


def evaluate_case(case: StudyCase) -> dict:
    """Co-simulate one case and evaluate it exactly: the row of the study CSV."""
    from qcfmu import reference  # heavy: scipy

    sim = simulate_case(case)
    ref = reference.solve(case.road(), sim.time, dict(case.params))
    ms, mr = metrics.ride_metrics(sim), metrics.ride_metrics(ref, comfort=False)
    row = {"length": case.length, "speed_kmh": case.speed_kmh, "K_s": case.K_s, "C_s": case.C_s}
    row.update({k: ms[k] for k in (*METRIC_NAMES, "window_start", "window_end")})
    row["comm_step"] = case.comm_step
    row["contact_lost"] = int(ms["contact_lost"])
    row.update({f"ref_{k}": mr[k] for k in METRIC_NAMES})
    row["max_rel_gap"] = max(metrics.relative_gap(ms[k], mr[k]) for k in GAP_METRICS)
    row.update({k: ms[k] for k in COMFORT_COLUMNS})
    return row


# -------------------------------------------------------------- validation


class ValidationTask:
    """The validation (:class:`qcfmu.validate.Validation`) into ``out_dir`` as side tasks
    of a run: one task per case (:meth:`parts`, run on the pool), the report gathered here
    (:meth:`gather`); if it cannot start or finish, the report is a
    :class:`ValidationFailed` saying why."""

    def __init__(self, out_dir: str, quick: bool, car_fmu: str, road_fmu: str):
        self.out_dir, self.quick = out_dir, quick
        self.fmus = {"car_fmu": car_fmu, "road_fmu": road_fmu}
        self._validation = None
        self._error = ""

    def describe(self) -> str:
        return "validation"

    def parts(self) -> list:
        """The validation's cases as tasks (none if it cannot start: :meth:`gather` says why)."""
        from qcfmu import validate  # heavy: fmpy, scipy

        try:
            v = validate.Validation(self.out_dir, self.quick, **self.fmus)
            self._validation = v.__enter__()
            return v.tasks()
        except Exception as exc:  # as data: the report says why
            self._error = f"{type(exc).__name__}: {exc}"
            return []

    def gather(self, outcomes):
        """The report of the parts' outcomes (in :meth:`parts`' order)."""
        v, self._validation = self._validation, None
        if v is None:
            return ValidationFailed(self._error)
        try:
            with v:
                return v.gather(outcomes)
        except Exception as exc:  # as data: the report says why
            return ValidationFailed(f"{type(exc).__name__}: {exc}")


@dataclass
class ValidationFailed:
    """The validation could not run (e.g. an FMU error); ``message`` says why."""

    message: str
    passed: bool = False
    results: tuple = ()
    files: tuple = ()

    def text(self) -> str:
        return f"validation could not run: {self.message}"


# ------------------------------------------------------------- a study run


def variant(spec: StudySpec, options: Mapping, folder: str) -> StudySpec:
    """The same study with the car ``options`` set (e.g. other links), into
    ``<spec's folder>/<folder>``."""
    return dataclasses.replace(
        spec,
        params=car_parameters(dict(spec.params, **options)),
        folder=str(Path(spec.folder) / folder) if spec.folder else folder,
    )


def unilateral(spec: StudySpec) -> StudySpec:
    """The same study with the unilateral tire, into ``<folder>/unilateral``."""
    return variant(spec, {"tire_contact": UNILATERAL}, "unilateral")


@dataclass
class BumpRun:
    """A finished run of bump studies: its rows, figures and findings."""

    specs: list
    summary: RunSummary
    out: Path
    unilateral: list = field(default_factory=list)  # the same studies, unilateral tire
    files: list = field(default_factory=list)

    def rows(self, tire: str = "linear") -> dict:
        specs = self.specs if tire == "linear" else self.unilateral
        return {s.name: self.summary.rows(s) for s in specs}

    def findings(self):
        rows = self.rows()
        damping = next((s for s in self.specs if s.name == "damping"), None)
        return evaluate(rows.get("speed"), rows.get("damping"), damping and damping.params)

    def lines(self) -> list[str]:
        """What a run tells the user: its rows and the findings they decide."""
        out = [self.summary.line(s) for s in self.specs + self.unilateral]
        for f in self.findings():
            out.append(
                f"finding {f.number} ({f.figure}{', ' + f.condition if f.condition else ''}): "
                f"{f.verdict.upper()} - {f.claim}"
            )
            out += [f"    {n}" for n in f.numbers]
        return out


def with_tire_models(specs: Sequence[StudySpec], tire_models: bool = False) -> list[StudySpec]:
    """The studies to run: ``specs`` and, with ``tire_models``, each with the unilateral tire."""
    return list(specs) + ([unilateral(s) for s in specs] if tire_models else [])


def finish(specs: Sequence[StudySpec], summary: RunSummary, out: Path, tire_models: bool = False):
    """The figures of finished bump studies (the unilateral tire's dashed, with
    ``tire_models``, and ``tire_models.md``): a :class:`BumpRun`."""
    from qcfmu.studies.report import write_tire_models  # heavy: matplotlib

    specs = list(specs)
    uspecs = [unilateral(s) for s in specs] if tire_models else []
    res = BumpRun(specs, summary, Path(out), uspecs)
    for group, compare in ((uspecs, None), (specs, res.rows("unilateral") if uspecs else None)):
        for s in group:
            rows = figure_rows(s, summary.rows(s))
            compare_rows = figure_rows(s, (compare or {}).get(s.name))
            res.files += draw_figures(s, rows, res.out / s.folder, compare_rows)
    if uspecs:
        res.files.append(write_tire_models(res.out, res.rows(), res.rows("unilateral")))
    return res


def run_study(specs: Sequence[StudySpec], out_dir, tire_models: bool = False, **engine) -> BumpRun:
    """Run bump studies into ``out_dir`` (see :func:`with_tire_models`; ``engine``: the
    options of :class:`~qcfmu.studies.runner.Engine`) and draw their figures."""
    with Engine(
        out_dir, fmus=fmus_of(specs[0]), desc="+".join(s.name for s in specs), **engine
    ) as e:
        summary = e.run(with_tire_models(specs, tire_models))
        return finish(specs, summary, e.out, tire_models)


def draw_figures(spec: StudySpec, rows, folder: Path, compare_rows=None, **kw) -> list[Path]:
    """The figures of a bump study's ``rows`` into ``folder`` (figures.study_figures with the
    rows' window, the car's static tire deflection and parameters; ``kw``: its options)."""
    from qcfmu.studies.figures import study_figures  # heavy: matplotlib

    return study_figures(
        spec.name,
        rows,
        folder,
        note=window_note(rows),
        static_deflection=static_tire_deflection(car_parameters(spec.params)),
        compare_rows=compare_rows,
        params=spec.params,
        **kw,
    )


def figure_rows(spec: StudySpec, rows):
    """The rows a study's figures draw: the damping study's on its first bump length (the
    paper's figs. 9-11 are one length's), every row of the speed study."""
    if rows is None or spec.name != "damping":
        return rows
    return [r for r in rows if r["length"] == spec.lengths[0]]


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

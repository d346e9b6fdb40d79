"""``qcfmu study hardware``: the paper's speed study again, with real suspension hardware.

The speed study (figs. 6-8, :mod:`qcfmu.studies.cases`) runs twice in one batch on the
studies' runner (:class:`~qcfmu.studies.runner.Engine`: parallel, stored as cases finish,
resumed on a rerun): with the car as given (by default the paper's linear links) into
``OUT/speed.csv``, and with the bilinear damper and the bump stops of docs/hardware.md
(:data:`HARDWARE`, their parameters at the defaults there unless ``--param`` changes them)
into ``OUT/hardware/speed.csv``.  Every row holds the co-simulation through the FMUs and
the exact reference (for the hardware, :mod:`qcfmu.reference_links`).

:func:`section` states how much each of the paper's findings changes (the verdicts of
:mod:`qcfmu.studies.findings` on both runs side by side, with the numbers that decide
them), how much the headline metrics change (per bump length, the range over the speeds,
and the largest change), where the suspension meets a stop and where the wheel and the
occupant leave the road and the seat.  ``OUT/hardware.md`` holds it, ``qcfmu paper
--hardware`` puts it into ``report.md``; the figures are ``OUT/fig06-08.png`` (the car as
given) and ``OUT/hardware/fig06-08.png`` (the hardware, the car as given dashed).

The damping study is not rerun: with the bilinear damper C_s is not used (the damper
follows its own slopes), so figs. 9-11's axis has no meaning there.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from qcfmu.core.parameters import (
    BILINEAR,
    LINK_PARAMETERS,
    ON,
    ParameterError,
    car_parameters,
    static_tire_deflection,
)
from qcfmu.metrics import LINK_METRICS
from qcfmu.results import write_atomic
from qcfmu.studies.cases import StudySpec, variant, window_note
from qcfmu.studies.findings import evaluate
from qcfmu.studies.runner import Engine, RunSummary, study_id

#: The car options the hardware run sets (docs/hardware.md): the real damper and the stops.
HARDWARE = {"damper": BILINEAR, "bump_stops": ON}
#: Where the hardware run's files go, in the output folder.
FOLDER = "hardware"
#: The metrics whose changes the report states.
METRICS = (
    "rms_a_h",
    "max_abs_tire_deflection",
    "max_abs_z_h",
    "max_abs_suspension_travel",
    "min_tire_force",
    "contact_lost_s",
    *LINK_METRICS,
)


def hardware(spec: StudySpec) -> StudySpec:
    """The speed study ``spec`` with the real damper and stops, into ``<folder>/hardware``.

    ParameterError if ``spec`` is not a speed study or already sets ``damper`` or
    ``bump_stops`` (the hardware study compares the car without them with the car with
    them)."""
    if spec.name != "speed":
        raise ParameterError(f"the hardware study reruns the speed study, not {spec.name!r}")
    paper = car_parameters()
    for option in HARDWARE:
        if spec.params.get(option, paper[option]) != paper[option]:
            raise ParameterError(
                f"--param {option}: the hardware study sets {', '.join(HARDWARE)} itself "
                f"(the paper's car against the real hardware); set the links' parameters "
                f"instead ({', '.join(s.name for s in LINK_PARAMETERS)})"
            )
    return variant(spec, HARDWARE, FOLDER)


@dataclass
class HardwareRun:
    """A finished hardware study: its two speed studies' rows, figures and report."""

    spec: StudySpec  # the car as given
    summary: RunSummary
    out: Path
    files: list = field(default_factory=list)

    @property
    def hardware_spec(self) -> StudySpec:
        return hardware(self.spec)

    def rows(self) -> list[dict]:
        return self.summary.rows(self.spec)

    def hardware_rows(self) -> list[dict]:
        return self.summary.rows(self.hardware_spec)

    def labels(self) -> tuple[str, str]:
        """The words of the two cars (the table columns): their links ('bilinear damper,
        bump stops'), or 'the paper's linear car'."""
        from qcfmu.plots import links_words  # heavy: matplotlib

        cars = (self.spec.params, self.hardware_spec.params)
        return tuple(links_words(p) or "the paper's linear car" for p in cars)

    def findings(self) -> tuple[list, list]:
        """The speed study's findings on either car."""
        return evaluate(self.rows()), evaluate(self.hardware_rows())

    def lines(self) -> list[str]:
        """What the run tells the user: its rows and each finding's verdict on either car."""
        out = [self.summary.line(self.spec), self.summary.line(self.hardware_spec)]
        base, other = self.labels()
        for a, b in zip(*self.findings()):
            out.append(
                f"finding {a.number} ({a.figure}): {base}: {a.verdict.upper()}; "
                f"{other}: {b.verdict.upper()} - {a.claim}"
            )
        return out


def run_hardware(spec: StudySpec, out_dir, **engine) -> HardwareRun:
    """Run the hardware study of the speed study ``spec`` into ``out_dir`` (``engine``:
    the options of :class:`~qcfmu.studies.runner.Engine`), draw and write its report."""
    other = hardware(spec)  # a bad spec is refused before the folder is taken
    fmus = {"car": spec.car_fmu, "road": spec.road_fmu}
    with Engine(out_dir, fmus=fmus, desc="hardware", **engine) as e:
        summary = e.run([spec, other])
        return finish(spec, summary, e.out)


def finish(spec: StudySpec, summary: RunSummary, out: Path, base_figures: bool = True):
    """The figures and ``hardware.md`` of a finished hardware study: a :class:`HardwareRun`
    (``base_figures``: also draw the car as given, which ``qcfmu paper`` draws itself)."""
    from qcfmu.studies.figures import study_figures  # heavy: matplotlib

    run = HardwareRun(spec, summary, Path(out))
    base, other = run.rows(), run.hardware_rows()
    drawn = [(spec, base, None)] if base_figures else []
    for s, rows, compare in [*drawn, (run.hardware_spec, other, base)]:
        run.files += study_figures(
            "speed",
            rows,
            run.out / s.folder,
            note=window_note(rows),
            static_deflection=static_tire_deflection(car_parameters(s.params)),
            compare_rows=compare,
            params=s.params,
            compare_label=f"{run.labels()[0]}, exact reference",
        )
    text = "\n".join(section(run, run.out))
    run.files.append(write_atomic(run.out / "hardware.md", text + "\n"))
    return run


def section(run: HardwareRun, out_dir) -> list[str]:
    """The hardware study's section of a report (Markdown lines; figures relative to
    ``out_dir``)."""
    from qcfmu.studies.liftoff import change_ranges, contact_lines, model_change_lines  # heavy
    from qcfmu.studies.report import findings_side_by_side  # heavy: matplotlib

    base_rows, hw_rows = run.rows(), run.hardware_rows()
    base, other = run.labels()
    p = car_parameters(run.hardware_spec.params)
    links = ", ".join(f"{s.name} = {p[s.name]:g} {s.unit}".rstrip() for s in LINK_PARAMETERS)
    folder = (run.out / run.hardware_spec.folder).relative_to(out_dir)
    ids = [study_id(s) for s in (run.spec, run.hardware_spec)]
    computed = sum(run.summary.computed[i] for i in ids)
    reused = sum(run.summary.reused[i] for i in ids)
    lines = [
        "## Real suspension hardware: the speed study with a bilinear damper and bump stops",
        "",
        f"The speed study (figs. 6-8) again with the real damper and stops of "
        f"docs/hardware.md ({base} → {other}; {links}), {len(hw_rows)} cases through the "
        f"FMUs, each checked against the exact reference (`qcfmu.reference_links`).  "
        f"Cases of the two studies: {computed} computed, {reused} reused (wall time of the "
        f"whole run {run.summary.wall_s:.0f} s, {run.summary.backend}, "
        f"{run.summary.workers} worker(s)).",
        "",
        "### The paper's findings on either car",
        "",
    ]
    if not (base_rows and hw_rows):
        return lines + ["No rows: every case failed (see the failures files).", ""]
    lines += findings_side_by_side({"speed": base_rows}, {"speed": hw_rows}, (base, other))
    lines.append("")
    for a, b in zip(*run.findings()):
        change = "unchanged" if a.verdict == b.verdict else "changes"
        lines += [f"Finding {a.number} ({a.verdict} → {b.verdict}: {change}):", ""]
        lines += [f"- {base}: {n}" for n in a.numbers]
        lines += [f"- {other}: {n}" for n in b.numbers]
        lines.append("")
    lines += [
        "### How much the headline metrics change",
        "",
        f"Relative change {other} against {base}, exact reference values, the range over "
        f"the speeds of each bump (contact times: in ms):",
        "",
        *change_ranges("speed", base_rows, hw_rows, METRICS),
        "",
        "The largest change of each metric over the grid:",
        "",
        *model_change_lines("speed", base_rows, hw_rows, (base, other), METRICS),
        "",
        "### Stops, wheel and seat",
        "",
    ]
    for kind in ("stops", "tire", "seat"):
        lines += [f"**{other}**", ""] + contact_lines("speed", hw_rows, kind, p) + [""]
        if kind != "stops":
            params = car_parameters(run.spec.params)
            lines += [f"**{base}**", ""] + contact_lines("speed", base_rows, kind, params)
            lines.append("")
    lines += [
        f"Figures ({other}: markers and lines; {base}: dashed):",
        "",
        *(f"![fig{n:02d}]({(folder / f'fig{n:02d}.png').as_posix()})" for n in (6, 7, 8)),
        "",
    ]
    return lines

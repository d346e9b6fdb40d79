"""``qcfmu paper``: every study of the report on one pool of workers, and ``report.md``.

One :class:`~qcfmu.studies.runner.Engine` (one folder lock, one pool, one
progress bar) runs the speed and damping studies (figs. 6-11, and again with
the unilateral tire when asked), the ISO 8608 roughness study, the control
study and the validation as one batch, so no core waits for a section to end:
the bump studies' cases and the validation's start first (longest first), and
their figures are drawn here while the workers go on with the rest (longest
first); the optimisation's generations then run on the same pool.  Each study returns its report section; this module puts them in order
into ``report.md``: the bump studies' sections (:mod:`qcfmu.studies.report`),
the hardware study's (with ``--hardware``), the roughness study's, the control study's,
the optimisation's, the files and the time each section took (its wall and CPU time,
:class:`~qcfmu.studies.runner.Sections`, also printed).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from qcfmu.cosim.system import CONTROLLER_FMU
from qcfmu.results import write_atomic
from qcfmu.studies import cases, control, hardware, roughness
from qcfmu.studies.runner import Engine, Sections, fmus_of, study_id

#: The sections of ``qcfmu paper`` whose time report.md gives, in this order.
SECTIONS = ("cases", "validation", "roughness", "control", "optimisation", "figures", "report")


@dataclass
class Paper:
    """What ``qcfmu paper`` runs: each part None (or empty) when it is left out."""

    specs: Sequence  # the speed and damping StudySpecs
    roughness: object = None  # a RoughnessSpec (folder "roughness")
    control: Sequence = ()  # the control study's grid (ControlCase, ...)
    optimize: object = None  # the optimisation's Setup
    validation: str | None = "full"  # "full", "quick" or None
    tire_models: bool = False  # the bump studies again with the unilateral tire
    command: str = "qcfmu paper"
    hardware: bool = False  # the speed study again with the real damper and stops


@dataclass
class PaperResult:
    """A finished ``qcfmu paper``: the report, what each part gave, what to print."""

    report: Path
    bump: cases.BumpRun
    ok: bool
    lines: list = field(default_factory=list)


def time_section(sections: Sections) -> str:
    """report.md's table of the wall and CPU time of each section (:data:`SECTIONS`)."""
    return "\n".join(
        [
            "## Time",
            "",
            "Wall and CPU time of each section of this run. The cases, the validation, the "
            "roughness and the control study share one pool of workers, the longest first: "
            "each one's wall time runs from the start of that batch to the end of its last "
            "case, its CPU time is that of its cases (the workers' start-up is in none). The "
            "figures, the optimisation and the report follow in turn; their CPU time includes "
            "that of the cases they ran on the workers. The total is the whole run from the "
            "start of the engine.",
            "",
            *sections.table(SECTIONS),
        ]
    )


def run_paper(paper: Paper, out_dir: str | Path, **engine) -> PaperResult:
    """Run ``paper`` into ``out_dir`` (``engine``: the options of :class:`Engine`)."""
    from qcfmu.studies import optimize as opt  # heavy: pymoo
    from qcfmu.studies.optimize_report import paper_section  # heavy: matplotlib
    from qcfmu.studies.report import bump_report, files_section  # heavy: matplotlib

    first = paper.specs[0]
    fmus = fmus_of(first)
    loaded = {**fmus, "controller": CONTROLLER_FMU} if paper.control else fmus
    with Engine(out_dir, fmus=loaded, desc="paper", **engine) as e:
        out, timed = e.out, e.sections.time
        side = []
        if paper.validation:
            side.append(
                cases.ValidationTask(
                    str(out / "validation"), paper.validation == "quick", *fmus.values()
                )
            )
        specs = cases.with_tire_models(paper.specs, paper.tire_models)

        def bump_figures(summary):
            with timed("figures"):
                return cases.finish(paper.specs, summary, out, paper.tire_models)

        then = [([study_id(s) for s in specs], bump_figures)]
        speed = next((s for s in paper.specs if s.name == "speed"), None)
        if paper.hardware and speed is not None:
            specs.append(hardware.hardware(speed))
        bump_ids = [study_id(s) for s in specs]
        if paper.roughness is not None:
            specs.append(paper.roughness)
        cspec = control.ControlSpec(tuple(paper.control), "control") if paper.control else None
        summary = e.run(specs + ([cspec] if cspec else []), side, then)
        e.sections.shared(
            summary,
            {
                "cases": bump_ids,
                "validation": [t.describe() for t in side] or ["validation"],
                "roughness": [study_id(paper.roughness)] if paper.roughness else [],
                "control": [study_id(cspec)] if cspec else [],
            },
        )
        sections, lines = [], []
        bump = summary.then[0]
        with timed("report"):
            urows = bump.rows("unilateral") if paper.tire_models else None
            sections.append(bump_report(out, paper.specs, summary, paper.command, urows))
            lines += bump.lines()
        if paper.hardware and speed is not None:
            with timed("figures"):
                hres = hardware.finish(speed, summary, out, base_figures=False)
            with timed("report"):
                sections.append("\n".join(hardware.section(hres, out)))
                lines += hres.lines()[1:]
                bump.files += hres.files
        if paper.roughness is not None:
            with timed("figures"):
                res = roughness.finish(paper.roughness, summary, out)
            with timed("report"):
                sections.append(roughness.paper_section(res, out))
                lines.append(summary.line(paper.roughness))
                bump.files.append(Path(res["figure"]))
        if cspec is not None:
            with timed("figures"):
                res = control.finish(cspec, summary, out)
            with timed("report"):
                sections.append(control.markdown(res, out))
                lines.append(f"control: {res['computed']} runs computed, {res['reused']} reused")
                bump.files += [Path(f) for f in res["figures"]]
        if paper.optimize is not None:
            with timed("optimisation"):
                ores = opt.run_on(e, paper.optimize, "optimize")
            with timed("report"):
                sections.append(paper_section(ores))
                bump.files.append(ores.out / "report.md")
        else:
            e.sections.leave_out("optimisation")
        with timed("report"):
            sections.append(files_section(e.stores.values(), out))
        sections.append(time_section(e.sections))
        report = write_atomic(out / "report.md", "\n\n".join(s.strip() for s in sections) + "\n")
        timing = e.sections.lines(SECTIONS)
    if summary.validation is not None:
        passed = "PASSED" if summary.validation.passed else "FAILED"
        lines.append(f"validation: {passed} ({out / 'validation'})")
    lines += [f"wrote {f}" for f in bump.files if f.suffix in (".png", ".md")]
    lines.append(f"wrote {report}")
    lines.append(
        f"{sum(summary.computed.values())} cases + "
        f"{'validation' if paper.validation else 'no validation'} in {summary.wall_s:.1f} s "
        f"({summary.backend}, {summary.workers} worker(s))"
    )
    lines += timing
    return PaperResult(report, bump, summary.ok, lines)

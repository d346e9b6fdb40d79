"""``qcfmu paper``: every study of the report on one pool of workers, and ``report.md``.

One :class:`~qcfmu.studies.runner.Engine` (one folder lock, one pool, one
progress bar) runs the speed and damping studies (figs. 6-11, and again with
the unilateral tire when asked), the ISO 8608 roughness study, the control
study and the validation as one batch, the longest first, so no core waits
for a section to end; the optimisation's generations then run on the same
pool.  Each study returns its report section; this module puts them in order
into ``report.md``: the bump studies' sections (:mod:`qcfmu.studies.report`),
the hardware study's (with ``--hardware``), the roughness study's, the control study's,
the optimisation's and the files.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from qcfmu.cosim.system import CONTROLLER_FMU
from qcfmu.results import write_atomic
from qcfmu.studies import cases, control, hardware, roughness
from qcfmu.studies.runner import Engine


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


def run_paper(paper: Paper, out_dir: str | Path, **engine) -> PaperResult:
    """Run ``paper`` into ``out_dir`` (``engine``: the options of :class:`Engine`)."""
    from qcfmu.studies import optimize as opt  # heavy: pymoo
    from qcfmu.studies.optimize_report import paper_section  # heavy: matplotlib
    from qcfmu.studies.report import bump_report, files_section  # heavy: matplotlib

    first = paper.specs[0]
    fmus = {"car": first.car_fmu, "road": first.road_fmu}
    loaded = {**fmus, "controller": CONTROLLER_FMU} if paper.control else fmus
    with Engine(out_dir, fmus=loaded, desc="paper", **engine) as e:
        out = e.out
        side = []
        if paper.validation:
            side.append(
                cases.ValidationTask(
                    str(out / "validation"), paper.validation == "quick", *fmus.values()
                )
            )
        specs = cases.with_tire_models(paper.specs, paper.tire_models)
        speed = next((s for s in paper.specs if s.name == "speed"), None)
        if paper.hardware and speed is not None:
            specs.append(hardware.hardware(speed))
        if paper.roughness is not None:
            specs.append(paper.roughness)
        cspec = control.ControlSpec(tuple(paper.control), "control") if paper.control else None
        summary = e.run(specs + ([cspec] if cspec else []), side)
        bump = cases.finish(paper.specs, summary, out, paper.tire_models)
        urows = bump.rows("unilateral") if paper.tire_models else None
        sections = [bump_report(out, paper.specs, summary, paper.command, urows)]
        lines = bump.lines()
        if paper.hardware and speed is not None:
            hres = hardware.finish(speed, summary, out, base_figures=False)
            sections.append("\n".join(hardware.section(hres, out)))
            lines += hres.lines()[1:]
            bump.files += hres.files
        if paper.roughness is not None:
            res = roughness.finish(paper.roughness, summary, out)
            sections.append(roughness.paper_section(res, out))
            lines.append(summary.line(paper.roughness))
            bump.files.append(Path(res["figure"]))
        if cspec is not None:
            res = control.finish(cspec, summary, out)
            sections.append(control.markdown(res, out))
            lines.append(f"control: {res['computed']} runs computed, {res['reused']} reused")
            bump.files += [Path(f) for f in res["figures"]]
        if paper.optimize is not None:
            ores = opt.run_on(e, paper.optimize, "optimize")
            sections.append(paper_section(ores))
            bump.files.append(ores.out / "report.md")
        sections.append(files_section(e.stores.values(), out))
    report = write_atomic(out / "report.md", "\n\n".join(s.strip() for s in sections) + "\n")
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
    return PaperResult(report, bump, summary.ok, lines)

"""Verification of ``qcfmu optimize``: the GA front against the exact front of a dense grid.

Two variables (K_s in [2500, 40000] N/m, C_s in [500, 4000] N·s/m), the city
bump (0.1 m x 1 m) at 40 km/h (where the wheel leaves the road for every
design, so no lift-off constraint), the default three objectives:

1. NSGA-II through the FMUs (:func:`qcfmu.studies.optimize.optimize`, engine
   fmpy), communication step 0.5 ms, metrics on the 1 ms output grid;
2. a ``grid x grid`` grid of the same box evaluated by the exact reference
   (:mod:`qcfmu.reference`) on the same 1 ms grid; its non-dominated
   designs are the grid's exact front;
3. the hypervolume of both fronts (pymoo's indicator), the objectives scaled
   to [0, 1] by the ideal and nadir points of the grid's front, reference
   point 1.1 in each: the GA's must lie within 1 % of the grid's;
4. every GA front design re-evaluated by the reference: its co-simulated
   objectives must match to 1e-6 relative.

At the default 1 ms communication step the co-simulated RMS tire deflection
at 40 km/h is within about 2.3e-6 of the exact one; the co-simulation's
error falls as the step cubed, so at 0.5 ms it is within about 3e-7.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np

from qcfmu.studies.executor import check_workers
from qcfmu.studies.optimize import (
    MATCH_TOL,
    Runner,
    Setup,
    Variable,
    bump_case,
    hypervolume,
    optimize,
    pareto_front,
    write_csv,
)

HV_TOL = 0.01


def verification_setup(
    pop: int = 40,
    generations: int = 25,
    seed: int = 1,
    comm_step: float = 5e-4,
    output_every: int = 2,
) -> Setup:
    return Setup(
        [Variable("K_s", 2500.0, 40000.0), Variable("C_s", 500.0, 4000.0)],
        no_liftoff=False,
        cases=[bump_case(40.0, liftoff_allowed=True)],
        engine="fmpy",
        pop_size=pop,
        generations=generations,
        seed=seed,
        comm_step=comm_step,
        output_every=output_every,
    )


def grid_rows(setup: Setup, n: int, runner: Runner, progress: bool = True) -> list[dict]:
    """The n x n grid of the variables' box, evaluated by the exact reference."""
    from tqdm import tqdm  # heavy: tqdm

    ref = Setup(
        setup.variables,
        objectives=setup.objectives,
        no_liftoff=setup.no_liftoff,
        cases=setup.cases,
        engine="reference",
        pop_size=setup.pop_size,
        generations=setup.generations,
        seed=setup.seed,
        params={k: v for k, v in setup.params.items() if k not in setup.names},
        comm_step=setup.comm_step,
        car_fmu=setup.car_fmu,
        road_fmu=setup.road_fmu,
        output_every=setup.output_every,
    )
    axes = [np.linspace(v.lo, v.hi, n) for v in setup.variables]
    X = np.array(np.meshgrid(*axes, indexing="ij")).reshape(len(axes), -1).T
    tasks = [ref.task(i, x) for i, x in enumerate(X)]
    rows: list = [None] * len(tasks)
    with tqdm(
        total=len(tasks), desc="grid (reference)", unit="design", disable=not progress
    ) as bar:
        for t, res in runner.run(tasks):
            rows[t.index] = ref.row(t.index, 0, "grid", t.x, res)
            bar.update(1)
    return rows


def verify(
    out_dir: str | Path,
    grid: int = 40,
    pop: int = 40,
    generations: int = 25,
    seed: int = 1,
    workers: int | None = None,
    progress: bool = True,
    restart: bool = False,
) -> dict:
    """Run the comparison into ``out_dir``; returns (and writes verification.json) the numbers."""

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    setup = verification_setup(pop, generations, seed)
    t0 = time.perf_counter()
    res = optimize(setup, out / "ga", workers=workers, progress=progress, restart=restart)
    t_ga = time.perf_counter() - t0
    runner = Runner(setup, check_workers(workers))
    try:
        t0 = time.perf_counter()
        rows = grid_rows(setup, grid, runner, progress)
        t_grid = time.perf_counter() - t0
    finally:
        runner.close()
    obj = list(setup.objectives)
    write_csv(out / "grid.csv", [*setup.names, *obj], rows)
    gfront = pareto_front(rows, obj)
    Fg = np.array([[r[o] for o in obj] for r in gfront])
    Fa = np.array([[r[o] for o in obj] for r in res.front])
    ideal, nadir = Fg.min(axis=0), Fg.max(axis=0)
    hv_grid = hypervolume(Fg, ideal, nadir)
    hv_ga = hypervolume(Fa, ideal, nadir)
    rel = (hv_ga - hv_grid) / hv_grid
    out_numbers = {
        "grid": f"{grid} x {grid}",
        "grid_front_points": len(gfront),
        "ga_evaluations": len(res.rows),
        "ga_front_points": len(res.front),
        "population": pop,
        "generations": res.generations_done,
        "seed": seed,
        "hypervolume_grid": hv_grid,
        "hypervolume_ga": hv_ga,
        "hypervolume_rel_diff": rel,
        "hypervolume_ok": bool(abs(rel) <= HV_TOL),
        "max_rel_gap_ga_front_vs_reference": res.max_gap,
        "gap_ok": bool(res.max_gap <= MATCH_TOL),
        "comm_step_s": setup.comm_step,
        "output_step_s": setup.comm_step * setup.output_every,
        "ga_wall_s": t_ga,
        "grid_wall_s": t_grid,
        "knee": {k: res.knee[k] for k in (*setup.names, *obj)} if res.knee else None,
    }
    (out / "verification.json").write_text(json.dumps(out_numbers, indent=2) + "\n")
    _figure(out / "verification.png", obj, rows, gfront, res.front)
    return out_numbers


def _figure(path: Path, obj, rows, gfront, front) -> Path:
    import matplotlib  # heavy: matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # heavy: matplotlib

    pairs = [(i, j) for i in range(len(obj)) for j in range(i + 1, len(obj))]
    fig, axes = plt.subplots(1, len(pairs), figsize=(4.6 * len(pairs), 4.0), squeeze=False)
    for ax, (i, j) in zip(axes[0], pairs):
        ok = [r for r in rows if math.isfinite(r[obj[i]])]
        ax.plot(
            [r[obj[i]] for r in ok],
            [r[obj[j]] for r in ok],
            ".",
            color="0.75",
            ms=2,
            label="grid (reference)",
        )
        ax.plot(
            [r[obj[i]] for r in gfront],
            [r[obj[j]] for r in gfront],
            "o",
            ms=5,
            mfc="none",
            color="k",
            label="grid front (exact)",
        )
        ax.plot(
            [r[obj[i]] for r in front],
            [r[obj[j]] for r in front],
            "o",
            ms=3,
            color="tab:red",
            label="NSGA-II front (FMUs)",
        )
        ax.set_xlabel(obj[i])
        ax.set_ylabel(obj[j])
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=7)
    fig.suptitle(
        "GA front through the FMUs against the exact front of the grid "
        "(K_s, C_s; city bump at 40 km/h)",
        fontsize=9.5,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def markdown(n: dict) -> str:
    return "\n".join(
        [
            f"- grid {n['grid']} by the exact reference: {n['grid_front_points']} front points; "
            f"NSGA-II through the FMUs: {n['ga_evaluations']} evaluations (population "
            f"{n['population']}, {n['generations']} generations, seed {n['seed']}), "
            f"{n['ga_front_points']} front points",
            f"- hypervolume (objectives scaled by the grid front's ideal and nadir, reference "
            f"point 1.1): grid {n['hypervolume_grid']:.5f}, GA {n['hypervolume_ga']:.5f}, "
            f"difference {n['hypervolume_rel_diff'] * 100:+.2f} % "
            f"(**{'met' if n['hypervolume_ok'] else 'NOT met'}**: within {HV_TOL * 100:g} %)",
            f"- GA front re-evaluated by the reference: largest relative gap "
            f"{n['max_rel_gap_ga_front_vs_reference']:.2e} "
            f"(**{'met' if n['gap_ok'] else 'NOT met'}**: <= {MATCH_TOL:g}; comm step "
            f"{n['comm_step_s'] * 1e3:g} ms, output step {n['output_step_s'] * 1e3:g} ms)",
            f"- wall time: GA {n['ga_wall_s']:.1f} s, grid {n['grid_wall_s']:.1f} s",
        ]
    )

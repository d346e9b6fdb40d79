#!/usr/bin/env python3
"""Wall time of ``qcfmu paper`` (all sections, and its paper part), speed-up, cost per case.

Measured in the same run, each as a fresh ``python -m qcfmu`` process into
its own empty folder (start-up, imports, figures and report included), each
``qcfmu paper`` ``--repeat`` times in rotation, its fastest run kept (the
targets are for idle cores, and other work on the machine only adds time):
  - ``qcfmu paper`` as the README's main job runs it (every section: the bump
    studies, the validation, the roughness, control and optimisation sections)
    on 2 workers: target <= TARGET_ALL s;
  - its paper part (figs. 6-11, the validation, the findings, the roughness
    study: ``--control none --optimize none``) with ``--workers 1``
    (in-process) and ``--workers 2`` (process pool), and all cores if there
    are more than 2: target <= TARGET_PAPER s on 2 workers, speed-up >= 1.7x;
  - the baseline of a roughness study run serially after the others:
    ``--roughness none --workers 2`` plus ``study roughness`` on the same
    quick grid with ``--workers 1``; the ratio of the paper part on 2 workers
    to that sum shows what running the roughness cases on the shared pool
    gains;
  - the cost of one case split into co-simulation, exact reference, metrics
    and comfort, in this process, on a sample of cases.
Prints the wall and CPU times, the time of each section as ``qcfmu paper``
prints it (its ``time:`` lines), cases per second, the speed-up 1 -> 2
workers, and, before and after, the load average, the cores two busy
processes actually get and the time one core takes for a fixed loop
(:func:`machine`): the targets are for 2 idle cores, other processes on the
machine distort every number here (a verdict on a busy machine says little;
the CPU times say what 2 idle cores would need at least), and so do cores
that run slower than at other times (a shared machine's do: the same run's
CPU time then grows; the fixed loop, pure Python in the cache, shows it
only in part).
``--record`` writes the measured figures to :data:`RECORD` (JSON), the file the
README's quoted durations are checked against (tests/test_readme.py).
Usage: python benchmarks/studies.py [--quick] [--validation full|quick|none] [--repeat N]
                                   [--record]
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from cosim_step import verdict  # noqa: E402

#: Targets on 2 idle cores [s]: ``qcfmu paper`` with every section, and its paper part.
TARGET_ALL = 60.0
TARGET_PAPER = 20.0
#: The last measurement of ``--record``: what the README quotes.
RECORD = Path(__file__).resolve().parent / "measured" / "studies.json"
#: The options that leave out what is not the paper part.
PAPER_PART = ["--control", "none", "--optimize", "none"]

QUICK = ["--speeds", "5:40:5", "--dampings", "500:3000:250"]


#: The grid of ``qcfmu paper --roughness quick`` as ``qcfmu study roughness`` options.
ROUGHNESS_QUICK = ["--speeds", "30,60,90", "--seeds", "0,1", "--classes", "A-E"]


#: CPU time [s] (user + system) of the last :func:`qcfmu` run, its worker processes included.
LAST_CPU = [0.0]


def _run_measured(cmd: list[str]) -> tuple[subprocess.CompletedProcess, float]:
    """Run ``cmd``; (result, CPU seconds of it and every process it starts).

    The process tree is sampled every 0.1 s (pool workers are not children of
    the command when they are forked by a forkserver, so rusage misses them).
    """
    import psutil

    p = psutil.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    cpu: dict[int, float] = {}
    while p.poll() is None:
        try:
            procs = [p, *p.children(recursive=True)]
        except psutil.Error:
            procs = [p]
        for q in procs:
            try:
                t = q.cpu_times()
                cpu[q.pid] = t.user + t.system
            except psutil.Error:
                pass
        time.sleep(0.1)
    out, err = p.communicate()
    return subprocess.CompletedProcess(cmd, p.returncode, out, err), sum(cpu.values())


#: The ``time:`` lines (one per section) of the last :func:`qcfmu` run's output.
LAST_SECTIONS: list[str] = []


def qcfmu(command: list[str], workers: int, extra: list[str]) -> tuple[float, int, str]:
    """(wall [s], rows written, last line of stdout) of one fresh ``qcfmu`` process.

    Its CPU time, worker processes included, goes to LAST_CPU, its ``time:`` lines to
    LAST_SECTIONS.
    """
    with tempfile.TemporaryDirectory(prefix="qcfmu-bench-") as tmp:
        out = os.path.join(tmp, "out")
        t0 = time.perf_counter()
        r, LAST_CPU[0] = _run_measured(
            [
                sys.executable,
                "-m",
                "qcfmu",
                *command,
                "--out",
                out,
                "--workers",
                str(workers),
                "--no-progress",
                *extra,
            ]
        )
        wall = time.perf_counter() - t0
        if r.returncode not in (0, 1):
            sys.exit(f"qcfmu {' '.join(command)} --workers {workers} failed:\n{r.stderr}")
        n = sum(
            max(0, len(open(os.path.join(out, f)).read().splitlines()) - 1)
            for f in (
                "speed.csv",
                "damping.csv",
                "roughness.csv",
                os.path.join("roughness", "roughness.csv"),
            )
            if os.path.exists(os.path.join(out, f))
        )
    lines = r.stdout.strip().splitlines()
    LAST_SECTIONS[:] = [ln for ln in lines if ln.startswith("time: ")]
    summary = [ln for ln in lines if " cases " in ln and not ln.startswith("time: ")]
    return wall, n, (summary or lines)[-1]


def paper(workers: int, extra: list[str]) -> tuple[float, int, str]:
    return qcfmu(["paper"], workers, extra)


def _burn(n: int = 10_000_000) -> float:
    t = time.perf_counter()
    s = 0
    for i in range(n):
        s += i * i
    return time.perf_counter() - t


def machine(workers: int = 2) -> tuple[float, float]:
    """(cores ``workers`` busy processes get now, seconds one process takes for a fixed loop).

    The first says whether other work takes the cores: workers * t_alone / t_together,
    t_together the mean time of the same loop in each of ``workers`` processes at once,
    timed inside each, after every worker has started (a spawned worker's start-up, a few
    tenths of a second, would otherwise count as lost cores).  The second, t_alone, says
    how fast a core runs pure Python now; a shared machine's cores are not always as
    fast, though a workload that needs memory and caches can slow down more than this
    loop shows.
    """
    import multiprocessing as mp

    alone = _burn()
    with mp.get_context("spawn").Pool(workers) as pool:
        pool.map(time.sleep, [0.3] * workers, chunksize=1)  # every worker up
        together = statistics.fmean(pool.map(_burn, [10_000_000] * workers, chunksize=1))
    return workers * alone / together, alone


def machine_text(free: float, loop: float) -> str:
    """:func:`machine`'s figures as the benchmarks print them."""
    return (
        f"free cores for 2 busy processes: {free:.2f} (2.00 = an idle machine); "
        f"one core's fixed loop: {loop:.2f} s"
    )


def _timed(task):
    from qcfmu.studies import runner

    t, c = time.perf_counter(), time.process_time()
    runner.work(task)
    return time.perf_counter() - t, time.process_time() - c


def pool_overhead(workers: int = 2) -> tuple[float, float, float, float]:
    """(serial wall, serial task CPU, pool wall, pool task CPU) [s] on 40 of the paper's cases.

    Task CPU time does not grow when other processes compete for the cores, so
    pool CPU / serial CPU shows what the pool itself costs per case.
    """
    from qcfmu.cosim import scratch
    from qcfmu.studies import cases as studies
    from qcfmu.studies import executor as study_exec
    from qcfmu.studies import runner

    spec = studies.make_spec("speed", (2.0, 1.0), tuple(float(v) for v in range(10, 30)))
    # the workers unpack the FMUs into this process's temporary folder, which it removes
    fmus = {"car": spec.car_fmu, "road": spec.road_fmu}
    cases, init = spec.cases(), (fmus, str(scratch.root()))
    out = []
    for w in (1, workers):
        t = time.perf_counter()
        res = [
            r
            for _, r in study_exec.execute(
                _timed, cases, w, initializer=runner.init_worker, initargs=init
            )
        ]
        out += [time.perf_counter() - t, sum(r[1] for r in res)]
    return tuple(out)


def case_cost(n: int = 12) -> dict:
    """Mean cost [s] of the parts of one case over a sample of the paper's cases."""
    from qcfmu import metrics, reference
    from qcfmu.cosim import master as cosim
    from qcfmu.studies import cases as studies

    cases = studies.make_spec("speed", (3.7, 2.0, 1.0), (5.0, 10.0, 20.0, 40.0)).cases()
    studies.evaluate_case(cases[0])  # warm-up: first-call imports (scipy.signal ...)
    parts = {"co-simulation": 0.0, "reference": 0.0, "metrics (both)": 0.0, "comfort": 0.0}
    # metrics (both): the ride metrics of the co-simulation and the reference; comfort: what
    # the ISO 2631-1 figures add to the co-simulation's
    for c in cases[:n]:
        road, p = c.road(), dict(c.params)
        t = time.perf_counter()
        sim = cosim.simulate(road, p, comm_step=c.comm_step)
        parts["co-simulation"] += time.perf_counter() - t
        t = time.perf_counter()
        ref = reference.solve(road, sim.time, p)
        parts["reference"] += time.perf_counter() - t
        t = time.perf_counter()
        metrics.ride_metrics(sim, comfort=False)
        plain = time.perf_counter() - t
        metrics.ride_metrics(ref, comfort=False)
        parts["metrics (both)"] += time.perf_counter() - t
        t = time.perf_counter()
        metrics.ride_metrics(sim)
        parts["comfort"] += time.perf_counter() - t - plain
    return {k: v / min(n, len(cases)) for k, v in parts.items()}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="coarser grids (5 km/h, 250 N.s/m)")
    ap.add_argument("--validation", choices=("full", "quick", "none"), default="full")
    ap.add_argument("--record", action="store_true", help=f"write the figures to {RECORD.name}")
    ap.add_argument(
        "--repeat", type=int, default=1, help="runs of each `qcfmu paper`, the fastest kept"
    )
    args = ap.parse_args()
    if args.repeat < 1:
        ap.error(f"--repeat must be at least 1, got {args.repeat}")
    grids = (QUICK if args.quick else []) + ["--validation", args.validation]
    full = not args.quick and args.validation == "full"  # the targets' workload
    cores = os.cpu_count() or 1
    load, (free, loop) = os.getloadavg()[0], machine()
    print(f"load average before: {load:.2f} ({cores} cores); {machine_text(free, loop)}")
    # Each `qcfmu paper` measured --repeat times, in rotation; each figure is its fastest
    # run's (the targets are for idle cores: other work on the machine only adds time).
    # key: "all" (every section, 2 workers) or the paper part's number of workers
    extra = grids + PAPER_PART
    plan = [("all", 2, grids)] + [(w, w, extra) for w in sorted({1, 2, cores})]
    best: dict[object, tuple] = {}
    walls: dict[object, list[float]] = {}
    for _ in range(args.repeat):
        for key, w, opts in plan:
            wall, n, last = paper(w, opts)
            walls.setdefault(key, []).append(wall)
            if key not in best or wall < best[key][0]:
                best[key] = (wall, LAST_CPU[0], n, last, list(LAST_SECTIONS))

    def of_runs(key) -> str:
        if args.repeat == 1:
            return ""
        return f" (fastest of {args.repeat}: " + ", ".join(f"{x:.2f}" for x in walls[key]) + " s)"

    every, every_cpu, _, _, sections = best["all"]
    print(
        f"qcfmu paper (all sections), 2 workers: {every:7.2f} s wall, {every_cpu:7.2f} s CPU"
        + of_runs("all")
    )
    print("\n".join(f"  {ln}" for ln in sections))
    if full:
        print(
            f"qcfmu paper, all sections: {every:7.2f} s, target <= {TARGET_ALL:g} s: "
            f"{verdict(every <= TARGET_ALL)}"
        )
    runs = {w: best[w][0] for _, w, _ in plan[1:]}
    cpu = {w: best[w][1] for _, w, _ in plan[1:]}
    for w in runs:
        n, last, sections = best[w][2:]
        print(
            f"paper part, {w} worker(s): {runs[w]:7.2f} s wall, {cpu[w]:7.2f} s CPU, {n} cases, "
            f"{n / runs[w]:6.2f} cases/s   [{last}]" + of_runs(w)
        )
        if w == 2:
            print("\n".join(f"  {ln}" for ln in sections))
    if 2 in runs:
        if full:
            print(
                f"paper part, 2 workers: {runs[2]:7.2f} s, target <= {TARGET_PAPER:g} s: "
                f"{verdict(runs[2] <= TARGET_PAPER)}"
            )
        speedup = runs[1] / runs[2]
        print(
            f"speed-up 1 -> 2 workers: {speedup:6.2f} x, target >= 1.7: {verdict(speedup >= 1.7)}"
        )
        print(
            f"CPU time, 2 workers: {cpu[2]:.2f} s: on 2 idle cores at least "
            f"{cpu[2] / 2:.2f} s wall (the CPU time grows when the cores run slower)"
        )
        base, nb, _ = paper(2, extra + ["--roughness", "none"])
        base_cpu = LAST_CPU[0]
        serial, nr, _ = qcfmu(["study", "roughness"], 1, ROUGHNESS_QUICK)
        serial_cpu = LAST_CPU[0]
        print(
            f"CPU time: paper part --roughness none {base_cpu:.2f} s, roughness alone "
            f"{serial_cpu:.2f} s"
        )
        print(
            f"baseline, roughness serial after the rest: paper part --roughness none "
            f"{base:.2f} s ({nb} cases) + study roughness --workers 1 {serial:.2f} s ({nr} "
            f"cases) = {base + serial:.2f} s; paper part on the shared pool / baseline: "
            f"{runs[2] / (base + serial):.2f}"
        )
    sw, sc, pw, pc = pool_overhead()
    print(
        f"40 cases in-process: {sw:.2f} s wall, {sc:.2f} s task CPU; 2-worker pool: {pw:.2f} s "
        f"wall, {pc:.2f} s task CPU (CPU ratio pool/serial {pc / sc:.2f}; wall speed-up "
        f"{sw / pw:.2f} x)"
    )
    cost = case_cost()
    total = sum(cost.values())
    print(
        "one case (mean of 12, in this process): "
        + ", ".join(f"{k} {v * 1e3:.0f} ms ({v / total:.0%})" for k, v in cost.items())
        + f"; total {total * 1e3:.0f} ms"
    )
    print(f"load average after: {os.getloadavg()[0]:.2f}; {machine_text(*machine())}")
    if args.record and full and 2 in runs:
        figures = {
            "date": datetime.date.today().isoformat(),
            "cores": cores,
            "free_cores_before": round(free, 2),
            "core_loop_s": round(loop, 2),
            "paper_s": round(every, 1),
            "paper_cpu_s": round(every_cpu, 1),
            "paper_part_s": round(runs[2], 1),
            "paper_part_cpu_s": round(cpu[2], 1),
            "paper_part_1_worker_s": round(runs[1], 1),
            "runs": args.repeat,
        }
        RECORD.parent.mkdir(exist_ok=True)
        RECORD.write_text(json.dumps(figures, indent=1) + "\n")
        print(f"wrote {RECORD}")


if __name__ == "__main__":
    main()

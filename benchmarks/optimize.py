#!/usr/bin/env python3
"""``qcfmu optimize``: wall time of a fixed budget on 1 and 2 workers, cost per evaluation.

Measured in the same run:
  - a fixed budget (population 12, 4 generations, the default problem: 4
    variables, the unilateral tire on the city bump at 10 km/h and 10 s of ISO
    8608 class C at 60 km/h, the default constraints; with ``--full`` the
    default budget, population 24 and 12 generations), each as a fresh
    ``python -m qcfmu optimize`` process into its own empty folder, with
    ``--workers 1`` and ``--workers 2``: wall time, designs per second and the
    speed-up (target >= 1.6 x on an idle machine); ``--repeat N`` runs each N
    times, interleaved 1, 2, 2, 1, ... (a machine that drifts slower or faster
    weighs on both sides alike), and sums each side's runs;
  - in this process: one co-simulation of each load case (the baseline,
    ``qcfmu.studies.optimize.run_case``) and one full evaluation of a design
    (both cases, metrics, ISO 2631 comfort):
    the cost per evaluation against the co-simulations it contains (target
    <= 1.25: the optimiser adds at most 25 % to the co-simulations);
  - with ``--default``: ``qcfmu optimize`` with its defaults on 2 workers,
    interrupted by SIGINT (Ctrl-C) part-way and run again: the second run must
    continue (resume) and the total must stay within 3 minutes;
  - with ``--verify``: the GA front through the FMUs (population 40, 25
    generations, K_s and C_s, the city bump at 40 km/h, communication step
    0.5 ms, metrics on the 1 ms grid) against the exact front of a 40 x 40
    grid evaluated by the reference (:func:`qcfmu.studies.optimize.grid_rows`):
    hypervolume within 1 %, engine gap <= 1e-6.
Other processes on the machine, and cores slower than at other times, distort every
time here: the load average, the cores two busy processes get and one core's time for
a fixed loop (``studies.machine``) are printed before and after.
Usage: python benchmarks/optimize.py [--full] [--repeat N] [--default] [--verify]
"""

from __future__ import annotations

import argparse
import os
import resource
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from cosim_step import verdict  # noqa: E402

from studies import machine, machine_text  # noqa: E402  (the same measure as the studies benchmark)

BUDGET = ["--pop", "12", "--generations", "4"]
#: ``--full``: the command's own budget (``--pop`` and ``--generations`` left out).
FULL_BUDGET: list[str] = []


def children_cpu() -> float:
    """CPU seconds of the finished child processes (and the workers they waited for)."""
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def run_cli(args: list[str], interrupt_after: float | None = None) -> tuple[float, str, int]:
    def default_sigint():  # a shell's background job ignores SIGINT; Python then would too
        signal.signal(signal.SIGINT, signal.SIG_DFL)

    t0 = time.perf_counter()
    p = subprocess.Popen(
        [sys.executable, "-m", "qcfmu", "optimize", "--no-progress", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        preexec_fn=default_sigint,
    )
    if interrupt_after is not None:
        try:
            p.wait(timeout=interrupt_after)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGINT)  # Ctrl-C: to the whole process group
    out, err = p.communicate()
    return time.perf_counter() - t0, out + err, p.returncode


def budget(workers: int, size: list[str]) -> tuple[float, int, float]:
    """(wall [s], designs, CPU [s] of the run and its workers)."""
    with tempfile.TemporaryDirectory(prefix="qcfmu-bench-") as tmp:
        cpu = children_cpu()
        wall, text, code = run_cli(
            ["--out", os.path.join(tmp, "o"), "--workers", str(workers), *size]
        )
        cpu = children_cpu() - cpu
        if code not in (0, 1):
            sys.exit(f"qcfmu optimize --workers {workers} failed:\n{text}")
        n = len((Path(tmp) / "o" / "evaluations.csv").read_text().splitlines()) - 1
    return wall, n, cpu


def evaluation_cost(n: int = 6) -> tuple[float, float]:
    """(mean co-simulation time of one design's cases, mean evaluation time) [s], in-process."""
    from qcfmu.studies import optimize as opt

    setup = opt.Setup(opt.default_variables())
    opt.evaluate_design(opt.DesignCase(setup, tuple(setup.lower), 0, 0))  # warm-up (imports)
    rng = __import__("numpy").random.default_rng(0)
    xs = setup.lower + rng.random((n, len(setup.names))) * (setup.upper - setup.lower)
    cos = ev = 0.0
    for i, x in enumerate(xs):
        t = time.perf_counter()
        for c in setup.cases:
            opt.run_case(setup, c, x, "fmpy")
        cos += time.perf_counter() - t
        t = time.perf_counter()
        opt.evaluate_design(opt.DesignCase(setup, tuple(x), i, 0))
        ev += time.perf_counter() - t
    return cos / n, ev / n


def verify(out: str, grid: int = 40, workers: int = 2) -> str:
    """The GA front through the FMUs against the exact front of a grid: the verdicts."""
    import numpy as np

    from qcfmu.studies import optimize as opt
    from qcfmu.studies.runner import Engine

    setup = opt.verification_setup()
    t0 = time.perf_counter()
    res = opt.optimize(setup, os.path.join(out, "ga"), workers=workers, progress=False)
    t_ga = time.perf_counter() - t0
    with Engine(os.path.join(out, "grid"), workers, progress=False) as engine:
        rows = opt.grid_rows(engine, setup, grid)
    obj = list(setup.objectives)
    gfront = opt.pareto_front(rows, obj)
    Fg = np.array([[r[o] for o in obj] for r in gfront])
    Fa = np.array([[r[o] for o in obj] for r in res.front])
    ideal, nadir = Fg.min(axis=0), Fg.max(axis=0)
    hv_grid, hv_ga = opt.hypervolume(Fg, ideal, nadir), opt.hypervolume(Fa, ideal, nadir)
    rel = (hv_ga - hv_grid) / hv_grid
    return (
        f"grid {grid} x {grid} by the exact reference: {len(gfront)} front points; NSGA-II "
        f"through the FMUs: {len(res.rows)} evaluations, {len(res.front)} front points "
        f"({t_ga:.1f} s)\n"
        f"hypervolume: grid {hv_grid:.5f}, GA {hv_ga:.5f}, difference {rel * 100:+.2f} % "
        f"(within 1 %: {verdict(abs(rel) <= 0.01)})\n"
        f"GA front re-evaluated by the reference: largest relative gap {res.max_gap:.2e} "
        f"(<= {opt.MATCH_TOL:g}: {verdict(res.max_gap <= opt.MATCH_TOL)})"
    )


def default_run() -> None:
    with tempfile.TemporaryDirectory(prefix="qcfmu-bench-") as tmp:
        out = ["--out", os.path.join(tmp, "o"), "--workers", "2"]
        w1, text1, code1 = run_cli(out, interrupt_after=45.0)
        w2, text2, code2 = run_cli(out)
        resumed = "generation(s) resumed" in text2
        total = w1 + w2
        print(
            f"default run, 2 workers: interrupted after {w1:.1f} s (exit {code1}), "
            f"continued in {w2:.1f} s (exit {code2}); total {total:.1f} s "
            f"(target <= 180 s: {verdict(total <= 180)}); continued instead of starting "
            f"over: {verdict(resumed and code1 == 130)}"
        )
        for line in [*text1.strip().splitlines()[-2:], *text2.strip().splitlines()[:3]]:
            print(f"    {line}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--full", action="store_true", help="the default budget on 1 and 2 workers")
    ap.add_argument("--default", action="store_true", help="also the default run with Ctrl-C")
    ap.add_argument("--verify", action="store_true", help="also the 40 x 40 grid verification")
    ap.add_argument(
        "--repeat", type=int, default=1, help="runs on each side, interleaved (default 1)"
    )
    args = ap.parse_args()
    if args.repeat < 1:
        ap.error(f"--repeat must be at least 1, got {args.repeat}")
    before = machine_text(*machine())
    print(f"load average before: {os.getloadavg()[0]:.2f} ({os.cpu_count()} cores); {before}")
    size = FULL_BUDGET if args.full else BUDGET
    # ABBA order (1, 2, 2, 1, ...): a machine that drifts slower or faster in the meantime
    # weighs on both sides alike; each side's figures are sums over its runs
    order = [w for k in range(args.repeat) for w in ((1, 2) if k % 2 == 0 else (2, 1))]
    sums = {1: [0.0, 0, 0.0], 2: [0.0, 0, 0.0]}
    for w in order:
        for i, x in enumerate(budget(w, size)):
            sums[w][i] += x
    runs = {w: tuple(v) for w, v in sums.items()}
    for w, (wall, n, cpu) in runs.items():
        # A pool's forkserver workers are not this process's children: CPU only in-process.
        extra = (
            f"; CPU {cpu:.1f} s (wall / CPU {wall / cpu:.2f}: above 1 the run waited "
            f"for cores; on 2 idle cores the 2-worker run needs >= {cpu / 2:.1f} s)"
            if w == 1
            else ""
        )
        runs_text = f" ({args.repeat} runs)" if args.repeat > 1 else ""
        print(
            f"{' '.join(size) or 'the default budget'}, {w} worker(s){runs_text}: {wall:6.1f} s "
            f"wall, {n} designs, {n / wall:5.2f} designs/s{extra}"
        )
    sp = runs[1][0] / runs[2][0]
    print(
        f"speed-up 1 -> 2 workers: {sp:.2f} x (target >= 1.6 on an idle machine: "
        f"{verdict(sp >= 1.6)}; before the runs: {before})"
    )
    cos, ev = evaluation_cost()
    print(
        f"one design (2 load cases, in-process): co-simulations {cos * 1e3:.0f} ms, full "
        f"evaluation {ev * 1e3:.0f} ms: cost per evaluation {ev / cos:.2f} x its "
        f"co-simulations (target <= 1.25: {verdict(ev / cos <= 1.25)})"
    )
    wall1, n1, _ = runs[1]
    print(
        f"whole run, 1 worker: {wall1 / n1 * 1e3:.0f} ms per design = {wall1 / n1 / cos:.2f} x "
        f"its co-simulations (start-up, pool, figures, report included)"
    )
    if args.default:
        default_run()
    if args.verify:
        with tempfile.TemporaryDirectory(prefix="qcfmu-bench-") as tmp:
            print(verify(tmp))
    print(f"load average after: {os.getloadavg()[0]:.2f}; {machine_text(*machine())}")


if __name__ == "__main__":
    main()

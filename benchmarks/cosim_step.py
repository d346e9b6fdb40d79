#!/usr/bin/env python3
"""Cost of one coupled communication step, against baselines measured in the same run.

  - coupled loop: qcfmu.cosim.master (the general master) on the two-FMU system
    QUARTER_CAR_ON_ROAD (road FMU -> car FMU through fmpy), per step;
  - before: the tuned two-FMU loop this master replaced (``Session.run`` of commit --baseline,
    default 791b5c7), on the same FMU files, in a child process running that commit's src/
    (extracted with ``git archive`` into the process's temporary folder, removed at exit);
  - floor: the same master, same FMI calls per step, on a pair of empty pythonfmu FMUs with
    the same variables (benchmarks/fmi_floor.py): what no pythonfmu-based model can go below;
  - no-FMI loop: the same arithmetic (Road.at, Road.next_break, CarModel.advance) in Python;
  - load + instantiate time per FMU (fresh extraction each time).
Wall times are the minimum over --repeat interleaved runs, with OpenBLAS on one thread in this
process and the baseline's (as the studies run their cases: qcfmu.studies.executor's
single_threaded_blas; OpenBLAS's idle threads otherwise spin beside the tiny products of the
car's step and take the second core from every loop measured).  --instructions also counts the
instructions per step of the master, of the baseline and of the floor (valgrind's callgrind,
the main thread: the difference between two run lengths, the mean over two hash seeds), which
the load of a shared machine does not change.
Targets (each printed with met / not met): coupled / before <= 1.03x (wall) and <= 1.0x
(instructions: no slower); coupled / floor <= 1.3x; coupled / no-FMI <= 2x; load +
instantiate <= 100 ms per FMU.
Usage: python benchmarks/cosim_step.py [--seconds 20] [--repeat 5] [--baseline REV]
                                       [--instructions]
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from fmi_floor import floor_fmus  # noqa: E402

from qcfmu.core.car import CarModel  # noqa: E402
from qcfmu.core.parameters import car_parameters  # noqa: E402
from qcfmu.core.road import Road, RoadSpec  # noqa: E402
from qcfmu.cosim import master as cosim  # noqa: E402
from qcfmu.cosim import scratch  # noqa: E402
from qcfmu.cosim.instance import FmuInstance  # noqa: E402
from qcfmu.cosim.system import CAR_FMU, QUARTER_CAR_ON_ROAD, ROAD_FMU  # noqa: E402
from qcfmu.studies.executor import BLAS_ENV, single_threaded_blas  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
ROAD = "RoadSpec.from_kmh(40.0, length=1.0)"

#: The baseline's side: its Session on the given FMUs; each line of stdin is a number of
#: simulated seconds, answered with the seconds per step of that run.
BEFORE = f"""
import sys, time
from qcfmu.core.road import RoadSpec
from qcfmu.cosim import master
session = master.Session(sys.argv[1], sys.argv[2])
road = {ROAD}
for line in sys.stdin:
    t0 = time.perf_counter()
    r = session.run(road, stop_time=float(line))
    print((time.perf_counter() - t0) / (len(r.time) - 1), flush=True)
"""
#: One run of ``seconds`` after a 0.1 s one, by the master of this tree (or of the baseline).
ONE_RUN = f"""
import sys
from qcfmu.core.road import RoadSpec
from qcfmu.cosim import master
road = {ROAD}
if hasattr(master, "Session"):
    session = master.Session(sys.argv[1], sys.argv[2])
    run = lambda s: session.run(road, stop_time=s)
else:
    fmus = {{"car": sys.argv[1], "road": sys.argv[2]}}
    run = lambda s: master.simulate(road, stop_time=s, fmus=fmus)
run(0.1)
if float(sys.argv[3]):
    run(float(sys.argv[3]))
"""


def baseline_src(rev: str) -> Path:
    """The ``src`` folder of commit ``rev`` (git archive), in the temporary folder."""
    folder = Path(tempfile.mkdtemp(prefix="baseline-", dir=scratch.root()))
    archive = subprocess.run(
        ["git", "-C", str(ROOT), "archive", rev, "src"], capture_output=True, check=False
    )
    if archive.returncode != 0:
        sys.exit(f"git archive {rev}: {archive.stderr.decode().strip()}")
    subprocess.run(["tar", "-x", "-C", str(folder)], input=archive.stdout, check=True)
    return folder / "src"


class Before:
    """The baseline's Session in a child process, run on request."""

    def __init__(self, src: Path):
        env = dict(os.environ, PYTHONPATH=str(src), **dict.fromkeys(BLAS_ENV, "1"))
        self.proc = subprocess.Popen(
            [sys.executable, "-c", BEFORE, str(CAR_FMU), str(ROAD_FMU)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
            env=env,
        )

    def step(self, seconds: float) -> float:
        self.proc.stdin.write(f"{seconds}\n")
        self.proc.stdin.flush()
        line = self.proc.stdout.readline()
        if not line:
            sys.exit("the baseline's child process ended early")
        return float(line)

    def close(self):
        self.proc.stdin.close()
        self.proc.wait(timeout=60)


def coupled(road, seconds, fmus=None):
    t0 = time.perf_counter()
    r = cosim.simulate(road, stop_time=seconds, fmus=fmus)
    return (time.perf_counter() - t0) / (len(r.time) - 1)


def no_fmi(road, seconds, h=1e-3):
    rd, car = Road(road), CarModel(car_parameters())
    n = int(round(seconds / h))
    rows = []
    t0 = time.perf_counter()
    t = 0.0
    z, v, a = rd.at(t)
    for k in range(1, n + 1):
        out = car.advance(h, z, v, a, 0.0)  # the car FMU's doStep arithmetic
        t = k * h
        z, v, a = rd.at(t)  # the road FMU's
        rd.next_break(t)
        rows.append(out[8:])
    return (time.perf_counter() - t0) / n


def load_time(path, name):
    t0 = time.perf_counter()
    inst = FmuInstance(path, name)
    dt = time.perf_counter() - t0
    inst.close()
    return dt


def instructions(src: Path | None, seconds: float, seed: int, fmus=(CAR_FMU, ROAD_FMU)) -> float:
    """Instructions per step of a run of ``seconds``: callgrind's count of the main thread
    (the FMUs' helper threads run by the clock) for a run of ``seconds`` less that of none.
    ``src``: the baseline's; ``seed``: PYTHONHASHSEED; ``fmus``: the (car, road) FMU files."""
    env = dict(os.environ, PYTHONHASHSEED=str(seed))
    if src is not None:
        env["PYTHONPATH"] = str(src)
    counts = []
    for s in (0.0, seconds):
        # an empty temporary folder of its own: what other processes leave in $TMPDIR (which
        # qcfmu's scratch folder looks through at start) changes neither count
        env["TMPDIR"] = folder = tempfile.mkdtemp(prefix="count-", dir=scratch.root())
        out = Path(folder) / "callgrind.out"
        subprocess.run(
            [
                "valgrind",
                "--tool=callgrind",
                "--separate-threads=yes",
                f"--callgrind-out-file={out}",
            ]
            + [sys.executable, "-c", ONE_RUN, *map(str, fmus), str(s)],
            capture_output=True,
            env=env,
            check=True,
        )
        main = Path(f"{out}-01").read_text()
        counts.append(int(next(ln for ln in main.splitlines() if ln.startswith("totals:"))[7:]))
        shutil.rmtree(folder, ignore_errors=True)
    return (counts[1] - counts[0]) / round(seconds / 1e-3)


def instruction_counts(src: Path, floor, seeds=(1, 2), seconds: float = 2.0):
    """(master, baseline, floor) instructions per step, each the mean over the hash seeds;
    ``floor``: the empty FMUs' (car, road) files, run by this tree's master."""
    if shutil.which("valgrind") is None:
        sys.exit("--instructions needs valgrind")
    with ThreadPoolExecutor(2) as pool:
        runs = [
            [pool.submit(instructions, where, seconds, s, fmus) for s in seeds]
            for where, fmus in (
                (None, (CAR_FMU, ROAD_FMU)),
                (src, (CAR_FMU, ROAD_FMU)),
                (None, floor),
            )
        ]
        return tuple(statistics.mean(f.result() for f in futures) for futures in runs)


def verdict(ok: bool) -> str:
    """A target's verdict, as every benchmark prints it."""
    return "met" if ok else "NOT met"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="simulated time per repeat [s]")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--baseline", default="791b5c7", help="commit of the loop replaced")
    ap.add_argument(
        "--instructions", action="store_true", help="also count instructions (valgrind)"
    )
    args = ap.parse_args()
    road = RoadSpec.from_kmh(40.0, length=1.0)
    src = baseline_src(args.baseline)
    before = Before(src)
    with floor_fmus() as (floor_car, floor_road), single_threaded_blas():
        floor = {"car": floor_car, "road": floor_road}
        cosim.master(QUARTER_CAR_ON_ROAD, floor)
        coupled(road, 1.0)  # warm-up: caches, first reset
        coupled(road, 1.0, floor)
        before.step(1.0)
        c, o, f = [], [], []
        for _ in range(args.repeat):  # interleaved, so load changes hit all alike
            c.append(coupled(road, args.seconds))
            o.append(before.step(args.seconds))
            f.append(coupled(road, args.seconds, floor))
        cosim.master(QUARTER_CAR_ON_ROAD, floor).close()
        counts = instruction_counts(src, (floor_car, floor_road)) if args.instructions else None
    before.close()
    with single_threaded_blas():
        b = [no_fmi(road, args.seconds) for _ in range(args.repeat)]
    lc = [load_time(CAR_FMU, "car") for _ in range(args.repeat)]
    lr = [load_time(ROAD_FMU, "road") for _ in range(args.repeat)]
    cm, om, fm, bm = min(c), min(o), min(f), min(b)
    print(f"coupled step (master, 2 FMUs):  {cm * 1e6:8.2f} us")
    print(f"before ({args.baseline} Session):   {om * 1e6:8.2f} us")
    print(f"floor (2 empty pythonfmu FMUs): {fm * 1e6:8.2f} us")
    print(f"same arithmetic, no FMI:        {bm * 1e6:8.2f} us")
    print(
        f"ratio coupled / before:         {cm / om:8.3f} x   target <= 1.03: "
        f"{verdict(cm / om <= 1.03)}"
    )
    print(
        f"ratio coupled / floor:          {cm / fm:8.2f} x   target <= 1.3: {verdict(cm / fm <= 1.3)}"
    )
    print(
        f"ratio coupled / no-FMI:         {cm / bm:8.2f} x   target <= 2: {verdict(cm / bm <= 2.0)}"
    )
    print(
        f"load + instantiate QuarterCar:  {min(lc) * 1e3:7.1f} ms  target <= 100: "
        f"{verdict(min(lc) <= 0.1)}"
    )
    print(
        f"load + instantiate RoadProfile: {min(lr) * 1e3:7.1f} ms  target <= 100: "
        f"{verdict(min(lr) <= 0.1)}"
    )
    if counts is not None:
        ni, oi, fi = counts
        print(f"instructions per step, master:  {ni:10.0f}")
        print(f"instructions per step, before:  {oi:10.0f}")
        print(f"instructions per step, floor:   {fi:10.0f}")
        print(
            f"ratio coupled / before (instr): {ni / oi:8.3f} x   target <= 1.0: "
            f"{verdict(ni / oi <= 1.0)}"
        )
        print(
            f"ratio coupled / floor (instr):  {ni / fi:8.3f} x   target <= 1.3: "
            f"{verdict(ni / fi <= 1.3)}"
        )


if __name__ == "__main__":
    main()

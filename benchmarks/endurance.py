#!/usr/bin/env python3
"""Endurance: instantiate, simulate (a short run) and free each FMU N times in one process.

For each FMU the library is loaded once (fmpy FMU2Slave: one extraction, one
dlopen), then each cycle is fmi2Instantiate, setup, initialise, a short run
(--steps communication steps; the car driven by a bump's z, v, a), fmi2Terminate,
fmi2FreeInstance.  Memory is the process RSS after gc.collect(), sampled every
--sample cycles; the growth is reported *after a warm-up* (--warmup cycles, so
allocator pools, caches and first-use imports are excluded), both as the
difference end - start and as the slope of a least-squares line through the
samples (less sensitive to noise), extrapolated to 10,000 cycles.

Known floor (pythonfmu 0.7.0, not this project): its fmi2Instantiate re-reads
and re-runs the FMU's entry module and leaks ~1 kB per call in its own C++
(an unreleased MRO list, repr strings and a sys.path entry string per call;
see qcfmu.fmu.build.ENTRY, which keeps the rest -- ~49 kB per call with the
slave class in the entry module -- out).

--reload also measures full load cycles (extract + dlopen + instantiate + run +
free) for a smaller count: each load maps a new copy of the shared library,
which is never unmapped (pythonfmu keeps a thread in it), so that figure is
MBs per cycle by construction -- load an FMU once per process and reuse it
(fmi2Reset), as qcfmu.cosim.master.Master does.

Target (printed with met / not met): per FMU, the memory slope after the warm-up
stays at or below 3 kB per cycle (30 MB per 10,000 cycles; pythonfmu's own floor
is ~1 kB).

Usage: python benchmarks/endurance.py [--count 10000] [--warmup 200] [--steps 50]
                                      [--fmu QuarterCar RoadProfile] [--reload 0]
"""

from __future__ import annotations

import argparse
import gc
import sys
import time
from pathlib import Path

import numpy as np
import psutil
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave, fmi2Real, fmi2ValueReference

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT / "benchmarks"))

from cosim_step import verdict  # noqa: E402

from qcfmu.core.road import Road, RoadSpec  # noqa: E402
from qcfmu.cosim import system  # noqa: E402

H = 1e-3


def rss_mb() -> float:
    gc.collect()
    return psutil.Process().memory_info().rss / 1e6


class Cycler:
    """One loaded FMU; :meth:`cycle` = instantiate, run ``steps`` steps, terminate, free."""

    def __init__(self, path: Path, steps: int):
        self.path = Path(path)
        self.md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.unzipdir = extract(str(path))
        self.slave = FMU2Slave(
            guid=self.md.guid,
            unzipDirectory=self.unzipdir,
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName="endurance",
        )
        self.messages: list[str] = []
        self.is_car = "z_y" in self.vr
        self.steps = steps
        road = Road(RoadSpec(distance=0.0))  # the bump starts at once
        self.inputs = [road.at(k * H) for k in range(steps)]
        if self.is_car:
            self.in_vr = (fmi2ValueReference * 3)(*[self.vr[n] for n in ("z_y", "v_y", "a_y")])
            self.out_vr = (fmi2ValueReference * 2)(self.vr["z_h"], self.vr["tire_force"])
        else:
            self.out_vr = (fmi2ValueReference * 2)(self.vr["z"], self.vr["next_break"])
        self.in_val = (fmi2Real * 3)()
        self.out_val = (fmi2Real * 2)()

    def cycle(self) -> float:
        s = self.slave
        s.instantiate(loggingOn=False)
        f, c = s._functions, s.component
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
        set_real, do_step, get_real = f["fmi2SetReal"], f["fmi2DoStep"], f["fmi2GetReal"]
        for k in range(self.steps):
            if self.is_car:
                self.in_val[0], self.in_val[1], self.in_val[2] = self.inputs[k]
                set_real(c, self.in_vr, 3, self.in_val)
            if do_step(c, k * H, H, 1) != 0:
                raise RuntimeError(f"{self.path.name}: doStep failed at step {k}")
            get_real(c, self.out_vr, 2, self.out_val)
        value = self.out_val[0]
        s.terminate()
        # the raw call: fmpy's FMU2Slave.freeInstance() also dlcloses the library, and a
        # second pythonfmu library in the process is then really unmapped (the next
        # fmi2Instantiate would jump into it: a segfault)
        f["fmi2FreeInstance"](c)
        return value


def endurance(path: Path, count: int, warmup: int, steps: int, sample: int) -> dict:
    cyc = Cycler(path, steps)
    first = cyc.cycle()
    for _ in range(warmup - 1):
        assert cyc.cycle() == first  # every cycle gives the same answer
    xs, ys = [0], [rss_mb()]
    t0 = time.perf_counter()
    for i in range(1, count + 1):
        value = cyc.cycle()
        if value != first:
            raise RuntimeError(f"cycle {i}: result {value!r} differs from {first!r}")
        if i % sample == 0 or i == count:
            xs.append(i)
            ys.append(rss_mb())
    elapsed = time.perf_counter() - t0 - 0.0
    slope = float(np.polyfit(xs, ys, 1)[0]) if len(xs) > 2 else (ys[-1] - ys[0]) / max(count, 1)
    return {
        "fmu": path.stem,
        "count": count,
        "warmup": warmup,
        "steps": steps,
        "rss_start_mb": ys[0],
        "rss_end_mb": ys[-1],
        "growth_mb": ys[-1] - ys[0],
        "slope_kb_per_cycle": slope * 1e3,
        "per_10000_mb": slope * 1e4,
        "ms_per_cycle": elapsed / count * 1e3,
        "samples": list(zip(xs, ys)),
    }


def reload_cycles(path: Path, count: int, steps: int) -> dict:
    r0 = rss_mb()
    t0 = time.perf_counter()
    for _ in range(count):
        cyc = Cycler(path, steps)
        cyc.cycle()
    dt = time.perf_counter() - t0
    grown = rss_mb() - r0
    return {
        "fmu": path.stem,
        "count": count,
        "growth_mb": grown,
        "mb_per_cycle": grown / max(count, 1),
        "ms_per_cycle": dt / max(count, 1) * 1e3,
    }


#: Target: memory slope after the warm-up [kB per cycle].
SLOPE_TARGET_KB = 3.0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=10000, help="cycles per FMU after the warm-up")
    ap.add_argument("--warmup", type=int, default=200, help="cycles before memory is measured")
    ap.add_argument("--steps", type=int, default=50, help="communication steps per cycle")
    ap.add_argument("--sample", type=int, default=500, help="RSS sample interval [cycles]")
    ap.add_argument("--fmu", nargs="+", default=["QuarterCar", "RoadProfile"])
    ap.add_argument(
        "--reload", type=int, default=0, help="also N full load cycles (extract + dlopen) per FMU"
    )
    args = ap.parse_args(argv)
    if args.count < 1 or args.warmup < 1 or args.steps < 1 or args.sample < 1:
        ap.error("--count, --warmup, --steps and --sample must be >= 1")
    paths = {"QuarterCar": system.CAR_FMU, "RoadProfile": system.ROAD_FMU}
    print(
        f"endurance: {args.count} cycles per FMU after {args.warmup} warm-up cycles, "
        f"{args.steps} steps each (python {sys.version.split()[0]})"
    )
    for name in args.fmu:
        r = endurance(
            Path(paths[name]), args.count, args.warmup, args.steps, min(args.sample, args.count)
        )
        print(
            f"  {name:12s} RSS {r['rss_start_mb']:.1f} -> {r['rss_end_mb']:.1f} MB: "
            f"growth {r['growth_mb']:+.2f} MB over {r['count']} cycles "
            f"(slope {r['slope_kb_per_cycle']:.3f} kB/cycle = {r['per_10000_mb']:.2f} MB per "
            f"10,000); {r['ms_per_cycle']:.3f} ms per cycle",
            flush=True,
        )
        print(
            f"  {name:12s} target slope <= {SLOPE_TARGET_KB:g} kB/cycle: "
            f"{verdict(r['slope_kb_per_cycle'] <= SLOPE_TARGET_KB)}",
            flush=True,
        )
    for name in args.fmu if args.reload else ():
        r = reload_cycles(Path(paths[name]), args.reload, args.steps)
        print(
            f"  {name:12s} full load cycles: {r['count']} x (extract + dlopen + run): "
            f"growth {r['growth_mb']:+.1f} MB ({r['mb_per_cycle']:.2f} MB/cycle), "
            f"{r['ms_per_cycle']:.1f} ms per cycle",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())

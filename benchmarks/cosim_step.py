#!/usr/bin/env python3
"""Cost of one coupled communication step, against two baselines measured in the same run.

  - coupled loop: qcfmu.cosim.master.Session.run (road FMU -> car FMU through fmpy), per step;
  - floor: the same Session.run, same FMI calls per step, on a pair of empty pythonfmu FMUs with
    the same variables (benchmarks/fmi_floor.py): what no pythonfmu-based model can go below;
  - no-FMI loop: the same arithmetic (Road.at, Road.next_break, CarModel.advance) in Python;
  - load + instantiate time per FMU (fresh extraction each time).
Targets (each printed with met / not met): coupled / floor <= 1.3x; coupled / no-FMI <= 2x;
load + instantiate <= 100 ms per FMU.
Usage: python benchmarks/cosim_step.py [--seconds 20] [--repeat 5]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from fmi_floor import floor_fmus  # noqa: E402

from qcfmu.core.car import CarModel  # noqa: E402
from qcfmu.core.parameters import car_parameters  # noqa: E402
from qcfmu.core.road import Road, RoadSpec  # noqa: E402
from qcfmu.cosim import master as cosim  # noqa: E402


def coupled(session, road, seconds):
    t0 = time.perf_counter()
    r = session.run(road, stop_time=seconds)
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
    inst = cosim._Instance(path, name)
    dt = time.perf_counter() - t0
    inst.close()
    return dt


def verdict(value: float, target: float) -> str:
    return "met" if value <= target else "NOT MET"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="simulated time per repeat [s]")
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    road = RoadSpec.from_kmh(40.0, length=1.0)
    with (
        floor_fmus() as (floor_car, floor_road),
        cosim.Session() as session,
        cosim.Session(floor_car, floor_road) as floor,
    ):
        coupled(session, road, 1.0)  # warm-up: caches, first reset
        coupled(floor, road, 1.0)
        c, f = [], []
        for _ in range(args.repeat):  # interleaved, so load changes hit both alike
            c.append(coupled(session, road, args.seconds))
            f.append(coupled(floor, road, args.seconds))
        b = [no_fmi(road, args.seconds) for _ in range(args.repeat)]
        lc = [load_time(cosim.CAR_FMU, "car") for _ in range(args.repeat)]
        lr = [load_time(cosim.ROAD_FMU, "road") for _ in range(args.repeat)]
    cm, fm, bm = min(c), min(f), min(b)
    print(
        f"coupled step (fmpy + 2 FMUs):   {cm * 1e6:8.2f} us  (median {statistics.median(c) * 1e6:.2f})"
    )
    print(
        f"floor (2 empty pythonfmu FMUs): {fm * 1e6:8.2f} us  (median {statistics.median(f) * 1e6:.2f})"
    )
    print(
        f"same arithmetic, no FMI:        {bm * 1e6:8.2f} us  (median {statistics.median(b) * 1e6:.2f})"
    )
    print(
        f"ratio coupled / floor:          {cm / fm:8.2f} x   target <= 1.3: {verdict(cm / fm, 1.3)}"
    )
    print(
        f"ratio coupled / no-FMI:         {cm / bm:8.2f} x   target <= 2: {verdict(cm / bm, 2.0)}"
    )
    print(
        f"load + instantiate QuarterCar:  {min(lc) * 1e3:7.1f} ms  target <= 100: "
        f"{verdict(min(lc), 0.1)}"
    )
    print(
        f"load + instantiate RoadProfile: {min(lr) * 1e3:7.1f} ms  target <= 100: "
        f"{verdict(min(lr), 0.1)}"
    )


if __name__ == "__main__":
    main()

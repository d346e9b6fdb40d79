#!/usr/bin/env python3
"""Cost of one communication step of the three-FMU system against the two-FMU system,
measured in the same run.

  - two FMUs: road -> car, qcfmu.cosim.network.Master (the system QUARTER_CAR_ON_ROAD),
    and qcfmu.cosim.master.Session.run for reference (the tuned two-FMU loop);
  - three FMUs: road -> car <-> controller (skyhook-active), the same master.
Each is the median of --repeat runs of --seconds of simulated time at 1 ms, interleaved.
Target: three-FMU step <= 1.6x the two-FMU step (network master), printed with met / not met.
Usage: python benchmarks/controlled_step.py [--seconds 10] [--repeat 5]
"""

from __future__ import annotations

import argparse
import statistics
import time

from qcfmu.core.road import RoadSpec
from qcfmu.cosim import master as cosim
from qcfmu.cosim import network as nw
from qcfmu.cosim import system as S
from qcfmu.results import COLUMNS

TARGET = 1.6


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    road = RoadSpec.from_kmh(10, profile="bump", height=0.1, length=1.0)
    rec2 = {c: f"car.{c}" for c in COLUMNS}
    rec3 = {**rec2, **{c: f"controller.{c}" for c in nw.CONTROL_COLUMNS}}
    two = nw.Master(nw.from_system(S.QUARTER_CAR_ON_ROAD, {"road": road.fmu_parameters()}))
    three = nw.Master(nw.from_system(S.QUARTER_CAR_CONTROLLED, {
        "road": road.fmu_parameters(), "controller": {"law": 2}}))
    session = cosim.session()
    n = int(round(args.seconds / 1e-3))
    t2, t3, ts = [], [], []
    for _ in range(args.repeat):
        for runs, fn in ((t2, lambda: two.run(args.seconds, 1e-3, record=rec2)),
                         (t3, lambda: three.run(args.seconds, 1e-3, record=rec3)),
                         (ts, lambda: session.run(road, stop_time=args.seconds))):
            t0 = time.perf_counter()
            fn()
            runs.append((time.perf_counter() - t0) / n)
    m2, m3, ms = (statistics.median(x) * 1e6 for x in (t2, t3, ts))
    ratio = m3 / m2
    print(f"two-FMU step (network master):   {m2:8.1f} us")
    print(f"two-FMU step (Session.run):      {ms:8.1f} us")
    print(f"three-FMU step (network master): {m3:8.1f} us")
    print(f"three / two = {ratio:.2f}x (target <= {TARGET}x): "
          f"{'met' if ratio <= TARGET else 'not met'}")
    two.close()
    three.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

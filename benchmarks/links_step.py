#!/usr/bin/env python3
"""Cost of the car's step with every piecewise-linear link on, against the linear step (same run).

  - car FMU step: QuarterCar.fmu alone through fmpy's raw FMI calls, per 1 ms step: set the
    road inputs (z_y, v_y, a_y, F_act), fmi2DoStep, get every output; with tire_contact =
    unilateral, seat_contact = unilateral, damper = bilinear, bump_stops = on, against the
    same loop with the paper's linear car (road values precomputed, no road FMU);
  - coupled step: qcfmu.cosim.master.simulate (road FMU -> car FMU), per step, both ways;
  - car arithmetic: the same step without FMI (qcfmu.core.hardware.HardwareCar.step and
    shift, against qcfmu.core.car.CarModel.advance).
The case is the city bump at 20 km/h (distance 0), where all four links switch (30 switches).
Target (printed with met / not met): car FMU step with all links / linear car FMU step <= 3x.
Usage: python benchmarks/links_step.py [--seconds 3] [--repeat 5]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from cosim_step import verdict  # noqa: E402

from qcfmu.core.car import CarModel  # noqa: E402
from qcfmu.core.hardware import HardwareCar  # noqa: E402
from qcfmu.core.parameters import car_parameters  # noqa: E402
from qcfmu.core.road import Road, RoadSpec  # noqa: E402
from qcfmu.cosim import master as cosim  # noqa: E402
from qcfmu.cosim.instance import FmuInstance  # noqa: E402
from qcfmu.cosim.system import CAR, CAR_FMU  # noqa: E402

ALL_LINKS = {
    "tire_contact": "unilateral",
    "seat_contact": "unilateral",
    "damper": "bilinear",
    "bump_stops": "on",
}


def car_fmu_step(road, params, seconds, h=1e-3):
    """Per step: set the inputs, doStep, get the outputs of QuarterCar.fmu alone."""
    from fmpy.fmi2 import fmi2Real, fmi2True

    inst = FmuInstance(CAR_FMU, CAR.name)
    try:
        inst.set_values(car_parameters(params))
        inst.call("setupExperiment", None, 0.0)
        inst.call("enterInitializationMode")
        inst.call("exitInitializationMode")
        rd = Road(road)
        n = int(round(seconds / h))
        inputs = [(fmi2Real * 4)(*rd.at(k * h), 0.0) for k in range(n + 1)]
        in_vr = inst.refs(CAR.inputs)
        out_vr = inst.refs(CAR.outputs)
        n_out = len(CAR.outputs)
        out = (fmi2Real * n_out)()
        c, do_step, set_, get = inst.c, inst.do_step, inst.set_real, inst.get_real
        set_(c, in_vr, 4, inputs[0])
        t0 = time.perf_counter()
        for k in range(n):
            if do_step(c, k * h, h, fmi2True) or set_(c, in_vr, 4, inputs[k + 1]):
                raise RuntimeError(f"QuarterCar.fmu failed at step {k}: {inst.messages}")
            get(c, out_vr, n_out, out)
        return (time.perf_counter() - t0) / n
    finally:
        inst.close()


def fmu_step(road, params, seconds):
    """Per step: qcfmu.cosim.master.simulate of the road FMU driving the car FMU."""
    t0 = time.perf_counter()
    r = cosim.simulate(road, params, stop_time=seconds)
    return (time.perf_counter() - t0) / (len(r.time) - 1)


def arithmetic(road, params, seconds, h=1e-3):
    """Per step: the car's step and outputs on the road's values (no FMI, no breakpoints),
    as the car FMU computes them: the outputs from the step, then moved to the new road."""
    p = car_parameters(params)
    rd = Road(road)
    n = int(round(seconds / h))
    samples = [rd.at(k * h) for k in range(n + 1)]
    if params:
        car = HardwareCar(p)
        x = CarModel(p).x
        t0 = time.perf_counter()
        for k in range(n):
            z, v, a = samples[k]
            x = car.step(x, h, z, v, a, 0.0)  # with the outputs at the held road
            if car.shift(samples[k + 1][0] - (z + (v + 0.5 * a * h) * h), 0.0) is None:
                car.outputs(x, samples[k + 1][0])  # the road's height crossed a switch
    else:
        model = CarModel(p)
        t0 = time.perf_counter()
        for k in range(n):
            z, v, a = samples[k]
            model.advance(h, z, v, a, 0.0)
    return (time.perf_counter() - t0) / n


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=3.0, help="simulated time per repeat [s]")
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    road = RoadSpec.from_kmh(20.0, length=1.0, distance=0.0)
    fmu_step(road, ALL_LINKS, 0.5)  # warm-up: the FMUs loaded, caches
    fmu_step(road, None, 0.5)
    lin, links = [], []
    for _ in range(args.repeat):  # interleaved, so load changes hit both alike
        lin.append(fmu_step(road, None, args.seconds))
        links.append(fmu_step(road, ALL_LINKS, args.seconds))
    c_lin, c_links, a_lin, a_links = [], [], [], []
    for _ in range(args.repeat):
        c_lin.append(car_fmu_step(road, None, args.seconds))
        c_links.append(car_fmu_step(road, ALL_LINKS, args.seconds))
        a_lin.append(arithmetic(road, None, args.seconds))
        a_links.append(arithmetic(road, ALL_LINKS, args.seconds))
    rows = [
        ("car FMU step, linear car:      ", c_lin),
        ("car FMU step, all links on:    ", c_links),
        ("coupled step, linear car:      ", lin),
        ("coupled step, all links on:    ", links),
        ("car arithmetic, linear car:    ", a_lin),
        ("car arithmetic, all links on:  ", a_links),
    ]
    for label, times in rows:
        print(f"{label}{min(times) * 1e6:8.2f} us  (median {statistics.median(times) * 1e6:.2f})")
    print(f"ratio coupled step links / linear:   {min(links) / min(lin):6.2f} x")
    print(f"ratio car arithmetic links / linear: {min(a_links) / min(a_lin):6.2f} x")
    ratio = min(c_links) / min(c_lin)
    print(
        f"ratio car FMU step links / linear:   {ratio:6.2f} x   target <= 3: {verdict(ratio <= 3.0)}"
    )


if __name__ == "__main__":
    main()

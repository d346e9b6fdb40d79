"""Child process of tests/cosim/test_libcosim_faults.py: one bad case through libcosim.

libcosim aborts the whole process on some errors, so each case runs here, in
its own process.  Usage: python libcosim_child.py CASE_JSON.  CASE_JSON holds
``car`` (initial values {name: value}), ``road`` (None: the car alone, else
initial values of RoadProfile, connected to the car), ``override`` ({name:
value} applied with a manipulator after 50 ms), ``step_ns`` and ``until_s``.
Prints one JSON line: whether the simulation succeeded, libcosim's last error
and status, the car's last outputs, and whether a fresh, valid execution then
runs in the same process (the FMU analogue of "reset and use again").  The
FMUs' own messages go to stderr through libcosim's log.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

from libcosimpy._internal import get_last_error_message
from libcosimpy.CosimEnums import CosimExecutionState
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimManipulator import CosimManipulator
from libcosimpy.CosimObserver import CosimObserver
from libcosimpy.CosimSlave import CosimLocalSlave

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "src"))
from qcfmu.cosim.system import CAR_FMU, ROAD_FMU  # noqa: E402
from qcfmu.fmu.interface import QUARTER_CAR, ROAD_PROFILE  # noqa: E402

CAR = str(CAR_FMU)
ROAD = str(ROAD_FMU)
CAR_VR = {v.name: i for i, v in enumerate(QUARTER_CAR)}
ROAD_VR = {v.name: i for i, v in enumerate(ROAD_PROFILE)}
ROAD_KIND = {v.name: v.kind for v in ROAD_PROFILE}
OUTPUTS = ("z_h", "z_s", "z_u", "a_h", "tire_force")


def _set_initial(ex, index, vr, kinds, values):
    for name, value in values.items():
        if kinds.get(name) == "Integer":
            assert ex.integer_initial_value(index, vr[name], int(value)), name
        else:
            assert ex.real_initial_value(index, vr[name], float(value)), name


def run(case: dict) -> dict:
    step = int(case.get("step_ns", 1_000_000))
    try:
        ex = CosimExecution.from_step_size(step)
    except AssertionError:  # libcosimpy refuses step <= 0 itself
        ex = None
    if ex is None or step <= 0:
        import ctypes

        from libcosimpy._internal import libcosimc, wrap_function

        create = wrap_function(
            libcosimc(),
            "cosim_execution_create",
            restype=ctypes.c_void_p,
            argtypes=[ctypes.c_int64, ctypes.c_int64],
        )
        ptr = create(0, step)
        return {"created": bool(ptr), "last_error": get_last_error_message()}
    car = ex.add_local_slave(CosimLocalSlave(CAR, "car"))
    _set_initial(ex, car, CAR_VR, {}, case.get("car", {}))
    if case.get("road") is not None:
        road = ex.add_local_slave(CosimLocalSlave(ROAD, "road"))
        _set_initial(ex, road, ROAD_VR, ROAD_KIND, case["road"])
        for out, inp in (("z", "z_y"), ("v", "v_y"), ("a", "a_y")):
            ex.connect_real_variables(road, ROAD_VR[out], car, CAR_VR[inp])
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    manipulator = CosimManipulator.create_override()
    ex.add_manipulator(manipulator)
    until = float(case.get("until_s", 0.2))
    ok = True
    if case.get("override"):
        ok = ex.simulate_until(int(0.05e9))
        for name, value in case["override"].items():
            manipulator.slave_real_values(car, [CAR_VR[name]], [float(value)])
    ok = ok and ex.simulate_until(int(until * 1e9))
    status = ex.status()
    values = obs.last_real_values(car, [CAR_VR[n] for n in OUTPUTS])
    out = {
        "ok": bool(ok),
        "state": CosimExecutionState(status.state).name,
        "time": status.current_time / 1e9,
        "last_error": get_last_error_message(),
        "outputs": dict(zip(OUTPUTS, [v if math.isfinite(v) else repr(v) for v in values])),
    }
    del ex
    # the process goes on: a fresh, valid execution of the same FMUs runs
    ex2 = CosimExecution.from_step_size(1_000_000)
    car2 = ex2.add_local_slave(CosimLocalSlave(CAR, "car2"))
    road2 = ex2.add_local_slave(CosimLocalSlave(ROAD, "road2"))
    for o, i in (("z", "z_y"), ("v", "v_y"), ("a", "a_y")):
        ex2.connect_real_variables(road2, ROAD_VR[o], car2, CAR_VR[i])
    obs2 = CosimObserver.create_last_value()
    ex2.add_observer(obs2)
    out["after_ok"] = bool(ex2.simulate_until(int(2.0e9)))
    out["after_outputs"] = obs2.last_real_values(car2, [CAR_VR[n] for n in OUTPUTS])
    return out


if __name__ == "__main__":
    log_output_level(CosimLogLevel.WARNING)
    result = run(json.loads(sys.argv[1]))
    print("RESULT " + json.dumps(result), flush=True)

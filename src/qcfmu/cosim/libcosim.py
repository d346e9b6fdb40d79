"""A second co-simulation engine: OSP libcosim (PyPI ``libcosimpy``) runs the two FMUs.

``simulate(road, params, stop_time, comm_step)`` builds a libcosim execution with
its fixed-step algorithm, loads the FMUs of :mod:`qcfmu.cosim.system`
as local slaves, connects ``road.z -> car.z_y``, ``road.v -> car.v_y``,
``road.a -> car.a_y``, sets the parameters as initial values, records every car
output and the road's outputs with a time-series observer and returns a
:class:`qcfmu.results.Result` with the columns of :mod:`qcfmu.cosim.master`.

What libcosim does (libcosim 0.11.2 as shipped in libcosimpy 0.0.6; see
``fixed_step_algorithm.cpp`` and ``slave_simulator.cpp``):

- Time is an integer number of nanoseconds; the communication step must be a
  whole number of nanoseconds (1 ms = 1 000 000 ns).
- Jacobi stepping: every slave steps ``[t_k, t_k + h]`` in parallel with the
  inputs it was given at ``t_k``; after all steps the outputs are transferred
  to the connected inputs, which the slaves receive just before their next
  ``fmi2DoStep``.  The road has no inputs, so this is exactly what the fmpy
  master does -- except that libcosim **cannot shorten a step** to land on the
  road's ``next_break``.  When every breakpoint is a multiple of the step
  (the paper's default case: the wheel meets the 1 m bump at 0.36 s and leaves
  it at 0.72 s), the car's states agree with the fmpy master to rounding.
  Otherwise the car holds the old road piece's polynomial across the
  breakpoint for the rest of that step: for validate's off-grid bump (L =
  1.37 m, 33.3 km/h, d = 1.2345 m) 1.3e-5 m in z_u and 3e-6 m in z_h at 1 ms,
  against 4e-8 m with the fmpy master, and no convergence order to speak of.
- The observer reads a slave's outputs right after its ``fmi2DoStep``
  (``slave_simulator::do_step``: set inputs, doStep, get outputs) and *before*
  the new inputs are set.  So the car's direct-feedthrough outputs -- the
  accelerations ``a_s``, ``a_u`` and ``tire_deflection``, ``tire_force`` (the
  outputs whose ModelStructure dependencies list ``z_y`` or ``F_act``) -- are
  reported as the car computes them from its own second-order hold of the road
  at ``t_{k+1}``, i.e. the left-hand limit.  On smooth road pieces that differs
  from the road's value by the hold error (|z'''| h^3 / 6, about 1e-8 m for the
  city bump at 10 km/h); at a breakpoint where z_y jumps (the step) it is the
  value before the jump.  The fmpy master sets the new inputs first and reads
  the right-hand limits.  ``a_h``, ``a_b`` and every state are unaffected.
  At t = 0 libcosim sets the inputs before reading (initialisation
  iterations), so row 0 is the right-hand value.
- The car's input variables as seen by the observer lag one step (they are
  read back from the car after its step); the ``z_y, v_y, a_y`` columns are
  therefore taken from the road's outputs at the same time point, which are
  the values the car receives for the step starting there (as in cosim).

``Result.meta["feedthrough"]`` records this ("left-hand: read after doStep,
before the new inputs").
"""

from __future__ import annotations

import ctypes
import math
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from qcfmu.core.parameters import DEFAULT_STEP, car_parameters
from qcfmu.core.road import RoadSpec
from qcfmu.cosim import scratch
from qcfmu.cosim.system import (
    CAR,
    CAR_COLUMNS,
    CAR_OUTPUTS,
    CONNECTIONS,
    QUARTER_CAR_ON_ROAD,
    ROAD,
    VALUE_TYPES,
    existing_fmu,
    fmu_files,
)
from qcfmu.results import COLUMNS, Result, check_force, check_time_grid

_NS = 1_000_000_000


class LibcosimError(RuntimeError):
    """libcosim refused a call or a step; the message carries libcosim's last error."""


def last_error() -> str:
    from libcosimpy._internal import get_last_error_message  # heavy: libcosimpy

    try:
        return get_last_error_message() or "no message"
    except Exception:  # pragma: no cover - defensive
        return "no message"


def quiet_logging() -> None:
    """libcosim logs every warning to stderr by default; keep errors only."""
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level  # heavy: libcosimpy

    log_output_level(CosimLogLevel.ERROR)


def to_nanoseconds(seconds: float, what: str) -> int:
    """``seconds`` as an integer number of ns; ValueError if it is not one (within 1e-6 ns)."""
    if not (isinstance(seconds, (int, float)) and math.isfinite(seconds) and seconds > 0):
        raise ValueError(f"{what} = {seconds!r} s is outside its allowed range (0, inf) s")
    ns = round(seconds * _NS)
    if ns < 1 or abs(ns - seconds * _NS) > 1e-6 * max(1.0, abs(ns)):
        raise ValueError(
            f"{what} = {seconds!r} s is not a whole number of nanoseconds; "
            f"libcosim counts time in integer ns (allowed: multiples of 1e-9 s)"
        )
    return ns


def real_samples(observer, slave: int, vr: int, n: int):
    """(time points [ns], values) of a time-series observer, all n of them.

    libcosimpy's ``time_series_real_samples`` trims its result by counting zero
    step numbers, which drops a sample when the first one is step 0; this
    calls libcosimc directly and trusts its returned count.
    """
    from libcosimpy._internal import libcosimc  # heavy: libcosimpy

    f = libcosimc().cosim_observer_slave_get_real_samples
    f.restype = ctypes.c_int64
    f.argtypes = [
        ctypes.c_void_p,
        ctypes.c_int,
        ctypes.c_uint32,
        ctypes.c_int64,
        ctypes.c_size_t,
        ctypes.POINTER(ctypes.c_double),
        ctypes.POINTER(ctypes.c_int64),
        ctypes.POINTER(ctypes.c_int64),
    ]
    values = (ctypes.c_double * n)()
    steps = (ctypes.c_int64 * n)()
    times = (ctypes.c_int64 * n)()
    ptr = ctypes.cast(observer.ptr(), ctypes.c_void_p)
    got = f(ptr, slave, vr, 0, n, values, steps, times)
    if got < 0:
        raise LibcosimError(f"reading samples of variable {vr} of slave {slave}: {last_error()}")
    return np.frombuffer(times, np.int64)[:got].copy(), np.frombuffer(values)[:got].copy()


def variable_refs(execution, slave: int) -> dict[str, int]:
    return {v.name.decode(): v.reference for v in execution.slave_variables(slave)}


def observe_and_run(execution, car: int, road: int, stop: float, h_ns: int, every=1, meta=None):
    """Observe every car output and the road's connected outputs, run the execution to the
    last whole step at or before ``stop`` [s], and collect its samples into a Result."""
    from libcosimpy.CosimEnums import CosimVariableType  # heavy: libcosimpy
    from libcosimpy.CosimObserver import CosimObserver  # heavy: libcosimpy

    n_steps = int(math.floor(stop / (h_ns / _NS) + 1e-9))
    n = n_steps + 1
    refs = {car: variable_refs(execution, car), road: variable_refs(execution, road)}
    observed = [(car, CAR.name, name, col) for name, col in zip(CAR_OUTPUTS, CAR_COLUMNS)]
    observed += [(road, ROAD.name, out, inp) for out, inp in CONNECTIONS]
    observer = CosimObserver.create_time_series(buffer_size=n)  # default: 10000
    execution.add_observer(observer)
    for slave, comp, name, _ in observed:
        if not observer.start_time_series(slave, refs[slave][name], CosimVariableType.REAL):
            raise LibcosimError(f"observing {comp}.{name}: {last_error()}")
    ok = execution.simulate_until(n_steps * h_ns)
    status = execution.status()
    if not ok or status.error_code != 0 or status.current_time != n_steps * h_ns:
        raise LibcosimError(
            f"libcosim simulation stopped at t = {status.current_time / _NS:g} s "
            f"(target {n_steps * h_ns / _NS:g} s): {last_error()}"
        )
    sig, times = {}, None
    for slave, comp, name, column in observed:
        t, sig[column] = real_samples(observer, slave, refs[slave][name], n)
        if len(sig[column]) != n:
            raise LibcosimError(
                f"libcosim observer returned {len(sig[column])} samples of {comp}.{name}, "
                f"expected {n}"
            )
        times = t if slave == car else times
    if not np.array_equal(times - times[0], np.arange(n, dtype=np.int64) * h_ns):
        raise LibcosimError("libcosim observer time points are not the fixed step grid")
    return Result(
        time=(h_ns / _NS) * every * np.arange(len(range(0, n, every))),
        signals={c: sig[c][::every].copy() for c in COLUMNS},
        meta={
            "source": "libcosim",
            "comm_step": h_ns / _NS,
            "feedthrough": "left-hand: read after doStep, before the new inputs",
            **(meta or {}),
        },
    )


def simulate(
    road: RoadSpec,
    params: Mapping[str, float] | None = None,
    stop_time: float | None = None,
    comm_step: float = DEFAULT_STEP,
    *,
    output_every: int = 1,
    F_act: float = 0.0,
    fmus: Mapping[str, str | Path | None] | None = None,
) -> Result:
    """Co-simulate ``road`` -> car in libcosim from 0 to ``stop_time`` [s].

    The arguments and Result columns of :func:`qcfmu.cosim.master.simulate` without a
    controller (start time 0).  ``comm_step`` must be a whole number of nanoseconds.
    """
    from libcosimpy.CosimExecution import CosimExecution  # heavy: libcosimpy
    from libcosimpy.CosimSlave import CosimLocalSlave  # heavy: libcosimpy

    p = car_parameters(params)
    h_ns = to_nanoseconds(comm_step, "communication step")
    stop = road.default_stop_time if stop_time is None else stop_time
    check_time_grid(0.0, stop, comm_step, output_every)
    force = check_force(F_act)
    files = fmu_files(QUARTER_CAR_ON_ROAD, fmus)
    car_path, road_path = existing_fmu(files[CAR.name]), existing_fmu(files[ROAD.name])
    quiet_logging()
    with scratch.redirect():  # libcosim unpacks the FMUs into $TMPDIR
        execution = CosimExecution.from_step_size(h_ns)
        car = execution.add_local_slave(CosimLocalSlave(str(car_path.resolve()), CAR.name))
        rd = execution.add_local_slave(CosimLocalSlave(str(road_path.resolve()), ROAD.name))
    if car < 0 or rd < 0:
        raise LibcosimError(f"libcosim could not load the FMUs: {last_error()}")
    cv, rv = variable_refs(execution, car), variable_refs(execution, rd)
    car_values = {**p, "F_act": force} if force else p
    for slave, comp, refs, values in (
        (car, CAR, cv, car_values),
        (rd, ROAD, rv, road.fmu_parameters()),
    ):
        kinds = {v.name: v.kind for v in comp.info.variables}
        for name, value in values.items():
            initial_value = getattr(execution, f"{kinds[name].lower()}_initial_value")
            if not initial_value(slave, refs[name], VALUE_TYPES[kinds[name]](value)):
                raise LibcosimError(f"setting {comp.name}.{name} = {value!r}: {last_error()}")
    for out, inp in CONNECTIONS:
        if execution.connect_real_variables(rd, rv[out], car, cv[inp]) != 0:
            raise LibcosimError(f"connecting road.{out} -> car.{inp}: {last_error()}")
    meta = {"road": road, "params": dict(p), "engine": "libcosim"}
    return observe_and_run(execution, car, rd, stop, h_ns, output_every, meta)

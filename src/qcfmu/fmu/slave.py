"""Helpers shared by the two pythonfmu slaves (bundled into both FMUs).

pythonfmu turns any Python exception into fmi2Fatal and destroys the instance,
and it only listens to ``do_step``'s return value (it cannot return fmi2Error
from any other callback).  So the slaves never raise: a bad value is stored,
the error is logged through the FMI logger at fmi2Error status (naming the
variable, the value and the allowed range) and kept as the instance's fault,
and every later ``do_step`` answers fmi2Discard, until fmi2Reset.  The importer
sees the messages when it instantiates with logging on.  See "fault handling"
below and docs/faults.md.
"""

from __future__ import annotations

import math

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Status

from .interface import Var

_CAUSALITY = {c.name: c for c in Fmi2Causality}
_VARIABILITY = {v.name: v for v in Fmi2Variability}
_INITIAL = {i.name: i for i in Fmi2Initial}

#: Tolerance on a doStep's currentTime against the expected time [s].
TIME_TOLERANCE = 1.0e-9


def register_table(slave, table: tuple[Var, ...], getters: dict, setters: dict) -> None:
    """Register every variable of ``table`` on ``slave`` in table order.

    ``getters[name]`` / ``setters[name]`` are callables; a variable without a
    setter is read-only (outputs).
    """
    for var in table:
        cls = Real if var.kind == "Real" else Integer
        kw = dict(causality=_CAUSALITY[var.causality], variability=_VARIABILITY[var.variability],
                  description=var.description, getter=getters[var.name],
                  setter=setters.get(var.name))
        if var.initial is not None:
            kw["initial"] = _INITIAL[var.initial]
        if var.start is not None:
            kw["start"] = var.start
        slave.register_variable(cls(var.name, **kw))


def log_error(slave, message: str) -> None:
    slave.log(message, Fmi2Status.error)


def check_step(slave, expected_time: float, current_time: float, step_size: float) -> str | None:
    """A message if the doStep arguments are invalid, else None (the step is then discarded)."""
    tol = TIME_TOLERANCE + 1e-12 * abs(expected_time)
    if 0.0 < step_size <= MAX_STEP and abs(current_time - expected_time) <= tol:
        return None
    if not 0.0 < step_size <= MAX_STEP:    # also NaN
        return (f"doStep: communicationStepSize = {step_size!r} s is outside its allowed "
                f"range (0, {MAX_STEP:g}] s; step discarded")
    if not math.isfinite(current_time):
        return (f"doStep: currentCommunicationPoint = {current_time!r} s is not finite; "
                f"step discarded")
    return (f"doStep: currentCommunicationPoint = {current_time!r} s, but the FMU is at "
            f"t = {expected_time!r} s (allowed mismatch {tol:g} s); this FMU cannot "
            f"rewind or skip time (use fmi2Reset or fmi2SetFMUstate); step discarded")


class ValueTable:
    """Values of a slave's variables by value reference, with fast get/set.

    ``vals[vr]`` holds every variable's current value; outputs are rewritten
    by the slave's ``_refresh`` when ``slave._dirty`` is set.  ``setters[vr]``
    is None for read-only variables.
    """

    def __init__(self, table: tuple[Var, ...]):
        self.vals = [float(v.start) if v.start is not None else 0.0 for v in table]
        self.real = frozenset(i for i, v in enumerate(table) if v.kind == "Real")
        self.integer = frozenset(i for i, v in enumerate(table) if v.kind == "Integer")
        self.names = [v.name for v in table]
        self.kinds = [v.kind for v in table]
        self.causality = [v.causality for v in table]
        self.setters: list = [None] * len(table)



# -- fault handling (docs/faults.md) --------------------------------------------------------
#
# What pythonfmu 0.7.0 does with a slave's callbacks (pythonfmu-export
# PySlaveInstance.cpp and cppfmu fmi_functions.cpp):
#
# - A callback that raises: handle_py_exception logs "Fatal py exception
#   encountered", releases the Python instance *and class*, and throws
#   cppfmu::FatalError, so the FMI function returns fmi2Fatal.  The instance is
#   dead: only fmi2FreeInstance is safe (even fmi2Reset would re-create it from
#   the released class).  Messages the callback queued are still delivered.
# - No Python-level way leads to fmi2Error: Python errors only ever become
#   FatalError.  Every callback except do_step has its return value ignored, so
#   fmi2SetReal, fmi2ExitInitializationMode, ... answer fmi2OK or fmi2Fatal.
#   do_step's truth value gives fmi2OK or fmi2Discard.
# - Value references arrive as C int (Py_BuildValue("i")): 4294967295 arrives
#   as -1.  A get_* callback must return a list with one item per reference.
# - Messages queued with Fmi2Slave.log reach the importer's logger (with the
#   status given) after the callback returns; fmi2Reset re-creates the Python
#   object (a fresh __init__, so a fresh, fault-free instance).
#
# Hence the rule of both slaves: no exception ever leaves a callback.  An error
# is logged at fmi2Error status naming the callback, the variable, the value
# and the allowed range, and is remembered as the instance's *fault*; every
# later doStep answers fmi2Discard and repeats it, until fmi2Reset (or an
# fmi2SetFMUstate of a state taken before the fault).  A problem with one
# doStep's own arguments or inputs (step size, current time, a non-finite
# input) discards that step only: the state is untouched and the master may
# retry.

#: Largest communication step a doStep accepts [s].
MAX_STEP = 1.0e6
#: Key of the placeholder state returned when a state cannot be (de)serialised.
BAD_STATE = "__qcfmu_invalid_state__"


def fault(slave, message: str) -> None:
    """Log ``message`` at fmi2Error and keep the first fault (doStep then discards)."""
    if slave._fault is None:
        slave._fault = message
    slave.log(message, Fmi2Status.error)


def unexpected(slave, where: str, exc: BaseException) -> None:
    """A fault for an exception that no check caught (a bug or a numerical accident)."""
    fault(slave, f"{where}: internal error {type(exc).__name__}: {exc}; the instance "
                 f"refuses to step until fmi2Reset")


def step_refusal(slave, current_time, step_size) -> bool:
    """The checks every doStep starts with; True when this step must be discarded.

    Refuses (and logs why) a step while the instance holds a fault, before
    initialisation, or with a bad step size or current time.
    """
    if slave._fault is not None:
        return not refused(slave)
    if not slave._initialized:
        log_error(slave, "doStep called before fmi2ExitInitializationMode; step discarded")
        return True
    problem = check_step(slave, slave._time, current_time, step_size)
    if problem is not None:
        log_error(slave, problem)
        return True
    return False


def refused(slave) -> bool:
    """The doStep refusal: log it; False (fmi2Discard)."""
    slave.log(f"doStep refused: {slave._fault}; call fmi2Reset to start again", Fmi2Status.error)
    return False


def _vr_text(table: ValueTable, vr: int) -> str:
    if 0 <= vr < len(table.names):
        return f"{table.names[vr]} (value reference {vr})"
    return (f"value reference {vr & 0xFFFFFFFF}, which does not exist (this FMU's value "
            f"references are 0..{len(table.names) - 1})")


def _why_not(table: ValueTable, vr: int, kind: str, setting: bool) -> str:
    """Why ``vr`` cannot be got/set as ``kind``."""
    if not 0 <= vr < len(table.names):
        return _vr_text(table, vr)
    actual = table.kinds[vr]
    if actual != kind:
        return (f"{_vr_text(table, vr)} is of type {actual}, not {kind}; use "
                f"fmi2{'Set' if setting else 'Get'}{actual}")
    return f"{_vr_text(table, vr)} is an {table.causality[vr]}; it cannot be set"


def _bad_get(slave, call: str, kind: str, vrs, default):
    t = slave._table
    bad = next(vr for vr in vrs if not (0 <= vr < len(t.kinds) and t.kinds[vr] == kind))
    fault(slave, f"{call}: {_why_not(t, bad, kind, False)}; {default!r} returned for it")


def fast_get_real(slave, vrs):
    """Fmi2Slave.get_real without per-variable getter calls (never raises)."""
    try:
        if slave._dirty:
            slave._refresh()
        t = slave._table
        vals = t.vals
        if t.real.issuperset(vrs):
            return [vals[vr] for vr in vrs]
        _bad_get(slave, "fmi2GetReal", "Real", vrs, math.nan)
        return [vals[vr] if vr in t.real else math.nan for vr in vrs]
    except Exception as exc:  # noqa: BLE001 - nothing may reach pythonfmu
        unexpected(slave, "fmi2GetReal", exc)
        return [math.nan] * len(vrs)


def fast_set_real(slave, vrs, values):
    """Fmi2Slave.set_real through the table's setters (never raises)."""
    try:
        t = slave._table
        setters = t.setters
        for vr, value in zip(vrs, values):
            f = setters[vr] if (vr in t.real) else None
            if f is None:
                fault(slave, f"fmi2SetReal: {_why_not(t, vr, 'Real', True)} (value {value!r} "
                             f"ignored)")
                continue
            f(value)
    except Exception as exc:  # noqa: BLE001
        unexpected(slave, "fmi2SetReal", exc)


def safe_get_integer(slave, vrs):
    try:
        t = slave._table
        if not t.integer.issuperset(vrs):
            _bad_get(slave, "fmi2GetInteger", "Integer", vrs, 0)
        return [int(slave.vars[vr].getter()) if vr in t.integer else 0 for vr in vrs]
    except Exception as exc:  # noqa: BLE001
        unexpected(slave, "fmi2GetInteger", exc)
        return [0] * len(vrs)


def safe_set_integer(slave, vrs, values):
    try:
        t = slave._table
        for vr, value in zip(vrs, values):
            f = t.setters[vr] if vr in t.integer else None
            if f is None:
                fault(slave, f"fmi2SetInteger: {_why_not(t, vr, 'Integer', True)} (value "
                             f"{value!r} ignored)")
                continue
            f(value)
    except Exception as exc:  # noqa: BLE001
        unexpected(slave, "fmi2SetInteger", exc)


def _no_such_kind(kind: str, default):
    def get(slave, vrs):
        try:
            if len(vrs):
                _bad_get(slave, f"fmi2Get{kind}", kind, vrs, default)
        except Exception as exc:  # noqa: BLE001
            unexpected(slave, f"fmi2Get{kind}", exc)
        return [default] * len(vrs)

    def set_(slave, vrs, values):
        try:
            for vr, value in zip(vrs, values):
                fault(slave, f"fmi2Set{kind}: {_why_not(slave._table, vr, kind, True)} (value "
                             f"{value!r} ignored)")
        except Exception as exc:  # noqa: BLE001
            unexpected(slave, f"fmi2Set{kind}", exc)

    return get, set_


safe_get_boolean, safe_set_boolean = _no_such_kind("Boolean", False)
safe_get_string, safe_set_string = _no_such_kind("String", "")


def _guard(method, call: str):
    def guarded(self, *args):
        try:
            return method(self, *args)
        except Exception as exc:  # noqa: BLE001
            unexpected(self, call, exc)
            return None

    guarded.__name__ = method.__name__
    guarded.__doc__ = method.__doc__
    guarded._qcfmu_guarded = True
    return guarded


def _guard_setup(method):
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        try:
            if not math.isfinite(start_time):
                fault(self, f"fmi2SetupExperiment: startTime = {start_time!r} s is outside "
                            f"its allowed range: a finite time")
                return
            method(self, start_time, stop_time, tolerance)
        except Exception as exc:  # noqa: BLE001
            unexpected(self, "fmi2SetupExperiment", exc)

    setup_experiment._qcfmu_guarded = True
    return setup_experiment


def _guard_terminate(method):
    def terminate(self):
        try:
            method(self)
        except Exception as exc:  # noqa: BLE001
            unexpected(self, "fmi2Terminate", exc)
        if self._fault is None:     # not an error: doStep after fmi2Terminate is refused
            self._fault = "the instance is terminated (fmi2Terminate was called)"

    terminate._qcfmu_guarded = True
    return terminate


def _guard_get_state(method):
    def _get_fmu_state(self):
        try:
            return method(self)
        except Exception as exc:  # noqa: BLE001
            unexpected(self, "fmi2GetFMUstate", exc)
            return {BAD_STATE: f"fmi2GetFMUstate failed ({type(exc).__name__}: {exc})"}

    _get_fmu_state._qcfmu_guarded = True
    return _get_fmu_state


def _guard_set_state(method):
    def _set_fmu_state(self, state):
        try:
            if isinstance(state, dict) and BAD_STATE in state:
                fault(self, f"fmi2SetFMUstate: not a usable state: {state[BAD_STATE]}; "
                            f"state not restored")
                return
            method(self, state)
        except Exception as exc:  # noqa: BLE001
            fault(self, f"fmi2SetFMUstate: the state is not a state of this FMU "
                        f"({type(exc).__name__}: {exc}); the instance may be partly restored: "
                        f"set a valid state or call fmi2Reset")

    _set_fmu_state._qcfmu_guarded = True
    return _set_fmu_state


def _guard_to_bytes(func):
    # A staticmethod (called on the class, no instance to log through): a state
    # that cannot be serialised becomes a placeholder that fmi2SetFMUstate reports.
    def to_bytes(state):
        try:
            return func(state)
        except Exception as exc:  # noqa: BLE001
            return func({BAD_STATE: f"fmi2SerializeFMUstate failed ({type(exc).__name__}: "
                                    f"{exc})"})

    to_bytes._qcfmu_guarded = True
    return staticmethod(to_bytes)


def _guard_from_bytes(func):
    def from_bytes(data):
        try:
            return func(data)
        except Exception as exc:  # noqa: BLE001
            return {BAD_STATE: f"fmi2DeSerializeFMUstate: these {len(data)} bytes are not a "
                               f"serialised state of this FMU ({type(exc).__name__}: {exc})"}

    from_bytes._qcfmu_guarded = True
    return staticmethod(from_bytes)


def harden(cls):
    """Make every FMI callback of slave class ``cls`` exception-safe; returns ``cls``.

    The per-step callbacks (do_step, get_real, set_real) are not wrapped (a
    wrapper costs a call per step): the slaves catch inside them, and
    fast_get_real / fast_set_real do so too.  Everything else is wrapped here:
    an exception becomes a logged fault; get_integer/boolean/string and
    set_integer/boolean/string check kinds and value references; state
    (de)serialisation of garbage gives a placeholder that fmi2SetFMUstate
    reports instead of applying.
    """
    for name, call in (("enter_initialization_mode", "fmi2EnterInitializationMode"),
                       ("exit_initialization_mode", "fmi2ExitInitializationMode")):
        method = getattr(cls, name)
        if not getattr(method, "_qcfmu_guarded", False):
            setattr(cls, name, _guard(method, call))
    wrappers = {"setup_experiment": _guard_setup, "terminate": _guard_terminate,
                "_get_fmu_state": _guard_get_state, "_set_fmu_state": _guard_set_state}
    for name, wrap in wrappers.items():
        method = getattr(cls, name)
        if not getattr(method, "_qcfmu_guarded", False):
            setattr(cls, name, wrap(method))
    for name, wrap in (("_fmu_state_to_bytes", _guard_to_bytes),
                       ("_fmu_state_from_bytes", _guard_from_bytes)):
        func = getattr(cls, name)   # a staticmethod read through the class: the function
        if not getattr(func, "_qcfmu_guarded", False):
            setattr(cls, name, wrap(func))
    safe = {"get_integer": safe_get_integer, "set_integer": safe_set_integer,
            "get_boolean": safe_get_boolean, "set_boolean": safe_set_boolean,
            "get_string": safe_get_string, "set_string": safe_set_string}
    for name, func in safe.items():
        if name not in cls.__dict__:
            setattr(cls, name, func)
    return cls

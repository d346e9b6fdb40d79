"""Helpers shared by the two pythonfmu slaves (bundled into both FMUs).

pythonfmu turns any Python exception into fmi2Fatal and destroys the instance,
and it only listens to ``do_step``'s return value.  So the slaves never raise:
a bad value is stored, the error is logged through the FMI logger (naming the
variable, the value and the allowed range), and the next ``do_step`` answers
fmi2Discard.  The importer sees the message when it instantiates with logging on.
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
    """A message if the doStep arguments are invalid, else None."""
    tol = TIME_TOLERANCE + 1e-12 * abs(expected_time)
    if 0.0 < step_size < math.inf and abs(current_time - expected_time) <= tol:
        return None
    if not (math.isfinite(step_size) and step_size > 0.0):
        return (f"doStep: communicationStepSize = {step_size!r} s is outside its allowed "
                f"range (0, inf) s")
    if not math.isfinite(current_time):
        return f"doStep: currentCommunicationPoint = {current_time!r} s is not finite"
    if abs(current_time - expected_time) > tol:
        return (f"doStep: currentCommunicationPoint = {current_time!r} s, but the FMU is at "
                f"t = {expected_time!r} s (allowed mismatch {tol:g} s); this FMU cannot "
                f"rewind or skip time (use fmi2Reset or fmi2SetFMUstate)")
    return None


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
        self.setters: list = [None] * len(table)


def fast_get_real(slave, vrs):
    """Fmi2Slave.get_real without per-variable getter calls (never raises)."""
    if slave._dirty:
        slave._refresh()
    t = slave._table
    if not t.real.issuperset(vrs):
        bad = [vr for vr in vrs if vr not in t.real]
        log_error(slave, f"fmi2GetReal: value reference {bad[0]} is not a Real variable of "
                         f"this FMU (Real value references: 0..{len(t.vals) - 1} except "
                         f"{sorted(t.integer)})")
        vals = t.vals
        return [vals[vr] if vr in t.real else math.nan for vr in vrs]
    vals = t.vals
    return [vals[vr] for vr in vrs]


def fast_set_real(slave, vrs, values):
    """Fmi2Slave.set_real through the table's setters (never raises)."""
    t = slave._table
    setters = t.setters
    for vr, value in zip(vrs, values):
        f = setters[vr] if (vr in t.real) else None
        if f is None:
            log_error(slave, f"fmi2SetReal: value reference {vr} is not a settable Real "
                             f"variable of this FMU (value {value!r} ignored)")
            continue
        f(value)

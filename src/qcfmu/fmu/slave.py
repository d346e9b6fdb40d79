"""The base class of qcfmu's pythonfmu slaves (bundled into every FMU).

:class:`Slave` holds what the FMUs share: the value table (every variable
of an :class:`~qcfmu.fmu.interface.FmuInfo` by value reference), the lifecycle
state checked at every FMI call, the fault policy and the FMU-state save and
restore.  A slave subclasses it, names its interface (``info``) and binds it
to the code in ``core/`` through a few hooks (``compute_outputs``, ``advance``,
``check_parameters``, ``save``/``restore`` ...).

Lifecycle (FMI 2.0 co-simulation, in the manner of the Reference FMUs'
per-function state mask): every callback lists the states it is allowed in
(:data:`ALLOWED`).  A call in any other state is refused: it is logged at
fmi2Error status naming the call and the state, and the instance enters
``ERROR``.  pythonfmu 0.7.0 turns a Python exception into fmi2Fatal and only
listens to ``do_step``'s return value, so no callback ever raises, and the
refusal a master sees is fmi2Discard from every later doStep, until fmi2Reset
(which builds a fresh instance).  docs/faults.md states the whole policy.
"""

from __future__ import annotations

import enum
import math
import os
import sys
from collections.abc import Callable
from typing import Any

from pythonfmu import (
    DefaultExperiment,
    Fmi2Causality,
    Fmi2Initial,
    Fmi2Slave,
    Fmi2Variability,
    Integer,
    Real,
    String,
)
from pythonfmu.enums import Fmi2Status

from .. import __version__
from ..core.parameters import ParameterError
from .interface import FmuInfo, Var

#: Tolerance on a doStep's currentTime against the expected time [s].
TIME_TOLERANCE = 1.0e-9
#: Largest communication step a doStep accepts [s].
MAX_STEP = 1.0e6
#: Key of the placeholder state returned when a state cannot be (de)serialised.
BAD_STATE = "__qcfmu_invalid_state__"


class State(enum.Flag):
    """Where an instance is in the FMI 2.0 co-simulation call sequence."""

    INSTANTIATED = enum.auto()  #: after fmi2Instantiate or fmi2Reset
    INITIALIZATION_MODE = enum.auto()  #: between fmi2Enter- and fmi2ExitInitializationMode
    STEP_COMPLETE = enum.auto()  #: initialised; doStep allowed
    TERMINATED = enum.auto()  #: after fmi2Terminate
    ERROR = enum.auto()  #: holds a fault: only gets, states, terminate, reset


_SETTABLE = State.INSTANTIATED | State.INITIALIZATION_MODE | State.STEP_COMPLETE
_ANY = _SETTABLE | State.TERMINATED | State.ERROR
_STEP_COMPLETE = State.STEP_COMPLETE

#: The states each FMI function may be called in (fmi2Reset and fmi2FreeInstance are
#: handled by pythonfmu itself: always allowed).
ALLOWED: dict[str, State] = {
    "fmi2SetupExperiment": State.INSTANTIATED,
    "fmi2EnterInitializationMode": State.INSTANTIATED,
    "fmi2ExitInitializationMode": State.INITIALIZATION_MODE,
    "fmi2DoStep": State.STEP_COMPLETE,
    "fmi2Terminate": State.STEP_COMPLETE | State.ERROR,
    **{f"fmi2Set{kind}": _SETTABLE for kind in ("Real", "Integer", "Boolean", "String")},
    **{f"fmi2Get{kind}": _ANY for kind in ("Real", "Integer", "Boolean", "String")},
    "fmi2GetFMUstate": _ANY,
    "fmi2SetFMUstate": _ANY,
}

_CAUSALITY = {c.name: c for c in Fmi2Causality}
_VARIABILITY = {v.name: v for v in Fmi2Variability}
_INITIAL = {i.name: i for i in Fmi2Initial}


def _state_names(states: State) -> str:
    return ", ".join(s.name for s in State if s in states and s.name)


class ValueTable:
    """The current value of every variable of an interface, by value reference.

    ``vals[vr]`` holds each variable's value (outputs are rewritten by the
    slave's refresh); ``setters[vr]`` is None for read-only variables.
    """

    def __init__(self, table: tuple[Var, ...]):
        self.vals: list[Any] = [v.start if v.start is not None else 0.0 for v in table]
        self.real = frozenset(i for i, v in enumerate(table) if v.kind == "Real")
        self.integer = frozenset(i for i, v in enumerate(table) if v.kind == "Integer")
        self.string = frozenset(i for i, v in enumerate(table) if v.kind == "String")
        self.names = [v.name for v in table]
        self.kinds = [v.kind for v in table]
        self.causality = [v.causality for v in table]
        self.vr = {v.name: i for i, v in enumerate(table)}
        self.setters: list[Callable[[Any], None] | None] = [None] * len(table)

    def describe(self, vr: int) -> str:
        """'name (value reference n)', or why ``vr`` does not exist."""
        if 0 <= vr < len(self.names):
            return f"{self.names[vr]} (value reference {vr})"
        return (
            f"value reference {vr & 0xFFFFFFFF}, which does not exist (this FMU's value "
            f"references are 0..{len(self.names) - 1})"
        )

    def why_not(self, vr: int, kind: str, setting: bool) -> str:
        """Why ``vr`` cannot be got or set as a ``kind``."""
        if not 0 <= vr < len(self.names):
            return self.describe(vr)
        actual = self.kinds[vr]
        if actual != kind:
            return (
                f"{self.describe(vr)} is of type {actual}, not {kind}; use "
                f"fmi2{'Set' if setting else 'Get'}{actual}"
            )
        return f"{self.describe(vr)} is an {self.causality[vr]}; it cannot be set"


class Slave(Fmi2Slave):
    """An FMU slave with a value table, a checked lifecycle and a fault policy.

    Subclasses set ``info`` and implement :meth:`compute_outputs` and
    :meth:`advance`; the other hooks have defaults.  Attributes a subclass
    uses: ``p`` (parameters by name, as set), ``u`` (inputs by name), ``time``
    [s], ``state``, ``fault`` (the first fault's message, or None), ``vals``
    (the value table's values), ``outputs`` (the slice of ``vals`` that holds the
    outputs) and ``dirty`` (outputs must be recomputed).
    """

    info: FmuInfo  # set by each slave class (an instance may carry its own: a measured road)
    model: Any = None  # what build() made of the parameters
    author = "qcfmu"
    license = "MIT"
    version = __version__

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        info = self.info
        self.modelName = info.model_identifier
        self.default_experiment = DefaultExperiment(
            start_time=0.0, stop_time=info.stop_time, step_size=info.step_size
        )
        self.state = State.INSTANTIATED
        self.fault: str | None = None
        self.time = 0.0
        self.dirty = True
        self.table = table = ValueTable(info.variables)
        #: the last consecutive Real value references got (the next get of them is a slice)
        self._real_run: list[int] | None = None
        self.vals = table.vals
        variables = info.variables
        self.p: dict[str, Any] = {v.name: v.start for v in variables if v.causality == "parameter"}
        self.u: dict[str, Any] = {v.name: v.start for v in variables if v.causality == "input"}
        self.tunable = tuple(
            v.name for v in variables if v.causality == "parameter" and v.variability == "tunable"
        )
        outputs = [i for i, v in enumerate(variables) if v.causality == "output"]
        assert outputs == list(range(outputs[0], outputs[-1] + 1)), "outputs contiguous"
        self.outputs = slice(outputs[0], outputs[-1] + 1)  # the outputs in ``vals``
        for vr, var in enumerate(variables):
            setter: Callable[[Any], None] | None = None
            if var.causality == "parameter":
                setter = lambda value, n=var.name: self._set_parameter(n, value)  # noqa: E731
            elif var.causality == "input":
                setter = lambda value, n=var.name: self._set_input(n, value)  # noqa: E731
            table.setters[vr] = setter
            self._register(var, (lambda i=vr: self._value(i)), setter)

    def _register(self, var: Var, getter, setter) -> None:
        cls = {"Real": Real, "Integer": Integer, "String": String}[var.kind]
        kw: dict[str, Any] = dict(
            causality=_CAUSALITY[var.causality],
            variability=_VARIABILITY[var.variability],
            description=var.description,
            getter=getter,
            setter=setter,
        )
        if var.initial is not None:
            kw["initial"] = _INITIAL[var.initial]
        if var.start is not None:
            kw["start"] = var.start
        self.register_variable(cls(var.name, **kw))

    # -- hooks for subclasses --------------------------------------------------------------
    def compute_outputs(self) -> list[float]:
        """Every output, in table order, for the current values."""
        raise NotImplementedError

    def advance(self, t: float, h: float) -> bool:
        """Step from ``t`` by ``h`` (arguments already checked); False discards the step."""
        raise NotImplementedError

    def build(self) -> Any:
        """The model of the current parameters (a Road, a Controller): ParameterError if
        they are unusable.  Kept in ``model`` (None: not built yet)."""
        return None

    def check_parameters(self) -> list[str]:
        """At fmi2ExitInitializationMode: one message per unusable parameter ([] = fine);
        by default :meth:`build`'s."""
        try:
            self.model = self.build()
        except ParameterError as err:
            return [str(err)]
        return []

    def parameter_changed(self, name: str) -> None:
        """A parameter was set before initialisation (``self.p[name]`` is the new value);
        by default the model is built again when next needed."""
        self.model = None

    def tune(self, name: str, value: Any) -> None:
        """A tunable parameter set after initialisation: check, apply or ``fail``."""

    def input_changed(self, name: str) -> None:
        """An input was set (``self.u[name]`` is the new value)."""

    def save(self) -> dict[str, Any]:
        """The subclass's part of the FMU state, JSON-able."""
        return {}

    def restore(self, state: dict[str, Any]) -> None:
        """Check and apply the subclass's part of ``state`` (raise ValueError if not ours)."""

    def built(self, where: str | None = None) -> Any:
        """The model, built when first needed; None while the parameters are unusable
        (then, with ``where``, a fault naming it and why)."""
        if self.model is None:
            try:
                self.model = self.build()
            except ParameterError as err:
                if where is not None:
                    self.fail(f"{where}: {err}")
        return self.model

    # -- fault policy (docs/faults.md) ------------------------------------------------------
    def bad_inputs(self, t: float) -> bool:
        """Whether an input is not finite; if so, the step from ``t`` is discarded (logged)."""
        bad = [n for n, value in self.u.items() if not math.isfinite(value)]
        if bad:
            self.log_error(
                "; ".join(
                    f"input {n} = {self.u[n]!r} is outside its allowed range: a finite value"
                    for n in bad
                )
                + f"; step from t = {t!r} s discarded"
            )
        return bool(bad)

    def log_error(self, message: str) -> None:
        """Log at fmi2Error without a fault (a step discarded, the instance goes on)."""
        self.log(message, Fmi2Status.error)

    def fail(self, message: str) -> None:
        """Log ``message`` at fmi2Error and enter ERROR (the first fault is kept)."""
        if self.fault is None:
            self.fault = message
        self.state = State.ERROR
        self.log(message, Fmi2Status.error)

    def unexpected(self, where: str, exc: BaseException) -> None:
        """A fault for an exception no check caught (a bug or a numerical accident)."""
        self.fail(
            f"{where}: internal error {type(exc).__name__}: {exc}; the instance "
            f"refuses to step until fmi2Reset"
        )

    def allowed(self, call: str) -> bool:
        """Is ``call`` allowed in the current state?  If not, refuse it (ERROR)."""
        if self.state in ALLOWED[call]:
            return True
        self.refuse(call)
        return False

    def refuse(self, call: str) -> None:
        """Log why ``call`` is not allowed now; the instance enters ERROR.

        Except a doStep before initialisation, which discards that step only.
        """
        name = "doStep" if call == "fmi2DoStep" else call
        if self.state is State.TERMINATED:
            self.fault = "the instance is terminated (fmi2Terminate was called)"
            self.state = State.ERROR
        if self.state is State.ERROR:
            self.log_error(f"{name} refused: {self.fault}; call fmi2Reset to start again")
            return
        if call == "fmi2DoStep":  # before initialisation: that step only (the state stays)
            self.log_error("doStep called before fmi2ExitInitializationMode; step discarded")
            return
        self.fail(
            f"{call}: illegal call sequence: not allowed in state {self.state.name} "
            f"(allowed in {_state_names(ALLOWED[call])}); the instance refuses to step "
            f"until fmi2Reset"
        )

    # -- values --------------------------------------------------------------------------
    def _value(self, vr: int):
        if self.dirty:
            self.refresh()
        return self.vals[vr]

    def refresh(self) -> None:
        """Recompute the outputs into the value table."""
        self.vals[self.outputs] = self.compute_outputs()
        self.dirty = False

    def _set_parameter(self, name: str, value: Any) -> None:
        if self.state is _STEP_COMPLETE:
            if name in self.tunable:
                self.tune(name, value)
            else:
                only = ""
                if self.tunable:
                    verb = "is" if len(self.tunable) == 1 else "are"
                    only = f"; only {', '.join(self.tunable)} {verb} tunable"
                self.fail(
                    f"parameter {name} is fixed: it cannot change after initialisation "
                    f"(value {value!r} ignored){only}"
                )
            return
        self.p[name] = value
        self.vals[self.table.vr[name]] = value
        self.parameter_changed(name)
        self.dirty = True

    def _set_input(self, name: str, value: Any) -> None:
        self.u[name] = value
        self.vals[self.table.vr[name]] = value
        self.input_changed(name)
        self.dirty = True

    def _bad_get(self, call: str, kind: str, vrs, default) -> None:
        t = self.table
        bad = next(vr for vr in vrs if not (0 <= vr < len(t.kinds) and t.kinds[vr] == kind))
        self.fail(f"{call}: {t.why_not(bad, kind, False)}; {default!r} returned for it")

    def get_real(self, vrs):
        try:
            if self.dirty:
                self.refresh()
            if vrs == self._real_run:  # a master's per-step get: one slice
                return self.vals[vrs[0] : vrs[0] + len(vrs)]
            t = self.table
            vals = self.vals
            if t.real.issuperset(vrs):
                if vrs and vrs == list(range(vrs[0], vrs[0] + len(vrs))):
                    self._real_run = list(vrs)
                return [vals[vr] for vr in vrs]
            self._bad_get("fmi2GetReal", "Real", vrs, math.nan)
            return [vals[vr] if vr in t.real else math.nan for vr in vrs]
        except Exception as exc:  # noqa: BLE001 - nothing may reach pythonfmu
            self.unexpected("fmi2GetReal", exc)
            return [math.nan] * len(vrs)

    def _get(self, kind: str, kinds: frozenset, cast, default, vrs):
        try:
            if not kinds.issuperset(vrs):
                self._bad_get(f"fmi2Get{kind}", kind, vrs, default)
            return [cast(self.vals[vr]) if vr in kinds else default for vr in vrs]
        except Exception as exc:  # noqa: BLE001
            self.unexpected(f"fmi2Get{kind}", exc)
            return [default] * len(vrs)

    def get_integer(self, vrs):
        return self._get("Integer", self.table.integer, int, 0, vrs)

    def get_boolean(self, vrs):
        return self._get("Boolean", frozenset(), bool, False, vrs)

    def get_string(self, vrs):
        return self._get("String", self.table.string, str, "", vrs)

    def _set(self, call: str, kind: str, kinds: frozenset, vrs, values) -> None:
        try:
            settable = self.state in ALLOWED[call]
            if not settable and self.state is not State.ERROR:
                self.refuse(call)
                return
            setters = self.table.setters
            for vr, value in zip(vrs, values):
                f = setters[vr] if vr in kinds else None
                if f is None:
                    self.fail(
                        f"{call}: {self.table.why_not(vr, kind, True)} (value {value!r} ignored)"
                    )
                elif settable:
                    f(value)
                else:  # ERROR: checked as always, but not applied
                    self.log_error(
                        f"{call} refused: {self.table.describe(vr)} = {value!r} "
                        f"ignored: {self.fault}; call fmi2Reset to start again"
                    )
        except Exception as exc:  # noqa: BLE001
            self.unexpected(call, exc)

    def set_real(self, vrs, values):
        self._set("fmi2SetReal", "Real", self.table.real, vrs, values)

    def set_integer(self, vrs, values):
        self._set("fmi2SetInteger", "Integer", self.table.integer, vrs, values)

    def set_boolean(self, vrs, values):
        self._set("fmi2SetBoolean", "Boolean", frozenset(), vrs, values)

    def set_string(self, vrs, values):
        self._set("fmi2SetString", "String", self.table.string, vrs, values)

    # -- the call sequence -------------------------------------------------------------------
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        try:
            if not self.allowed("fmi2SetupExperiment"):
                return
            if not math.isfinite(start_time):
                self.fail(
                    f"fmi2SetupExperiment: startTime = {start_time!r} s is outside its "
                    f"allowed range: a finite time"
                )
                return
            self.time = float(start_time)
            self.dirty = True
        except Exception as exc:  # noqa: BLE001
            self.unexpected("fmi2SetupExperiment", exc)

    def enter_initialization_mode(self):
        try:
            if self.allowed("fmi2EnterInitializationMode"):
                self.state = State.INITIALIZATION_MODE
        except Exception as exc:  # noqa: BLE001
            self.unexpected("fmi2EnterInitializationMode", exc)

    def exit_initialization_mode(self):
        try:
            if not self.allowed("fmi2ExitInitializationMode"):
                return
            problems = self.check_parameters()
            for message in problems:  # each logged; the first is the fault
                self.fail(message)
            if not problems:
                self.state = State.STEP_COMPLETE
                self.dirty = True
        except Exception as exc:  # noqa: BLE001
            self.unexpected("fmi2ExitInitializationMode", exc)

    def do_step(self, current_time, step_size):
        try:  # nothing may reach pythonfmu: an exception there is fmi2Fatal
            t = self.time
            if (
                self.state is not _STEP_COMPLETE
                or not 0.0 < step_size <= MAX_STEP
                or current_time != t
                and not abs(current_time - t) <= TIME_TOLERANCE + 1e-12 * abs(t)
            ):
                return self._refuse_step(current_time, step_size)
            if self.advance(current_time, step_size):
                self.time = current_time + step_size
                return True
            return False
        except Exception as exc:  # noqa: BLE001
            self.unexpected(f"fmi2DoStep(t = {current_time!r} s, h = {step_size!r} s)", exc)
            return False

    def _refuse_step(self, current_time, step_size) -> bool:
        """Log why this doStep is refused; False (fmi2Discard).

        A bad step size or current time discards this step only; a doStep in a
        state other than STEP_COMPLETE is an illegal call (ERROR).
        """
        if self.state is not _STEP_COMPLETE:
            self.refuse("fmi2DoStep")
            return False
        expected = self.time
        tol = TIME_TOLERANCE + 1e-12 * abs(expected)
        if not 0.0 < step_size <= MAX_STEP:  # also NaN
            self.log_error(
                f"doStep: communicationStepSize = {step_size!r} s is outside its "
                f"allowed range (0, {MAX_STEP:g}] s; step discarded"
            )
        elif not math.isfinite(current_time):
            self.log_error(
                f"doStep: currentCommunicationPoint = {current_time!r} s is not "
                f"finite; step discarded"
            )
        else:
            self.log_error(
                f"doStep: currentCommunicationPoint = {current_time!r} s, but the FMU "
                f"is at t = {expected!r} s (allowed mismatch {tol:g} s); this FMU "
                f"cannot rewind or skip time (use fmi2Reset or fmi2SetFMUstate); "
                f"step discarded"
            )
        return False

    def terminate(self):
        try:
            if self.allowed("fmi2Terminate") and self.state is _STEP_COMPLETE:
                self.state = State.TERMINATED
        except Exception as exc:  # noqa: BLE001
            self.unexpected("fmi2Terminate", exc)

    # -- FMU state ---------------------------------------------------------------------------
    def _get_fmu_state(self):
        """Everything that decides this instance's future, as a JSON-able dict.

        pythonfmu keeps the dict as the fmi2FMUstate and serialises it with
        json (floats round-trip exactly; NaN and +-inf as NaN/Infinity, None as
        null).  p: the parameters as set; time; state (the lifecycle state's
        name), initialized and fault; then the subclass's :meth:`save`.
        """
        try:
            return {
                "p": dict(self.p),
                "time": self.time,
                "state": self.state.name,
                "initialized": self.state in State.STEP_COMPLETE | State.TERMINATED,
                "fault": self.fault,
                **self.save(),
            }
        except Exception as exc:  # noqa: BLE001
            self.unexpected("fmi2GetFMUstate", exc)
            return {BAD_STATE: f"fmi2GetFMUstate failed ({type(exc).__name__}: {exc})"}

    def _set_fmu_state(self, state):
        try:
            if isinstance(state, dict) and BAD_STATE in state:
                self.fail(
                    f"fmi2SetFMUstate: not a usable state: {state[BAD_STATE]}; state not restored"
                )
                return
            p = dict(state["p"])
            if set(p) != set(self.p):
                raise ValueError("parameters do not match this FMU's")
            time, fault = float(state["time"]), state["fault"]
            if fault is not None and not isinstance(fault, str):
                raise ValueError("the fault is not a message")
            if "state" in state:
                lifecycle = State[state["state"]]
            else:
                lifecycle = (
                    State.ERROR
                    if fault is not None
                    else State.STEP_COMPLETE
                    if state["initialized"]
                    else State.INSTANTIATED
                )
            self.restore(state)  # checked first, then applied: the instance changes here
            self.p = p
            for name, value in p.items():
                self.vals[self.table.vr[name]] = value
            self.time, self.state, self.fault = time, lifecycle, fault
            self.dirty = True
        except Exception as exc:  # noqa: BLE001
            self.fail(
                f"fmi2SetFMUstate: the state is not a state of this FMU "
                f"({type(exc).__name__}: {exc}); the instance may be partly restored: "
                f"set a valid state or call fmi2Reset"
            )

    @staticmethod
    def _fmu_state_to_bytes(state):
        # A staticmethod (no instance to log through): a state that cannot be
        # serialised becomes a placeholder that fmi2SetFMUstate reports.
        try:
            return Fmi2Slave._fmu_state_to_bytes(state)
        except Exception as exc:  # noqa: BLE001
            return Fmi2Slave._fmu_state_to_bytes(
                {BAD_STATE: f"fmi2SerializeFMUstate failed ({type(exc).__name__}: {exc})"}
            )

    @staticmethod
    def _fmu_state_from_bytes(data):
        try:
            return Fmi2Slave._fmu_state_from_bytes(data)
        except Exception as exc:  # noqa: BLE001
            return {
                BAD_STATE: f"fmi2DeSerializeFMUstate: these {len(data)} bytes are not a "
                f"serialised state of this FMU ({type(exc).__name__}: {exc})"
            }


def leave_sys_path(entry_module: str, path: list[str] | None = None) -> bool:
    """Take off ``path`` (default ``sys.path``) the FMU resources folder that pythonfmu put
    first to import ``entry_module``; True if one was there.

    pythonfmu 0.7.0's fmi2Instantiate inserts the resources folder at ``sys.path[0]``, imports
    the entry module (slavemodule.txt) and runs it again; the entry calls this each time, once
    its package is imported (later imports of its modules go through the package's
    ``__path__``).  The folder is recognised by its ``slavemodule.txt`` naming
    ``entry_module``, wherever another thread may have moved it; only the first is removed
    (one per insertion), so the host's own ``sys.path`` stays as it was.
    """
    entries = sys.path if path is None else path
    for folder in list(entries):  # a copy: reading a file lets another thread change entries
        try:
            with open(os.path.join(folder, "slavemodule.txt")) as f:
                named = f.readline().strip()
        except (OSError, TypeError, ValueError):
            continue
        if named == entry_module:
            try:
                entries.remove(folder)  # by value: its index may have moved meanwhile
            except ValueError:  # another instance of this FMU took it off first
                continue
            return True
    return False

"""One FMI 2.0 co-simulation FMU instance in this process, through fmpy.

- :class:`FmuInstance`: an fmpy ``FMU2Slave`` unpacked into the process's
  temporary folder (:mod:`qcfmu.cosim.scratch`), instantiated with logging on,
  its value references by name, and raw ctypes entry points for the hot loop
  (``do_step``, ``get_real``, ``set_real``: the same library through
  ``ctypes.PyDLL``, which keeps the GIL across the call -- pythonfmu takes it
  again at once -- so each call is cheaper).
- Log routing: fmpy's native logger proxy keeps one global Python logger, so
  every instance shares :func:`_route_log`, which files each message under the
  instance's name (``messages``).
- :class:`FmuError`: an FMU call returned fmi2Error or worse (or fmi2Discard
  from doStep); it carries the FMU's own log lines.
- :func:`deferred_interrupts`: Ctrl-C (and a Python SIGTERM handler) noted
  during a run and raised by the master between steps, never inside an FMU.
"""

from __future__ import annotations

import contextlib
import ctypes
import itertools
import signal
import threading
from collections.abc import Mapping, Sequence
from pathlib import Path

from fmpy import calloc, free, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2ValueReference,
)

from qcfmu.core.parameters import unknown_name_message
from qcfmu.cosim import scratch
from qcfmu.cosim.system import existing_fmu

_STATUS = {0: "OK", 1: "Warning", 2: "Discard", 3: "Error", 4: "Fatal", 5: "Pending"}


class FmuError(RuntimeError):
    """An FMU call failed; ``messages`` holds the FMU's own log lines."""

    def __init__(self, fmu: str, call: str, status: int, messages: Sequence[str]):
        self.fmu, self.call, self.status, self.messages = fmu, call, status, list(messages)
        text = "; ".join(messages) if messages else "no message (instantiate with logging on)"
        super().__init__(f"{fmu}: {call} returned {_STATUS.get(status, status)}: {text}")


_LOG_ROUTES: dict[str, list[str]] = {}
_instance_counter = itertools.count(1)


def _route_log(env, instance, status, category, message):
    name = instance.decode("utf-8", "replace") if instance else ""
    text = message.decode("utf-8", "replace") if message else ""
    messages = _LOG_ROUTES.get(name)
    if messages is None:
        return
    messages.append(text)
    if len(messages) > 1000:
        del messages[:500]


_LOGGER = fmi2CallbackLoggerTYPE(_route_log)


class FmuInstance:
    """One FMU2Slave with its model description, value references, a message log and
    raw fast calls (``do_step``, ``get_real``, ``set_real`` on the component ``c``, a
    c_void_p; ``get_real``/``set_real`` take ctypes arguments only, see below)."""

    def __init__(self, path: str | Path, name: str):
        self.path = path = existing_fmu(path)
        try:
            self.md = read_model_description(str(path))
        except Exception as exc:  # not a zip, no modelDescription.xml, bad XML, ...
            raise ValueError(
                f"FMU file {str(path)!r} is not a usable FMU ({type(exc).__name__}: {exc})"
            ) from None
        self.variables = {v.name: v for v in self.md.modelVariables}
        self.vr = {n: v.valueReference for n, v in self.variables.items()}
        self.types = {n: v.type for n, v in self.variables.items()}
        self.unzipdir = scratch.extract(path)
        self.messages: list[str] = []
        self.name = name
        try:
            self.slave = FMU2Slave(
                guid=self.md.guid,
                unzipDirectory=self.unzipdir,
                modelIdentifier=self.md.coSimulation.modelIdentifier,
                instanceName=f"{name}#{next(_instance_counter)}",
            )
            self._callbacks = self._make_callbacks()
        except BaseException:
            scratch.remove(self.unzipdir)
            raise
        try:
            self.slave.instantiate(callbacks=self._callbacks, loggingOn=True)
        except BaseException as exc:  # fmpy: "Failed to instantiate model"; the log says why
            _LOG_ROUTES.pop(self.slave.instanceName, None)
            scratch.remove(self.unzipdir)
            if not isinstance(exc, Exception):
                raise
            raise FmuError(f"{name} ({self.path})", "fmi2Instantiate", 4, self.messages) from None
        lib = ctypes.PyDLL(self.slave.dll._name)  # dlopen: the same handle, the GIL kept

        def fast(name: str, typed: bool):
            fn = getattr(lib, name)
            fn.restype = ctypes.c_int  # fmi2Status
            if typed:
                fn.argtypes = self.slave._functions[name].argtypes
            return fn

        # get_real, set_real: (c, fmi2ValueReference array, c_size_t, fmi2Real array), passed
        # as they are: ctypes' check of each argument against argtypes would cost as much as
        # pythonfmu's side of the call; do_step converts its two floats (argtypes)
        self.do_step = fast("fmi2DoStep", True)
        self.get_real, self.set_real = fast("fmi2GetReal", False), fast("fmi2SetReal", False)
        self.c = ctypes.c_void_p(self.slave.component)

    def _make_callbacks(self):
        _LOG_ROUTES[self.slave.instanceName] = self.messages
        cb = fmi2CallbackFunctions()
        cb.logger = _LOGGER
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        from fmpy.logging import addLoggerProxy  # heavy: loads fmpy's native logging library

        addLoggerProxy(ctypes.byref(cb))
        return cb

    def variable(self, name: str):
        """The model description's variable ``name``; KeyError with a "did you mean"."""
        try:
            return self.variables[name]
        except KeyError:
            raise KeyError(
                unknown_name_message(f"variable of {self.name}", name, self.variables)
            ) from None

    def refs(self, names: Sequence[str]):
        """An fmi2ValueReference array of ``names`` (KeyError naming an unknown one)."""
        return (fmi2ValueReference * len(names))(*[self.variable(n).valueReference for n in names])

    def fail(self, call: str, status: int):
        """Raise FmuError for ``call``'s ``status`` with the messages logged since the last call."""
        msgs = list(self.messages)
        self.messages.clear()
        raise FmuError(self.name, call, status, msgs)

    def call(self, call: str, *args):
        """Run a high-level fmpy call, turning fmpy's exception into FmuError."""
        self.messages.clear()
        try:
            return getattr(self.slave, call)(*args)
        except FMICallException as exc:
            self.fail(call, exc.status)

    def set_values(self, values: Mapping[str, float | int]):
        """Set variables by name (Integer and Enumeration as int, String as str, the rest as
        Real)."""
        for name, value in values.items():
            vr = self.variable(name).valueReference
            if self.types[name] in ("Integer", "Enumeration"):
                self.call("setInteger", [vr], [int(value)])
            elif self.types[name] == "String":
                self.call("setString", [vr], [str(value)])
            else:
                self.call("setReal", [vr], [float(value)])

    def close(self):
        _LOG_ROUTES.pop(self.slave.instanceName, None)
        with contextlib.suppress(Exception):
            self.slave.terminate()
        with contextlib.suppress(Exception):
            self.slave.freeInstance()
        scratch.remove(self.unzipdir)


@contextlib.contextmanager
def deferred_interrupts():
    """Ctrl-C (and a Python SIGTERM handler) during the block append to the yielded list.

    A signal handler runs in whatever Python code runs next, which is mostly an
    FMU's doStep: pythonfmu runs the slaves in this interpreter and turns the
    KeyboardInterrupt into fmi2Fatal.  The master raises it itself instead,
    between steps, when the list is not empty; KeyboardInterrupt at the end of
    the block if a signal came after the last check.  Only in the main thread,
    and only for signals with a Python handler (a default or ignored signal
    keeps its meaning).
    """
    pending: list[int] = []
    if threading.current_thread() is not threading.main_thread():
        yield pending
        return

    def note(signum, frame):
        pending.append(signum)

    old = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        if callable(signal.getsignal(sig)):
            old[sig] = signal.signal(sig, note)
    try:
        yield pending
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
    if pending:
        raise KeyboardInterrupt

"""Helpers shared by the test modules (import as ``from helpers import ...``).

- :func:`max_error`: the largest gap between two runs;
- :data:`ALL_LINKS`, :data:`CROWDED_LINKS`: car options with every link switching
  (those of :mod:`qcfmu.validate`'s hardware cases);
- :func:`assert_cli_error`: the one-line error of the command line;
- :func:`interruptible`: Popen keywords that give a child the default Ctrl-C handler;
- :class:`RawFmu`: an FMU instance driven through the raw FMI 2 C functions
  (the ``raw_car`` / ``raw_road`` fixtures of conftest.py);
- :func:`write_measured_profile`: a seeded "measured" road profile CSV (the
  ``measured_csv`` / ``measured_road_fmu`` fixtures of conftest.py).
"""

from __future__ import annotations

import signal

import numpy as np
from fmpy.fmi2 import fmi2Integer, fmi2Real, fmi2String, fmi2ValueReference

from qcfmu.cosim.instance import FmuInstance
from qcfmu.fmu.interface import QUARTER_CAR, ROAD_PROFILE
from qcfmu.validate import ALL_LINKS as ALL_LINKS  # re-exported: the validation's cases
from qcfmu.validate import CROWDED_LINKS as CROWDED_LINKS

#: FMI 2 status codes.
OK, WARNING, DISCARD, ERROR, FATAL = 0, 1, 2, 3, 4
#: Value references by name (the interface's order).
CAR_VR = {v.name: i for i, v in enumerate(QUARTER_CAR)}
ROAD_VR = {v.name: i for i, v in enumerate(ROAD_PROFILE)}
H = 1e-3

#: The four body displacements [m].
DISPLACEMENTS = ("z_h", "z_b", "z_s", "z_u")


def write_measured_profile(path, seed: int = 8, length: float = 25.0, spacing: float = 0.025):
    """Write a profile CSV like a profilometer's: an ISO 8608 class C road (200 cosines of
    0.05..5 cycles/m) sampled every ``spacing`` m over ``length`` m, with uneven spacing
    (+-20 %) and 0.1 mm of measurement noise, all from ``seed``.  Returns (x, e)."""
    rng = np.random.default_rng(seed)
    steps = spacing * rng.uniform(0.8, 1.2, int(length / spacing))
    x = np.concatenate([[0.0], np.cumsum(steps)]) + 3.0  # the first sample at 3 m
    n = np.linspace(0.05, 5.0, 200)
    amp = np.sqrt(2 * 256e-6 * (n / 0.1) ** -2 * (n[1] - n[0]))
    phase = rng.uniform(0, 2 * np.pi, n.size)
    e = np.cos(2 * np.pi * np.outer(x, n) + phase) @ amp + rng.normal(0, 1e-4, x.size) + 0.5
    with open(path, "w") as f:
        f.write("distance,elevation\n")
        f.writelines(f"{a!r},{b!r}\n" for a, b in zip(x.tolist(), e.tolist()))
    return x, e


def max_error(a, b, names=DISPLACEMENTS) -> float:
    """max over ``names`` of max_t |a[name] - b[name]| (two Results or tables on one grid)."""
    return max(float(np.max(np.abs(np.asarray(a[n]) - np.asarray(b[n])))) for n in names)


def assert_cli_error(err: str, needle: str, out: str = "") -> str:
    """``err`` (a run's stderr) is one line ``qcfmu COMMAND: error: ...`` holding ``needle``.

    No traceback on stderr or ``out`` (stdout).  Returns the line.
    """
    assert "Traceback" not in err and "Traceback" not in out, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("qcfmu ") and ": error: " in lines[0], err
    assert needle in lines[0], (needle, err)
    return lines[0]


def _default_interrupt_handlers() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def interruptible(**popen_kw) -> dict:
    """``subprocess.Popen`` keywords for a child that a test interrupts with SIGINT/SIGTERM.

    A job started in the background by a shell (``pytest &``, ``nohup``) inherits
    SIGINT as *ignored*, and Python then installs no KeyboardInterrupt handler:
    a child that a test sends Ctrl-C would not notice it.  The child gets the
    default handlers back before it runs (``preexec_fn``), so the test means the
    same in the foreground and in the background.
    """
    return {**popen_kw, "preexec_fn": _default_interrupt_handlers}


def vrs(refs) -> tuple:
    """(fmi2ValueReference array, count) of a list of value references."""
    return (fmi2ValueReference * len(refs))(*refs), len(refs)


def reals(values):
    """An fmi2Real array of ``values``."""
    return (fmi2Real * len(values))(*values)


class RawFmu:
    """An FMU instance driven through the raw FMI 2 C functions, with its log.

    ``FmuInstance`` loads the FMU (an fmpy FMU2Slave) and collects the
    FMU's log messages; :meth:`call` calls one C function with the component.
    """

    def __init__(self, path, name, vr):
        self.inst = FmuInstance(path, name)
        self.vr = vr
        self.f = self.inst.slave._functions
        self.c = self.inst.c
        self.t = 0.0

    @property
    def messages(self) -> list[str]:
        """The FMU's log messages since the last :meth:`call` that cleared them."""
        return self.inst.messages

    @property
    def log(self) -> str:
        return " | ".join(self.inst.messages)

    def call(self, fn, *args, keep_log: bool = False):
        """The status of C function ``fn`` (e.g. ``"fmi2DoStep"``); clears the log first."""
        if not keep_log:
            self.inst.messages.clear()
        return self.f[fn](self.c, *args)

    def refs(self, *names_or_vrs):
        return vrs([self.vr[n] if isinstance(n, str) else n for n in names_or_vrs])

    def set_real(self, name, value):
        refs, n = self.refs(name)
        return self.call("fmi2SetReal", refs, n, reals([value]))

    def set_integer(self, name, value):
        refs, n = self.refs(name)
        return self.call("fmi2SetInteger", refs, n, (fmi2Integer * 1)(value))

    def set_string(self, name, value: str):
        refs, n = self.refs(name)
        return self.call("fmi2SetString", refs, n, (fmi2String * 1)(value.encode()))

    def get_real(self, *names):
        refs, n = self.refs(*names)
        out = (fmi2Real * n)()
        st = self.call("fmi2GetReal", refs, n, out)
        return st, list(out)

    def setup(self, start=0.0):
        self.t = start
        return self.call("fmi2SetupExperiment", 0, 0.0, start, 0, 0.0)

    def init(self, start=0.0, **values):
        """Reset, set values (Real unless int), set up, enter and exit initialisation."""
        assert self.call("fmi2Reset") == OK
        for name, value in values.items():
            if isinstance(value, str):
                st = self.set_string(name, value)
            else:
                st = (self.set_integer if isinstance(value, int) else self.set_real)(name, value)
            assert st == OK, self.log
        assert self.setup(start) == OK, self.log
        assert self.call("fmi2EnterInitializationMode") == OK, self.log
        return self.call("fmi2ExitInitializationMode")

    def step(self, h=H, t=None):
        t = self.t if t is None else t
        st = self.call("fmi2DoStep", t, h, 1)
        if st == OK:
            self.t = t + h
        return st

    def close(self) -> None:
        self.inst.close()

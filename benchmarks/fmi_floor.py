"""The cheapest FMUs pythonfmu can make with the QuarterCar and RoadProfile interfaces.

Each "floor" FMU registers the same variables as the real one (names, kinds, causality,
variability, start values, from qcfmu.fmu.interface) but does no work: ``do_step`` returns
True, ``get_real``/``set_real`` read and write a list. Driven by the same master with the same
FMI calls per step, the pair measures the cost that no pythonfmu-based model can go below:
the C++/Python marshalling of pythonfmu and fmpy's ctypes calls.

Like qcfmu's FMUs, each gets qcfmu's native loader as its Linux binary (qcfmu.fmu.native), so
both pairs make the same calls through the same library and exit cleanly.  The FMUs are built
into a temporary folder that the caller owns (see :func:`floor_fmus`).
"""

from __future__ import annotations

import contextlib
import sys
import tempfile
import zipfile
from collections.abc import Iterator
from pathlib import Path

from qcfmu.fmu import native
from qcfmu.fmu.build import _write_zip
from qcfmu.fmu.interface import QUARTER_CAR, ROAD_PROFILE, Var

_SCRIPT = '''"""Floor FMU: the interface of {identifier}, no model behind it."""
from pythonfmu import (Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real,
                       String)

VARS = {vars!r}
KINDS = {{"Real": Real, "Integer": Integer, "String": String}}


class {identifier}(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._v = [0.0 if start is None else start for _, _, _, _, _, start in VARS]
        for vr, (name, kind, causality, variability, initial, start) in enumerate(VARS):
            kw = dict(causality=getattr(Fmi2Causality, causality),
                      variability=getattr(Fmi2Variability, variability),
                      getter=(lambda vr=vr: self._v[vr]),
                      setter=(None if causality == "output" else
                              (lambda x, vr=vr: self._v.__setitem__(vr, x))))
            if initial is not None:
                kw["initial"] = getattr(Fmi2Initial, initial)
            if start is not None:
                kw["start"] = start
            self.register_variable(KINDS[kind](name, **kw))

    def get_real(self, vrs):
        v = self._v
        return [v[vr] for vr in vrs]

    def set_real(self, vrs, values):
        v = self._v
        for vr, x in zip(vrs, values):
            v[vr] = x

    def do_step(self, current_time, step_size):
        return True
'''


def _vars(table: tuple[Var, ...]) -> list[tuple]:
    return [(v.name, v.kind, v.causality, v.variability, v.initial, v.start) for v in table]


def _build(folder: Path, identifier: str, table: tuple[Var, ...]) -> Path:
    from pythonfmu.builder import FmuBuilder  # heavy, and only this benchmark needs it

    src = folder / "src" / identifier
    src.mkdir(parents=True)
    script = src / f"{identifier}.py"
    script.write_text(_SCRIPT.format(identifier=identifier, vars=_vars(table)))
    old = sys.dont_write_bytecode
    sys.dont_write_bytecode = True
    try:
        fmu = Path(FmuBuilder.build_FMU(script, dest=folder))
    finally:
        sys.dont_write_bytecode = old
        sys.path[:] = [p for p in sys.path if p != str(src)]
        sys.modules.pop(identifier, None)
    with zipfile.ZipFile(fmu) as zf:
        entries = {n: zf.read(n) for n in zf.namelist() if not n.endswith("/")}
    native.install(entries, identifier)
    _write_zip(fmu, entries)
    return fmu


@contextlib.contextmanager
def floor_fmus() -> Iterator[tuple[Path, Path]]:
    """(car, road) floor FMU paths, in a temporary folder removed on exit."""
    with tempfile.TemporaryDirectory(prefix="qcfmu_floor_") as tmp:
        folder = Path(tmp)
        yield (
            _build(folder, "QcfmuFloorCar", QUARTER_CAR),
            _build(folder, "QcfmuFloorRoad", ROAD_PROFILE),
        )
